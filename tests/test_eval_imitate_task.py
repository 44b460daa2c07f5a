"""Imitation harness: the waypoint policy, its training, oracle and random rollouts, the language-blind
ablation, the distractor split's visual changes and the CLI's outputs."""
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
from eval.cli import main as eval_main  # noqa: E402


def main(argv):
    return eval_main(["imitate", *argv])
from eval.imitate.data import Examples  # noqa: E402
from eval.imitate.distractors import distracted, sample_distractor  # noqa: E402
from eval.imitate.inputs import StateOracle, open_sim  # noqa: E402
from eval.imitate.policy import PROPRIO, WaypointPolicy  # noqa: E402
from eval.imitate.task import ImitateConfig, run, train  # noqa: E402
from eval.imitate.tasks import load_instructions  # noqa: E402
from models import Encoded  # noqa: E402

# One shared scene: the two tasks start from the same state, so only the instruction (or, for the
# oracle, the goal) tells them apart.
SMALL = {"tasks": ("drawer-open", "drawer-close"), "demos_per_task": 8, "episodes": 3,
         "steps": 600, "batch_size": 32, "resolution": 64}
SEEDS = 2


def _mask(b: int, n: int) -> torch.Tensor:
    return torch.ones(b, n, dtype=torch.bool)


@pytest.mark.parametrize("text_dim", [None, 24])
def test_policy_shapes_and_targets_decode_back(text_dim):
    torch.manual_seed(0)
    policy = WaypointPolicy(32, 4, gripper_values=[-1.0, 0.5, 1.0, 0.5], text_dim=text_dim)
    B = 5
    vis = Encoded(torch.randn(B, 7, 32), _mask(B, 7))
    text = Encoded(torch.randn(B, 3, 24), torch.tensor([[True, True, False]] * B)) if text_dim else None
    proprio = torch.randn(B, 4)
    out = policy(vis, text, proprio)
    assert out.shape == (B, 3 + 3)
    xyz, gripper = torch.rand(B, 3), torch.tensor([-1.0, 0.5, 1.0, 1.0, -1.0])
    policy.set_statistics(xyz - proprio[:, :3])
    delta, cls = policy.targets(proprio, xyz, gripper)
    assert delta.shape == (B, 3) and cls.tolist() == [0, 1, 2, 2, 0]
    back_xyz, back_gripper = policy.decode(torch.cat([delta, torch.eye(3)[cls] * 10], 1), proprio)
    assert torch.allclose(back_xyz, xyz, atol=1e-5) and torch.equal(back_gripper, gripper)


def test_policy_is_the_papers_and_the_phase_is_an_ablation():
    """MAP ⊕ sentence embedding ⊕ proprio -> BatchNorm -> 2 x 64 ReLU MLP; no keyframe index unless asked."""
    torch.manual_seed(0)
    B, vis = 4, Encoded(torch.randn(4, 7, 32), _mask(4, 7))
    text = Encoded(torch.randn(B, 3, 24), _mask(B, 3))
    plain = WaypointPolicy(32, 4, [-1.0, 1.0], text_dim=24)
    assert plain.in_dim == 32 + 24 + PROPRIO and plain.norm.num_features == plain.in_dim
    assert [m.out_features for m in plain.mlp if isinstance(m, torch.nn.Linear)] == [64, 64, 3 + 2]
    proprio = torch.randn(B, 4)
    assert plain.inputs(vis, text, proprio).shape == (B, plain.in_dim)
    assert torch.equal(plain.inputs(vis, text, proprio, torch.tensor([0, 1, 2, 3])), plain.inputs(vis, text, proprio))
    phased = WaypointPolicy(32, 4, [-1.0, 1.0], text_dim=24, phases=6)
    x = phased.inputs(vis, text, proprio, torch.tensor([0, 1, 5, 9]))       # 9: past the last index, clamped
    assert x.shape == (B, 32 + 24 + PROPRIO + 6) and x[:, -6:].argmax(1).tolist() == [0, 1, 5, 5]
    with pytest.raises(ValueError, match="keyframe index"):
        phased(vis, text, proprio)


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
    policy = WaypointPolicy(16, 4, gripper.tolist())
    policy.set_statistics(xyz - proprio[:, :3])
    losses = train(policy, table, ex, ImitateConfig(steps=300, batch_size=32), seed=0)
    assert np.mean(losses[-20:]) < 0.3 * np.mean(losses[:20])


class _Recording(StateOracle):
    """Features of the hand alone (the same in both tasks of a scene, as a frame is), recording every
    instruction given (or, with `accepts_language` off, leaving them to the language pathway)."""
    identity, embed_dim = "recording-hand:v1", 3

    def __init__(self, accepts_language: bool):
        self.accepts_language = self.reads_language = accepts_language
        self.heard = []

    def __call__(self, x, language=None):
        if language is not None:
            self.heard += list(language)
        return Encoded(x[:, None, :3], torch.ones(len(x), 1, dtype=torch.bool))


class _Pathway:
    identity, dim = "recording-pathway", 8

    def __init__(self, source):
        self.heard = []
        _Pathway.last = self

    def __call__(self, texts):
        self.heard += list(texts)
        return Encoded(torch.zeros(len(texts), 2, self.dim), _mask(len(texts), 2))


@pytest.mark.parametrize("accepts_language", [True, False])
def test_language_blind_replaces_every_instruction(tmp_path, monkeypatch, accepts_language):
    monkeypatch.setattr("eval.imitate.task.LanguagePathway", _Pathway)
    cfg = ImitateConfig(tasks=SMALL["tasks"], demos_per_task=2, episodes=2, steps=5, batch_size=8, resolution=32,
                        seeds=(0,), distractors=False, language_blind=True)
    f = _Recording(accepts_language)
    result = run(f, cfg, cache=tmp_path, log=lambda m: None)
    heard = f.heard if accepts_language else _Pathway.last.heard
    # training and rollouts alike: the featurizer hears every query; the pathway each distinct training
    # sentence once (eval/features.py text_features) and then the rollouts' queries
    assert len(heard) > (2 * 2 * cfg.max_keyframes if accepts_language else 1) and set(heard) == {""}
    episodes = [e for t in cfg.tasks for e in result["episodes"][t]["clean"]]
    assert {e["given"] for e in episodes} == {""}
    assert {e["instruction"] for e in episodes} <= set(load_instructions()[cfg.tasks[0]].heldout) | \
        set(load_instructions()[cfg.tasks[1]].heldout)
    assert result["language"] == "blind" and result["config"]["language_blind"] is True
    assert result["blind_model"] == f.name
    for e in episodes:           # the same frame, the same "": one trajectory scored under both tasks
        assert e["runs"][0]["which_task"] in (0.0, 0.5, 1.0)
    open_, close = (result["episodes"][t]["clean"] for t in cfg.tasks)
    for a, b in zip(open_, close):
        assert a["runs"][0]["waypoints"] == b["runs"][0]["waypoints"]
        assert a["runs"][0]["which_task"] + b["runs"][0]["which_task"] == 1.0


@pytest.fixture(scope="module")
def oracle_out(tmp_path_factory):
    out = tmp_path_factory.mktemp("imitate-oracle")
    args = ["--model", "oracle", "--profile", "sample", "--tasks", *SMALL["tasks"], "--seeds", *map(str, range(SEEDS)),
            "--demos-per-task", str(SMALL["demos_per_task"]), "--episodes", str(SMALL["episodes"]),
            "--steps", str(SMALL["steps"]), "--batch-size", str(SMALL["batch_size"]),
            "--resolution", str(SMALL["resolution"]), "--cache", str(out / "cache"), "--out", str(out)]
    assert main(args) == 0
    return out


def test_cli_writes_metrics_with_intervals_items_and_details(oracle_out):
    metrics = json.loads((oracle_out / "metrics.json").read_text())
    assert set(metrics) == {"credit", "success", "which_task", "distractor_credit", "distractor_success"}
    for m in metrics.values():
        assert set(m) == {"mean", "ci95", "n"} and m["n"] == SEEDS and m["ci95"][0] <= m["mean"] <= m["ci95"][1]
    items = json.loads((oracle_out / "items.json").read_text())
    E = SMALL["episodes"]
    assert items["groups"] == [f"{t}/{j}" for t in SMALL["tasks"] for j in range(E)]
    assert set(items["metrics"]) == set(metrics)
    for m in items["metrics"].values():
        assert len(m["values"]) == SEEDS and all(len(row) == len(items["groups"]) for row in m["values"])
    details = json.loads((oracle_out / "details.json").read_text())
    assert details["profile"] == "sample" and details["config"]["steps"] == SMALL["steps"]
    assert details["config"]["phase"] is False and details["config"]["seeds"] == list(range(SEEDS))
    assert details["language"] == "none" and details["metrics"] == metrics     # the oracle never reads it
    assert "seconds" not in details and "seconds" in json.loads((oracle_out / "timings.json").read_text())["details"]
    episodes = details["episodes"]["drawer-close"]
    assert len(episodes["clean"]) == len(episodes["distractor"]) == E
    assert all(len(e["runs"]) == SEEDS and set(e["runs"][0]["partner_credit"]) == {"drawer-open"}
               for e in episodes["clean"])
    assert {e["instruction"] for e in episodes["clean"]} <= set(load_instructions()["drawer-close"].heldout)
    opens = details["episodes"]["drawer-open"]["clean"]
    assert [e["env_seed"] for e in opens] == [e["env_seed"] for e in episodes["clean"]]   # one scene, one layout


@pytest.mark.slow
def test_oracle_succeeds_and_random_features_stay_well_below(oracle_out, tmp_path):
    oracle = json.loads((oracle_out / "metrics.json").read_text())
    assert oracle["credit"]["mean"] >= 0.9 and oracle["which_task"]["mean"] >= 0.9
    assert oracle["distractor_credit"] == oracle["credit"]      # it reads the state, not the pixels
    result = run(random_featurizer(0), ImitateConfig(**SMALL, seeds=(0,), distractors=False), cache=tmp_path,
                 log=lambda m: None)
    assert result["metrics"]["credit"]["mean"] <= oracle["credit"]["mean"] - 0.3


def test_distractors_change_the_image_and_are_undone():
    sim = open_sim("coffee-push", 64)
    try:
        model, data = sim.env.model, sim.env.data
        obs, _ = sim.env.reset()
        clean = sim.renderer.render(data, "corner4", 64).astype(int)
        d = sample_distractor(model, np.stack([obs[4:7], obs[-3:]]), np.random.default_rng(0))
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
