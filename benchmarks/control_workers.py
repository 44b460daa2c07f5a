"""Control policy seeds per second over worker processes (`python -m eval control --workers`), next to
the same runs in one process, in one run.

    python benchmarks/control_workers.py [--model random] [--seeds 4] [--workers 2] [--episodes 8] [--repeats 1]

The sample profile's control setting (button-press-topdown / corner, 5 demos, 128 px, 800 steps
evaluated at 400 and 800) on a frozen random tiny ViT (or `--model`: a checkpoint, `oracle`), demos
and features cached in a temporary folder first. Interleaved repeats, medians; every curve must be
the same in both (each policy runs on one thread wherever it runs). Prints one JSON object.
"""
from __future__ import annotations

import argparse
import functools
import json
import os
import statistics
import sys
import tempfile
import time
from dataclasses import replace
from pathlib import Path

os.environ.setdefault("MUJOCO_GL", "egl")
REPO = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(REPO))

from eval.control.bc import ControlConfig, load_model, run  # noqa: E402
from eval.cli import profile_section  # noqa: E402


def untimed(result: dict) -> list:
    return [[{k: v for k, v in e.items() if k not in ("seconds", "ms_per_step")} for e in r["curve"]]
            for r in result["runs"]]


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--model", default="random")
    ap.add_argument("--seeds", type=int, default=4)
    ap.add_argument("--workers", type=int, default=2)
    ap.add_argument("--episodes", type=int, default=8)
    ap.add_argument("--repeats", type=int, default=1)
    args = ap.parse_args()
    cfg = replace(ControlConfig(**profile_section("sample", "control")), seeds=tuple(range(args.seeds)),
                  episodes=args.episodes)
    load = functools.partial(load_model, args.model, 0)
    model = load()
    times, results = {"one_process": [], "workers": []}, {}
    with tempfile.TemporaryDirectory() as cache:
        run(model, replace(cfg, seeds=(0,), steps=1, eval_every=1, episodes=1), cache=cache, log=lambda m: None)
        for _ in range(args.repeats):
            for name, workers in (("one_process", 1), ("workers", args.workers)):
                t0 = time.perf_counter()
                results[name] = run(model, cfg, cache=cache, log=lambda m: None, workers=workers, load=load)
                times[name].append(time.perf_counter() - t0)
    med = {k: statistics.median(v) for k, v in times.items()}
    print(json.dumps({
        "model": results["workers"]["featurizer"], "seeds": args.seeds, "workers": args.workers,
        "episodes": args.episodes, "steps": cfg.steps, "cpus": os.cpu_count(),
        "seconds": {k: round(v, 1) for k, v in med.items()},
        "seeds_per_minute": {k: round(60 * args.seeds / v, 2) for k, v in med.items()},
        "speedup": round(med["one_process"] / med["workers"], 2),
        "same_runs": untimed(results["workers"]) == untimed(results["one_process"]),
    }, indent=1))


if __name__ == "__main__":
    main()
