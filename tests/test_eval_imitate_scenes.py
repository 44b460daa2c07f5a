"""Shared scenes: two tasks, one initial state per seed, each task with its own goal."""
from __future__ import annotations

import os
import warnings

os.environ.setdefault("MUJOCO_GL", "egl")   # before anything imports mujoco

import numpy as np  # noqa: E402
import pytest  # noqa: E402

from eval.control import episode_seed, reset_episode  # noqa: E402
from eval.imitate.inputs import open_sim  # noqa: E402
from eval.imitate.scenes import SCENES, partners, reset, reset_shared, scene_of  # noqa: E402

RES = 32


@pytest.fixture(scope="module")
def sims():
    made = {}
    yield lambda task: made.setdefault(task, open_sim(task, RES))
    for sim in made.values():
        sim.close()


def _frame(sim):
    return sim.renderer.render(sim.env.data, "corner4", RES)


def test_scene_api():
    assert SCENES["drawer"] == ("drawer-open", "drawer-close") and SCENES["faucet"] == ("faucet-open", "faucet-close")
    assert scene_of("drawer-close") == "drawer" and partners("drawer-close") == ("drawer-open",)
    assert partners("faucet-open") == ("faucet-close",)


@pytest.mark.parametrize("scene", sorted(SCENES))
def test_one_initial_state_for_both_tasks(sims, scene):
    a, b = (sims(t) for t in SCENES[scene])
    for seed in (episode_seed(0, 3), episode_seed(0, 4)):
        obs_a, obs_b = reset_shared(a, seed), reset_shared(b, seed)
        assert np.array_equal(a.env.data.qpos, b.env.data.qpos)
        assert np.array_equal(_frame(a), _frame(b))                  # bit-identical first frames
        for sim, obs in ((a, obs_a), (b, obs_b)):                    # each task's own goal in its observation
            assert np.allclose(obs[-3:], sim.env._target_pos) and np.array_equal(obs[:18], obs[18:36])
        assert np.linalg.norm(obs_a[-3:] - obs_b[-3:]) > 0.1         # and the goals differ
        action = np.array([0.3, -0.2, 0.1, 1.0], dtype=np.float32)
        for _ in range(20):                                          # one physics: the same actions, the same states
            a.env.step(action)
            b.env.step(action)
        assert np.array_equal(a.env.data.qpos, b.env.data.qpos)


@pytest.mark.parametrize("scene", sorted(SCENES))
def test_seeds_give_different_layouts(sims, scene):
    sim = sims(SCENES[scene][0])
    reset_shared(sim, episode_seed(0, 1))
    first, frame = sim.env.data.qpos.copy(), _frame(sim)
    reset_shared(sim, episode_seed(0, 2))
    placement = np.array(sim.env._last_rand_vec)
    reset_shared(sim, episode_seed(0, 1))
    assert not np.array_equal(placement, sim.env._last_rand_vec)
    assert np.array_equal(sim.env.data.qpos, first) and np.array_equal(_frame(sim), frame)   # deterministic


def test_drawer_starts_half_open_for_both(sims):
    for task in SCENES["drawer"]:
        sim = sims(task)
        reset_shared(sim, 7)
        assert sim.env.data.joint("goal_slidey").qpos[0] == pytest.approx(-0.08)


@pytest.mark.filterwarnings("ignore:Constant\\(s\\) may be too high")
@pytest.mark.parametrize("task", [t for tasks in SCENES.values() for t in tasks])
def test_expert_succeeds_from_the_shared_state(sims, task):
    sim = sims(task)
    for k in range(2):
        obs, success = reset_shared(sim, episode_seed(0, k)), False
        for _ in range(150):
            obs, _, _, _, info = sim.env.step(np.clip(sim.policy.get_action(obs), -1, 1))
            success = success or bool(info["success"])
        assert success, (task, k)


def test_tasks_in_no_scene(sims):
    with pytest.raises(ValueError, match="'button-press-topdown' is in no shared scene"):
        scene_of("button-press-topdown")
    sim = sims("button-press-topdown")
    with pytest.raises(ValueError, match="button-press-topdown"):
        reset_shared(sim, 3)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        got = reset(sim, 3)
    assert np.array_equal(got, reset_episode(sim, 3))        # Meta-World's own reset
