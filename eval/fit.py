"""The one training loop of every head on cached features (grasp and refer adapters, control's BC
policy, imitate's waypoint policy): `steps` takes minibatches of example ids and yields each update's
loss; `fit` runs it in epochs with validation after each, keeping the best epoch's state.

Plain PyTorch rather than Lightning: heads train in seconds on cached features, and a loop this
small is easier to keep bit-reproducible (one generator, seeded from the run's seed, draws the
minibatches; the head's initialisation is seeded from the same seed before it is built).
"""
from __future__ import annotations

import copy
import math
from collections.abc import Callable, Iterable, Iterator
from dataclasses import dataclass
from typing import Literal

import torch
import torch.nn as nn

from .features import FeatureTable


@dataclass
class FitConfig:
    """What every adapter's training takes; each task's config extends it with its own defaults."""
    epochs: int = 10                # training epochs of each head
    batch_size: int = 512           # head training batch size
    eval_batch_size: int = 512      # batch size of validation and test predictions
    lr: float = 1e-3                # AdamW learning rate of the head
    weight_decay: float = 0.01      # AdamW weight decay (torch's default, as the reference)
    seed: int = 7                   # the first head seed (the reference's); seed s is seed + 1000 s
    extractor: Literal["map", "mean", "cls", "grid"] = "map"   # how the frozen tokens are pooled
    schedule: Literal["constant", "cosine"] = "constant"   # constant (the reference) or cosine decay to 0
    seeds: int = 5                  # head seeds (seed, seed + 1000, ...); 1 = the reference's single run
    width: int | None = None        # tokens projected to this width before pooling (None: the backbone's)
    map_heads: int | None = None    # MAP heads (None: 2 x the backbone's, as the reference)
    standardize: bool = False       # z-score token dimensions by training-item statistics
    precision: Literal["fp32", "bf16", "auto"] = "fp32"   # bf16: CPU autocast of backbone and head; auto: bf16 where the CPU has bf16 instructions


@dataclass
class FitResult:
    state: dict                     # the adapter's weights at the selected epoch
    epoch: int                      # 1-based selected epoch
    history: list[dict]             # validation metrics per epoch (with "epoch" and "train_loss")


COLLAPSED = 0.01    # prediction spread below this: the head answers (nearly) the same for every input


def prediction_spread(pred: torch.Tensor, target: torch.Tensor) -> float:
    """How much predictions vary across test items relative to the targets: the mean over output
    dimensions of std over items (dim 0) of `pred`, divided by the same of `target`. A head that
    collapsed to one answer scores ~0, whatever its backbone."""
    p, t = pred.float().flatten(1), target.float().flatten(1)
    if len(p) < 2:
        return float("nan")
    return float(p.std(0).mean() / t.std(0).mean().clamp(min=1e-12))


@torch.no_grad()
def predict(adapter: nn.Module, table: FeatureTable, ids: torch.Tensor, batch_size: int = 512) -> torch.Tensor:
    adapter.eval()
    return torch.cat([adapter(*table.batch(ids[i:i + batch_size])) for i in range(0, len(ids), batch_size)])


def steps(model: nn.Module, opt: torch.optim.Optimizer, batches: Iterable[torch.Tensor],
          loss_of: Callable[[torch.Tensor], torch.Tensor], sched=None) -> Iterator[float]:
    """One optimiser update per minibatch of ids (the model in training mode), yielding its loss;
    the caller evaluates between updates as its protocol says."""
    for ids in batches:
        model.train()
        loss = loss_of(ids)
        opt.zero_grad(set_to_none=True)
        loss.backward()
        opt.step()
        if sched is not None:
            sched.step()
        yield loss.item()


def random_batches(n: int, size: int, count: int, gen: torch.Generator) -> Iterator[torch.Tensor]:
    """`count` minibatches of `size` ids drawn from range(n) with replacement (R3M's np.random.choice)."""
    for _ in range(count):
        yield torch.randint(n, (size,), generator=gen)


def fit(adapter: nn.Module, table: FeatureTable, train_ids: torch.Tensor, targets: torch.Tensor,
        loss_fn: Callable[[torch.Tensor, torch.Tensor], torch.Tensor],
        validate: Callable[[nn.Module], dict[str, float]], select: str, cfg: FitConfig,
        maximize: bool = True) -> FitResult:
    """Train `adapter` on examples `train_ids` (targets indexed by example id) for cfg.epochs and
    keep the epoch whose `validate(adapter)[select]` is best (the earliest one on ties)."""
    gen = torch.Generator().manual_seed(cfg.seed)
    opt = torch.optim.AdamW([p for p in adapter.parameters() if p.requires_grad], lr=cfg.lr,
                            weight_decay=cfg.weight_decay)
    total_steps = cfg.epochs * -(-len(train_ids) // cfg.batch_size)
    sched = torch.optim.lr_scheduler.LambdaLR(
        opt, (lambda i: 0.5 * (1 + math.cos(math.pi * i / total_steps))) if cfg.schedule == "cosine" else (lambda i: 1.0))
    best, best_epoch, best_state, history = None, 0, None, []
    for epoch in range(1, cfg.epochs + 1):
        order = train_ids[torch.randperm(len(train_ids), generator=gen)]
        batches = [order[i:i + cfg.batch_size] for i in range(0, len(order), cfg.batch_size)]
        losses = steps(adapter, opt, batches, lambda ids: loss_fn(adapter(*table.batch(ids)), targets[ids]), sched)
        total = sum(loss * len(ids) for loss, ids in zip(losses, batches))
        metrics = validate(adapter)
        history.append({"epoch": epoch, "train_loss": total / max(len(order), 1), **metrics})
        score = metrics[select]
        if best is None or (score > best if maximize else score < best):
            best, best_epoch, best_state = score, epoch, copy.deepcopy(adapter.state_dict())
    return FitResult(best_state, best_epoch, history)
