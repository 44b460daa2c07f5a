"""Evaluating a BC policy: held-out seeded episodes, frames encoded on the fly, R3M's success.

Episode i of a run with seed s starts from the reset seeded by ``episode_seed(HELD_OUT + s, i)``, a
stream apart from the demos' ``episode_seed(demo_seed, k)``; any seed a demo was recorded from is
skipped anyway, so held-out layouts are never training layouts. Every evaluation of a run uses the
same episodes, so its curve moves only with the policy (R3M shifts its 50 seeds by one per epoch).

An episode succeeds when Meta-World's ``success`` flag first fires within the horizon, and it ends
`TAIL_STEPS` later, the rule the demos are cut by (`demos.py`), so a policy is scored on what its
training data showed. (R3M's code instead reads the flag at the horizon's last step.) Actions are the
policy's mean action, clipped to [-1, 1] as the demos' were.
"""
from __future__ import annotations

import time
from collections.abc import Collection

import numpy as np
import torch

from .demos import TAIL_STEPS, episode_seed

HELD_OUT = 1_000_000


def held_out_seeds(n: int, seed: int, exclude: Collection[int] = ()) -> list[int]:
    seeds, k = [], 0
    while len(seeds) < n:
        s = episode_seed(HELD_OUT + seed, k)
        k += 1
        if s not in exclude:
            seeds.append(s)
    return seeds


@torch.no_grad()
def rollout(env, frames, policy, env_seed: int, horizon: int) -> dict:
    """One episode; `policy` must be in eval mode."""
    obs = env.reset(env_seed)
    first = start_frame = None
    t = 0
    while t < (horizon if first is None else min(horizon, first + TAIL_STEPS)):
        frame = env.render() if frames.uses_images else None
        start_frame = frame if t == 0 else start_frame
        vis = frames.encode(frame, obs, start_frame)
        proprio = torch.as_tensor(obs[:env.proprio_dim], dtype=torch.float32)[None]
        action = policy(vis, proprio)[0].numpy().astype(np.float32)
        obs, success = env.step(np.clip(action, -1.0, 1.0))
        t += 1
        if success and first is None:
            first = t
    return {"seed": env_seed, "success": first is not None, "first_success_step": first, "steps": t}


def evaluate(env, frames, policy, seeds: list[int], horizon: int) -> dict:
    """Success rates over `seeds` (policy left in eval mode; the caller switches it back)."""
    policy.eval()
    start = time.perf_counter()
    episodes = [rollout(env, frames, policy, s, horizon) for s in seeds]
    seconds = time.perf_counter() - start
    return {"success": float(np.mean([e["success"] for e in episodes])),
            "seconds": round(seconds, 2), "ms_per_step": round(1000 * seconds / sum(e["steps"] for e in episodes), 2),
            "episodes": episodes}
