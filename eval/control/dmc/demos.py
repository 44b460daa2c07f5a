"""Expert demos of a DMC task in R3M's pickle format, and the expert's own score.

Episode k starts from the reset seeded by ``episode_seed(seed, k)`` (the Meta-World demos' streams)
and runs the whole horizon: DMC tasks do not end, so every episode is kept and none is cut. Frames
are rendered as the episode runs (one camera), ``images[t]`` and ``observations[t]`` before
``actions[t]``, ``rewards[t]`` the step's reward in [0, 1] (`env`). Same arguments, same bytes:
seeded resets, deterministic physics, the demos' fixed pickle protocol, atomic writes.
"""
from __future__ import annotations

from pathlib import Path

import numpy as np

from ... import stats
from ..demos import episode_seed, write_paths
from . import CAMERA
from .env import DMCEnv
from .experts import EXPERTS


def has_expert(task: str) -> bool:
    return task in EXPERTS


def expert_paths(task: str, n: int, seed: int, resolution: int, horizon: int, images: bool = True,
                 random: bool = False) -> list[dict]:
    """n expert episodes of `task` (`images=False`: no frames, for checking the expert alone;
    `random`: uniform random actions from the same resets instead, the floor an expert must beat)."""
    env = DMCEnv(task, CAMERA, resolution)
    try:
        if not 1 <= horizon <= env.max_horizon:
            raise ValueError(f"horizon {horizon} outside 1..{env.max_horizon}")
        return [_episode(env, task, episode_seed(seed, k), horizon, images, random) for k in range(n)]
    finally:
        env.close()


def _uniform(env: DMCEnv, env_seed: int):
    rng = np.random.default_rng(env_seed)
    return lambda obs: rng.uniform(-1.0, 1.0, env.action_dim)


def _episode(env: DMCEnv, task: str, env_seed: int, horizon: int, images: bool, random: bool) -> dict:
    obs = env.reset(env_seed)
    expert = _uniform(env, env_seed) if random else EXPERTS[task](env)
    observations, actions, rewards, frames = [], [], [], []
    for _ in range(horizon):
        if images:
            frames.append(env.render())
        action = np.clip(expert(obs), -1.0, 1.0).astype(np.float32)
        observations.append(obs)
        actions.append(action)
        obs, reward = env.step(action)
        rewards.append(reward)
    size = (0, env.resolution, env.resolution, 3)
    return {"observations": np.array(observations), "actions": np.array(actions), "rewards": np.array(rewards),
            "images": np.stack(frames) if images else np.zeros(size, np.uint8),
            "init_state": {"seed": env_seed}, "task": task, "camera": CAMERA}


def write_demos(root: str | Path, task: str, n: int, seed: int, resolution: int, horizon: int) -> Path:
    """`expert_paths` written as ``<root>/cam0/<task>.pickle``."""
    return write_paths(Path(root) / CAMERA / f"{task}.pickle", expert_paths(task, n, seed, resolution, horizon))


def returns(paths: list[dict]) -> list[float]:
    """Each path's return: its summed step rewards over its length (the harness's `return`)."""
    return [float(np.sum(p["rewards"]) / len(p["rewards"])) for p in paths]


def score(values: list[float]) -> dict:
    """{"mean", "ci95", "n"} over episodes, Student-t (each episode one independent reset)."""
    return stats.summarize_nested(np.asarray(values, dtype=np.float64)[:, None])
