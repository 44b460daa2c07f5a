"""The tabletop scenes of the OCID-Ref proxy (`pipeline.proxies.refer`): one MuJoCo world per sequence,
built, filled and imaged the way OCID was recorded, and what each image shows of its objects (`Take`),
which is all that `pipeline.proxies.expressions` needs to describe them.

Scenes follow OCID's recording protocol: per sequence a fixed camera looks at a tabletop from the
front at 45 degrees, objects are added one at a time and the scene is imaged after each addition,
21 takes in all. Every object must stay readable by a ViT at the evaluation's 224 px: seen alone,
even a small one at the back spans `MIN_BOX` px (2x2 patches there), so the camera is narrow and
close and only about 8 objects fit in view at once. Hence the departures from OCID: take 0 already
shows `START_OBJECTS` (placed free), at most `MAX_OBJECTS` are on the table, and before an object
is added to a full table (or one with no room for it) the earliest-placed object that carries
nothing is taken away; each take still adds one new object. OCID-Ref's clutter levels are defined
by `take_id`, so the placement of the new object follows them:

* takes 0-9 (``free``): the new object goes to a random spot at least `FREE_CLEARANCE` from the others;
* takes 10-16 (``touching``): it is slid against an existing object until their surfaces are
  `TOUCH_GAP` apart (distances from ``mj_geomDistance``);
* takes 17-20 (``stacked``): it is dropped on a flat-topped object on the table that carries nothing,
  and kept only if physics settles it there, lifted off the table; otherwise the state is restored
  and another (spare object, base) pair is tried, then a touching placement, then a free one.

Every object lies inside the image (`_in_view`). Physics settles after every change. The objects of
a sequence come from a pool drawn up front from a small per-sequence attribute set
(`SEQUENCE_ATTRIBUTES`: 3 colours x 3 shapes x 2 sizes, each combination once per shuffled round),
so attributes are shared and a sentence needs more than one word to pick its object out; pool
objects not on the table are parked behind the camera without gravity. A take the caller's
`accept` rejects (the proxy: fewer than 12 distinct expressions to give) is undone and redrawn.
"""
from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Callable, Iterator

import numpy as np

from ..render import CameraRenderer  # first: it defaults MUJOCO_GL before MuJoCo loads GL

import mujoco  # noqa: E402

TAKES = 21
CLUTTER_LEVELS = {"free": range(0, 10), "touching": range(10, 17), "stacked": range(17, 21)}
# Referents (and landmarks) show a tight visible box of at least 2x2 ViT patches (16 px) at the
# evaluation's 224-px frame, which is the 640x480 image padded to 672 and shrunk by 3: 96 px here.
MIN_BOX = 2 * 16 * 3
MIN_PIXELS = 576              # a visible object this large (a quarter patch at 224 px) can be a distractor

# A palette a person would name, with rendered colours that read as that name under the lighting below.
COLOURS = {
    "red": (200, 30, 30), "green": (40, 150, 50), "blue": (30, 70, 210), "yellow": (235, 210, 30),
    "orange": (245, 125, 20), "purple": (120, 45, 170), "pink": (245, 130, 190), "white": (240, 240, 240),
    "black": (25, 25, 25),
}
TABLE_RGB = (120, 128, 140)
SHAPES = ("box", "cylinder", "ball", "capsule")
SIZES = ("small", "large")
# (shape, size) -> MuJoCo geom type, geom size; capsules lie on their side, the rest stand upright.
GEOMETRY = {
    ("box", "small"): ("box", (0.03, 0.03, 0.03)), ("box", "large"): ("box", (0.041, 0.041, 0.041)),
    ("cylinder", "small"): ("cylinder", (0.03, 0.03)), ("cylinder", "large"): ("cylinder", (0.041, 0.041)),
    ("ball", "small"): ("sphere", (0.03,)), ("ball", "large"): ("sphere", (0.041,)),
    ("capsule", "small"): ("capsule", (0.03, 0.015)), ("capsule", "large"): ("capsule", (0.041, 0.0205)),
}

CAMERA = "front"
CAMERA_FOVY = 12              # degrees: narrow, so objects at the back are nearly as large as at the front
CAMERA_DISTANCE = 1.32        # m to the table centre: a small object at the back of the view still spans MIN_BOX
FRAME_MARGIN = 2              # px kept between an object's projected bounding box and the image border
REGION = ((-0.17, -0.17), (0.17, 0.13))  # where positions are drawn (x, y); `_in_view` decides
SEQUENCE_ATTRIBUTES = 3, 3, 2  # colours, shapes, sizes of one sequence's objects: attributes are shared
START_OBJECTS = 5             # on the table at take 0, so the first image already has enough to describe
TAKE_TRIES = 20              # draws of a take until `accept` takes it
MAX_OBJECTS = 8               # on the table at once: more cannot all be free and in view at MIN_BOX
POOL_SIZE = START_OBJECTS + TAKES - 1 + 8  # objects per sequence: one new object per take, spares for stacking
FREE_CLEARANCE = 0.008        # m between a free object and its neighbours
TOUCH_GAP = 0.0005            # m left between surfaces when sliding an object against another
TOUCH_STRICT = 0.003          # m: surface distance that is clearly touching (also for `expressions`)
LIFTED = 0.005                # m above the table for an object to count as resting on another
PLACEMENT_TRIES = 200
SLIDE_STEPS = 8
STACK_TRIES = 6
SETTLE_STEPS, SETTLE_CHUNK, SETTLE_MIN_STEPS = 1000, 25, 100
SETTLED_SPEED, SETTLED_SPIN = 0.005, 0.5  # m/s, rad/s at rest (rolling friction leaves some angular jitter)


@dataclass(frozen=True)
class Item:
    """One object of a sequence's pool: what a person could name it by."""
    colour: str
    shape: str
    size: str

    @property
    def name(self) -> str:
        return f"{self.size} {self.colour} {self.shape}"


@dataclass
class SeenObject:
    """One object on the table as one take shows it."""
    instance_id: int
    item: Item
    pixels: int
    bbox: tuple[int, int, int, int] | None   # x1, y1, x2, y2 (exclusive), None when not visible
    image_x: float          # projected centre, px
    camera_distance: float  # m, centre to camera
    height: float           # m, centre above the table
    lifted: bool            # not touching the table

    @property
    def visible(self) -> bool:
        return self.pixels > 0

    @property
    def referable(self) -> bool:
        """Large enough, as seen, for a referent or a landmark."""
        return self.bbox is not None and min(self.bbox[2] - self.bbox[0], self.bbox[3] - self.bbox[1]) >= MIN_BOX

    @property
    def noticeable(self) -> bool:
        """Large enough, as seen, to count as a distractor that shares an attribute."""
        return self.pixels >= MIN_PIXELS


@dataclass
class Take:
    """One image of a sequence, its instance labels and the objects on the table then."""
    take_id: int
    rgb: np.ndarray          # [H, W, 3] uint8
    label: np.ndarray        # [H, W] uint16 instance id, 0 = table
    objects: list[SeenObject]
    gaps: np.ndarray         # [n, n] surface distances between `objects` (m, capped at 5 cm)

    def __post_init__(self) -> None:
        self._row = {o.instance_id: i for i, o in enumerate(self.objects)}

    def gap(self, a: SeenObject, b: SeenObject) -> float:
        return float(self.gaps[self._row[a.instance_id], self._row[b.instance_id]])

    @property
    def visible(self) -> list[SeenObject]:
        return [o for o in self.objects if o.visible]


def clutter_level(take_id: int) -> str:
    """OCID-Ref's clutter level of a take: ``free``, ``touching`` or ``stacked``."""
    return next(level for level, takes in CLUTTER_LEVELS.items() if take_id in takes)


def simulate_sequence(seq: int, *, seed: int = 0, width: int = 640, height: int = 480,
                      accept: Callable[[Take], bool] = lambda take: True) -> Iterator[Take]:
    """The 21 takes of one sequence: START_OBJECTS free at take 0, then one new object per take, the
    oldest one that carries nothing taken away first once MAX_OBJECTS are on the table. A take that
    `accept` rejects is undone and drawn again, up to TAKE_TRIES times (the last one is kept)."""
    rng = np.random.default_rng([seed, seq, 0])
    n_colours, n_shapes, n_sizes = SEQUENCE_ATTRIBUTES
    colours = rng.choice(list(COLOURS), n_colours, replace=False)
    shapes, sizes = rng.choice(SHAPES, n_shapes, replace=False), rng.choice(SIZES, n_sizes, replace=False)
    kinds = [Item(str(c), str(s), str(z)) for c in colours for s in shapes for z in sizes]
    pool = [kinds[i] for _ in range(-(-POOL_SIZE // len(kinds))) for i in rng.permutation(len(kinds))][:POOL_SIZE]
    table = Tabletop(pool, width, height)
    try:
        for take_id in range(TAKES):
            before = table.state()
            for attempt in range(TAKE_TRIES):
                table.restore(before)
                for _ in range(START_OBJECTS if take_id == 0 else 1):
                    if len(table.placed) >= MAX_OBJECTS:
                        table.remove_oldest()
                    while not table.add(clutter_level(take_id), rng):   # no room: make some
                        table.remove_oldest()
                take = table.observe(take_id)
                if accept(take):
                    break
            yield take
    finally:
        table.close()


class Tabletop:
    """One sequence's MuJoCo world: the table, the camera and the pool of objects, placed one at a time."""

    def __init__(self, pool: list[Item], width: int, height: int) -> None:
        self.pool = pool
        self.model = mujoco.MjModel.from_xml_string(_scene_xml(pool))
        self.data = mujoco.MjData(self.model)
        mujoco.mj_forward(self.model, self.data)
        self.camera = CameraRenderer(self.model, height, width)
        self.table = self.model.geom("table").id
        self.geoms = [self.model.geom(f"object{k}").id for k in range(len(pool))]
        self.bodies = [self.model.body(f"object{k}").id for k in range(len(pool))]
        self.placed: list[int] = []   # pool indices on the table, in order of addition
        self.instance: dict[int, int] = {}   # pool index -> instance id (1-based order of addition)
        self.width, self.height = width, height
        self.pose, self.intrinsics = self.camera.pose(self.data, CAMERA), self.camera.intrinsics(CAMERA)

    def add(self, level: str, rng: np.random.Generator) -> bool:
        """Adds one object as the clutter level asks, falling back to less clutter when it can't;
        False if there is no room for it at all."""
        attempts = {"free": [self._add_free], "touching": [self._add_touching, self._add_free],
                    "stacked": [self._add_stacked, self._add_touching, self._add_free]}[level]
        for attempt in attempts:
            if attempt(rng):
                self.instance[self.placed[-1]] = len(self.instance) + 1
                return True
            for k in range(len(self.pool)):
                if k not in self.placed:
                    self._park(k)
        return False

    def state(self) -> tuple:
        return (self.data.qpos.copy(), self.data.qvel.copy(), self.model.body_gravcomp.copy(), list(self.placed),
                dict(self.instance))

    def restore(self, state: tuple) -> None:
        qpos, qvel, gravcomp, placed, instance = state
        self.data.qpos[:], self.data.qvel[:], self.model.body_gravcomp[:] = qpos, qvel, gravcomp
        self.placed, self.instance = list(placed), dict(instance)
        mujoco.mj_kinematics(self.model, self.data)

    def remove_oldest(self) -> None:
        """Takes away the earliest-placed object that carries nothing, and lets the rest settle."""
        k = next((j for j in self.placed if not self._carries(j)), None)
        if k is None:
            raise RuntimeError("no room for an object on an empty table")
        self.placed.remove(k)
        self.model.body_gravcomp[self.bodies[k]] = 1
        self._park(k)
        self._settle()

    def _add_free(self, rng: np.random.Generator) -> bool:
        k = self._next_unused()
        for _ in range(PLACEMENT_TRIES):
            self._put(k, rng.uniform(*REGION), rng.uniform(0, 2 * math.pi))
            if (self._in_view(k) and all(self._gap(k, j) >= FREE_CLEARANCE for j in self.placed)
                    and self._keep_if(k, lambda: self._in_view(k))):
                return True
        return False

    def _add_touching(self, rng: np.random.Generator) -> bool:
        k = self._next_unused()
        on_table = [j for j in self.placed if not self._lifted(j)]
        for _ in range(PLACEMENT_TRIES):
            base = on_table[rng.integers(len(on_table))]
            angle = rng.uniform(0, 2 * math.pi)
            direction = np.array([math.cos(angle), math.sin(angle)])
            xy = self.data.xpos[self.bodies[base], :2] + 0.2 * direction
            yaw = rng.uniform(0, 2 * math.pi)
            for _ in range(SLIDE_STEPS):  # slide along `direction` until the surfaces are TOUCH_GAP apart
                self._put(k, xy, yaw)
                xy = xy - (self._gap(k, base, distmax=0.5) - TOUCH_GAP) * direction
            self._put(k, xy, yaw)
            if (abs(self._gap(k, base) - TOUCH_GAP) < TOUCH_GAP and self._in_view(k)
                    and all(self._gap(k, j) > 0 for j in self.placed)):
                if self._keep_if(k, lambda: self._in_view(k) and
                                 any(self._gap(k, j) < TOUCH_STRICT for j in self.placed)):
                    return True
        return False

    def _add_stacked(self, rng: np.random.Generator) -> bool:
        spares = [k for k in range(len(self.pool)) if k not in self.instance and k not in self.placed]
        for attempt in range(STACK_TRIES):
            bases = self._stack_bases()
            if not bases:
                return False
            k, base = spares[attempt % len(spares)], bases[rng.integers(len(bases))]
            top = self._top(base)
            xy = self.data.xpos[self.bodies[base], :2] + rng.uniform(-0.005, 0.005, 2)
            self._put(k, xy, rng.uniform(0, 2 * math.pi), z=top + _rest_height(self.pool[k]) + 0.003)
            if self._keep_if(k, lambda: self._gap(k, base) < TOUCH_STRICT and self._lifted(k) and self._in_view(k)
                             and self.data.xpos[self.bodies[k], 2] > self.data.xpos[self.bodies[base], 2]):
                return True
        return False

    def _keep_if(self, k: int, settled_ok: Callable[[], bool]) -> bool:
        """Settles the world with object `k` placed; undoes the placement unless `settled_ok()`."""
        qpos, qvel = self.data.qpos.copy(), self.data.qvel.copy()
        self.placed.append(k)
        self.model.body_gravcomp[self.bodies[k]] = 0
        self._settle()
        if settled_ok():
            return True
        self.placed.pop()
        self.data.qpos[:], self.data.qvel[:] = qpos, qvel
        self.model.body_gravcomp[self.bodies[k]] = 1
        self._park(k)
        return False

    def observe(self, take_id: int) -> Take:
        frame = self.camera.frame(self.data, CAMERA, depth=False)
        instance_of_geom = np.zeros(self.model.ngeom + 1, dtype=np.uint16)  # index geom id + 1; -1 -> 0
        for k in self.placed:
            instance_of_geom[self.geoms[k] + 1] = self.instance[k]
        label = instance_of_geom[frame.geom + 1]
        pixels = np.bincount(label.ravel(), minlength=len(self.instance) + 1)
        objects = []
        for k in self.placed:
            i, centre = self.instance[k], self.data.xpos[self.bodies[k]]
            in_camera = self.pose[:3, :3].T @ (centre - self.pose[:3, 3])
            objects.append(SeenObject(
                instance_id=i, item=self.pool[k], pixels=int(pixels[i]),
                bbox=_tight_box(label == i) if pixels[i] else None,
                image_x=float(self.intrinsics[0, 0] * in_camera[0] / in_camera[2] + self.intrinsics[0, 2]),
                camera_distance=float(np.linalg.norm(in_camera)), height=float(centre[2]), lifted=self._lifted(k)))
        gaps = np.array([[self._gap(k, j) if k != j else 0.0 for j in self.placed] for k in self.placed])
        return Take(take_id, frame.rgb, label, objects, gaps)

    def close(self) -> None:
        self.camera.close()

    # -- helpers --

    def _next_unused(self) -> int:
        return next(k for k in range(len(self.pool)) if k not in self.instance and k not in self.placed)

    def _put(self, k: int, xy, yaw: float, z: float | None = None) -> None:
        """Puts object `k`, still, in its rest pose on the table (or at height `z`)."""
        joint = self.model.body_jntadr[self.bodies[k]]
        qpos, dof = self.model.jnt_qposadr[joint], self.model.jnt_dofadr[joint]
        item = self.pool[k]
        self.data.qpos[qpos:qpos + 3] = (xy[0], xy[1], _rest_height(item) + 0.001 if z is None else z)
        self.data.qpos[qpos + 3:qpos + 7] = _rest_orientation(item, yaw)
        self.data.qvel[dof:dof + 6] = 0
        mujoco.mj_kinematics(self.model, self.data)

    def _park(self, k: int) -> None:
        joint = self.model.body_jntadr[self.bodies[k]]
        qpos = self.model.jnt_qposadr[joint]
        self.data.qpos[qpos:qpos + 7] = self.model.qpos0[qpos:qpos + 7]
        mujoco.mj_kinematics(self.model, self.data)

    def _settle(self) -> None:
        for steps in range(SETTLE_CHUNK, SETTLE_STEPS + 1, SETTLE_CHUNK):
            mujoco.mj_step(self.model, self.data, nstep=SETTLE_CHUNK)
            velocity = np.abs(self.data.qvel.reshape(-1, 6))  # free joints: linear, angular
            at_rest = velocity[:, :3].max() < SETTLED_SPEED and velocity[:, 3:].max() < SETTLED_SPIN
            if steps >= SETTLE_MIN_STEPS and at_rest:
                break
        mujoco.mj_kinematics(self.model, self.data)

    def _gap(self, k: int, j: int, distmax: float = 0.05) -> float:
        return mujoco.mj_geomDistance(self.model, self.data, self.geoms[k], self.geoms[j], distmax, None)

    def _lifted(self, k: int) -> bool:
        return mujoco.mj_geomDistance(self.model, self.data, self.geoms[k], self.table, 0.05, None) > LIFTED

    def _in_view(self, k: int) -> bool:
        """The corners of the object's bounding box all project inside the image (FRAME_MARGIN in); a
        ball's box is aligned with the world, as it rolls."""
        g = self.geoms[k]
        centre, half = self.model.geom_aabb[g, :3], self.model.geom_aabb[g, 3:]
        signs = np.array([[sx, sy, sz] for sx in (-1, 1) for sy in (-1, 1) for sz in (-1, 1)])
        rotation = np.eye(3) if self.pool[k].shape == "ball" else self.data.geom_xmat[g].reshape(3, 3)
        corners = self.data.geom_xpos[g] + (centre + signs * half) @ rotation.T
        in_camera = (corners - self.pose[:3, 3]) @ self.pose[:3, :3]
        uv = in_camera[:, :2] / in_camera[:, 2:] * np.diag(self.intrinsics)[:2] + self.intrinsics[:2, 2]
        return bool((uv >= FRAME_MARGIN).all() and (uv[:, 0] <= self.width - FRAME_MARGIN).all()
                    and (uv[:, 1] <= self.height - FRAME_MARGIN).all())

    def _flat_top_up(self, k: int) -> bool:
        """A box with a face up or an upright cylinder."""
        up = np.abs(self.data.xmat[self.bodies[k]].reshape(3, 3)[2])  # world-z of the local axes
        return {"box": up.max() > 0.98, "cylinder": up[2] > 0.98}.get(self.pool[k].shape, False)

    def _stack_bases(self) -> list[int]:
        """Objects on the table (no towers) with a flat top facing up and nothing resting on them."""
        return [j for j in self.placed if not self._lifted(j) and self._flat_top_up(j) and not self._carries(j)]

    def _carries(self, j: int) -> bool:
        """Some placed object rests on `j`."""
        return any(self._gap(i, j) < TOUCH_STRICT and self._lifted(i) and
                   self.data.xpos[self.bodies[i], 2] > self.data.xpos[self.bodies[j], 2]
                   for i in self.placed if i != j)

    def _top(self, k: int) -> float:
        """Height of the top face of an upright object."""
        half = GEOMETRY[(self.pool[k].shape, self.pool[k].size)][1]
        return float(self.data.xpos[self.bodies[k], 2]) + (half[0] if self.pool[k].shape == "box" else half[1])


def _rest_height(item: Item) -> float:
    kind, size = GEOMETRY[(item.shape, item.size)]
    return size[1] if kind == "cylinder" else size[0]  # capsules lie on their side: their radius


def _rest_orientation(item: Item, yaw: float) -> np.ndarray:
    quat = np.array([math.cos(yaw / 2), 0.0, 0.0, math.sin(yaw / 2)])
    if item.shape == "capsule":  # lying on its side
        side = np.array([math.cos(math.pi / 4), 0.0, math.sin(math.pi / 4), 0.0])
        mujoco.mju_mulQuat(quat, quat.copy(), side)
    return quat


def _scene_xml(pool: list[Item]) -> str:
    """Table slab filling the view, a 45-degree front camera, and the pool parked behind the camera."""
    bodies = []
    for k, item in enumerate(pool):
        kind, size = GEOMETRY[(item.shape, item.size)]
        rgba = " ".join(f"{c / 255:.4f}" for c in COLOURS[item.colour])
        geom = f'<geom name="object{k}" type="{kind}" size="{" ".join(map(str, size))}" rgba="{rgba} 1"/>'
        bodies.append(f'<body name="object{k}" pos="{0.2 * k - 3:.2f} -4 1" gravcomp="1"><freejoint/>{geom}</body>')
    table = " ".join(f"{c / 255:.4f}" for c in TABLE_RGB)
    return f"""<mujoco model="ocid_ref_proxy">
  <option timestep="0.002" integrator="implicitfast" cone="elliptic"><flag multiccd="enable"/></option>
  <visual><headlight ambient="0.45 0.45 0.45" diffuse="0.35 0.35 0.35" specular="0.05 0.05 0.05"/></visual>
  <default><geom condim="6" friction="0.9 0.02 0.002" density="500"/></default>
  <worldbody>
    <light directional="true" dir="0.3 0.6 -1" diffuse="0.45 0.45 0.45" specular="0.05 0.05 0.05" castshadow="false"/>
    <geom name="table" type="plane" size="1.6 1.6 0.1" pos="0 0.6 0" rgba="{table} 1"/>
    <camera name="{CAMERA}" pos="{_camera_position()}" xyaxes="1 0 0 0 0.7071 0.7071" fovy="{CAMERA_FOVY}"/>
    {chr(10).join(bodies)}
  </worldbody>
</mujoco>"""


def _camera_position() -> str:
    """45 degrees above the table centre, from the front (-y)."""
    offset = CAMERA_DISTANCE * math.sqrt(0.5)
    return f"0 {-offset:.4f} {offset:.4f}"


def _tight_box(mask: np.ndarray) -> tuple[int, int, int, int]:
    rows, cols = np.flatnonzero(mask.any(axis=1)), np.flatnonzero(mask.any(axis=0))
    return int(cols[0]), int(rows[0]), int(cols[-1]) + 1, int(rows[-1]) + 1
