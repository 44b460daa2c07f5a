"""Embedded sample dataset: Meta-World expert clips in the exact 20BN Something-Something-v2 layout.

``generate(out, clips=240, seed=0, workers=2)`` renders clips of scripted Meta-World v3 experts with
headless MuJoCo, captions them with Sth-Sth templates and writes ``OUT/something-something-v2-*.json``
plus ``OUT/20bn-something-something-v2/<id>.webm`` (VP9, 12 fps, 240 px high), byte-identical for the
same (clips, seed) whatever `workers` is. It lets every later stage run end to end without the real
(licensed, 19 GB) release. ``tasks=`` / ``cameras=`` pick another task or camera set (`TASK_SETS`,
`CAMERA_SETS`: ``claims`` shares no task or camera with any evaluation).

MuJoCo picks its GL backend when it is first imported, so ``MUJOCO_GL`` defaults to ``egl`` here,
before anything imports it (``MUJOCO_GL=osmesa`` is the fallback where EGL is unavailable).
"""
import os

os.environ.setdefault("MUJOCO_GL", "egl")

from .captions import CAPTIONS  # noqa: E402
from .build import VIDEO_DIR, generate, listing_path  # noqa: E402
from .plan import CAMERA_SETS, CAMERAS, TASK_SETS, TASKS, coverage, plan_clips  # noqa: E402

__all__ = ["CAMERAS", "CAMERA_SETS", "CAPTIONS", "TASKS", "TASK_SETS", "VIDEO_DIR", "coverage", "generate",
           "listing_path", "plan_clips"]
