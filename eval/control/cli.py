"""python -m eval control --model NAME_OR_PATH|oracle|random [--profile paper|sample] [options]

Single-task visuomotor control by behaviour cloning, R3M's protocol on Meta-World v3 (label the
numbers "Meta-World v3 proxy"): see eval/control/bc.py. `--profile paper` (default) is the paper's
setting (paper l.976): 5 tasks x 2 cameras x {5, 10, 25} demos x 3 seeds, 20k steps, 50 held-out
episodes of 500 steps every 5k steps at 256 px (90 runs of ~0.2 M rollout steps each: days per model
on this CPU, so cut --episodes/--seeds/--tasks there); `--eval-every 1000` is R3M's code. No
backbone gets language (paper l.389); `--language` gives language-taking backbones the task's
instruction, as an ablation. `--profile sample` runs in a few minutes (bc.py says what it cuts).
Any option given explicitly overrides the profile. Demos are read from (and, for Meta-World, written
to when missing) `--demos DIR` as <DIR>/<camera>/<task>.pickle; R3M's own pickles load the same way.
`--env kitchen` evaluates on gymnasium-robotics' FrankaKitchen-v1 (tasks such as microwave, cameras
default/left_cap/right_cap) from user-supplied demos; it needs gymnasium-robotics installed.
Writes <out>/metrics.json (`success`: each seed's best evaluation, and `final_success`, each as
{"mean", "ci95", "n"}), <out>/details.json (every run's curve, the config, seeds, the language
given), <out>/items.json (per-episode successes for paired comparisons) and timings.json. Exit
status 2 on missing simulators or unusable demos.
"""
from __future__ import annotations

import argparse
import json
import sys
from dataclasses import fields, replace
from pathlib import Path

import torch

from .. import stats
from ..results import write_results

LISTS = {"tasks": str, "cameras": str, "demos_per_task": int, "seeds": int}
SCALARS = {"steps": int, "eval_every": int, "episodes": int, "horizon": int, "resolution": int,
           "batch_size": int, "lr": float, "max_width": int, "demo_seed": int, "extractor": str}
HELP = {"tasks": "tasks to run (paper: R3M's five Meta-World tasks)",
        "cameras": "cameras to run (paper: corner corner4)",
        "demos_per_task": "demo counts, one run each (paper: 5 10 25)",
        "seeds": "run seeds: policy initialisation, minibatches, held-out episodes (paper: 0 1 2)",
        "steps": "BC training steps per run (paper: 20000)",
        "eval_every": "training steps between held-out evaluations (paper: 5000; R3M's code: 1000)",
        "episodes": "held-out episodes per evaluation (paper: 50)",
        "horizon": "most env steps per episode (paper: 500)",
        "resolution": "rendered frame side in px, demos included (paper: 256)",
        "batch_size": "BC minibatch size (paper: 32)",
        "lr": "Adam learning rate (paper: 1e-3)",
        "max_width": "cap on the MAP's width (paper: the backbone's; sample: 384)",
        "demo_seed": "seed of the demos' resets (default 0)",
        "extractor": "how the frozen tokens are pooled: map, mean or cls (default map)"}


def headline(result: dict) -> dict:
    """{"success": {"mean", "ci95", "n"}, "final_success": ...} over seeds x held-out episodes."""
    return {name: stats.summarize_values(m["values"]) for name, m in result["items"]["metrics"].items()}


def _model(name: str, seed: int):
    from ..featurizer import load_featurizer
    from .inputs import ORACLE
    return ORACLE if name == ORACLE else load_featurizer(name, seed)


def main(argv: list[str]) -> int:
    ap = argparse.ArgumentParser(prog="python -m eval control", description=__doc__,
                                 formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--model", required=True, help="model name or checkpoint folder, oracle or random")
    ap.add_argument("--profile", choices=("paper", "sample"), default="paper",
                    help="paper: the paper's setting; sample: a few minutes on a CPU (default %(default)s)")
    ap.add_argument("--env", choices=("metaworld", "kitchen"), default=None,
                    help="Meta-World v3 (default) or FrankaKitchen-v1 (user-supplied demos)")
    ap.add_argument("--demos", type=Path, default=None, help="demo folder (default: one in the cache)")
    ap.add_argument("--cache", type=Path, default=None, help="feature cache (default $VOLTRON_EVAL_CACHE "
                                                            "or ~/.cache/voltron-repro/eval)")
    ap.add_argument("--out", type=Path, default=None, help="default results/eval/control/<model name>")
    ap.add_argument("--threads", type=int, default=None, help="torch threads (default: torch's own)")
    ap.add_argument("--language", action="store_true", default=None,
                    help="give backbones that take language the task's instruction (an ablation)")
    for name, kind in LISTS.items():
        ap.add_argument(f"--{name.replace('_', '-')}", nargs="+", type=kind, help=HELP[name])
    for name, kind in SCALARS.items():
        ap.add_argument(f"--{name.replace('_', '-')}", type=kind, help=HELP[name])
    a = ap.parse_args(argv)
    if a.threads:
        torch.set_num_threads(a.threads)

    from .bc import ControlConfig, profile, run
    from .envs import EnvUnavailable
    cfg = profile(a.profile)
    given = {f.name: getattr(a, f.name) for f in fields(ControlConfig) if getattr(a, f.name, None) is not None}
    cfg = replace(cfg, **{k: tuple(v) if k in LISTS else v for k, v in given.items()})
    try:
        model = _model(a.model, cfg.seeds[0])
        result = run(model, cfg, demos=a.demos, cache=a.cache, log=lambda m: print(m, file=sys.stderr))
    except (EnvUnavailable, FileNotFoundError, ValueError) as e:
        print(f"error: {e}", file=sys.stderr)
        return 2
    result["profile"] = a.profile
    out = a.out or Path("results/eval/control") / str(result["model"])
    items = result.pop("items")
    result["metrics"] = metrics = headline({"items": items})
    print(json.dumps(write_results(out, result, metrics, extra={"items.json": items}), sort_keys=True))
    return 0
