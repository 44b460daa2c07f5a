"""Named task / camera sets of the sample generator: `claims` shares no task, scene family or camera
with any evaluation (derived from the eval modules' own constants), names resolve or fail cleanly,
and a claims run renders."""
from __future__ import annotations

import inspect
import json
import os
from pathlib import Path

os.environ.setdefault("MUJOCO_GL", "egl")   # before anything imports mujoco

import av  # noqa: E402
import pytest  # noqa: E402
import yaml  # noqa: E402

from pipeline.__main__ import main  # noqa: E402
from pipeline.sample import CAMERA_SETS, CAMERAS, CAPTIONS, TASK_SETS, TASKS, VIDEO_DIR, listing_path  # noqa: E402
from pipeline.sample.captions import class_ids  # noqa: E402
from pipeline.sample.plan import (CAMERA_WIDTHS, CLAIMS_TASKS, GROUNDED_TASKS, family, make_specs,  # noqa: E402
                                  plan_clips, resolve_cameras, resolve_tasks)


def evaluation_tasks_and_cameras() -> tuple[set[str], set[str]]:
    """Every Meta-World task and camera an evaluation uses by default or in a profile, read from eval/."""
    from eval.control import bc, demos
    from eval.imitate import credit, scenes
    from eval.imitate import task as imitate_task
    from eval.imitate import tasks as imitate_tasks
    from eval.cli import PROFILES
    from eval.intent import task as intent_cli
    from eval.intent import episodes as intent_episodes

    control = bc.ControlConfig()
    tasks = {*demos.DEFAULT_TASKS, *control.tasks, *imitate_tasks.TASKS, *imitate_task.ImitateConfig().tasks,
             *credit.TASK_RULES, *(t for pair in scenes.SCENES.values() for t in pair),
             *intent_cli.IntentConfig().tasks}
    cameras = {*demos.DEFAULT_CAMERAS, *control.cameras, imitate_task.ImitateConfig().camera,
               intent_cli.IntentConfig().camera,
               inspect.signature(intent_episodes.load_episodes).parameters["camera"].default}
    for path in PROFILES.glob("*.yaml"):          # every profile's tasks and cameras, of every evaluation
        for section in (yaml.safe_load(path.read_text()) or {}).values():
            tasks |= set(section.get("tasks", ()))
            cameras |= set(section.get("cameras", ())) | ({section["camera"]} if "camera" in section else set())
    return tasks, cameras


def scene_family(task: str) -> tuple[str, str]:
    """(first word of the name, model file): drawer-open/-close share both, assembly/disassemble the file."""
    from metaworld.env_dict import ALL_V3_ENVIRONMENTS_GOAL_OBSERVABLE

    model = ALL_V3_ENVIRONMENTS_GOAL_OBSERVABLE[f"{task}-v3-goal-observable"].model_name.fget(None)
    return task.split("-")[0], Path(model).name


# --- sets and names (no rendering) ----------------------------------------------------------------

def test_sets_resolve_and_sample_is_the_default():
    assert resolve_tasks() == resolve_tasks("sample") == TASK_SETS["sample"] == TASKS
    assert resolve_cameras() == resolve_cameras("sample") == CAMERA_SETS["sample"] == CAMERAS
    assert resolve_tasks("claims") == CLAIMS_TASKS and len(CLAIMS_TASKS) >= 12
    assert resolve_cameras("claims") == CAMERA_SETS["claims"] and len(CAMERA_SETS["claims"]) > len(CAMERAS)
    assert resolve_tasks(" push ,door-open") == resolve_tasks(["push", "door-open"]) == ("push", "door-open")
    assert list(resolve_cameras("corner3,corner2")) == ["corner3", "corner2"]
    assert make_specs(240, 0, "sample", "sample") == make_specs(240, 0)
    for tasks, cameras in (("claims", "claims"), ("push,door-open,soccer", "claims"), ("claims", "corner,corner2,topview")):
        n = len(resolve_tasks(tasks)) * len(resolve_cameras(cameras))
        assert len(set(plan_clips(n, tasks, cameras))) == n, "every task from every camera"
    assert all(CAMERA_WIDTHS[c] == w for s in CAMERA_SETS.values() for c, w in s.items())


@pytest.mark.parametrize("tasks, cameras, word", [("nope", None, "unknown task 'nope'"),
                                                  ("push,nope", None, "unknown task 'nope'"),
                                                  (None, "gripperPOV", "unknown camera 'gripperPOV'"),
                                                  (None, "corner3,orbit-45", "unknown camera 'orbit-45'"),
                                                  ("push,push", None, "'push' is named twice"),
                                                  (",", None, "no task named")])
def test_bad_names_exit_2_with_one_line(tmp_path, capsys, tasks, cameras, word):
    argv = ["sample", "--out", str(tmp_path / "out"), "--clips", "1"]
    argv += ["--tasks", tasks] if tasks is not None else []
    argv += ["--cameras", cameras] if cameras is not None else []
    assert main(argv) == 2
    err = capsys.readouterr().err
    assert err.startswith("error: ") and err.count("\n") == 1 and word in err
    assert not (tmp_path / "out").exists()


def test_claims_disjoint_from_every_evaluation():
    from metaworld.env_dict import ALL_V3_ENVIRONMENTS_GOAL_OBSERVABLE

    eval_tasks, eval_cameras = evaluation_tasks_and_cameras()
    assert eval_tasks and eval_cameras
    assert all(f"{t}-v3-goal-observable" in ALL_V3_ENVIRONMENTS_GOAL_OBSERVABLE for t in eval_tasks)
    assert all(c in CAMERA_WIDTHS for c in eval_cameras)       # the names are Meta-World cameras
    assert not set(CLAIMS_TASKS) & eval_tasks
    words, models = zip(*(scene_family(t) for t in eval_tasks))
    for task in CLAIMS_TASKS:
        word, model = scene_family(task)
        assert word not in words and model not in models, f"{task} shares a scene family with an evaluation"
    assert not set(CAMERA_SETS["claims"]) & eval_cameras


def test_claims_tasks_have_experts_and_captions():
    import metaworld.policies
    from metaworld.env_dict import ALL_V3_ENVIRONMENTS_GOAL_OBSERVABLE

    from pipeline.sample.rollout import policy_class_name

    for task in CLAIMS_TASKS:
        assert f"{task}-v3-goal-observable" in ALL_V3_ENVIRONMENTS_GOAL_OBSERVABLE
        assert hasattr(metaworld.policies, policy_class_name(task)) and CAPTIONS[task]


def test_rolled_camera_table_matches_the_poses():
    """`render.ROLLED_CAMERAS` says which images are turned; the renderer decides from the pose."""
    import warnings

    import mujoco
    from metaworld.env_dict import ALL_V3_ENVIRONMENTS_GOAL_OBSERVABLE

    from pipeline.render import ORBIT_CAMERAS, ROLLED_CAMERAS, is_rolled

    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        env = ALL_V3_ENVIRONMENTS_GOAL_OBSERVABLE["push-v3-goal-observable"](seed=0)
        env.reset()
    try:
        names = [mujoco.mj_id2name(env.model, mujoco.mjtObj.mjOBJ_CAMERA, i) for i in range(env.model.ncam)]
        metaworld = {c for c in CAMERA_WIDTHS if family(c) == "metaworld"}
        assert metaworld - set(ORBIT_CAMERAS) <= set(names) and ROLLED_CAMERAS <= set(names)
        assert {c for c in names if is_rolled(env.data, c)} == ROLLED_CAMERAS
    finally:
        env.close()


# --- a claims run ---------------------------------------------------------------------------------

def test_tiny_claims_run_renders(tmp_path, capsys):
    out = tmp_path / "claims"
    n = len(CAMERA_SETS["claims"])                                  # one clip per camera
    assert main(["sample", "--out", str(out), "--clips", str(n), "--seed", "1", "--workers", "1",
                 "--tasks", "claims", "--cameras", "claims"]) == 0
    assert f"{n} clips" in capsys.readouterr().out
    labels = json.loads(listing_path(out, "labels").read_text(encoding="utf-8"))
    assert labels == class_ids(CLAIMS_TASKS)
    specs = make_specs(n, 1, "claims", "claims")
    assert {s.camera for s in specs} == set(CAMERA_SETS["claims"])
    for spec in specs:
        with av.open(str(out / VIDEO_DIR / f"{spec.id}.webm")) as c:
            frames = [f.to_ndarray(format="rgb24") for f in c.decode(c.streams.video[0])]
        assert len(frames) >= 16 and frames[0].shape == (240, spec.width, 3)
        assert frames[0].std() > 20                                  # a scene, not a blank buffer
