"""One clip's frames: a Meta-World v3 task played by its scripted expert, sampled at 12 fps.

Meta-World steps at 80 Hz (timestep 2.5 ms x frame_skip 5); frame k is the state after step
round(k * 80 / 12), frame 0 the state right after reset. A clip runs until the expert succeeds plus a
0.5 s tail, at least `MIN_FRAMES` long; an expert that has not succeeded after `MAX_SUCCESS_STEPS`
counts as failed and the clip is retried from a fresh reset.

Object positions come from Meta-World's own reset randomisation, but from a generator we seed per
clip (``seeded_rand_vec`` + ``env.seed``), not the fixed vector the goal-observable constructors
freeze, so every clip has its own layout and the same (seed, clip) always gets the same one.
"""
from __future__ import annotations

import warnings
from dataclasses import dataclass

import numpy as np

from ..render import CameraRenderer, image_x

FPS = 12
SIM_HZ = 80
TAIL_FRAMES = 6            # 0.5 s after success
MIN_FRAMES = 16
MAX_SUCCESS_STEPS = 240    # 3 s of expert time
MAX_ATTEMPTS = 5
DIRECTION_MIN_FRACTION = 0.08   # of the image width the object must cross for a left/right caption


def frame_step(k: int) -> int:
    """Env step whose state is frame k: round(k * SIM_HZ / FPS), in integers (ties never occur at 80/12)."""
    return (2 * k * SIM_HZ + FPS) // (2 * FPS)


def first_frame_at_or_after(step: int) -> int:
    return -(-step * FPS // SIM_HZ)


#: Experts whose class name does not follow their task's name.
POLICY_NAMES = {"peg-insert-side": "SawyerPegInsertionSideV3Policy"}


def policy_class_name(task: str) -> str:
    """'button-press-topdown' -> 'SawyerButtonPressTopdownV3Policy'."""
    return POLICY_NAMES.get(task) or "Sawyer" + "".join(w.capitalize() for w in task.split("-")) + "V3Policy"


class TaskSim:
    """A task's environment, expert and renderer, reused for every clip of that task in one process."""

    def __init__(self, task: str, height: int, max_width: int) -> None:
        import metaworld.policies
        from metaworld.env_dict import ALL_V3_ENVIRONMENTS_GOAL_OBSERVABLE

        self.task = task
        self.env = ALL_V3_ENVIRONMENTS_GOAL_OBSERVABLE[f"{task}-v3-goal-observable"](seed=0)
        self.env._freeze_rand_vec = False    # re-randomise on every reset ...
        self.env.seeded_rand_vec = True      # ... from env.np_random, which we seed per clip
        dt_hz = 1.0 / (self.env.model.opt.timestep * self.env.frame_skip)
        if round(dt_hz) != SIM_HZ:
            raise RuntimeError(f"{task}: env steps at {dt_hz:.1f} Hz, expected {SIM_HZ}")
        self.policy = getattr(metaworld.policies, policy_class_name(task))()
        self.renderer = CameraRenderer(self.env.model, height, max_width)

    def close(self) -> None:
        self.renderer.close()
        self.env.close()


@dataclass
class Recording:
    frames: list[np.ndarray]
    success_step: int
    attempts: int
    direction: str | None      # "left_to_right" / "right_to_left" across the image, or None


def record(sim: TaskSim, camera: str, width: int, rng: np.random.Generator) -> Recording:
    """Play the expert from seeded resets until one succeeds; return that attempt's frames."""
    sim.env.seed(int(rng.integers(2**31 - 1)))
    for attempt in range(1, MAX_ATTEMPTS + 1):
        with warnings.catch_warnings():   # the experts' "Constant(s) may be too high" is harmless
            warnings.filterwarnings("ignore", message=r"Constant\(s\) may be too high")
            got = _attempt(sim, camera, width)
        if got is not None:
            frames, success_step, start, end = got
            return Recording(frames, success_step, attempt, _direction(sim, camera, width, start, end))
    raise RuntimeError(f"{sim.task}: expert failed {MAX_ATTEMPTS} resets in a row")


def _attempt(sim: TaskSim, camera: str, width: int):
    env, data = sim.env, sim.env.data
    obs, _ = env.reset()
    start = obs[4:7].copy()                 # first object's position
    frames = [sim.renderer.render(data, camera, width)]
    success_step, n_frames, step = None, None, 0
    while n_frames is None or len(frames) < n_frames:
        if success_step is None and step >= MAX_SUCCESS_STEPS:
            return None
        obs, _, _, _, info = env.step(sim.policy.get_action(obs))
        step += 1
        if success_step is None and info["success"]:
            success_step = step
            n_frames = max(MIN_FRAMES, first_frame_at_or_after(step) + TAIL_FRAMES + 1)
        while frame_step(len(frames)) <= step and (n_frames is None or len(frames) < n_frames):
            frames.append(sim.renderer.render(data, camera, width))
    return frames, success_step, start, obs[4:7].copy()


def _direction(sim: TaskSim, camera: str, width: int, start: np.ndarray, end: np.ndarray) -> str | None:
    model, data, height = sim.env.model, sim.env.data, sim.renderer.height
    du = image_x(model, data, camera, width, height, end) - image_x(model, data, camera, width, height, start)
    if abs(du) < DIRECTION_MIN_FRACTION * width:
        return None
    return "left_to_right" if du > 0 else "right_to_left"
