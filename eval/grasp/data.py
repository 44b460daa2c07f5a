"""The ARC suction-based grasping dataset, read from its real layout with the reference preprocessing.

    <root>/train-split.txt, test-split.txt   one id per line
    <root>/shift-split.txt                   optional (the MuJoCo proxy's test split under shift; real ARC has none)
    <root>/color-input/<id>.png              RGB 640x480
    <root>/label/<id>.png                    single-channel: 0 negative, 128 positive, 255 unlabelled

`root` may also be the folder holding ``suction-based/data`` (the reference's ``data/grasping``).
Preprocessing (the authors' voltron-evaluation grasp loader): pad to a square (black image, label padded
with 255 = unlabelled), classes c = round(2 v / 255) -> 0 neg, 1 pos, 2 ignore, class map resized to
80 x 80 (nearest, as torch's interpolate picks src = floor(dst * scale)), image resized to 224. Examples
whose 80 x 80 labels are all "ignore" are skipped, as the reference does, but listed in the results, not
dropped silently. The loader refuses RGBA images, RGB labels, unknown label values, blank or duplicate
split lines, missing files and an id in two split files, naming the file. The shift split, when
present, is read like the others and enters the digest and the cache; without it both are what they
were before it existed.
"""
from __future__ import annotations

import hashlib
import json
import os
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
import torch
import torch.nn.functional as F
from PIL import Image

from safetensors import safe_open
from safetensors.torch import save_file

from pipeline.io import atomic_output, sha256_file

from ..images import DataError, pad_square, read_rgb, resize_uint8

LABEL_VALUES = (0, 128, 255)
LABEL_RES, IMAGE_RES = 80, 224
PREPROCESSING = "arc-v1:pad-square(0|255),nearest-80,bilinear-aa-224"
SPLITS, SHIFT = ("train", "test"), "shift"          # SHIFT: optional, read only where its split file exists


def find_root(root: str | Path) -> Path:
    root = Path(root)
    for candidate in (root, root / "suction-based" / "data", root / "data"):
        if (candidate / "train-split.txt").is_file():
            return candidate
    raise DataError(f"no ARC dataset under {root}: expected {root}/train-split.txt (or "
                    f"{root}/suction-based/data/train-split.txt) beside color-input/ and label/; "
                    f"the embedded proxy is made by `dvc repro proxy-grasp`")


def read_split(path: Path) -> list[str]:
    """Sorted ids of a split file; blank lines and duplicates are errors."""
    if not path.is_file():
        raise DataError(f"missing split file {path}")
    ids = []
    for n, line in enumerate(path.read_text().splitlines(), 1):
        if not line.strip():
            raise DataError(f"{path}:{n}: blank line (each line must hold one sample id)")
        ids.append(line.strip())
    dup = sorted({i for i in ids if ids.count(i) > 1})
    if dup:
        raise DataError(f"{path}: duplicate ids {dup[:5]}")
    return sorted(ids)


def read_label(path: Path) -> np.ndarray:
    if not path.is_file():
        raise DataError(f"missing label {path}")
    with Image.open(path) as im:
        if im.mode != "L":
            raise DataError(f"{path}: labels must be a single-channel 8-bit PNG (mode 'L'), got mode {im.mode!r}")
        lab = np.array(im)
    bad = sorted(set(np.unique(lab).tolist()) - set(LABEL_VALUES))
    if bad:
        raise DataError(f"{path}: label values {bad[:8]} are not in {LABEL_VALUES} (negative, positive, unlabelled)")
    return lab


def preprocess(rgb: np.ndarray, label: np.ndarray) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor]:
    """(uint8 [3, 224, 224] image, uint8 [80, 80] classes in {0, 1, 2}, bool [80, 80] in-image mask
    (False on the padding))."""
    side = max(rgb.shape[:2])
    img = pad_square(torch.from_numpy(rgb).permute(2, 0, 1), side, 0)
    lab = pad_square(torch.from_numpy(label)[None], side, 255)
    inside = pad_square(torch.ones(1, *label.shape), side, 0)
    small = F.interpolate(torch.stack([torch.round(lab.float() * 2 / 255), inside]), size=(LABEL_RES, LABEL_RES),
                          mode="nearest")
    return resize_uint8(img, IMAGE_RES), small[0, 0].to(torch.uint8), small[1, 0].bool()


@dataclass
class GraspSplit:
    ids: list[str]
    images: torch.Tensor          # uint8 [N, 3, 224, 224]
    labels: torch.Tensor          # uint8 [N, 80, 80]
    inside: torch.Tensor          # bool [N, 80, 80]: pixels of the image, not of the padding
    skipped: list[str] = field(default_factory=list)   # ids whose labels were all unlabelled


@dataclass
class ArcDataset:
    root: Path
    train: GraspSplit
    test: GraspSplit
    digest: str                   # sha256 over the split files and every image and label read
    shift: GraspSplit | None = None   # shift-split.txt: a test split under shift; None where the file is absent


def load_split(root: Path, ids: list[str], digest) -> GraspSplit:
    kept, images, labels, inside, skipped = [], [], [], [], []
    for i in ids:
        cpath, lpath = root / "color-input" / f"{i}.png", root / "label" / f"{i}.png"
        rgb, lab = read_rgb(cpath), read_label(lpath)
        if rgb.shape[:2] != lab.shape:
            raise DataError(f"{lpath}: label is {lab.shape[1]}x{lab.shape[0]} but its image is "
                            f"{rgb.shape[1]}x{rgb.shape[0]}")
        for p in (cpath, lpath):
            digest.update(f"{p.relative_to(root)}:{sha256_file(p)}\n".encode())
        img, classes, valid = preprocess(rgb, lab)
        if bool((classes == 2).all()):
            skipped.append(i)
            continue
        kept.append(i)
        images.append(img)
        labels.append(classes)
        inside.append(valid)
    if not kept:
        raise DataError(f"{root}: no example of this split has labelled pixels")
    return GraspSplit(kept, torch.stack(images), torch.stack(labels), torch.stack(inside), skipped)


def load(root: str | Path, cache: str | os.PathLike | None = None) -> ArcDataset:
    """The dataset under `root`; with `cache` (a folder), the preprocessed tensors are kept there
    keyed by the content digest, so later runs on the same bytes skip decoding and resizing."""
    root = find_root(root)
    names = SPLITS + ((SHIFT,) if (root / f"{SHIFT}-split.txt").is_file() else ())
    ids = {name: read_split(root / f"{name}-split.txt") for name in names}
    for n, first in enumerate(names):
        for second in names[n + 1:]:
            overlap = sorted(set(ids[first]) & set(ids[second]))
            if overlap:
                raise DataError(f"{root}: ids in both {first}-split.txt and {second}-split.txt: {overlap[:5]}")
    if cache is not None:
        digest = content_digest(root, ids)
        stored = Path(cache) / "grasp-data" / f"{digest}.safetensors"
        if stored.is_file():
            return _read_stored(root, stored, digest)
    digest = hashlib.sha256()
    splits = {}
    for name in names:
        digest.update(f"{name}:{sha256_file(root / f'{name}-split.txt')}\n".encode())
        splits[name] = load_split(root, ids[name], digest)
    ds = ArcDataset(root, splits["train"], splits["test"], digest.hexdigest(), splits.get(SHIFT))
    if cache is not None:
        _store(ds, Path(cache) / "grasp-data" / f"{ds.digest}.safetensors")
    return ds


def content_digest(root: Path, ids: dict[str, list[str]]) -> str:
    """The digest `load` computes (split files, then each image and label in split order: train, test,
    then shift where `ids` has it), without decoding anything."""
    digest = hashlib.sha256()
    for name, split_ids in ids.items():
        digest.update(f"{name}:{sha256_file(root / f'{name}-split.txt')}\n".encode())
        for i in split_ids:
            for p in (root / "color-input" / f"{i}.png", root / "label" / f"{i}.png"):
                if not p.is_file():
                    raise DataError(f"missing {'image' if 'color' in p.parent.name else 'label'} {p}")
                digest.update(f"{p.relative_to(root)}:{sha256_file(p)}\n".encode())
    return digest.hexdigest()


def _splits(ds: ArcDataset) -> dict[str, GraspSplit]:
    """The splits `ds` holds, by name, in `load`'s order."""
    return {"train": ds.train, "test": ds.test, **({SHIFT: ds.shift} if ds.shift is not None else {})}


def _store(ds: ArcDataset, path: Path) -> None:
    splits = _splits(ds)
    tensors = {f"{name}.{k}": getattr(split, k).contiguous()
               for name, split in splits.items() for k in ("images", "labels", "inside")}
    meta = {"ids": json.dumps({name: split.ids for name, split in splits.items()}),
            "skipped": json.dumps({name: split.skipped for name, split in splits.items()}),
            "preprocessing": PREPROCESSING}
    path.parent.mkdir(parents=True, exist_ok=True)
    with atomic_output(path) as tmp:
        save_file(tensors, str(tmp), metadata=meta)


def _read_stored(root: Path, path: Path, digest: str) -> ArcDataset:
    with safe_open(str(path), "pt") as f:
        meta = f.metadata()
        if meta.get("preprocessing") != PREPROCESSING:
            raise DataError(f"{path}: stored with other preprocessing; delete it")
        t = {k: f.get_tensor(k) for k in f.keys()}
    ids, skipped = json.loads(meta["ids"]), json.loads(meta["skipped"])
    splits = {name: GraspSplit(ids[name], t[f"{name}.images"], t[f"{name}.labels"], t[f"{name}.inside"], skipped[name])
              for name in ids}
    return ArcDataset(root, splits["train"], splits["test"], digest, splits.get(SHIFT))
