"""Shared scenes: pairs of tasks that start from one initial-state distribution, so only the
instruction says which task is asked (paper l.412: one scene, tasks differ by instruction).

Meta-World gives each task its own start (drawer-close begins with the drawer pulled out), so its
first frame names the task. A scene resets both of its tasks to the same state for an env seed:
same model XML, the same object placement drawn from the seed inside a range both envs accept, the
same articulated joint position, the same hand start. Each task keeps its own goal: the placement
goes in through Meta-World's own reset (a frozen ``_last_rand_vec``), so every env computes its own
``_target_pos`` from it, and the start-dependent values its reward reads are recomputed for the new
joint state (`_RESTART`). The first frames of the two tasks then render bit-identically (goal sites
are hidden by `pipeline.render`) and their ``data.qpos`` are equal.

- drawer: drawer-open / drawer-close (sawyer_drawer.xml) start with the drawer half open
  (slide -0.08 of its 0.16 m range): open must pull it to the stop, close must push it in.
- faucet: faucet-open / faucet-close (sawyer_faucet.xml) already start from the same handle angle;
  the base is placed in the intersection of the two envs' ranges.

Scripted experts from the shared state, 20 seeds ``episode_seed(0, k)``, k < 20, 500 steps:
drawer-open 20/20, drawer-close 20/20, faucet-open 20/20, faucet-close 20/20.
"""
from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

import mujoco
import numpy as np

from eval.control import reset_episode

SCENES: dict[str, tuple[str, str]] = {
    "drawer": ("drawer-open", "drawer-close"),
    "faucet": ("faucet-open", "faucet-close"),
}


@dataclass(frozen=True)
class _Setup:
    low: tuple[float, ...]                 # placement (Meta-World's rand_vec) range, shared by both tasks
    high: tuple[float, ...]
    joint: str | None = None               # articulated joint set to `position` after the reset
    position: float = 0.0


_SETUPS = {
    "drawer": _Setup((-0.1, 0.9, 0.0), (0.1, 0.9, 0.0), "goal_slidey", -0.08),
    "faucet": _Setup((-0.05, 0.8, 0.0), (0.05, 0.85, 0.0)),
}


def _drawer_close_restart(env) -> None:
    """drawer-close's in-place margin is measured from the handle's start, which its reset took at
    the fully open drawer."""
    env.obj_init_pos = env._get_pos_objects()


_RESTART: dict[str, Callable] = {"drawer-close": _drawer_close_restart}

_TASK_SCENE = {task: name for name, tasks in SCENES.items() for task in tasks}


def in_scene(task: str) -> bool:
    return task in _TASK_SCENE


def scene_of(task: str) -> str:
    if task not in _TASK_SCENE:
        raise ValueError(f"task {task!r} is in no shared scene; scenes: {SCENES}")
    return _TASK_SCENE[task]


def partners(task: str) -> tuple[str, ...]:
    """The other tasks of `task`'s scene."""
    return tuple(t for t in SCENES[scene_of(task)] if t != task)


def placement(scene: str, env_seed: int) -> np.ndarray:
    """The scene's object placement for `env_seed`, the same for every task of the scene."""
    setup = _SETUPS[scene]
    return np.random.default_rng(env_seed).uniform(setup.low, setup.high)


def reset_shared(sim, env_seed: int) -> np.ndarray:
    """Reset `sim` (a TaskSim of a task in SCENES) to its scene's shared start for `env_seed`; the
    observation, with this task's own goal."""
    name = scene_of(sim.task)
    setup, env = _SETUPS[name], sim.env
    frozen = env._freeze_rand_vec
    env._last_rand_vec, env._freeze_rand_vec = placement(name, env_seed), True
    try:
        env.seed(env_seed)              # for anything else a reset draws
        env.reset()
    finally:
        env._freeze_rand_vec = frozen
    if setup.joint is not None:
        env.data.joint(setup.joint).qpos = setup.position
        env.data.joint(setup.joint).qvel = 0.0
    env.data.qacc_warmstart[:] = 0.0    # the resets' extra forwards differ per task; the solver's warm start must not
    mujoco.mj_forward(env.model, env.data)
    if sim.task in _RESTART:
        _RESTART[sim.task](env)
    env._prev_obs = env._get_curr_obs_combined_no_goal()     # no motion before the first frame
    return env._get_obs().astype(np.float64)


def reset(sim, env_seed: int) -> np.ndarray:
    """The harness's reset: the shared start for tasks in a scene, Meta-World's own otherwise."""
    return reset_shared(sim, env_seed) if in_scene(sim.task) else reset_episode(sim, env_seed)
