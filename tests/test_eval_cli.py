"""`python -m eval TASK`: profiles are YAML defaults, `--print_config` writes a file that `--config`
reads back to the same run, and the command line wins over both."""
import subprocess
import sys
from dataclasses import asdict
from pathlib import Path

import pytest
import yaml

from eval.cli import PROFILES, TASKS, UsageError, build

REPO = Path(__file__).resolve().parents[1]
NEEDS = {"grasp": ["--model", "m", "--data", "d"], "refer": ["--model", "m", "--data", "d"],
         "control": ["--model", "oracle"], "imitate": ["--model", "oracle"], "intent": ["--model", "oracle"],
         "calibrate": ["grasp", "--data", "d"]}


def resolved(task: str, argv: list[str]) -> list[dict]:
    return [asdict(o) for o in build(task, argv)[1]]


@pytest.mark.parametrize("task", sorted(NEEDS))
def test_print_config_fed_back_is_the_same_run(task, tmp_path):
    argv = [*NEEDS[task], "--profile", "sample"]
    printed = subprocess.run([sys.executable, "-m", "eval", task, *argv, "--print_config"], cwd=REPO,
                             capture_output=True, text=True, check=True).stdout
    (tmp_path / "run.yaml").write_text(printed)
    positional = [a for a in NEEDS[task] if not a.startswith("-")][:1] if task == "calibrate" else []
    assert resolved(task, [*positional, "--config", str(tmp_path / "run.yaml")]) == resolved(task, argv)


def test_profile_sets_defaults_config_and_command_line_override_it(tmp_path):
    sample = yaml.safe_load((PROFILES / "sample.yaml").read_text())["grasp"]
    opts, cfg = build("grasp", [*NEEDS["grasp"], "--profile", "sample"])[1]
    assert (cfg.epochs, cfg.folds, cfg.extractor, opts.resolution) == (sample["epochs"], 1, "grid", 224)
    paper = build("grasp", NEEDS["grasp"])[1][1]
    assert (paper.epochs, paper.folds, paper.extractor, paper.route) == (50, 5, "map", False)   # the task's own defaults
    (tmp_path / "c.yaml").write_text("epochs: 3\nfolds: 2\n")
    cfg = build("grasp", [*NEEDS["grasp"], "--profile", "sample", "--config", str(tmp_path / "c.yaml"),
                          "--folds", "4", "--route", "--extractor", "map"])[1][1]
    assert (cfg.epochs, cfg.folds, cfg.route, cfg.extractor, cfg.batch_size) == (3, 4, True, "map", sample["batch_size"])


def test_bad_profiles_and_options_are_usage_errors(tmp_path):
    with pytest.raises(UsageError, match="--profile nosuch"):
        build("grasp", [*NEEDS["grasp"], "--profile", "nosuch"])
    (tmp_path / "p.yaml").write_text("grasp: {epoch: 3}\n")
    with pytest.raises(UsageError, match="grasp has no option epoch"):
        build("grasp", [*NEEDS["grasp"], "--profile", str(tmp_path / "p.yaml")])
    with pytest.raises(UsageError, match="--batch-size"):
        build("grasp", [*NEEDS["grasp"], "--batch-size", "many"])
    with pytest.raises(UsageError, match="required: --data"):
        build("grasp", ["--model", "m"])


def test_every_profile_section_names_a_task_and_its_options():
    for path in PROFILES.glob("*.yaml"):
        for task, section in yaml.safe_load(path.read_text()).items():
            assert task in TASKS, (path.name, task)
            build(task, [*NEEDS[task], "--profile", path.stem])     # raises on an unknown option
            assert isinstance(section, dict)


@pytest.mark.parametrize("task", ["grasp", "calibrate"])
def test_profile_given_with_an_equals_sign_is_the_same_profile(task):
    assert resolved(task, [*NEEDS[task], "--profile=sample"]) == resolved(task, [*NEEDS[task], "--profile", "sample"])
    assert resolved(task, [*NEEDS[task], "--profile=sample"]) != resolved(task, NEEDS[task])


def test_calibrate_takes_its_tasks_profile_section_then_its_own():
    refer = yaml.safe_load((PROFILES / "sample.yaml").read_text())["refer"]
    opts, cfg = build("calibrate", ["refer", "--data", "d", "--profile", "sample"])[1]
    assert (opts.task, cfg.epochs, cfg.box_norm) == ("refer", refer["epochs"], refer["box_norm"])


def test_head_task_modules_load_without_the_parser():
    """Worker processes import the task modules to train head seeds: no jsonargparse in them."""
    code = "import sys, eval.grasp.task, eval.refer.task; print(sorted(m for m in sys.modules if 'jsonargparse' in m))"
    out = subprocess.run([sys.executable, "-c", code], cwd=REPO, capture_output=True, text=True, check=True).stdout
    assert out.strip() == "[]"
