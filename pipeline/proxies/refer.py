"""A MuJoCo-rendered stand-in for OCID-Ref (referring expressions over the OCID tabletop sequences), on
disk in OCID-Ref's exact layout, so the referring-expression grounding evaluation runs end to end
without the real data. This module lays the dataset out: which sequence goes to which split, the
records and the files; the scenes come from `pipeline.proxies.tabletop`, their sentences from
`pipeline.proxies.expressions`.

Files (``out/``), all written atomically, ``proxy.json`` last (its presence marks a complete run; a
run with other parameters first removes ``OCID-dataset/<sub_dataset>``):

* ``{train,val,test}_expressions.json``: OCID-Ref's records keyed by string sentence id; ``bbox`` is a
  string holding ``[x1, y1, x2, y2]``, the tight box of the referent's segmentation (x2 = max x + 1).
* ``OCID-dataset/<sub_dataset>/table/top/seqNN/rgb/result_<stamp>.png``: the RGB images, and, as in
  OCID, ``.../label/result_<stamp>.png``: 16-bit instance labels (0 = table, k = ``instance_id`` k).

Record fields beyond what the consumer reads (it uses ``scene_path``, ``sentence``, ``bbox`` and
``take_id``): ``class`` is the shape noun, ``new_class`` the full name ("large red box"),
``class_instance`` "<shape>_<k>" for the k-th object of that shape in the image, ``scene_instance``
"<scene_id>_<instance_id>", ``instance_id`` the 1-based order of addition in the sequence (the id in
the label image), ``scene_id`` the global image index, ``distractors`` the instance ids of the other
visible objects sharing an attribute the sentence names of its referent.

The summary in ``proxy.json`` says what the evaluation can read out of it: sentence types (overall
and per split), expressions and visible objects per image, and the visible objects' and the
referents' boxes in ViT patches at the consumer's 224 px (its pad-and-shrink, shorter side). Sequences are split whole into train/val/test; every sequence spans all 21 takes, so
val and test hold every clutter level. Everything derives from ``np.random.default_rng([seed, seq,
stream])``, so the same arguments give byte-identical files on one machine (software GL and MuJoCo
are deterministic there; other machines may differ in the last bits).
"""
from __future__ import annotations

import json
import shutil
from collections import Counter
from datetime import datetime, timedelta
from pathlib import Path

import numpy as np

from .expressions import PHRASINGS, describable, describe
from .files import MARKER, finished_summary, png
from .tabletop import CLUTTER_LEVELS, TAKES, SeenObject, clutter_level, simulate_sequence
from ..io import json_text, write_bytes
from ..parts import parallel_map

GENERATOR_VERSION = 3
SUB_DATASET = "SYN10"
SPLITS = ("train", "val", "test")
VAL_FRACTION, TEST_FRACTION = 0.125, 0.375  # of the sequences (a large test split: tight intervals)
EVAL_RESOLUTION, EVAL_PAD, PATCH = 224, 32, 16  # the consumer: pad to a square of the long side + 32, shrink to 224


def generate(out: Path, *, sequences: int = 12, seed: int = 0, width: int = 640, height: int = 480,
             workers: int = 1) -> dict:
    """Writes the dataset under `out` and returns its summary; a complete run with the same
    parameters is left as it is. OCID-Ref's consumer expects the default 640x480. Sequences are
    rendered by `workers` processes, each from its own seed: any count gives the same bytes."""
    if sequences < 3:
        raise ValueError("need at least 3 sequences: one each for train, val and test")
    out = Path(out)
    parameters = {"generator_version": GENERATOR_VERSION, "sequences": sequences, "seed": seed,
                  "width": width, "height": height}
    marker = out / MARKER
    previous = finished_summary(marker, parameters)
    if previous is not None:
        return previous
    shutil.rmtree(out / "OCID-dataset" / SUB_DATASET, ignore_errors=True)

    split_of = _split_sequences(sequences, seed)
    records: dict[str, dict[str, dict]] = {split: {} for split in SPLITS}
    next_sentence_id = 0
    images: list[dict] = []
    jobs = [(out, seq, seed, width, height) for seq in range(sequences)]
    for seq, (seq_records, seq_images) in enumerate(parallel_map(_render_sequence, jobs, workers, chunksize=1)):
        for record in seq_records:
            records[split_of[seq]][str(next_sentence_id)] = record
            next_sentence_id += 1
        images += seq_images

    summary = _summary(records, split_of, sequences, images, (width, height))
    for split in ("val", "test"):
        missing = [level for level in CLUTTER_LEVELS if summary["splits"][split][level] == 0]
        if missing:
            raise RuntimeError(f"{split} has no expressions at clutter level(s) {missing}")
    for split in SPLITS:
        write_bytes(out / f"{split}_expressions.json", _json(records[split]))
    write_bytes(marker, _json({"parameters": parameters, "summary": summary}))
    return summary


def _render_sequence(job: tuple[Path, int, int, int, int]) -> tuple[list[dict], list[dict]]:
    """Render sequence `seq`, write its images; its records in order and, per image, the counts and
    visible boxes the summary reports. Runs in a worker process."""
    out, seq, seed, width, height = job
    wording, templates_used, records, images = np.random.default_rng([seed, seq, 1]), Counter(), [], []
    for take in simulate_sequence(seq, seed=seed, width=width, height=height, accept=describable):
        scene_path = image_path(seq, take.take_id)
        write_bytes(out / "OCID-dataset" / scene_path, png(take.rgb[..., ::-1]))
        write_bytes(out / "OCID-dataset" / scene_path.replace("/rgb/", "/label/"), png(take.label))
        expressions = describe(take, wording, templates_used)
        for sentence_type, sentence, target, distractors in expressions:
            records.append(_record(seq, take.take_id, target, sentence, sentence_type, take.objects, distractors))
        images.append({"expressions": len(expressions), "boxes": [o.bbox for o in take.visible]})
    return records, images


def image_path(seq: int, take_id: int) -> str:
    """OCID-style path relative to ``OCID-dataset/``; the stamp orders the takes of a sequence."""
    stamp = datetime(2026, 1, 1) + timedelta(minutes=seq, seconds=2 * take_id)
    return f"{sequence_path(seq)}/rgb/result_{stamp:%Y-%m-%d-%H-%M-%S}.png"


def sequence_path(seq: int) -> str:
    return f"{SUB_DATASET}/table/top/seq{seq:02d}"


def _split_sequences(sequences: int, seed: int) -> dict[int, str]:
    n_val, n_test = max(1, round(VAL_FRACTION * sequences)), max(1, round(TEST_FRACTION * sequences))
    n_test = min(n_test, sequences - n_val - 1)
    order = np.random.default_rng([seed]).permutation(sequences)
    split_of = {int(s): "test" for s in order[:n_test]}
    split_of.update({int(s): "val" for s in order[n_test:n_test + n_val]})
    split_of.update({int(s): "train" for s in order[n_test + n_val:]})
    return split_of


def _record(seq: int, take_id: int, target: SeenObject, sentence: str, sentence_type: str,
            objects: list[SeenObject], distractors: list[int]) -> dict:
    scene_id = seq * TAKES + take_id
    same_shape = [o.instance_id for o in objects if o.item.shape == target.item.shape]
    return {
        "seq_id": seq, "scene_id": scene_id, "take_id": take_id, "scene_path": image_path(seq, take_id),
        "sequence_path": sequence_path(seq), "sub_dataset": SUB_DATASET, "instance_id": target.instance_id,
        "scene_instance": f"{scene_id}_{target.instance_id}", "class": target.item.shape,
        "class_instance": f"{target.item.shape}_{same_shape.index(target.instance_id) + 1}",
        "new_class": target.item.name, "sentence": sentence, "tokens": sentence.split(),
        "bbox": json.dumps(list(target.bbox)), "sentence_type": sentence_type, "distractors": distractors,
    }


def _summary(records: dict[str, dict[str, dict]], split_of: dict[int, str], sequences: int, images: list[dict],
             size: tuple[int, int]) -> dict:
    splits = {}
    for split in SPLITS:
        levels = Counter(clutter_level(r["take_id"]) for r in records[split].values())
        splits[split] = {"sequences": sorted(s for s, sp in split_of.items() if sp == split),
                         "expressions": len(records[split]), **{level: levels[level] for level in CLUTTER_LEVELS},
                         "sentence_types": _type_counts(records[split].values())}
    every = [r for split in SPLITS for r in records[split].values()]
    referents = {(r["scene_id"], r["instance_id"]): json.loads(r["bbox"]) for r in every}
    return {"images": sequences * TAKES, "expressions": len(every), "splits": splits,
            "sentence_types": _type_counts(every),
            "expressions_per_image": _spread([image["expressions"] for image in images]),
            "visible_objects_per_image": _spread([len(image["boxes"]) for image in images]),
            "box_short_side_patches_224": {
                "visible": _spread([_patches(box, size) for image in images for box in image["boxes"]]),
                "referents": _spread([_patches(box, size) for box in referents.values()])}}


def _type_counts(records) -> dict[str, int]:
    counts = Counter(r["sentence_type"] for r in records)
    return {sentence_type: counts[sentence_type] for sentence_type in PHRASINGS}


def _spread(values: list[float]) -> dict[str, float]:
    return {"min": min(values), "median": float(np.median(values)), "max": max(values)}


def _patches(box, size: tuple[int, int]) -> float:
    """The shorter side of image box `box` in ViT patches after the consumer's pad-and-shrink to 224 px."""
    side = max(size) + EVAL_PAD
    scale = side // EVAL_RESOLUTION
    pad = [(side - n) // 2 for n in size]
    x1, y1, x2, y2 = ((v + pad[i % 2]) // scale for i, v in enumerate(box))
    return min(x2 - x1, y2 - y1) / PATCH


def _json(value) -> bytes:
    return json_text(value).encode()
