"""A DeepMind Control Suite task behind the control harness's env interface (eval/control/envs.py).

- Pixels: dm-control's own renderer (``physics.render``) at the evaluation resolution from camera
  0, with shadows, reflections and multisampling off before the first frame (as the kitchen env).
- Observation: the suite's state observation flattened in its own key order, ``velocity`` first:
  the policy's proprioception is that velocity prefix (``proprio_dim``), what one frame cannot show.
  CortexBench feeds DMC policies no proprioception and stacks 3 frames instead (eai-vc
  ``get_proprioception`` returns None for dmc); R3M has no DMC. Positions, targets and angles come
  from the pixels. ``state(obs)`` (the oracle's input) is the whole observation.
- Action repeat `ACTION_REPEAT`; ``step`` returns the mean reward of the repeated control steps, in
  [0, 1], so an episode's ``return`` is the sum of those over the horizon divided by the horizon.
- Seeding: ``reset(seed)`` reseeds the task's generator, so a seed is one initial state, the same
  bytes every time, with one simulator (and GL context) per env for every episode.
"""
from __future__ import annotations

import atexit

import numpy as np

from ..unavailable import EnvUnavailable
from . import ACTION_REPEAT, CAMERA_ID, EPISODE_STEPS, INSTALL, domain_and_task


_ORDERED = []


def _free_shared_display_contexts_first() -> None:
    """dm-control's EGL backend, on import, registers `eglTerminate` of the EGL display at exit
    (dm_control/_render/pyopengl/egl_renderer.py); that display is the one the contexts of
    pipeline/render.py (Meta-World renders in the same process) live on, and freeing them after it is
    terminated raises EGLError at exit. An exit hook registered after dm-control's runs before it."""
    if not _ORDERED:
        from pipeline import render
        atexit.register(render._free_gl_contexts)
        _ORDERED.append(True)


class DMCEnv:
    metric = "return"
    max_horizon = EPISODE_STEPS // ACTION_REPEAT

    def __init__(self, task: str, camera: str, resolution: int):
        try:
            from dm_control import suite
        except ImportError as e:
            raise EnvUnavailable(f"--env dmc:{task} needs dm-control, which is not installed: {INSTALL}") from e
        _free_shared_display_contexts_first()
        domain, name = domain_and_task(task)
        if (domain, name) not in suite.ALL_TASKS:
            known = ", ".join(f"{d}-{t}" for d, t in suite.BENCHMARKING[:8])
            raise ValueError(f"--env dmc:{task}: no such DeepMind Control task (e.g. {known}, ...)")
        self.task, self.camera, self.resolution = task, camera, resolution
        self.env = suite.load(domain, name, task_kwargs={"random": 0})
        self.physics = self.env.physics
        model = self.physics.model
        model.vis.quality.shadowsize, model.vis.quality.offsamples = 0, 0
        model.mat_reflectance[:] = 0
        spec = self.env.observation_spec()
        self.keys = ["velocity", *(k for k in spec if k != "velocity")]
        self.proprio_dim = int(np.prod(spec["velocity"].shape))
        self.action_dim = int(self.env.action_spec().shape[0])

    def _flat(self, observation) -> np.ndarray:
        return np.concatenate([np.asarray(observation[k], dtype=np.float64).ravel() for k in self.keys])

    def reset(self, seed: int) -> np.ndarray:
        self.env.task.random.seed(seed)
        return self._flat(self.env.reset().observation)

    def step(self, action: np.ndarray) -> tuple[np.ndarray, float]:
        reward = 0.0
        for _ in range(ACTION_REPEAT):
            ts = self.env.step(action)
            reward += ts.reward or 0.0
        return self._flat(ts.observation), float(reward) / ACTION_REPEAT

    def render(self) -> np.ndarray:
        return np.ascontiguousarray(self.physics.render(self.resolution, self.resolution, camera_id=CAMERA_ID))

    @staticmethod
    def state(obs: np.ndarray) -> np.ndarray:
        return obs

    def close(self) -> None:
        self.physics.free()         # the GL context and the native model (dm_env's close is a no-op)
