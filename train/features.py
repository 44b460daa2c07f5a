"""Cached language features are only valid for the language model that made them: training refuses
features whose recorded model, width or vocabulary differ from the model's own."""
from __future__ import annotations

import json
from pathlib import Path

from pipeline.language import vocabulary_digest
from pipeline.embed import language_dir

from .needs import DataNeeds, RunError


def check_features(manifests: Path, needs: DataNeeds) -> None:
    path = language_dir(manifests) / "features.safetensors"
    rebuild = (f"`python -m pipeline embed --manifests {manifests} --language {needs.language}` (DVC: "
               f"embed.language: {needs.language} in params.yaml, then `dvc repro embed`), or set data.features "
               f"false to run the language model every step")
    if not path.is_file():
        raise RunError(f"{path} is missing: build it with {rebuild}")
    from safetensors import safe_open
    with safe_open(str(path), "pt") as f:
        meta = json.loads((f.metadata() or {}).get("embed", "{}"))
    made = (meta.get("language"), meta.get("dim"), meta.get("vocabulary"))
    wanted = (needs.language, str(needs.language_dim), vocabulary_digest(needs.language))
    if made != wanted:
        raise RunError(f"{path} holds features of language model {made[0]!r} ({made[1]}-d, vocabulary "
                       f"{made[2]}) but the model uses {wanted[0]!r} ({wanted[1]}-d, vocabulary {wanted[2]}): "
                       f"rebuild them with {rebuild}")
