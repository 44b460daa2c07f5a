"""Single-task visuomotor control on Meta-World v3: R3M-format expert demos and an expert check.

``demos.py`` rolls out the scripted experts on seeded random resets and writes R3M's demo pickles
(``<root>/<camera>/<task>.pickle``) so the BC harness reads the same format as R3M's released data;
``verify.py`` (``python -m eval verify-experts``) prints the experts' success rates as JSON;
``bc.py`` runs R3M's behaviour-cloning protocol (``policy.py``, ``inputs.py``, ``envs.py``,
``rollout.py``; ``python -m eval control``).
"""
import os

os.environ.setdefault("MUJOCO_GL", "egl")   # before anything imports mujoco

from .demos import (  # noqa: E402
    DEFAULT_CAMERAS, DEFAULT_TASKS, episode_seed, generate_demos, load_demos, reset_episode,
    verify_experts, write_demos,
)

__all__ = ["DEFAULT_CAMERAS", "DEFAULT_TASKS", "episode_seed", "generate_demos", "load_demos",
           "reset_episode", "verify_experts", "write_demos"]
