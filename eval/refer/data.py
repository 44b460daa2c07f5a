"""OCID-Ref, read from its real layout with the reference preprocessing.

    <root>/{train,val,test}_expressions.json   {sentence_id: {scene_path, sentence, bbox, take_id, ...}}
    <root>/OCID-dataset/<scene_path>            640 x 480 RGB

`bbox` is a string holding a JSON array ``[x1, y1, x2, y2]`` in pixels (OCID-Ref's docs say x, y, w, h;
the data and the reference loader say corners). `take_id` (0-20) gives the clutter split:
0-9 free, 10-16 touching, 17-20 stacked. Images are padded to a square with 16 px left/right and
96 px top/bottom for 640 x 480 (672 x 672), resized to 224 (a factor 3); boxes get the same offset
and are floor-divided by the factor, then stored as (x, y, w, h). Split sizes are whatever the files
hold (the reference asserts the real counts, which breaks on any other data).
"""
from __future__ import annotations

import bisect
import hashlib
import json
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import torch
from PIL import Image

from pipeline.io import sha256_file

from ..images import DataError, pad_square, read_rgb, resize_uint8

SPLITS = ("train", "val", "test")
CLUTTER = ("free", "touching", "stacked")
IMAGE_SIZE = (640, 480)
IMAGE_RES = 224
PREPROCESSING = "ocid-ref-v1:pad-672(16,96),bilinear-aa-224,boxes-floor-div-3"


def clutter_of(take_id: int) -> int:
    """0 free (takes 0-9), 1 touching (10-16), 2 stacked (17-20)."""
    return bisect.bisect_left([9, 16, 20], take_id)


@dataclass
class Expression:
    sentence_id: str
    scene_path: str
    sentence: str
    box: tuple[int, int, int, int]      # x1, y1, x2, y2 in image pixels
    take_id: int
    kind: str | None = None             # the record's `sentence_type` (the proxy's; real OCID-Ref has none)

    @property
    def clutter(self) -> int:
        return clutter_of(self.take_id)


def parse_record(sid: str, rec, where: str) -> Expression:
    at = f"{where}: sentence {sid!r}"
    if not isinstance(rec, dict):
        raise DataError(f"{at}: expected an object, got {type(rec).__name__}")
    missing = [k for k in ("scene_path", "sentence", "bbox", "take_id") if k not in rec]
    if missing:
        raise DataError(f"{at}: missing fields {missing}")
    if not isinstance(rec["sentence"], str) or not rec["sentence"].strip():
        raise DataError(f"{at}: 'sentence' must be a non-empty string")
    if not isinstance(rec["scene_path"], str) or not rec["scene_path"]:
        raise DataError(f"{at}: 'scene_path' must be a relative path string")
    take = rec["take_id"]
    if isinstance(take, bool) or not isinstance(take, int) or not 0 <= take <= 20:
        raise DataError(f"{at}: 'take_id' must be an integer 0-20, got {take!r}")
    try:
        box = json.loads(rec["bbox"]) if isinstance(rec["bbox"], str) else None
    except json.JSONDecodeError:
        box = None
    if not (isinstance(box, list) and len(box) == 4 and all(isinstance(v, (int, float)) for v in box)):
        raise DataError(f"{at}: 'bbox' must be a string holding a JSON array [x1, y1, x2, y2], got {rec['bbox']!r}")
    x1, y1, x2, y2 = (int(v) for v in box)
    W, H = IMAGE_SIZE
    if not (0 <= x1 < x2 <= W and 0 <= y1 < y2 <= H):
        raise DataError(f"{at}: bbox {box} is not x1 < x2 <= {W}, y1 < y2 <= {H}")
    kind = rec.get("sentence_type")
    return Expression(str(sid), rec["scene_path"], rec["sentence"], (x1, y1, x2, y2), take,
                      kind if isinstance(kind, str) and kind else None)


def read_split(root: Path, split: str) -> list[Expression]:
    path = root / f"{split}_expressions.json"
    if not path.is_file():
        raise DataError(f"missing {path} (OCID-Ref's {split} annotations; the embedded proxy is made by "
                        f"`dvc repro proxy-refer`)")
    try:
        raw = json.loads(path.read_text())
    except json.JSONDecodeError as e:
        raise DataError(f"{path}: not valid JSON ({e})") from e
    if not isinstance(raw, dict):
        raise DataError(f"{path}: expected an object keyed by sentence id")
    out = [parse_record(sid, rec, str(path)) for sid, rec in raw.items()]
    if not out:
        raise DataError(f"{path}: no expressions")
    return sorted(out, key=lambda e: e.sentence_id)


def box_to_224(box: tuple[int, int, int, int], size=IMAGE_SIZE) -> tuple[int, int, int, int]:
    """Image-pixel corners -> (x, y, w, h) in the padded, resized 224-px frame (floored)."""
    W, H = size
    side = max(W, H) + 32                   # PADDED for OCID's size
    dx, dy, scale = (side - W) // 2, (side - H) // 2, side // IMAGE_RES
    x1, y1, x2, y2 = ((v + d) // scale for v, d in zip(box, (dx, dy, dx, dy)))
    return x1, y1, x2 - x1, y2 - y1


PADDED = max(IMAGE_SIZE) + 32          # the square images are padded to before resizing (672)


def load_image(path: Path) -> torch.Tensor:
    rgb = read_rgb(path)
    if (rgb.shape[1], rgb.shape[0]) != IMAGE_SIZE:
        raise DataError(f"{path}: expected {IMAGE_SIZE[0]}x{IMAGE_SIZE[1]}, got {rgb.shape[1]}x{rgb.shape[0]}")
    return resize_uint8(pad_square(torch.from_numpy(rgb).permute(2, 0, 1), PADDED, 0), IMAGE_RES)


def label_path(image: Path) -> Path:
    """OCID keeps each RGB image's instance labels at the same name under ``label/`` beside ``rgb/``."""
    return image.parent.parent / "label" / image.name


def read_label(image: Path) -> np.ndarray:
    """`image`'s instance label image (16-bit, 0 = table / background, ids in the order the objects
    were placed), checked."""
    path = label_path(image)
    if not path.is_file():
        raise DataError(f"missing label image {path} (the object set of {image.name})")
    with Image.open(path) as im:
        label = np.array(im)
    if label.ndim != 2 or (label.shape[1], label.shape[0]) != IMAGE_SIZE:
        raise DataError(f"{path}: expected a single-channel {IMAGE_SIZE[0]}x{IMAGE_SIZE[1]} label image, "
                        f"got shape {label.shape}")
    return label


def padded_label(image: Path) -> torch.Tensor:
    """The label image padded as `load_image` pads the image (PADDED x PADDED, 0 outside), int64."""
    label = torch.from_numpy(read_label(image).astype(np.int64))[None]
    return pad_square(label, PADDED, 0)[0]


def object_boxes(image: Path) -> list[tuple[int, tuple[int, int, int, int]]]:
    """(instance id, tight (x, y, w, h) box in the 224-px frame) of every object of `image`'s label
    image, by id."""
    label = read_label(image)
    from scipy import ndimage     # here: scipy costs ~0.5 s to import, and only selection reads labels
    return [(i, box_to_224((sx.start, sy.start, sx.stop, sy.stop)))
            for i, found in enumerate(ndimage.find_objects(label.astype(np.int64)), 1) if found is not None
            for sy, sx in [found]]


@dataclass
class OcidRef:
    root: Path
    splits: dict[str, list[Expression]]
    scenes: list[str]                  # distinct scene paths, sorted
    digest: str                        # sha256 over the annotation files and every image

    def image_path(self, scene: str) -> Path:
        return self.root / "OCID-dataset" / scene


def load(root: str | Path) -> OcidRef:
    root = Path(root)
    digest = hashlib.sha256()
    splits = {}
    for s in SPLITS:
        splits[s] = read_split(root, s)
        digest.update(f"{s}:{sha256_file(root / f'{s}_expressions.json')}\n".encode())
    scenes = sorted({e.scene_path for exprs in splits.values() for e in exprs})
    ds = OcidRef(root, splits, scenes, "")
    for scene in scenes:
        p = ds.image_path(scene)
        if not p.is_file():
            raise DataError(f"missing image {p} (scene_path {scene!r})")
        digest.update(f"{scene}:{sha256_file(p)}\n".encode())
    ds.digest = digest.hexdigest()
    return ds
