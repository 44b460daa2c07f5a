"""DeepMind Control as a control family (`--env dmc:DOMAIN-TASK`): dm-control's renderer from camera
0 at the asked size, seeded resets that replay byte for byte, analytic experts measured against a
random policy, cached demos that reproduce, one-line exit-2 errors, and the CLI end to end with the
random, pixel, oracle and plug-in models, the demos' own return printed beside the policy's."""
from __future__ import annotations

import json
import os
import sys
import textwrap

os.environ.setdefault("MUJOCO_GL", "egl")   # before anything imports mujoco

import numpy as np  # noqa: E402
import pytest  # noqa: E402

pytest.importorskip("dm_control")

from eval.cli import main as eval_main  # noqa: E402
from eval.control.bc import ControlConfig, prepare_demos  # noqa: E402
from eval.control.dmc import CAMERA, CAMERA_ID  # noqa: E402
from eval.control.dmc.demos import expert_paths, returns, score, write_demos  # noqa: E402
from eval.control.dmc.env import DMCEnv  # noqa: E402
from eval.control.dmc.experts import EXPERTS  # noqa: E402

RES = 32
TASK = "reacher-easy"
HORIZONS = {"reacher-easy": 100, "point_mass-easy": 150, "cartpole-balance": 60, "cartpole-swingup": 200}


def test_env_renders_the_asked_size_from_camera_0():
    env = DMCEnv(TASK, CAMERA, 40)
    try:
        env.reset(0)
        frame = env.render()
        assert frame.shape == (40, 40, 3) and frame.dtype == np.uint8 and frame.std() > 5
        assert np.array_equal(frame, env.physics.render(40, 40, camera_id=CAMERA_ID))
        assert not np.array_equal(frame, env.physics.render(40, 40, camera_id=1))      # not just any camera
        assert env.proprio_dim == 2 and env.keys[0] == "velocity" and env.state(env.reset(0)).shape == (6,)
    finally:
        env.close()


def test_seeded_resets_replay_byte_for_byte():
    env = DMCEnv(TASK, CAMERA, RES)
    try:
        def episode(seed):
            obs, frames = [env.reset(seed)], [env.render()]
            for t in range(5):
                o, _ = env.step(np.full(env.action_dim, 0.3 * (-1) ** t))
                obs.append(o)
                frames.append(env.render())
            return np.stack(obs).tobytes(), np.stack(frames).tobytes()
        first = episode(7)
        assert episode(3) != first
        assert episode(7) == first
    finally:
        env.close()


@pytest.mark.parametrize("task", sorted(HORIZONS))
def test_experts_beat_a_random_policy_from_the_same_resets(task):
    assert task in EXPERTS
    expert, floor = (score(returns(expert_paths(task, 8, 0, RES, HORIZONS[task], images=False, random=r)))
                     for r in (False, True))
    assert expert["ci95"][0] > floor["ci95"][1] and expert["mean"] > floor["mean"] + 0.3, (expert, floor)


def test_demos_are_cached_and_reproduce_byte_for_byte(tmp_path):
    cfg = ControlConfig(env=f"dmc:{TASK}", demos_per_task=(2,), horizon=20, resolution=RES)
    lines: list[str] = []
    paths = prepare_demos(cfg, tmp_path / "a", TASK, CAMERA, lines.append)
    assert any("generating 2" in line for line in lines)
    assert len(paths) == 2 and paths[0]["images"].shape == (20, RES, RES, 3) and paths[0]["actions"].shape == (20, 2)
    written = (tmp_path / "a" / CAMERA / f"{TASK}.pickle").read_bytes()
    lines.clear()
    prepare_demos(cfg, tmp_path / "a", TASK, CAMERA, lines.append)
    assert lines == []                                                          # read from the cache
    write_demos(tmp_path / "b", TASK, 2, cfg.demo_seed, RES, 20)
    assert (tmp_path / "b" / CAMERA / f"{TASK}.pickle").read_bytes() == written


def control(argv, capsys):
    code = eval_main(["control", *argv])
    return code, capsys.readouterr()


@pytest.mark.parametrize("env, extra, says", [
    ("dmc:nonsense-task", [], "--env dmc:nonsense-task: no such DeepMind Control task"),
    ("dmc:reacher", [], "--env dmc:reacher: expected dmc:DOMAIN-TASK"),
    ("dmc:walker-walk", [], "dmc:walker-walk has no scripted expert here"),
    ("dmc:reacher-easy", ["--tasks", "hammer"], "unrecognized arguments: --tasks"),
    ("nonsense", [], "--env nonsense: unknown env"),
])
def test_bad_env_exits_2_with_one_line(env, extra, says, tmp_path, capsys):
    code, out = control(["--model", "oracle", "--env", env, "--profile", "sample", "--cache", str(tmp_path),
                         "--out", str(tmp_path / "out"), *extra], capsys)
    assert code == 2 and says in out.err and len(out.err.strip().splitlines()) == 1, out.err


def test_missing_dm_control_names_the_extra(monkeypatch, tmp_path, capsys):
    monkeypatch.setitem(sys.modules, "dm_control", None)                         # import fails as if absent
    code, out = control(["--model", "oracle", "--env", f"dmc:{TASK}", "--out", str(tmp_path)], capsys)
    assert code == 2 and "pip install 'voltron-repro[dmc]'" in out.err and len(out.err.strip().splitlines()) == 1


PLUGIN = textwrap.dedent('''
    import torch.nn as nn

    class Colours(nn.Module):                # per 16 x 16 patch: channel means -> [B, 196, 3]
        embed_dim = 3
        def forward(self, x):
            return nn.functional.avg_pool2d(x, 16).flatten(2).transpose(1, 2)

    def colours(): return Colours()
    ''')


@pytest.fixture
def plugin(tmp_path, monkeypatch):
    (tmp_path / "dmcplug.py").write_text(PLUGIN)
    monkeypatch.syspath_prepend(str(tmp_path))
    yield "dmcplug:colours"
    sys.modules.pop("dmcplug", None)


@pytest.mark.parametrize("model", ["random", "oracle", pytest.param("pixels", marks=pytest.mark.slow), "plugin"])
def test_cli_end_to_end_reports_intervals_and_the_demos_return(model, tmp_path, capsys, request):
    spec = request.getfixturevalue("plugin") if model == "plugin" else model
    out = tmp_path / "out"
    code, printed = control(["--model", spec, "--env", f"dmc:{TASK}", "--profile", "sample", "--seeds", "0", "1",
                             "--demos-per-task", "2", "--steps", "20", "--eval-every", "10", "--episodes", "2",
                             "--horizon", "15", "--resolution", str(RES), "--cache", str(tmp_path / "cache"),
                             "--out", str(out)], capsys)
    assert code == 0, printed.err
    metrics = json.loads((out / "metrics.json").read_text())
    assert set(metrics) == {"return", "final_return", "demo_return"}
    for m in metrics.values():
        assert set(m) == {"mean", "ci95", "n"} and 0.0 <= m["mean"] <= 1.0
    assert metrics["return"]["n"] == 2 and metrics["demo_return"]["n"] == 2
    assert "demo_return" in printed.out and "the demos' own return" in printed.err
    details = json.loads((out / "details.json").read_text())
    assert details["env"] == f"dmc:{TASK}" and details["config"]["tasks"] == [TASK]
    assert details["config"]["cameras"] == [CAMERA] and details["features"][0]["frames"] == 2 * 15
    run = details["runs"][0]
    assert [e["step"] for e in run["curve"]] == [10, 20] and {"max_return", "final_return"} <= set(run)
    assert all(e["steps"] == 15 and 0.0 <= e["return"] <= 1.0 for e in run["curve"][0]["episodes"])
