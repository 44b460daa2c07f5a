"""The closed-form grasp probe (eval/grasp/probe.py) and the shift split through the grasp run: targets at
token resolution, a probe that reads the token oracle, constant tokens at the image-blind level, the
few-label points, and one fit reported with n = 1."""
from __future__ import annotations

import torch

from eval.baselines import Baseline
from eval.grasp import data as arc
from eval.grasp.probe import cell_targets
from eval.grasp.task import GraspConfig, TASK, run
from eval.ladder import constant
from eval_synth import write_arc

CFG = dict(folds=1, epochs=1, seeds=1, width=16, map_heads=2, standardize=True, batch_size=8)


def test_targets_are_the_positive_share_of_each_tokens_labelled_pixels():
    labels = torch.full((1, 80, 80), 2, dtype=torch.uint8)          # unlabelled...
    labels[0, :40, :40] = 1                                          # ...but a positive top-left quadrant
    labels[0, 40:, 40:] = 0                                          # and a negative bottom-right one
    y, w = cell_targets(labels, torch.ones(1, 80, 80, dtype=torch.bool), (14, 14))
    assert y.shape == (1, 196, 16) and w.shape == (1, 196)
    assert torch.allclose(y[0, 0], torch.ones(16)) and w[0, 0] == 1            # top-left token: all positive
    assert torch.allclose(y[0, 195], torch.zeros(16)) and w[0, 195] == 1       # bottom-right: labelled negative
    assert w[0, 13] == 0                                                       # top-right: nothing labelled
    y1, w1 = cell_targets(labels, torch.ones(1, 80, 80, dtype=torch.bool), (1, 1))
    assert y1.shape == (1, 1, 56 * 56)                                         # one vector: the whole map


def test_the_probe_reads_the_oracle_and_constant_tokens_reach_the_prior(tmp_path):
    root = write_arc(tmp_path / "arc", n_train=24, n_test=6, n_shift=4)
    cfg = GraspConfig(**CFG)
    oracle = run(TASK.oracle(root), root, cfg, cache=tmp_path / "cache", log=lambda m: None)
    blank = run(constant(), root, cfg, cache=tmp_path / "cache", log=lambda m: None)
    prior = run(Baseline("prior"), root, cfg, cache=tmp_path / "cache", log=lambda m: None)
    m = oracle["metrics"]
    assert {"probe_top1_pct", "probe_shift_top1_pct", "probe_top1_pct_1of16", "probe_top1_pct_1of4",
            "shift_top1_pct", "top1_pct"} <= set(m)
    assert m["probe_top1_pct"]["n"] == 1 and m["top1_pct"]["n"] == 1
    assert m["probe_top1_pct"]["mean"] > 0.95 and m["probe_shift_top1_pct"]["mean"] > 0.95
    assert blank["metrics"]["probe_top1_pct"]["mean"] < m["probe_top1_pct"]["ci95"][0]
    assert abs(blank["metrics"]["probe_top1_pct"]["mean"] - prior["metrics"]["probe_top1_pct"]["mean"]) < 0.2
    few = oracle["closed_form"]["images"]
    assert few == {"probe": 24, "probe_1of16": 1, "probe_1of4": 4}       # 18 fitting images + 6 validating
    assert set(prior["metrics"]) == set(m)


def test_without_a_shift_split_no_shift_metric(tmp_path):
    root = write_arc(tmp_path / "arc", n_train=24, n_test=6)
    r = run(TASK.oracle(root), root, GraspConfig(**CFG), cache=tmp_path / "cache", log=lambda m: None)
    assert not any(k.startswith(("shift", "probe_shift")) for k in r["metrics"]) and r["n_shift"] == 0
    assert arc.load(root).shift is None
