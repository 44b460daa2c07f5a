"""What every evaluation shares around its own protocol: the options of a run, resolving `--model` to
a featurizer or a trivial baseline, and writing the results where DVC reads them.

A task module (eval/grasp/task.py, ...) supplies its config dataclass, its oracle and trivial
baselines (resolved here, by `resolve`, for every task) and its protocol; the head tasks (grasp,
refer) run the one protocol of eval/protocol.py through `run_heads`. Every task ends in `finish`:
metrics.json / details.json / items.json / timings.json.
"""
from __future__ import annotations

import functools
import json
import sys
from dataclasses import dataclass, replace
from pathlib import Path
from typing import Literal

import torch

from .command import UsageError
from .images import DataError
from .precision import resolve as resolve_precision
from .results import write_results


@dataclass(kw_only=True)
class RunOptions:
    model: str                      # model name, checkpoint folder (runs/v-cond/export), .pt, package.module:factory, random or oracle
    out: Path | None = None         # results folder (default results/eval/<task>/<model name>)
    cache: Path | None = None       # feature cache (default $VOLTRON_EVAL_CACHE or ~/.cache/voltron-repro/eval)
    threads: int | None = None      # torch threads (default: torch's own)
    profile: str = "paper"          # paper: the reference protocol; sample: the CPU setting (eval/profiles/); or a .yaml


@dataclass(kw_only=True)
class HeadOptions(RunOptions):
    data: Path                      # the dataset folder: ARC layout (grasp), OCID-Ref layout (refer)
    workers: int = 1                # processes training head seeds (the same bytes for any count)
    resolution: int | None = None   # side the backbone is fed (default: the model's own)
    interface: Literal["tokens", "released"] = "tokens"   # R-R3M: patch tokens, or the released one mean-pooled vector


def log(message: str) -> None:
    print(message, file=sys.stderr)


def begin(opts: RunOptions) -> None:
    if opts.threads:
        torch.set_num_threads(opts.threads)


def featurizer(spec: str, seed: int, resolution: int | None = None, interface: str = "tokens"):
    """A checkpoint, a model name, a plug-in (`package.module:factory`) or `random` as a featurizer."""
    from .featurizer import load_featurizer
    from .plugins import PluginError, is_plugin_spec, load_plugin
    if is_plugin_spec(spec):
        try:
            return load_plugin(spec)
        except PluginError as e:
            raise UsageError(str(e)) from None
    try:
        return load_featurizer(spec, seed, resolution, interface)
    except (FileNotFoundError, ValueError, OSError) as e:
        raise UsageError(f"--model {spec}: {e}") from None


def resolve(spec: str, seed: int, oracle=None, baselines: dict | None = None, load=None):
    """`--model` as what a task runs: one of its trivial baselines (name -> factory of the seed), its
    ground-truth `oracle()`, else `load(spec, seed)` (default: a featurizer, `featurizer`)."""
    if spec in (baselines or {}):
        return baselines[spec](seed)
    if spec == "oracle" and oracle is not None:
        return oracle()
    return (load or featurizer)(spec, seed)


def head_model(task, opts: HeadOptions, seed: int):
    """The featurizer, oracle or trivial baseline (eval/baselines.py) `--model` names for a head task."""
    from .baselines import Baseline
    from .plugins import is_plugin_spec
    spec = opts.model
    if opts.interface != "tokens" and (spec in ("oracle", "random", *task.baselines) or is_plugin_spec(spec)):
        raise UsageError(f"--interface {opts.interface} applies to R-R3M checkpoints, not to --model {spec}")
    return resolve(spec, seed, lambda: task.oracle(opts.data), {n: lambda s, n=n: Baseline(n) for n in task.baselines},
                   lambda spec, seed: featurizer(spec, seed, opts.resolution, opts.interface))


def head_config(task: str, cfg, workers: int = 1):
    """`cfg` with its precision resolved for this CPU, checked."""
    cfg = replace(cfg, precision=resolve_precision(cfg.precision))
    if cfg.seeds < 1 or workers < 1:
        raise UsageError(f"--seeds and --workers must be >= 1, got {cfg.seeds} and {workers}")
    if task == "grasp" and cfg.extractor in ("mean", "cls"):
        raise UsageError(f"--extractor {cfg.extractor} pools to one vector; the grasp head needs 25 latents "
                         "(map or grid)")
    return cfg


def run_task(run, model, data: Path, cfg, cache, log=log, workers: int = 1) -> dict:
    """A head task's `run` (eval/protocol.py), a plug-in's failure on the real images reported as a
    usage error."""
    from .plugins import is_plugin_spec
    try:
        return run(model, data, cfg, cache=cache, log=log, workers=workers)
    except ValueError as e:
        if isinstance(e, DataError) or not is_plugin_spec(model.name):
            raise
        raise UsageError(f"--model {model.name}: {e}") from None


def run_heads(task, opts: HeadOptions, cfg) -> int:
    """`python -m eval grasp|refer`: the protocol run of `task` (eval/protocol.py), results under `--out`."""
    from .protocol import run
    begin(opts)
    cfg = head_config(task.name, cfg, opts.workers)
    model = head_model(task, opts, cfg.seed)
    result = run_task(functools.partial(run, task), model, opts.data, cfg, opts.cache, workers=opts.workers)
    result["profile"] = opts.profile
    return finish(result, opts.out or default_out(task.name, model.name), result["metrics"], result.pop("items"))


def default_out(task: str, name: str) -> Path:
    return Path("results/eval") / task / name.replace(":", "-").replace("/", "-")


def finish(result: dict, out: Path, metrics: dict, items: dict | None = None, allow_nan: bool = True) -> int:
    """Write details.json, metrics.json, items.json and timings.json under `out`; print the metrics."""
    extra = {"items.json": items} if items is not None else None
    print(json.dumps(write_results(out, result, metrics, allow_nan=allow_nan, extra=extra), sort_keys=True))
    return 0
