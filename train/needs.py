"""What a model needs from the data, derived from its `ModelConfig`: the data module reads it, so
nothing a model determines (example kind, alpha, resolution, patch count, captions, cached features,
pixel scaling) is stated twice (litgpt's `DataModule.connect`)."""
from __future__ import annotations

from dataclasses import dataclass

from models.config import ModelConfig


class RunError(ValueError):
    """A run that cannot start or did not finish as configured (the CLI prints it: one line, exit 2)."""


@dataclass(frozen=True)
class DataNeeds:
    kind: str                   # single | pair | quintet (pipeline/index.py)
    alpha: float                # V-Gen: an example generates its caption when its draw u < alpha
    resolution: int
    n_patches: int              # patch-masking draws per example: (resolution // patch) ** 2
    captions: bool              # token ids and masks
    features: bool              # the frozen LM's cached features can replace running it
    normalize: str              # imagenet, or none (R3M: 0-255 pixels)
    language: str | None        # the frozen LM the features must come from
    language_dim: int | None


def data_needs(cfg: ModelConfig, language_dim: int | None = None) -> DataNeeds:
    """`language_dim`: the width of the model's frozen LM (checked against cached features)."""
    r3m = cfg.arch.startswith("r3m")
    captions = cfg.arch != "mvp" and cfg.use_language
    features = captions and cfg.arch != "m3ae"             # M3AE learns its own text embedding
    return DataNeeds(kind="quintet" if r3m else "pair" if cfg.frames == 2 else "single",
                     alpha=cfg.alpha if cfg.arch == "voltron" else 0.0, resolution=cfg.resolution,
                     n_patches=(cfg.resolution // cfg.patch) ** 2, captions=captions, features=features,
                     normalize="none" if r3m else "imagenet", language=cfg.language if features else None,
                     language_dim=language_dim if features else None)
