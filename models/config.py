"""Model configurations: sizes, presets and the one dataclass every model is built from."""
from __future__ import annotations

import typing
from dataclasses import asdict, dataclass, field, fields, make_dataclass, replace

SIZES = {   # encoder depth/width/heads, decoder depth/width/heads (small, base: voltron/conf/models.py)
    "tiny": dict(depth=2, width=64, heads=2, decoder_depth=1, decoder_width=32, decoder_heads=2),
    "small": dict(depth=12, width=384, heads=6, decoder_depth=6, decoder_width=192, decoder_heads=6),
    "base": dict(depth=12, width=768, heads=12, decoder_depth=8, decoder_width=512, decoder_heads=16),
}


@dataclass
class ModelConfig:
    arch: str = "voltron"              # voltron | mvp | r3m-vit | r3m-rn50 | m3ae
    size: str = "small"
    depth: int = 12
    width: int = 384
    heads: int = 6
    decoder_depth: int = 6
    decoder_width: int = 192
    decoder_heads: int = 6
    resolution: int = 224
    patch: int = 16
    mlp_ratio: float = 4.0
    mask_ratio: float = 0.75
    text_mask_ratio: float = 0.75      # R-M3AE only (M3AE's default, see models/m3ae.py)
    # Voltron
    frames: int = 1                    # k: 1 (V-Cond) or 2 (V-Dual, V-Gen)
    alpha: float = 0.0                 # generation probability (V-Gen 0.5)
    use_language: bool = True
    recon_weight: float = 1.0
    lm_weight: float = 0.5
    max_lang_len: int = 20
    # the frozen language model: "minilm" (packaged), "distilbert" (local HF cache only),
    # a folder path, or "random" (a randomly initialised BERT of `language_config`, for tests)
    language: str = "minilm"
    language_config: dict = field(default_factory=dict)
    reference_compat: bool = False

    def to_dict(self) -> dict:
        return asdict(self)

    @classmethod
    def from_dict(cls, d: dict) -> "ModelConfig":
        known = {f for f in cls.__dataclass_fields__}
        unknown = set(d) - known
        if unknown:
            raise ValueError(f"unknown model config keys {sorted(unknown)}")
        return cls(**d)


def sized(size: str, **overrides) -> ModelConfig:
    if size not in SIZES:
        raise ValueError(f"unknown size {size!r}; choose from {sorted(SIZES)}")
    return ModelConfig(size=size, **{**SIZES[size], **overrides})


PRESETS = {
    "v-cond": dict(arch="voltron", frames=1, alpha=0.0),
    "v-dual": dict(arch="voltron", frames=2, alpha=0.0),
    "v-gen": dict(arch="voltron", frames=2, alpha=0.5),
    "v-cond-nolang": dict(arch="voltron", frames=1, alpha=0.0, use_language=False),
    "v-cond-base": dict(arch="voltron", frames=1, alpha=0.0, size="base"),
    "r-mvp": dict(arch="mvp"),
    "r-r3m-vit": dict(arch="r3m-vit"),
    "r-r3m-rn50": dict(arch="r3m-rn50"),
    "r-m3ae": dict(arch="m3ae"),
}


def preset(name: str, size: str | None = None, **overrides) -> ModelConfig:
    """The named model of the paper, e.g. preset("v-gen"), preset("v-cond", size="tiny")."""
    if name not in PRESETS:
        raise ValueError(f"unknown model {name!r}; choose from {sorted(PRESETS)}")
    p = dict(PRESETS[name])
    cfg = sized(size or p.pop("size", "small"), **{k: v for k, v in p.items() if k != "size"})
    return replace(cfg, **overrides)


# Every ModelConfig field as an optional override of a preset (None keeps the preset's value): the
# training module takes these, so LightningCLI offers each as `--model.<field>` (train/module.py).
_TYPES = typing.get_type_hints(ModelConfig)
FIELD_HELP = {
    "arch": "network family: voltron | mvp | r3m-vit | r3m-rn50 | m3ae (set by the preset)",
    "size": "tiny | small (ViT-S) | base (ViT-B): sets the depths, widths and heads below",
    "depth": "encoder blocks", "width": "encoder width", "heads": "encoder attention heads",
    "decoder_depth": "decoder blocks", "decoder_width": "decoder width", "decoder_heads": "decoder attention heads",
    "resolution": "input image side in pixels (the data module resizes to it)", "patch": "patch side in pixels",
    "mlp_ratio": "MLP hidden width / block width", "mask_ratio": "fraction of image patches masked in pretraining",
    "text_mask_ratio": "R-M3AE: fraction of caption tokens masked",
    "frames": "Voltron k: frames per example, 1 (V-Cond) or 2 (V-Dual, V-Gen)",
    "alpha": "V-Gen: probability that an example generates its caption instead of conditioning on it",
    "use_language": "condition on language (false: the no-language ablation)",
    "recon_weight": "weight of the reconstruction loss", "lm_weight": "V-Gen: weight of the language loss",
    "max_lang_len": "caption tokens, padded or truncated",
    "language": "frozen language model: minilm (packaged) | distilbert (local HF cache) | a folder | random",
    "language_config": "with language=random: the randomly initialised BERT/DistilBERT's config",
    "reference_compat": "the authors' attention masks and loss counts (to match their code and checkpoints)",
}
Overrides = make_dataclass("Overrides", [(f.name, typing.Optional[_TYPES[f.name]], field(default=None))
                                         for f in fields(ModelConfig)])
Overrides.__doc__ = ("Overrides of a preset's ModelConfig fields (None keeps the preset's value).\n\nArgs:\n"
                     + "".join(f"    {name}: {FIELD_HELP[name]}\n" for name in _TYPES))


def overridden(name: str, overrides: Overrides) -> ModelConfig:
    """`preset(name)` with every field `overrides` sets (size first: it sets the depths and widths)."""
    given = {k: v for k, v in asdict(overrides).items() if v is not None}
    return preset(name, size=given.pop("size", None), **given)
