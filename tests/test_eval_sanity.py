"""The harness tells good features from bad on the MuJoCo proxies: ground-truth (oracle) features
score high, a frozen random network stays near chance, with non-overlapping intervals, both through
the `sample` profile the DVC stages use (3 head seeds here). About two minutes."""
from __future__ import annotations

import json

import pytest

from eval.__main__ import main as eval_main
from pipeline.proxies import grasp, refer

pytestmark = pytest.mark.slow


@pytest.fixture(scope="module")
def proxies(tmp_path_factory):
    root = tmp_path_factory.mktemp("proxies")
    grasp.generate(root / "grasp", n_train=60, n_test=20, seed=3, workers=2)
    refer.generate(root / "refer", sequences=8, seed=3, workers=2)
    return root


def run(task, model, proxies, tmp_path, *extra):
    out = tmp_path / f"{task}-{model}"
    assert eval_main([task, "--model", model, "--data", str(proxies / task), "--out", str(out), "--profile",
                      "sample", "--cache", str(tmp_path / "cache"), "--seeds", "3", *extra]) == 0
    return json.loads((out / "metrics.json").read_text())


def test_grasp_oracle_high_random_near_the_prior(proxies, tmp_path):
    oracle, rnd = run("grasp", "oracle", proxies, tmp_path)["top1_pct"], run("grasp", "random", proxies, tmp_path)["top1_pct"]
    prior = run("grasp", "prior", proxies, tmp_path)["top1_pct"]
    assert oracle["mean"] > max(0.35, 2 * rnd["mean"]) and oracle["ci95"][0] > rnd["ci95"][1] and oracle["n"] == 3
    assert rnd["mean"] < prior["ci95"][1] + 0.1


def test_refer_oracle_high_random_near_chance(proxies, tmp_path):
    paper = ("--protocol", "paper")          # box regression (the sample profile selects: tests/test_eval_refer_select.py)
    oracle = run("refer", "oracle", proxies, tmp_path, *paper)["acc25"]
    rnd = run("refer", "random", proxies, tmp_path, *paper)["acc25"]
    assert oracle["mean"] > max(0.3, 3 * rnd["mean"]) and oracle["ci95"][0] > rnd["ci95"][1]   # 24 steps
    assert rnd["mean"] < 0.2
