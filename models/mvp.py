"""R-MVP: the single-frame masked autoencoder of MVP (Xiao et al. 2022) on the same frames, no language.

Standard ViT blocks (LayerNorm, GELU, no LayerScale) and a CLS token, as the reference's `VMVP`
(voltron-robotics' `voltron/models/reproductions/vmvp.py`). The same normalised-pixel MSE on masked
patches as V-Cond.
"""
from __future__ import annotations

import torch
import torch.nn as nn

from .api import AuthorsCall
from .blocks import Block, reference_init
from .config import ModelConfig
from .features import Encoded, frames_of
from .patches import PatchEmbed, gather_tokens, masked_mse, normalized_targets, random_masking, sincos_2d


class MVP(AuthorsCall, nn.Module):
    has_language = False

    def __init__(self, cfg: ModelConfig):
        super().__init__()
        self.cfg = cfg
        self.embed_dim, self.n_heads, self.patch = cfg.width, cfg.heads, cfg.patch
        D, Dd = cfg.width, cfg.decoder_width
        self.patch2embed = PatchEmbed(cfg.resolution, cfg.patch, D)
        self.n_patches = self.patch2embed.grid ** 2
        self.register_buffer("encoder_pe", sincos_2d(D, self.patch2embed.grid, cls=True)[None])
        self.register_buffer("decoder_pe", sincos_2d(Dd, self.patch2embed.grid, cls=True)[None])
        self.cls_token = nn.Parameter(torch.zeros(1, 1, D))
        self.mask_token = nn.Parameter(torch.zeros(1, 1, Dd))
        self.encoder_blocks = nn.ModuleList(Block(D, cfg.heads, cfg.mlp_ratio, voltron=False)
                                            for _ in range(cfg.depth))
        self.encoder_norm = nn.LayerNorm(D, eps=1e-6)
        self.encoder2decoder = nn.Linear(D, Dd)
        self.decoder_blocks = nn.ModuleList(Block(Dd, cfg.decoder_heads, cfg.mlp_ratio, voltron=False)
                                            for _ in range(cfg.decoder_depth))
        self.decoder_norm = nn.LayerNorm(Dd, eps=1e-6)
        self.decoder_prediction = nn.Linear(Dd, cfg.patch ** 2 * 3)
        self.apply(reference_init)
        nn.init.normal_(self.cls_token, std=0.02)
        nn.init.normal_(self.mask_token, std=0.02)

    def forward_encoder(self, x: torch.Tensor) -> torch.Tensor:
        """Patch tokens (with PE) [B, M, D] -> [B, 1 + M, D], CLS first."""
        cls = (self.cls_token + self.encoder_pe[:, :1]).expand(x.shape[0], -1, -1)
        x = torch.cat([cls, x], dim=1)
        for block in self.encoder_blocks:
            x = block(x)
        return self.encoder_norm(x)

    def forward_decoder(self, latent: torch.Tensor, restore: torch.Tensor) -> torch.Tensor:
        x = self.encoder2decoder(latent)
        B, M1, _ = x.shape
        patches = torch.cat([x[:, 1:], self.mask_token.expand(B, self.n_patches - (M1 - 1), -1)], dim=1)
        x = torch.cat([x[:, :1], gather_tokens(patches, restore)], dim=1) + self.decoder_pe
        for block in self.decoder_blocks:
            x = block(x)
        return self.decoder_prediction(self.decoder_norm(x)[:, 1:])

    def forward(self, batch: dict, generator: torch.Generator | None = None) -> dict[str, torch.Tensor]:
        imgs = frames_of(batch, 1)[:, 0]
        keep, restore, mask = random_masking(self.n_patches, imgs.shape[0], self.cfg.mask_ratio, imgs.device,
                                             noise=batch.get("noise"), generator=generator)
        x = gather_tokens(self.patch2embed(imgs) + self.encoder_pe[:, 1:], keep)
        pred = self.forward_decoder(self.forward_encoder(x), restore)
        recon = masked_mse(pred, normalized_targets(imgs, self.patch), mask)
        return {"loss": recon, "recon": recon}

    def encode(self, frames: torch.Tensor, language=None, mode: str = "visual") -> Encoded:
        """[CLS, patches] [B, 1 + N, D] of the unmasked encoder (visual only: no language)."""
        if mode not in ("visual", "multimodal"):
            raise ValueError(f"mode must be 'multimodal' or 'visual', got {mode!r}")
        imgs = frames_of({"frames": frames}, 1)[:, 0]
        tokens = self.forward_encoder(self.patch2embed(imgs) + self.encoder_pe[:, 1:])
        return Encoded(tokens, torch.ones(tokens.shape[:2], dtype=torch.bool, device=tokens.device), n_cls=1,
                       grid=(self.patch2embed.grid,) * 2)
