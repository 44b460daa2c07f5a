"""Adapter heads trained on frozen features: the pooling front (extractor + language pathway) and
the task heads of the reference (SETR-PUP segmenter for grasping, MLP box regressor for OCID-Ref)."""
from __future__ import annotations

import math

import torch
import torch.nn as nn

from models import Encoded, make_extractor

from .featurizer import map_heads
from .routing import route_to_grid


class Pooler(nn.Module):
    """Extractor over the backbone's tokens, projected to `width` first (None: the backbone's width,
    as the reference; a fixed width gives backbones of different widths heads of one capacity).

    Language for backbones that took none (`text_dim` set), as `fusion`:
    - "concat" (paper l.972): the pooled vector is concatenated with the sentence embedding (the
      masked mean of the frozen LM's token features), so out_dim = width + text_dim;
    - "tokens": the text tokens, projected to the token width by a trained linear map, join the
      visual tokens before pooling.
    `route_grid` (MAP only): initialise the MAP so that each latent starts attending to its cell of
    the backbone's `route_grid` patch grid (`eval/routing.py`)."""

    def __init__(self, kind: str, dim: int, n_latents: int, heads: int, text_dim: int | None = None,
                 width: int | None = None, fusion: str = "tokens", route_grid: tuple[int, int] | None = None):
        super().__init__()
        if fusion not in ("tokens", "concat"):
            raise ValueError(f"unknown fusion {fusion!r}; choose tokens or concat")
        if fusion == "concat" and text_dim and n_latents != 1:
            raise ValueError("concat fusion appends one sentence vector: it needs a single latent")
        width = width or dim
        self.project = nn.Linear(dim, width) if kind != "map" and width != dim else None
        heads = map_heads(width, heads)
        self.extractor = make_extractor(kind, width, n_latents, heads, in_dim=dim if kind == "map" else None)
        self.fusion = fusion if text_dim else None
        self.text = nn.Linear(text_dim, dim) if text_dim and fusion == "tokens" else None
        if route_grid is not None:
            if kind != "map":
                raise ValueError(f"grid routing initialises a MAP, not a {kind} extractor")
            route_to_grid(self.extractor, route_grid)
        self.width, self.n_latents = width, n_latents
        self.out_dim = width + (text_dim if self.fusion == "concat" else 0)

    def forward(self, vis: Encoded, text: Encoded | None = None) -> torch.Tensor:
        """-> [B, n_latents, out_dim]."""
        if self.fusion is not None and text is None:
            raise ValueError("this pooler was built with a language pathway but got no text tokens")
        if self.text is not None:
            vis = Encoded(torch.cat([vis.tokens, self.text(text.tokens)], 1), torch.cat([vis.mask, text.mask], 1),
                          vis.n_cls, vis.grid)
        if self.project is not None:
            vis = Encoded(self.project(vis.tokens), vis.mask, vis.n_cls, vis.grid)
        pooled = self.extractor(vis)
        if self.fusion == "concat":
            w = text.mask.to(text.tokens.dtype)[..., None]
            sentence = (text.tokens * w).sum(1) / w.sum(1).clamp(min=1)
            pooled = torch.cat([pooled, sentence[:, None]], -1)
        return pooled


def capped_width(kind: str, dim: int, max_width: int | None) -> int | None:
    """The `width` for a MAP capped at `max_width` (narrower tokens keep their width; other
    extractors keep the token width): the episodic policies' rule."""
    return min(dim, max_width) if kind == "map" and max_width else None


def pup_stage(c_in: int, c_out: int) -> nn.Sequential:
    return nn.Sequential(nn.Conv2d(c_in, c_out, 3, padding=1), nn.BatchNorm2d(c_out), nn.ReLU(),
                         nn.Upsample(scale_factor=2, mode="bilinear", align_corners=True))


class SegmentationHead(nn.Module):
    """SETR progressive upsampling: latents [B, g*g, D] as a g x g grid (row-major) -> four
    conv-BN-ReLU-x2 stages (128, 64, 32, 16) -> 3-class logits [B, 3, 16g, 16g] (80 x 80 for g = 5)."""

    def __init__(self, dim: int, n_latents: int = 25, channels=(128, 64, 32, 16), classes: int = 3):
        super().__init__()
        self.grid = math.isqrt(n_latents)
        if self.grid ** 2 != n_latents:
            raise ValueError(f"the segmentation head needs a square number of latents, got {n_latents}")
        widths = (dim, *channels)
        self.stages = nn.Sequential(*(pup_stage(a, b) for a, b in zip(widths, widths[1:])))
        self.classify = nn.Conv2d(channels[-1], classes, 3, padding=1)

    def forward(self, latents: torch.Tensor) -> torch.Tensor:
        B, N, D = latents.shape
        grid = latents.transpose(1, 2).reshape(B, D, self.grid, self.grid)
        return self.classify(self.stages(grid))


class BoxHead(nn.Module):
    """Pooled feature [B, 1, D] -> MLP (512, 256, 128, 64) with GELU -> (x, y, w, h) in 224-px units.
    The reference regresses raw pixels; `box_mean`/`box_std` (the training boxes' statistics) make the
    MLP predict offsets in standard deviations from the mean box instead, which it reaches in a few
    steps (raw pixels start ~100 px away, and Adam moves a bias ~1e-3 per step)."""

    def __init__(self, dim: int, hidden=(512, 256, 128, 64), box_mean: torch.Tensor | None = None,
                 box_std: torch.Tensor | None = None):
        super().__init__()
        layers, width = [], dim
        for h in hidden:
            layers += [nn.Linear(width, h), nn.GELU()]
            width = h
        self.mlp = nn.Sequential(*layers, nn.Linear(width, 4))
        self.register_buffer("box_mean", None if box_mean is None else box_mean.float().clone())
        self.register_buffer("box_std", None if box_std is None else box_std.float().clamp(min=1e-3).clone())

    def forward(self, pooled: torch.Tensor) -> torch.Tensor:
        out = self.mlp(pooled.flatten(1))
        return out if self.box_mean is None else out * self.box_std + self.box_mean


class Adapter(nn.Module):
    """Pooler then head: what a task trains on cached features. With `precision="bf16"` the head runs
    under CPU bf16 autocast (the SETR's convolutions are ~2.5x faster on AMX); the pooler stays fp32
    (bf16 attention backward is slow on CPU)."""

    def __init__(self, pooler: Pooler, head: nn.Module, precision: str = "fp32"):
        super().__init__()
        if precision not in ("fp32", "bf16"):
            raise ValueError(f"unknown precision {precision!r}; choose fp32 or bf16")
        self.pooler, self.head, self.precision = pooler, head, precision

    def forward(self, vis: Encoded, text: Encoded | None = None) -> torch.Tensor:
        pooled = self.pooler(vis, text)
        with torch.autocast(pooled.device.type, dtype=torch.bfloat16, enabled=self.precision == "bf16"):
            return self.head(pooled).float()
