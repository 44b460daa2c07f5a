"""Imitation harness: the waypoint policy, its training, oracle and random rollouts, the distractor
split's visual changes and the CLI's outputs."""
from __future__ import annotations

import json
import os
from dataclasses import replace

os.environ.setdefault("MUJOCO_GL", "egl")   # before anything imports mujoco

import numpy as np  # noqa: E402
import pytest  # noqa: E402
import torch  # noqa: E402

from eval.features import FeatureTable  # noqa: E402
from eval.featurizer import random_featurizer  # noqa: E402
from eval.imitate.cli import main  # noqa: E402
from eval.imitate.data import Examples  # noqa: E402
from eval.imitate.distractors import distracted, sample_distractor  # noqa: E402
from eval.imitate.inputs import open_sim  # noqa: E402
from eval.imitate.policy import WaypointPolicy  # noqa: E402
from eval.imitate.task import ImitateConfig, run, train  # noqa: E402
from eval.imitate.tasks import load_instructions  # noqa: E402
from models import Encoded  # noqa: E402

# Two tasks with one start pose, so proprioception alone cannot tell them apart.
SMALL = {"tasks": ("button-press-topdown", "coffee-button"), "demos_per_task": 6, "episodes": 6,
         "steps": 600, "batch_size": 32, "resolution": 64}


def _mask(b: int, n: int) -> torch.Tensor:
    return torch.ones(b, n, dtype=torch.bool)


@pytest.mark.parametrize("text_dim", [None, 24])
def test_policy_shapes_and_targets_decode_back(text_dim):
    torch.manual_seed(0)
    policy = WaypointPolicy(32, 4, max_keyframes=6, gripper_values=[-1.0, 0.5, 1.0, 0.5], text_dim=text_dim)
    B = 5
    vis = Encoded(torch.randn(B, 7, 32), _mask(B, 7))
    text = Encoded(torch.randn(B, 3, 24), torch.tensor([[True, True, False]] * B)) if text_dim else None
    proprio, k = torch.randn(B, 4), torch.tensor([0, 1, 2, 5, 9])      # 9: past the last index, clamped
    out = policy(vis, text, proprio, k)
    assert out.shape == (B, 3 + 3)
    xyz, gripper = torch.rand(B, 3), torch.tensor([-1.0, 0.5, 1.0, 1.0, -1.0])
    policy.set_statistics(proprio, xyz - proprio[:, :3])
    delta, cls = policy.targets(proprio, xyz, gripper)
    assert delta.shape == (B, 3) and cls.tolist() == [0, 1, 2, 2, 0]
    back_xyz, back_gripper = policy.decode(torch.cat([delta, torch.eye(3)[cls] * 10], 1), proprio)
    assert torch.allclose(back_xyz, xyz, atol=1e-5) and torch.equal(back_gripper, gripper)


def test_training_reduces_the_loss():
    """Targets that are a function of the features: Adam must fit them."""
    g = torch.Generator().manual_seed(0)
    E = 96
    tokens = torch.randn(E, 4, 16, generator=g)
    proprio = torch.randn(E, 4, generator=g)
    xyz = proprio[:, :3] + 0.1 * tokens[:, 0, :3]
    gripper = torch.where(tokens[:, 1, 0] > 0, 0.5, -1.0)
    ex = Examples(torch.arange(E), ["x"] * E, proprio, torch.randint(0, 6, (E,), generator=g), xyz, gripper,
                  list(tokens))
    table = FeatureTable(tokens.half(), _mask(E, 4), torch.arange(E))
    torch.manual_seed(0)
    policy = WaypointPolicy(16, 4, 6, gripper.tolist())
    policy.set_statistics(proprio, xyz - proprio[:, :3])
    losses = train(policy, table, ex, ImitateConfig(steps=300, batch_size=32))
    assert np.mean(losses[-20:]) < 0.3 * np.mean(losses[:20])


@pytest.fixture(scope="module")
def oracle_out(tmp_path_factory):
    out = tmp_path_factory.mktemp("imitate-oracle")
    args = ["--model", "oracle", "--profile", "sample", "--tasks", *SMALL["tasks"],
            "--demos-per-task", str(SMALL["demos_per_task"]), "--episodes", str(SMALL["episodes"]),
            "--steps", str(SMALL["steps"]), "--batch-size", str(SMALL["batch_size"]),
            "--resolution", str(SMALL["resolution"]), "--cache", str(out / "cache"), "--out", str(out)]
    assert main(args) == 0
    return out


def test_cli_writes_flat_metrics_and_details(oracle_out):
    metrics = json.loads((oracle_out / "metrics.json").read_text())
    for key in ("credit", "success", "distractor_credit", "distractor_success",
                "coffee-button_credit", "distractor_button-press-topdown_success"):
        assert isinstance(metrics[key], (int, float)), key
    details = json.loads((oracle_out / "details.json").read_text())
    assert details["profile"] == "sample" and details["config"]["steps"] == SMALL["steps"]
    episodes = details["episodes"]["coffee-button"]
    assert len(episodes["clean"]) == len(episodes["distractor"]) == SMALL["episodes"]
    assert {e["instruction"] for e in episodes["clean"]} <= set(load_instructions()["coffee-button"].heldout)


def test_oracle_succeeds_and_random_features_stay_well_below(oracle_out, tmp_path):
    oracle = json.loads((oracle_out / "metrics.json").read_text())
    assert oracle["credit"] >= 0.9
    assert oracle["distractor_credit"] == oracle["credit"]      # it reads the state, not the pixels
    result = run(random_featurizer(0), ImitateConfig(**SMALL, distractors=False), cache=tmp_path,
                 log=lambda m: None)
    assert result["summary"]["clean"]["mean"]["credit"] <= oracle["credit"] - 0.3


def test_distractors_change_the_image_and_are_undone():
    sim = open_sim("coffee-push", 64)
    try:
        model, data = sim.env.model, sim.env.data
        obs, _ = sim.env.reset()
        clean = sim.renderer.render(data, "corner4", 64).astype(int)
        d = sample_distractor(model, obs, np.random.default_rng(0))
        saved = model.mat_rgba.copy(), model.light_diffuse.copy()
        parts = {"colours": replace(d, light_diffuse=model.light_diffuse.copy(),
                                    light_ambient=model.light_ambient.copy(), extra=()),
                 "lights": replace(d, mat_rgb=model.mat_rgba[:, :3].copy(), extra=()),
                 "object": replace(d, mat_rgb=model.mat_rgba[:, :3].copy(), light_diffuse=model.light_diffuse.copy(),
                                   light_ambient=model.light_ambient.copy()),
                 "all": d}
        least = {"colours": 0.2, "lights": 0.05, "object": 0.002, "all": 0.2}   # share of pixels changed
        for name, part in parts.items():
            with distracted(model, sim.renderer, part):
                changed = sim.renderer.render(data, "corner4", 64).astype(int)
            assert (np.abs(changed - clean).max(-1) > 30).mean() > least[name], name
        assert np.array_equal(sim.renderer.render(data, "corner4", 64), clean)
        assert np.array_equal(model.mat_rgba, saved[0]) and np.array_equal(model.light_diffuse, saved[1])
    finally:
        sim.close()
