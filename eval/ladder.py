"""Featurizers of known quality, for calibrating a task (`python -m eval calibrate`): ground truth with
growing noise, low-level pixel statistics, a frozen random network and constant features. Each is
also a plug-in (`--model eval.ladder:pixel_stats`, `eval.ladder:constant`); `--model pixels` is the
raw-pixel floor (`PatchPixels`).
"""
from __future__ import annotations

import hashlib

import torch
import torch.nn as nn
import torch.nn.functional as F

from models import Encoded

PATCH = 16


class PixelStats(nn.Module):
    """Per 16 x 16 patch of the (normalised) image: the mean and standard deviation of each channel
    and the 4 x 4 grid of sub-patch means: [B, 196, 54] tokens, a 14 x 14 patch grid. Informative
    (colours and coarse layout) and learning-free: a floor every learned representation should clear."""

    embed_dim = 3 * 2 + 3 * 16

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        B, C, H, W = x.shape
        g = H // PATCH
        patches = F.unfold(x, PATCH, stride=PATCH).view(B, C, PATCH * PATCH, g * g)
        mean, std = patches.mean(2), patches.std(2)
        sub = F.avg_pool2d(x, PATCH // 4).view(B, C, g, 4, g, 4).permute(0, 2, 4, 1, 3, 5).reshape(B, g * g, C * 16)
        return torch.cat([mean.transpose(1, 2), std.transpose(1, 2), sub], -1)


class PatchPixels(nn.Module):
    """Each 16 x 16 patch's (normalised) pixels as its token: [B, 196, 768], a 14 x 14 grid. The
    raw-pixel floor: what the probe and heads read from the image itself, learning-free."""

    embed_dim = 3 * PATCH * PATCH

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        return F.unfold(x, PATCH, stride=PATCH).transpose(1, 2)


class Constant(nn.Module):
    """The same tokens for every image (zeros, 14 x 14 x 54): no information at all."""

    embed_dim = PixelStats.embed_dim

    def forward(self, x: torch.Tensor, language=None) -> torch.Tensor:
        return torch.zeros(len(x), 196, self.embed_dim, device=x.device)


def pixel_stats() -> nn.Module:
    return PixelStats()


def pixels() -> nn.Module:
    return PatchPixels()


def constant() -> "ConstantFeaturizer":
    return ConstantFeaturizer()


class ConstantFeaturizer:
    """`Constant` behind the featurizer contract, declared language-taking so that no language
    pathway reaches the head either: the head sees nothing and must score at the image-blind level."""

    name, identity, n_frames, n_heads, accepts_language = "constant", "constant:v1", 1, 4, True
    embed_dim = Constant.embed_dim

    def preprocess(self, images: torch.Tensor) -> torch.Tensor:
        return images

    def __call__(self, x: torch.Tensor, language=None) -> Encoded:
        tokens = Constant()(x)
        return Encoded(tokens, torch.ones(tokens.shape[:2], dtype=torch.bool), grid=(14, 14))


class _Fixed:
    """A featurizer of tokens that ignore the image's content, vision-only (so a language task's
    pathway still brings the sentence): the calibration's known-uninformative rungs."""

    n_frames, n_heads, accepts_language, embed_dim = 1, 4, False, 64

    def preprocess(self, images: torch.Tensor) -> torch.Tensor:
        return images

    def __call__(self, x: torch.Tensor, language=None) -> Encoded:
        tokens = torch.stack([self.tokens(img) for img in x])
        return Encoded(tokens, torch.ones(tokens.shape[:2], dtype=torch.bool), grid=(14, 14))


class PositionOnly(_Fixed):
    """Every image the same 14 x 14 grid of 2-D sin-cos position codes (64-d): where, never what."""

    name, identity = "position", "position:v1"

    def __init__(self):
        from models.patches import sincos_2d
        self.codes = sincos_2d(self.embed_dim, 14)

    def tokens(self, img: torch.Tensor) -> torch.Tensor:
        return self.codes


class NoiseTokens(_Fixed):
    """Gaussian tokens drawn from a generator seeded by the image's bytes: one fixed, content-free code
    per image (a head can memorise training images, never generalise from them)."""

    name, identity = "noise", "noise:v1"

    def tokens(self, img: torch.Tensor) -> torch.Tensor:
        return seeded_normal(img, (196, self.embed_dim))


class NoisyFeaturizer:
    """`inner`'s tokens plus Gaussian noise of `sigma` times their per-dimension standard deviation
    (`scale`), drawn once per item from a generator seeded by the item's own tokens: frozen, like a
    backbone, and the same whatever the batching."""

    def __init__(self, inner, sigma: float, scale: torch.Tensor, seed: int = 0):
        self.inner, self.sigma, self.scale, self.seed = inner, float(sigma), scale.float(), seed
        self.name = f"{inner.name}+noise{sigma:g}"
        self.identity = f"{inner.identity}|noise={sigma:g}|seed={seed}"
        for key in ("embed_dim", "n_heads", "n_frames", "accepts_language"):
            setattr(self, key, getattr(inner, key))

    def preprocess(self, images: torch.Tensor) -> torch.Tensor:
        return self.inner.preprocess(images)

    def __call__(self, x: torch.Tensor, language=None) -> Encoded:
        enc = self.inner(x, language)
        noise = torch.stack([self._noise(t) for t in enc.tokens])
        return Encoded(enc.tokens + noise, enc.mask, enc.n_cls, enc.grid)

    def _noise(self, tokens: torch.Tensor) -> torch.Tensor:
        return seeded_normal(tokens.float(), tokens.shape, self.seed) * self.scale * self.sigma


def seeded_normal(content: torch.Tensor, shape, seed: int = 0) -> torch.Tensor:
    """Standard normal draws from a generator seeded by `content`'s bytes (xor `seed`): the same
    draws for the same content, whatever the batching."""
    key = hashlib.sha256(content.contiguous().numpy().tobytes()).digest()
    return torch.randn(shape, generator=torch.Generator().manual_seed(int.from_bytes(key[:8], "little") ^ seed))
