"""A MAP with many latents (grasping: 25, one per cell of a 5 x 5 grid) must learn to send each latent
to its region of the image; from the reference's initialisation (latents ~ N(0, 0.02), so every
latent attends almost uniformly) that took more than a thousand steps even on ground-truth features,
far beyond a CPU budget. `route_to_grid` keeps the architecture and starts it routed instead:

- a fixed position code is added to the patch tokens after the MAP's input projection (the keys
  then know where each patch is, whatever the backbone), and
- each latent starts as the code of its cell's centre, with the query and key maps set to scaled
  identities, so latent i's attention starts peaked on the patches of cell i.

Everything stays trainable; only the starting point differs from the reference. The code gives every
attention head the same `K = head_dim // 4` frequencies per axis, sin and cos of pi k u / side for
k = 1..K (u a row or column index of the patch grid, side its larger side): their sum over k is a
bump around zero offset about one cell wide, so the dot product of two codes peaks where the
positions agree.
"""
from __future__ import annotations

import math

import torch

from models import MAPExtractor

LATENT_SCALE = 0.25     # the latents' code amplitude (small: their residual adds little to the content)
QUERY_GAIN = 8.0        # query map = QUERY_GAIN x identity: peak logit 2 K / sqrt(head_dim) = 4 for 16-d heads


def grid_code(points: torch.Tensor, dim: int, heads: int, side: float) -> torch.Tensor:
    """points [M, 2] (row, col) in patch units -> [M, dim]; per head [sin r, cos r, sin c, cos c] at
    K frequencies, then zeros to the head width."""
    dh = dim // heads
    k = max(1, dh // 4)
    if 4 * k > dh:
        raise ValueError(f"grid routing needs heads of at least 4 dims; {dim} wide with {heads} heads has {dh}")
    w = math.pi * torch.arange(1, k + 1, dtype=torch.float64) / side
    r, c = points[:, :1].double() * w, points[:, 1:].double() * w
    one = torch.cat([torch.sin(r), torch.cos(r), torch.sin(c), torch.cos(c), torch.zeros(len(points), dh - 4 * k,
                                                                                        dtype=torch.float64)], 1)
    return one.repeat(1, heads).float()


def cell_centres(grid: tuple[int, int], cells: int) -> torch.Tensor:
    """[cells^2, 2] centres (row, col), in patch units, of a cells x cells split of the patch grid."""
    gh, gw = grid
    rows, cols = torch.meshgrid(torch.arange(cells), torch.arange(cells), indexing="ij")
    idx = torch.stack([rows.flatten(), cols.flatten()], 1).double() + 0.5
    return idx * torch.tensor([gh / cells, gw / cells], dtype=torch.float64) - 0.5


def quadrant_offsets(heads: int) -> torch.Tensor:
    """[heads, 2] offsets in quarter cells: four heads take the four quadrants of their cell (more
    heads cycle through them, one head takes the centre)."""
    if heads == 1:
        return torch.zeros(1, 2, dtype=torch.float64)
    quad = torch.tensor([[-1, -1], [-1, 1], [1, -1], [1, 1]], dtype=torch.float64)
    return quad[torch.arange(heads) % 4]


def route_to_grid(extractor: MAPExtractor, grid: tuple[int, int]) -> None:
    """Initialise `extractor` (square n_latents) to route latent i to cell i of the `grid` patches."""
    cells = math.isqrt(extractor.n_latents)
    if cells ** 2 != extractor.n_latents:
        raise ValueError(f"grid routing needs a square number of latents, got {extractor.n_latents}")
    W, h = extractor.out_dim, extractor.heads
    gh, gw = grid
    rows, cols = torch.meshgrid(torch.arange(gh), torch.arange(gw), indexing="ij")
    patches = torch.stack([rows.flatten(), cols.flatten()], 1)
    side = max(gh, gw)
    centres = cell_centres(grid, cells)
    step = torch.tensor([gh / cells, gw / cells], dtype=torch.float64) / 4
    offsets = quadrant_offsets(h) * step                 # head k looks at its own part of the cell
    dh = W // h
    latents = torch.cat([grid_code(centres + off, W, h, side)[:, k * dh:(k + 1) * dh] for k, off in enumerate(offsets)], 1)
    with torch.no_grad():
        extractor.key_positions = grid_code(patches, W, h, side)
        extractor.latents.copy_(LATENT_SCALE * latents)
        extractor.q.weight.copy_(QUERY_GAIN * torch.eye(W))
        extractor.kv.weight[:W].copy_(torch.eye(W))
