"""Cameras of the sample generator: orbit views are placed where `render` draws them, come out upright,
`image_x` agrees with the rendered image for fixed and orbit cameras, and no claims camera looks
along an evaluation camera's axis."""
from __future__ import annotations

import math
import os
import warnings

os.environ.setdefault("MUJOCO_GL", "egl")   # before anything imports mujoco

import mujoco  # noqa: E402
import numpy as np  # noqa: E402
import pytest  # noqa: E402
from test_sample_sets import evaluation_tasks_and_cameras  # noqa: E402

from pipeline.sample import CAMERA_SETS, CAMERAS, coverage  # noqa: E402
from pipeline.sample.plan import CAMERA_WIDTHS, CLAIMS_TASKS, HEIGHT, MAX_WIDTH, family, plan_clips  # noqa: E402
from pipeline.render import (ORBIT_CAMERAS, ROLLED_CAMERAS, CameraRenderer, camera_pose, image_x,  # noqa: E402
                             is_rolled)

CLAIMS = CAMERA_SETS["claims"]
#: World points for the markers: over the table, clear of the arm at reset from every camera tested.
MARKERS = [(0.25, 0.75, 0.05), (-0.25, 0.5, 0.05), (0.1, 0.85, 0.3)]


@pytest.fixture(scope="module")
def push():
    """A reset push-v3 env and a renderer for it."""
    from metaworld.env_dict import ALL_V3_ENVIRONMENTS_GOAL_OBSERVABLE

    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        env = ALL_V3_ENVIRONMENTS_GOAL_OBSERVABLE["push-v3-goal-observable"](seed=0)
        env.reset()
    renderer = CameraRenderer(env.model, HEIGHT, MAX_WIDTH)
    yield env, renderer
    renderer.close()
    env.close()


def view_direction(model, data, camera: str) -> tuple[float, float]:
    """(azimuth, elevation) in degrees of the camera's viewing axis, MuJoCo's free-camera convention."""
    _, rot, _ = camera_pose(model, data, camera)
    fx, fy, fz = -rot[:, 2]
    return math.degrees(math.atan2(fy, fx)), math.degrees(math.asin(np.clip(fz, -1, 1)))


def marker_pixel(renderer, data, camera: str, width: int, point) -> tuple[float, float]:
    """(column, row) centre of a small bright sphere drawn at world `point`, from the render with and without it."""
    def draw(scene):
        geom = scene.geoms[scene.ngeom]
        mujoco.mjv_initGeom(geom, mujoco.mjtGeom.mjGEOM_SPHERE, np.array([0.015, 0, 0]),
                            np.asarray(point, dtype=np.float64), np.eye(3).ravel(),
                            np.array([1, 0, 1, 1], dtype=np.float32))
        geom.emission = 1.0
        scene.ngeom += 1

    plain = renderer.render(data, camera, width)
    renderer.decorate = draw
    try:
        marked = renderer.render(data, camera, width)
    finally:
        del renderer.decorate
    rows, cols = np.nonzero(np.abs(marked.astype(int) - plain.astype(int)).sum(-1) > 60)
    assert rows.size >= 4, f"{camera}: marker at {point} not visible"
    return cols.mean() + 0.5, rows.mean() + 0.5      # pixel centres


# --- names and plan (no rendering) ----------------------------------------------------------------

def test_claims_has_more_cameras_than_sample_and_all_have_widths():
    assert len(CLAIMS) > len(CAMERAS) and len(CLAIMS) >= 4
    assert set(ORBIT_CAMERAS) <= set(CLAIMS) and all(CAMERA_WIDTHS[c] == w for c, w in CLAIMS.items())
    assert all(240 <= w <= MAX_WIDTH for w in CAMERA_WIDTHS.values())
    assert MAX_WIDTH == max(CAMERAS.values()) == 427      # the default run's GL buffer is unchanged


def test_claims_plan_rotates_every_camera_through_every_task():
    clips = 1280
    cov = coverage(clips, "claims", "claims")
    assert set(cov["cameras"].values()) == {clips // len(CLAIMS)}
    assert set(cov["tasks"].values()) == {clips // len(CLAIMS_TASKS)}
    pairs = {}
    for task, cam in plan_clips(clips, "claims", "claims"):
        pairs[task, cam] = pairs.get((task, cam), 0) + 1
    assert len(pairs) == len(CLAIMS_TASKS) * len(CLAIMS) and len(set(pairs.values())) == 1


# --- poses against the model ----------------------------------------------------------------------

def test_orbit_names_are_not_model_cameras_and_fixed_ones_are(push):
    env, _ = push
    names = {mujoco.mj_id2name(env.model, mujoco.mjtObj.mjOBJ_CAMERA, i) for i in range(env.model.ncam)}
    assert not set(ORBIT_CAMERAS) & names
    metaworld = {c for c in CAMERA_WIDTHS if family(c) == "metaworld"}   # grounded cameras are the tabletop's
    assert metaworld - set(ORBIT_CAMERAS) <= names and ROLLED_CAMERAS <= names


def test_orbit_views_are_away_from_every_evaluation_view(push):
    """>= 30 degrees of azimuth from each evaluation camera (and corner2, corner4's view), or of
    elevation from a straight-down one (topview, whose azimuth means nothing)."""
    env, _ = push
    _, eval_cameras = evaluation_tasks_and_cameras()
    assert not set(CLAIMS) & eval_cameras
    for camera in ORBIT_CAMERAS:
        az, el = view_direction(env.model, env.data, camera)
        for other in eval_cameras | {"corner2"}:
            oaz, oel = view_direction(env.model, env.data, other)
            if oel < -80:
                assert abs(el - oel) >= 30, (camera, other)
            else:
                assert abs((az - oaz + 180) % 360 - 180) >= 30, (camera, other)


def test_orbit_pose_is_the_free_camera_render_draws(push):
    """camera_pose (used by image_x) equals the camera MuJoCo renders from, fovy included."""
    env, renderer = push
    for camera in (*ORBIT_CAMERAS, "corner", "topview"):
        renderer.render(env.data, camera, CAMERA_WIDTHS[camera])
        scene_cam = renderer._scene.camera
        gl = mujoco.mjv_averageCamera(scene_cam[0], scene_cam[1])   # the mono view mjr_render draws
        pos, rot, fovy = camera_pose(env.model, env.data, camera)
        np.testing.assert_allclose(gl.pos, pos, atol=1e-6)
        np.testing.assert_allclose(gl.forward, -rot[:, 2], atol=1e-6)
        np.testing.assert_allclose(gl.up, rot[:, 1], atol=1e-6)
        assert math.degrees(2 * math.atan2(scene_cam[0].frustum_top, scene_cam[0].frustum_near)) == pytest.approx(fovy)
    assert camera_pose(env.model, env.data, "orbit-0")[2] == env.model.vis.global_.fovy


# --- rendered images ------------------------------------------------------------------------------

@pytest.mark.parametrize("camera", ["corner", "topview", *CLAIMS])
def test_image_x_agrees_with_the_render_and_views_are_upright(push, camera):
    env, renderer = push
    width = CAMERA_WIDTHS[camera]
    assert is_rolled(env.data, camera) == (camera in ROLLED_CAMERAS)
    for point in MARKERS:
        col, _ = marker_pixel(renderer, env.data, camera, width, point)
        assert col == pytest.approx(image_x(env.model, env.data, camera, width, HEIGHT, point), abs=1.5)
    if camera != "topview":                         # upright: higher in the world is higher in the image
        x, y, _ = MARKERS[0]
        _, low = marker_pixel(renderer, env.data, camera, width, (x, y, 0.05))
        _, high = marker_pixel(renderer, env.data, camera, width, (x, y, 0.25))
        assert high < low - 10, camera


def test_unknown_camera_is_a_clear_error(push):
    env, renderer = push
    for call in (lambda: renderer.render(env.data, "orbit-45", 320),
                 lambda: image_x(env.model, env.data, "nope", 320, HEIGHT, np.zeros(3))):
        with pytest.raises(ValueError, match="unknown camera '(orbit-45|nope)'.*orbit-0"):
            call()
