"""The distractor split: visual changes the policy never saw in training, physics left untouched.

Per episode (drawn from its own generator, so a split is reproducible):
- colours: every material (table wood, walls, floor, the task's objects; textured ones are tinted,
  since MuJoCo multiplies a texture by its material's rgba) is mixed half-way to a random colour.
  The robot keeps its colours: it is the agent, not the scene.
- lighting: each light's diffuse intensity is scaled by 0.4-1.6 with a per-channel tint of
  0.8-1.2, and an ambient term of 0-0.25 is added.
- an extra object: a box, cylinder or sphere of 3-6 cm with a random colour, standing on the front
  half of the table (the fixtures stand at the back and would hide it) at least 15 cm (in xy) from
  the object and the goals of every task of the scene (so the two tasks of a shared scene get the
  same draw, and the draw does not depend on which was asked). It is drawn into the rendered scene only
  (`SceneRenderer.extra`), not added to the model: Meta-World builds its models from fixed XML, and
  recompiling one would change body ids its reward code caches. A visual-only object is what the
  split tests anyway: whether the features ignore what the policy never saw.
`distracted` applies one draw and restores the model afterwards, so clean and distractor episodes can
share one simulation.
"""
from __future__ import annotations

import contextlib
from collections.abc import Iterator
from dataclasses import dataclass

import mujoco
import numpy as np

from pipeline.render import CameraRenderer

TABLE_X, TABLE_Y, TABLE_TOP = (-0.3, 0.3), (0.4, 0.65), 0.0   # the table's front half: in every view
CLEARANCE = 0.15
SHAPES = (mujoco.mjtGeom.mjGEOM_BOX, mujoco.mjtGeom.mjGEOM_CYLINDER, mujoco.mjtGeom.mjGEOM_SPHERE)


@dataclass(frozen=True)
class ExtraGeom:
    kind: int               # mjtGeom
    size: np.ndarray        # [3] half-sizes (MuJoCo's convention per kind)
    pos: np.ndarray         # [3] world position
    rgba: np.ndarray        # [4]


class SceneRenderer(CameraRenderer):
    """`CameraRenderer` that also draws `extra` visual-only geoms (the scene is rebuilt per render,
    so they are appended in its `decorate` hook, between MuJoCo's scene update and the draw)."""

    def __init__(self, model: mujoco.MjModel, height: int, max_width: int) -> None:
        super().__init__(model, height, max_width)
        self.extra: list[ExtraGeom] = []

    def decorate(self, scene: mujoco.MjvScene) -> None:
        for g in self.extra:
            if scene.ngeom >= scene.maxgeom:
                raise RuntimeError("scene is full; cannot add the distractor geom")
            mujoco.mjv_initGeom(scene.geoms[scene.ngeom], g.kind, g.size, g.pos, np.eye(3).ravel(),
                                g.rgba.astype(np.float32))
            scene.ngeom += 1


@dataclass(frozen=True)
class Distractor:
    mat_rgb: np.ndarray         # [nmat, 3]
    light_diffuse: np.ndarray   # [nlight, 3]
    light_ambient: np.ndarray   # [nlight, 3]
    extra: tuple[ExtraGeom, ...]   # visual-only objects


def sample_distractor(model: mujoco.MjModel, avoid: np.ndarray, rng: np.random.Generator) -> Distractor:
    """One draw of the changes for an episode; the extra object keeps clear of the points `avoid`
    ([K, >= 2], xy first: the object and the goals)."""
    mat = 0.5 * model.mat_rgba[:, :3] + 0.5 * rng.uniform(0, 1, (model.nmat, 3))
    scale = rng.uniform(0.4, 1.6, (model.nlight, 1)) * rng.uniform(0.8, 1.2, (model.nlight, 3))
    ambient = model.light_ambient + rng.uniform(0, 0.25, (model.nlight, 1))
    kind = SHAPES[rng.integers(len(SHAPES))]
    half = rng.uniform(0.03, 0.06)
    size = np.array([half, half, half]) if kind != mujoco.mjtGeom.mjGEOM_CYLINDER else np.array([half, half, 0])
    avoid = np.asarray(avoid, dtype=np.float64)[:, :2]
    for _ in range(100):
        xy = rng.uniform([TABLE_X[0], TABLE_Y[0]], [TABLE_X[1], TABLE_Y[1]])
        if np.linalg.norm(avoid - xy, axis=1).min() >= CLEARANCE:
            break
    extra = ExtraGeom(kind, size, np.r_[xy, TABLE_TOP + half], np.r_[rng.uniform(0, 1, 3), 1.0])
    return Distractor(np.clip(mat, 0, 1), np.clip(model.light_diffuse * scale, 0, 1), np.clip(ambient, 0, 1), (extra,))


@contextlib.contextmanager
def distracted(model: mujoco.MjModel, renderer: SceneRenderer, d: Distractor) -> Iterator[None]:
    """Apply `d` to the model's visuals and the renderer for the duration of the block."""
    saved = model.mat_rgba.copy(), model.light_diffuse.copy(), model.light_ambient.copy()
    model.mat_rgba[:, :3], model.light_diffuse[:], model.light_ambient[:] = d.mat_rgb, d.light_diffuse, d.light_ambient
    renderer.extra = list(d.extra)
    try:
        yield
    finally:
        model.mat_rgba[:], model.light_diffuse[:], model.light_ambient[:] = saved
        renderer.extra = []
