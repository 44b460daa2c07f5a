"""python -m eval calibrate <grasp|refer> --data DIR --out DIR [--noise 1 2 4] [--reuse DIR] [task options]

Runs a ladder of featurizers of known quality through a task exactly as models are run (same
profile, seeds, heads, intervals) and says what the task can detect at this size:

  oracle            ground-truth tokens (eval/oracle.py): the ceiling
  oracle+noise<s>   the same plus Gaussian noise of s x each dimension's std (eval/ladder.py)
  pixel-stats       per-patch colour statistics: informative, learning-free
  random            a frozen random tiny network
  constant          the same tokens for every image, no language: must score at the image-blind
                    level (grasp: the `prior` baseline, refer: `mean-box`, or `random-object` when
                    selecting), which runs alongside. Selecting, every head gets the candidates'
                    boxes, so constant features can learn a box prior: on the proxy 0.152 [0.147,
                    0.157] against a uniform pick's 0.135 [0.126, 0.145] (2 seeds), and the check
                    reads false, as it should (a blind-level check, not the sensitivity gate)
  position, noise   tokens without image content (one grid of position codes; a random code per
                    image), the sentence still reaching the head on refer

With `--reuse DIR`, the oracle and random rungs are read from DIR/<rung> (the baseline runs) when
they ran with the same configuration, cut to this run's seeds. Checks written to details.json: the noise ladder (oracle, then growing noise, then constant) is
monotone within its intervals (each rung's mean at most the previous rung's upper bound, and the
previous rung's mean at least this one's lower bound); constant overlaps the image-blind baseline;
pixel-stats is not below constant. The sensitivity gate, per gated metric (grasp: the PUP head's
Top-1 % and the probe's; refer: the protocol's headline): `sensitive` only when every informative rung
(oracle, pixel-stats) scores above every uninformative one (constant, position, noise) with disjoint
95 % intervals; a task whose gate fails cannot see a representation's value and is marked blind in the
report. `detectable` gives, from the rungs' bootstrap standard errors,
the smallest difference between two representations that a 5 % test detects with 80 % power at
this test size and seed count (eval/stats.py). calibration.png plots the headline metric against the
noise level with its intervals, the other rungs as bands. Exit status 2 on bad input.
"""
from __future__ import annotations

import json
import statistics
from dataclasses import dataclass
from pathlib import Path
from typing import Literal

import torch

from . import stats
from .command import Command
from .results import write_results

INFORMATIVE = ("oracle", "pixel-stats")
UNINFORMATIVE = ("constant", "position", "noise")


def head_task(name: str, cfg=None):
    """The calibrated task's protocol parts (eval/protocol.py), for refer those of `cfg.protocol`."""
    from importlib import import_module
    module = import_module(f"eval.{name}.task")
    return module.task_of(cfg) if hasattr(module, "task_of") else module.TASK


def ladder(task: str, data: Path, noise: list[float], seed: int, cfg=None):
    """[(rung name, noise level or None, featurizer)] in the expected order."""
    from .baselines import Baseline
    from .featurizer import random_featurizer
    from .ladder import NoiseTokens, NoisyFeaturizer, PositionOnly, constant
    from .plugins import load_plugin
    parts = head_task(task, cfg)
    oracle = parts.oracle(data)
    scale = torch.stack(list(oracle.lookup.values())).flatten(0, -2).std(0)
    rungs = [("oracle", 0.0, oracle)]
    rungs += [(f"oracle+noise{s:g}", s, NoisyFeaturizer(oracle, s, scale)) for s in noise]
    rungs += [("constant", None, constant()), ("position", None, PositionOnly()), ("noise", None, NoiseTokens()),
              ("pixel-stats", None, load_plugin("eval.ladder:pixel_stats")),
              ("random", None, random_featurizer(seed)), (parts.blind, None, Baseline(parts.blind))]
    return rungs


def reused(folder: Path | None, rung: str, cfg) -> dict | None:
    """The result of `rung` under `folder` (e.g. results/eval/grasp/oracle, as the baseline stages
    write it) cut to the first cfg.seeds head seeds, if it ran with this configuration and at least
    that many seeds (seed s is the same run whatever the seed count); else None."""
    from dataclasses import asdict
    if folder is None or not (folder / rung / "details.json").is_file() or not (folder / rung / "items.json").is_file():
        return None
    details = json.loads((folder / rung / "details.json").read_text())
    mine, theirs = asdict(cfg), dict(details.get("config", {}))
    if len(details.get("seeds", [])) < cfg.seeds or {**theirs, "seeds": cfg.seeds} != mine:
        return None
    items = json.loads((folder / rung / "items.json").read_text())
    k = cfg.seeds
    items["metrics"] = {m: {"num": v["num"][:k], "den": v["den"][:k]} for m, v in items["metrics"].items()}
    metrics = {m: stats.summarize(v["num"], v["den"]) for m, v in items["metrics"].items()}
    return {"metrics": metrics, "items": items, "collapsed": any(s.get("collapsed", False) for s in details["seeds"][:k]),
            "seconds": {"total": 0.0}, "reused": str(folder / rung)}


def gate(results: dict[str, dict], metric: str) -> dict:
    """Informative rungs above uninformative ones with disjoint intervals, and by how much."""
    inf = {n: results[n][metric] for n in INFORMATIVE if n in results and metric in results[n]}
    uninf = {n: results[n][metric] for n in UNINFORMATIVE if n in results and metric in results[n]}
    if not inf or not uninf:
        return {"sensitive": False, "reason": f"{metric}: missing rungs"}
    low, high = min(v["ci95"][0] for v in inf.values()), max(v["ci95"][1] for v in uninf.values())
    return {"sensitive": bool(low > high), "margin": round(low - high, 4),
            "informative": {n: v["mean"] for n, v in inf.items()}, "uninformative": {n: v["mean"] for n, v in uninf.items()}}


def checks(task: str, results: dict[str, dict], noise: list[float], cfg=None) -> dict:
    parts = head_task(task, cfg)
    metric = parts.gated[0]
    m = {name: r[metric] for name, r in results.items()}
    order = ["oracle"] + [f"oracle+noise{s:g}" for s in sorted(noise)] + ["constant"]
    violations = []
    for hi, lo in zip(order, order[1:]):
        if m[lo]["mean"] > m[hi]["ci95"][1] or m[hi]["mean"] < m[lo]["ci95"][0]:
            violations.append(f"{lo} ({m[lo]['mean']}) above {hi} ({m[hi]['mean']}) beyond their intervals")
    gates = {g: gate(results, g) for g in parts.gated}
    return {
        "metric": metric, "order": order, "monotone": not violations, "violations": violations,
        "sensitive": all(g["sensitive"] for g in gates.values()), "gate": gates,
        "constant_at_blind_level": stats.overlaps(m["constant"], m[parts.blind]),
        "pixel_stats_not_below_constant": m["pixel-stats"]["ci95"][1] >= m["constant"]["ci95"][0],
        "pixel_stats_above_constant": m["pixel-stats"]["ci95"][0] > m["constant"]["ci95"][1],
        "oracle_above_random": m["oracle"]["ci95"][0] > m["random"]["ci95"][1],
    }


@dataclass(kw_only=True)
class CalibrateOptions:
    task: Literal["grasp", "refer"]         # the task to calibrate
    data: Path                              # the task's dataset folder (ARC layout for grasp, OCID-Ref for refer)
    out: Path | None = None                 # default results/calibration/<task>
    noise: tuple[float, ...] = (1.0, 2.0, 4.0)   # noise levels, in standard deviations of each oracle dimension
    reuse: Path | None = None               # finished runs (e.g. results/eval/grasp) whose oracle / random to reuse when they ran alike
    cache: Path | None = None               # feature cache (default $VOLTRON_EVAL_CACHE or ~/.cache/voltron-repro/eval)
    threads: int | None = None              # torch threads (default: torch's own)
    workers: int = 1                        # processes training head seeds (the same bytes for any count)
    profile: str = "paper"                  # the calibrated task's profile (eval/profiles/), or a .yaml


def main(opts: CalibrateOptions, cfg) -> int:
    """`python -m eval calibrate grasp|refer`: every rung, checks, detectable difference, the figure."""
    import functools

    from .driver import begin, head_config, log, run_task
    from .protocol import run
    begin(opts)
    out = opts.out or Path("results/calibration") / opts.task
    cfg = head_config(opts.task, cfg, opts.workers)
    parts = head_task(opts.task, cfg)
    task_run = functools.partial(run, parts)
    results, rungs, items = {}, [], {}
    for name, level, featurizer in ladder(opts.task, opts.data, list(opts.noise), cfg.seed, cfg):
        r = reused(opts.reuse, name, cfg) if name in ("oracle", "random") else None
        log(f"calibrate {opts.task}: {name}" + (f" (reusing {r['reused']})" if r else ""))
        if r is None:
            r = run_task(task_run, featurizer, opts.data, cfg, opts.cache, log=lambda m: None, workers=opts.workers)
        results[name] = r["metrics"]
        items[name] = r["items"]
        se = {k: round(stats.standard_error(v["num"], v["den"]), 4) for k, v in r["items"]["metrics"].items()}
        rungs.append({"name": name, "noise": level, "featurizer": featurizer.identity, "metrics": r["metrics"],
                      "standard_error": se, "collapsed": r.get("collapsed", False),
                      "reused": r.get("reused") is not None, "seconds": r["seconds"]["total"]})
    metric = parts.gated[0]
    trained = [r for r in rungs if r["name"] != parts.blind]
    detectable = {}
    for g in parts.gated:
        se = statistics.median(r["standard_error"][g] for r in trained if g in r["standard_error"])
        detectable[g] = {"metric": g, "median_standard_error": round(se, 4),
                         "difference": round(stats.detectable_difference(se), 4), "alpha": 0.05, "power": 0.8,
                         "test_groups": len(next(iter(items.values()))["groups"])}
    result = {
        "task": opts.task, "profile": opts.profile, "protocol": getattr(cfg, "protocol", None), "data": str(opts.data),
        "seeds": cfg.seeds, "rungs": rungs, "checks": checks(opts.task, results, list(opts.noise), cfg),
        "interval": stats.METHOD, "detectable": detectable[metric], "detectable_by_metric": detectable,
    }
    write_results(out, result, {"checks": result["checks"], "detectable": result["detectable"],
                                "detectable_by_metric": detectable})
    from .report import calibration_figure
    calibration_figure(result, out / "calibration.png")
    c = result["checks"]
    margins = ", ".join(f"{g} margin {v.get('margin')}" for g, v in c["gate"].items())
    log(f"calibrate {opts.task}: sensitive {c['sensitive']} ({margins}), "
        f"monotone {c['monotone']}, constant at the blind level {c['constant_at_blind_level']}, "
        f"detectable difference {result['detectable']['difference']} ({metric})")
    return 0


def _options(argv: list[str]) -> tuple[tuple[type, ...], tuple[str, ...]]:
    """The calibrated task's config and profile section: `calibrate grasp` takes grasp's options,
    `calibrate refer` refer's."""
    task = next((a for a in argv if a in ("grasp", "refer")), "grasp")
    return (CalibrateOptions, head_task(task, None).config), (task,)


COMMAND = Command(__doc__, (CalibrateOptions,), main, positional=("task",), choose=_options)
