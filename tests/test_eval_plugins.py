"""`--model package.module:factory` plug-ins through the CLI: modules and featurizer objects, every
extractor, and a one-line error with exit status 2 for every bad spec."""
from __future__ import annotations

import json
import sys
import textwrap

import pytest

from eval.__main__ import main as eval_main
from eval_synth import write_arc, write_ocid

PLUGIN = textwrap.dedent('''
    import torch, torch.nn as nn
    import models

    class Colours(nn.Module):                # per 16 x 16 patch: channel means -> [B, 196, 3]
        embed_dim = 3
        def forward(self, x):
            return nn.functional.avg_pool2d(x, 16).flatten(2).transpose(1, 2)

    class Featurizer:                        # the featurizer contract, language-taking
        embed_dim, n_heads, n_frames, accepts_language = 8, 2, 1, True
        def preprocess(self, images):
            return images.float() / 255
        def __call__(self, x, language=None):
            t = nn.functional.avg_pool2d(x, 56).flatten(2).transpose(1, 2).repeat(1, 1, 3)[..., :8]
            return models.Encoded(t, torch.ones(t.shape[:2], dtype=torch.bool), grid=(4, 4))

    def colours(): return Colours()
    def featurizer(): return Featurizer()
    class Vector(nn.Module):                 # one vector per image: [B, 6]
        embed_dim = 6
        def forward(self, x): return torch.cat([x.mean((2, 3)), x.std((2, 3))], 1)

    def vector(): return Vector()
    def no_dim(): return nn.Identity()
    def wrong_width():
        m = Colours(); m.embed_dim = 7; return m
    def broken(): raise RuntimeError("no weights here")
    def five_tokens():
        class Five(nn.Module):
            embed_dim = 3
            def forward(self, x): return x[:, :, :5, 0].transpose(1, 2)
        return Five()
    number = 3
    ''')


@pytest.fixture(scope="module")
def data(tmp_path_factory):
    root = tmp_path_factory.mktemp("plugins")
    (root / "plugmod.py").write_text(PLUGIN)
    return root, write_arc(root / "arc", n_train=8, n_test=3), write_ocid(root / "ocid")


@pytest.fixture
def on_path(data, monkeypatch):
    monkeypatch.syspath_prepend(str(data[0]))
    yield
    sys.modules.pop("plugmod", None)


def cli(task, model, root, tmp_path, *extra):
    out = tmp_path / "out"
    code = eval_main([task, "--model", model, "--data", str(root), "--out", str(out), "--profile", "sample",
                      "--cache", str(tmp_path / "cache"), "--seeds", "2", "--epochs", "1", "--batch-size", "4",
                      *(["--n-val", "2"] if task == "grasp" else []), *extra])
    return code, out


@pytest.mark.parametrize("spec, extra", [("plugmod:colours", []), ("plugmod:colours", ["--extractor", "grid"]),
                                         ("plugmod:featurizer", []), ("plugmod:vector", []),
                                         ("plugmod:colours", ["--profile", "paper", "--folds", "2"])])
def test_plugins_run_grasp_with_every_grid_extractor_and_profile(spec, extra, data, on_path, tmp_path):
    code, out = cli("grasp", spec, data[1], tmp_path, *extra)
    assert code == 0
    metrics = json.loads((out / "metrics.json").read_text())
    assert set(metrics) == {"top1_pct", "top5_pct", "top10_pct", "top1", "probe_top1_pct", "probe_top1_pct_1of16",
                            "probe_top1_pct_1of4"}
    assert all(m["n"] == (1 if k.startswith("probe") else 2) for k, m in metrics.items())
    assert all(m["ci95"][0] <= m["mean"] <= m["ci95"][1] for k, m in metrics.items()
               if not k.startswith("probe_top1_pct_1of"))     # a 1-image few-label fit may select no pixel (None)
    details = json.loads((out / "details.json").read_text())
    assert details["model"] == spec and details["featurizer"].startswith(spec)


@pytest.mark.parametrize("spec, extra", [("plugmod:colours", []), ("plugmod:featurizer", []),
                                         ("plugmod:colours", ["--extractor", "mean"]),
                                         ("plugmod:colours", ["--extractor", "grid", "--fusion", "tokens"]),
                                         ("plugmod:vector", ["--profile", "paper"])])
def test_plugins_run_refer_with_every_extractor_and_profile(spec, extra, data, on_path, tmp_path):
    code, out = cli("refer", spec, data[2], tmp_path, *extra)
    assert code == 0
    details = json.loads((out / "details.json").read_text())
    assert (details["language_pathway"] is None) == (spec == "plugmod:featurizer")   # vision-only: a pathway


@pytest.mark.parametrize("spec, message", [
    ("plugmod", "neither a path nor a model name"),
    ("nosuchmodule:fn", "no module named 'nosuchmodule'"),
    ("plugmod:missing", "has no attribute 'missing'"),
    ("plugmod:number", "not a callable"),
    ("plugmod:no_dim", "without an integer embed_dim"),
    ("plugmod:wrong_width", "expected [2, N, 7]"),
    ("plugmod:broken", "calling broken() failed: RuntimeError: no weights here"),
    ("runs/nothing/export", "runs/nothing/export does not exist yet: `dvc repro pretrain@nothing` trains it"),
])
def test_bad_specs_are_one_line_errors(spec, message, data, on_path, tmp_path, capsys):
    code, _ = cli("grasp", spec, data[1], tmp_path)
    err = capsys.readouterr().err.strip()
    assert code == 2 and message in err and "Traceback" not in err
    assert err.startswith("error: ") and len(err.splitlines()) == 1


def test_the_grid_extractor_falls_back_to_the_map_without_a_patch_grid(data, on_path, tmp_path):
    code, out = cli("grasp", "plugmod:five_tokens", data[1], tmp_path, "--extractor", "grid")
    assert code == 0
    assert {s["extractor"] for s in json.loads((out / "details.json").read_text())["seeds"]} == {"map"}


@pytest.mark.parametrize("extra, message", [(["--extractor", "mean"], "needs 25 latents")])
def test_extractors_the_tokens_or_head_cannot_take_are_clear_errors(extra, message, data, on_path, tmp_path, capsys):
    code, _ = cli("grasp", "plugmod:five_tokens", data[1], tmp_path, *extra)
    err = capsys.readouterr().err
    assert code == 2 and message in err and "Traceback" not in err
