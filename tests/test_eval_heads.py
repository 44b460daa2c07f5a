"""Heads on equal footing and heads that learn: routed MAP initialisation, fixed pooling width and
language fusion, standardised tokens, the collapse guard, R-R3M's released interface, one input
resolution, and run info kept out of the DVC-tracked results."""
from __future__ import annotations

import dataclasses
import json
import math

import pytest
import torch

import models
from eval.features import FeatureTable, standardized
from eval.featurizer import ModelFeaturizer, input_preprocess
from eval.fit import COLLAPSED, prediction_spread
from eval.heads import Pooler
from eval.ladder import ConstantFeaturizer
from eval.refer.task import ReferConfig
from eval.refer.task import run as run_refer
from eval.results import write_results
from eval.routing import route_to_grid
from eval_synth import write_ocid


def attention(extractor, enc):
    """The MAP's attention weights [B, heads, latents, N] (its own forward, written out)."""
    x = extractor.add_positions(extractor.projection(enc.tokens), enc)
    B, N, D = x.shape
    h = extractor.heads
    q = extractor.q(extractor.latents).view(-1, h, D // h).transpose(0, 1)
    k = extractor.kv(x)[..., :D].view(B, N, h, D // h).transpose(1, 2)
    return (q @ k.transpose(-1, -2) / math.sqrt(D // h)).softmax(-1)


def test_routed_map_starts_each_latent_and_head_on_its_cell_quadrant():
    torch.manual_seed(0)
    pooler = Pooler("map", 64, 25, 4, width=64, route_grid=(14, 14))
    enc = models.Encoded(torch.zeros(1, 196, 64), torch.ones(1, 196, dtype=torch.bool), grid=(14, 14))
    a = attention(pooler.extractor, enc)[0]                         # [heads, 25, 196]
    rows, cols = a.argmax(-1) // 14, a.argmax(-1) % 14
    for i in range(25):
        r0, c0 = (i // 5) * 14 / 5, (i % 5) * 14 / 5                  # cell i spans 2.8 patches
        for h, (dr, dc) in enumerate([(-1, -1), (-1, 1), (1, -1), (1, 1)]):
            r, c = int(rows[h, i]), int(cols[h, i])
            assert r0 - 1 <= r <= r0 + 2.8 and c0 - 1 <= c <= c0 + 2.8, (i, h, r, c)
            assert (r - (r0 + 0.9)) * dr >= -0.6 and (c - (c0 + 0.9)) * dc >= -0.6, (i, h, r, c)   # its quadrant
    assert a.max(-1).values.min() > 5 / 196                        # peaked, not uniform
    assert Pooler("map", 64, 25, 4, width=64)(enc).shape == (1, 25, 64)


def test_fixed_width_and_concat_fusion_give_heads_one_size():
    for dim in (32, 2048):
        p = Pooler("map", dim, 1, 8, text_dim=384, width=64, fusion="concat")
        vis = models.Encoded(torch.randn(2, 49, dim), torch.ones(2, 49, dtype=torch.bool))
        text = models.Encoded(torch.randn(2, 20, 384), torch.ones(2, 20, dtype=torch.bool))
        text.mask[0, 5:] = False
        out = p(vis, text)
        assert out.shape == (2, 1, 64 + 384) and p.out_dim == 448
        assert torch.allclose(out[0, 0, 64:], text.tokens[0, :5].mean(0), atol=1e-6)   # the sentence vector
    with pytest.raises(ValueError, match="no text tokens"):
        p(vis)


def test_standardized_uses_training_rows_and_real_tokens_only():
    tokens = torch.tensor([[[1.0, 5.0], [3.0, 5.0], [9.0, 9.0]], [[100.0, 0.0], [0.0, 0.0], [0.0, 0.0]]]).half()
    mask = torch.tensor([[True, True, False], [True, True, True]])
    t = FeatureTable(tokens, mask, torch.arange(2)).standardized(torch.tensor([0, 0]))
    assert t.tokens[0, :2, 0].tolist() == [-0.70703125, 0.70703125]          # mean 2, std sqrt(2)
    assert t.tokens[0, :2, 1].tolist() == [0.0, 0.0] and t.tokens[0, 2].tolist() == [0.0, 0.0]   # constant; padding


def test_standardized_memo_never_hands_one_table_the_statistics_of_another():
    """Two tables that share a tokens tensor (as a freed table's address can be reused) but differ in
    grid: each gets its own standardised table, grid included."""
    tokens, rows = torch.randn(4, 16, 3), torch.arange(2)
    a = FeatureTable(tokens, torch.ones(4, 16, dtype=torch.bool), torch.arange(4), grid=(4, 4))
    b = dataclasses.replace(a, grid=(2, 8))
    assert standardized(a, rows).grid == (4, 4) and standardized(b, rows).grid == (2, 8)
    assert standardized(b, rows) is standardized(b, rows)                     # still computed once


def test_prediction_spread_flags_a_collapsed_head():
    target = torch.randn(50, 4)
    assert prediction_spread(target.mean(0).expand(50, 4), target) < COLLAPSED
    assert prediction_spread(target * 0.5 + 0.1, target) == pytest.approx(0.5, rel=1e-5)


@pytest.fixture(scope="module")
def ocid_root(tmp_path_factory):
    return write_ocid(tmp_path_factory.mktemp("heads") / "ocid", scenes=(12, 4, 4))


def small(**kw):
    return ReferConfig(epochs=6, batch_size=8, lr=3e-3, seeds=2, width=32, map_heads=4, standardize=True,
                       box_norm=True, **kw)


def test_constant_features_collapse_and_are_flagged(ocid_root, tmp_path):
    r = run_refer(ConstantFeaturizer(), ocid_root, small(), cache=tmp_path, log=lambda m: None)
    assert r["collapsed"] and all(s["collapsed"] and s["spread"] < COLLAPSED for s in r["seeds"])
    assert r["language_pathway"] is None                           # no language reaches it either


def test_different_features_give_different_predictions(ocid_root, tmp_path):
    """The old harness gave different backbones identical numbers (every head regressed one box);
    now two random networks give different test predictions, and ground truth is never flagged."""
    runs = []
    for seed in (0, 1):
        torch.manual_seed(seed)
        cfg = models.preset("v-cond", size="tiny", language="random")
        f = ModelFeaturizer(models.build(cfg), models.make_preprocess(cfg), f"net{seed}")
        runs.append(run_refer(f, ocid_root, small(), cache=tmp_path, log=lambda m: None))
    losses = [[s["test_loss"] for s in r["seeds"]] for r in runs]
    assert losses[0][0] != losses[1][0] and losses[0][1] != losses[1][1]
    from eval.oracle import refer_oracle
    from eval.refer import data as ocid
    oracle = run_refer(refer_oracle(ocid.load(ocid_root), ocid.load_image, ocid.box_to_224), ocid_root, small(),
                       cache=tmp_path, log=lambda m: None)
    assert not oracle["collapsed"] and oracle["metrics"]["acc25"]["mean"] > 0.25     # the mean box: ~0


def test_released_r3m_interface_is_one_mean_vector():
    torch.manual_seed(0)
    cfg = models.preset("r-r3m-vit", size="tiny", language="random")
    net = models.build(cfg).eval()
    f = ModelFeaturizer(net, models.make_preprocess(cfg), "r3m", interface="released")
    x = f.preprocess(torch.randint(0, 256, (2, 3, 224, 224), dtype=torch.uint8))
    enc = f(x)
    assert enc.tokens.shape == (2, 1, 64) and enc.grid is None
    assert torch.allclose(enc.tokens[:, 0], net.embed(x), atol=1e-6)
    assert f.identity.endswith("|released")
    with pytest.raises(ValueError, match="R-R3M"):
        cfg2 = models.preset("r-mvp", size="tiny")
        ModelFeaturizer(models.build(cfg2), models.make_preprocess(cfg2), "mvp", interface="released")


def test_every_backbone_can_be_fed_one_resolution():
    rn50 = models.preset("r-r3m-rn50", size="tiny", resolution=112)
    assert input_preprocess(rn50, 224, "rn50")(torch.zeros(1, 3, 224, 224, dtype=torch.uint8)).shape[-1] == 224
    assert input_preprocess(rn50, None, "rn50")(torch.zeros(1, 3, 224, 224, dtype=torch.uint8)).shape[-1] == 112
    with pytest.raises(ValueError, match="position table"):
        input_preprocess(models.preset("v-cond", size="tiny", resolution=112), 224, "v-cond")


def test_run_info_goes_to_timings_not_to_tracked_files(tmp_path):
    details = {"a": 1, "seconds": {"total": 3.2}, "features": {"feature_cache_hit": True, "tokens": [1, 2]},
               "runs": [{"ms_per_step": 4.0, "x": 1}, {"x": 2}]}
    metrics = write_results(tmp_path, details, {"m": 0.5, "score_seconds": 1.0}, extra={"items.json": {"g": [1]}})
    assert metrics == {"m": 0.5}
    assert json.loads((tmp_path / "details.json").read_text()) == {"a": 1, "features": {"tokens": [1, 2]},
                                                                   "runs": [{"x": 1}, {"x": 2}]}
    timings = json.loads((tmp_path / "timings.json").read_text())
    assert timings["details"]["seconds"] == {"total": 3.2} and timings["details"]["runs"][0] == {"ms_per_step": 4.0}
    assert timings["metrics"] == {"score_seconds": 1.0}
    assert (tmp_path / "items.json").read_text() == '{"g":[1]}\n'
