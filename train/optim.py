"""Optimisers and schedules of the reference (voltron-robotics 1.1.0's `configure_optimizer` methods and
`voltron/models/util/optimization.py`), as small functions."""
from __future__ import annotations

import math

import torch
import torch.nn as nn

TOKEN_NAMES = ("token", "ctx_enc_pe", "ctx_dec_pe", "latents")


def param_groups(model: nn.Module, weight_decay: float, decay_tokens: bool = False) -> list[dict]:
    """Weight decay on >= 2-D weights only; biases, norm gains, LayerScale and (unless `decay_tokens`,
    the reference's choice) learned tokens and frame embeddings are not decayed. Frozen tensors skipped."""
    decay, no_decay = [], []
    for name, p in model.named_parameters():
        if not p.requires_grad:
            continue
        is_token = any(t in name.split(".")[-1] for t in TOKEN_NAMES)
        (decay if p.ndim >= 2 and not name.endswith(".bias") and (decay_tokens or not is_token)
         else no_decay).append(p)
    return [{"params": decay, "weight_decay": weight_decay}, {"params": no_decay, "weight_decay": 0.0}]


def warmup_cosine(t: float, warmup: float, total: float, peak: float, floor: float = 0.0) -> float:
    """lr at fractional epoch t: linear from 0 over `warmup` epochs, then cosine to `floor` at `total`."""
    if t < warmup:
        return peak * t / warmup
    progress = min(1.0, (t - warmup) / max(total - warmup, 1e-12))
    return floor + (peak - floor) * 0.5 * (1 + math.cos(math.pi * progress))


def scaled_lr(base_lr: float, effective_batch: int) -> float:
    return base_lr * effective_batch / 256


def make_optimizer(params, name: str, lr: float, betas=(0.9, 0.95)) -> torch.optim.Optimizer:
    if name == "adamw":
        return torch.optim.AdamW(params, lr=lr, betas=tuple(betas), eps=1e-8)
    if name == "adam":
        return torch.optim.Adam(params, lr=lr)
    raise ValueError(f"optimizer must be 'adamw' or 'adam', got {name!r}")
