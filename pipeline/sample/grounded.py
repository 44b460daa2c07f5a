"""Grounded tabletop clips: one object moved relative to others, captioned with what the frames show.

The Meta-World clips' captions name a task ("Opening a drawer"), which the first frame already gives
away, so language-conditioned reconstruction has little to use (paper l.811: language helps where
it says something about the masked pixels). Here every clip draws a fresh layout of `OBJECTS`
primitives whose colours, shapes and sizes come from a small per-clip attribute set, so attributes
are shared and naming the acted-on object takes more than one word (the refer proxy's rule,
`pipeline.proxies.expressions`); one of them moves as its `MOTIONS` entry says, relative to a
landmark or to the whole layout, and the caption says which object, by its attributes, went where:
"Pushing the small red box to the left of the blue ball".

Nothing here is an evaluation's scene: the table colours, the cameras (azimuth and tilt, `CAMERAS`)
and the object instances (sizes and shades, `GEOMETRY`, `shade`) differ from the refer and grasp
proxies' (tests/test_sample_sets.py checks it), while the words are theirs (colours, shapes, sizes,
relations and superlatives), so the captions cover the refer expressions' vocabulary.

Motion is kinematic: objects are posed, not simulated, and every relation the caption states is
checked on the poses as the proxy checks it (image x of projected centres for left/right, distance
to the camera for nearest/farthest, `mj_geomDistance` for touching), at the first frame (false) and
the last (true). Layouts are drawn from the clip's own generator, so a clip depends on (seed, index)
only.
"""
from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from ..proxies.expressions import PHRASINGS, SIZE_WORDS
from .captions import MOTIONS, WITH_LANDMARK   # noqa: F401  (MOTIONS: this module's tasks, read by plan.py)
from ..proxies.tabletop import COLOURS, SHAPES, SIZES, TABLE_RGB, Item
from ..render import CameraRenderer, image_x

import mujoco  # noqa: E402  (after render: it defaults MUJOCO_GL)


#: name -> (azimuth of the camera seen from the table centre, tilt off vertical, distance, fovy): degrees
#: and metres. The refer proxy's camera is at azimuth -90, tilt 45; grasp's at -90 +- 25, tilt 20-50.
CAMERAS: dict[str, tuple[float, float, float, float]] = {
    "table-left": (-140.0, 58.0, 0.95, 30.0),
    "table-right": (-40.0, 52.0, 0.95, 30.0),
    "table-side": (180.0, 50.0, 0.95, 30.0),
}
WIDTH = 320
LOOKAT = (0.0, 0.0, 0.02)

#: Object instances of this set: other sizes than the proxies' (0.03 / 0.041 m), colours shaded.
GEOMETRY = {
    ("box", "small"): ("box", (0.025, 0.025, 0.025)), ("box", "large"): ("box", (0.046, 0.046, 0.046)),
    ("cylinder", "small"): ("cylinder", (0.025, 0.025)), ("cylinder", "large"): ("cylinder", (0.046, 0.046)),
    ("ball", "small"): ("sphere", (0.025,)), ("ball", "large"): ("sphere", (0.046,)),
    ("capsule", "small"): ("capsule", (0.025, 0.0125)), ("capsule", "large"): ("capsule", (0.046, 0.023)),
}
TABLES = ((150, 118, 84), (96, 110, 86), (168, 164, 150), (70, 78, 96))   # wood, green felt, linen, slate
ATTRIBUTES = 3, 2, 2          # colours, shapes, sizes a clip's objects are drawn from
OBJECTS = (3, 5)              # objects on the table, inclusive
REGION = ((-0.17, -0.15), (0.17, 0.15))
CLEARANCE = 0.015             # m between resting objects that do not touch
TOUCH = 0.001                 # m left between surfaces of touching objects
MARGIN = 0.12                 # of the image width: clearly left / right of
DEPTH_MARGIN = 0.04           # m by which the nearest / farthest object beats the runner-up
STILL, MOVE = 4, 14           # frames held before and after the motion, frames of the motion
LIFT = 0.07                   # m the moved object is lifted over the table when stacking
TRIES = 400


def shade(rgb: tuple[int, int, int]) -> tuple[float, float, float]:
    """This set's instance of a palette colour: 85 % of it over mid grey (same name, other object)."""
    return tuple(round((0.85 * c + 0.15 * 128) / 255, 4) for c in rgb)


def templates(motion: str) -> tuple[str, ...]:
    return MOTIONS[motion]


@dataclass
class Clip:
    frames: list[np.ndarray]
    template: str
    placeholders: list[str]
    facts: dict = field(default_factory=dict)   # the checked relation, first and last frame (tests read it)


class TableSim:
    """Every (colour, shape, size) instance parked off the table, posed per clip; one per process."""

    task = "grounded"

    def __init__(self, height: int, max_width: int) -> None:
        self.items = [Item(c, s, z) for c in COLOURS for s in SHAPES for z in SIZES]
        self.model = mujoco.MjModel.from_xml_string(_scene_xml(self.items))
        self.data = mujoco.MjData(self.model)
        mujoco.mj_forward(self.model, self.data)      # camera poses (fixed to the world) for image_x
        self.renderer = CameraRenderer(self.model, height, max_width)
        self.geoms = [self.model.geom(f"object{k}").id for k in range(len(self.items))]
        self.table = self.model.geom("table").id
        self.qpos = [self.model.jnt_qposadr[self.model.body_jntadr[self.model.body(f"object{k}").id]]
                     for k in range(len(self.items))]
        self.height = height

    def close(self) -> None:
        self.renderer.close()

    # -- poses --
    def park(self) -> None:
        self.data.qpos[:] = self.model.qpos0
        mujoco.mj_kinematics(self.model, self.data)

    def put(self, k: int, xyz) -> None:
        a = self.qpos[k]
        self.data.qpos[a:a + 3] = xyz
        self.data.qpos[a + 3:a + 7] = _upright(self.items[k])
        mujoco.mj_kinematics(self.model, self.data)

    def where(self, k: int) -> np.ndarray:
        return self.data.qpos[self.qpos[k]:self.qpos[k] + 3].copy()

    def gap(self, k: int, j: int) -> float:
        return float(mujoco.mj_geomDistance(self.model, self.data, self.geoms[k], self.geoms[j], 0.3, None))

    def image_x(self, k: int, camera: str, width: int) -> float:
        return image_x(self.model, self.data, camera, width, self.height, self.where(k))

    def camera_distance(self, k: int, camera: str) -> float:
        return float(np.linalg.norm(self.where(k) - self.data.cam(camera).xpos))

    def in_view(self, k: int, camera: str, width: int) -> bool:
        """The object's centre in the middle 80 % of the image both ways."""
        pos, rot = self.data.cam(camera).xpos, self.data.cam(camera).xmat.reshape(3, 3)
        x, y, z = rot.T @ (self.where(k) - pos)
        f = (self.height / 2) / math.tan(math.radians(CAMERAS[camera][3]) / 2)
        u, v = width / 2 + f * x / -z, self.height / 2 - f * y / -z
        return 0.1 * width <= u <= 0.9 * width and 0.1 * self.height <= v <= 0.9 * self.height


def rest_height(item: Item) -> float:
    kind, size = GEOMETRY[(item.shape, item.size)]
    return size[1] if kind == "cylinder" else size[0]


def top_height(item: Item) -> float:
    """Height of the flat top of an upright box or cylinder resting on the table."""
    return 2 * rest_height(item)


def record(sim: TableSim, motion: str, camera: str, width: int, rng: np.random.Generator,
           keep: bool = False) -> Clip:
    """Draw a layout and a motion that `motion`'s caption is true of; render it; caption it.
    `keep`: leave the objects where the last frame shows them (tests read the pose), not parked."""
    set_table(sim, rng)
    for _ in range(TRIES):
        scene = _draw_scene(sim, rng, camera, width)
        if scene is None:
            continue
        objects, target, landmark = scene
        if motion in ("table-stack", "table-unstack") and sim.items[landmark].shape not in ("box", "cylinder"):
            continue
        path = _MOVES[motion](sim, objects, target, landmark, camera, width, rng)
        if path is None:
            continue
        start, end, facts = path
        frames = _render(sim, target, start, end, camera, width, lifted=motion in ("table-stack", "table-unstack"))
        template = MOTIONS[motion][int(rng.integers(len(MOTIONS[motion])))]
        placeholders = [_phrase(sim, objects, target, rng, target_phrase=True)]
        if motion in WITH_LANDMARK:
            placeholders.append(_phrase(sim, objects, landmark, rng, target_phrase=False))
        names = {"objects": [sim.items[k].name for k in objects], "target": sim.items[target].name,
                 "landmark": sim.items[landmark].name if motion in WITH_LANDMARK else None}
        if not keep:
            sim.park()
        return Clip(frames, template, placeholders, {"motion": motion, **names, **facts})
    raise RuntimeError(f"{motion}: no layout fits after {TRIES} draws")


# --- layouts -----------------------------------------------------------------------------------------

def _draw_scene(sim: TableSim, rng: np.random.Generator, camera: str, width: int):
    """(objects on the table, target, landmark) with every object resting free and in view, or None."""
    sim.park()
    colours = rng.choice(list(COLOURS), ATTRIBUTES[0], replace=False)
    shapes = rng.choice(SHAPES, ATTRIBUTES[1], replace=False)
    sizes = rng.choice(SIZES, ATTRIBUTES[2], replace=False)
    kinds = [k for k, it in enumerate(sim.items) if it.colour in colours and it.shape in shapes and it.size in sizes]
    n = int(rng.integers(OBJECTS[0], OBJECTS[1] + 1))
    objects = [int(k) for k in rng.choice(kinds, n, replace=False)]
    for k in objects:
        if not _place_free(sim, k, [j for j in objects if j != k and _placed(sim, j)], camera, width, rng):
            return None
    targets = [k for k in objects if _target_descriptions(sim, objects, k)]
    if not targets:
        return None
    target = int(rng.choice(targets))
    landmark = int(rng.choice([k for k in objects if k != target]))
    return objects, target, landmark


def _placed(sim: TableSim, k: int) -> bool:
    return abs(sim.where(k)[0]) < 1.0


def _place_free(sim, k, others, camera, width, rng, tries: int = 60) -> bool:
    for _ in range(tries):
        sim.put(k, _on_table(sim, k, rng.uniform(*REGION)))
        if sim.in_view(k, camera, width) and all(sim.gap(k, j) >= CLEARANCE for j in others):
            return True
    sim.put(k, sim.model.qpos0[sim.qpos[k]:sim.qpos[k] + 3])
    return False


def _on_table(sim: TableSim, k: int, xy) -> np.ndarray:
    return np.array([xy[0], xy[1], rest_height(sim.items[k]) + 0.0005])


def _free_spot(sim, k, others, camera, width, rng, ok) -> np.ndarray | None:
    """A resting position of `k` in view, clear of `others`, where `ok()` holds."""
    for _ in range(TRIES // 4):
        sim.put(k, _on_table(sim, k, rng.uniform(*REGION)))
        if sim.in_view(k, camera, width) and all(sim.gap(k, j) >= CLEARANCE for j in others) and ok():
            return sim.where(k)
    return None


def _clear_path(sim, k, start, end, others, skip_end: int | None = None, skip_start: int | None = None) -> bool:
    """Sliding `k` from start to end keeps CLEARANCE / 3 from `others` (the landmark may be met at an end)."""
    for s in np.linspace(0, 1, 12):
        sim.put(k, start + s * (end - start))
        for j in others:
            if (j == skip_end and s > 0.5) or (j == skip_start and s < 0.5):
                continue
            if sim.gap(k, j) < CLEARANCE / 3:
                return False
    return True


# --- motions: (sim, objects, target, landmark, camera, width, rng) -> (start, end, facts) or None ------

def _relative_x(sign: float):
    """push-left (sign -1) / push-right (+1): the target crosses the landmark in image x."""
    def move(sim, objects, t, lm, camera, width, rng):
        others = [j for j in objects if j != t]

        def side():
            return sign * (sim.image_x(t, camera, width) - sim.image_x(lm, camera, width)) / width
        start = _free_spot(sim, t, others, camera, width, rng, lambda: side() <= -MARGIN)
        if start is None:
            return None
        before = side()
        end = _free_spot(sim, t, others, camera, width, rng, lambda: side() >= MARGIN)
        if end is None or not _clear_path(sim, t, start, end, others):
            return None
        sim.put(t, end)
        return start, end, {"side_before": round(before, 3), "side_after": round(side(), 3)}
    return move


def _slide_to(sim, t, lm, start) -> np.ndarray:
    """Slide `t` from `start` toward `lm` until their surfaces are TOUCH apart."""
    direction = sim.where(lm)[:2] - start[:2]
    direction /= np.linalg.norm(direction)
    xy = start[:2].copy()
    for _ in range(12):
        sim.put(t, _on_table(sim, t, xy))
        xy = xy + (sim.gap(t, lm) - TOUCH) * direction
    sim.put(t, _on_table(sim, t, xy))
    return sim.where(t)


def _together(reverse: bool):
    def move(sim, objects, t, lm, camera, width, rng):
        others = [j for j in objects if j != t]
        far = _free_spot(sim, t, others, camera, width, rng, lambda: sim.gap(t, lm) >= 0.08)
        if far is None:
            return None
        near = _slide_to(sim, t, lm, far)
        gap_near = sim.gap(t, lm)
        if (abs(gap_near - TOUCH) > TOUCH or not sim.in_view(t, camera, width)
                or any(sim.gap(t, j) < CLEARANCE for j in others if j != lm)
                or not _clear_path(sim, t, far, near, others, skip_end=lm)):
            return None
        start, end = (near, far) if reverse else (far, near)
        sim.put(t, start)
        before = sim.gap(t, lm)
        sim.put(t, end)
        return start, end, {"gap_before": round(before, 4), "gap_after": round(sim.gap(t, lm), 4)}
    return move


def _stack(reverse: bool):
    def move(sim, objects, t, lm, camera, width, rng):
        others = [j for j in objects if j != t]
        ground = _free_spot(sim, t, others, camera, width, rng, lambda: sim.gap(t, lm) >= 0.05)
        if ground is None:
            return None
        top = sim.where(lm) + np.array([0, 0, top_height(sim.items[lm]) - rest_height(sim.items[lm])
                                        + rest_height(sim.items[t]) + TOUCH])
        sim.put(t, top)
        if not sim.in_view(t, camera, width) or any(sim.gap(t, j) < CLEARANCE / 3 for j in others if j != lm):
            return None
        start, end = (top, ground) if reverse else (ground, top)
        sim.put(t, start)
        before = sim.where(t)[2] - sim.where(lm)[2]
        sim.put(t, end)
        return start, end, {"above_before": round(float(before), 4),
                            "above_after": round(float(sim.where(t)[2] - sim.where(lm)[2]), 4),
                            "gap_on_top": round(sim.gap(t, lm), 4)}
    return move


def _extreme(key, margin: float):
    """The target becomes the object that minimises `key` by `margin` (and was not before)."""
    def move(sim, objects, t, lm, camera, width, rng):
        others = [j for j in objects if j != t]

        def lead():
            return min(key(sim, j, camera, width) for j in others) - key(sim, t, camera, width)
        start = _free_spot(sim, t, others, camera, width, rng, lambda: lead() < 0)
        if start is None:
            return None
        before = lead()
        end = _free_spot(sim, t, others, camera, width, rng, lambda: lead() >= margin)
        if end is None or not _clear_path(sim, t, start, end, others):
            return None
        sim.put(t, end)
        return start, end, {"lead_before": round(before, 4), "lead_after": round(lead(), 4)}
    return move


_MOVES = {
    "table-push-left": _relative_x(-1), "table-push-right": _relative_x(+1),
    "table-push-together": _together(False), "table-pull-apart": _together(True),
    "table-stack": _stack(False), "table-unstack": _stack(True),
    "table-push-front": _extreme(lambda sim, k, camera, width: sim.camera_distance(k, camera), DEPTH_MARGIN),
    "table-push-back": _extreme(lambda sim, k, camera, width: -sim.camera_distance(k, camera), DEPTH_MARGIN),
    "table-push-far-left": _extreme(lambda sim, k, camera, width: sim.image_x(k, camera, width) / width, MARGIN),
    "table-push-far-right": _extreme(lambda sim, k, camera, width: -sim.image_x(k, camera, width) / width, MARGIN),
}
assert set(_MOVES) == set(MOTIONS)


def _render(sim, t, start, end, camera, width, lifted: bool) -> list[np.ndarray]:
    frames = []
    for i in range(STILL + MOVE + STILL):
        s = min(max(i - STILL, 0) / (MOVE - 1), 1.0)
        s = s * s * (3 - 2 * s)                     # smoothstep: starts and stops gently
        xyz = start + s * (end - start)
        if lifted:
            xyz = xyz + np.array([0, 0, LIFT * math.sin(math.pi * s)])
        sim.put(t, xyz)
        frames.append(sim.renderer.render(sim.data, camera, width))
    return frames


# --- captions ----------------------------------------------------------------------------------------

_TARGET_TYPES = ("colour_shape", "size_colour_shape", "size_shape")


def _unique(sim, objects, k, named: tuple[str, ...]) -> bool:
    me = sim.items[k]
    return all(any(getattr(sim.items[j], a) != getattr(me, a) for a in named) for j in objects if j != k)


def _shared(sim, objects, k, named: tuple[str, ...]) -> bool:
    me = sim.items[k]
    return all(any(getattr(sim.items[j], a) == getattr(me, a) for j in objects if j != k) for a in named)


def _named(kind: str) -> tuple[str, ...]:
    return {"colour_shape": ("colour", "shape"), "size_colour_shape": ("size", "colour", "shape"),
            "size_shape": ("size", "shape"), "shape": ("shape",), "colour_object": ("colour",)}[kind]


def _target_descriptions(sim, objects, k) -> list[str]:
    """Sentence types that name `k` alone, with each named attribute shared by another object."""
    return [t for t in _TARGET_TYPES if _unique(sim, objects, k, _named(t)) and _shared(sim, objects, k, _named(t))]


def _phrase(sim, objects, k, rng, target_phrase: bool) -> str:
    """A noun phrase for `k` in the refer proxy's phrasings: for the moved object one of its
    `_target_descriptions`; for a landmark the first description that names it alone."""
    if target_phrase:
        kinds = _target_descriptions(sim, objects, k)
        kind = kinds[int(rng.integers(len(kinds)))]
    else:
        kind = next(t for t in ("colour_shape", "shape", "size_colour_shape", "colour_object", "size_shape")
                    if _unique(sim, objects, k, _named(t)))
    options = PHRASINGS[kind]
    item = sim.items[k]
    size = SIZE_WORDS[item.size][int(rng.integers(len(SIZE_WORDS[item.size])))]
    return options[int(rng.integers(len(options)))].format(colour=item.colour, shape=item.shape, size=size).lower()


# --- the world ---------------------------------------------------------------------------------------

def _upright(item: Item) -> np.ndarray:
    if item.shape == "capsule":                     # lying on its side, as in the proxy
        return np.array([math.cos(math.pi / 4), 0.0, math.sin(math.pi / 4), 0.0])
    return np.array([1.0, 0.0, 0.0, 0.0])


def camera_xml(name: str) -> str:
    azimuth, tilt, distance, fovy = CAMERAS[name]
    a, t = math.radians(azimuth), math.radians(tilt)
    target = np.array(LOOKAT)
    pos = target + distance * np.array([math.sin(t) * math.cos(a), math.sin(t) * math.sin(a), math.cos(t)])
    forward = (target - pos) / distance
    right = np.cross(forward, [0.0, 0.0, 1.0])
    right /= np.linalg.norm(right)
    up = np.cross(right, forward)
    fmt = " ".join
    return (f'<camera name="{name}" pos="{fmt(f"{v:.4f}" for v in pos)}" '
            f'xyaxes="{fmt(f"{v:.4f}" for v in (*right, *up))}" fovy="{fovy}"/>')


def _scene_xml(items: list[Item]) -> str:
    bodies = []
    for k, item in enumerate(items):
        kind, size = GEOMETRY[(item.shape, item.size)]
        rgba = " ".join(map(str, shade(COLOURS[item.colour])))
        bodies.append(f'<body name="object{k}" pos="{5 + 0.2 * k:.2f} 5 0.1"><freejoint/>'
                      f'<geom name="object{k}" type="{kind}" size="{" ".join(map(str, size))}" rgba="{rgba} 1"/></body>')
    table = " ".join(f"{c / 255:.4f}" for c in TABLES[0])
    cameras = "\n    ".join(camera_xml(c) for c in CAMERAS)
    return f"""<mujoco model="grounded_sample">
  <visual><headlight ambient="0.45 0.45 0.45" diffuse="0.35 0.35 0.35" specular="0.05 0.05 0.05"/></visual>
  <worldbody>
    <light directional="true" dir="-0.3 0.5 -1" diffuse="0.45 0.45 0.45" specular="0.05 0.05 0.05" castshadow="false"/>
    <geom name="table" type="plane" size="1.2 1.2 0.1" rgba="{table} 1"/>
    {cameras}
    {chr(10).join(bodies)}
  </worldbody>
</mujoco>"""


def set_table(sim: TableSim, rng: np.random.Generator) -> None:
    rgb = TABLES[int(rng.integers(len(TABLES)))]
    sim.model.geom_rgba[sim.table, :3] = [c / 255 for c in rgb]


assert TABLE_RGB not in TABLES
