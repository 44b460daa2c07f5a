"""Oracle featurizers: tokens computed from the ground truth, looked up by the image's bytes (and the
expression). They bound what a head can do with perfect features and, next to a random frozen
network, show that the harness tells good features from bad ones.
"""
from __future__ import annotations

import hashlib

import torch
import torch.nn.functional as F

from models import Encoded
from models.patches import sincos_2d


def _key(image: torch.Tensor, text: str | None) -> str:
    h = hashlib.sha1(image.contiguous().numpy().tobytes())
    h.update((text or "").encode())
    return h.hexdigest()


class OracleFeaturizer:
    n_frames, accepts_language = 1, True

    def __init__(self, name: str, lookup: dict[str, torch.Tensor], data_digest: str,
                 grid: tuple[int, int] | None = None):
        self.name, self.lookup, self.grid = name, lookup, grid
        first = next(iter(lookup.values()))
        self.embed_dim, self.n_heads = first.shape[-1], 4
        self.identity = f"{name}:{data_digest}"

    def preprocess(self, images: torch.Tensor) -> torch.Tensor:
        return images                                  # keep the bytes the lookup is keyed by

    def __call__(self, x: torch.Tensor, language=None) -> Encoded:
        texts = list(language) if language is not None else [None] * len(x)
        try:
            tokens = torch.stack([self.lookup[_key(img, t)] for img, t in zip(x, texts)])
        except KeyError as e:
            raise KeyError(f"{self.name} only knows the images of the dataset it was built from") from e
        return Encoded(tokens, torch.ones(tokens.shape[:2], dtype=torch.bool), grid=self.grid)


def grasp_tokens(classes: torch.Tensor, grid: int = 5, sub: int = 4) -> torch.Tensor:
    """[80, 80] classes -> [grid^2, 64] tokens laid out as a ViT's patches: per cell (row-major) the
    positive and negative fractions of its sub x sub sub-cells, plus the 2-D sin-cos position code
    ViTs add (smooth in space, which is what lets MAP queries find a region by gradient descent)."""
    c = classes.float()[None, None]
    pos = F.adaptive_avg_pool2d((c == 1).float(), grid * sub)
    neg = F.adaptive_avg_pool2d((c == 0).float(), grid * sub)

    def cells(x):   # [1, 1, g*s, g*s] -> [g*g, s*s]
        return x.view(grid, sub, grid, sub).permute(0, 2, 1, 3).reshape(grid * grid, sub * sub)

    return torch.cat([cells(pos), cells(neg), sincos_2d(64 - 2 * sub * sub, grid)], dim=1)


def grasp_oracle(ds, prompt: str | None = "picking something up", grid: int = 14) -> OracleFeaturizer:
    """The label map as patch tokens at a ViT's resolution (14 x 14): the heads and the probe must read
    it through the same token grid as a backbone's."""
    lookup = {}
    for split in (ds.train, ds.test, *([ds.shift] if getattr(ds, "shift", None) is not None else [])):
        for img, lab in zip(split.images, split.labels):
            lookup[_key(img, prompt)] = grasp_tokens(lab, grid)
    return OracleFeaturizer("oracle", lookup, ds.digest, grid=(grid, grid))


def refer_oracle(ds, load_image, box_to_224) -> OracleFeaturizer:
    """One token per (image, expression): the target box (x, y, w, h) / 224, repeated to width 16."""
    lookup, images = {}, {scene: load_image(ds.image_path(scene)) for scene in ds.scenes}
    for exprs in ds.splits.values():
        for e in exprs:
            box = torch.tensor(box_to_224(e.box), dtype=torch.float32) / 224
            lookup[_key(images[e.scene_path], e.sentence)] = box.repeat(4)[None]
    return OracleFeaturizer("oracle", lookup, ds.digest)


def refer_select_oracle(data, load_image, padded_label, grid: int = 14) -> OracleFeaturizer:
    """Refer by selection's ceiling at token resolution (eval/refer/select.py): per (image, sentence),
    each of the 14 x 14 patch tokens holds the fraction of the patch covered by the named object's
    segmentation and by any object (x 4, width 8). Nothing names the box: the head must read the
    token map through the region pooling to choose."""
    lookup, images, labels = {}, {}, {}
    for e, r, k in zip(data.exprs, data.scene_of.tolist(), data.target.tolist()):
        if e.scene_path not in images:
            images[e.scene_path] = load_image(data.ds.image_path(e.scene_path))
            labels[e.scene_path] = padded_label(data.ds.image_path(e.scene_path))
        label = labels[e.scene_path]
        masks = torch.stack([label == int(data.instance[r, k]), label > 0]).float()[:, None]
        cells = F.avg_pool2d(masks, label.shape[-1] // grid).flatten(1).T                   # [grid^2, 2]
        lookup[_key(images[e.scene_path], e.sentence)] = cells.repeat(1, 4)
    return OracleFeaturizer("oracle", lookup, data.digest, grid=(grid, grid))
