"""Grasp affordance harness: frozen features -> MAP (25 latents, a 5 x 5 grid) -> SETR-PUP -> 80 x 80
3-class map, with the reference's cross-validation and model selection, repeated over head seeds.

Per head seed (eval/protocol.py: seed + 1000 s): folds (the authors' code: five of
170 validation images each) are the sorted train ids, fold k validating on ids[k*n_val:(k+1)*n_val] and
training on the rest, its head seeded with (seed_s + k). In each fold the epoch with the best validation
Top-1 % precision ("p99") is kept; the seed's test numbers are those of the fold with the lowest
validation loss (as the reference's code does; its comment says p99). Each headline metric is reported
as the mean over seeds with a 95 % interval (`eval/stats.py`) from per-image TP / FP counts.

Beside the PUP head, the seedless closed-form probe (eval/grasp/probe.py) reads the same tokens:
`probe_top1_pct`, its few-label points (`probe_top1_pct_1of16`, `_1of4`) and, where the dataset has a
test split under shift (`shift-split.txt`, the proxy's unseen camera poses and textures), both heads'
`shift_top1_pct` / `probe_shift_top1_pct`; the probe is one fit, so its intervals resample test
images only (n = 1). This module gives the head-task protocol (eval/protocol.py) its grasp parts; the
trivial baselines (`eval/baselines.py`: prior, chance) skip features and heads and go through the
same metric, seeds and interval, their one map standing for both heads.
"""
from __future__ import annotations

import functools
from dataclasses import dataclass, replace
from typing import Literal

import torch
import torch.nn as nn
import torch.nn.functional as F

from .. import protocol
from ..baselines import GRASP, grasp_logits
from ..command import Command
from ..driver import HeadOptions, run_heads
from ..features import cache_root, features, standardized
from ..featurizer import GRASP_PROMPT
from ..fit import COLLAPSED, FitConfig, fit, predict, prediction_spread
from ..heads import Adapter, Pooler, SegmentationHead
from ..oracle import grasp_oracle
from ..protocol import HeadTask
from . import data as arc
from .metrics import IGNORE, LEVELS, PooledPrecision, positive_map
from .probe import FEW, probe_runs

HEADLINE = {"top1_pct": "p99", "top5_pct": "p95", "top10_pct": "p90", "top1": "top1"}   # name -> level
SHIFTED = {"shift_top1_pct": "p99"}                                   # the PUP head on the shift split
PROBE = {"probe_top1_pct": ("test", "p99"), "probe_shift_top1_pct": ("shift", "p99"),
         **{f"probe_top1_pct_1of{k}": (f"test_1of{k}", "p99") for k in FEW}}   # name -> (probe run, level)


@dataclass
class GraspConfig(FitConfig):
    epochs: int = 50                # training epochs of each head
    batch_size: int = 64            # head training batch size
    folds: int = 5                  # cross-validation folds (the reference: 5)
    n_val: int | None = None        # validation images per fold (None: 170, the reference's, if the split allows)
    n_latents: int = 25             # MAP latents, a 5 x 5 grid for the SETR-PUP decoder
    reference_compat: bool = False  # the authors' softmax axis and blur in the metric (see metrics.py)
    select_epoch: Literal["p99", "p95", "p90", "top1", "loss"] = "p99"   # validation metric that picks each fold's epoch (loss: lowest)
    route: bool = False             # start the MAP routed to its grid cells (eval/routing.py)


def fold_size(n_train: int, cfg: GraspConfig) -> int:
    """cfg.n_val, else the reference's 170 when five folds of it fit, else a quarter of the split
    (at most 1 / (folds + 1) of it)."""
    n_val = cfg.n_val if cfg.n_val is not None else (
        170 if n_train > cfg.folds * 170 else n_train // max(cfg.folds + 1, 4))
    if n_val < 1 or cfg.folds * n_val >= n_train:
        raise ValueError(f"{cfg.folds} folds of {n_val} validation images need more than "
                         f"{cfg.folds * n_val} training images; the split has {n_train}")
    return n_val


def split_ids(n_train: int, n_test: int, n_shift: int) -> tuple[torch.Tensor, torch.Tensor]:
    """The test and shift images' ids in the one index space (train, test, shift)."""
    return torch.arange(n_train, n_train + n_test), torch.arange(n_train + n_test, n_train + n_test + n_shift)


def segmentation_loss(logits: torch.Tensor, labels: torch.Tensor) -> torch.Tensor:
    """Cross-entropy over labelled pixels (class weights 1, 1, 0 = ignoring class 2)."""
    return F.cross_entropy(logits, labels.long(), ignore_index=IGNORE)


def score(logits: torch.Tensor, labels: torch.Tensor, inside: torch.Tensor, cfg: GraspConfig) -> PooledPrecision:
    pooled = PooledPrecision()
    pooled.update(positive_map(logits, cfg.reference_compat), labels, None if cfg.reference_compat else inside)
    return pooled


def by_headline(scored: PooledPrecision) -> dict:
    counts = scored.counts()
    return {name: counts[level] for name, level in HEADLINE.items()}


def evaluate(adapter: nn.Module, table, ids: torch.Tensor, labels: torch.Tensor, inside: torch.Tensor,
             cfg: GraspConfig) -> dict:
    logits = predict(adapter, table, ids, cfg.eval_batch_size)
    return {"loss": float(segmentation_loss(logits, labels[ids])), **score(logits, labels[ids], inside[ids], cfg).compute()}


def train_seed(heads: int, table, labels, inside, n_train: int, n_test: int, n_shift: int, cfg: GraspConfig,
               seed: int) -> dict:
    """One head seed over every fold: the selected fold's test (and shift) scores and per-image counts."""
    n_val = fold_size(n_train, cfg)
    test_ids, shift_ids = split_ids(n_train, n_test, n_shift)
    kind = cfg.extractor if cfg.extractor != "grid" or table.grid is not None else "map"   # no patch grid: the MAP
    route = table.grid if cfg.route and kind == "map" and table.grid is not None else None
    folds, chosen = [], None
    for k in range(cfg.folds):
        val_ids = torch.arange(k * n_val, (k + 1) * n_val)
        train_ids = torch.cat([torch.arange(0, k * n_val), torch.arange((k + 1) * n_val, n_train)])
        t = standardized(table, train_ids) if cfg.standardize else table
        torch.manual_seed(seed + k)
        pooler = Pooler(kind, t.dim, cfg.n_latents, heads, width=cfg.width, route_grid=route)
        adapter = Adapter(pooler, SegmentationHead(pooler.out_dim, cfg.n_latents), cfg.precision)
        result = fit(adapter, t, train_ids, labels, segmentation_loss,
                     lambda a: evaluate(a, t, val_ids, labels, inside, cfg), cfg.select_epoch,
                     replace(cfg, seed=seed + k), maximize=cfg.select_epoch != "loss")
        adapter.load_state_dict(result.state)
        val = evaluate(adapter, t, val_ids, labels, inside, cfg)
        logits = predict(adapter, t, test_ids, cfg.eval_batch_size)
        scored = score(logits, labels[test_ids], inside[test_ids], cfg)
        fold = {"fold": k, "epoch": result.epoch, "validation": val,
                "test": {"loss": float(segmentation_loss(logits, labels[test_ids])), **scored.compute()},
                "history": result.history}
        q = positive_map(logits, cfg.reference_compat)
        where = inside[test_ids].all(0)
        fold["spread"] = round(prediction_spread(q[:, where], (labels[test_ids][:, where] == 1).float()), 4)
        shifted = None
        if n_shift:
            shifted = score(predict(adapter, t, shift_ids, cfg.eval_batch_size), labels[shift_ids], inside[shift_ids], cfg)
            fold["shift"] = {k: shifted.compute()[k] for k in LEVELS}
        folds.append(fold)
        if chosen is None or val["loss"] < chosen[0]["validation"]["loss"]:
            chosen = (fold, scored, shifted)
    fold, scored, shifted = chosen
    counts = by_headline(scored)
    if shifted is not None:
        counts.update({name: shifted.counts()[level] for name, level in SHIFTED.items()})
    return {"seed": seed, "selected_fold": fold["fold"], "test": {k: fold["test"][k] for k in LEVELS},
            **({"shift": fold["shift"]} if shifted is not None else {}),
            "spread": fold["spread"], "collapsed": fold["spread"] < COLLAPSED, "routed": route is not None, "extractor": kind,
            "folds": folds, "counts": counts, "n_val": n_val}


def probe(table, data: "GraspData", cfg: GraspConfig) -> dict:
    """The closed-form probe's counts (one fit) and its choices: validation on the first fold's images."""
    n_val = fold_size(data.n_train, cfg)
    test_ids, shift_ids = split_ids(data.n_train, data.n_test, data.n_shift)
    tests = {"test": test_ids, **({"shift": shift_ids} if data.n_shift else {})}
    out = probe_runs(table, data.labels, data.inside, torch.arange(n_val, data.n_train), torch.arange(n_val), tests)
    scored = out.pop("scored")
    counts = {name: scored[run].counts()[level] for name, (run, level) in PROBE.items() if run in scored}
    return {"counts": counts, "details": {**out, "test": {run: s.compute() for run, s in scored.items()}}}


class GraspData:
    """The ARC-layout set under `root`, train, test and (where present) shift images in one index space."""

    def __init__(self, root, cache=None):
        self.ds = ds = arc.load(root, cache=cache_root(cache))
        self.root, self.digest, self.groups = ds.root, ds.digest, ds.test.ids
        self.splits = [ds.train, ds.test] + ([ds.shift] if ds.shift is not None else [])
        self.n_train, self.n_test = len(ds.train.ids), len(ds.test.ids)
        self.n_shift = len(ds.shift.ids) if ds.shift is not None else 0
        self.labels = torch.cat([s.labels for s in self.splits])
        self.inside = torch.cat([s.inside for s in self.splits])
        self.about = f"{self.n_train} train / {self.n_test} test / {self.n_shift} shift images"


def grasp_features(model, data: GraspData, cfg: GraspConfig, cache, pathway):
    images = torch.cat([s.images for s in data.splits])
    prompt = GRASP_PROMPT if model.accepts_language else None
    table, path, hit = features("grasp", model, items=len(images), load_item=lambda i: (images[i], prompt),
                                index=range(len(images)), texts=None, data_digest=data.digest,
                                preprocessing=f"{arc.PREPROCESSING}|prompt={prompt}", cache=cache,
                                precision=cfg.precision)
    return table, path, hit, {"grid": list(table.grid) if table.grid else None}


def baseline_runs(name: str, data: GraspData, cfg: GraspConfig, seeds: list[int]) -> list[dict]:
    """A baseline's one map per image stands for both heads (and every few-label point: prior is
    image-blind, and fitting it to fewer labels can only lose)."""
    test_ids, shift_ids = split_ids(data.n_train, data.n_test, data.n_shift)
    runs = []
    for seed in seeds:
        scored = score(grasp_logits(name, data.ds.train.labels, data.n_test, seed), data.labels[test_ids],
                       data.inside[test_ids], cfg)
        counts = by_headline(scored)
        counts.update({name_: counts["top1_pct"] for name_, (run, _) in PROBE.items() if run.startswith("test")})
        if data.n_shift:
            shifted = score(grasp_logits(name, data.ds.train.labels, data.n_shift, seed + 1), data.labels[shift_ids],
                            data.inside[shift_ids], cfg)
            counts["shift_top1_pct"] = counts["probe_shift_top1_pct"] = shifted.counts()["p99"]
        runs.append({"seed": seed, "test": scored.compute(), "counts": counts})
    return runs


def details(data: GraspData, cfg: GraspConfig, pathway) -> dict:
    chance = PooledPrecision()
    test_ids = split_ids(data.n_train, data.n_test, 0)[0]
    chance.update(torch.zeros(data.n_test, 80, 80), data.labels[test_ids], data.inside[test_ids])
    return {"chance_precision": chance.chance(), "n_train": data.n_train, "n_test": data.n_test, "n_shift": data.n_shift,
            "skipped_unlabelled": {"train": data.ds.train.skipped, "test": data.ds.test.skipped,
                                   **({"shift": data.ds.shift.skipped} if data.n_shift else {})},
            "selection": {"epoch": f"best validation {cfg.select_epoch}", "fold": "min validation loss"}}


def describe(r: dict) -> str:
    return "; ".join(f"fold {f['fold']} epoch {f['epoch']} val p99 {f['validation']['p99']:.3f} "
                     f"test p99 {f['test']['p99']:.3f}" for f in r["folds"])


TASK = HeadTask("grasp", GraspConfig, HEADLINE, GraspData, grasp_features,
                lambda d: (d.labels, d.inside, d.n_train, d.n_test, d.n_shift), train_seed, baseline_runs, details, describe, oracle=lambda root: grasp_oracle(arc.load(root)), baselines=GRASP,
                closed_form=probe, gated=("top1_pct", "probe_top1_pct"), blind="prior")
run = functools.partial(protocol.run, TASK)
COMMAND = Command(__doc__, (HeadOptions, GraspConfig), functools.partial(run_heads, TASK))
