"""Headless MuJoCo rendering of a model's fixed cameras and of extra orbit views, tuned for software GL.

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

`ORBIT_CAMERAS` are viewpoints the Meta-World XML does not have, rendered with MuJoCo's free camera
(upright by construction, so never rolled). `camera_pose` gives every camera name, fixed or orbit,
the (position, rotation, fovy) that `is_rolled` and `image_x` use, so both agree with `render`.
"""
from __future__ import annotations

import math

import mujoco
import numpy as np


#: Meta-World's cameras whose raw image is upside down, so `render` turns it by 180 degrees.
ROLLED_CAMERAS = frozenset({"corner", "corner2", "corner3", "corner4"})

#: Viewpoints the Meta-World XML lacks, rendered as MuJoCo free cameras aimed at ORBIT_LOOKAT (above
#: the middle of the table): name -> (azimuth, elevation, distance) in degrees and metres. MuJoCo's
#: convention: azimuth is the direction the camera looks, counter-clockwise from +x (the robot faces
#: +y), and negative elevation looks down. The evaluation cameras look along azimuth 45 (corner, from
#: behind-left of the robot), 148.4 (corner4 and corner2, from behind-right) and straight down
#: (topview). The orbit views come from the robot's left (0) and from in front of the table (225, 270,
#: 315, facing the robot), >= 45 degrees of azimuth from corner/corner2/corner4 and 55 of elevation
#: from topview. At 35 degrees down and 1.65 m the table, the arm and every claims task's objects are
#: in frame at 320 px wide (checked by eye on all 32 claims tasks, after reset and mid-rollout).
ORBIT_LOOKAT = (0.0, 0.65, 0.15)
ORBIT_CAMERAS: dict[str, tuple[float, float, float]] = {
    "orbit-0": (0.0, -35.0, 1.65),
    "orbit-225": (225.0, -35.0, 1.65),
    "orbit-270": (270.0, -35.0, 1.65),
    "orbit-315": (315.0, -35.0, 1.65),
}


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

    def render(self, data: mujoco.MjData, camera: str, width: int) -> np.ndarray:
        """The upright RGB image (height, width, 3) uint8 of `camera` (fixed or orbit) in the current state."""
        if camera in ORBIT_CAMERAS:
            self._camera.type = mujoco.mjtCamera.mjCAMERA_FREE
            self._camera.lookat[:] = ORBIT_LOOKAT
            self._camera.azimuth, self._camera.elevation, self._camera.distance = ORBIT_CAMERAS[camera]
        else:
            self._camera.type = mujoco.mjtCamera.mjCAMERA_FIXED
            self._camera.fixedcamid = _camera_id(self.model, camera)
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


def _camera_id(model: mujoco.MjModel, camera: str) -> int:
    cam_id = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_CAMERA, camera)
    if cam_id < 0:
        raise ValueError(f"unknown camera {camera!r}: neither a camera of the model nor one of "
                         f"ORBIT_CAMERAS ({', '.join(ORBIT_CAMERAS)})")
    return cam_id


def camera_pose(model: mujoco.MjModel, data: mujoco.MjData, camera: str) -> tuple[np.ndarray, np.ndarray, float]:
    """(world position, 3x3 rotation whose columns are the camera's x/y/z axes, vertical fovy in degrees).

    The camera looks along its -z axis with +y its image up, as MuJoCo's cameras do. An orbit camera
    is placed as mjv_updateScene places a free camera, with the model's global fovy (tests check both).
    """
    if camera not in ORBIT_CAMERAS:
        cam_id = _camera_id(model, camera)
        return data.cam_xpos[cam_id], data.cam_xmat[cam_id].reshape(3, 3), float(model.cam_fovy[cam_id])
    azimuth, elevation, distance = ORBIT_CAMERAS[camera]
    az, el = math.radians(azimuth), math.radians(elevation)
    forward = np.array([math.cos(el) * math.cos(az), math.cos(el) * math.sin(az), math.sin(el)])
    up = np.array([-math.sin(el) * math.cos(az), -math.sin(el) * math.sin(az), math.cos(el)])
    rot = np.column_stack([np.cross(forward, up), up, -forward])
    return np.asarray(ORBIT_LOOKAT) - distance * forward, rot, float(model.vis.global_.fovy)


def is_rolled(data: mujoco.MjData, camera: str) -> bool:
    """Whether the camera's image-up axis points downwards in the world (its view is upside down)."""
    if camera in ORBIT_CAMERAS:
        return False                              # a free camera's up has a positive world z
    return bool(data.cam(camera).xmat.reshape(3, 3)[2, 1] < 0)


def image_x(model: mujoco.MjModel, data: mujoco.MjData, camera: str, width: int, height: int,
            point: np.ndarray) -> float:
    """Horizontal pixel coordinate of world `point` in the upright image `render` returns."""
    pos, rot, fovy = camera_pose(model, data, camera)
    x, _, z = rot.T @ (np.asarray(point, dtype=np.float64) - pos)
    focal = (height / 2) / math.tan(math.radians(fovy) / 2)
    u = width / 2 + focal * x / max(-z, 1e-6)     # the camera looks along its -z axis
    return float(width - u) if is_rolled(data, camera) else float(u)
