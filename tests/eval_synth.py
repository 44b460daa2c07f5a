"""Tiny datasets in the ARC and OCID-Ref layouts, drawn with numpy (no renderer): coloured rectangles
on a grey table, so loaders, metrics and heads can be tested in a second."""
from __future__ import annotations

import json
from pathlib import Path

import numpy as np
from PIL import Image

COLOURS = {"red": (220, 40, 40), "green": (40, 180, 60), "blue": (40, 70, 220), "yellow": (230, 210, 40)}


def _rects(rng, n, W=640, H=480, size=(60, 140)):
    out = []
    while len(out) < n:
        w, h = rng.integers(*size, 2)
        x, y = int(rng.integers(20, W - w - 20)), int(rng.integers(20, H - h - 20))
        if all(x + w < a or a + c < x or y + h < b or b + d < y for a, b, c, d in out):
            out.append((x, y, int(w), int(h)))
    return out


def write_arc(root: Path, n_train: int = 8, n_test: int = 3, seed: int = 0, n_shift: int = 0) -> Path:
    """Rectangles whose interiors are positive, table negative, a 255 band at the rectangle edges;
    `n_shift` more images in shift-split.txt."""
    rng = np.random.default_rng(seed)
    for d in ("color-input", "label"):
        (root / d).mkdir(parents=True, exist_ok=True)
    ids = [f"{i:06d}" for i in range(n_train + n_test + n_shift)]
    for i in ids:
        img = np.full((480, 640, 3), 128, np.uint8)
        lab = np.zeros((480, 640), np.uint8)
        for k, (x, y, w, h) in enumerate(_rects(rng, 3)):
            img[y:y + h, x:x + w] = list(COLOURS.values())[k]
            lab[y - 6:y + h + 6, x - 6:x + w + 6] = 255
            lab[y + 12:y + h - 12, x + 12:x + w - 12] = 128
        Image.fromarray(img).save(root / "color-input" / f"{i}.png")
        Image.fromarray(lab, mode="L").save(root / "label" / f"{i}.png")
    (root / "train-split.txt").write_text("\n".join(ids[:n_train]) + "\n")
    (root / "test-split.txt").write_text("\n".join(ids[n_train:n_train + n_test]) + "\n")
    if n_shift:
        (root / "shift-split.txt").write_text("\n".join(ids[n_train + n_test:]) + "\n")
    return root


def write_ocid(root: Path, scenes: tuple[int, int, int] = (4, 3, 3), seed: int = 0) -> Path:
    """Scenes of 3 coloured boxes; one expression per box ("the red box"); takes spread over 0-20;
    OCID's 16-bit instance labels beside each image (ids in drawing order)."""
    rng = np.random.default_rng(seed)
    n = 0
    for split, count in zip(("train", "val", "test"), scenes):
        records = {}
        for s in range(count):
            take = [0, 12, 18][s % 3] if split != "train" else int(rng.integers(0, 21))
            scene = f"SYN/table/top/seq{split}{s:02d}/rgb/result_{take:02d}.png"
            img = np.full((480, 640, 3), 128, np.uint8)
            label = np.zeros((480, 640), np.uint16)
            names = rng.permutation(list(COLOURS))[:3]
            for k, (name, (x, y, w, h)) in enumerate(zip(names, _rects(rng, 3)), 1):
                img[y:y + h, x:x + w] = COLOURS[name]
                label[y:y + h, x:x + w] = k
                records[str(n)] = {"scene_path": scene, "sentence": f"the {name} box", "take_id": take,
                                   "bbox": json.dumps([x, y, x + w, y + h])}
                n += 1
            path = root / "OCID-dataset" / scene
            path.parent.mkdir(parents=True, exist_ok=True)
            Image.fromarray(img).save(path)
            (path.parent.parent / "label").mkdir(parents=True, exist_ok=True)
            Image.fromarray(label).save(path.parent.parent / "label" / path.name)
        (root / f"{split}_expressions.json").write_text(json.dumps(records))
    return root
