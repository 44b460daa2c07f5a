"""A MuJoCo-rendered stand-in for the ARC 2017 suction-based grasping dataset (Zeng et al.), written in
ARC's exact layout, so the grasp-affordance evaluation runs end to end without the real, manually
annotated data:

    train-split.txt, test-split.txt         one six-digit id per line
    shift-split.txt                         only with n_shift > 0: the shifted test split (below), ids after test's
    color-input/<id>.png                    RGB;  color-background/<id>.png: same camera, empty tote
    depth-input/<id>.png                    uint16, depth along the optical axis in 0.1 mm (depth-background alike)
    label/<id>.png                          L: 0 negative, 128 positive (suctionable), 255 neutral
    camera-intrinsics/<id>.txt              3x3;  camera-pose/<id>.txt: 4x4 camera-to-world (OpenCV axes)
    proxy.json                              parameters and summary, written last: marks a complete run

Scene, one per image: a tote (floor + 4 walls) on a table, 5-15 random primitives (box, cylinder,
sphere, capsule, ellipsoid; random sizes, colours, some checker/gradient textures) dropped at random
orientations from 3-6 columns at random places over the tote and settled by 3 s of physics. The camera looks at the tote from 20-35 degrees
off vertical with jittered azimuth, distance, target and roll; fovy is fixed (`CAMERA_FOVY_DEG`). The
background images are the same camera with the objects moved out of view.

Shift split (``n_shift`` images, ``shift-split.txt``; real ARC has none): a test set under a shift the
head never saw in training. Scenes, physics and the label rule are the same; two things change:

* camera pose: 40-50 degrees off vertical (train/test: 20-35) and looking along the tote's long axis,
  from its +x or -x end (azimuth 0 or 180 +- 25 degrees; train/test: the -y side, -90 +- 25), so the
  tote, its walls and the light fall differently in the frame.
* object looks: every object wears a stripe texture (train/test objects are plain or checker/gradient;
  no stripes anywhere) of two fully saturated complementary hues (HSV s = v = 1: a channel at 0 and
  one at 1), while train/test plain colours are drawn inside [0.05, 0.95]^3. (Train/test colours
  cover every hue, so the disjoint part is the texture kind and full saturation, not the hue.)

Shift images draw from a random stream of their own (last paragraph) and take the ids after test's:
the train/test files are byte-identical with or without them, and with n_shift = 0 the output,
``proxy.json`` included, is what it was before the split existed.

Label rule, per pixel, from the rendered depth and per-geom segmentation (no annotation involved):

* each object pixel's depth is back-projected to a world point, and the normal there is the analytic
  normal of its primitive (`primitive_normals`); ``tilt`` is the angle between that normal and world
  up (the suction cup comes in from above the open tote), ``spread`` the angular standard deviation
  of normals in a 7x7 window (curvature), ``inset`` the distance in pixels to the nearest
  segmentation boundary (``cv2.distanceTransform``).
* 128 positive (suctionable): object pixel with tilt <= 25 deg, spread <= 3 deg and inset >= 6 px.
* 0 negative: tote and table pixels; object pixels with inset < 3 px (edge band), tilt > 45 deg
  (steep) or spread > 9 deg (strongly curved).
* 255 neutral: object pixels between those thresholds, negatives within 3 px of a positive (the
  unlabelled band annotators leave), and, to mimic sparse manual annotation, a random 0-25% of the
  objects and 0-2 random rectangles per image.

Tilt is measured from world up rather than from the camera ray because the camera is 20-35 degrees
(shift: 40-50) off vertical: horizontal tops sit 20-35 degrees (up to ~57 at the far image edge) off the ray, so a
ray-relative threshold would label flat tops positive only in the near half of the image.

The consumer pads each label map to a square and resizes it to 80x80 with NEAREST, dropping images
whose labels are all neutral; a scene whose sampled labels lack 0 or 128 is redrawn with the next
attempt's seed (shift images alike). Everything is derived from ``np.random.default_rng([seed, index,
attempt])`` (shift images: with ``SHIFT_STREAM`` appended), so the same arguments give byte-identical files.
"""
from __future__ import annotations

import math
import re
from dataclasses import dataclass
from pathlib import Path

import cv2
import numpy as np

from ..render import CameraRenderer, backproject  # first: it defaults MUJOCO_GL before MuJoCo loads GL

import mujoco  # noqa: E402

from .files import MARKER, finished_summary, png  # noqa: E402
from ..io import TMP_MARK, write_bytes, write_json  # noqa: E402
from ..parts import parallel_map  # noqa: E402

GENERATOR_VERSION = 2
SUBDIRS = {
    "color-input": ".png", "color-background": ".png", "depth-input": ".png", "depth-background": ".png",
    "label": ".png", "camera-intrinsics": ".txt", "camera-pose": ".txt",
}
NEGATIVE, POSITIVE, NEUTRAL = 0, 128, 255
DEPTH_UNITS_PER_METRE = 10000
CONSUMER_GRID = 80

CAMERA = "view"
CAMERA_FOVY_DEG = 45.0
CAMERA_TILT_DEG = (20.0, 35.0)      # off vertical, train/test
CAMERA_AZIMUTH_DEG = -90.0          # the -y side of the tote, train/test
CAMERA_AZIMUTH_JITTER_DEG = 25.0
SHIFT_TILT_DEG = (40.0, 50.0)
SHIFT_AZIMUTHS_DEG = (0.0, 180.0)   # the +x and -x ends of the tote
SHIFT_STREAM = 1                    # last seed word of shift images: a stream train/test never use
SHIFT_SPLIT = "shift-split.txt"
STRIPE_PERIOD_TEXELS = (3, 7)       # texels per stripe, [low, high), on a 32-texel cube face
OBJECT_TEXTURE_RES = 32
TOTE_INNER_HALF = (0.28, 0.20)      # metres
TOTE_WALL_HEIGHT = 0.16             # above the table
TOTE_WALL_HALF_THICKNESS = 0.01
TOTE_BASE = 0.03                    # tote floor height above the table
SETTLE_STEPS = 600                  # 3 s: the 90th-percentile fastest object is then below ~1.5 cm/s
TIMESTEP = 0.005
MAX_ATTEMPTS = 10
COLUMN_SPACING = 0.16               # metres between drop columns: two of the largest primitives fit

POSITIVE_MAX_TILT_DEG = 25.0
POSITIVE_MAX_SPREAD_DEG = 3.0
POSITIVE_MIN_INSET_PX = 6
NEGATIVE_MIN_TILT_DEG = 45.0
NEGATIVE_MIN_SPREAD_DEG = 9.0
NEGATIVE_MAX_INSET_PX = 3
SPREAD_WINDOW_PX = 7
NEUTRAL_BAND_PX = 3

SHAPE_WEIGHTS = {"box": 0.35, "cylinder": 0.25, "sphere": 0.13, "capsule": 0.13, "ellipsoid": 0.14}


@dataclass
class Sample:
    """One rendered image pair with its labels and camera, as written to disk."""
    rgb: np.ndarray
    depth: np.ndarray
    background_rgb: np.ndarray
    background_depth: np.ndarray
    label: np.ndarray
    intrinsics: np.ndarray
    pose: np.ndarray


def generate(out: Path, *, n_train: int = 48, n_test: int = 16, n_shift: int = 0, seed: int = 0, width: int = 640,
             height: int = 480, workers: int = 1) -> dict:
    """Write the dataset to `out` and return its summary; skips when `out` already holds a complete one
    made with the same parameters (the marker file is written last, so an interrupted run regenerates).
    Images are rendered by `workers` processes; each derives from its own seed, so any count gives the
    same bytes. `n_shift` > 0 adds the shift split (module docstring); only then is it a parameter,
    so markers of runs without it stay valid."""
    out = Path(out)
    parameters = {"version": GENERATOR_VERSION, "n_train": n_train, "n_test": n_test, "seed": seed,
                  "width": width, "height": height}
    if n_shift:
        parameters["n_shift"] = n_shift
    marker = out / MARKER
    recorded = finished_summary(marker, parameters)
    if recorded is not None:
        return recorded
    for sub in SUBDIRS:
        (out / sub).mkdir(parents=True, exist_ok=True)

    first_shift = n_train + n_test
    ids = [f"{i:06d}" for i in range(first_shift + n_shift)]
    label_counts = np.zeros((2, 3), dtype=np.int64)        # rows: train + test, shift
    redraws = [0, 0]
    jobs = [(out, seed, index, width, height, index >= first_shift) for index in range(len(ids))]
    for index, (attempt, counts) in enumerate(parallel_map(_render_and_write, jobs, workers, chunksize=8)):
        redraws[index >= first_shift] += attempt
        label_counts[int(index >= first_shift)] += counts
    _remove_stale(out, ids)
    write_bytes(out / "train-split.txt", "".join(f"{i}\n" for i in ids[:n_train]).encode())
    write_bytes(out / "test-split.txt", "".join(f"{i}\n" for i in ids[n_train:first_shift]).encode())
    if n_shift:
        write_bytes(out / SHIFT_SPLIT, "".join(f"{i}\n" for i in ids[first_shift:]).encode())
    else:
        (out / SHIFT_SPLIT).unlink(missing_ok=True)         # of an earlier run: its images are gone

    summary = {"train": n_train, "test": n_test, "redraws": redraws[0], "label_fraction": _fractions(label_counts[0])}
    if n_shift:
        summary["shift"] = {"images": n_shift, "redraws": redraws[1], "label_fraction": _fractions(label_counts[1])}
    write_json(marker, {"parameters": parameters, "summary": summary}, indent=2, sort_keys=False)
    return summary


def _fractions(counts: np.ndarray) -> dict[str, float]:
    fractions = counts / max(1, counts.sum())
    return {name: round(float(f), 6) for name, f in zip(("negative", "positive", "neutral"), fractions)}


def _render_and_write(job: tuple[Path, int, int, int, int, bool]) -> tuple[int, np.ndarray]:
    """Render image `index`, write its files; (redraws, label counts). Runs in a worker process."""
    out, seed, index, width, height, shift = job
    sample, attempt = render_labelled(seed, index, width, height, shift)
    _write_sample(out, f"{index:06d}", sample)
    return attempt, np.array([np.count_nonzero(sample.label == v) for v in (NEGATIVE, POSITIVE, NEUTRAL)])


def render_labelled(seed: int, index: int, width: int, height: int, shift: bool = False) -> tuple[Sample, int]:
    """One image whose labels survive the consumer's downsampling, and the attempt that produced it;
    `shift`: a shift-split image, from its own random stream."""
    for attempt in range(MAX_ATTEMPTS):
        rng = np.random.default_rng([seed, index, attempt, SHIFT_STREAM] if shift else [seed, index, attempt])
        sample = render_scene(rng, width, height, shift)
        if all(np.isin([NEGATIVE, POSITIVE], grid).all() for grid in consumer_grids(sample.label)):
            return sample, attempt
    raise RuntimeError(f"image {index}: no scene with both positive and negative labels in {MAX_ATTEMPTS} attempts")


def render_scene(rng: np.random.Generator, width: int, height: int, shift: bool = False) -> Sample:
    """Build, settle and render one random tote scene, then label it; `shift`: the shift split's
    camera and object looks (module docstring)."""
    model = mujoco.MjModel.from_xml_string(scene_xml(rng, shift))
    if shift:
        paint_stripes(model, rng)
    data = mujoco.MjData(model)
    for _ in range(SETTLE_STEPS):
        mujoco.mj_step(model, data)
    mujoco.mj_forward(model, data)
    with CameraRenderer(model, height, width) as camera:
        frame = camera.frame(data, CAMERA)
        intrinsics, pose = camera.intrinsics(CAMERA), camera.pose(data, CAMERA)
        label = suction_labels(frame.depth, frame.geom, intrinsics, pose, model, data)
        _move_objects_out_of_view(model, data)
        background = camera.frame(data, CAMERA, segmentation=False)
    _blank_sparse_annotation(label, frame.geom, np.flatnonzero(model.geom_bodyid > 0), rng)
    return Sample(frame.rgb, frame.depth, background.rgb, background.depth, label, intrinsics, pose)


def scene_xml(rng: np.random.Generator, shift: bool = False) -> str:
    """MJCF of a tote on a table, a jittered camera and 5-15 primitives stacked in columns above the tote
    (columns, so that no two start interpenetrating) at random places (`drop_columns`). With `shift`,
    the shift camera, and every object gets a placeholder ``stripes<i>`` texture for `paint_stripes`."""
    hx, hy = TOTE_INNER_HALF
    wall_half_z = TOTE_WALL_HEIGHT / 2
    t = TOTE_WALL_HALF_THICKNESS
    floor_rgb, wall_rgb, table_rgb = rng.uniform(0.15, 0.7, 3), rng.uniform(0.1, 0.6, 3), rng.uniform(0.3, 0.8, 3)
    wall_centres_and_halves = [(0, hy + t, hx + 2 * t, t), (0, -hy - t, hx + 2 * t, t),
                               (hx + t, 0, t, hy), (-hx - t, 0, t, hy)]
    walls = "".join(
        f'<geom type="box" pos="{_floats((x, y, wall_half_z))}" size="{_floats((sx, sy, wall_half_z))}" '
        f'rgba="{_floats(wall_rgb)} 1"/>' for x, y, sx, sy in wall_centres_and_halves)
    light_dir = (*rng.uniform(-0.3, 0.3, 2), -1.0)

    assets = [
        _texture("floor", "2d", rng, floor_rgb, 256),
        f'<material name="floor" texture="floor" texrepeat="{rng.uniform(2, 8):.3f} {rng.uniform(2, 8):.3f}"/>',
        _texture("table", "2d", rng, table_rgb, 256),
        '<material name="table" texture="table" texrepeat="6 6"/>',
    ]
    bodies = []
    columns = drop_columns(rng)
    column_tops = [TOTE_BASE] * len(columns)
    for i in range(int(rng.integers(5, 16))):
        shape = rng.choice(list(SHAPE_WEIGHTS), p=list(SHAPE_WEIGHTS.values()))
        size, radius = _shape_size(shape, rng)
        column = i % len(columns)
        x, y = columns[column] + rng.uniform(-0.01, 0.01, 2)
        z = column_tops[column] + radius + 0.01
        column_tops[column] = z + radius
        quat = rng.normal(size=4)
        quat /= np.linalg.norm(quat)
        if shift:
            assets.append(f'<texture name="stripes{i}" type="cube" builtin="flat" rgb1="1 1 1" '
                          f'width="{OBJECT_TEXTURE_RES}" height="{OBJECT_TEXTURE_RES}"/>')
            assets.append(f'<material name="object{i}" texture="stripes{i}"/>')
            bodies.append(f'<body pos="{_floats((x, y, z))}" quat="{_floats(quat)}"><freejoint/>'
                          f'<geom type="{shape}" size="{_floats(size)}" material="object{i}"/></body>')
            continue
        colour = rng.uniform(0.05, 0.95, 3)
        if rng.random() < 0.25:
            assets.append(_texture(f"object{i}", "cube", rng, colour, OBJECT_TEXTURE_RES))
            assets.append(f'<material name="object{i}" texture="object{i}"/>')
            look = f'material="object{i}"'
        else:
            look = f'rgba="{_floats(colour)} 1"'
        bodies.append(f'<body pos="{_floats((x, y, z))}" quat="{_floats(quat)}"><freejoint/>'
                      f'<geom type="{shape}" size="{_floats(size)}" {look}/></body>')

    return f"""<mujoco model="tote">
  <option timestep="{TIMESTEP}" integrator="implicitfast"><flag multiccd="enable"/></option>
  <default><geom condim="6" friction="1 0.02 0.005"/></default>
  <statistic extent="1" center="0 0 0"/>
  <visual><map znear="0.1" zfar="10"/><headlight ambient="0.3 0.3 0.3" diffuse="0.4 0.4 0.4"/></visual>
  <asset>{''.join(assets)}</asset>
  <worldbody>
    <light directional="true" pos="0 0 2" dir="{_floats(light_dir)}" diffuse="{_floats([rng.uniform(0.35, 0.6)] * 3)}"/>
    <geom name="table" type="plane" size="2 2 0.1" material="table"/>
    <geom name="tote-floor" type="box" pos="0 0 {TOTE_BASE / 2}" size="{hx} {hy} {TOTE_BASE / 2}" material="floor"/>
    {walls}
    {_camera_xml(rng, shift)}
    {''.join(bodies)}
  </worldbody>
</mujoco>"""


def paint_stripes(model: mujoco.MjModel, rng: np.random.Generator) -> None:
    """Fill every ``stripes<i>`` cube texture of `model` (before a renderer uploads it) with stripes of
    two complementary, fully saturated hues at a random period and direction: a texture kind and
    palette the train/test images never use. MJCF has no stripe builtin, hence writing `tex_data`."""
    for tex in range(model.ntex):
        if not mujoco.mj_id2name(model, mujoco.mjtObj.mjOBJ_TEXTURE, tex).startswith("stripes"):
            continue
        width, height, channels = model.tex_width[tex], model.tex_height[tex], model.tex_nchannel[tex]
        hue = rng.uniform(0, 1)
        colours = np.array([_saturated(hue), _saturated(hue + 0.5)])
        period = int(rng.integers(*STRIPE_PERIOD_TEXELS))
        along_row, along_column = [(1, 0), (0, 1), (1, 1), (1, -1)][int(rng.integers(4))]
        rows, cols = np.mgrid[:height, :width]
        phase = ((rows % width) * along_row + cols * along_column) // period % 2   # per face (faces stack in rows)
        texels = np.round(colours[phase] * 255).astype(np.uint8)
        start = model.tex_adr[tex]
        model.tex_data[start:start + width * height * channels] = texels[..., :channels].reshape(-1)


def _saturated(hue: float) -> np.ndarray:
    """RGB in [0, 1] of `hue` (turns) at full saturation and value."""
    return np.clip(np.abs((hue * 6 + np.array([0.0, 4.0, 2.0])) % 6 - 3) - 1, 0, 1)


def drop_columns(rng: np.random.Generator) -> list[np.ndarray]:
    """3-6 drop points anywhere over the tote floor, COLUMN_SPACING apart: objects land in new places
    in every scene, so an image-blind prior map of where grasps are stays weak."""
    hx, hy = TOTE_INNER_HALF
    wanted, columns = int(rng.integers(3, 7)), []
    for _ in range(400):
        p = rng.uniform([-0.75 * hx, -0.7 * hy], [0.75 * hx, 0.7 * hy])
        if all(np.hypot(*(p - q)) >= COLUMN_SPACING for q in columns):
            columns.append(p)
            if len(columns) == wanted:
                break
    return columns


def suction_labels(depth: np.ndarray, geom: np.ndarray, intrinsics: np.ndarray, pose: np.ndarray,
                   model: mujoco.MjModel, data: mujoco.MjData) -> np.ndarray:
    """The geometric label map (module docstring) of one rendered view, before sparse-annotation
    blanking; uint8 [H, W]. `pose` is camera-to-world; `data` holds the state that was rendered."""
    points = backproject(depth, intrinsics) @ pose[:3, :3].T + pose[:3, 3]
    on_object = (geom >= 0) & (model.geom_bodyid[np.maximum(geom, 0)] > 0)
    normal = np.zeros(points.shape, dtype=np.float32)
    for geom_id in np.unique(geom[on_object]):
        mask = geom == geom_id
        rotation = data.geom_xmat[geom_id].reshape(3, 3)
        local = (points[mask] - data.geom_xpos[geom_id]) @ rotation
        normal[mask] = primitive_normals(int(model.geom_type[geom_id]), model.geom_size[geom_id], local) @ rotation.T
    tilt = np.degrees(np.arccos(np.clip(normal[..., 2], -1, 1)))
    mean_length = np.linalg.norm(cv2.blur(normal, (SPREAD_WINDOW_PX, SPREAD_WINDOW_PX)), axis=-1)
    spread = np.degrees(np.sqrt(2 * np.clip(1 - mean_length, 0, None)))

    boundary = np.zeros(geom.shape, dtype=bool)
    horizontal, vertical = geom[:, 1:] != geom[:, :-1], geom[1:] != geom[:-1]
    boundary[:, 1:] |= horizontal
    boundary[:, :-1] |= horizontal
    boundary[1:] |= vertical
    boundary[:-1] |= vertical
    inset = cv2.distanceTransform((~boundary).astype(np.uint8), cv2.DIST_L2, 5)

    positive = on_object & (tilt <= POSITIVE_MAX_TILT_DEG) & (spread <= POSITIVE_MAX_SPREAD_DEG) \
        & (inset >= POSITIVE_MIN_INSET_PX)
    negative = ~on_object | (inset < NEGATIVE_MAX_INSET_PX) | (tilt > NEGATIVE_MIN_TILT_DEG) \
        | (spread > NEGATIVE_MIN_SPREAD_DEG)
    band = 2 * NEUTRAL_BAND_PX + 1
    near_positive = cv2.dilate(positive.astype(np.uint8), np.ones((band, band), np.uint8)) > 0

    label = np.full(geom.shape, NEUTRAL, dtype=np.uint8)
    label[negative & ~near_positive] = NEGATIVE
    label[positive] = POSITIVE
    return label


def primitive_normals(geom_type: int, size: np.ndarray, local: np.ndarray) -> np.ndarray:
    """Unit outward normals [N, 3] of a primitive at points [N, 3] in its own frame. Analytic rather than
    from depth differences, because MuJoCo draws curved primitives as flat facets: their depth is
    piecewise planar while their shading (smooth normals) is not."""
    if geom_type == mujoco.mjtGeom.mjGEOM_BOX:
        axis = np.argmax(np.abs(local) / size, axis=1)
        normal = np.zeros_like(local)
        normal[np.arange(len(local)), axis] = np.sign(local[np.arange(len(local)), axis])
    elif geom_type == mujoco.mjtGeom.mjGEOM_SPHERE:
        normal = local
    elif geom_type == mujoco.mjtGeom.mjGEOM_ELLIPSOID:
        normal = local / size ** 2
    elif geom_type == mujoco.mjtGeom.mjGEOM_CYLINDER:
        radius, half_length = size[0], size[1]
        radial = np.linalg.norm(local[:, :2], axis=1)
        on_cap = np.abs(local[:, 2]) - half_length > radial - radius
        cap_normal = np.zeros_like(local)
        cap_normal[:, 2] = np.sign(local[:, 2])
        normal = np.where(on_cap[:, None], cap_normal, local * [1, 1, 0])
    elif geom_type == mujoco.mjtGeom.mjGEOM_CAPSULE:
        nearest_on_axis = np.zeros_like(local)
        nearest_on_axis[:, 2] = np.clip(local[:, 2], -size[1], size[1])
        normal = local - nearest_on_axis
    else:
        raise ValueError(f"no analytic normal for geom type {geom_type}")
    return normal / (np.linalg.norm(normal, axis=1, keepdims=True) + 1e-12)


def consumer_grids(label: np.ndarray) -> list[np.ndarray]:
    """The label pixels the consumer keeps: padded (centred) to a square, resized to 80x80 NEAREST, at
    both sampling phases in use (cell starts: cv2, torch; cell centres: PIL). For 640x480 the padding
    is a multiple of the 8 px cell, so top, bottom or centred padding all sample the same pixels."""
    height, width = label.shape
    side = max(height, width)
    grids = []
    for phase in (0.0, 0.5):
        coords = np.floor((np.arange(CONSUMER_GRID) + phase) * side / CONSUMER_GRID).astype(int)
        rows, cols = coords - (side - height) // 2, coords - (side - width) // 2
        grids.append(label[np.ix_(rows[(rows >= 0) & (rows < height)], cols[(cols >= 0) & (cols < width)])])
    return grids


def _blank_sparse_annotation(label: np.ndarray, geom: np.ndarray, object_geoms: np.ndarray,
                             rng: np.random.Generator) -> None:
    """Set a random share of objects and a few rectangles to neutral, as a sparse annotator would leave them."""
    skipped = object_geoms[rng.random(len(object_geoms)) < rng.uniform(0, 0.25)]
    label[np.isin(geom, skipped)] = NEUTRAL
    height, width = label.shape
    for _ in range(int(rng.integers(0, 3))):
        h, w = int(rng.uniform(0.1, 0.3) * height), int(rng.uniform(0.1, 0.3) * width)
        top, left = int(rng.integers(0, height - h)), int(rng.integers(0, width - w))
        label[top:top + h, left:left + w] = NEUTRAL


def _move_objects_out_of_view(model: mujoco.MjModel, data: mujoco.MjData) -> None:
    """Park every free body far behind the far clipping plane, for the background images."""
    for joint in range(model.njnt):
        address = model.jnt_qposadr[joint]
        data.qpos[address:address + 3] = (100.0 + joint, 100.0, 100.0)
    mujoco.mj_forward(model, data)


def _camera_xml(rng: np.random.Generator, shift: bool = False) -> str:
    """A camera on the -y side of the tote, 20-35 deg from vertical, looking at a jittered target;
    `shift`: at the +x or -x end, 40-50 deg from vertical."""
    if shift:
        tilt_range, centre = SHIFT_TILT_DEG, SHIFT_AZIMUTHS_DEG[int(rng.integers(len(SHIFT_AZIMUTHS_DEG)))]
    else:
        tilt_range, centre = CAMERA_TILT_DEG, CAMERA_AZIMUTH_DEG
    jitter = CAMERA_AZIMUTH_JITTER_DEG
    tilt, azimuth, roll = np.radians([rng.uniform(*tilt_range), centre + rng.uniform(-jitter, jitter),
                                      rng.uniform(-5, 5)])
    distance = rng.uniform(0.6, 0.72)
    target = np.array([*rng.uniform(-0.03, 0.03, 2), TOTE_BASE])
    position = target + distance * np.array(
        [math.cos(azimuth) * math.sin(tilt), math.sin(azimuth) * math.sin(tilt), math.cos(tilt)])
    forward = (target - position) / distance
    right = np.cross(forward, [0.0, 0.0, 1.0])
    right /= np.linalg.norm(right)
    up = np.cross(right, forward)
    x_axis = math.cos(roll) * right + math.sin(roll) * up
    y_axis = -math.sin(roll) * right + math.cos(roll) * up
    return (f'<camera name="{CAMERA}" pos="{_floats(position)}" xyaxes="{_floats([*x_axis, *y_axis])}" '
            f'fovy="{CAMERA_FOVY_DEG}"/>')


def _shape_size(shape: str, rng: np.random.Generator) -> tuple[np.ndarray, float]:
    """MJCF size of a random primitive and the radius of a sphere that bounds it."""
    if shape == "box":
        size = rng.uniform(0.02, 0.07, 3)
        return size, float(np.linalg.norm(size))
    if shape == "cylinder":
        size = np.array([rng.uniform(0.02, 0.055), rng.uniform(0.015, 0.06)])
        return size, float(np.linalg.norm(size))
    if shape == "sphere":
        size = rng.uniform(0.015, 0.045, 1)
        return size, float(size[0])
    if shape == "capsule":
        size = np.array([rng.uniform(0.012, 0.035), rng.uniform(0.015, 0.05)])
        return size, float(size.sum())
    size = rng.uniform(0.015, 0.05, 3)
    return size, float(size.max())


def _texture(name: str, kind: str, rng: np.random.Generator, colour: np.ndarray, resolution: int) -> str:
    """A checker or gradient texture around `colour`."""
    other = np.clip(colour + rng.uniform(-0.35, 0.35, 3), 0, 1)
    builtin = "checker" if rng.random() < 0.6 else "gradient"
    return (f'<texture name="{name}" type="{kind}" builtin="{builtin}" rgb1="{_floats(colour)}" '
            f'rgb2="{_floats(other)}" width="{resolution}" height="{resolution}"/>')


def _floats(values) -> str:
    return " ".join(f"{float(v):.6g}" for v in values)


def _write_sample(out: Path, image_id: str, sample: Sample) -> None:
    write_bytes(out / "color-input" / f"{image_id}.png", png(sample.rgb[..., ::-1]))
    write_bytes(out / "color-background" / f"{image_id}.png", png(sample.background_rgb[..., ::-1]))
    write_bytes(out / "depth-input" / f"{image_id}.png", png(_depth_units(sample.depth)))
    write_bytes(out / "depth-background" / f"{image_id}.png", png(_depth_units(sample.background_depth)))
    write_bytes(out / "label" / f"{image_id}.png", png(sample.label))
    write_bytes(out / "camera-intrinsics" / f"{image_id}.txt", _matrix_text(sample.intrinsics))
    write_bytes(out / "camera-pose" / f"{image_id}.txt", _matrix_text(sample.pose))


def _remove_stale(out: Path, ids: list[str]) -> None:
    """Drop images and temporary files of an earlier, larger or interrupted run."""
    for sub, suffix in SUBDIRS.items():
        expected = {f"{i}{suffix}" for i in ids}
        for path in (out / sub).iterdir():
            if path.name not in expected and re.fullmatch(rf"\d+\.(png|txt)({re.escape(TMP_MARK)}.+)?", path.name):
                path.unlink()


def _depth_units(depth: np.ndarray) -> np.ndarray:
    return np.clip(np.round(depth * DEPTH_UNITS_PER_METRE), 0, np.iinfo(np.uint16).max).astype(np.uint16)


def _matrix_text(matrix: np.ndarray) -> bytes:
    return "".join(" ".join(f"{v:.9f}" for v in row) + "\n" for row in matrix).encode()
