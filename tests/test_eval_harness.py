"""The evaluation harness: featurizers for every model, the feature cache, heads trained end to end
on tiny proxies in both formats for every adapter, an outside nn.Module, and the CLI."""
from __future__ import annotations

import json

import pytest
import torch
import torch.nn as nn

import models
from eval.__main__ import main as eval_main
from eval.featurizer import LanguagePathway, ModelFeaturizer, ModuleFeaturizer, load_featurizer
from eval.grasp.task import GraspConfig
from eval.grasp.task import run as run_grasp
from eval.heads import SegmentationHead
from eval.refer.task import ReferConfig
from eval.refer.task import run as run_refer
from pipeline.proxies import grasp, refer

MODELS = ["v-cond", "v-dual", "v-gen", "v-cond-nolang", "r-mvp", "r-r3m-vit", "r-r3m-rn50", "r-m3ae"]
TAKES_LANGUAGE = {"v-cond", "v-dual", "v-gen", "r-m3ae"}


@pytest.fixture(scope="module")
def datasets(tmp_path_factory):
    """Tiny MuJoCo proxies in the ARC and OCID-Ref layouts (~10 s)."""
    root = tmp_path_factory.mktemp("evaldata")
    grasp.generate(root / "arc", n_train=7, n_test=2, seed=1)
    refer.generate(root / "ocid", sequences=3, seed=1)
    return root / "arc", root / "ocid"


def tiny(name: str) -> ModelFeaturizer:
    torch.manual_seed(0)
    cfg = models.preset(name, size="tiny", language="random")
    return ModelFeaturizer(models.build(cfg), models.make_preprocess(cfg), name)


@pytest.mark.parametrize("name", MODELS)
def test_featurizer_contract(name):
    f = tiny(name)
    assert f.accepts_language == (name in TAKES_LANGUAGE)
    assert f.n_frames == (2 if name in ("v-dual", "v-gen") else 1)
    assert f.embed_dim % f.n_heads == 0
    x = f.preprocess(torch.randint(0, 256, (2, 3, 224, 224), dtype=torch.uint8))
    enc = f(x, ["the red box", "the blue ball"] if f.accepts_language else None)
    assert enc.tokens.shape[0] == 2 and enc.tokens.shape[-1] == f.embed_dim
    assert enc.mask.shape == enc.tokens.shape[:2] and enc.mask.any(1).all()
    if f.accepts_language:       # the expression changes the multimodal features
        other = f(x, ["a green cylinder", "the box on top"])
        assert not torch.allclose(enc.tokens, other.tokens)


# one language backbone in the default tier (a vision-only one, r-mvp, runs refer there too:
# test_pathway_text_is_computed_once_for_every_vision_only_backbone); every other adapter in the slow tier
@pytest.mark.parametrize("name", [n if n == "v-cond" else pytest.param(n, marks=pytest.mark.slow)
                                  for n in MODELS])
def test_every_adapter_trains_both_heads_end_to_end(name, datasets, tmp_path):
    arc_root, ocid_root = datasets
    f = tiny(name)          # heads capped at 256 wide: ResNet-50's 2048-d tokens would make them 70 M parameters
    g = run_grasp(f, arc_root, GraspConfig(epochs=2, batch_size=4, folds=2, n_val=2, width=256, seeds=1), cache=tmp_path,
                  log=lambda m: None)
    (seed,) = g["seeds"]
    assert set(seed["test"]) == {"top1", "p99", "p95", "p90"} and all(0 <= v <= 1 for v in seed["test"].values())
    assert len(seed["folds"]) == 2 and seed["selected_fold"] in (0, 1) and seed["n_val"] == 2
    assert g["metrics"]["top1_pct"]["mean"] == round(seed["test"]["p99"], 4) and g["metrics"]["top1_pct"]["n"] == 1
    r = run_refer(f, ocid_root, ReferConfig(epochs=2, batch_size=4, width=256, seeds=1), cache=tmp_path,
                  log=lambda m: None)
    assert 0 <= r["metrics"]["acc25"]["mean"] <= 1 and set(r["test_counts"]) == {"free", "touching", "stacked"}
    assert (r["language_pathway"] is None) == (name in TAKES_LANGUAGE)


def test_feature_cache_is_keyed_by_weights_and_data(datasets, tmp_path):
    arc_root, _ = datasets
    f, quiet = tiny("v-cond"), (lambda m: None)
    cfg = GraspConfig(epochs=1, batch_size=4, folds=2, n_val=2, seeds=2)
    a = run_grasp(f, arc_root, cfg, cache=tmp_path, log=quiet)
    b = run_grasp(f, arc_root, cfg, cache=tmp_path, log=quiet)
    fa, fb = a["features"], b["features"]
    assert not fa["feature_cache_hit"] and fb["feature_cache_hit"] and fa["feature_cache"] == fb["feature_cache"]
    assert a["metrics"] == b["metrics"] and a["items"] == b["items"]     # cached features, same numbers
    with torch.no_grad():
        next(f.model.parameters()).add_(0.1)
    c = run_grasp(ModelFeaturizer(f.model, f._preprocess, "v-cond"), arc_root, cfg, cache=tmp_path, log=quiet)
    assert not c["features"]["feature_cache_hit"] and c["features"]["feature_cache"] != fa["feature_cache"]


def test_pathway_text_is_computed_once_for_every_vision_only_backbone(datasets, tmp_path, monkeypatch):
    """Two vision-only backbones on refer: the second reads the sentences' tokens from the text cache,
    and its numbers are those of a run that computed them itself."""
    _, ocid_root = datasets
    cfg, quiet = ReferConfig(epochs=1, batch_size=4, seeds=1), (lambda m: None)
    calls = []
    original = LanguagePathway.__call__
    monkeypatch.setattr(LanguagePathway, "__call__", lambda self, texts: calls.append(len(texts)) or original(self, texts))
    run_refer(tiny("r-mvp"), ocid_root, cfg, cache=tmp_path / "shared", log=quiet)
    first = len(calls)
    shared = run_refer(tiny("r-r3m-vit"), ocid_root, cfg, cache=tmp_path / "shared", log=quiet)
    assert first > 0 and len(calls) == first                    # the second backbone embedded no sentence
    assert len(list((tmp_path / "shared" / "text").glob("*.safetensors"))) == 1
    alone = run_refer(tiny("r-r3m-vit"), ocid_root, cfg, cache=tmp_path / "alone", log=quiet)
    assert shared["metrics"] == alone["metrics"] and shared["items"] == alone["items"]


def test_each_distinct_sentence_is_encoded_once_and_gives_the_bytes_of_a_whole_batch(tmp_path):
    """The frozen LM's rows do not depend on their batch-mates, so encoding only the sentences not yet
    seen (the remembered LM, the pathway's text cache) gives the bytes of encoding every row."""
    from eval.features import text_features
    from eval.featurizer import _RememberedLM
    pathway = LanguagePathway()
    texts = ["the red box", "the blue ball left of the box", "the red box", "a green cylinder on top",
             "the blue ball left of the box", "the small box"] * 6 + ["the large ball"]
    whole = pathway(texts)
    tokens, mask = text_features(pathway, texts, tmp_path, chunk=4)
    assert torch.equal(tokens, whole.tokens.to(torch.float16)) and torch.equal(mask, whole.mask)
    t = pathway.tokenizer(texts, padding="max_length", truncation=True, max_length=20, return_tensors="pt")
    ids, m = t["input_ids"], t["attention_mask"]
    inner_calls = []

    class Counted(nn.Module):
        def forward(self, i, k):
            inner_calls.append(len(i))
            return pathway.lm(i, k)

    remembered = _RememberedLM(Counted())
    first = remembered(ids[:8], m[:8])
    again = remembered(ids, m)
    assert inner_calls == [4, 1]           # 4 distinct sentences in the first 8 rows, 1 new one after them
    assert torch.equal(first, pathway.lm(ids[:8], m[:8])) and torch.equal(again, pathway.lm(ids, m))


def test_an_outside_module_plugs_in(datasets, tmp_path):
    """Any nn.Module: here a two-layer conv net whose 14 x 14 feature map is the token sequence."""
    class Net(nn.Module):
        def __init__(self):
            super().__init__()
            self.conv = nn.Sequential(nn.Conv2d(3, 32, 8, 8), nn.ReLU(), nn.Conv2d(32, 48, 2, 2))

        def forward(self, x):
            return self.conv(x).flatten(2).transpose(1, 2)

    arc_root, ocid_root = datasets
    f = ModuleFeaturizer(Net(), embed_dim=48, name="my-net")
    g = run_grasp(f, arc_root, GraspConfig(epochs=1, batch_size=4, folds=2, n_val=2, seeds=1), cache=tmp_path,
                  log=lambda m: None)
    r = run_refer(f, ocid_root, ReferConfig(epochs=1, batch_size=4, seeds=1), cache=tmp_path, log=lambda m: None)
    assert g["model"] == r["model"] == "my-net" and r["language_pathway"].startswith("text:minilm")


def test_language_pathway_gives_masked_text_tokens():
    enc = LanguagePathway()(["the red box", "the small blue cylinder left of the box"])
    assert enc.tokens.shape == (2, 20, 384)
    assert enc.mask.sum(1).tolist()[0] < enc.mask.sum(1).tolist()[1]


def test_segmentation_head_grid_and_shapes():
    head = SegmentationHead(64, 25)
    assert head(torch.randn(2, 25, 64)).shape == (2, 3, 80, 80)
    with pytest.raises(ValueError, match="square number"):
        SegmentationHead(64, 24)


def test_cli_writes_metrics_and_loads_checkpoints(datasets, tmp_path):
    arc_root, ocid_root = datasets
    torch.manual_seed(0)
    folder = models.save(models.build(models.preset("v-cond", size="tiny")), tmp_path / "ckpt" / "export")
    assert load_featurizer(folder).identity.startswith("ckpt:")
    common = ["--cache", str(tmp_path / "cache"), "--epochs", "1", "--batch-size", "4"]
    assert eval_main(["grasp", "--model", str(folder), "--data", str(arc_root), "--out", str(tmp_path / "g"),
                      "--folds", "2", "--n-val", "2", *common]) == 0
    m = json.loads((tmp_path / "g" / "metrics.json").read_text())
    assert {"top1_pct", "top5_pct", "top10_pct", "top1"} <= set(m) and m["top1"]["n"] == 5
    assert m["probe_top1_pct"]["n"] == 1
    d = json.loads((tmp_path / "g" / "details.json").read_text())
    assert d["config"]["folds"] == 2 and d["config"]["seed"] == 7 and d["data"]["sha256"]
    assert [s["seed"] for s in d["seeds"]] == [7, 1007, 2007, 3007, 4007]
    assert "seconds" not in d and json.loads((tmp_path / "g" / "timings.json").read_text())["details"]["seconds"]
    assert eval_main(["refer", "--model", "random", "--data", str(ocid_root), "--out", str(tmp_path / "r"),
                      *common]) == 0
    assert set(json.loads((tmp_path / "r" / "metrics.json").read_text())) == {
        "acc25", "acc25_free", "acc25_touching", "acc25_stacked"}
    assert eval_main(["refer", "--model", "random", "--data", str(arc_root), "--out", str(tmp_path / "x"),
                      *common]) == 2                              # not an OCID-Ref folder: a clear error
    assert eval_main(["grasp", "--model", "oracle", "--data", str(ocid_root), "--out", str(tmp_path / "y"),
                      *common]) == 2


@pytest.mark.slow       # determinism across worker counts: the slow tier's
@pytest.mark.parametrize("task", ["grasp", "refer"])
def test_head_seeds_write_the_same_bytes_on_any_worker_count(task, datasets, tmp_path):
    """Seeds trained in worker processes (eval/seeds.py, the DVC stages' --workers) and in this one."""
    root = dict(zip(("grasp", "refer"), datasets))[task]
    common = ["--model", "random", "--data", str(root), "--cache", str(tmp_path / "cache"), "--seeds", "2",
              "--epochs", "1", "--batch-size", "4", *(["--folds", "2", "--n-val", "2"] if task == "grasp" else [])]
    for workers in ("1", "2"):
        assert eval_main([task, *common, "--workers", workers, "--out", str(tmp_path / workers)]) == 0
    for name in ("metrics.json", "details.json", "items.json"):
        assert (tmp_path / "1" / name).read_bytes() == (tmp_path / "2" / name).read_bytes(), name
    assert len(json.loads((tmp_path / "2" / "details.json").read_text())["seeds"]) == 2


def test_grid_extractor_pools_the_patch_grid():
    from models import Encoded, GridExtractor
    tokens = torch.arange(1 + 16 + 3, dtype=torch.float32).view(1, 20, 1).expand(1, 20, 4)   # CLS, 4x4, 3 words
    enc = Encoded(tokens, torch.ones(1, 20, dtype=torch.bool), n_cls=1, grid=(4, 4))
    out = GridExtractor(4, n_latents=4)(enc)
    grid = torch.arange(1, 17, dtype=torch.float32).view(4, 4)
    expect = torch.stack([grid[:2, :2].mean(), grid[:2, 2:].mean(), grid[2:, :2].mean(), grid[2:, 2:].mean()])
    assert torch.equal(out[0, :, 0], expect)
    with pytest.raises(ValueError, match="no patch grid"):
        GridExtractor(4, 4)(Encoded(tokens, enc.mask))


@pytest.mark.parametrize("name", MODELS)
def test_every_model_reports_its_patch_grid(name):
    f = tiny(name)
    enc = f(f.preprocess(torch.zeros(1, 3, 224, 224, dtype=torch.uint8)), ["a box"] if f.accepts_language else None)
    gh, gw = enc.grid
    assert enc.n_cls + gh * gw <= enc.tokens.shape[1] and gh == gw == (7 if name == "r-r3m-rn50" else 14)
