"""Images to patch tokens and back, fixed 2-D sin-cos position tables, and random masking."""
from __future__ import annotations

import math

import torch
import torch.nn as nn

from . import draws


class PatchEmbed(nn.Module):
    """Conv (kernel = stride = patch) 3 -> D, flattened row-major over the grid: [B, 3, H, W] -> [B, N, D]."""

    def __init__(self, resolution: int, patch: int, dim: int, channels: int = 3):
        super().__init__()
        if resolution % patch:
            raise ValueError(f"resolution {resolution} is not a multiple of the patch size {patch}")
        self.grid = resolution // patch
        self.proj = nn.Conv2d(channels, dim, kernel_size=patch, stride=patch)
        w = self.proj.weight.data
        nn.init.xavier_uniform_(w.view(w.shape[0], -1))

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        return self.proj(x).flatten(2).transpose(1, 2)


def patchify(imgs: torch.Tensor, patch: int) -> torch.Tensor:
    """[B, 3, H, W] -> [B, N, P*P*3], patches in raster order, pixels (row, col, channel) inside."""
    B, C, H, W = imgs.shape
    x = imgs.reshape(B, C, H // patch, patch, W // patch, patch)
    return torch.einsum("bchpwq->bhwpqc", x).reshape(B, (H // patch) * (W // patch), patch * patch * C)


def unpatchify(x: torch.Tensor, patch: int, channels: int = 3) -> torch.Tensor:
    B, N, _ = x.shape
    g = int(math.isqrt(N))
    x = x.reshape(B, g, g, patch, patch, channels)
    return torch.einsum("bhwpqc->bchpwq", x).reshape(B, channels, g * patch, g * patch)


def _sincos_1d(dim: int, pos: torch.Tensor) -> torch.Tensor:
    omega = 1.0 / 10000 ** (torch.arange(dim // 2, dtype=torch.float64) / (dim / 2.0))
    out = pos.reshape(-1).double()[:, None] * omega[None]
    return torch.cat([torch.sin(out), torch.cos(out)], dim=1)


def sincos_1d(dim: int, length: int) -> torch.Tensor:
    """[length, dim] fixed 1-D sin-cos table: [sin(p w_k) | cos(p w_k)], w_k = 1e4^(-2k/dim)."""
    if dim % 2:
        raise ValueError(f"1-D sin-cos position tables need an even width, got {dim}")
    return _sincos_1d(dim, torch.arange(length)).float()


def sincos_2d(dim: int, grid: int, cls: bool = False) -> torch.Tensor:
    """[grid*grid (+1), dim]: first half of the channels encodes the column, second half the row
    (as MAE and the reference); an all-zero row first when `cls`."""
    if dim % 4:
        raise ValueError(f"2-D sin-cos position tables need a width divisible by 4, got {dim}")
    rows, cols = torch.meshgrid(torch.arange(grid), torch.arange(grid), indexing="ij")
    table = torch.cat([_sincos_1d(dim // 2, cols), _sincos_1d(dim // 2, rows)], dim=1).float()
    return torch.cat([torch.zeros(1, dim), table]) if cls else table


def random_masking(n: int, batch: int, ratio: float, device=None, noise: torch.Tensor | None = None,
                   generator: torch.Generator | None = None) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor]:
    """One random mask per example (shared by all frames of that example): the patches with the
    smallest of n uniform draws stay visible (`noise` [B, n] gives the draws, else they are drawn).

    Returns (keep_idx [B, n_keep], restore_idx [B, n], mask [B, n] with 1 = removed), where keep_idx
    lists the visible patches and restore_idx un-shuffles [visible, masked] back to raster order.
    """
    n_keep = int(n * (1 - ratio))
    if noise is None:
        noise = draws.rand(batch, n, device=device, generator=generator)
    elif noise.shape != (batch, n):
        raise ValueError(f"noise must be [{batch}, {n}], got {tuple(noise.shape)}")
    shuffle = torch.argsort(noise, dim=1)
    restore = torch.argsort(shuffle, dim=1)
    mask = torch.ones(batch, n, device=device)
    mask[:, :n_keep] = 0
    return shuffle[:, :n_keep], restore, torch.gather(mask, 1, restore)


def gather_tokens(x: torch.Tensor, idx: torch.Tensor) -> torch.Tensor:
    """x [B, N, D] (or [B, K, N, D]) at token indices idx [B, M] -> [B, M, D] (or [B, K, M, D])."""
    if x.dim() == 4:
        return torch.gather(x, 2, idx[:, None, :, None].expand(-1, x.shape[1], -1, x.shape[-1]))
    return torch.gather(x, 1, idx[:, :, None].expand(-1, -1, x.shape[-1]))


def normalized_targets(imgs: torch.Tensor, patch: int) -> torch.Tensor:
    """Per-patch normalised pixel targets: (t - mean) / sqrt(unbiased var + 1e-6)."""
    t = patchify(imgs, patch)
    return (t - t.mean(dim=-1, keepdim=True)) / (t.var(dim=-1, keepdim=True, unbiased=True) + 1e-6) ** 0.5


def masked_mse(pred: torch.Tensor, target: torch.Tensor, mask: torch.Tensor) -> torch.Tensor:
    """Mean squared error over the masked (mask == 1) patches only."""
    per_patch = ((pred - target) ** 2).mean(dim=-1)
    return (per_patch * mask).sum() / mask.sum()
