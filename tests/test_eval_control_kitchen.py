"""Franka Kitchen (gymnasium-robotics FrankaKitchen-v1) as the second control family: user-supplied
R3M-format demo pickles are read, the BC policy trains on them and rolls out in the kitchen."""
from __future__ import annotations

import json
import os
import pickle

os.environ.setdefault("MUJOCO_GL", "egl")   # before anything imports mujoco

import numpy as np  # noqa: E402
import pytest  # noqa: E402

from eval.cli import main as eval_main  # noqa: E402


def main(argv):
    return eval_main(["control", *argv])
from eval.control.envs import KitchenEnv  # noqa: E402

TASK, CAMERA, RES, STEPS = "microwave", "left_cap", 48, 12


def record(env: KitchenEnv, seed: int) -> dict:
    """One path of R3M's demo format from a smooth scripted action sequence (not an expert: the
    test needs the format and the loop, not a solved task)."""
    rng = np.random.default_rng(seed)
    obs, observations, actions, images = env.reset(seed), [], [], []
    direction = rng.uniform(-0.5, 0.5, env.action_dim).astype(np.float32)
    for t in range(STEPS):
        action = (direction * np.cos(t / 4)).astype(np.float32)
        observations.append(obs)
        actions.append(action)
        images.append(env.render())
        obs, _ = env.step(action)
    return {"observations": np.array(observations), "actions": np.array(actions),
            "rewards": np.zeros(STEPS, np.float32), "images": np.array(images), "init_state": {"seed": seed}}


@pytest.fixture(scope="module")
def demos(tmp_path_factory):
    root = tmp_path_factory.mktemp("kitchen_demos")
    env = KitchenEnv(TASK, CAMERA, RES)
    try:
        paths = [record(env, seed) for seed in (0, 1)]
    finally:
        env.close()
    (root / CAMERA).mkdir()
    with open(root / CAMERA / f"{TASK}.pickle", "wb") as f:
        pickle.dump(paths, f)
    return root, paths


def test_kitchen_env_copies_observations_and_renders(demos):
    _, paths = demos
    p = paths[0]
    assert p["observations"].shape == (STEPS, 59) and p["images"].shape == (STEPS, RES, RES, 3)
    assert not np.array_equal(p["observations"][0], p["observations"][-1])     # not one shared buffer
    assert p["images"].std() > 5                                               # a scene, not a blank frame
    env = KitchenEnv(TASK, CAMERA, RES)
    try:
        assert np.array_equal(env.reset(0), p["observations"][0])              # seeded resets replay
        assert KitchenEnv.state(p["observations"]).shape == (STEPS, 41) and env.proprio_dim == 9
    finally:
        env.close()


@pytest.mark.parametrize("model", ["oracle", "random"])
def test_bc_on_supplied_kitchen_demos(demos, tmp_path, model, capsys):
    root, _ = demos
    out = tmp_path / "out"
    argv = ["--model", model, "--env", "kitchen", "--profile", "sample", "--tasks", TASK, "--cameras", CAMERA,
            "--demos", str(root), "--demos-per-task", "2", "--steps", "20", "--eval-every", "10",
            "--episodes", "1", "--horizon", "8", "--resolution", str(RES), "--cache", str(tmp_path / "cache"),
            "--out", str(out)]
    assert main(argv) == 0, capsys.readouterr().err
    metrics = json.loads((out / "metrics.json").read_text())
    details = json.loads((out / "details.json").read_text())
    assert details["env"] == "kitchen" and details["features"][0]["frames"] == 2 * STEPS
    run = details["runs"][0]
    assert [e["step"] for e in run["curve"]] == [10, 20] and run["curve"][0]["episodes"][0]["seed"] not in (0, 1)
    assert set(metrics) == {"success", "final_success"} and 0.0 <= metrics["success"]["mean"] <= 1.0
    assert metrics["success"]["n"] == 5 and details["language"] is None                      # the sample's seeds
    assert json.loads((out / "timings.json").read_text())["details"]["seconds"]["total"] > 0
