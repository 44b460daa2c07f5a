"""Grounding accuracy at IoU > 0.25 (strict), total and per clutter split, pooled over a split.

Boxes are (x, y, w, h) in 224-px units. A predicted box with negative width or height is clamped to
an empty box (IoU 0): the reference's box_iou on such inverted boxes can report positive overlaps.
A clutter split with no examples is absent from the result (not NaN).
"""
from __future__ import annotations

import torch

from .data import CLUTTER

THRESHOLD = 0.25


def xywh_to_xyxy(b: torch.Tensor) -> torch.Tensor:
    wh = b[..., 2:].clamp(min=0)
    return torch.cat([b[..., :2], b[..., :2] + wh], dim=-1)


def pairwise_iou(pred_xywh: torch.Tensor, target_xywh: torch.Tensor) -> torch.Tensor:
    """IoU of each predicted box with its own target: [B]."""
    a, b = xywh_to_xyxy(pred_xywh.float()), xywh_to_xyxy(target_xywh.float())
    lt, rb = torch.maximum(a[:, :2], b[:, :2]), torch.minimum(a[:, 2:], b[:, 2:])
    inter = (rb - lt).clamp(min=0).prod(dim=1)
    area = lambda x: (x[:, 2:] - x[:, :2]).prod(dim=1)  # noqa: E731
    union = area(a) + area(b) - inter
    return torch.where(union > 0, inter / union.clamp(min=1e-12), torch.zeros_like(inter))


class GroundingAccuracy:
    def __init__(self) -> None:
        self.hits = [0, 0, 0]
        self.count = [0, 0, 0]
        self.per_example: list[bool] = []     # hit of each example, in update order

    def update(self, pred_xywh: torch.Tensor, target_xywh: torch.Tensor, clutter: torch.Tensor) -> None:
        hit = pairwise_iou(pred_xywh, target_xywh) > THRESHOLD
        self.per_example += hit.tolist()
        for c in range(len(CLUTTER)):
            sel = clutter == c
            self.hits[c] += int(hit[sel].sum())
            self.count[c] += int(sel.sum())

    def compute(self) -> dict[str, float]:
        out = {"total_acc25": sum(self.hits) / sum(self.count)} if sum(self.count) else {}
        for c, name in enumerate(CLUTTER):
            if self.count[c]:
                out[f"{name}_acc25"] = self.hits[c] / self.count[c]
        return out

    def counts(self) -> dict[str, int]:
        return {name: n for name, n in zip(CLUTTER, self.count)}
