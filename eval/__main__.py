"""python -m eval <task> --model MODEL --data DIR [--out DIR] [options]

Tasks: grasp (ARC suction affordance), refer (OCID-Ref grounding); control, imitate and intent (the
simulated episodic evaluations), calibrate (a ladder of featurizers of known quality) and report
(every result in one table): `python -m eval <task> --help`.

MODEL is a model name in the checkpoint cache (see models.cache_dir), a checkpoint folder (e.g.
runs/v-cond/export), an authors' `.pt`, `package.module:factory` (a plug-in, eval/plugins.py),
`random` (a frozen random tiny network), `oracle` (ground-truth features) or a trivial baseline
(grasp: prior, chance; refer: mean-box, random-object, newest-object; eval/baselines.py).

Every run trains `--seeds` heads (default 5; `--seeds 1` is the reference's single run) and reports
each headline metric as {"mean", "ci95", "n"} (eval/stats.py). `--profile paper` (default) is the
reference protocol. `--profile sample` is the CPU setting for the proxy datasets; it differs from the
reference in: one validation fold for grasping (the reference: five); more epochs of smaller batches
and a higher grasp learning rate (the proxies are ~100x smaller than the real data); every backbone
fed 224 px (ResNet-50's sample recipe trains at 112); tokens z-scored by training statistics and
projected to one width (64) with 4 MAP heads, so heads have one capacity whatever the backbone; the
25-latent MAP started routed to its grid cells (eval/routing.py); refer boxes predicted as offsets
from the training mean box; bf16 autocast where the CPU does bf16 in hardware, fp32 elsewhere
(eval/precision.py). Any option given explicitly overrides the
profile. Writes <out>/metrics.json (headline numbers, for `dvc metrics show`), details.json (seeds,
folds, per-epoch history, config, data digest), items.json (per-image counts for intervals and
comparisons) and timings.json (seconds, cache hits: not tracked by DVC). Exit status 2 on malformed
input data or a model that cannot be loaded, with a one-line message.
"""
from __future__ import annotations

import argparse
import json
import sys
from dataclasses import fields, replace
from pathlib import Path

import torch

from .images import DataError
from .precision import CHOICES, resolve
from .results import write_results

SAMPLE_COMMON = {"width": 64, "map_heads": 4, "standardize": True, "precision": "auto", "resolution": 224}
PROFILES = {
    "grasp": {"paper": {}, "sample": {**SAMPLE_COMMON, "epochs": 10, "batch_size": 16, "lr": 3e-3, "folds": 1,
                                      "route": True}},
    "refer": {"paper": {}, "sample": {**SAMPLE_COMMON, "epochs": 4, "batch_size": 64, "box_norm": True}},
}
SUBCOMMANDS = {"control": "eval.control.cli", "imitate": "eval.imitate.cli", "intent": "eval.intent.cli",
               "calibrate": "eval.calibrate", "report": "eval.report"}


class ModelError(ValueError):
    """A --model that cannot be loaded; the message says why."""


def resolve_model(task: str, spec: str, data: Path, seed: int, resolution: int | None, interface: str):
    """The featurizer (or baseline) `spec` names for `task`."""
    from .baselines import Baseline, is_baseline
    from .featurizer import load_featurizer
    from .oracle import grasp_oracle, refer_oracle
    from .plugins import PluginError, is_plugin_spec, load_plugin
    if interface != "tokens" and (spec in ("oracle", "random") or is_baseline(task, spec) or is_plugin_spec(spec)):
        raise ModelError(f"--interface {interface} applies to R-R3M checkpoints, not to --model {spec}")
    if is_baseline(task, spec):
        return Baseline(spec)
    if spec == "oracle":
        if task == "grasp":
            from .grasp import data as arc
            return grasp_oracle(arc.load(data))
        from .refer import data as ocid
        return refer_oracle(ocid.load(data), ocid.load_image, ocid.box_to_224)
    if is_plugin_spec(spec):
        try:
            return load_plugin(spec)
        except PluginError as e:
            raise ModelError(str(e)) from None
    try:
        f = load_featurizer(spec, seed, resolution, interface)
    except (FileNotFoundError, ValueError, OSError) as e:
        raise ModelError(f"--model {spec}: {e}") from None
    return f


def add_task_options(p: argparse.ArgumentParser, task: str) -> None:
    p.add_argument("--profile", choices=("paper", "sample"), default="paper",
                   help="paper: the reference protocol; sample: the CPU setting for the proxies (default %(default)s)")
    p.add_argument("--cache", type=Path, default=None, help="feature cache (default $VOLTRON_EVAL_CACHE "
                                                            "or ~/.cache/voltron-repro/eval)")
    p.add_argument("--threads", type=int, default=None, help="torch threads (default: torch's own)")
    p.add_argument("--workers", type=int, default=1, help="processes training head seeds (same bytes for any count)")
    p.add_argument("--seeds", type=int, help="head seeds (default 5)")
    p.add_argument("--epochs", type=int, help="training epochs of each head (default: the profile's)")
    p.add_argument("--batch-size", type=int, help="head training batch size (default: the profile's)")
    p.add_argument("--lr", type=float, help="AdamW learning rate of the head (default: the profile's)")
    p.add_argument("--seed", type=int, help="the first head seed (default 7, the reference's)")
    p.add_argument("--extractor", choices=("map", "mean", "cls", "grid"),
                   help="how the frozen tokens are pooled (default map; grasp needs map or grid)")
    p.add_argument("--width", type=int, help="project tokens to this width before pooling (default: the backbone's)")
    p.add_argument("--map-heads", type=int, help="MAP heads (default: 2 x the backbone's)")
    p.add_argument("--standardize", action=argparse.BooleanOptionalAction, default=None,
                   help="z-score token dimensions by training statistics")
    p.add_argument("--precision", choices=CHOICES,
                   help="fp32, bf16 CPU autocast of backbone and head, or auto: bf16 where the CPU has "
                        "bf16 instructions (default: the profile's)")
    p.add_argument("--schedule", choices=("constant", "cosine"),
                   help="learning-rate schedule: constant (the reference) or cosine decay to 0 (default constant)")
    p.add_argument("--resolution", type=int, help="side the backbone is fed (default: the model's own)")
    p.add_argument("--interface", choices=("tokens", "released"), default="tokens",
                   help="R-R3M: patch tokens (default) or the released one mean-pooled vector per image")
    if task == "grasp":
        p.add_argument("--folds", type=int, help="cross-validation folds (default: the profile's; paper 5)")
        p.add_argument("--n-val", type=int, help="validation images per fold (default 170 if the split allows)")
        p.add_argument("--select-epoch", choices=("p99", "p95", "p90", "top1", "loss"),
                       help="validation metric that picks each fold's epoch (loss: lowest; default p99)")
        p.add_argument("--route", action=argparse.BooleanOptionalAction, default=None,
                       help="start the 25-latent MAP routed to its grid cells")
        p.add_argument("--reference-compat", action="store_true", default=None,
                       help="the authors' softmax axis and blur in the metric")
    else:
        p.add_argument("--language", help="language pathway for vision-only backbones (default minilm)")
        p.add_argument("--fusion", choices=("concat", "tokens"),
                       help="vision-only backbones: sentence vector after pooling (paper) or text tokens before")
        p.add_argument("--box-norm", action=argparse.BooleanOptionalAction, default=None,
                       help="predict boxes as offsets from the training mean box")


def task_config(task: str, a: argparse.Namespace):
    if task == "grasp":
        from .grasp.task import GraspConfig as Config
    else:
        from .refer.task import ReferConfig as Config
    profile = dict(PROFILES[task][a.profile])
    resolution = a.resolution if a.resolution is not None else profile.pop("resolution", None)
    profile.pop("resolution", None)
    cfg = replace(Config(), **profile)
    cfg = replace(cfg, **{f.name: getattr(a, f.name) for f in fields(Config) if getattr(a, f.name, None) is not None})
    cfg = replace(cfg, precision=resolve(cfg.precision))
    if cfg.seeds < 1 or a.workers < 1:
        raise ModelError(f"--seeds and --workers must be >= 1, got {cfg.seeds} and {a.workers}")
    if task == "grasp" and cfg.extractor in ("mean", "cls"):
        raise ModelError(f"--extractor {cfg.extractor} pools to one vector; the grasp head needs 25 latents "
                         "(map or grid)")
    return cfg, resolution


def main(argv: list[str] | None = None) -> int:
    argv = sys.argv[1:] if argv is None else argv
    if argv and argv[0] in SUBCOMMANDS:           # these parse their own options
        import importlib
        return importlib.import_module(SUBCOMMANDS[argv[0]]).main(argv[1:])
    ap = argparse.ArgumentParser(prog="python -m eval", description=__doc__,
                                 formatter_class=argparse.RawDescriptionHelpFormatter)
    sub = ap.add_subparsers(dest="task", required=True)
    for task in SUBCOMMANDS:
        sub.add_parser(task, help=f"see python -m eval {task} --help")
    for task in ("grasp", "refer"):
        p = sub.add_parser(task)
        p.add_argument("--model", required=True,
                       help="model name, checkpoint folder, .pt, package.module:factory, random, oracle or a baseline")
        p.add_argument("--data", type=Path, required=True,
                       help="ARC-layout (grasp) or OCID-Ref-layout (refer) dataset folder")
        p.add_argument("--out", type=Path, default=None, help="default results/eval/<task>/<model name>")
        add_task_options(p, task)
    a = ap.parse_args(argv)
    if a.threads:
        torch.set_num_threads(a.threads)
    try:
        cfg, resolution = task_config(a.task, a)
        model = resolve_model(a.task, a.model, a.data, cfg.seed, resolution, a.interface)
        result = run_task(a.task, model, a.data, cfg, a.cache, workers=a.workers)
    except (DataError, ModelError) as e:
        print(f"error: {e}", file=sys.stderr)
        return 2
    result["profile"] = a.profile
    out = a.out or Path("results/eval") / a.task / model.name.replace(":", "-").replace("/", "-")
    print(json.dumps(save(out, result), sort_keys=True))
    return 0


def run_task(task: str, model, data: Path, cfg, cache, log=None, workers: int = 1) -> dict:
    log = log or (lambda m: print(m, file=sys.stderr))
    if task == "grasp":
        from .grasp.task import run
    else:
        from .refer.task import run
    from .plugins import is_plugin_spec
    try:
        return run(model, data, cfg, cache=cache, log=log, workers=workers)
    except ValueError as e:                      # a plug-in that misbehaves on the real images
        if isinstance(e, DataError) or not is_plugin_spec(model.name):
            raise
        raise ModelError(f"--model {model.name}: {e}") from None


def save(out: Path, result: dict) -> dict:
    """Write a grasp / refer result: metrics.json, details.json, items.json (and timings.json)."""
    items = result.pop("items")
    return write_results(out, result, result["metrics"], extra={"items.json": items})


if __name__ == "__main__":
    sys.exit(main())
