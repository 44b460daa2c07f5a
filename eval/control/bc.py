"""The single-task visuomotor control protocol (R3M's BC, as the Voltron paper ran it), on cached features.

Per (task, camera): the first max(n) demos of ``<demos>/<camera>/<task>.pickle`` (R3M's layout; made
by the scripted experts with `write_demos` when absent, Meta-World only), every frame encoded once by
the frozen backbone (`inputs`), then per (n demos, seed) a fresh `BCPolicy` trained on the first n
demos' cached features: MSE to the expert action, Adam, minibatches drawn with replacement (R3M's
``np.random.choice``), evaluated every `eval_every` steps and at the last on held-out episodes
(`rollout`). The paper's protocol (paper l.976): 20k steps of batch 32, evaluated every 5,000 steps
on 50 held-out episodes, reporting the best evaluation; `eval_every=1000` is R3M's code. Held-out
episodes run `envs` at a time in lockstep, one batched encode a step (`rollout`; benchmarks/control_rollouts.py),
and the (n, seed) runs over `--workers` processes, each on one thread, the bytes the same for any
count (`eval.seeds`; benchmarks/control_workers.py). The run's
seed seeds the policy's initialisation, its minibatches and its held-out episodes. No backbone gets
language unless `language` is set (paper l.389; see `inputs`).

`success` is reported as R3M does, each seed's best evaluation, as a mean with a 95 % interval
(`eval.stats.summarize_nested`: each seed's held-out episodes are its own, so the interval is
Student-t over the per-seed means, n = seeds); `final_success` the same for the last evaluation. Differences from R3M: it re-encodes every
minibatch (the same features, a frozen encoder being deterministic), and counts steps in epochs of
floor(frames / 32) minibatches, evaluating at the end of an epoch that crosses a multiple of the
period, where here evaluations fall exactly on the multiples; every evaluation of a run uses the same
held-out episodes, and an episode succeeds as a demo is cut (see `rollout`). Success rates are
fractions, not percentages.

`python -m eval control --model M` (label the numbers "Meta-World v3 proxy"): the paper profile's
5 tasks x 2 cameras x 3 demo counts x 3 seeds take days per model on a CPU; `--profile sample` runs
in minutes. `--env kitchen` is gymnasium-robotics' FrankaKitchen-v1 (tasks such as microwave, cameras
default/left_cap/right_cap) from user-supplied demos; `--env dmc:DOMAIN-TASK` a DeepMind Control task
(`eval.control.dmc`: its own camera, analytic experts, scored by `return` and `final_return`, the
normalised episode return, with the demos' own `demo_return` beside them). Writes metrics.json (`success`, `final_success`:
{"mean", "ci95", "n"}), details.json (every run's curve, the config), items.json (per-episode
successes for paired comparisons) and timings.json; exit status 2 on missing simulators or unusable demos.
"""
from __future__ import annotations

import functools
import statistics
import time
from collections.abc import Callable
from dataclasses import asdict, dataclass
from pathlib import Path

import numpy as np
import torch
import torch.nn.functional as F

from .. import stats
from ..command import Command, UsageError
from ..driver import RunOptions, begin, default_out, finish, log, resolve
from ..features import FeatureTable, cache_root
from ..fit import random_batches, steps
from ..seeds import map_seeds
from .config import ControlConfig  # noqa: F401  (re-exported: `eval.control.bc.ControlConfig`)
from .demos import load_demos, write_demos
from .dmc import env_named, is_dmc
from .envs import make_env
from .inputs import ORACLE, frame_input
from .policy import BCPolicy
from .rollout import evaluate, held_out_seeds


@dataclass(kw_only=True)
class ControlOptions(RunOptions):
    demos: Path | None = None         # demo folder, <demos>/<camera>/<task>.pickle (default: one in the cache)
    workers: int = 1                  # processes running the (demo count, seed) policies (the same bytes for any count)


def demo_root(cfg: ControlConfig, demos: str | Path | None, cache=None) -> Path:
    """`demos`, or a cache folder named by everything the generated demos depend on."""
    if demos is not None:
        return Path(demos)
    env = cfg.env.replace(":", "-")
    return cache_root(cache) / "control-demos" / f"{env}-{cfg.resolution}px-h{cfg.horizon}-seed{cfg.demo_seed}"


def prepare_demos(cfg: ControlConfig, root: Path, task: str, camera: str, log=print) -> list[dict]:
    """The first max(n) demos of `task` from `camera`, generated (Meta-World, DMC) if the file is missing."""
    path = root / camera / f"{task}.pickle"
    n = max(cfg.demos_per_task)
    if not path.is_file():
        make = demo_maker(cfg, task)
        if make is None:
            raise FileNotFoundError(f"{path}: {cfg.env} has no scripted expert here; supply R3M-format demo "
                                    f"pickles as <demos>/<camera>/<task>.pickle with --demos")
        log(f"control: generating {n} {task} demos from {camera} into {root}")
        make(root, task, n, camera)
    paths = load_demos(path, n)
    size = paths[0]["images"].shape[1:3]
    if size != (cfg.resolution, cfg.resolution):
        raise ValueError(f"{path}: images are {size[1]}x{size[0]}, but rollouts render "
                         f"{cfg.resolution}x{cfg.resolution}; pass --resolution {size[0]} or other demos")
    return paths


def demo_maker(cfg: ControlConfig, task: str) -> Callable | None:
    """(root, task, n, camera) -> writes the expert's demos, or None where `task` has no expert here."""
    if cfg.env == "metaworld":
        return lambda root, task, n, camera: write_demos(root, task, n, [camera], cfg.demo_seed,
                                                         resolution=cfg.resolution, horizon=cfg.horizon)
    if is_dmc(cfg.env):
        from .dmc.demos import has_expert, write_demos as write_dmc_demos
        if has_expert(task):
            return lambda root, task, n, camera: write_dmc_demos(root, task, n, cfg.demo_seed, cfg.resolution,
                                                                 cfg.horizon)
    return None


def train_run(frames, envs: list, table, proprio: torch.Tensor, actions: torch.Tensor, n_frames: int,
              seed: int, cfg: ControlConfig, exclude: set[int], log=print) -> dict:
    """One policy trained on table rows [0, n_frames) and evaluated along the way."""
    torch.manual_seed(seed)
    policy = BCPolicy(frames.embed_dim, frames.n_heads, envs[0].proprio_dim, actions.shape[1], cfg.hidden,
                      cfg.max_width, cfg.extractor)
    opt = torch.optim.Adam(policy.parameters(), lr=cfg.lr)
    batches = random_batches(n_frames, cfg.batch_size, cfg.steps, torch.Generator().manual_seed(seed))
    loss_of = lambda ids: F.mse_loss(policy(table.batch(ids)[0], proprio[ids]), actions[ids])  # noqa: E731
    seeds = held_out_seeds(cfg.episodes, seed, exclude)
    metric = envs[0].metric
    curve, losses, t_train, t0 = [], [], 0.0, time.perf_counter()
    for step, loss in enumerate(steps(policy, opt, batches, loss_of), 1):
        losses.append(loss)
        if step % cfg.eval_every == 0 or step == cfg.steps:
            t_train += time.perf_counter() - t0
            result = evaluate(envs, frames, policy, seeds, cfg.horizon)
            curve.append({"step": step, "train_loss": statistics.fmean(losses), **result})
            log(f"    step {step}: loss {curve[-1]['train_loss']:.4f}, {metric} {result[metric]:.2f}, "
                f"{result['seconds']:.1f} s")
            losses, t0 = [], time.perf_counter()
    best = max(range(len(curve)), key=lambda i: curve[i][metric])    # the first of equal ones
    return {f"max_{metric}": curve[best][metric], f"final_{metric}": curve[-1][metric],
            "best_step": curve[best]["step"], "evaluation_seeds": seeds, "curve": curve,
            "seconds": {"train": round(t_train, 2), "evaluate": round(sum(e["seconds"] for e in curve), 2)}}


@dataclass
class Setting:
    """What every policy run of one (task, camera) reads: sent to each worker process once."""
    load: Callable[[], object]        # () -> the model (featurizer or ORACLE), rebuilt in a worker
    task: str
    camera: str
    cfg: ControlConfig
    example_obs: np.ndarray           # one observation (sizes the oracle's token)
    table: FeatureTable
    proprio: torch.Tensor
    actions: torch.Tensor
    exclude: set[int]                 # the demos' reset seeds, never held out

    @property
    def key(self) -> tuple:
        return self.cfg.env, self.task, self.camera, self.cfg.resolution


_live: dict[tuple, tuple] = {}        # this process's (frames, envs) per setting: made once, reused by every run


def _frames_and_envs(setting: Setting) -> tuple:
    if setting.key not in _live:      # a worker's first run of this setting (the parent registers its own)
        cfg = setting.cfg
        envs = [make_env(cfg.env, setting.task, setting.camera, cfg.resolution) for _ in range(min(cfg.envs, cfg.episodes))]
        _live[setting.key] = frame_input(setting.load(), setting.task, envs[0], setting.example_obs, cfg.language), envs
    return _live[setting.key]


def policy_run(setting: Setting, n_frames: int, seed: int) -> tuple[dict, list[str]]:
    """`train_run` of one (demo frames, seed) in this process, with its log lines."""
    frames, envs = _frames_and_envs(setting)
    lines: list[str] = []
    result = train_run(frames, envs, setting.table, setting.proprio, setting.actions, n_frames, seed, setting.cfg,
                       setting.exclude, lines.append)
    return result, lines


def load_model(spec: str, seed: int):
    """`--model` as control runs it (picklable, so a worker can rebuild it)."""
    return resolve(spec, seed, oracle=functools.partial(str, ORACLE))


def run(model, cfg: ControlConfig | None = None, demos: str | Path | None = None, cache=None,
        log: Callable[[str], None] = print, workers: int = 1, load: Callable[[], object] | None = None) -> dict:
    """`model`: a featurizer (`eval.featurizer`) or "oracle". Every (task, camera, n, seed) run, over
    `workers` processes, which rebuild the model with `load` (a picklable () -> model)."""
    cfg = cfg or ControlConfig()
    if not cfg.eval_every >= 1 or not cfg.steps >= 1 or not cfg.envs >= 1 or not all(n >= 1 for n in cfg.demos_per_task):
        raise ValueError("steps, eval_every, envs and every demo count must be >= 1")
    if workers < 1 or (workers > 1 and load is None):
        raise ValueError(f"workers must be >= 1 (got {workers}), and more than one needs a model loader")
    start, root, runs, tables = time.perf_counter(), demo_root(cfg, demos, cache), [], []
    for task in cfg.tasks:
        for camera in cfg.cameras:
            t0 = time.perf_counter()
            envs = [make_env(cfg.env, task, camera, cfg.resolution)]   # first: is the simulator installed?
            env = envs[0]
            setting = None
            try:
                envs += [make_env(cfg.env, task, camera, cfg.resolution) for _ in range(min(cfg.envs, cfg.episodes) - 1)]
                if cfg.horizon > env.max_horizon:
                    raise ValueError(f"horizon {cfg.horizon} exceeds {task}'s {env.max_horizon} steps")
                paths = prepare_demos(cfg, root, task, camera, log)
                t1 = time.perf_counter()
                frames = frame_input(model, task, env, paths[0]["observations"][0], cfg.language)
                table, cache_file, hit = frames.table(paths, cache)
                t2 = time.perf_counter()
                obs = np.concatenate([p["observations"] for p in paths])
                ends = np.cumsum([len(p["actions"]) for p in paths])
                setting = Setting(load, task, camera, cfg, paths[0]["observations"][0], table,
                                  torch.as_tensor(obs[:, :env.proprio_dim], dtype=torch.float32),
                                  torch.as_tensor(np.concatenate([p["actions"] for p in paths]), dtype=torch.float32),
                                  {int(p["init_state"]["seed"]) for p in paths if "init_state" in p})
                _live[setting.key] = frames, envs
                tables.append({"task": task, "camera": camera, "language": frames.language,
                               "frames": int(ends[-1]), "feature_cache": cache_file,
                               "feature_cache_hit": hit, "tokens": list(table.tokens.shape),
                               "seconds": {"demos": round(t1 - t0, 2), "features": round(t2 - t1, 2)},
                               **demo_score(env, paths, log)})
                log(f"control: {task} / {camera}: {len(paths)} demos, {ends[-1]} frames, features "
                    f"{tuple(table.tokens.shape)} ({'cached' if hit else 'computed'})")
                todo = [(n, seed) for n in cfg.demos_per_task for seed in cfg.seeds]
                done = iter(todo)

                def report(out, task=task, camera=camera):
                    n, seed = next(done)
                    log(f"  {task} / {camera}, {n} demos, seed {seed}")
                    for line in out[1]:
                        log(line)

                results = map_seeds(policy_run, [(int(ends[n - 1]), seed) for n, seed in todo], workers,
                                    shared=(setting,), each=report)
                runs += [{"task": task, "camera": camera, "n_demos": n, "seed": seed, "demo_frames": int(ends[n - 1]),
                          **result} for (n, seed), (result, _) in zip(todo, results)]
            finally:
                if setting is not None:
                    _live.pop(setting.key, None)
                for e in envs:
                    e.close()
    languages = {t["language"] for t in tables}
    metric = env.metric
    return {"task": "control", "env": cfg.env, "model": getattr(model, "name", model),
            "featurizer": getattr(model, "identity", model), "config": asdict(cfg), "demos": str(root),
            "language": "task-instruction" if languages - {None} else None,
            "runs": runs, "features": tables, "summary": summarize(runs, metric), "items": items(runs, metric),
            "seconds": {"total": round(time.perf_counter() - start, 2)}}


def demo_score(env, paths: list[dict], log=print) -> dict:
    """{"demo_return": the demos' own return over demos} where the env scores returns (the expert's
    score, printed beside the policy's), else {} (Meta-World's demos all succeed by construction)."""
    if env.metric != "return":
        return {}
    from .dmc.demos import returns, score
    summary = score(returns(paths))
    log(f"control: the demos' own return {summary['mean']} {summary['ci95']} (n = {summary['n']} demos)")
    return {"demo_return": summary}


def items(runs: list[dict], metric: str = "success") -> dict:
    """Per-episode values of `metric` [seeds, groups] of each seed's best and last evaluation; a group is one
    (task, camera, demo count, held-out episode index), in the same order for every model. Episode j
    of seed s is the same for every model, not for every seed (`design`: nested)."""
    settings = list(dict.fromkeys((r["task"], r["camera"], r["n_demos"]) for r in runs))
    seeds = list(dict.fromkeys(r["seed"] for r in runs))
    by = {(r["task"], r["camera"], r["n_demos"], r["seed"]): r for r in runs}

    def values(pick) -> list[list[float]]:
        return [[float(e[metric]) for t in settings for e in pick(by[(*t, s)])["episodes"]] for s in seeds]

    def best(r):
        return next(e for e in r["curve"] if e["step"] == r["best_step"])

    groups = [f"{t}/{c}/{n}/{j}" for t, c, n in settings for j in range(len(by[(t, c, n, seeds[0])]["curve"][0]["episodes"]))]
    return {"groups": groups, "seeds": seeds, "design": "nested",     # episode j differs by seed (rollout.py)
            "metrics": {metric: {"values": values(best)}, f"final_{metric}": {"values": values(lambda r: r["curve"][-1])}}}


def summarize(runs: list[dict], metric: str = "success") -> dict:
    """Means of each run's numbers: overall, per task, per demo count."""
    keys = (f"max_{metric}", f"final_{metric}")

    def mean(rs):
        return {k: statistics.fmean(r[k] for r in rs) for k in keys}

    evaluations = [e for r in runs for e in r["curve"]]
    return {"all": mean(runs),
            "per_task": {t: mean([r for r in runs if r["task"] == t]) for t in dict.fromkeys(r["task"] for r in runs)},
            "per_n_demos": {str(n): mean([r for r in runs if r["n_demos"] == n])
                            for n in dict.fromkeys(r["n_demos"] for r in runs)},
            "seconds_per_evaluation": statistics.fmean(e["seconds"] for e in evaluations),
            "ms_per_rollout_step": statistics.fmean(e["ms_per_step"] for e in evaluations)}


def main(opts: ControlOptions, cfg: ControlConfig) -> int:
    """`python -m eval control`: every run, results written under `--out`."""
    from .envs import EnvUnavailable
    begin(opts)
    try:
        load = functools.partial(load_model, opts.model, cfg.seeds[0])
        result = run(load(), cfg, demos=opts.demos, cache=opts.cache, log=log, workers=opts.workers, load=load)
    except (EnvUnavailable, FileNotFoundError, ValueError) as e:
        raise UsageError(str(e)) from None
    result["profile"] = opts.profile
    items_ = result.pop("items")
    result["metrics"] = metrics = {name: stats.summarize_nested(m["values"]) for name, m in items_["metrics"].items()}
    if is_dmc(cfg.env):                              # the expert's score beside the policy's
        metrics["demo_return"] = result["features"][0]["demo_return"]
        out = opts.out or default_out(f"control-dmc/{cfg.tasks[0]}", str(result["model"]))
    else:
        out = opts.out or Path("results/eval/control") / str(result["model"])
    return finish(result, out, metrics, items_)


def options(argv: list[str]) -> tuple[tuple[type, ...], tuple[str, ...]]:
    """ControlConfig, or for `--env dmc:...` `DMCControlConfig` (the task and camera from the env string)."""
    env = env_named(argv)
    if env is not None and is_dmc(env):
        from .dmc.config import DMCControlConfig
        return (ControlOptions, DMCControlConfig), ()
    return (ControlOptions, ControlConfig), ()


COMMAND = Command(__doc__, (ControlOptions, ControlConfig), main, choose=options)
