"""Discrete-time LQR on the simulator's own linearisation: central finite differences of MuJoCo's
step (any integrator, RK4 included, which `mujoco.mjd_transitionFD` refuses) from a goal state at
rest, the control held for one policy step's physics steps, then the Riccati solution (scipy). The
experts whose goal is an equilibrium (cart-pole upright, point mass at the target) use it, so no
dynamics are written by hand."""
from __future__ import annotations

import mujoco
import numpy as np
from scipy.linalg import solve_discrete_are

EPS = 1e-6


def held_transition(physics, qpos: np.ndarray, steps: int) -> tuple[np.ndarray, np.ndarray]:
    """(A, B) of x' = A x + B u over `steps` physics steps with u held, x = (qpos - `qpos`, qvel),
    linearised at rest at `qpos` with zero control (hinge and slide joints: qpos has nv entries).
    The physics state is restored after."""
    model, data = physics.model.ptr, physics.data.ptr
    nv, nu = model.nv, model.nu
    saved_state, saved_ctrl = physics.get_state().copy(), data.ctrl.copy()

    def after(x: np.ndarray, u: np.ndarray) -> np.ndarray:
        data.qpos[:], data.qvel[:], data.ctrl[:] = qpos + x[:nv], x[nv:], u
        data.act[:] = 0.0
        for _ in range(steps):
            mujoco.mj_step(model, data)
        return np.concatenate([data.qpos - qpos, data.qvel])

    def jacobian(f, size: int) -> np.ndarray:
        cols = []
        for i in range(size):
            e = np.zeros(size)
            e[i] = EPS
            cols.append((f(e) - f(-e)) / (2 * EPS))
        return np.stack(cols, 1)

    try:
        x0, u0 = np.zeros(2 * nv), np.zeros(nu)
        A = jacobian(lambda dx: after(x0 + dx, u0), 2 * nv)
        B = jacobian(lambda du: after(x0, u0 + du), nu)
    finally:
        physics.set_state(saved_state)
        data.ctrl[:] = saved_ctrl
        physics.forward()
    return A, B


def lqr_gain(A: np.ndarray, B: np.ndarray, state_cost: np.ndarray, control_cost: float) -> np.ndarray:
    """K of u = -K x minimising sum x'Qx + u'Ru."""
    R = control_cost * np.eye(B.shape[1])
    P = solve_discrete_are(A, B, state_cost, R)
    return np.linalg.solve(R + B.T @ P @ B, B.T @ P @ A)
