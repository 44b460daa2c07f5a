"""Loading the authors' released checkpoints (`voltron-robotics`) into this project's models.

A released model is `<id>-config.json` (the reference class's constructor arguments) and `<id>.pt`, a
torch-saved list `[state_dict, optimizer_state]` (as the authors' trainer saved it and their `load()`
unpacks it) whose keys are the reference classes' own `state_dict` names. The checkpoint carries its DistilBERT weights (`lm.*`), so the language model is built
from DistilBERT's configuration (no download) and filled from the file; the tokenizer is the packaged
uncased WordPiece vocabulary, which is DistilBERT's. Loaded with `weights_only=True`.
"""
from __future__ import annotations

import json
from pathlib import Path

import torch
import torch.nn as nn

from .networks import build
from .config import SIZES, ModelConfig

DISTILBERT = {"model_type": "distilbert"}     # DistilBertConfig() defaults = distilbert-base-uncased shapes
RENAME = {"img_enc_token": "img_token", "lang_enc_token": "lang_token",
          "decoder_patch_prediction": "decoder_prediction"}
DROP = ("prefix_mask", "lm.embeddings.position_ids")


def detect_arch(state: dict) -> str:
    if "decoder_lang_prediction.weight" in state:
        return "v-gen"
    if "ctx_enc_pe" in state:
        return "v-dual"
    if "language_reward.0.weight" in state or any(k.startswith("language_reward.") for k in state):
        return "r-r3m-vit" if any(k.startswith("blocks.") for k in state) else "r-r3m-rn50"
    if "cls_token" in state and "lang2encoder.weight" not in state:
        return "r-mvp"
    if "lang2encoder.weight" in state:
        return "v-cond"
    raise ValueError("unrecognised checkpoint: none of the reference models' key layouts")


def config_from_reference(kw: dict, arch: str, reference_compat: bool) -> ModelConfig:
    if arch.startswith("r-r3m"):       # VR3M names its encoder arguments without the encoder_ prefix
        kw = {**kw, "encoder_depth": kw.get("depth", 12), "encoder_embed_dim": kw.get("embed_dim", 384),
              "encoder_n_heads": kw.get("n_heads", 6)}
    width = kw.get("encoder_embed_dim", 384)
    size = next((s for s, v in SIZES.items() if v["width"] == width and v["depth"] == kw.get("encoder_depth")),
                "custom")
    if kw.get("language_dim", 768) != 768 and arch != "r-mvp":
        raise ValueError(f"reference language_dim {kw['language_dim']} is not DistilBERT's 768")
    common = dict(size=size, resolution=kw.get("resolution", 224), patch=kw.get("patch_size", 16),
                  depth=kw.get("encoder_depth", 12), width=width, heads=kw.get("encoder_n_heads", 6),
                  mlp_ratio=kw.get("mlp_ratio", 4.0), mask_ratio=kw.get("mask_ratio", 0.75),
                  language="random", language_config=dict(DISTILBERT), reference_compat=reference_compat)
    decoder = dict(decoder_depth=kw.get("decoder_depth", 6), decoder_width=kw.get("decoder_embed_dim", 192),
                   decoder_heads=kw.get("decoder_n_heads", 6))
    if arch == "r-mvp":
        return ModelConfig(arch="mvp", use_language=False, **common, **decoder)
    if arch.startswith("r-r3m"):
        return ModelConfig(arch=arch[2:], **common)
    frames, alpha = (1, 0.0) if arch == "v-cond" else (2, 0.5 if arch == "v-gen" else 0.0)
    extra = dict(max_lang_len=kw.get("max_lang_len", 20), recon_weight=kw.get("mae_weight", 1.0),
                 lm_weight=kw.get("lm_weight", 0.5)) if arch == "v-gen" else {}
    return ModelConfig(arch="voltron", frames=frames, alpha=alpha, **common, **decoder, **extra)


def convert_state(state: dict, model: nn.Module) -> dict:
    """Reference keys and shapes -> ours."""
    ours = model.state_dict()
    out = {}
    for key, value in state.items():
        if key in DROP:
            continue
        head, _, rest = key.partition(".")
        key = ".".join([RENAME.get(head, head)] + ([rest] if rest else []))
        if key.startswith("lm.") and not key.startswith("lm.lm."):
            key = "lm." + key
        if key in ours and value.shape != ours[key].shape and value.numel() == ours[key].numel():
            value = value.reshape(ours[key].shape)       # e.g. V-Dual's [1, 1, 1, D] image token
        out[key] = value
    return out


def _files(path: Path) -> tuple[Path, Path]:
    if path.is_dir():
        pts = sorted(path.glob("*.pt"))
        if len(pts) != 1:
            raise FileNotFoundError(f"{path} must hold exactly one released <id>.pt checkpoint, found {len(pts)}")
        path = pts[0]
    config = path.with_name(f"{path.stem}-config.json")
    if not config.is_file():
        raise FileNotFoundError(f"{config} is missing: put the released {path.stem}-config.json next to {path.name}")
    return path, config


def load_reference(path: str | Path, reference_compat: bool = True) -> nn.Module:
    ckpt, config = _files(Path(path))
    obj = torch.load(ckpt, map_location="cpu", weights_only=True)
    state = obj[0] if isinstance(obj, (list, tuple)) else obj
    if not isinstance(state, dict):
        raise ValueError(f"{ckpt}: expected [state_dict, optimizer_state], got {type(obj).__name__}")
    arch = detect_arch(state)
    cfg = config_from_reference(json.loads(config.read_text()), arch, reference_compat)
    model = build(cfg)
    missing, unexpected = model.load_state_dict(convert_state(state, model), strict=False)
    if missing or unexpected:
        raise ValueError(f"{ckpt} ({arch}): missing keys {missing[:6]}, unexpected keys {unexpected[:6]}")
    return model
