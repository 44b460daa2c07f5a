"""`build(cfg)`: the network a `ModelConfig` names, randomly initialised.

Its own module so that both the checkpoint loaders (`models/hub.py`, ours; `models/reference.py`, the
authors') can build a network without importing each other.
"""
from __future__ import annotations

import torch.nn as nn

from .config import ModelConfig


def build(cfg: ModelConfig) -> nn.Module:
    """The network for `cfg.arch`, randomly initialised."""
    if cfg.arch == "voltron":
        from .voltron import Voltron
        return Voltron(cfg)
    if cfg.arch == "mvp":
        from .mvp import MVP
        return MVP(cfg)
    if cfg.arch in ("r3m-vit", "r3m-rn50"):
        from .r3m import R3M
        return R3M(cfg)
    if cfg.arch == "m3ae":
        from .m3ae import M3AE
        return M3AE(cfg)
    raise ValueError(f"unknown arch {cfg.arch!r}")
