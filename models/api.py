"""The authors' calling conventions (voltron-robotics 1.1.0, its README's usage) on these models.

`model(images, language=None, mode=...)` returns the token tensor their `get_representations` does:
V-Cond / V-Dual / V-Gen / R-M3AE `multimodal` -> patches then language tokens, `visual` -> the patch rows;
R-MVP `patch` (or `visual`) -> patch rows, `cls` -> the CLS row; R-R3M -> [B, 1, D], its tokens
mean-pooled (their `VR3M` / `VRN3M` return that). `model(batch_dict)` is still the training forward.
`instantiate_extractor(backbone, n_latents=1)` is their zero-argument factory of a MAP head (twice the
backbone's heads, as theirs) that maps those tokens to [B, D] (one latent) or [B, n, D].
"""
from __future__ import annotations

from pathlib import Path
from typing import Callable

import numpy as np
import torch
import torch.nn as nn

from .extractors import MAPExtractor
from .features import Encoded


class AuthorsCall:
    """Mixin placed before nn.Module: a tensor first argument is a representation call."""

    def __call__(self, *args, **kwargs):
        if args and isinstance(args[0], torch.Tensor):
            return self.representations(*args, **kwargs)
        return super().__call__(*args, **kwargs)

    def representations(self, images: torch.Tensor, language=None, mode: str | None = None) -> torch.Tensor:
        arch = self.cfg.arch
        if arch.startswith("r3m"):
            if mode not in (None, "visual"):
                raise ValueError(f"R3M returns one pooled vector per image: mode must be 'visual', got {mode!r}")
            return self.encode(images, mode="visual").tokens.mean(1, keepdim=True)
        if arch == "mvp":
            mode = mode or "patch"
            if mode not in ("patch", "visual", "cls"):
                raise ValueError(f"R-MVP's mode is 'patch' or 'cls', got {mode!r}")
            enc = self.encode(images, mode="visual")
            return enc.tokens[:, :enc.n_cls] if mode == "cls" else enc.tokens[:, enc.n_cls:]
        return self.encode(images, language, mode or "multimodal").tokens


class VectorExtractor(nn.Module):
    """A MAP head over a [B, N, D] token tensor (or an `Encoded`): [B, D] for one latent, else [B, n, D]."""

    def __init__(self, dim: int, n_latents: int, heads: int):
        super().__init__()
        self.map = MAPExtractor(dim, n_latents, heads)

    def forward(self, tokens: torch.Tensor | Encoded) -> torch.Tensor:
        enc = tokens if isinstance(tokens, Encoded) else Encoded(
            tokens, torch.ones(tokens.shape[:2], dtype=torch.bool, device=tokens.device))
        out = self.map(enc)
        return out[:, 0] if out.shape[1] == 1 else out


def instantiate_extractor(backbone: nn.Module, n_latents: int = 1) -> Callable[[], VectorExtractor]:
    """A factory of new, randomly initialised MAP heads for `backbone` (train them with the downstream head)."""
    dim, heads = backbone.embed_dim, 2 * (backbone.n_heads or 8)      # ResNet-50 has no heads: 16 over 2048
    if dim % heads:
        raise ValueError(f"a MAP head of {heads} heads does not divide the backbone's width {dim}")
    return lambda: VectorExtractor(dim, n_latents, heads)


def read_image(path: str | Path) -> torch.Tensor:
    """uint8 [3, H, W] RGB, as torchvision.io.read_image gives (for the authors' usage example)."""
    from PIL import Image
    with Image.open(path) as im:
        return torch.from_numpy(np.array(im.convert("RGB"))).permute(2, 0, 1).contiguous()
