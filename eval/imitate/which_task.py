"""Which task did an episode do: the instructed task's partial credit against its scene partners'
on the same trajectory.

In a shared scene (`scenes.py`) a policy that ignores the instruction can still earn credit, by
doing the other task or half of both. ``which_task`` asks whether the episode did what was asked
rather than its partner: 1 if the instructed task's credit beats every partner's, 0.5 on a tie
(both 0 included), 0 otherwise; chance is 1 / (tasks in the scene).

A partner's credit needs the partner's per-step ``info`` for states its env never visited. `Shadow`
keeps a partner env reset to the same shared start and, after each step of the instructed env,
copies the physics state over (qpos, qvel, mocap, actuators; the two envs load one model XML, so
the state means the same in both) and calls the partner's own ``evaluate_state`` on its own
observation, exactly what its ``step`` would report had it been the one stepped.
"""
from __future__ import annotations

from collections.abc import Sequence

import mujoco
import numpy as np

from .credit import partial_credit, with_hand_to_obj

_STATE = ("qpos", "qvel", "act", "ctrl", "mocap_pos", "mocap_quat")


class Shadow:
    """A partner task's env that follows another env's states and reports its own infos."""

    def __init__(self, sim):
        self.sim, self.infos = sim, []

    def follow(self, source_env, action: np.ndarray) -> None:
        """Take `source_env`'s current state and record this task's info for it (after `action`)."""
        env = self.sim.env
        for name in _STATE:
            getattr(env.data, name)[:] = getattr(source_env.data, name)
        mujoco.mj_forward(env.model, env.data)
        space = env.sawyer_observation_space
        obs = np.clip(env._get_obs(), space.low, space.high)
        _, info = env.evaluate_state(obs, action)
        self.infos.append(with_hand_to_obj(info, obs))


class Scored:
    """The instructed env, stepped as usual, with ``hand_to_obj`` in each info (credit for some tasks
    needs it) and every partner `Shadow` following it."""

    def __init__(self, env, shadows: Sequence[Shadow] = ()):
        self.env, self.shadows = env, list(shadows)

    def step(self, action):
        obs, reward, terminated, truncated, info = self.env.step(action)
        for s in self.shadows:
            s.follow(self.env, action)
        return obs, reward, terminated, truncated, with_hand_to_obj(info, obs)


def credit_or_zero(infos: Sequence[dict], task: str) -> float:
    """The episode's partial credit under `task`; 0 for an episode without steps."""
    return partial_credit(infos, task).score if infos else 0.0


def which_task(own: float, others: Sequence[float]) -> float | None:
    """1 if `own` beats every partner's credit, 0.5 on a tie with the best of them, 0 otherwise;
    None for a task without partners (nothing to tell apart; not counted in the mean)."""
    if not others:
        return None
    best = max(others)
    return 1.0 if own > best else 0.5 if own == best else 0.0
