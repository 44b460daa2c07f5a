"""ARC suction precision at Top-1, Top-1 %, Top-5 % and Top-10 %, pooled over a whole split.

Per image, the positive-class probability map q (80 x 80) is thresholded at its maximum minus 1e-4
("top1") or at its 0.99 / 0.95 / 0.90 quantile (torch.quantile, linear); pixels strictly above the
threshold are selected; selected pixels labelled positive are true positives, labelled negative false
positives, unlabelled ones are ignored. By default only pixels of the image compete (ARC evaluates
the unpadded 640 x 480 image); the reference also ranks the square padding, which is unlabelled, never
trained, yet can take the top pixels, so that its Top-1 % often counts a handful of labelled pixels. Precision = sum TP / (sum TP + sum FP + 1e-8)
with the sums over **every image of the split** (ARC's evaluate.m pools the test set; the reference
pools per 512-image batch and averages batches, which differs when a split exceeds one batch).

q is smoothed before thresholding. Two modes:
- default: softmax over the class axis, then ARC's Gaussian blur expressed at the label resolution
  (ARC blurs the x8-upsampled map with sigma 7 px at full resolution, i.e. sigma 7/8 px here; kernel
  2*ceil(2 sigma)+1 = 5, replicate padding as MATLAB's imgaussfilt).
- `reference_compat=True`: the authors' numerics: softmax over dim 2 (image rows; their bug, which
  normalises each class column-wise), a 29 x 29, sigma 7 blur at 80 x 80 with reflect padding, and
  thresholds over all 6400 pixels, padding included.
"""
from __future__ import annotations

import math

import torch
import torch.nn.functional as F

LEVELS = {"top1": None, "p99": 0.99, "p95": 0.95, "p90": 0.90}
POSITIVE, NEGATIVE, IGNORE = 1, 0, 2


def gaussian_kernel(size: int, sigma: float) -> torch.Tensor:
    x = torch.linspace(-(size - 1) / 2, (size - 1) / 2, size)
    k = torch.exp(-0.5 * (x / sigma) ** 2)
    return k / k.sum()


def gaussian_blur(x: torch.Tensor, size: int, sigma: float, padding: str) -> torch.Tensor:
    """Separable blur of [B, C, H, W] with `padding` "reflect" or "replicate"."""
    k = gaussian_kernel(size, sigma).to(x)
    C, r = x.shape[1], size // 2
    x = F.pad(x, (r, r, r, r), mode=padding)
    x = F.conv2d(x, k.view(1, 1, 1, size).expand(C, 1, 1, size), groups=C)
    return F.conv2d(x, k.view(1, 1, size, 1).expand(C, 1, size, 1), groups=C)


def positive_map(logits: torch.Tensor, reference_compat: bool = False) -> torch.Tensor:
    """Logits [B, 3, H, W] -> smoothed positive-class probability [B, H, W]."""
    if reference_compat:
        probs = gaussian_blur(logits.softmax(dim=2), 29, 7.0, "reflect")
    else:
        sigma = 7.0 / 8
        probs = gaussian_blur(logits.softmax(dim=1), 2 * math.ceil(2 * sigma) + 1, sigma, "replicate")
    return probs[:, POSITIVE]


def upper_quantiles(flat: torch.Tensor, levels: list[float]) -> torch.Tensor:
    """torch.quantile(flat, levels, dim=1) (linear interpolation) to the bit, [len(levels), b], from
    the top (1 - min(levels)) of each row instead of a full sort: ~4x faster at 80 x 80, and the
    metric runs after every validation epoch. Rows with NaN go through torch.quantile itself."""
    q = torch.tensor(levels, dtype=flat.dtype)
    if torch.isnan(flat).any():
        return torch.quantile(flat, q, dim=1)
    n = flat.shape[1]
    ranks = q * (n - 1)
    below, above = ranks.long(), ranks.ceil().long()
    top = flat.topk(n - int(below.min()), dim=1, largest=True, sorted=True).values   # descending
    return torch.lerp(top[:, n - 1 - below], top[:, n - 1 - above], ranks - below).T


class PooledPrecision:
    """Accumulates TP and FP per level over batches; `compute()` gives the split's precisions."""

    def __init__(self) -> None:
        self.tp = {k: 0 for k in LEVELS}
        self.fp = {k: 0 for k in LEVELS}
        self.per_image = {k: [] for k in LEVELS}      # (tp, fp) of each image, in update order
        self.positives = self.labelled = 0

    def update(self, q: torch.Tensor, labels: torch.Tensor, inside: torch.Tensor | None = None) -> None:
        """q, labels [B, H, W]; `inside` [B, H, W] bool: the pixels that compete (default all).
        Images sharing one `inside` mask (all of them, for ARC's fixed 640 x 480) are thresholded
        together; torch.quantile along a dimension equals the per-image call."""
        if inside is None:
            inside = torch.ones_like(labels, dtype=torch.bool)
        start = 0
        while start < len(q):
            end = start + 1
            while end < len(q) and torch.equal(inside[end], inside[start]):
                end += 1
            where = inside[start]
            self._update_rows(q[start:end][:, where].float(), labels[start:end][:, where])
            start = end

    def _update_rows(self, flat: torch.Tensor, lab: torch.Tensor) -> None:
        """flat, lab [b, n]: the competing pixels of b images."""
        pos, neg = lab == POSITIVE, lab == NEGATIVE
        levels = [level for level in LEVELS.values() if level is not None]
        quantiles = dict(zip(levels, upper_quantiles(flat, levels)))
        for name, level in LEVELS.items():
            t = flat.max(1).values - 1e-4 if level is None else quantiles[level]
            selected = flat > t[:, None]
            tp, fp = (selected & pos).sum(1), (selected & neg).sum(1)
            self.tp[name] += int(tp.sum())
            self.fp[name] += int(fp.sum())
            self.per_image[name] += list(zip(tp.tolist(), fp.tolist()))
        self.positives += int(pos.sum())
        self.labelled += int((lab != IGNORE).sum())

    def compute(self) -> dict[str, float]:
        return {k: self.tp[k] / (self.tp[k] + self.fp[k] + 1e-8) for k in LEVELS}

    def counts(self) -> dict[str, tuple[list[int], list[int]]]:
        """Per level, the (numerator, denominator) of each image: TP and TP + FP, for `eval.stats`."""
        return {k: ([tp for tp, _ in v], [tp + fp for tp, fp in v]) for k, v in self.per_image.items()}

    def chance(self) -> float:
        """Precision of selecting labelled pixels at random: the split's positive rate."""
        return self.positives / max(self.labelled, 1)
