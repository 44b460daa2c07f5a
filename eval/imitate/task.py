"""Language-conditioned keyframe imitation: waypoint policies for all tasks, trained on cached frozen
features of keyframe demos, evaluated in live rollouts with held-out instructions, on clean scenes
and on a distractor split.

Demos, training examples and evaluation episodes are fixed by `cfg.seed`, so every run of every
model meets the same episodes in the same order; `cfg.seeds` are the policy seeds (initialisation
and minibatches), each trained on the one shared feature table. Evaluation episode j of a task
starts from ``episode_seed(seed, EVAL_OFFSET + j)`` (demo candidates use k < EVAL_OFFSET, so no
layout is shared; tasks of one scene share theirs, `scenes.py`) with held-out instruction j mod 5.
The distractor split replays the same resets and instructions with the visuals of
`sample_distractor`, drawn from (seed, the task's scene, j), so the two splits differ only in what
the camera sees and the two tasks of a scene see the same distractors.

`language_blind` is the language ablation: every instruction, in training and evaluation, is
replaced by the empty string, both where the backbone takes language (V-Cond gets "") and in the
language pathway of vision-only backbones; the tasks of a scene then look identical to the policy.

`python -m eval imitate --model M` (a simulated stand-in for the paper's real-robot study, paper
l.412): scored with partial credit (0.25 per milestone); `which_task` says whether an episode did the
instructed task rather than its same-scene partner (chance 0.5; the oracle's is 1.0, a
language-blind run's 0.5 by construction). Writes metrics.json ({"credit", "success", "which_task",
"distractor_credit", "distractor_success"}, each {"mean", "ci95", "n" = seeds}), items.json
(per-episode values for paired comparisons), details.json and timings.json.
"""
from __future__ import annotations

import contextlib
import time
import zlib
from dataclasses import asdict, dataclass, field, replace
from pathlib import Path
from typing import Literal

import numpy as np
import torch

from eval.control import episode_seed

from .. import stats
from ..command import Command, UsageError
from ..driver import RunOptions, begin, finish, log, resolve
from ..features import features
from ..fit import random_batches, steps
from ..featurizer import LanguagePathway
from .data import Examples, examples, keyframe_demos
from .distractors import distracted, sample_distractor
from .inputs import Inputs, open_sim
from .policy import WaypointPolicy, waypoint_loss
from .rollout import LiveFeatures, episode
from .scenes import in_scene, partners, reset, scene_of
from .tasks import DEFAULT_TASKS, load_instructions
from .waypoints import MAX_COUNT, WaypointController
from .which_task import Shadow

EVAL_OFFSET = 1_000_000
PREPROCESSING = "imitate-v1"
METRICS = ("credit", "success", "which_task")    # per clean episode; credit and success also on distractors


@dataclass
class ImitateConfig:
    tasks: tuple[str, ...] = DEFAULT_TASKS   # tasks to run (default: the two shared scenes' four)
    demos_per_task: int = 25           # keyframe demos per task (paper: 25)
    episodes: int = 25                 # evaluation episodes per task and split (paper: 25)
    steps: int = 4000                  # Adam steps of policy training
    batch_size: int = 64               # training batch size
    lr: float = 1e-3                   # Adam learning rate
    per_query: int = 4                 # training instructions drawn per (demo, query)
    max_keyframes: int = MAX_COUNT     # most keyframe queries an episode (paper: 6)
    resolution: int = 224              # rendered frame side in px (the featurizer resizes to its own)
    camera: str = "corner4"            # Meta-World camera
    seed: int = 0                      # demos, examples, evaluation episodes, distractors
    seeds: tuple[int, ...] = (0, 1, 2)   # policy seeds: initialisation and minibatches
    hidden: int = 64                   # paper l.980: a 2-layer MLP with d = 64
    extractor: Literal["map", "mean", "cls"] = "map"   # how the frozen tokens are pooled
    max_width: int | None = None       # cap on the MAP's width (None: the backbone's)
    language: str = "minilm"           # the language pathway for backbones without language
    language_blind: bool = False       # every instruction replaced by "" (the language ablation)
    phase: bool = False                # ablation: the keyframe index one-hot in the policy input
    distractors: bool = True           # also evaluate the distractor split
    controller: dict = field(default_factory=dict, metadata={"option": False})   # WaypointController options


def train(policy: WaypointPolicy, table, ex: Examples, cfg: ImitateConfig, seed: int) -> list[float]:
    """Adam on random minibatches (drawn from `seed`) of the cached features; the loss of every step."""
    delta, gripper = policy.targets(ex.proprio, ex.xyz, ex.gripper)
    batches = random_batches(len(ex), min(cfg.batch_size, len(ex)), cfg.steps, torch.Generator().manual_seed(seed))
    loss_of = lambda ids: waypoint_loss(policy(*table.batch(ids), ex.proprio[ids], ex.k[ids]),  # noqa: E731
                                        delta[ids], gripper[ids])
    return list(steps(policy, torch.optim.Adam(policy.parameters(), lr=cfg.lr), batches, loss_of))


def extractor(featurizer, cfg: ImitateConfig) -> str:
    """The featurizer's own pooling where it names one (the state oracle: none), else `cfg.extractor`."""
    return getattr(featurizer, "extractor", cfg.extractor)


def new_policy(featurizer, table, ex: Examples, cfg: ImitateConfig, seed: int) -> WaypointPolicy:
    """A fresh policy sized for the table, initialised from `seed` (the global RNG left alone)."""
    with torch.random.fork_rng(devices=[]):
        torch.manual_seed(seed)
        policy = WaypointPolicy(table.dim, featurizer.n_heads, ex.gripper.tolist(), table.text_dim, cfg.hidden,
                                extractor(featurizer, cfg), cfg.max_width, cfg.max_keyframes if cfg.phase else 0)
    policy.set_statistics(ex.xyz - ex.proprio[:, :3])
    return policy


def build(featurizer, ex: Examples, cfg: ImitateConfig, pathway, cache, log):
    """The cached feature table of the examples."""
    if featurizer.accepts_language:     # one item per distinct (input, instruction) pair
        pairs = list(dict.fromkeys(zip(ex.item.tolist(), ex.text)))
        row = {p: i for i, p in enumerate(pairs)}
        n, index, texts = len(pairs), [row[p] for p in zip(ex.item.tolist(), ex.text)], None
        load_item = lambda i: (ex.inputs[pairs[i][0]], pairs[i][1])  # noqa: E731
    else:                               # each input once; instructions through the pathway
        n, index, texts = len(ex.inputs), ex.item.tolist(), ex.text
        load_item = lambda i: (ex.inputs[i], None)  # noqa: E731
    table, path, hit = features("imitate", featurizer, items=n, load_item=load_item, index=index, texts=texts,
                                data_digest=ex.digest(), pathway=pathway, cache=cache,
                                preprocessing=f"{PREPROCESSING}:{cfg.camera}:{cfg.resolution}")   # pairs: in the digest
    log(f"imitate: {len(ex)} examples, features {tuple(table.tokens.shape)} "
        f"({'cached' if hit else 'computed'}: {path})")
    return table, path, hit


def collect(featurizer, controller: WaypointController, cfg: ImitateConfig) -> tuple[list, dict[str, int]]:
    """Every task's keyframe demos and how many candidate resets each skipped."""
    demos, skipped = [], {}
    for task in cfg.tasks:
        sim = open_sim(task, cfg.resolution)
        try:
            got, skipped[task] = keyframe_demos(sim, Inputs(featurizer, sim.renderer, cfg.camera, cfg.resolution),
                                                cfg.demos_per_task, cfg.seed, controller)
        finally:
            sim.close()
        demos += got
    return demos, skipped


def _scene_key(task: str) -> int:
    """The distractor stream of a task's scene (a task in no scene is its own)."""
    return zlib.crc32((scene_of(task) if in_scene(task) else task).encode())


def _avoid(sims, observations) -> np.ndarray:
    """Every scene task's object and goal, in the scene's order: where the extra object must not stand."""
    return np.array([p for sim, obs in zip(sims, observations) for p in (obs[4:7], sim.env._target_pos)])


def evaluate(featurizer, policies, pathway, task: str, heldout: tuple[str, ...], controller: WaypointController,
             cfg: ImitateConfig, log) -> dict[str, list[dict]]:
    """`cfg.episodes` episodes of `task` per split, each run by every policy: split -> per-episode
    {"env_seed", "instruction", "given" (what the policy was told), "runs": one result per policy}."""
    splits = ("clean", "distractor") if cfg.distractors else ("clean",)
    out = {s: [] for s in splits}
    others = partners(task) if in_scene(task) else ()
    scene = sorted((task, *others))
    sims = {t: open_sim(t, cfg.resolution) for t in scene}
    sim = sims[task]
    try:
        live = LiveFeatures(featurizer, Inputs(featurizer, sim.renderer, cfg.camera, cfg.resolution), pathway)
        for j in range(cfg.episodes):
            env_seed, instruction = episode_seed(cfg.seed, EVAL_OFFSET + j), heldout[j % len(heldout)]
            given = "" if cfg.language_blind else instruction
            rng = np.random.default_rng([cfg.seed, _scene_key(task), j])
            avoid = _avoid([sims[t] for t in scene], [reset(sims[t], env_seed) for t in scene])
            for split in splits:
                changes = sample_distractor(sim.env.model, avoid, rng) if split == "distractor" else None
                runs = []
                for policy in policies:
                    obs = reset(sim, env_seed)
                    shadows = [Shadow(sims[t]) for t in others]
                    for s in shadows:
                        reset(s.sim, env_seed)
                    with distracted(sim.env.model, sim.renderer, changes) if changes else contextlib.nullcontext():
                        runs.append(episode(sim, obs, policy, live, given, controller, cfg.max_keyframes, shadows))
                out[split].append({"env_seed": env_seed, "instruction": instruction, "given": given, "runs": runs})
    finally:
        for s in sims.values():
            s.close()
    log(f"  {task}: " + ", ".join(f"{s} " + " ".join(f"{m} {_mean(_values(v, m))}" for m in METRICS)
                                  for s, v in out.items()))
    return out


def _values(episodes: list[dict], metric: str) -> np.ndarray:
    """[policies, episodes] of one metric (None -> NaN)."""
    return np.array([[np.nan if r[metric] is None else float(r[metric]) for r in e["runs"]] for e in episodes],
                    dtype=np.float64).T


def _mean(v: np.ndarray) -> float | None:
    return None if np.isnan(v).all() else round(float(np.nanmean(v)), 4)


def items(per_task: dict, tasks: tuple[str, ...]) -> dict:
    """Per-episode values for paired comparisons: groups "<task>/<episode>", in the same order in
    every run, and per metric [[value per group] per policy seed] (None where not defined)."""
    groups = [f"{t}/{j}" for t in tasks for j in range(len(per_task[t]["clean"]))]
    names = [(m, "clean", m) for m in METRICS]
    if "distractor" in per_task[tasks[0]]:
        names += [(f"distractor_{m}", "distractor", m) for m in ("credit", "success")]
    metrics = {}
    for name, split, m in names:
        v = np.concatenate([_values(per_task[t][split], m) for t in tasks], axis=1)
        metrics[name] = {"values": [[None if np.isnan(x) else float(x) for x in row] for row in v]}
    return {"groups": groups, "metrics": metrics}


def headline(got: dict) -> dict:
    """{metric: {"mean", "ci95", "n"}} over policy seeds x episodes (eval.stats.summarize_values)."""
    return {name: stats.summarize_values(np.array(m["values"], dtype=np.float64))
            for name, m in got["metrics"].items()}


def language_mode(featurizer, pathway, cfg: ImitateConfig) -> str:
    """"none" if nothing reads the instruction, else "blind" (the ablation) or "instruction"."""
    if pathway is None and not getattr(featurizer, "reads_language", featurizer.accepts_language):
        return "none"
    return "blind" if cfg.language_blind else "instruction"


def run(featurizer, cfg: ImitateConfig | None = None, cache=None, log=print) -> dict:
    cfg = cfg or ImitateConfig()
    if not cfg.seeds:
        raise ValueError("seeds: need at least one policy seed")
    t0 = time.perf_counter()
    texts = load_instructions(cfg.tasks)
    controller = WaypointController(**cfg.controller)
    pathway = None if featurizer.accepts_language else LanguagePathway(cfg.language)
    demos, skipped = collect(featurizer, controller, cfg)
    ex = examples(demos, {t: texts[t].train for t in cfg.tasks}, cfg.max_keyframes, cfg.per_query,
                  np.random.default_rng(cfg.seed))
    if cfg.language_blind:
        ex = replace(ex, text=[""] * len(ex))
    t_demos = time.perf_counter()
    table, path, hit = build(featurizer, ex, cfg, pathway, cache, log)
    t_feat = time.perf_counter()
    policies, losses = [], []
    for seed in cfg.seeds:
        policies.append(new_policy(featurizer, table, ex, cfg, seed))
        losses.append(train(policies[-1], table, ex, cfg, seed))
        log(f"  seed {seed}, {cfg.steps} steps: loss {np.mean(losses[-1][:50]):.4f} -> {np.mean(losses[-1][-50:]):.4f}")
    t_train = time.perf_counter()
    per_task = {task: evaluate(featurizer, policies, pathway, task, texts[task].heldout, controller, cfg, log)
                for task in cfg.tasks}
    t_end = time.perf_counter()
    got = items(per_task, cfg.tasks)
    metrics = headline(got)
    log(f"imitate {featurizer.name}: " + ", ".join(f"{k} {v['mean']} {v['ci95']}" for k, v in metrics.items()))
    return {
        "task": "imitate", "model": featurizer.name, "featurizer": featurizer.identity, "metrics": metrics,
        "language": language_mode(featurizer, pathway, cfg),
        "blind_model": featurizer.name if cfg.language_blind else None, "extractor": extractor(featurizer, cfg),
        "interval": stats.METHOD,
        "per_task": {t: {s: {m: _mean(_values(v, m)) for m in METRICS} for s, v in per_task[t].items()}
                     for t in cfg.tasks},
        "episodes": per_task, "items": got,
        "train": [{"seed": s, "examples": len(ex), "inputs": len(ex.inputs), "loss_first50": float(np.mean(l[:50])),
                   "loss_last50": float(np.mean(l[-50:])), "loss_every_100": l[::100]}
                  for s, l in zip(cfg.seeds, losses)],
        "demos": {"per_task": cfg.demos_per_task, "skipped_candidates": skipped,
                  "waypoints": {t: [len(d.waypoints) for d in demos if d.task == t] for t in cfg.tasks}},
        "language_pathway": None if pathway is None else pathway.identity,
        "config": asdict(cfg), "feature_cache": str(path), "feature_cache_hit": hit,
        "seconds": {"demos": round(t_demos - t0, 2), "features": round(t_feat - t_demos, 2),
                    "train": round(t_train - t_feat, 2), "evaluate": round(t_end - t_train, 2),
                    "total": round(t_end - t0, 2)},
    }


def main(opts: RunOptions, cfg: ImitateConfig) -> int:
    """`python -m eval imitate`: results under `--out` (default results/eval/imitate/<model>[-language-blind])."""
    from .inputs import StateOracle
    from .tasks import TASKS
    begin(opts)
    if unknown := set(cfg.tasks) - set(TASKS):
        raise UsageError(f"--tasks {' '.join(sorted(unknown))}: not a task (choose from {', '.join(TASKS)})")
    model = resolve(opts.model, cfg.seed, oracle=StateOracle)
    result = run(model, cfg, cache=opts.cache, log=log)
    result["profile"] = opts.profile
    out = opts.out or Path("results/eval/imitate") / (model.name + ("-language-blind" if cfg.language_blind else ""))
    items_ = result.pop("items")
    return finish(result, out, result["metrics"], items_, allow_nan=False)


COMMAND = Command(__doc__, (RunOptions, ImitateConfig), main)
