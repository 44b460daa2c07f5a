"""Building, saving and loading models: `models.load(name_or_path)` -> (model, preprocess), like CLIP.

Our checkpoints are folders: `config.json` (the `ModelConfig`, plus the sha256 of the weights) and
`model.safetensors`. The frozen language model's weights are left out when its source is a named
pretrained model on disk ("minilm", "distilbert"); otherwise they are saved.

Names (`available_models()`) resolve inside the cache directory: `$VOLTRON_CACHE`, else
`~/.cache/voltron-repro`, or the `cache_dir` argument: `<cache>/<name>/config.json` +
`model.safetensors` (ours), or `<cache>/<name>/<name>-config.json` + `<name>.pt` (the authors' released
files, `[state_dict, optimizer_state]`, converted on load; see `models/reference.py`). Nothing is
ever downloaded: a missing file is an error that says which file to put where.
"""
from __future__ import annotations

import json
import os
import re
from pathlib import Path
from typing import Callable

import torch
import torch.nn as nn
import torch.nn.functional as F
from safetensors.torch import load_file, save_file

from pipeline.io import atomic_output, sha256_file, write_json

from .networks import build
from .config import ModelConfig

FORMAT = "voltron-repro/1"
NAMES = ("v-cond", "v-dual", "v-gen", "v-cond-base", "v-cond-nolang", "r-mvp", "r-r3m-vit", "r-r3m-rn50",
         "r-m3ae")
IMAGENET_MEAN, IMAGENET_STD = (0.485, 0.456, 0.406), (0.229, 0.224, 0.225)
PRETRAINED_LM = ("minilm", "distilbert")


def available_models() -> list[str]:
    return list(NAMES)


def cache_dir(override: str | os.PathLike | None = None) -> Path:
    if override is not None:
        return Path(override)
    return Path(os.environ.get("VOLTRON_CACHE", Path.home() / ".cache" / "voltron-repro"))


def save(model: nn.Module, folder: str | os.PathLike) -> Path:
    """Write `folder/model.safetensors` and `folder/config.json` (atomically, weights first)."""
    folder = Path(folder)
    folder.mkdir(parents=True, exist_ok=True)
    skip_lm = model.cfg.language in PRETRAINED_LM
    state = {k: v.detach().cpu().contiguous() for k, v in model.state_dict().items()
             if not (skip_lm and k.startswith("lm."))}
    with atomic_output(folder / "model.safetensors") as tmp:
        save_file(state, str(tmp), metadata={"format": FORMAT})
    meta = {"format": FORMAT, "config": model.cfg.to_dict(), "weights_sha256": sha256_file(folder / "model.safetensors"),
            "language_weights_included": not skip_lm}
    write_json(folder / "config.json", meta, indent=2)
    return folder


def _load_ours(folder: Path, reference_compat: bool | None) -> nn.Module:
    meta = json.loads((folder / "config.json").read_text())
    if meta.get("format") != FORMAT:
        raise ValueError(f"{folder / 'config.json'} is not a {FORMAT} config (format {meta.get('format')!r})")
    weights = folder / "model.safetensors"
    if not weights.is_file():
        raise FileNotFoundError(f"{weights} is missing: put the model.safetensors written with config.json there")
    if sha256_file(weights) != meta["weights_sha256"]:
        raise ValueError(f"{weights} does not match the sha256 recorded in {folder / 'config.json'}")
    cfg = ModelConfig.from_dict(meta["config"])
    if reference_compat is not None:
        cfg.reference_compat = reference_compat
    model = build(cfg)
    missing, unexpected = model.load_state_dict(load_file(str(weights)), strict=False)
    missing = [k for k in missing if not (k.startswith("lm.") and not meta["language_weights_included"])]
    if missing or unexpected:
        raise ValueError(f"{weights}: missing keys {missing[:5]}, unexpected keys {unexpected[:5]}")
    return model


def _resolve(name_or_path: str | os.PathLike, cache: Path) -> Path:
    p = Path(name_or_path)
    if p.exists():
        return p
    name = str(name_or_path)
    if name not in NAMES:
        run = re.fullmatch(r"(?:.*/)?runs/([^/]+)/export/?", name)
        if run:          # the DVC pipeline's checkpoint folder, not made yet
            raise FileNotFoundError(f"{name} does not exist yet: `dvc repro pretrain@{run.group(1)}` trains it "
                                    f"(or `python -m train fit --config train/configs/{run.group(1)}.yaml`)")
        raise FileNotFoundError(f"{name!r} is neither a path nor a model name ({', '.join(NAMES)})")
    folder = cache / name
    if (folder / "config.json").is_file() or (folder / f"{name}-config.json").is_file():
        return folder
    raise FileNotFoundError(
        f"no checkpoint for {name!r} in the cache {cache}: put this project's checkpoint at "
        f"{folder}/config.json + {folder}/model.safetensors, or the authors' released files at "
        f"{folder}/{name}-config.json + {folder}/{name}.pt (set VOLTRON_CACHE or pass cache= to use another folder)")


def load(name_or_path: str | os.PathLike, device: str | torch.device = "cpu", freeze: bool = True,
         reference_compat: bool | None = None, cache: str | os.PathLike | None = None,
         ) -> tuple[nn.Module, Callable[[torch.Tensor], torch.Tensor]]:
    """(model, preprocess) for a model name (resolved in the cache) or a checkpoint folder / `.pt`.

    The authors' checkpoints load with `reference_compat=True` by default (their numerics); ours with
    what they were trained with. `preprocess` maps uint8 images [3, H, W] or [B, 3, H, W] to the
    model's input."""
    path = _resolve(name_or_path, cache_dir(cache))
    if path.is_dir() and (path / "config.json").is_file():
        model = _load_ours(path, reference_compat)
    else:
        from .reference import load_reference
        model = load_reference(path, True if reference_compat is None else reference_compat)
    model = model.to(device).eval()
    if freeze:
        model.requires_grad_(False)
    return model, make_preprocess(model.cfg)


def make_preprocess(cfg: ModelConfig) -> Callable[[torch.Tensor], torch.Tensor]:
    """Resize the short side to the model's resolution (bilinear, antialiased), centre-crop, scale to
    [0, 1] and ImageNet-normalise; the R3M models take 0-255 floats instead (as the reference)."""
    res, raw = cfg.resolution, cfg.arch.startswith("r3m")
    mean = torch.tensor(IMAGENET_MEAN).view(1, 3, 1, 1)
    std = torch.tensor(IMAGENET_STD).view(1, 3, 1, 1)

    def preprocess(img: torch.Tensor) -> torch.Tensor:
        x = img[None] if img.dim() == 3 else img
        if x.dtype != torch.uint8:
            raise TypeError(f"preprocess takes uint8 images [B, 3, H, W], got {x.dtype}")
        h, w = x.shape[-2:]
        s = res / min(h, w)
        size = (max(res, round(h * s)), max(res, round(w * s)))
        x = F.interpolate(x.float(), size=size, mode="bilinear", antialias=True, align_corners=False)
        top, left = (size[0] - res) // 2, (size[1] - res) // 2
        x = x[..., top:top + res, left:left + res].clamp(0, 255)
        if raw:
            return x
        return ((x / 255.0) - mean.to(x.device)) / std.to(x.device)

    return preprocess

