"""The simulators a BC policy is rolled out in, behind one small interface.

An env is made per (task, camera) and offers ``reset(seed) -> obs``, ``step(action) -> (obs,
success)``, ``render() -> uint8 [H, W, 3]`` from its camera (the same renderer the demos were made
with), ``proprio_dim`` (the state prefix R3M feeds the policy) and ``state(obs)`` (the true object
state, which the oracle uses as features).

- ``metaworld``: Meta-World v3 through `TaskSim`, reset exactly as the demos were (`reset_episode`),
  success = ``info["success"]``.
- ``kitchen``: gymnasium-robotics' FrankaKitchen-v1 with one subtask (``--tasks microwave``), for
  user-supplied R3M-format demos; there are no scripted experts. Its 59-d observation starts with
  the 9 joint positions R3M uses as proprioception; its object joints (qpos, qvel) are the state.
  Success = the subtask within the env's threshold at this step. gymnasium-robotics is optional.
  Observations are copied (the env hands out one shared buffer), and shadows, multisampling and
  reflections are off before the first render (0.59 s -> 0.04 s a 128 px frame in software GL).
- ``dmc:DOMAIN-TASK``: a DeepMind Control Suite task (`eval.control.dmc`), scored by ``return``
  rather than success; dm-control is optional.

Each env's ``metric`` names what ``step`` returns beside the observation and what an episode scores:
``success`` (the task's flag at this step) or ``return`` (this step's reward, in [0, 1]).
"""
from __future__ import annotations

import numpy as np

from pipeline.sample.rollout import TaskSim

from .demos import reset_episode
from .unavailable import EnvUnavailable  # noqa: F401  (re-exported: `eval.control.envs.EnvUnavailable`)

KITCHEN_INSTALL = "pip install gymnasium-robotics==1.4.2"




class MetaWorldEnv:
    metric = "success"
    proprio_dim = 4                       # hand xyz + gripper

    def __init__(self, task: str, camera: str, resolution: int):
        self.task, self.camera, self.resolution = task, camera, resolution
        self.sim = TaskSim(task, resolution, resolution)
        self.max_horizon = self.sim.env.max_path_length
        self.action_dim = int(self.sim.env.action_space.shape[0])

    def reset(self, seed: int) -> np.ndarray:
        return reset_episode(self.sim, seed)

    def step(self, action: np.ndarray) -> tuple[np.ndarray, bool]:
        obs, _, _, _, info = self.sim.env.step(action)
        return obs, bool(info["success"])

    def render(self) -> np.ndarray:
        return self.sim.renderer.render(self.sim.env.data, self.camera, self.resolution)

    @staticmethod
    def state(obs: np.ndarray) -> np.ndarray:
        """Both objects' position + quaternion (obs[4:18]) and the goal (obs[-3:]), per row."""
        return np.concatenate([obs[..., 4:18], obs[..., -3:]], -1)

    def close(self) -> None:
        self.sim.close()


class KitchenEnv:
    metric = "success"
    proprio_dim = 9                       # 7 arm joints + 2 fingers, as R3M's kitchen runs
    max_horizon = 280

    def __init__(self, task: str, camera: str, resolution: int):
        try:
            import gymnasium as gym
            import gymnasium_robotics
        except ImportError as e:
            raise EnvUnavailable(f"--env kitchen needs gymnasium-robotics, which is not installed: "
                                 f"{KITCHEN_INSTALL}") from e
        gym.register_envs(gymnasium_robotics)
        self.task, self.camera = task, camera
        self.env = gym.make("FrankaKitchen-v1", tasks_to_complete=[task], terminate_on_tasks_completed=False,
                            remove_task_when_completed=False, max_episode_steps=self.max_horizon,
                            render_mode="rgb_array", camera_name=None if camera == "default" else camera,
                            width=resolution, height=resolution,
                            disable_env_checker=True)     # it only warns about the buffer copied below
        model = self.env.unwrapped.model
        model.vis.quality.shadowsize, model.vis.quality.offsamples = 0, 0
        model.mat_reflectance[:] = 0
        self.action_dim = int(self.env.action_space.shape[0])

    def reset(self, seed: int) -> np.ndarray:
        obs, _ = self.env.reset(seed=seed)
        return obs["observation"].copy()

    def step(self, action: np.ndarray) -> tuple[np.ndarray, bool]:
        obs, _, _, _, info = self.env.step(action)
        return obs["observation"].copy(), self.task in info["step_task_completions"]

    def render(self) -> np.ndarray:
        return np.ascontiguousarray(self.env.render())

    @staticmethod
    def state(obs: np.ndarray) -> np.ndarray:
        return obs[..., 18:]

    def close(self) -> None:
        self.env.close()


ENVS = {"metaworld": MetaWorldEnv, "kitchen": KitchenEnv}


def make_env(kind: str, task: str, camera: str, resolution: int):
    from .dmc import is_dmc
    if is_dmc(kind):
        from .dmc.env import DMCEnv
        return DMCEnv(task, camera, resolution)
    if kind not in ENVS:
        raise ValueError(f"--env {kind}: unknown env; choose from {', '.join(sorted(ENVS))} or dmc:DOMAIN-TASK")
    return ENVS[kind](task, camera, resolution)
