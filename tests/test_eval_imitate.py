"""Imitation groundwork: keyframe waypoints, the waypoint controller, partial credit, instructions."""
from __future__ import annotations

import json
import os

os.environ.setdefault("MUJOCO_GL", "egl")   # before anything imports mujoco

import numpy as np  # noqa: E402
import pytest  # noqa: E402

from eval.control import generate_demos, reset_episode  # noqa: E402
from eval.imitate import (  # noqa: E402
    DEFAULT_TASKS, TASKS, Waypoint, WaypointController, extract_waypoints, load_instructions, partial_credit,
    with_hand_to_obj,
)
from eval.imitate.scenes import reset  # noqa: E402
from eval.imitate.waypoints import MIN_GAP  # noqa: E402


@pytest.fixture(scope="module")
def sims():
    from pipeline.sample.rollout import TaskSim

    made = {}
    yield lambda task: made.setdefault(task, TaskSim(task, 16, 16))
    for sim in made.values():
        sim.close()


@pytest.fixture(scope="module")
def expert_paths():
    """One expert demo each of a grasping task and a non-grasping one (images tiny and unused)."""
    return {task: generate_demos(task, 1, ("corner",), seed=5, resolution=16)["corner"][0]
            for task in ("coffee-push", "drawer-open")}


# --- waypoints ------------------------------------------------------------------------------------

def _actions(T: int) -> np.ndarray:
    a = np.zeros((T, 4))
    a[:, 3] = -1.0
    return a


def _line(T: int) -> np.ndarray:
    return np.c_[np.linspace(0, 0.1, T), np.zeros(T), np.zeros(T)]


def test_target_switches_and_flips_are_keyframes_and_close_ones_merge():
    a = _actions(40)
    a[10:, 0] = 0.8            # target switch at 10
    a[20:, 3] = 0.6            # gripper closes at 20
    a[22:, 1] = 0.8            # switch at 22: within MIN_GAP of the flip, merged away
    a[37:, 2] = 0.8            # switch at 37: within MIN_GAP of the final step, merged away
    wps = extract_waypoints(a, _line(40))
    assert [w.step for w in wps] == [10, 20, 39]
    assert [w.closed for w in wps] == [False, False, True]     # the command on the way there
    assert wps[2].gripper == 0.6 and np.allclose(wps[2].xyz, [0.1, 0, 0])


def test_a_flip_replaces_a_nearby_switch_and_early_changes_are_ignored():
    a = _actions(40)
    a[2:, 0] = 0.8             # before MIN_GAP: the hand has barely moved
    a[12:, 1] = 0.8            # switch at 12 ...
    a[14:, 3] = 1.0            # ... replaced by the flip at 14
    assert [w.step for w in extract_waypoints(a, _line(40))] == [14, 39]    # a straight line: no fill


def test_too_many_keyframes_keep_flips_and_corners():
    T = 80
    hand = np.zeros((T, 3))
    hand[:, 0] = np.minimum(np.arange(T), 40) / 400        # x to 0.1 by step 40, then y
    hand[:, 1] = np.maximum(np.arange(T) - 40, 0) / 400
    a = _actions(T)
    for i, t in enumerate(range(8, 73, 8)):                 # 9 target switches, 8 steps apart
        a[t:, 2] = 0.9 if i % 2 == 0 else -0.9
    a[48:, 3] = 1.0                                         # and a gripper flip at 48
    wps = extract_waypoints(a, hand)
    steps = [w.step for w in wps]
    assert len(wps) == 6 and steps[-1] == T - 1 and 48 in steps and 40 in steps   # 40: the corner


def test_too_few_keyframes_are_filled_at_corners_or_left_short():
    T = 41
    hand = np.zeros((T, 3))
    hand[:21, 0] = np.linspace(0, 0.1, 21)
    hand[20:, 0], hand[20:, 1] = 0.1, np.linspace(0, 0.1, 21)
    assert [w.step for w in extract_waypoints(_actions(T), hand)] == [20, 40]   # two straight legs: no 3rd
    curve = np.c_[np.cos(np.linspace(0, np.pi, T)), np.sin(np.linspace(0, np.pi, T)), np.zeros(T)] * 0.1
    assert len(extract_waypoints(_actions(T), curve)) == 3
    with pytest.raises(ValueError, match="as many actions"):
        extract_waypoints(_actions(5), np.zeros((4, 3)))


@pytest.mark.parametrize("task", ["coffee-push", "drawer-open"])
def test_expert_demo_waypoints(expert_paths, task):
    path = expert_paths[task]
    actions, hand = path["actions"], path["observations"][:, :3]
    wps = extract_waypoints(actions, hand)
    assert 3 <= len(wps) <= 6
    assert wps[-1].step == len(actions) - 1 and np.array_equal(wps[-1].xyz, hand[-1])
    assert all(b.step - a.step >= MIN_GAP for a, b in zip(wps, wps[1:]))
    closed = actions[:, 3] > 0
    flips = [t for t in range(1, len(actions)) if closed[t] != closed[t - 1]]
    if task == "coffee-push":
        assert flips and set(flips) <= {w.step for w in wps}              # the grasp is a keyframe
        assert [w.closed for w in wps] == sorted(w.closed for w in wps)   # open until the grasp, then closed
        assert not wps[0].closed and wps[-1].closed
    else:
        assert not flips and not any(w.closed for w in wps)


def test_controller_reaches_a_waypoint(sims):
    sim = sims("drawer-open")
    obs = reset_episode(sim, 11)
    goal = Waypoint(obs[:3] + np.array([0.05, -0.03, 0.04]), -1.0, 0)
    ctrl = WaypointController()
    a = ctrl.action(obs, goal)
    assert a.shape == (4,) and a.dtype == np.float32 and np.abs(a).max() <= 1 and a[3] == -1
    obs, infos = ctrl.run(sim.env, obs, goal)
    assert ctrl.reached(obs, goal) and 0 < len(infos) < ctrl.max_steps


@pytest.mark.parametrize("task", ["coffee-push", "drawer-open"])
def test_executing_expert_waypoints_completes_the_task(sims, expert_paths, task):
    """The keyframe representation plus the controller can do the task: the policy's ceiling."""
    sim, path = sims(task), expert_paths[task]
    obs = reset_episode(sim, path["init_state"]["seed"])
    ctrl, infos = WaypointController(), []
    for w in extract_waypoints(path["actions"], path["observations"][:, :3]):
        obs, got = ctrl.run(sim.env, obs, w)
        infos += got
    assert any(i["success"] for i in infos)


# --- partial credit -------------------------------------------------------------------------------

def _infos(o2t, near=None, grasp=None, success=None, hand=None):
    n = len(o2t)
    rows = [{"obj_to_target": d, "near_object": (near or [0] * n)[t], "grasp_success": (grasp or [0] * n)[t],
             "success": (success or [0] * n)[t]} for t, d in enumerate(o2t)]
    return [dict(r, hand_to_obj=hand[t]) for t, r in enumerate(rows)] if hand else rows


def test_credit_milestones_on_hand_made_episodes():
    full = partial_credit(_infos([0.2, 0.2, 0.17, 0.09, 0.01], near=[0, 1, 1, 1, 0], success=[0, 0, 0, 0, 1]),
                          "drawer-open")
    assert full.score == 1.0 and all(full.reached.values())
    assert full.first_step == {"reach": 1, "interact": 2, "transport": 3, "complete": 4}
    reach_only = partial_credit(_infos([0.2, 0.2, 0.19], near=[0, 1, 0]), "drawer-open")
    assert reach_only.score == 0.25 and reach_only.first_step["interact"] is None   # 0.19 > 0.9 x 0.2
    interact = partial_credit(_infos([0.2, 0.18], near=[1, 1]), "drawer-open")
    assert interact.score == 0.5 and interact.first_step["interact"] == 1   # exactly 10% of the way counts
    assert partial_credit(_infos([0.2, 0.2]), "drawer-open").score == 0.0


def test_credit_is_monotone_and_keeps_raw_flags():
    c = partial_credit(_infos([0.2, 0.1, 0.0], success=[0, 0, 1]), "coffee-push")
    assert c.score == 1.0 and c.reached == {"reach": False, "interact": True, "transport": True, "complete": True}
    transport = partial_credit(_infos([0.2, 0.1]), "coffee-push")
    assert transport.score == 0.75 and not transport.reached["reach"]


def test_grasp_counts_only_for_grasping_tasks():
    assert partial_credit(_infos([0.2, 0.2], near=[1, 1], grasp=[0, 1]), "coffee-push").score == 0.5
    assert partial_credit(_infos([0.2, 0.2], near=[1, 1], grasp=[1, 1]), "drawer-open").score == 0.25


def test_reach_by_distance_where_near_object_never_fires():
    with pytest.raises(ValueError, match="hand_to_obj"):
        partial_credit(_infos([0.17, 0.16], near=[1, 1]), "drawer-close")
    c = partial_credit(_infos([0.17, 0.16], near=[0, 0], hand=[0.1, 0.04]), "drawer-close")
    assert c.score == 0.25 and c.first_step["reach"] == 1
    assert partial_credit(_infos([0.03, 0.03], near=[1, 1], hand=[0.2, 0.2]), "coffee-button").score == 0.0
    info = with_hand_to_obj({"success": 0.0}, np.r_[0.0, 0.0, 0.0, 0.5, 0.3, 0.0, 0.4, np.zeros(32)])
    assert info["hand_to_obj"] == pytest.approx(np.hypot(0.3, 0.4)) and info["success"] == 0.0


def test_credit_rejects_unknown_tasks_and_undefined_progress():
    with pytest.raises(ValueError, match="no credit rule"):
        partial_credit(_infos([0.2]), "hammer")
    with pytest.raises(ValueError, match="progress is undefined"):
        partial_credit(_infos([0.0, 0.0]), "drawer-open")
    with pytest.raises(ValueError, match="no steps"):
        partial_credit([], "drawer-open")


@pytest.mark.filterwarnings("ignore:Constant\\(s\\) may be too high")
@pytest.mark.parametrize("task", TASKS)
def test_experts_earn_every_milestone(sims, task):
    """The credit rules agree with real Meta-World flags: an expert run (from the shared start for
    tasks in a scene) reaches all four."""
    sim = sims(task)
    obs, infos = reset(sim, 21), []
    for _ in range(120):
        obs, _, _, _, info = sim.env.step(np.clip(sim.policy.get_action(obs), -1, 1))
        infos.append(with_hand_to_obj(info, obs))
    credit = partial_credit(infos, task)
    assert credit.score == 1.0 and all(credit.reached.values()), credit


# --- instructions ---------------------------------------------------------------------------------

def test_instructions_are_varied_and_split():
    got = load_instructions()
    assert list(got) == list(TASKS)
    everything = [t.lower() for ins in got.values() for t in (*ins.train, *ins.heldout)]
    assert len(everything) == len(set(everything)) == len(TASKS) * 25
    for ins in got.values():
        assert len(ins.train) == 20 and len(ins.heldout) == 5
        assert len({t.split()[0] for t in ins.train}) >= 8       # not one template
    assert "open the drawer" in got["drawer-open"].train
    assert set(DEFAULT_TASKS) <= set(TASKS)
    for task in DEFAULT_TASKS:                  # the pair is told apart by its verbs
        texts = [t.lower() for t in (*got[task].train, *got[task].heldout)]
        if task.endswith("-open"):
            assert not any({"close", "closed", "shut", "off"} & set(t.replace(",", " ").split()) for t in texts), task
        else:
            assert not any(w in t for t in texts for w in ("pull", "turn on", "open it", "open the", "opened")), task


def test_instruction_files_are_validated(tmp_path):
    (tmp_path / "drawer-open.json").write_text(json.dumps({"task": "drawer-close", "train": ["a"], "heldout": ["b"]}))
    with pytest.raises(ValueError, match="expected 'drawer-open'"):
        load_instructions(("drawer-open",), tmp_path)
    (tmp_path / "drawer-open.json").write_text(json.dumps({"task": "drawer-open", "train": ["a"], "heldout": ["A"]}))
    with pytest.raises(ValueError, match="already given"):
        load_instructions(("drawer-open",), tmp_path)
    (tmp_path / "drawer-open.json").write_text(json.dumps({"task": "drawer-open", "train": [], "heldout": ["b"]}))
    with pytest.raises(ValueError, match="non-empty"):
        load_instructions(("drawer-open",), tmp_path)
