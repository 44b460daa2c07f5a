"""Control demos: R3M pickle layout and contents, replay, determinism, loader errors, expert check."""
from __future__ import annotations

import json
import os
import pickle

os.environ.setdefault("MUJOCO_GL", "egl")   # before anything imports mujoco

import numpy as np  # noqa: E402
import pytest  # noqa: E402

from eval.control import (  # noqa: E402
    episode_seed, generate_demos, load_demos, reset_episode, verify_experts, write_demos,
)
from eval.control.demos import TAIL_STEPS  # noqa: E402

TASK, CAMERAS, SEED, RES = "button-press-topdown", ("corner", "topview"), 3, 64


@pytest.fixture(scope="module")
def written(tmp_path_factory):
    """Two demos from two cameras written twice to separate roots: (root_a, root_b, files_a)."""
    a, b = tmp_path_factory.mktemp("demos_a"), tmp_path_factory.mktemp("demos_b")
    files = write_demos(a, TASK, 2, CAMERAS, SEED, resolution=RES)
    write_demos(b, TASK, 2, CAMERAS, SEED, resolution=RES)
    return a, b, files


def test_layout_is_r3m_and_bytes_repeat(written):
    a, b, files = written
    assert files == {cam: a / cam / f"{TASK}.pickle" for cam in CAMERAS}
    assert sorted(str(p.relative_to(a)) for p in a.rglob("*") if p.is_file()) == \
        sorted(f"{cam}/{TASK}.pickle" for cam in CAMERAS)          # no temporary files left
    for cam in CAMERAS:
        assert (a / cam / f"{TASK}.pickle").read_bytes() == (b / cam / f"{TASK}.pickle").read_bytes()


def test_paths_have_r3m_keys_shapes_and_stop_after_success(written):
    a, _, _ = written
    for cam in CAMERAS:
        paths = load_demos(a / cam / f"{TASK}.pickle")
        assert len(paths) == 2
        for p in paths:
            T = len(p["actions"])
            assert p["observations"].shape == (T, 39) and p["observations"].dtype == np.float64
            assert p["actions"].shape == (T, 4) and np.abs(p["actions"]).max() <= 1.0
            assert p["rewards"].shape == (T,)
            assert p["images"].shape == (T, RES, RES, 3) and p["images"].dtype == np.uint8
            assert p["images"][0].std() > 10                       # a real scene, not a blank buffer
            success = p["env_infos"]["success"]
            assert all(len(v) == T for v in p["env_infos"].values())
            first = int(np.argmax(success))
            assert success[first] == 1 and T == first + 1 + TAIL_STEPS and success[-1] == 1
            assert p["task"] == TASK and p["camera"] == cam
    corner, top = (load_demos(a / cam / f"{TASK}.pickle") for cam in CAMERAS)
    for pc, pt in zip(corner, top):      # one set of trajectories, seen from each camera
        assert np.array_equal(pc["observations"], pt["observations"])
        assert not np.array_equal(pc["images"], pt["images"])
    assert corner[0]["init_state"]["seed"] == episode_seed(SEED, 0)
    assert corner[0]["init_state"]["seed"] != corner[1]["init_state"]["seed"]


def test_generate_matches_written_and_n_takes_the_first(written):
    a, _, _ = written
    fresh = generate_demos(TASK, 2, CAMERAS[:1], SEED, resolution=RES)[CAMERAS[0]]
    first = load_demos(a / CAMERAS[0] / f"{TASK}.pickle", n=1)
    assert len(first) == 1
    for key in ("observations", "actions", "rewards", "images"):
        assert np.array_equal(first[0][key], fresh[0][key])


def test_a_demo_replays_from_its_seed(written):
    from pipeline.sample.rollout import TaskSim

    path = load_demos(written[0] / CAMERAS[0] / f"{TASK}.pickle", n=1)[0]
    sim = TaskSim(TASK, 8, 8)
    try:
        obs = reset_episode(sim, path["init_state"]["seed"])
        assert np.array_equal(sim.env._last_rand_vec, path["init_state"]["rand_vec"])
        for t, action in enumerate(path["actions"]):
            assert np.array_equal(obs, path["observations"][t])
            obs, *_ = sim.env.step(action)
    finally:
        sim.close()


def test_only_successful_episodes_are_kept():
    with pytest.raises(RuntimeError, match="expert failed"):
        generate_demos(TASK, 1, CAMERAS[:1], SEED, resolution=16, horizon=10)   # too short to succeed
    with pytest.raises(ValueError, match="horizon"):
        generate_demos(TASK, 1, CAMERAS[:1], SEED, resolution=16, horizon=501)


def _good_path(T=5, res=8) -> dict:
    return {"observations": np.zeros((T, 39)), "actions": np.zeros((T, 4)), "rewards": np.zeros(T),
            "images": np.zeros((T, res, res, 3), np.uint8)}


def _dump(tmp_path, obj, name="bad.pickle"):
    path = tmp_path / name
    path.write_bytes(pickle.dumps(obj))
    return path


@pytest.mark.parametrize("edit, message", [
    (lambda p: p.pop("images"), r"path 1: missing key\(s\) \['images'\]"),
    (lambda p: p.update(images=np.zeros((5, 8, 8, 3), np.float32)), "path 1: images must be uint8"),
    (lambda p: p.update(images=np.zeros((5, 8, 8), np.uint8)), "path 1: images must be uint8"),
    (lambda p: p.update(images=np.zeros((5, 8, 8, 4), np.uint8)), "path 1: images must be uint8"),
    (lambda p: p.update(actions=np.zeros((4, 4))), "path 1: lengths differ"),
    (lambda p: p.update(rewards=np.zeros((5, 1))), "path 1: rewards must be a 1-D numeric array"),
    (lambda p: p.update(observations=np.full((5, 39), np.nan)), "path 1: observations has non-finite"),
    (lambda p: p.update(observations=np.zeros((5, 12))), "path 1: observations shape"),
    (lambda p: p.update(images=np.zeros((5, 16, 16, 3), np.uint8)), "path 1: images shape"),
])
def test_malformed_paths_name_the_file_and_index(tmp_path, edit, message):
    bad = _good_path()
    edit(bad)
    path = _dump(tmp_path, [_good_path(), bad])
    with pytest.raises(ValueError, match=message) as err:
        load_demos(path)
    assert str(path) in str(err.value)
    assert len(load_demos(path, n=1)) == 1          # only the returned paths are checked


def test_malformed_files(tmp_path):
    with pytest.raises(ValueError, match="expected a list of path dicts"):
        load_demos(_dump(tmp_path, {"observations": []}))
    with pytest.raises(ValueError, match="asked for 3 demos, the file has 1"):
        load_demos(_dump(tmp_path, [_good_path()]), n=3)
    junk = tmp_path / "junk.pickle"
    junk.write_bytes(b"not a pickle at all")
    with pytest.raises(ValueError, match="junk.pickle: not a readable demo pickle"):
        load_demos(junk)
    with pytest.raises(FileNotFoundError):
        load_demos(tmp_path / "missing.pickle")


def test_verify_experts_and_cli(capsys):
    from eval.cli import main as eval_main

    assert verify_experts([TASK], episodes=2, seed=0) == {TASK: 1.0}
    assert eval_main(["verify-experts", "--tasks", TASK, "--episodes", "2"]) == 0
    report = json.loads(capsys.readouterr().out)
    assert report["ok"] and report["success_rate"] == {TASK: 1.0} and all(report["rendered"].values())
