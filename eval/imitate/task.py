"""Language-conditioned keyframe imitation: one waypoint policy for all tasks, trained on cached frozen
features of keyframe demos, evaluated in live rollouts with held-out instructions, on clean scenes
and on a distractor split.

Evaluation episode j of a task starts from the reset ``episode_seed(seed, EVAL_OFFSET + j)`` (demo
candidates use k < EVAL_OFFSET, so no layout is shared) with held-out instruction j mod 5. The
distractor split replays the same resets and instructions with the visuals of `sample_distractor`
(drawn from (seed, the task's index in TASKS, j)), so the two splits differ only in what the camera
sees.
"""
from __future__ import annotations

import contextlib
import time
from dataclasses import asdict, dataclass, field

import numpy as np
import torch

from eval.control import episode_seed, reset_episode

from ..features import features
from ..featurizer import LanguagePathway
from .data import Examples, examples, keyframe_demos
from .distractors import distracted, sample_distractor
from .inputs import Inputs, open_sim
from .policy import WaypointPolicy, waypoint_loss
from .rollout import LiveFeatures, episode
from .tasks import TASKS, load_instructions
from .waypoints import MAX_COUNT, WaypointController

EVAL_OFFSET = 1_000_000
PREPROCESSING = "imitate-v1"


@dataclass
class ImitateConfig:
    tasks: tuple[str, ...] = TASKS
    demos_per_task: int = 25
    episodes: int = 25                 # per task and split
    steps: int = 4000                  # Adam steps
    batch_size: int = 64
    lr: float = 1e-3
    per_query: int = 4                 # training instructions drawn per (demo, query)
    max_keyframes: int = MAX_COUNT
    resolution: int = 224
    camera: str = "corner4"
    seed: int = 0
    hidden: int = 256
    extractor: str = "map"
    max_width: int | None = None
    language: str = "minilm"           # the language pathway for backbones without language
    distractors: bool = True
    controller: dict = field(default_factory=dict)   # WaypointController options


def train(policy: WaypointPolicy, table, ex: Examples, cfg: ImitateConfig) -> list[float]:
    """Adam on random minibatches of the cached features; the loss of every step."""
    gen = torch.Generator().manual_seed(cfg.seed)
    delta, gripper = policy.targets(ex.proprio, ex.xyz, ex.gripper)
    opt = torch.optim.Adam(policy.parameters(), lr=cfg.lr)
    policy.train()
    losses = []
    for _ in range(cfg.steps):
        ids = torch.randint(len(ex), (min(cfg.batch_size, len(ex)),), generator=gen)
        vis, text = table.batch(ids)
        loss = waypoint_loss(policy(vis, text, ex.proprio[ids], ex.k[ids]), delta[ids], gripper[ids])
        opt.zero_grad(set_to_none=True)
        loss.backward()
        opt.step()
        losses.append(loss.item())
    return losses


def build(featurizer, ex: Examples, cfg: ImitateConfig, pathway, cache, log):
    """The cached feature table of the examples and a fresh policy sized for it."""
    if featurizer.accepts_language:     # one (input, instruction) pair per example
        n, index, texts = len(ex), range(len(ex)), None
        load_item = lambda i: (ex.inputs[ex.item[i]], ex.text[i])  # noqa: E731
    else:                               # each input once; instructions through the pathway
        n, index, texts = len(ex.inputs), ex.item.tolist(), ex.text
        load_item = lambda i: (ex.inputs[i], None)  # noqa: E731
    table, path, hit = features("imitate", featurizer, items=n, load_item=load_item, index=index, texts=texts,
                                data_digest=ex.digest(), pathway=pathway, cache=cache,
                                preprocessing=f"{PREPROCESSING}:{cfg.camera}:{cfg.resolution}")   # pairs: in the digest
    log(f"imitate: {len(ex)} examples, features {tuple(table.tokens.shape)} "
        f"({'cached' if hit else 'computed'}: {path})")
    torch.manual_seed(cfg.seed)
    policy = WaypointPolicy(table.dim, featurizer.n_heads, cfg.max_keyframes, ex.gripper.tolist(),
                            table.text_dim, cfg.hidden, cfg.extractor, cfg.max_width)
    policy.set_statistics(ex.proprio, ex.xyz - ex.proprio[:, :3])
    return table, policy, path, hit


def _summary(episodes: list[dict]) -> dict:
    return {"credit": float(np.mean([e["credit"] for e in episodes])),
            "success": float(np.mean([e["success"] for e in episodes]))}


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


def evaluate(featurizer, policy, pathway, task: str, heldout: tuple[str, ...], controller: WaypointController,
             cfg: ImitateConfig, log) -> dict[str, list[dict]]:
    """`cfg.episodes` episodes of `task` per split: split -> per-episode results."""
    splits = ("clean", "distractor") if cfg.distractors else ("clean",)
    out = {s: [] for s in splits}
    sim = open_sim(task, cfg.resolution)
    try:
        live = LiveFeatures(featurizer, Inputs(featurizer, sim.renderer, cfg.camera, cfg.resolution), pathway)
        for j in range(cfg.episodes):
            env_seed, instruction = episode_seed(cfg.seed, EVAL_OFFSET + j), heldout[j % len(heldout)]
            rng = np.random.default_rng([cfg.seed, TASKS.index(task), j])
            for split in splits:
                obs = reset_episode(sim, env_seed)
                changes = sample_distractor(sim.env.model, obs, rng) if split == "distractor" else None
                with distracted(sim.env.model, sim.renderer, changes) if changes else contextlib.nullcontext():
                    e = episode(sim, obs, policy, live, instruction, controller, cfg.max_keyframes)
                out[split].append({"env_seed": env_seed, "instruction": instruction, **e})
    finally:
        sim.close()
    log(f"  {task}: " + ", ".join(f"{s} credit {_summary(v)['credit']:.2f} success {_summary(v)['success']:.2f}"
                                  for s, v in out.items()))
    return out


def run(featurizer, cfg: ImitateConfig | None = None, cache=None, log=print) -> dict:
    cfg = cfg or ImitateConfig()
    t0 = time.perf_counter()
    texts = load_instructions(cfg.tasks)
    controller = WaypointController(**cfg.controller)
    pathway = None if featurizer.accepts_language else LanguagePathway(cfg.language)
    demos, skipped = collect(featurizer, controller, cfg)
    ex = examples(demos, {t: texts[t].train for t in cfg.tasks}, cfg.max_keyframes, cfg.per_query,
                  np.random.default_rng(cfg.seed))
    t_demos = time.perf_counter()
    table, policy, path, hit = build(featurizer, ex, cfg, pathway, cache, log)
    t_feat = time.perf_counter()
    losses = train(policy, table, ex, cfg)
    t_train = time.perf_counter()
    log(f"  {cfg.steps} steps: loss {np.mean(losses[:50]):.4f} -> {np.mean(losses[-50:]):.4f}")
    per_task = {task: evaluate(featurizer, policy, pathway, task, texts[task].heldout, controller, cfg, log)
                for task in cfg.tasks}
    t_end = time.perf_counter()
    summary = {s: {t: _summary(per_task[t][s]) for t in cfg.tasks} for s in per_task[cfg.tasks[0]]}
    return {
        "task": "imitate", "model": featurizer.name, "featurizer": featurizer.identity,
        "summary": {s: {"mean": {k: float(np.mean([v[k] for v in by.values()])) for k in ("credit", "success")},
                        "per_task": by} for s, by in summary.items()},
        "episodes": per_task,
        "train": {"examples": len(ex), "inputs": len(ex.inputs), "loss_first50": float(np.mean(losses[:50])),
                  "loss_last50": float(np.mean(losses[-50:])), "loss_every_100": losses[::100]},
        "demos": {"per_task": cfg.demos_per_task, "skipped_candidates": skipped,
                  "waypoints": {t: [len(d.waypoints) for d in demos if d.task == t] for t in cfg.tasks}},
        "language_pathway": None if pathway is None else pathway.identity,
        "config": asdict(cfg), "feature_cache": str(path), "feature_cache_hit": hit,
        "seconds": {"demos": round(t_demos - t0, 2), "features": round(t_feat - t_demos, 2),
                    "train": round(t_train - t_feat, 2), "evaluate": round(t_end - t_train, 2),
                    "total": round(t_end - t0, 2)},
    }
