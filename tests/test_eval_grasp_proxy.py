import json
import math
from pathlib import Path

import mujoco
import numpy as np
import pytest
from PIL import Image

from conftest import tree_bytes
from pipeline.proxies import grasp

N_TRAIN, N_TEST, SEED = 3, 2, 7
IDS = [f"{i:06d}" for i in range(N_TRAIN + N_TEST)]
N_SHIFT = 3
SHIFT_IDS = [f"{i:06d}" for i in range(N_TRAIN + N_TEST, N_TRAIN + N_TEST + N_SHIFT)]
PARAMETERS_WITHOUT_SHIFT = {"version", "n_train", "n_test", "seed", "width", "height"}   # as before the shift split


@pytest.fixture(scope="module")
def proxy(tmp_path_factory):
    out = tmp_path_factory.mktemp("arc")
    return out, grasp.generate(out, n_train=N_TRAIN, n_test=N_TEST, seed=SEED)


@pytest.fixture(scope="module")
def shifted(tmp_path_factory):
    out = tmp_path_factory.mktemp("arc-shift")
    return out, grasp.generate(out, n_train=N_TRAIN, n_test=N_TEST, n_shift=N_SHIFT, seed=SEED)


def read(path):
    with Image.open(path) as image:
        image.load()
        return image


def depth_metres(path):
    return np.asarray(read(path), dtype=np.float64) / grasp.DEPTH_UNITS_PER_METRE


def test_split_files(proxy):
    out, summary = proxy
    assert (out / "train-split.txt").read_text() == "".join(f"{i}\n" for i in IDS[:N_TRAIN])
    assert (out / "test-split.txt").read_text() == "".join(f"{i}\n" for i in IDS[N_TRAIN:])
    assert summary["train"] == N_TRAIN and summary["test"] == N_TEST
    assert sum(summary["label_fraction"].values()) == pytest.approx(1, abs=1e-5)


def test_layout_and_file_formats(proxy):
    out, _ = proxy
    for sub, suffix in grasp.SUBDIRS.items():
        assert sorted(p.name for p in (out / sub).iterdir()) == [f"{i}{suffix}" for i in IDS]
    for i in IDS:
        for sub, mode in [("color-input", "RGB"), ("color-background", "RGB"), ("label", "L"),
                          ("depth-input", "I;16"), ("depth-background", "I;16")]:
            image = read(out / sub / f"{i}.png")
            assert (image.mode, image.size) == (mode, (640, 480)), sub
        assert np.loadtxt(out / "camera-intrinsics" / f"{i}.txt").shape == (3, 3)
        pose = np.loadtxt(out / "camera-pose" / f"{i}.txt")
        assert pose.shape == (4, 4) and np.allclose(pose[3], [0, 0, 0, 1])
        assert np.allclose(pose[:3, :3] @ pose[:3, :3].T, np.eye(3), atol=1e-6)
        off_vertical = math.degrees(math.acos(-pose[2, 2]))          # optical axis against straight down
        assert 20 - 1e-6 <= off_vertical <= 35 + 1e-6
    assert not list(out.rglob("*.tmp-*"))


def camera_angles(path):
    """(degrees off vertical, azimuth in degrees of the camera seen from its target) of a camera-pose file."""
    forward = np.loadtxt(path)[:3, 2]                        # OpenCV: +z is the optical axis
    return math.degrees(math.acos(-forward[2])), math.degrees(math.atan2(-forward[1], -forward[0]))


def assert_both_classes_after_consumer_downsampling(out, ids):
    for i in ids:
        label = np.asarray(read(out / "label" / f"{i}.png"))
        assert set(np.unique(label)) <= {0, 128, 255}
        padded = np.full((640, 640), 255, np.uint8)            # padded to square, as the consumer does
        padded[80:80 + label.shape[0], :label.shape[1]] = label
        square = Image.fromarray(padded)
        for grid in (np.asarray(square.resize((80, 80), Image.NEAREST)),
                     label[::8, ::8]):                      # PIL cell centres; cv2 / torch cell starts
            assert {0, 128} <= set(np.unique(grid)), i


def test_labels_keep_both_classes_after_consumer_downsampling(proxy):
    assert_both_classes_after_consumer_downsampling(proxy[0], IDS)


def test_intrinsics_follow_fovy(proxy):
    out, _ = proxy
    f = (480 / 2) / math.tan(math.radians(grasp.CAMERA_FOVY_DEG) / 2)
    for i in IDS:
        K = np.loadtxt(out / "camera-intrinsics" / f"{i}.txt")
        assert np.allclose(K, [[f, 0, 320], [0, f, 240], [0, 0, 1]], atol=1e-6)


def test_depth_is_metric_and_positives_lie_on_objects(proxy):
    out, _ = proxy
    for i in IDS:
        depth = depth_metres(out / "depth-input" / f"{i}.png")
        background = depth_metres(out / "depth-background" / f"{i}.png")
        label = np.asarray(read(out / "label" / f"{i}.png"))
        assert 0.3 < depth.min() and background.max() < 1.5, "camera ~0.6-0.7 m from the tote floor"
        assert (depth <= background + 1e-3).all(), "objects only ever occlude"
        positive = label == 128
        assert (background - depth)[positive].min() > 0.01, "positives stand above the empty tote"
        assert not positive[np.abs(background - depth) < 1e-3].any(), "no positives on the tote or table"
        rgb, rgb_background = (np.asarray(read(out / sub / f"{i}.png"), dtype=np.int16)
                               for sub in ("color-input", "color-background"))
        assert np.abs(rgb - rgb_background).max(axis=-1)[positive].mean() > 10, "objects visible in colour"


def test_generation_is_byte_identical(proxy, tmp_path):
    out, summary = proxy
    assert grasp.generate(tmp_path, n_train=N_TRAIN, n_test=N_TEST, seed=SEED, workers=2) == summary  # any worker count
    assert tree_bytes(tmp_path) == tree_bytes(out)


def test_complete_dataset_is_kept_and_interrupted_or_changed_one_regenerated(tmp_path):
    summary = grasp.generate(tmp_path, n_train=1, n_test=1, seed=SEED)
    label = tmp_path / "label" / "000000.png"
    written = label.stat().st_mtime_ns
    assert grasp.generate(tmp_path, n_train=1, n_test=1, seed=SEED) == summary
    assert label.stat().st_mtime_ns == written, "same parameters: nothing rewritten"

    (tmp_path / grasp.MARKER).unlink()                      # as if interrupted before the marker
    label.unlink()
    assert grasp.generate(tmp_path, n_train=1, n_test=1, seed=SEED) == summary
    assert label.exists()

    grasp.generate(tmp_path, n_train=1, n_test=0, seed=SEED)
    assert (tmp_path / "test-split.txt").read_text() == ""
    assert not (tmp_path / "label" / "000001.png").exists(), "images of the earlier run removed"


def test_without_shift_the_output_is_as_before(proxy):
    out, summary = proxy
    recorded = json.loads((out / grasp.MARKER).read_text())
    assert set(recorded["parameters"]) == PARAMETERS_WITHOUT_SHIFT and "shift" not in summary
    assert not (out / grasp.SHIFT_SPLIT).exists()


def test_shift_split_leaves_train_and_test_bytes_alone(proxy, shifted):
    out, summary = shifted
    assert (out / grasp.SHIFT_SPLIT).read_text() == "".join(f"{i}\n" for i in SHIFT_IDS)
    assert json.loads((out / grasp.MARKER).read_text())["parameters"]["n_shift"] == N_SHIFT
    assert summary["shift"]["images"] == N_SHIFT and {k: summary[k] for k in proxy[1]} == proxy[1]
    without_shift = {name: data for name, data in tree_bytes(out).items()
                     if Path(name).stem not in SHIFT_IDS and name not in (grasp.MARKER, grasp.SHIFT_SPLIT)}
    assert without_shift == {name: data for name, data in tree_bytes(proxy[0]).items() if name != grasp.MARKER}


def test_shift_camera_poses_lie_outside_the_training_range(shifted):
    out, _ = shifted
    for i in IDS:
        off_vertical, azimuth = camera_angles(out / "camera-pose" / f"{i}.txt")
        assert 20 - 1e-6 <= off_vertical <= 35 + 1e-6 and -115 - 1e-6 <= azimuth <= -65 + 1e-6, i
    for i in SHIFT_IDS:
        off_vertical, azimuth = camera_angles(out / "camera-pose" / f"{i}.txt")
        assert 40 - 1e-6 <= off_vertical <= 50 + 1e-6, i
        assert min(abs(azimuth), 180 - abs(azimuth)) <= 25 + 1e-6, i      # the +x or -x end, never the -y side


def test_shift_labels_keep_both_classes(shifted):
    out, _ = shifted
    assert sorted(p.stem for p in (out / "label").iterdir()) == IDS + SHIFT_IDS
    assert_both_classes_after_consumer_downsampling(out, SHIFT_IDS)


def object_looks(shift, seed):
    """{object geom: (texture name or None, its texels [N, 3] or its rgb [1, 3] in 0-255)} of a scene."""
    rng = np.random.default_rng(seed)
    model = mujoco.MjModel.from_xml_string(grasp.scene_xml(rng, shift))
    if shift:
        grasp.paint_stripes(model, rng)
    looks = {}
    for g in np.flatnonzero(model.geom_bodyid > 0):
        material = model.geom_matid[g]
        texture = model.mat_texid[material, mujoco.mjtTextureRole.mjTEXROLE_RGB] if material >= 0 else -1
        if texture < 0:
            looks[g] = None, np.round(model.geom_rgba[g, None, :3] * 255)
        else:
            start, n = model.tex_adr[texture], model.tex_width[texture] * model.tex_height[texture] * 3
            looks[g] = (mujoco.mj_id2name(model, mujoco.mjtObj.mjOBJ_TEXTURE, texture),
                        model.tex_data[start:start + n].reshape(-1, 3).astype(float))
    return looks


def test_shift_objects_are_striped_in_saturated_hues_train_ones_never():
    for seed in range(4):
        for name, texels in object_looks(False, seed).values():
            assert name is None or not name.startswith("stripes")
            if name is None:                                   # plain: inside [0.05, 0.95]^3
                assert (texels >= 0.05 * 255 - 1).all() and (texels <= 0.95 * 255 + 1).all()
        for name, texels in object_looks(True, seed).values():
            assert name.startswith("stripes")
            colours = np.unique(texels, axis=0)
            assert len(colours) == 2 and (colours.max(axis=1) == 255).all() and (colours.min(axis=1) == 0).all()
            assert np.isin(texels, colours[0]).all(axis=1).mean() == pytest.approx(0.5, abs=0.2)


def test_rerun_without_shift_removes_the_shift_split(tmp_path):
    grasp.generate(tmp_path, n_train=1, n_test=1, n_shift=1, seed=SEED)
    assert (tmp_path / grasp.SHIFT_SPLIT).read_text() == "000002\n"
    grasp.generate(tmp_path, n_train=1, n_test=1, seed=SEED)
    assert not (tmp_path / grasp.SHIFT_SPLIT).exists() and not (tmp_path / "label" / "000002.png").exists()


@pytest.mark.parametrize("geom_type, size, point, normal", [
    (mujoco.mjtGeom.mjGEOM_BOX, [0.02, 0.03, 0.04], [0.019, 0.0, 0.039], [0, 0, 1]),
    (mujoco.mjtGeom.mjGEOM_BOX, [0.02, 0.03, 0.04], [0.0, -0.03, 0.01], [0, -1, 0]),
    (mujoco.mjtGeom.mjGEOM_SPHERE, [0.03, 0, 0], [0.0, 0.03, 0.0], [0, 1, 0]),
    (mujoco.mjtGeom.mjGEOM_ELLIPSOID, [0.01, 0.02, 0.04], [0.01, 0.0, 0.0], [1, 0, 0]),
    (mujoco.mjtGeom.mjGEOM_CYLINDER, [0.03, 0.05], [0.01, 0.0, -0.05], [0, 0, -1]),
    (mujoco.mjtGeom.mjGEOM_CYLINDER, [0.03, 0.05], [0.0, 0.03, 0.045], [0, 1, 0]),
    (mujoco.mjtGeom.mjGEOM_CAPSULE, [0.03, 0.05], [0.0, 0.03, 0.02], [0, 1, 0]),
    (mujoco.mjtGeom.mjGEOM_CAPSULE, [0.03, 0.05], [0.0, 0.0, 0.08], [0, 0, 1]),
])
def test_primitive_normals(geom_type, size, point, normal):
    got = grasp.primitive_normals(int(geom_type), np.array(size, dtype=float), np.array([point]))
    assert np.allclose(got, [normal], atol=1e-9)
