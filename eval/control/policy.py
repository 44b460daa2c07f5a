"""R3M's behaviour-cloning policy, with the MAP extractor Voltron trains alongside it.

R3M (``r3m@eval``, an mjrl ``BatchNormMLP``): [embedding ⊕ proprio] -> BatchNorm1d -> Linear 256 ->
tanh -> Linear 256 -> tanh -> Linear act_dim, the last layer's weight and bias x 0.01 at init, the
mean action taken as the action (no output shift or scale, the unused log-std left out). Voltron's
backbones give token sequences, so a one-latent MAP pools them first and is trained with the
policy (voltron-robotics#15); the backbone stays frozen.
"""
from __future__ import annotations

from collections.abc import Sequence

import torch
import torch.nn as nn

from models import Encoded

from ..heads import Pooler, capped_width

LAST_LAYER_SCALE = 0.01


class BCPolicy(nn.Module):
    """(frozen tokens, proprioception) -> action. `max_width` caps the MAP's width (see `Pooler`)."""

    def __init__(self, feature_dim: int, n_heads: int, proprio_dim: int, action_dim: int,
                 hidden: Sequence[int] = (256, 256), max_width: int | None = None, extractor: str = "map"):
        super().__init__()
        self.pooler = Pooler(extractor, feature_dim, 1, n_heads, width=capped_width(extractor, feature_dim, max_width))
        width = self.pooler.out_dim + proprio_dim
        self.norm = nn.BatchNorm1d(width)
        layers = []
        for h in hidden:
            layers += [nn.Linear(width, h), nn.Tanh()]
            width = h
        last = nn.Linear(width, action_dim)
        with torch.no_grad():
            last.weight.mul_(LAST_LAYER_SCALE)
            last.bias.mul_(LAST_LAYER_SCALE)
        self.mlp = nn.Sequential(*layers, last)

    def forward(self, vis: Encoded, proprio: torch.Tensor) -> torch.Tensor:
        """tokens [B, N, D] + proprio [B, P] -> actions [B, A]."""
        pooled = self.pooler(vis).flatten(1)
        return self.mlp(self.norm(torch.cat([pooled, proprio.to(pooled.dtype)], 1)))
