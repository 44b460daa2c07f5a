"""Networks of the paper and the representation-loading API (no data loading, no training loop).

    import models
    model, preprocess = models.load("v-cond")              # or a checkpoint folder / the authors' .pt
    enc = model.encode(preprocess(uint8_images), ["open the drawer"], mode="multimodal")
    pooled = models.MAPExtractor(enc.dim, n_latents=1)(enc)   # trained with the downstream head

The authors' conventions work too (models/api.py): `model(img, lang, mode="multimodal")` returns their
token tensor and `models.instantiate_extractor(model)()` their MAP head to [B, D].

Models: `Voltron` (v-cond, v-dual, v-gen, v-cond-nolang, v-cond-base), `MVP` (r-mvp), `R3M`
(r-r3m-vit, r-r3m-rn50), `M3AE` (r-m3ae); `preset(name, size=...)` gives their configs and
`build(cfg)` the network; `compile_blocks(model)` compiles its transformer blocks for training. See `models/features.py` for the batch keys every `forward` reads.
"""
from .api import instantiate_extractor, read_image
from .blocks import compile_blocks
from .config import SIZES, ModelConfig, preset
from .extractors import CLSExtractor, GridExtractor, MAPExtractor, MeanExtractor, make_extractor
from .features import Encoded
from .networks import build
from .hub import available_models, cache_dir, load, make_preprocess, save

__all__ = ["instantiate_extractor", "read_image", "compile_blocks", "SIZES", "ModelConfig", "preset", "CLSExtractor", "GridExtractor", "MAPExtractor", "MeanExtractor", "make_extractor",
           "Encoded", "available_models", "build", "cache_dir", "load", "make_preprocess", "save"]
