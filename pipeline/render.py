"""Headless MuJoCo rendering, tuned for software GL, for the pretraining sample (`pipeline.sample`: RGB
of Meta-World's fixed cameras and of extra orbit views) and the evaluation proxies (`pipeline.proxies`: RGB,
metric depth and per-geom segmentation).

MuJoCo picks its GL backend when it is first imported, so ``MUJOCO_GL`` defaults to ``egl`` here
(``osmesa`` works too where EGL is missing): import this module before anything imports MuJoCo.

On a software rasteriser the defaults are slow, so shadows, reflections and multisampling are off and
sites and frames are hidden (~10-20 ms a 320x240 frame; ~35 ms instead of ~176 ms a 640x480 one). A GL
context is made once per process and size and shared by every renderer: a fresh one costs ~0.5 s per
scene, more than rendering it. Each renderer makes its model's ``MjrContext`` (with the GL context,
~0.8 s and ~130 MB for a Meta-World task: the textures are uploaded per context), so one renderer
serves every camera and width of a model: the viewport, not the context, changes with the width.

Meta-World's ``corner*`` cameras are mounted rolled by 180 degrees (their image "up" points at the
floor). Turning the image by 180 degrees gives the upright view a person at that spot would see; a
vertical flip alone would give a mirror image, swapping left and right (which Sth-Sth captions
such as "Pushing something from left to right" depend on). The renderer decides from the camera's
pose (`is_rolled`), so any camera comes out upright; `ROLLED_CAMERAS` states the outcome for
Meta-World's cameras (tests check the two agree): corner, corner2, corner3 and corner4 are turned,
topview, behindGripper and gripperPOV are already upright.

`ORBIT_CAMERAS` are viewpoints the Meta-World XML does not have, rendered with MuJoCo's free camera
(upright by construction, so never rolled). `camera_pose` gives every camera name, fixed or orbit,
the (position, rotation, fovy) that `is_rolled`, `image_x`, `intrinsics` and `pose` use, so all agree
with the image.

Camera conventions written to disk follow ARC / OpenCV: camera frame x right, y down, z forward;
`pose` is camera-to-world (4x4) and `intrinsics` the 3x3 pinhole matrix of the upright image.
"""
from __future__ import annotations

import atexit
import math
import os
from dataclasses import dataclass

os.environ.setdefault("MUJOCO_GL", "egl")

import mujoco  # noqa: E402
import numpy as np  # noqa: E402

#: Meta-World's cameras whose raw image is upside down, so the renderer turns it by 180 degrees.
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

# MuJoCo cameras look along -z with y up; OpenCV cameras look along +z with y down. A rolled camera's
# upright image is its own turned by 180 degrees about the optical axis, so x and y swap sign again.
_MJ_TO_CV = np.diag([1.0, -1.0, -1.0])
_MJ_TO_CV_ROLLED = np.diag([-1.0, 1.0, -1.0])

_CONTEXTS: dict[tuple[int, int, int], object] = {}


@dataclass
class Frame:
    rgb: np.ndarray                 # [H, W, 3] uint8
    depth: np.ndarray | None        # [H, W] float32 metres along the optical axis
    geom: np.ndarray | None         # [H, W] int32 geom id per pixel, -1 = background


def _shared_gl_context(width: int, height: int):
    """The process's GL context of this size, made on first use and freed at exit."""
    key = (os.getpid(), width, height)
    if key not in _CONTEXTS:
        _CONTEXTS[key] = mujoco.GLContext(width, height)
        if sum(k[0] == key[0] for k in _CONTEXTS) == 1:
            # registered after the EGL backend's eglTerminate (made with its first context), so runs before it
            atexit.register(_free_gl_contexts)
    return _CONTEXTS[key]


def _free_gl_contexts() -> None:
    for key in [k for k in _CONTEXTS if k[0] == os.getpid()]:
        _CONTEXTS.pop(key).free()


class CameraRenderer:
    """Renders one model's cameras (fixed or orbit) upright at `height` and any width up to `width`."""

    def __init__(self, model: mujoco.MjModel, height: int, width: int) -> None:
        model.vis.quality.shadowsize = 0          # these must be set before the MjrContext is made
        model.vis.quality.offsamples = 0
        model.vis.global_.offwidth = max(model.vis.global_.offwidth, width)
        model.vis.global_.offheight = max(model.vis.global_.offheight, height)
        self.model, self.height, self.width = model, height, width
        self._gl = _shared_gl_context(width, height)
        self._gl.make_current()
        self._ctx = mujoco.MjrContext(model, mujoco.mjtFontScale.mjFONTSCALE_100)
        self._ctx.readDepthMap = mujoco.mjtDepthMap.mjDEPTH_ZEROFAR
        self._scene = mujoco.MjvScene(model, maxgeom=10000)
        self._scene.flags[mujoco.mjtRndFlag.mjRND_SHADOW] = 0
        self._scene.flags[mujoco.mjtRndFlag.mjRND_REFLECTION] = 0
        self._option = mujoco.MjvOption()
        self._option.sitegroup[:] = 0             # hide target/goal markers and other sites
        self._option.frame = mujoco.mjtFrame.mjFRAME_NONE
        self._camera = mujoco.MjvCamera()

    def render(self, data: mujoco.MjData, camera: str, width: int | None = None) -> np.ndarray:
        """The upright RGB image (height, width, 3) uint8 of `camera` in the current state."""
        return self.frame(data, camera, depth=False, segmentation=False, width=width).rgb

    def frame(self, data: mujoco.MjData, camera: str, *, depth: bool = True, segmentation: bool = True,
              width: int | None = None) -> Frame:
        """RGB and, if asked, depth and segmentation, all upright. Both of the latter are read from one
        draw in segmentation colours: the draw `mujoco.Renderer` makes for each, so the values are its."""
        width = self.width if width is None else width
        if width > self.width:
            raise ValueError(f"width {width} exceeds the renderer's {self.width}")
        self._update_scene(data, camera)
        rect = mujoco.MjrRect(0, 0, width, self.height)
        rgb = np.empty((self.height, width, 3), dtype=np.uint8)
        self._draw(rect, rgb, None)
        ids = raw_depth = None
        if depth or segmentation:
            flags = self._scene.flags.copy()
            self._scene.flags[mujoco.mjtRndFlag.mjRND_SEGMENT] = 1
            self._scene.flags[mujoco.mjtRndFlag.mjRND_IDCOLOR] = 1
            try:
                ids = np.empty((self.height, width, 3), dtype=np.uint8) if segmentation else None
                raw_depth = np.empty((self.height, width), dtype=np.float32) if depth else None
                self._draw(rect, ids, raw_depth)
            finally:
                np.copyto(self._scene.flags, flags)
        # readPixels is bottom row first: raw[::-1] is the camera's own view; a rolled camera's view
        # turned by 180 degrees is raw[::-1][::-1, ::-1] == raw[:, ::-1].
        rolled = is_rolled(data, camera)

        def upright(raw: np.ndarray) -> np.ndarray:
            return np.ascontiguousarray(raw[:, ::-1] if rolled else raw[::-1])

        return Frame(upright(rgb), None if raw_depth is None else upright(self._metric_depth(raw_depth)),
                     None if ids is None else upright(self._geom_ids(ids)))

    def decorate(self, scene: mujoco.MjvScene) -> None:
        """Hook between MuJoCo's scene update and the draw (e.g. visual-only extra geoms); none here."""

    def intrinsics(self, camera: str, width: int | None = None) -> np.ndarray:
        """The 3x3 pinhole matrix of the image `frame` returns at `width` (default: the renderer's)."""
        width = self.width if width is None else width
        f = (self.height / 2) / math.tan(math.radians(_fovy(self.model, camera)) / 2)
        return np.array([[f, 0, width / 2], [0, f, self.height / 2], [0, 0, 1]], dtype=np.float64)

    def pose(self, data: mujoco.MjData, camera: str) -> np.ndarray:
        """Camera-to-world 4x4 of the upright image, in the OpenCV camera convention."""
        pos, rot, _ = camera_pose(self.model, data, camera)
        T = np.eye(4)
        T[:3, :3] = rot @ (_MJ_TO_CV_ROLLED if is_rolled(data, camera) else _MJ_TO_CV)
        T[:3, 3] = pos
        return T

    def close(self) -> None:
        """Free this renderer's MjrContext (the shared GL context stays for the process's other renderers)."""
        if self._ctx is not None:
            self._gl.make_current()
            self._ctx.free()
            self._ctx = None

    def __enter__(self) -> CameraRenderer:
        return self

    def __exit__(self, *exc) -> None:
        self.close()

    def _update_scene(self, data: mujoco.MjData, camera: str) -> None:
        if camera in ORBIT_CAMERAS:
            self._camera.type = mujoco.mjtCamera.mjCAMERA_FREE
            self._camera.lookat[:] = ORBIT_LOOKAT
            self._camera.azimuth, self._camera.elevation, self._camera.distance = ORBIT_CAMERAS[camera]
        else:
            self._camera.type = mujoco.mjtCamera.mjCAMERA_FIXED
            self._camera.fixedcamid = _camera_id(self.model, camera)
        mujoco.mjv_updateScene(self.model, data, self._option, None, self._camera,
                               mujoco.mjtCatBit.mjCAT_ALL, self._scene)
        self.decorate(self._scene)

    def _draw(self, rect: mujoco.MjrRect, rgb: np.ndarray | None, depth: np.ndarray | None) -> None:
        if self._ctx is None:
            raise RuntimeError("render called after close")
        self._gl.make_current()                   # the GL context is shared: bind this model's buffer
        mujoco.mjr_setBuffer(mujoco.mjtFramebuffer.mjFB_OFFSCREEN, self._ctx)
        mujoco.mjr_render(rect, self._scene, self._ctx)
        mujoco.mjr_readPixels(rgb, depth, rect, self._ctx)

    def _metric_depth(self, raw: np.ndarray) -> np.ndarray:
        """Reverse-Z depth buffer -> metres, computed exactly as `mujoco.Renderer` does (float32
        projection coefficients, float64 inversion)."""
        extent = self.model.stat.extent
        znear = np.float32(self.model.vis.map.znear * extent)
        zfar = np.float32(self.model.vis.map.zfar * extent)
        c_coef = -(zfar + znear) / (zfar - znear)
        d_coef = -(np.float32(2) * zfar * znear) / (zfar - znear)
        c_coef = np.float32(-0.5) * c_coef - np.float32(0.5)
        d_coef = np.float32(-0.5) * d_coef
        return (d_coef / (raw.astype(np.float64) + c_coef)).astype(np.float32)

    def _geom_ids(self, ids: np.ndarray) -> np.ndarray:
        """Segmentation colours -> geom id per pixel, -1 where no geom (background or another object)."""
        code = ids.astype(np.uint32)
        segment = code[:, :, 0] + code[:, :, 1] * (2**8) + code[:, :, 2] * (2**16)
        geom_of = np.full(self._scene.ngeom + 1, -1, dtype=np.int32)   # segment 0 is the background
        for g in self._scene.geoms[:self._scene.ngeom]:
            if g.segid != -1:
                geom_of[g.segid + 1] = g.objid if g.objtype == mujoco.mjtObj.mjOBJ_GEOM else -1
        return geom_of[segment]


def backproject(depth: np.ndarray, K: np.ndarray) -> np.ndarray:
    """Depth [H, W] -> camera-frame points [H, W, 3] (OpenCV convention)."""
    h, w = depth.shape
    u, v = np.meshgrid(np.arange(w) + 0.5, np.arange(h) + 0.5)
    x = (u - K[0, 2]) / K[0, 0] * depth
    y = (v - K[1, 2]) / K[1, 1] * depth
    return np.stack([x, y, depth], axis=-1)


def _camera_id(model: mujoco.MjModel, camera: str) -> int:
    cam_id = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_CAMERA, camera)
    if cam_id < 0:
        raise ValueError(f"unknown camera {camera!r}: neither a camera of the model nor one of "
                         f"ORBIT_CAMERAS ({', '.join(ORBIT_CAMERAS)})")
    return cam_id


def _fovy(model: mujoco.MjModel, camera: str) -> float:
    """Vertical field of view in degrees: the camera's own, or the model's global one for a free camera."""
    if camera in ORBIT_CAMERAS:
        return float(model.vis.global_.fovy)
    return float(model.cam_fovy[_camera_id(model, camera)])


def camera_pose(model: mujoco.MjModel, data: mujoco.MjData, camera: str) -> tuple[np.ndarray, np.ndarray, float]:
    """(world position, 3x3 rotation whose columns are the camera's x/y/z axes, vertical fovy in degrees).

    The camera looks along its -z axis with +y its image up, as MuJoCo's cameras do. An orbit camera
    is placed as mjv_updateScene places a free camera, with the model's global fovy (tests check both).
    """
    if camera not in ORBIT_CAMERAS:
        cam_id = _camera_id(model, camera)
        return data.cam_xpos[cam_id], data.cam_xmat[cam_id].reshape(3, 3), _fovy(model, camera)
    azimuth, elevation, distance = ORBIT_CAMERAS[camera]
    az, el = math.radians(azimuth), math.radians(elevation)
    forward = np.array([math.cos(el) * math.cos(az), math.cos(el) * math.sin(az), math.sin(el)])
    up = np.array([-math.sin(el) * math.cos(az), -math.sin(el) * math.sin(az), math.cos(el)])
    rot = np.column_stack([np.cross(forward, up), up, -forward])
    return np.asarray(ORBIT_LOOKAT) - distance * forward, rot, _fovy(model, camera)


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
