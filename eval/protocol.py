"""The head-task protocol: what a task that trains heads on frozen features (grasp, refer) supplies,
and the one loop that runs every such task.

The loop: the task's data -> the model's cached frozen features (a trivial baseline needs none) ->
one head per seed (seed + 1000 s; s = 0 is the reference's single seed) over worker processes ->
per-test-item hit counts -> each headline metric as the mean over seeds with a 95 % interval
(`eval/stats.py`) -> the result `python -m eval TASK` writes. Language tasks give backbones that take
no language the task's text through the frozen `LanguagePathway` (paper l.972).
"""
from __future__ import annotations

import time
from collections.abc import Callable, Sequence
from dataclasses import asdict, dataclass

from . import stats
from .baselines import Baseline
from .featurizer import LanguagePathway
from .seeds import map_seeds

SEED_STRIDE = 1000


@dataclass(frozen=True)
class HeadTask:
    """A head task's own parts. `data` below is what `load` returns: it has `root`, `digest` (the
    content's sha256), `groups` (the resampled test items, in order) and `about` (a log phrase)."""
    name: str
    config: type                    # the task's options of the heads (a FitConfig)
    headline: dict[str, str]        # metric -> the key of a seed's "test" scores it is the mean of (a seed's
                                    # "counts" may add metrics: grasp's shift split; `closed_form` adds its own)
    load: Callable                  # (data folder, cache) -> data
    features: Callable              # (model, data, cfg, cache, pathway) -> (FeatureTable, cache path, hit, info)
    seed_inputs: Callable           # data -> what a seed's head needs besides the table (pickled to workers: keep it lean)
    train_seed: Callable            # (heads, table, *seed_inputs, cfg, seed) -> {"seed", "test", "counts", ...}
    baseline: Callable              # (name, data, cfg, seeds) -> the runs of a trivial baseline, as train_seed's
    details: Callable               # (data, cfg, pathway) -> the task's own entries of details.json (its "selection" rule too)
    describe: Callable              # a seed's run -> its log line
    oracle: Callable                # data folder -> the ground-truth featurizer (eval/oracle.py)
    baselines: Sequence[str]        # the trivial baselines' names (eval/baselines.py)
    language: bool = False          # the task has text: vision-only backbones get it through the pathway
    closed_form: Callable | None = None   # (table, data, cfg) -> {"counts", "details"}: a seedless probe, fitted once
    gated: tuple[str, ...] = ()     # the metrics calibrate's sensitivity gate checks, one per head (the first: the ladder's)
    blind: str = ""                 # the image-blind baseline constant features must match (eval/calibrate.py)


def seeds_of(cfg) -> list[int]:
    return [cfg.seed + SEED_STRIDE * s for s in range(cfg.seeds)]


def run(task: HeadTask, model, data_root, cfg=None, cache=None, log=print, workers: int = 1) -> dict:
    """Evaluate a featurizer (or a `Baseline`) on the dataset under `data_root`; head seeds train on
    `workers` processes (eval/seeds.py: the same bytes for any count)."""
    cfg, t0 = cfg or task.config(), time.perf_counter()
    data = task.load(data_root, cache)
    seeds, info, pathway, once = seeds_of(cfg), {}, None, None
    if isinstance(model, Baseline):
        runs, t_feat = task.baseline(model.name, data, cfg, seeds), t0
    else:
        if task.language and not model.accepts_language:
            pathway = LanguagePathway(cfg.language)
        table, path, hit, extra = task.features(model, data, cfg, cache, pathway)
        t_feat = time.perf_counter()
        log(f"{task.name}: {data.about}, features {tuple(table.tokens.shape)} "
            f"({'cached' if hit else 'computed'}: {path})")
        info = {"feature_cache": str(path), "feature_cache_hit": hit, "tokens": list(table.tokens.shape),
                "resolution": getattr(model, "resolution", None), **extra}
        heads = cfg.map_heads or model.n_heads
        runs = map_seeds(task.train_seed, [(s,) for s in seeds], workers,
                         shared=(heads, table, *task.seed_inputs(data), cfg))
        for r in runs:
            log(f"  seed {r['seed']}: {task.describe(r)}")
        if task.closed_form is not None:
            once = task.closed_form(table, data, cfg)
    counts = {name: ([r["counts"][name][0] for r in runs], [r["counts"][name][1] for r in runs])
              for name in runs[0]["counts"]}
    for name, (num, den) in (once or {}).get("counts", {}).items():
        counts[name] = ([num], [den])                  # one fit: its interval resamples test items only
    metrics = {name: stats.summarize(*c) for name, c in counts.items()}
    breakdown = {}          # a task's finer metrics (e.g. refer select per sentence type), as the headline's
    if runs and "breakdown_counts" in runs[0]:
        for name in runs[0]["breakdown_counts"]:
            c = ([r["breakdown_counts"][name][0] for r in runs], [r["breakdown_counts"][name][1] for r in runs])
            breakdown[name] = stats.summarize(*c)
    for r in runs:
        r.pop("counts")
        r.pop("breakdown_counts", None)
    t_end = time.perf_counter()
    log(f"{task.name} {model.name}: " + ", ".join(f"{k} {v['mean']} {v['ci95']}" for k, v in metrics.items()))
    return {
        "task": task.name, "model": model.name, "featurizer": model.identity, "metrics": metrics, "seeds": runs,
        "seed_t_interval": {name: stats.t_interval([r["test"].get(key) for r in runs])
                            for name, key in task.headline.items()},
        "collapsed": any(r.get("collapsed", False) for r in runs), "interval": stats.METHOD,
        "features": info, "config": asdict(cfg), **({"breakdown": breakdown} if breakdown else {}),
        **({"closed_form": once["details"]} if once else {}),
        "data": {"root": str(data.root), "sha256": data.digest},
        "items": {"groups": data.groups, "metrics": {name: {"num": c[0], "den": c[1]} for name, c in counts.items()}},
        "seconds": {"features": round(t_feat - t0, 2), "heads": round(t_end - t_feat, 2), "total": round(t_end - t0, 2)},
        **task.details(data, cfg, pathway),
    }
