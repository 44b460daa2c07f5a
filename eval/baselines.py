"""Trivial baselines that bound every table from below: what a head could score without looking at
the representation. They run through the same metrics, seeds and intervals as the models.

grasp (`python -m eval grasp --model prior|chance`):
- prior: the training labels' mean map, P(positive | pixel) over the training images, the same map
  for every test image (image-blind: what a head on constant features can at best learn);
- chance: an independent uniform random score per pixel (precision = the split's positive rate).

refer (`python -m eval refer --model mean-box|random-object|newest-object`):
- mean-box: the training boxes' mean, for every expression;
- random-object: a uniformly random object of the image's ground-truth object set (the instance ids
  of its label image), ignoring the sentence;
- newest-object: the object most recently placed, i.e. the largest instance id (OCID and the proxy
  number objects in the order they were added), ignoring the sentence.
"""
from __future__ import annotations

import torch

GRASP = ("prior", "chance")
REFER = ("mean-box", "random-object", "newest-object")


class Baseline:
    """A named predictor that needs no features; `identity` keys nothing (nothing is cached)."""

    accepts_language = True

    def __init__(self, name: str):
        self.name = self.identity = name


def grasp_logits(name: str, train_labels: torch.Tensor, n_test: int, seed: int) -> torch.Tensor:
    """3-class logits [n_test, 3, H, W] whose softmax is the baseline's map (the metric then smooths
    and thresholds them exactly as a head's)."""
    H, W = train_labels.shape[-2:]
    if name == "prior":
        positive = (train_labels == 1).float().sum(0)
        labelled = (train_labels != 2).float().sum(0)
        p = torch.where(labelled > 0, positive / labelled.clamp(min=1), torch.zeros_like(positive))
        p = p.expand(n_test, H, W)
    elif name == "chance":
        p = torch.rand(n_test, H, W, generator=torch.Generator().manual_seed(seed))
    else:
        raise ValueError(f"unknown grasp baseline {name!r}; choose from {', '.join(GRASP)}")
    probs = torch.stack([1 - p, p, torch.zeros_like(p)], 1)
    return torch.log(probs + 1e-6)


def refer_boxes(name: str, train_boxes: torch.Tensor, objects: list[list[tuple[int, tuple]]] | None,
                seed: int, n: int) -> torch.Tensor:
    """Predicted (x, y, w, h) [n, 4] for the n test expressions; `objects[i]` lists (instance id,
    224-px xywh box) of expression i's image (not needed for mean-box)."""
    if name == "mean-box":
        return train_boxes.mean(0).expand(n, 4).clone()
    if name not in REFER:
        raise ValueError(f"unknown refer baseline {name!r}; choose from {', '.join(REFER)}")
    gen = torch.Generator().manual_seed(seed)
    out = torch.zeros(n, 4)
    for i, objs in enumerate(objects):
        if not objs:
            continue                              # no object in the label image: an empty box, a miss
        if name == "newest-object":
            out[i] = torch.tensor(max(objs)[1], dtype=torch.float32)
        else:
            out[i] = torch.tensor(objs[int(torch.randint(len(objs), (1,), generator=gen))][1], dtype=torch.float32)
    return out
