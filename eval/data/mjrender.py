"""Headless MuJoCo rendering of RGB, metric depth and per-geom segmentation for the proxy datasets.

Set ``MUJOCO_GL=egl`` (or ``osmesa``) before importing MuJoCo; `eval.data` does it when unset. On a
software rasteriser the defaults are very slow, so shadows, reflections and multisampling are turned
off before the GL context is made (~35 ms instead of ~176 ms a frame), and every camera of a process
shares one GL context: a fresh context costs ~0.5 s of setup per scene, more than rendering it.

Camera conventions written to disk follow ARC / OpenCV: camera frame x right, y down, z forward;
`pose` is camera-to-world (4x4), `intrinsics` the 3x3 pinhole matrix of MuJoCo's ``fovy``.
"""
from __future__ import annotations

import math
import os
from dataclasses import dataclass

os.environ.setdefault("MUJOCO_GL", "egl")

import mujoco  # noqa: E402
import numpy as np  # noqa: E402

# MuJoCo cameras look along -z with y up; OpenCV cameras look along +z with y down.
_MJ_TO_CV = np.diag([1.0, -1.0, -1.0])


@dataclass
class Frame:
    rgb: np.ndarray        # [H, W, 3] uint8
    depth: np.ndarray      # [H, W] float32 metres along the optical axis
    geom: np.ndarray       # [H, W] int32 geom id per pixel, -1 = background


_CONTEXTS: dict[tuple[int, int, int], object] = {}


class _SharedContextRenderer(mujoco.Renderer):
    """`mujoco.Renderer` on its process's one GL context of this size (made on first use, freed at exit);
    only the model's own render context (`MjrContext`) is made and freed per renderer."""

    def __init__(self, model: mujoco.MjModel, height: int, width: int) -> None:
        from mujoco import gl_context
        key = (os.getpid(), width, height)
        if key not in _CONTEXTS:
            _CONTEXTS[key] = gl_context.GLContext(width, height)
        original, gl_context.GLContext = gl_context.GLContext, lambda w, h: _CONTEXTS[key]
        try:
            super().__init__(model, height=height, width=width)
        finally:
            gl_context.GLContext = original

    def close(self) -> None:
        if self._mjr_context is not None:
            self._gl_context.make_current()
            self._mjr_context.free()
        self._mjr_context = self._gl_context = None


class SceneCamera:
    """Renders one model from named cameras at a fixed size, cheaply, on CPU GL."""

    def __init__(self, model: mujoco.MjModel, width: int, height: int) -> None:
        model.vis.quality.shadowsize = 0
        model.vis.quality.offsamples = 0
        model.vis.global_.offwidth = max(model.vis.global_.offwidth, width)
        model.vis.global_.offheight = max(model.vis.global_.offheight, height)
        self.model, self.width, self.height = model, width, height
        self._r = _SharedContextRenderer(model, height=height, width=width)
        self._r.scene.flags[mujoco.mjtRndFlag.mjRND_SHADOW] = 0
        self._r.scene.flags[mujoco.mjtRndFlag.mjRND_REFLECTION] = 0
        self._option = mujoco.MjvOption()
        self._option.sitegroup[:] = 0
        self._option.frame = mujoco.mjtFrame.mjFRAME_NONE

    def render(self, data: mujoco.MjData, camera: str | int, depth: bool = True, segmentation: bool = True) -> Frame:
        r = self._r
        r.update_scene(data, camera=camera, scene_option=self._option)
        rgb = r.render().copy()
        d = g = None
        if depth:
            r.enable_depth_rendering()
            d = r.render().astype(np.float32)
            r.disable_depth_rendering()
        if segmentation:
            r.enable_segmentation_rendering()
            seg = r.render()
            r.disable_segmentation_rendering()
            g = np.where(seg[..., 1] == int(mujoco.mjtObj.mjOBJ_GEOM), seg[..., 0], -1).astype(np.int32)
        return Frame(rgb, d, g)

    def intrinsics(self, camera: str | int) -> np.ndarray:
        fovy = math.radians(float(self.model.cam(camera).fovy[0]))
        f = (self.height / 2) / math.tan(fovy / 2)
        return np.array([[f, 0, self.width / 2], [0, f, self.height / 2], [0, 0, 1]], dtype=np.float64)

    def pose(self, data: mujoco.MjData, camera: str | int) -> np.ndarray:
        """Camera-to-world 4x4 in the OpenCV camera convention."""
        T = np.eye(4)
        T[:3, :3] = data.cam(camera).xmat.reshape(3, 3) @ _MJ_TO_CV
        T[:3, 3] = data.cam(camera).xpos
        return T

    def close(self) -> None:
        self._r.close()

    def __enter__(self) -> "SceneCamera":
        return self

    def __exit__(self, *exc) -> None:
        self.close()


def backproject(depth: np.ndarray, K: np.ndarray) -> np.ndarray:
    """Depth [H, W] -> camera-frame points [H, W, 3] (OpenCV convention)."""
    h, w = depth.shape
    u, v = np.meshgrid(np.arange(w) + 0.5, np.arange(h) + 0.5)
    x = (u - K[0, 2]) / K[0, 0] * depth
    y = (v - K[1, 2]) / K[1, 1] * depth
    return np.stack([x, y, depth], axis=-1)
