"""Pooling token features into what a downstream head takes: MAP, mean, CLS and grid extractors.

All take `models.features.Encoded` (tokens + mask) and know their output width and latent count.
MAP (multi-head attention pooling, Set-Transformer PMA style, as the paper) is trained with the
downstream head; unlike the reference's it never attends to padded tokens.
"""
from __future__ import annotations

import math

import torch
import torch.nn as nn
import torch.nn.functional as F

from .blocks import RMSNorm, SwishGLU
from .features import Encoded


class MAPExtractor(nn.Module):
    """n_latents learned queries attend over the (projected) tokens; post-norm residual blocks.
    `in_dim` (default `dim`): the token width, when the pooling runs narrower than the backbone."""

    def __init__(self, dim: int, n_latents: int = 1, heads: int = 8, mlp_ratio: float = 4.0,
                 in_dim: int | None = None):
        super().__init__()
        if dim % heads:
            raise ValueError(f"width {dim} is not divisible by {heads} heads")
        self.out_dim, self.n_latents, self.heads = dim, n_latents, heads
        self.latents = nn.Parameter(torch.randn(n_latents, dim) * 0.02)
        self.projection = nn.Linear(in_dim or dim, dim)
        self.q = nn.Linear(dim, dim, bias=False)
        self.kv = nn.Linear(dim, 2 * dim, bias=False)
        self.proj = nn.Linear(dim, dim)
        self.attn_norm, self.mlp_norm = RMSNorm(dim), RMSNorm(dim)
        hidden = int(mlp_ratio * dim)
        self.mlp = nn.Sequential(SwishGLU(dim, hidden), nn.Linear(hidden, dim))
        self.register_buffer("key_positions", None)

    def add_positions(self, x: torch.Tensor, enc: Encoded) -> torch.Tensor:
        """x + the fixed `key_positions` [gh * gw, dim] on the patch-grid tokens (none by default:
        the reference relies on the backbone's own position embeddings)."""
        if enc.grid is None or enc.grid[0] * enc.grid[1] != len(self.key_positions):
            raise ValueError(f"key positions for {len(self.key_positions)} patches, but the tokens carry "
                             f"the grid {enc.grid}")
        start, n = enc.n_cls, len(self.key_positions)
        return torch.cat([x[:, :start], x[:, start:start + n] + self.key_positions, x[:, start + n:]], 1)

    def forward(self, enc: Encoded) -> torch.Tensor:
        """-> [B, n_latents, dim]."""
        x = self.projection(enc.tokens)
        if self.key_positions is not None:
            x = self.add_positions(x, enc)
        B, N, D = x.shape
        h = self.heads
        z = self.latents.expand(B, -1, -1)
        q = self.q(z).view(B, self.n_latents, h, D // h).transpose(1, 2)
        k, v = self.kv(x).view(B, N, 2, h, D // h).permute(2, 0, 3, 1, 4)
        mask = enc.mask[:, None, None, :].bool()
        a = F.scaled_dot_product_attention(q, k, v, attn_mask=mask)
        z = self.attn_norm(z + self.proj(a.transpose(1, 2).reshape(B, self.n_latents, D)))
        return self.mlp_norm(z + self.mlp(z))


class MeanExtractor(nn.Module):
    """Mean over real tokens (CLS tokens excluded unless `include_cls`)."""

    n_latents = 1

    def __init__(self, dim: int, include_cls: bool = False):
        super().__init__()
        self.out_dim, self.include_cls = dim, include_cls

    def forward(self, enc: Encoded) -> torch.Tensor:
        tokens, mask = enc.tokens, enc.mask
        if enc.n_cls and not self.include_cls:
            tokens, mask = tokens[:, enc.n_cls:], mask[:, enc.n_cls:]
        w = mask.to(tokens.dtype)[..., None]
        return ((tokens * w).sum(1) / w.sum(1).clamp(min=1))[:, None]


class CLSExtractor(nn.Module):
    """The CLS token(s) of models that have one (R-MVP)."""

    def __init__(self, dim: int, n_latents: int = 1):
        super().__init__()
        self.out_dim, self.n_latents = dim, n_latents

    def forward(self, enc: Encoded) -> torch.Tensor:
        if enc.n_cls < self.n_latents:
            raise ValueError(f"the backbone gives {enc.n_cls} CLS token(s); use the MAP or mean extractor")
        return enc.tokens[:, :self.n_latents]


class GridExtractor(nn.Module):
    """The patch tokens as their 2-D grid, average-pooled to a sqrt(n_latents)^2 grid (row-major):
    SETR's own input to its upsampling decoder, with no learned routing. A MAP with many latents must
    learn to send each latent to its region, which takes thousands of steps; this needs none."""

    def __init__(self, dim: int, n_latents: int = 25):
        super().__init__()
        self.side = math.isqrt(n_latents)
        if self.side ** 2 != n_latents:
            raise ValueError(f"the grid extractor needs a square number of latents, got {n_latents}")
        self.out_dim, self.n_latents = dim, n_latents

    def forward(self, enc: Encoded) -> torch.Tensor:
        if enc.grid is None:
            raise ValueError("the backbone's tokens carry no patch grid; use the MAP or mean extractor")
        gh, gw = enc.grid
        patches = enc.tokens[:, enc.n_cls:enc.n_cls + gh * gw]
        B, _, D = patches.shape
        x = F.adaptive_avg_pool2d(patches.transpose(1, 2).reshape(B, D, gh, gw), self.side)
        return x.flatten(2).transpose(1, 2)


def make_extractor(kind: str, dim: int, n_latents: int = 1, heads: int = 8, in_dim: int | None = None) -> nn.Module:
    """`in_dim` (MAP only): tokens of that width are projected to `dim` before pooling."""
    if kind == "map":
        return MAPExtractor(dim, n_latents, heads, in_dim=in_dim)
    if in_dim not in (None, dim):
        raise ValueError(f"the {kind} extractor keeps the token width ({in_dim}); only map can change it")
    if kind == "mean":
        return MeanExtractor(dim)
    if kind == "cls":
        return CLSExtractor(dim, n_latents)
    if kind == "grid":
        return GridExtractor(dim, n_latents)
    raise ValueError(f"unknown extractor {kind!r}; choose map, mean, cls or grid")
