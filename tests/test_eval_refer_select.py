"""Refer by selection (eval/refer/select.py): region weights at token resolution, each sentence matched
to its object, content beating no content, the token oracle, the baselines and chance, the CLI."""
from __future__ import annotations

import json

import pytest
import torch

from eval.__main__ import main as eval_main
from eval.ladder import constant, pixel_stats
from eval.plugins import load_plugin
from eval.refer import data as ocid
from eval.refer import select
from eval.refer.task import ReferConfig, SELECT, Split, run
from eval_synth import write_ocid
from models import Encoded

FAST = dict(protocol="select", epochs=12, batch_size=8, lr=3e-3, seeds=2, width=32, map_heads=4, standardize=True)


@pytest.fixture(scope="module")
def root(tmp_path_factory):
    return write_ocid(tmp_path_factory.mktemp("select") / "ocid", scenes=(40, 8, 16))


def test_coverage_weighs_each_patch_by_the_share_of_the_box_inside_it():
    w = select.coverage(torch.tensor([[16.0, 16, 16, 16], [8, 0, 16, 16], [0, 0, 224, 224]]), (14, 14))
    assert w.shape == (3, 196) and torch.allclose(w.sum(1), torch.ones(3))
    assert w[0, 14 + 1] == 1                                  # exactly patch (1, 1)
    assert torch.allclose(w[1, :2], torch.tensor([0.5, 0.5]))  # half in patch (0, 0), half in (0, 1)
    assert torch.allclose(w[2], torch.full((196,), 1 / 196))


def test_every_sentence_is_matched_to_the_object_whose_box_it_names(root):
    d = select.SelectData(Split(ocid.load(root)))
    assert not d.unmatched and d.kmax == 3 and len(d.exprs) == 3 * (40 + 8 + 16)
    for i, e in enumerate(d.exprs):
        picked = d.boxes[d.scene_of[i], d.target[i]]
        assert tuple(picked.int().tolist()) == ocid.box_to_224(e.box)


def test_a_sentence_without_its_object_is_counted_not_silently_dropped(root, tmp_path):
    import shutil
    copy = tmp_path / "ocid"
    shutil.copytree(root, copy)
    recs = json.loads((copy / "test_expressions.json").read_text())
    first = sorted(recs)[0]
    recs[first]["bbox"] = json.dumps([0, 0, 30, 30])          # no object there
    (copy / "test_expressions.json").write_text(json.dumps(recs))
    d = select.SelectData(Split(ocid.load(copy)))
    assert d.unmatched == [first] and len(d.bounds["test"]) == 3 * 16 - 1
    assert select.details(d, ReferConfig(protocol="select"), None)["unmatched"]["count"] == 1


def test_image_content_beats_none_and_the_token_oracle_reads_the_map(root, tmp_path):
    cfg = ReferConfig(**FAST)
    cache = tmp_path / "cache"
    content = run(load_plugin("eval.ladder:pixel_stats"), root, cfg, cache=cache, log=lambda m: None)
    blank = run(constant(), root, cfg, cache=cache, log=lambda m: None)
    oracle = run(SELECT.oracle(root), root, cfg, cache=cache, log=lambda m: None)
    chance = content["chance"]["acc"]
    assert abs(chance - 1 / 3) < 1e-3
    assert content["metrics"]["acc"]["ci95"][0] > blank["metrics"]["acc"]["ci95"][1]
    assert blank["metrics"]["acc"]["mean"] < chance + 0.15
    assert oracle["metrics"]["acc"]["mean"] > 0.95
    assert set(content["metrics"]) == {"acc", "acc_free", "acc_touching", "acc_stacked"}
    assert content["features"]["sentence"] == "pathway" and blank["features"]["sentence"] == "backbone"


def test_the_sentence_blind_head_cannot_read_the_colour(root, tmp_path):
    cfg = ReferConfig(**{**FAST, "blind": True})
    r = run(pixel_stats_featurizer(), root, cfg, cache=tmp_path / "cache", log=lambda m: None)
    assert r["features"]["sentence"] is None and r["blind"] is True
    assert r["metrics"]["acc"]["mean"] < 1 / 3 + 0.15


def pixel_stats_featurizer():
    from eval.featurizer import ModuleFeaturizer
    return ModuleFeaturizer(pixel_stats(), 54, "pixel-stats")


def test_a_language_backbone_brings_its_own_sentence_row():
    d = type("D", (), {})()
    d.boxes, d.kmax = torch.tensor([[[0.0, 0, 16, 16], [16, 0, 16, 16]]]), 2
    d.candidates = torch.ones(1, 2, dtype=torch.bool)
    tokens = torch.cat([torch.arange(196.0)[None, :, None].expand(1, 196, 3), torch.full((1, 2, 3), 7.0)], 1)
    enc = Encoded(tokens, torch.ones(1, 198, dtype=torch.bool), grid=(14, 14))
    out = select.regions(enc, torch.tensor([0]), d, {}, sentence=True)
    assert out.n_cls == 1 and out.tokens.shape == (1, 3, 7)
    assert torch.allclose(out.tokens[0, 0, :3], torch.full((3,), 7.0))        # the language tokens' mean
    assert torch.allclose(out.tokens[0, 1, :3], torch.zeros(3)) and torch.allclose(out.tokens[0, 2, :3], torch.ones(3))
    head = select.SelectHead(7, None, 16, 4, sentence_row=True)
    assert head(out).shape == (1, 2)


def test_baselines_and_chance(root):
    d = select.SelectData(Split(ocid.load(root)))
    runs = select.baseline_runs("newest-object", d, ReferConfig(protocol="select"), [7])
    assert runs[0]["test"]["acc"] == pytest.approx(1 / 3, abs=1e-6)      # one sentence per object, 3 objects
    rand = select.baseline_runs("random-object", d, ReferConfig(protocol="select"), [7, 1007])
    assert all(0 < r["test"]["acc"] < 1 for r in rand) and rand[0]["counts"] != rand[1]["counts"]
    with pytest.raises(ValueError, match="not a selection baseline"):
        select.baseline_runs("mean-box", d, ReferConfig(protocol="select"), [7])


def test_cli_select_writes_acc_and_refuses_what_does_not_apply(root, tmp_path, capsys):
    out = tmp_path / "out"
    assert eval_main(["refer", "--protocol", "select", "--model", "newest-object", "--data", str(root),
                      "--out", str(out), "--cache", str(tmp_path / "cache")]) == 0
    metrics = json.loads((out / "metrics.json").read_text())
    assert set(metrics["acc"]) == {"mean", "ci95", "n"}
    details = json.loads((out / "details.json").read_text())
    assert details["protocol"] == "select" and "acc" in details["chance"]
    for argv, message in ((["--protocol", "select", "--model", "mean-box"], "predicts a box"),
                          (["--blind", "--model", "random-object"], "--blind applies to --protocol select")):
        assert eval_main(["refer", *argv, "--data", str(root), "--out", str(tmp_path / "x")]) == 2
        assert message in capsys.readouterr().err
