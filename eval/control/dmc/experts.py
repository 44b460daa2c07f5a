"""Analytic experts on the true physics, one per task they solve: each is made per episode from the
reset env (``EXPERTS[task](env)``) and maps the observation to an action in [-1, 1].

- reacher: Jacobian-transpose PD toward the target (MuJoCo's finger Jacobian, ``mj_jacGeom``).
- point_mass: LQR to the target at the origin (`lqr`, on the simulator's linearisation).
- cartpole balance: LQR at the upright pole over the centred cart.
- cartpole swingup: energy pumping (Astrom & Furuta 2000) until the pole is near upright, then the
  balance LQR; a weak centring term brings the cart back (the first swing runs it to the rail's end).

Their scores are measured, not assumed: `python -m eval verify-experts --env dmc:TASK` prints each
expert's return beside a random policy's, and every dmc control run records its demos' return.
"""
from __future__ import annotations

from collections.abc import Callable

import mujoco
import numpy as np

from . import ACTION_REPEAT
from .lqr import held_transition, lqr_gain

Expert = Callable[[np.ndarray], np.ndarray]


def reacher(env) -> Expert:
    physics = env.physics
    model, data = physics.model.ptr, physics.data.ptr
    finger = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_GEOM, "finger")
    jac = np.zeros((3, model.nv))
    gear = model.actuator_gear[:, 0]

    def act(obs: np.ndarray) -> np.ndarray:
        mujoco.mj_jacGeom(model, data, jac, None, finger)
        to_target = physics.named.data.geom_xpos["target"] - physics.named.data.geom_xpos["finger"]
        torque = jac.T @ (KP_REACHER * to_target) - KD_REACHER * data.qvel
        return np.clip(torque / gear, -1.0, 1.0)
    return act


KP_REACHER, KD_REACHER = 40.0, 0.05


def _lqr_expert(env, goal_qpos: np.ndarray, state_cost: np.ndarray, control_cost: float) -> Expert:
    physics = env.physics
    K = lqr_gain(*held_transition(physics, goal_qpos, ACTION_REPEAT * _substeps(env)), state_cost, control_cost)

    def act(obs: np.ndarray) -> np.ndarray:
        x = np.concatenate([physics.data.qpos - goal_qpos, physics.data.qvel])
        return np.clip(-K @ x, -1.0, 1.0)
    return act


def _substeps(env) -> int:
    return int(round(env.env.control_timestep() / env.physics.model.opt.timestep))


def point_mass(env) -> Expert:
    return _lqr_expert(env, np.zeros(2), np.diag([100.0, 100.0, 1.0, 1.0]), 0.1)


def cartpole_balance(env) -> Expert:
    return _lqr_expert(env, np.zeros(2), np.diag([10.0, 100.0, 1.0, 1.0]), 1.0)


def _wrapped(angle: float) -> float:
    return (angle + np.pi) % (2 * np.pi) - np.pi


def cartpole_swingup(env) -> Expert:
    physics = env.physics
    balance = cartpole_balance(env)
    model = physics.model
    pole = model.body("pole_1")
    mass, com = float(pole.mass[0]), float(np.linalg.norm(pole.ipos))
    inertia = float(pole.inertia[1]) + mass * com ** 2          # about the hinge
    gravity = -float(model.opt.gravity[2])

    def act(obs: np.ndarray) -> np.ndarray:
        x, theta = physics.data.qpos
        v, omega = physics.data.qvel
        theta = _wrapped(theta)
        if np.cos(theta) > CATCH_COSINE:
            data_qpos = physics.data.qpos.copy()
            physics.data.qpos[1] = theta                          # the LQR's angle, not 2 pi away
            action = balance(obs)
            physics.data.qpos[:] = data_qpos
            return action
        energy = 0.5 * inertia * omega ** 2 + mass * gravity * com * (np.cos(theta) - 1.0)   # 0 upright at rest
        pump = PUMP_GAIN * energy * np.sign(omega * np.cos(theta))
        return np.clip([pump - CENTRE_GAIN * x - CENTRE_DAMPING * v], -1.0, 1.0)
    return act


CATCH_COSINE, PUMP_GAIN, CENTRE_GAIN, CENTRE_DAMPING = 0.85, 2.0, 0.3, 0.3

EXPERTS: dict[str, Callable[[object], Expert]] = {
    "reacher-easy": reacher, "reacher-hard": reacher, "point_mass-easy": point_mass,
    "cartpole-balance": cartpole_balance, "cartpole-swingup": cartpole_swingup,
}
