"""Headless MuJoCo rendering of a model's fixed cameras, tuned for software GL.

`pipeline.sample` sets ``MUJOCO_GL=egl`` (when unset) before MuJoCo is imported; ``MUJOCO_GL=osmesa``
works too where EGL is missing. On a software rasteriser the defaults are slow, so shadows,
reflections and multisampling are off and sites are hidden (~10-20 ms a 320x240 frame).

One `CameraRenderer` serves every camera and width of a model: a GL context plus an
``MjrContext`` costs ~0.8 s and ~130 MB (the textures are uploaded per context), so it is made once
per task and the viewport, not the context, changes with the width.

Meta-World's ``corner*`` cameras are mounted rolled by 180 degrees (their image "up" points at the
floor). Turning the image by 180 degrees gives the upright view a person at that spot would see; a
vertical flip alone would give a mirror image, swapping left and right (which Sth-Sth captions
such as "Pushing something from left to right" depend on). The renderer decides from the camera's
pose (`is_rolled`), so any camera comes out upright; `ROLLED_CAMERAS` states the outcome for
Meta-World's cameras (tests check the two agree): corner, corner2, corner3 and corner4 are turned,
topview, behindGripper and gripperPOV are already upright.
"""
from __future__ import annotations

import math

import mujoco
import numpy as np


#: Meta-World's cameras whose raw image is upside down, so `render` turns it by 180 degrees.
ROLLED_CAMERAS = frozenset({"corner", "corner2", "corner3", "corner4"})


class CameraRenderer:
    def __init__(self, model: mujoco.MjModel, height: int, max_width: int) -> None:
        if max_width > model.vis.global_.offwidth or height > model.vis.global_.offheight:
            raise ValueError(f"{max_width}x{height} exceeds the model's offscreen buffer "
                             f"{model.vis.global_.offwidth}x{model.vis.global_.offheight}")
        self.model, self.height = model, height
        model.vis.quality.offsamples = 0          # must be set before the MjrContext is made
        self._gl = mujoco.GLContext(max_width, height)
        self._gl.make_current()
        self._ctx = mujoco.MjrContext(model, mujoco.mjtFontScale.mjFONTSCALE_100)
        mujoco.mjr_setBuffer(mujoco.mjtFramebuffer.mjFB_OFFSCREEN, self._ctx)
        self._scene = mujoco.MjvScene(model, maxgeom=2000)
        self._scene.flags[mujoco.mjtRndFlag.mjRND_SHADOW] = 0
        self._scene.flags[mujoco.mjtRndFlag.mjRND_REFLECTION] = 0
        self._option = mujoco.MjvOption()
        self._option.sitegroup[:] = 0             # hide target/goal markers and other sites
        self._option.frame = mujoco.mjtFrame.mjFRAME_NONE
        self._camera = mujoco.MjvCamera()
        self._camera.type = mujoco.mjtCamera.mjCAMERA_FIXED

    def render(self, data: mujoco.MjData, camera: str, width: int) -> np.ndarray:
        """The upright RGB image (height, width, 3) uint8 of `camera` in the current state."""
        cam_id = mujoco.mj_name2id(self.model, mujoco.mjtObj.mjOBJ_CAMERA, camera)
        if cam_id < 0:
            raise ValueError(f"model has no camera {camera!r}")
        self._camera.fixedcamid = cam_id
        self._gl.make_current()
        mujoco.mjv_updateScene(self.model, data, self._option, None, self._camera,
                               mujoco.mjtCatBit.mjCAT_ALL, self._scene)
        self.decorate(self._scene)
        rect = mujoco.MjrRect(0, 0, width, self.height)
        mujoco.mjr_render(rect, self._scene, self._ctx)
        raw = np.empty((self.height, width, 3), dtype=np.uint8)
        mujoco.mjr_readPixels(raw, None, rect, self._ctx)
        # readPixels is bottom row first: raw[::-1] is the camera's own view; a rolled camera's view
        # turned by 180 degrees is raw[::-1][::-1, ::-1] == raw[:, ::-1].
        image = raw[:, ::-1] if is_rolled(data, camera) else raw[::-1]
        return np.ascontiguousarray(image)

    def decorate(self, scene: mujoco.MjvScene) -> None:
        """Hook between MuJoCo's scene update and the draw (e.g. visual-only extra geoms); none here."""

    def close(self) -> None:
        if self._ctx is not None:
            self._gl.make_current()
            self._ctx.free()
            self._gl.free()
            self._ctx = None


def is_rolled(data: mujoco.MjData, camera: str) -> bool:
    """Whether the camera's image-up axis points downwards in the world (its view is upside down)."""
    return bool(data.cam(camera).xmat.reshape(3, 3)[2, 1] < 0)


def image_x(model: mujoco.MjModel, data: mujoco.MjData, camera: str, width: int, height: int,
            point: np.ndarray) -> float:
    """Horizontal pixel coordinate of world `point` in the upright image `render` returns."""
    rot = data.cam(camera).xmat.reshape(3, 3)
    x, _, z = rot.T @ (np.asarray(point, dtype=np.float64) - data.cam(camera).xpos)
    focal = (height / 2) / math.tan(math.radians(model.cam(camera).fovy[0]) / 2)
    u = width / 2 + focal * x / max(-z, 1e-6)     # the camera looks along its -z axis
    return float(width - u) if is_rolled(data, camera) else float(u)
