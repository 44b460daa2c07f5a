"""Referring-expression harness: frozen features of (image, expression) -> MAP (1 latent) -> MLP ->
(x, y, w, h), Huber loss; per head seed, the epoch with the best validation total accuracy is tested.

Language-taking backbones encode each (image, expression) pair; vision-only ones encode each image
once and get the expression from the frozen language pathway (see eval/featurizer.py), fused as
`fusion` says (eval/heads.py). Accuracy is reported per head seed and as the mean over seeds with a
95 % interval (`eval/stats.py`), test images being the resampled groups. The trivial baselines
(`eval/baselines.py`) skip features and heads.
"""
from __future__ import annotations

import functools
import time
from dataclasses import asdict, dataclass, replace
from typing import Literal

import torch
import torch.nn as nn
import torch.nn.functional as F

from .. import stats
from ..baselines import Baseline, refer_boxes
from ..features import features, standardized
from ..featurizer import LanguagePathway
from ..cli import Command
from ..driver import HeadOptions, run_heads
from ..fit import COLLAPSED, FitConfig, fit, predict, prediction_spread
from ..heads import Adapter, BoxHead, Pooler
from ..seeds import map_seeds
from . import data as ocid
from .metrics import GroundingAccuracy

HEADLINE = {"acc25": None, "acc25_free": 0, "acc25_touching": 1, "acc25_stacked": 2}   # name -> clutter split
SEED_STRIDE = 1000


@dataclass
class ReferConfig(FitConfig):       # the reference's 10 epochs of batch 512
    language: str = "minilm"        # the language pathway for backbones without language
    fusion: Literal["concat", "tokens"] = "concat"   # vision-only backbones: sentence vector after pooling (paper l.972) or text tokens before
    box_norm: bool = False          # predict offsets in training-box standard deviations (eval/heads.BoxHead)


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

    def counts(self, hits: torch.Tensor) -> dict[str, tuple[list[int], list[int]]]:
        """Per headline metric, hits and expressions of each test image (0 / 0 outside its split)."""
        num = torch.zeros(len(self.groups)).index_add_(0, self.group_of, hits.float())
        den = torch.zeros(len(self.groups)).index_add_(0, self.group_of, torch.ones(len(hits)))
        out = {}
        for name, split in HEADLINE.items():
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


def baseline_seed(baseline: Baseline, ds, sp: Split, seed: int, objects) -> dict:
    pred = refer_boxes(baseline.name, sp.boxes[sp.bounds["train"]], objects, seed, len(sp.bounds["test"]))
    test, counts = score(pred, sp)
    return {"seed": seed, "test": test, "counts": counts}


def run(model, data_root, cfg: ReferConfig | None = None, cache=None, log=print, workers: int = 1) -> dict:
    """Evaluate a featurizer (or a `Baseline`) on the OCID-Ref-layout dataset under `data_root`; head
    seeds train on `workers` processes (eval/seeds.py: the same bytes for any count)."""
    cfg = cfg or ReferConfig()
    t0 = time.perf_counter()
    ds = ocid.load(data_root)
    sp = Split(ds)
    seeds = [cfg.seed + SEED_STRIDE * s for s in range(cfg.seeds)]
    info, pathway = {}, None
    if isinstance(model, Baseline):
        objects = None
        if model.name != "mean-box":
            per_scene = {s: ocid.object_boxes(ds.image_path(s)) for s in sp.groups}
            objects = [per_scene[sp.exprs[i].scene_path] for i in sp.bounds["test"]]
        runs = [baseline_seed(model, ds, sp, s, objects) for s in seeds]
        t_feat = t0
    else:
        image = functools.lru_cache(maxsize=None)(lambda scene: ocid.load_image(ds.image_path(scene)))
        exprs = sp.exprs
        if model.accepts_language:
            items, index = len(exprs), range(len(exprs))
            load_item = lambda i: (image(exprs[i].scene_path), exprs[i].sentence)  # noqa: E731
            texts = None
        else:
            row = {scene: i for i, scene in enumerate(ds.scenes)}
            items, index = len(ds.scenes), [row[e.scene_path] for e in exprs]
            load_item = lambda i: (image(ds.scenes[i]), None)  # noqa: E731
            pathway, texts = LanguagePathway(cfg.language), [e.sentence for e in exprs]
        table, path, hit = features("refer", model, items=items, load_item=load_item, index=index, texts=texts,
                                    data_digest=ds.digest, preprocessing=ocid.PREPROCESSING, pathway=pathway,
                                    cache=cache, precision=cfg.precision)
        t_feat = time.perf_counter()
        log(f"refer: {', '.join(f'{s} {len(v)}' for s, v in sp.bounds.items())} expressions, "
            f"features {tuple(table.tokens.shape)} ({'cached' if hit else 'computed'}: {path})")
        info = {"feature_cache": str(path), "feature_cache_hit": hit, "tokens": list(table.tokens.shape),
                "resolution": getattr(model, "resolution", None)}
        heads = cfg.map_heads or model.n_heads
        runs = map_seeds(train_seed, [(heads, table, sp, cfg, s) for s in seeds], workers)
        for r in runs:
            log(f"  seed {r['seed']}: epoch {r['selected_epoch']}, val total "
                f"{r['validation'].get('total_acc25', float('nan')):.3f}, test total "
                f"{r['test'].get('total_acc25', float('nan')):.3f}, spread {r['spread']}")
    counts = {name: ([r["counts"][name][0] for r in runs], [r["counts"][name][1] for r in runs]) for name in HEADLINE}
    metrics = {name: stats.summarize(*c) for name, c in counts.items()}
    for r in runs:
        r.pop("counts")
    level = {"acc25": "total_acc25", "acc25_free": "free_acc25", "acc25_touching": "touching_acc25",
             "acc25_stacked": "stacked_acc25"}
    ids = sp.bounds["test"]
    mean_box = GroundingAccuracy()
    mean_box.update(sp.boxes[sp.bounds["train"]].mean(0).expand(len(ids), 4), sp.boxes[ids], sp.clutter[ids])
    counted = GroundingAccuracy()
    counted.update(sp.boxes[ids], sp.boxes[ids], sp.clutter[ids])
    t_end = time.perf_counter()
    log(f"refer {model.name}: " + ", ".join(f"{k} {v['mean']} {v['ci95']}" for k, v in metrics.items()))
    return {
        "task": "refer", "model": model.name, "featurizer": model.identity, "metrics": metrics, "seeds": runs,
        "seed_t_interval": {name: stats.t_interval([r["test"].get(level[name]) for r in runs]) for name in HEADLINE},
        "collapsed": any(r.get("collapsed", False) for r in runs), "interval": stats.METHOD,
        "chance_mean_box": mean_box.compute(), "test_counts": counted.counts(),
        "n": {s: len(v) for s, v in sp.bounds.items()}, "test_images": len(sp.groups),
        "language_pathway": None if pathway is None else pathway.identity,
        "fusion": None if pathway is None else cfg.fusion, "features": info,
        "config": asdict(cfg), "selection": {"epoch": "max validation total_acc25"},
        "data": {"root": str(ds.root), "sha256": ds.digest},
        "items": {"groups": sp.groups, "metrics": {name: {"num": c[0], "den": c[1]} for name, c in counts.items()}},
        "seconds": {"features": round(t_feat - t0, 2), "heads": round(t_end - t_feat, 2), "total": round(t_end - t0, 2)},
    }


COMMAND = Command(__doc__, (HeadOptions, ReferConfig), functools.partial(run_heads, "refer", run))
