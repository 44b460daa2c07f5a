"""Keyframe demonstrations and the training examples cut from them.

A demo is a scripted-expert trajectory from a seeded reset (``episode_seed(seed, k)``, as the control
demos; the scene's shared start for tasks in `scenes.SCENES`, so both tasks of a scene are shown
from the same layouts), cut into 3-6 waypoints by `extract_waypoints`, then replayed from the same
reset by the `WaypointController`. The featurizer's inputs are captured during that replay, at the reset and on
arrival at each waypoint: those are the states a rollout queries the policy in (the controller
arrives slower and up to its tolerance away from where the expert passed), so training and testing
see the same distribution. A candidate whose expert or whose replay fails is skipped. Only those few
frames are rendered: the control demos' `generate_demos` renders every step, ~90% of its time here.

Examples: query k = 0 .. max_keyframes-1 of each demo, in the state after waypoint k-1 (the reset for
k = 0), targets waypoint k; queries past a demo's last waypoint target "hold": the last waypoint
again, from the state on arrival there. Each query gets `per_query` instructions drawn from the task's
training instructions.
"""
from __future__ import annotations

import hashlib
from dataclasses import dataclass

import numpy as np
import torch

from eval.control import episode_seed
from eval.control.demos import expert_episode

from .scenes import reset
from .waypoints import Waypoint, WaypointController, extract_waypoints

HORIZON, TAIL_STEPS = 500, 10      # Meta-World's max_path_length; steps kept after the first success


@dataclass
class KeyframeDemo:
    task: str
    env_seed: int
    waypoints: list[Waypoint]
    inputs: list[torch.Tensor]      # featurizer input at the reset, then on arrival at each waypoint
    proprio: np.ndarray             # [len(waypoints) + 1, 4] obs[:4] at the same moments


def expert_trajectory(sim, env_seed: int, horizon: int = HORIZON) -> tuple[np.ndarray, np.ndarray] | None:
    """(observations [T, 39], actions [T, 4]) of the expert from the seeded reset, ending TAIL_STEPS
    after its first success; None if it does not succeed within `horizon`."""
    episode = expert_episode(sim, env_seed, horizon, TAIL_STEPS, reset=reset)
    return None if episode is None else (episode.observations, episode.actions)


def replay(sim, inputs, env_seed: int, waypoints: list[Waypoint], controller: WaypointController):
    """Drive the waypoints from the seeded reset: (inputs, proprio, success) at each arrival."""
    obs = reset(sim, env_seed)
    inputs.begin()
    seen, proprio, success = [inputs(sim.env.data, obs)], [obs[:4]], False
    for wp in waypoints:
        obs, infos = controller.run(sim.env, obs, wp)
        seen.append(inputs(sim.env.data, obs))
        proprio.append(obs[:4])
        success = success or any(i["success"] for i in infos)
    return seen, np.array(proprio), success


def keyframe_demos(sim, inputs, n: int, seed: int, controller: WaypointController) -> tuple[list[KeyframeDemo], int]:
    """n demos of `sim`'s task and how many candidate resets were skipped."""
    demos, k = [], 0
    while len(demos) < n:
        if k - len(demos) > max(5, n):
            raise RuntimeError(f"{sim.task}: {k - len(demos)} of {k} candidate demos failed")
        env_seed = episode_seed(seed, k)
        k += 1
        traj = expert_trajectory(sim, env_seed)
        if traj is None:
            continue
        waypoints = extract_waypoints(traj[1], traj[0])
        seen, proprio, success = replay(sim, inputs, env_seed, waypoints, controller)
        if success:
            demos.append(KeyframeDemo(sim.task, env_seed, waypoints, seen, proprio))
    return demos, k - n


@dataclass
class Examples:
    item: torch.Tensor          # [E] long: row of the featurizer input in `inputs`
    text: list[str]             # [E] instruction
    proprio: torch.Tensor       # [E, 4] at the query
    k: torch.Tensor             # [E] long: query index
    xyz: torch.Tensor           # [E, 3] target waypoint
    gripper: torch.Tensor       # [E] target gripper command
    inputs: list[torch.Tensor]  # the distinct featurizer inputs

    def __len__(self) -> int:
        return len(self.item)

    def digest(self) -> str:
        """sha256 of everything the features depend on: inputs, their order and the instructions."""
        h = hashlib.sha256()
        for x in self.inputs:
            h.update(x.numpy().tobytes())
        h.update(self.item.numpy().tobytes())
        h.update("\n".join(self.text).encode())
        return h.hexdigest()


def examples(demos: list[KeyframeDemo], train_texts: dict[str, tuple[str, ...]], max_keyframes: int,
             per_query: int, rng: np.random.Generator) -> Examples:
    inputs, rows = [], []
    for d in demos:
        base, last = len(inputs), len(d.waypoints)
        inputs.extend(d.inputs)
        for k in range(max_keyframes):
            at, wp = min(k, last), d.waypoints[min(k, last - 1)]
            for text in rng.choice(train_texts[d.task], size=per_query, replace=False):
                rows.append((base + at, str(text), d.proprio[at], k, wp.xyz, wp.gripper))
    item, text, proprio, k, xyz, gripper = zip(*rows)
    f32 = lambda x: torch.tensor(np.array(x), dtype=torch.float32)  # noqa: E731
    return Examples(torch.tensor(item), list(text), f32(proprio), torch.tensor(k), f32(xyz), f32(gripper), inputs)
