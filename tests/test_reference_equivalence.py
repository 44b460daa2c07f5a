"""Equivalence with the authors' code: their V-Cond, V-Dual, V-Gen (and R-MVP) with random weights,
saved in the released checkpoint format, loaded through `models.load(..., reference_compat=True)`,
must give the same features and losses on the same inputs (max abs difference <= 1e-5), and train the
same way: a few AdamW steps from those weights on the same batches give the same losses.

The reference runs in its own virtualenv (`tests/reference/setup_ref_env.sh`, about a minute the
first time), since it needs transformers 4.x; `tests/reference/make_reference.py` writes its outputs.
"""
import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
import torch

import models
from pipeline.language import bundled_dir
from models.reference import convert_state
from train.optim import make_optimizer, param_groups

REPO = Path(__file__).resolve().parents[1]
REF_VENV = Path(os.environ.get("VOLTRON_REF_VENV", REPO / ".venv-ref"))
TOL = 1e-5
PARAM_TOL = 1e-4     # after 3 steps at lr 6e-4; the worst case is a key bias, whose gradient is only
                     # roundoff (softmax ignores it) and which Adam's normalisation turns into ~2e-5 moves
pytestmark = pytest.mark.slow


@pytest.fixture(scope="module")
def ref(tmp_path_factory) -> Path:
    subprocess.run(["bash", str(REPO / "tests/reference/setup_ref_env.sh"), str(REF_VENV)], check=True,
                   capture_output=True)
    out = tmp_path_factory.mktemp("ref")
    p = subprocess.run([str(REF_VENV / "bin/python"), str(REPO / "tests/reference/make_reference.py"), str(out),
                        "--vocab", str(bundled_dir() / "vocab.txt")], capture_output=True, text=True)
    assert p.returncode == 0, p.stdout[-3000:] + p.stderr[-3000:]
    return out


def npz(ref: Path, name: str, kind: str = "io") -> dict[str, np.ndarray]:
    with np.load(ref / f"{kind}-{name}.npz") as f:
        return {k: f[k] for k in f.files}


def close(ours: torch.Tensor, theirs: np.ndarray) -> float:
    diff = (ours.detach().float() - torch.from_numpy(np.asarray(theirs)).float()).abs().max().item()
    assert diff <= TOL, f"max abs difference {diff:.3g} > {TOL}"
    return diff


@pytest.mark.parametrize("name", ["v-cond", "v-dual", "v-gen"])
def test_features_match_the_reference(ref, name):
    model, _ = models.load(ref / "cache" / name)
    assert model.cfg.reference_compat
    d = npz(ref, name)
    imgs = torch.from_numpy(d["images"])
    caps = [str(c) for c in d["captions"]]
    with torch.no_grad():
        close(model.encode(imgs, caps, mode="multimodal").tokens, d["rep_multimodal"])
        close(model.encode(imgs, caps, mode="visual").tokens, d["rep_visual"])
        close(model.encode(imgs, None, mode="multimodal").tokens, d["rep_multimodal_nolang"])
        close(model.encode(imgs, None, mode="visual").tokens, d["rep_visual_nolang"])
        ids, mask = model.tokenize(caps)
    assert torch.equal(ids, torch.from_numpy(d["lang_ids"])) and torch.equal(mask, torch.from_numpy(d["lang_mask"]))


def training_batch(d: dict, name: str) -> dict:
    """Our batch for the reference's inputs; V-Gen's gated case becomes `generate` (ours nulls the
    conditioning caption of generating rows itself)."""
    batch = {"frames": torch.from_numpy(d["images"])}
    if name != "r-mvp":
        batch.update(input_ids=torch.from_numpy(d["lang_ids"]), attention_mask=torch.from_numpy(d["lang_mask"]))
    if name == "v-gen":
        batch["generate"] = torch.from_numpy(d["lang_gen_weight"]) > 0
    return batch


@pytest.mark.parametrize("name", ["v-cond", "v-dual", "v-gen", "r-mvp"])
def test_losses_match_the_reference(ref, name):
    model, _ = models.load(ref / "cache" / name)
    d = npz(ref, name)
    batch = {**training_batch(d, name), "noise": torch.from_numpy(d["mask_noise"])}
    with torch.no_grad():
        out = model(batch)
    close(out["loss"], d["loss"])
    if name == "v-gen":
        close(out["recon"], d["loss_recon"])
        close(out["lm"], d["loss_lm"])


@pytest.fixture(scope="module")
def trained(ref) -> Path:
    """`ref` plus train-<id>.npz: 3 AdamW steps of each reference model (tests/reference/train_reference.py)."""
    p = subprocess.run([str(REF_VENV / "bin/python"), str(REPO / "tests/reference/train_reference.py"), str(ref),
                        "--steps", "3"], capture_output=True, text=True)
    assert p.returncode == 0, p.stdout[-3000:] + p.stderr[-3000:]
    return ref


@pytest.mark.parametrize("name", ["v-cond", "v-dual", "v-gen", "r-mvp"])
def test_training_steps_match_the_reference(trained, name):
    """Equal forwards do not make equal training: compat mode must also give the reference's gradients
    (its padding masks block gradients, not only attention) and its AdamW groups (every >= 2-D tensor
    not named *.bias decayed, tokens and frame embeddings included)."""
    net, _ = models.load(trained / "cache" / name, freeze=False)
    net.train()
    d, t = npz(trained, name), npz(trained, name, "train")
    ref_params = {k.removeprefix("param:"): torch.from_numpy(v) for k, v in t.items() if k.startswith("param:")}
    groups = param_groups(net, float(t["weight_decay"][0]), decay_tokens=True)
    assert [g["weight_decay"] for g in groups] == t["weight_decay"].tolist()
    names = {id(p): n for n, p in net.named_parameters()}
    for group, ref_names in zip(groups, (t["decay_names"], t["no_decay_names"])):
        assert sorted(names[id(p)] for p in group["params"]) == sorted(
            convert_state({n: ref_params[n] for n in ref_names}, net)), "parameter groups differ"
    opt = make_optimizer(groups, "adamw", float(t["lr"]), tuple(t["betas"]))
    assert opt.defaults["eps"] == float(t["eps"])

    batch = training_batch(d, name)
    for step, noise in enumerate(t["noise"]):
        out = net({**batch, "noise": torch.from_numpy(noise)}, generator=torch.Generator().manual_seed(step))
        close(out["loss"], t["loss"][step])
        close(out["recon"], t["loss_recon" if name == "v-gen" else "loss"][step])
        if name == "v-gen":
            close(out["lm"], t["loss_lm"][step])
        opt.zero_grad(set_to_none=True)
        out["loss"].backward()
        opt.step()
    ours = net.state_dict()
    for key, value in convert_state(ref_params, net).items():
        diff = (ours[key] - value).abs().max().item()
        assert diff <= PARAM_TOL, f"{key}: max abs difference {diff:.3g} after {len(t['noise'])} steps"


def test_vgen_score_matches_the_reference(ref):
    model, _ = models.load(ref / "cache" / "v-gen")
    d = npz(ref, "v-gen")
    scores = model.score(torch.from_numpy(d["images"]), [str(c) for c in d["score_captions"]], reduction="mean")
    close(scores, d["scores"])


def test_r3m_vit_checkpoint_and_features_match_the_reference(ref):
    model, preprocess = models.load(ref / "cache" / "r-r3m-vit")
    d = npz(ref, "r-r3m-vit")
    with torch.no_grad():
        enc = model.encode(torch.from_numpy(d["images"]))
    close(models.MeanExtractor(enc.dim)(enc), d["rep"])
    assert preprocess(torch.full((3, 240, 240), 255, dtype=torch.uint8)).max() == 255.0   # 0-255, not normalised


def test_default_mode_differs_only_where_documented(ref):
    """The fixed mode (key-padding masks) changes features when captions are padded."""
    fixed, _ = models.load(ref / "cache" / "v-cond", reference_compat=False)
    d = npz(ref, "v-cond")
    with torch.no_grad():
        ours = fixed.encode(torch.from_numpy(d["images"]), [str(c) for c in d["captions"]], mode="visual").tokens
    diff = (ours - torch.from_numpy(d["rep_visual"])).abs().max().item()
    assert diff > 1e-4


def test_converted_checkpoint_round_trips_through_our_format(ref, tmp_path):
    model, _ = models.load(ref / "cache" / "v-dual")
    models.save(model, tmp_path / "ours")
    again, _ = models.load(tmp_path / "ours")
    d = npz(ref, "v-dual")
    with torch.no_grad():
        close(again.encode(torch.from_numpy(d["images"]), [str(c) for c in d["captions"]]).tokens,
              d["rep_multimodal"])
