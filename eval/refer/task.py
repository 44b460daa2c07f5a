"""Referring-expression harness, two protocols (`--protocol`):

- paper (the default, as the reference on real OCID-Ref): frozen features of (image, expression) ->
  MAP (1 latent) -> MLP -> (x, y, w, h), Huber loss; per head seed, the epoch with the best validation
  total accuracy at IoU 0.25 is tested;
- select: the image's annotated objects are the candidates and a head picks the named one
  (eval/refer/select.py); metric `acc`, per clutter level and sentence type, chance beside it.

Language-taking backbones encode each (image, expression) pair; vision-only ones encode each image
once and get the expression from the frozen language pathway (see eval/featurizer.py), fused as
`fusion` says (eval/heads.py). This module gives the head-task protocol (eval/protocol.py) its refer
parts: accuracy per head seed and as the mean over seeds with a 95 % interval, test images being the
resampled groups. The trivial baselines (`eval/baselines.py`) skip features and heads.
"""
from __future__ import annotations

import functools
from dataclasses import dataclass, replace
from typing import Literal

import torch
import torch.nn as nn
import torch.nn.functional as F

from .. import protocol
from ..baselines import REFER, refer_boxes
from ..command import Command, UsageError
from ..driver import HeadOptions, run_heads
from ..features import features, standardized
from ..fit import COLLAPSED, FitConfig, fit, predict, prediction_spread
from ..heads import Adapter, BoxHead, Pooler
from ..oracle import refer_oracle, refer_select_oracle
from ..protocol import HeadTask
from . import data as ocid
from . import select
from .metrics import GroundingAccuracy

HEADLINE = {"acc25": ("total_acc25", None), "acc25_free": ("free_acc25", 0),     # name -> (test key, clutter split)
            "acc25_touching": ("touching_acc25", 1), "acc25_stacked": ("stacked_acc25", 2)}


@dataclass
class ReferConfig(FitConfig):       # the reference's 10 epochs of batch 512
    language: str = "minilm"        # the language pathway for backbones without language
    fusion: Literal["concat", "tokens"] = "concat"   # vision-only backbones: sentence vector after pooling (paper l.972) or text tokens before
    box_norm: bool = False          # predict offsets in training-box standard deviations (eval/heads.BoxHead)
    protocol: Literal["paper", "select"] = "paper"   # paper: regress the box; select: choose among the image's objects
    blind: bool = False             # select only: no sentence reaches backbone or head (the sentence-blind baseline)


def box_loss(pred: torch.Tensor, target: torch.Tensor) -> torch.Tensor:
    return F.huber_loss(pred, target, delta=1.0)


def evaluate(adapter: nn.Module, table, ids, boxes, clutter, batch_size: int) -> dict:
    pred = predict(adapter, table, ids, batch_size)
    acc = GroundingAccuracy()
    acc.update(pred, boxes[ids], clutter[ids])
    return {"loss": float(box_loss(pred, boxes[ids])), **acc.compute()}


class Split:
    """The expressions of every split in one index space, and test counts grouped by image."""

    def __init__(self, ds):
        self.ds, self.root, self.digest = ds, ds.root, ds.digest
        self.exprs = [e for s in ocid.SPLITS for e in ds.splits[s]]
        self.bounds, start = {}, 0
        for s in ocid.SPLITS:
            self.bounds[s] = torch.arange(start, start + len(ds.splits[s]))
            start += len(ds.splits[s])
        self.boxes = torch.tensor([ocid.box_to_224(e.box) for e in self.exprs], dtype=torch.float32)
        self.clutter = torch.tensor([e.clutter for e in self.exprs])
        test = [self.exprs[i] for i in self.bounds["test"]]
        self.groups = sorted({e.scene_path for e in test})
        self.group_of = torch.tensor([self.groups.index(e.scene_path) for e in test])
        self.group_clutter = torch.zeros(len(self.groups), dtype=torch.long)
        self.group_clutter[self.group_of] = self.clutter[self.bounds["test"]]
        self.about = f"{', '.join(f'{s} {len(v)}' for s, v in self.bounds.items())} expressions"

    def counts(self, hits: torch.Tensor) -> dict[str, tuple[list[int], list[int]]]:
        """Per headline metric, hits and expressions of each test image (0 / 0 outside its split)."""
        num = torch.zeros(len(self.groups)).index_add_(0, self.group_of, hits.float())
        den = torch.zeros(len(self.groups)).index_add_(0, self.group_of, torch.ones(len(hits)))
        out = {}
        for name, (_, split) in HEADLINE.items():
            keep = torch.ones_like(num, dtype=torch.bool) if split is None else self.group_clutter == split
            out[name] = ([int(v) for v in num * keep], [int(v) for v in den * keep])
        return out


def score(pred: torch.Tensor, sp: Split) -> tuple[dict, dict]:
    ids = sp.bounds["test"]
    acc = GroundingAccuracy()
    acc.update(pred, sp.boxes[ids], sp.clutter[ids])
    return acc.compute(), sp.counts(torch.tensor(acc.per_example))


def train_seed(heads: int, table, sp: Split, cfg: ReferConfig, seed: int) -> dict:
    train = sp.bounds["train"]
    t = standardized(table, table.index[train]) if cfg.standardize else table
    torch.manual_seed(seed)
    pooler = Pooler(cfg.extractor, t.dim, 1, heads, t.text_dim, cfg.width, cfg.fusion)
    stats_ = (sp.boxes[train].mean(0), sp.boxes[train].std(0)) if cfg.box_norm else (None, None)
    adapter = Adapter(pooler, BoxHead(pooler.out_dim, box_mean=stats_[0], box_std=stats_[1]), cfg.precision)
    result = fit(adapter, t, train, sp.boxes, box_loss,
                 lambda a: evaluate(a, t, sp.bounds["val"], sp.boxes, sp.clutter, cfg.eval_batch_size),
                 "total_acc25", replace(cfg, seed=seed))
    adapter.load_state_dict(result.state)
    val = evaluate(adapter, t, sp.bounds["val"], sp.boxes, sp.clutter, cfg.eval_batch_size)
    pred = predict(adapter, t, sp.bounds["test"], cfg.eval_batch_size)
    test, counts = score(pred, sp)
    spread = round(prediction_spread(pred, sp.boxes[sp.bounds["test"]]), 4)
    return {"seed": seed, "selected_epoch": result.epoch, "validation": val, "test": test,
            "test_loss": float(box_loss(pred, sp.boxes[sp.bounds["test"]])), "spread": spread,
            "collapsed": spread < COLLAPSED, "history": result.history, "counts": counts}


def refer_features(model, sp: Split, cfg: ReferConfig, cache, pathway):
    """Language-taking backbones encode each (image, expression); the others each image once."""
    ds, exprs = sp.ds, sp.exprs
    image = functools.lru_cache(maxsize=None)(lambda scene: ocid.load_image(ds.image_path(scene)))
    if pathway is None:
        items, index, texts = len(exprs), range(len(exprs)), None
        load_item = lambda i: (image(exprs[i].scene_path), exprs[i].sentence)  # noqa: E731
    else:
        row = {scene: i for i, scene in enumerate(ds.scenes)}
        items, index, texts = len(ds.scenes), [row[e.scene_path] for e in exprs], [e.sentence for e in exprs]
        load_item = lambda i: (image(ds.scenes[i]), None)  # noqa: E731
    table, path, hit = features("refer", model, items=items, load_item=load_item, index=index, texts=texts,
                                data_digest=ds.digest, preprocessing=ocid.PREPROCESSING, pathway=pathway,
                                cache=cache, precision=cfg.precision)
    return table, path, hit, {}


def baseline_runs(name: str, sp: Split, cfg: ReferConfig, seeds: list[int]) -> list[dict]:
    objects = None
    if name != "mean-box":
        per_scene = {s: ocid.object_boxes(sp.ds.image_path(s)) for s in sp.groups}
        objects = [per_scene[sp.exprs[i].scene_path] for i in sp.bounds["test"]]
    runs = []
    for seed in seeds:
        test, counts = score(refer_boxes(name, sp.boxes[sp.bounds["train"]], objects, seed, len(sp.bounds["test"])), sp)
        runs.append({"seed": seed, "test": test, "counts": counts})
    return runs


def details(sp: Split, cfg: ReferConfig, pathway) -> dict:
    ids = sp.bounds["test"]
    mean_box = GroundingAccuracy()
    mean_box.update(sp.boxes[sp.bounds["train"]].mean(0).expand(len(ids), 4), sp.boxes[ids], sp.clutter[ids])
    counted = GroundingAccuracy()
    counted.update(sp.boxes[ids], sp.boxes[ids], sp.clutter[ids])
    return {"chance_mean_box": mean_box.compute(), "test_counts": counted.counts(),
            "n": {s: len(v) for s, v in sp.bounds.items()}, "test_images": len(sp.groups),
            "language_pathway": None if pathway is None else pathway.identity,
            "fusion": None if pathway is None else cfg.fusion, "selection": {"epoch": "max validation total_acc25"}}


def describe(r: dict) -> str:
    return (f"epoch {r['selected_epoch']}, val total {r['validation'].get('total_acc25', float('nan')):.3f}, "
            f"test total {r['test'].get('total_acc25', float('nan')):.3f}, spread {r['spread']}")


TASK = HeadTask("refer", ReferConfig, {name: key for name, (key, _) in HEADLINE.items()},
                lambda root, cache: Split(ocid.load(root)), refer_features, lambda sp: (sp,), train_seed, baseline_runs, details, describe,
                oracle=lambda root: refer_oracle(ocid.load(root), ocid.load_image, ocid.box_to_224),
                baselines=REFER, language=True, gated=("acc25",), blind="mean-box")
SELECT = HeadTask("refer", ReferConfig, {name: key for name, (key, _) in select.HEADLINE.items()},
                  lambda root, cache: select.SelectData(Split(ocid.load(root))), select.select_features,
                  lambda d: (d.inputs(),), select.train_seed, select.baseline_runs, select.details, select.describe,
                  oracle=lambda root: refer_select_oracle(select.SelectData(Split(ocid.load(root))), ocid.load_image,
                                                          ocid.padded_label),
                  baselines=("random-object", "newest-object"), language=True, gated=("acc",), blind="random-object")


def task_of(cfg: ReferConfig | None) -> HeadTask:
    """The protocol's parts: `cfg.protocol` picks box regression (paper) or selection."""
    if cfg is not None and cfg.blind and cfg.protocol != "select":
        raise UsageError("--blind applies to --protocol select (the paper protocol has no sentence-blind head)")
    return SELECT if cfg is not None and cfg.protocol == "select" else TASK


def run(model, data_root, cfg: ReferConfig | None = None, **kw) -> dict:
    return protocol.run(task_of(cfg), model, data_root, cfg, **kw)


def main(opts: HeadOptions, cfg: ReferConfig) -> int:
    task = task_of(cfg)
    if task is SELECT and opts.model == "mean-box":
        raise UsageError("--model mean-box predicts a box; --protocol select chooses an object: "
                         "use random-object or newest-object")
    return run_heads(task, opts, cfg)


COMMAND = Command(__doc__, (HeadOptions, ReferConfig), main)
