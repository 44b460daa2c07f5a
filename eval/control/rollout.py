"""Evaluating a BC policy: held-out seeded episodes in lockstep waves, frames encoded on the fly in
one batch a step, R3M's success.

Episode i of a run with seed s starts from the reset seeded by ``episode_seed(HELD_OUT + s, i)``, a
stream apart from the demos' ``episode_seed(demo_seed, k)``; any seed a demo was recorded from is
skipped anyway, so held-out layouts are never training layouts. Every evaluation of a run uses the
same episodes, so its curve moves only with the policy (R3M shifts its 50 seeds by one per epoch).

An episode succeeds when Meta-World's ``success`` flag first fires within the horizon, and it ends
`TAIL_STEPS` later, the rule the demos are cut by (`demos.py`), so a policy is scored on what its
training data showed. (R3M's code instead reads the flag at the horizon's last step.) Envs whose
``metric`` is ``return`` (DMC: no success flag) run the whole horizon and score the sum of their
step rewards over the horizon. Actions are the policy's mean action, clipped to [-1, 1] as the
demos' were.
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
def rollouts(envs: list, frames, policy, env_seeds: list[int], horizon: int) -> list[dict]:
    """Episodes in waves of len(envs) run in lockstep: each step renders every running episode's
    frame, encodes them in one batch and runs the policy once (the batch is what makes many held-out
    episodes affordable: a tiny ViT encodes 16 frames at ~8 ms each, one at ~21 ms). `policy` must
    be in eval mode; the results depend on len(envs) only through the batched encoder's rounding."""
    out = []
    for w in range(0, len(env_seeds), len(envs)):
        wave = env_seeds[w:w + len(envs)]
        out += _wave(envs[:len(wave)], frames, policy, wave, horizon)
    return out


def _wave(envs: list, frames, policy, env_seeds: list[int], horizon: int) -> list[dict]:
    obs = [env.reset(s) for env, s in zip(envs, env_seeds)]
    n = len(envs)
    first, t, start, total = [None] * n, [0] * n, [None] * n, [0.0] * n
    returns = envs[0].metric == "return"

    def running(i: int) -> bool:
        return t[i] < (horizon if first[i] is None else min(horizon, first[i] + TAIL_STEPS))

    live = [i for i in range(n) if running(i)]
    while live:
        images = [envs[i].render() if frames.uses_images else None for i in live]
        for i, image in zip(live, images):
            start[i] = image if t[i] == 0 else start[i]
        vis = frames.encode_batch(images, np.stack([obs[i] for i in live]), [start[i] for i in live])
        proprio = torch.as_tensor(np.stack([obs[i][:envs[i].proprio_dim] for i in live]), dtype=torch.float32)
        actions = policy(vis, proprio).numpy().astype(np.float32)
        for i, action in zip(live, actions):
            obs[i], outcome = envs[i].step(np.clip(action, -1.0, 1.0))
            t[i] += 1
            if returns:
                total[i] += outcome
            elif outcome and first[i] is None:
                first[i] = t[i]
        live = [i for i in live if running(i)]
    if returns:
        return [{"seed": s, "return": total[i] / horizon, "steps": t[i]} for i, s in enumerate(env_seeds)]
    return [{"seed": s, "success": first[i] is not None, "first_success_step": first[i], "steps": t[i]}
            for i, s in enumerate(env_seeds)]


def evaluate(envs: list, frames, policy, seeds: list[int], horizon: int) -> dict:
    """The mean of the envs' metric (success rate, or return) over `seeds` (policy left in eval mode;
    the caller switches it back)."""
    policy.eval()
    start = time.perf_counter()
    episodes = rollouts(envs, frames, policy, seeds, horizon)
    seconds = time.perf_counter() - start
    metric = envs[0].metric
    return {metric: float(np.mean([e[metric] for e in episodes])),
            "seconds": round(seconds, 2), "ms_per_step": round(1000 * seconds / sum(e["steps"] for e in episodes), 2),
            "episodes": episodes}
