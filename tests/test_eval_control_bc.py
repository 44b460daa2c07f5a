"""Control BC: the policy's shape and init, training on cached features, oracle high / random low, CLI."""
from __future__ import annotations

import json
import os
import sys

os.environ.setdefault("MUJOCO_GL", "egl")   # before anything imports mujoco

import numpy as np  # noqa: E402
import pytest  # noqa: E402
import torch  # noqa: E402

from eval.control import load_demos, write_demos  # noqa: E402
from eval.control.demos import TAIL_STEPS  # noqa: E402
from eval.control.bc import ControlConfig, run, train_run  # noqa: E402
from eval.cli import main as eval_main  # noqa: E402


def main(argv):
    return eval_main(["control", *argv])
from eval.control.envs import make_env  # noqa: E402
from eval.control.inputs import ORACLE, ImageInput, center_crop, frame_input  # noqa: E402
from eval.control.policy import BCPolicy  # noqa: E402
from eval.featurizer import random_featurizer  # noqa: E402
from models import Encoded  # noqa: E402

TASK, CAMERA, RES, HORIZON, N = "button-press-topdown", "corner", 64, 100, 5
CFG = ControlConfig(tasks=(TASK,), cameras=(CAMERA,), demos_per_task=(N,), seeds=(0,), steps=1500,
                    eval_every=1500, episodes=5, horizon=HORIZON, resolution=RES)


@pytest.fixture(scope="module")
def demos(tmp_path_factory):
    root = tmp_path_factory.mktemp("control_demos")
    write_demos(root, TASK, N, [CAMERA], CFG.demo_seed, resolution=RES, horizon=HORIZON)
    return root


@pytest.fixture(scope="module")
def setup(demos, tmp_path_factory):
    """(paths, env, random ImageInput, its table, proprio, actions, demo seeds, feature cache)."""
    paths = load_demos(demos / CAMERA / f"{TASK}.pickle")
    env = make_env("metaworld", TASK, CAMERA, RES)
    frames, cache = ImageInput(random_featurizer(0), TASK), tmp_path_factory.mktemp("features")
    table, _, hit = frames.table(paths, cache=cache)
    assert not hit
    obs = np.concatenate([p["observations"] for p in paths])
    proprio = torch.as_tensor(obs[:, :4], dtype=torch.float32)
    actions = torch.as_tensor(np.concatenate([p["actions"] for p in paths]), dtype=torch.float32)
    yield paths, env, frames, table, proprio, actions, {p["init_state"]["seed"] for p in paths}, cache
    env.close()


def test_policy_shapes_and_r3m_init():
    torch.manual_seed(0)
    policy = BCPolicy(feature_dim=64, n_heads=4, proprio_dim=4, action_dim=4)
    enc = Encoded(torch.randn(8, 10, 64), torch.ones(8, 10, dtype=torch.bool))
    assert policy(enc, torch.randn(8, 4)).shape == (8, 4)
    assert policy.norm.num_features == 64 + 4
    linears = [m for m in policy.mlp if isinstance(m, torch.nn.Linear)]
    assert [m.out_features for m in linears] == [256, 256, 4]
    assert sum(isinstance(m, torch.nn.Tanh) for m in policy.mlp) == 2
    bound = 1 / 256 ** 0.5                                   # nn.Linear's default init bound
    assert linears[-1].weight.abs().max() <= 0.01 * bound and linears[-1].bias.abs().max() <= 0.01 * bound
    assert linears[0].weight.abs().max() > 0.5 / (68 ** 0.5)  # earlier layers keep their init
    wide = BCPolicy(feature_dim=512, n_heads=8, proprio_dim=9, action_dim=9, max_width=128)
    assert wide.pooler.out_dim == 128 and wide.norm.num_features == 128 + 9
    assert all(p.requires_grad for p in wide.parameters())


def test_center_crop_is_r3m_224_of_256():
    x = torch.arange(256 * 256).view(1, 256, 256)
    assert center_crop(x).shape[-2:] == (224, 224) and center_crop(x)[0, 0, 0] == 16 * 256 + 16
    assert center_crop(torch.zeros(3, 64, 64)).shape == (3, 56, 56)


def test_features_are_cached_and_training_reduces_loss(setup):
    paths, env, frames, table, proprio, actions, seeds, cache = setup
    assert table.tokens.shape[0] == sum(len(p["actions"]) for p in paths)
    assert frames.language is None                                    # control takes no language (paper l.389)
    assert ImageInput(random_featurizer(0), TASK, language=True).language == "press the button from the top"
    cached, _, hit = frames.table(paths, cache=cache)
    assert hit and torch.equal(cached.tokens, table.tokens)
    live = frames.encode(paths[0]["images"][7], paths[0]["observations"][7])   # the rollout path
    assert torch.allclose(live.tokens[0], table.tokens[7].float(), atol=1e-2, rtol=1e-2)
    cfg = ControlConfig(steps=200, eval_every=100, episodes=1, horizon=3)
    result = train_run(frames, [env], table, proprio, actions, len(actions), 0, cfg, seeds, log=lambda m: None)
    losses = [e["train_loss"] for e in result["curve"]]
    assert [e["step"] for e in result["curve"]] == [100, 200]
    assert losses[-1] < 0.5 * losses[0]


@pytest.mark.slow
def test_random_features_stay_low(setup):
    paths, env, frames, table, proprio, actions, seeds, _ = setup
    cfg = ControlConfig(steps=1000, eval_every=1000, episodes=4, horizon=HORIZON)
    result = train_run(frames, [env], table, proprio, actions, len(actions), 0, cfg, seeds, log=lambda m: None)
    assert result["max_success"] <= 0.3


@pytest.mark.slow
def test_oracle_reaches_high_success(demos):
    result = run(ORACLE, CFG, demos=demos, log=lambda m: None)
    (r,) = result["runs"]
    assert r["max_success"] >= 0.8 and r["final_success"] == r["curve"][-1]["success"]
    for e in r["curve"][-1]["episodes"]:       # an episode ends as a demo is cut: TAIL_STEPS after success
        assert e["steps"] == (min(HORIZON, e["first_success_step"] + TAIL_STEPS) if e["success"] else HORIZON)
    demo_seeds = {p["init_state"]["seed"] for p in load_demos(demos / CAMERA / f"{TASK}.pickle")}
    assert len(set(r["evaluation_seeds"])) == 5 and not demo_seeds & set(r["evaluation_seeds"])
    assert result["summary"]["all"]["max_success"] == r["max_success"]


@pytest.mark.slow
def test_lockstep_waves_give_each_episode_what_it_gets_alone(demos):
    """Held-out episodes stepped in lockstep waves (uneven: 5 episodes on 2 envs, most ending early at
    success) are the episodes run one at a time: the oracle's policy is batch-independent, so every
    outcome and length must be equal."""
    from dataclasses import replace
    alone, = run(ORACLE, replace(CFG, envs=1), demos=demos, log=lambda m: None)["runs"]
    waves, = run(ORACLE, replace(CFG, envs=2), demos=demos, log=lambda m: None)["runs"]
    assert waves["curve"][-1]["episodes"] == alone["curve"][-1]["episodes"]
    assert 0 < waves["max_success"] and len({e["steps"] for e in alone["curve"][-1]["episodes"]}) > 1


@pytest.mark.slow
def test_policy_seeds_over_workers_give_the_bytes_of_one_process(demos):
    """Two worker processes rebuild the model from its spec and their own envs, and run the same
    (seed) policies as this process does alone: every curve, episode and loss equal."""
    import functools
    from dataclasses import replace
    from eval.control.bc import load_model
    cfg = replace(CFG, seeds=(0, 1, 2), steps=40, eval_every=20, episodes=3, horizon=30, envs=2)
    load = functools.partial(load_model, "random", 0)
    one = run(load(), cfg, demos=demos, log=lambda m: None)
    lines = []
    two = run(load(), cfg, demos=demos, log=lines.append, workers=2, load=load)
    untimed = lambda result: [[{k: v for k, v in e.items() if k not in ("seconds", "ms_per_step")}  # noqa: E731
                               for e in r["curve"]] for r in result["runs"]]
    assert untimed(two) == untimed(one) and len({e["train_loss"] for c in untimed(one) for e in c}) == 6
    assert [r["seed"] for r in two["runs"]] == [0, 1, 2] and two["items"] == one["items"]
    heads = [m for m in lines if m.startswith("  ")]
    assert [m.strip() for m in heads if "seed" in m] == [f"{TASK} / {CAMERA}, {N} demos, seed {s}" for s in (0, 1, 2)]
    with pytest.raises(ValueError, match="loader"):
        run(ORACLE, cfg, demos=demos, workers=2)


def test_oracle_ignores_images_and_reads_the_state(setup):
    paths, env, *_ = setup
    oracle = frame_input(ORACLE, TASK, env, paths[0]["observations"][0])
    obs = paths[0]["observations"][3]
    enc = oracle.encode(None, obs)
    assert not oracle.uses_images and enc.tokens.shape == (1, 1, 17)
    assert np.allclose(enc.tokens[0, 0, :3].numpy(), obs[4:7]) and np.allclose(enc.tokens[0, 0, -3:].numpy(), obs[-3:])


def test_cli_writes_metrics_and_details(demos, tmp_path, capsys):
    out = tmp_path / "out"
    argv = ["--model", "oracle", "--profile", "sample", "--tasks", TASK, "--demos", str(demos), "--steps", "20",
            "--eval-every", "10", "--episodes", "2", "--horizon", "10", "--resolution", str(RES),
            "--cache", str(tmp_path / "cache"), "--out", str(out)]
    assert main(argv) == 0
    metrics = json.loads((out / "metrics.json").read_text())
    assert set(metrics) == {"success", "final_success"}
    assert all(set(m) == {"mean", "ci95", "n"} and m["n"] == 5 for m in metrics.values())   # the sample's 5 seeds
    assert "seconds" not in metrics and "seconds" not in (out / "details.json").read_text()   # run info only
    details = json.loads((out / "details.json").read_text())
    assert details["config"]["steps"] == 20 and details["profile"] == "sample" and details["language"] is None
    assert [e["step"] for e in details["runs"][0]["curve"]] == [10, 20] and len(details["runs"]) == 5
    items = json.loads((out / "items.json").read_text())
    assert items["groups"] == [f"{TASK}/{CAMERA}/5/0", f"{TASK}/{CAMERA}/5/1"]
    assert np.shape(items["metrics"]["success"]["values"]) == (5, 2)
    timings = json.loads((out / "timings.json").read_text())
    assert timings["details"]["seconds"]["total"] > 0 and all(e["seconds"] > 0 for e in timings["details"]["runs"][0]["curve"])
    assert main(argv[:-2] + ["--resolution", "32", "--out", str(out)]) == 2         # demos are 64 px
    assert "pass --resolution 64" in capsys.readouterr().err
    lang = tmp_path / "lang"
    assert main([*argv[:1], "random", *argv[2:-2], "--seeds", "0", "--language", "--extractor", "mean",
                 "--out", str(lang)]) == 0
    lang_details = json.loads((lang / "details.json").read_text())
    assert lang_details["language"] == "task-instruction" and lang_details["config"]["extractor"] == "mean"
    capsys.readouterr()
    assert main([*argv[:1], "random", *argv[2:-2], "--seeds", "0", "--extractor", "cls", "--out", str(lang)]) == 2
    assert "CLS token" in capsys.readouterr().err        # the random V-Cond has none: the extractor reached the pooler


def test_kitchen_without_gymnasium_robotics_says_what_to_install(tmp_path, capsys, monkeypatch):
    monkeypatch.setitem(sys.modules, "gymnasium_robotics", None)      # as if not installed
    assert main(["--model", "oracle", "--env", "kitchen", "--tasks", "microwave", "--demos", str(tmp_path),
                 "--out", str(tmp_path / "out")]) == 2
    assert "pip install gymnasium-robotics" in capsys.readouterr().err
