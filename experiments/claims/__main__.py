"""python -m experiments.claims [--runs runs/claims] [--results results/claims/eval] [--baselines results/eval]
[--calibrations results/calibration] [--clips data/claims/clips] [--refer data/eval/refer]
[--out results/claims] [--header TEXT] [--params FILE | --init MODEL ...] [--tasks TASK ...]
[--probes [RUN ...]] [--batch N]: the claims experiment's verdicts, report and figures."""
from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

import yaml

from .catalog import Results
from .report import MODELS, PROBES, TASKS, build


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(prog="python -m experiments.claims", description=__doc__)
    ap.add_argument("--runs", type=Path, default=Results.runs,
                    help="the claims models' training runs (<runs>/<model>/csv/metrics.csv; default %(default)s)")
    ap.add_argument("--results", type=Path, default=Results.results,
                    help="the claims models' evaluation results (default %(default)s)")
    ap.add_argument("--baselines", type=Path, default=Results.baselines,
                    help="the root pipeline's evaluation results, for the baselines (default %(default)s)")
    ap.add_argument("--calibrations", type=Path, default=Results.calibrations,
                    help="the root pipeline's `eval calibrate` results, for each task's gate (default %(default)s)")
    ap.add_argument("--clips", type=Path, default=Results.clips,
                    help="the pretraining set's Sth-Sth listings, for what its captions say (default %(default)s)")
    ap.add_argument("--refer", type=Path, default=Results.refer,
                    help="the refer proxy, for its expressions' words (default %(default)s)")
    ap.add_argument("--out", type=Path, default=Path("results/claims"),
                    help="where to write claims.json, report.md and figures/ (default %(default)s)")
    ap.add_argument("--header", default="", help="text under the title (the command and commit that made it)")
    ap.add_argument("--init", nargs="*", default=list(MODELS), metavar="MODEL",
                    help="the models whose own random initialisation was evaluated (default: all eight)")
    ap.add_argument("--params", type=Path, help="read --init from this file's claims_eval.init (the experiment's params)")
    ap.add_argument("--tasks", nargs="+", default=list(TASKS), metavar="TASK",
                    help="the evaluations that ran; claims on the others are left out (default: all five)")
    ap.add_argument("--probes", nargs="*", default=list(PROBES), metavar="RUN",
                    help="the scaling probe's runs (`--probes` alone: none; default %(default)s)")
    ap.add_argument("--batch", type=int, default=16, help="the runs' batch size (default %(default)s)")
    a = ap.parse_args(argv)
    try:
        init = a.init if a.params is None else yaml.safe_load(a.params.read_text())["claims_eval"]["init"]
        claims = build(Results(a.runs, a.results, a.baselines, a.calibrations, a.clips, a.refer), a.out, a.header, tuple(init), tuple(a.tasks),
                       tuple(a.probes), a.batch)
    except (OSError, KeyError, TypeError, ValueError, json.JSONDecodeError, yaml.YAMLError) as e:
        print(f"error: {e}", file=sys.stderr)
        return 2
    print(json.dumps({c["id"]: c["verdict"] for c in claims}, indent=1))
    return 0


if __name__ == "__main__":
    sys.exit(main())
