"""The MuJoCo OCID-Ref proxy (`pipeline.proxies.refer`, with `.tabletop` and `.expressions`): OCID-Ref's record
format and layout, boxes tight on the segmentation and at least 2x2 ViT patches at the evaluation's
224 px, at least 12 expressions an image, every sentence picking out one object and every attribute
it names of its referent shared by another visible object (checks written here independently of the
generator's), the sentence-type distribution in proxy.json, byte-identical reruns, and
sequence-disjoint splits with every clutter level in val/test."""
import json
import re
from collections import Counter

import cv2
import numpy as np
import pytest
from PIL import Image

from conftest import tree_bytes
from pipeline.proxies import expressions as E, refer as R, tabletop as T

SEQUENCES, SEED = 3, 3
FIELDS = {"seq_id", "scene_id", "take_id", "scene_path", "sequence_path", "sub_dataset", "instance_id",
          "scene_instance", "class", "class_instance", "new_class", "sentence", "tokens", "bbox", "sentence_type",
          "distractors"}
SIZE_OF_WORD = {word: size for size, words in E.SIZE_WORDS.items() for word in words}
NOUNS = {"object", "thing", "one"}
MIN_EXPRESSIONS = 12
MIN_BOX_640, MIN_BOX_224 = 96, 32   # 2 x 2 patches of 16 px at 224 px; the 640x480 image shrinks by 3


@pytest.fixture(scope="module")
def dataset(tmp_path_factory):
    out = tmp_path_factory.mktemp("ocid_ref")
    summary = R.generate(out, sequences=SEQUENCES, seed=SEED)
    records = {split: json.loads((out / f"{split}_expressions.json").read_text()) for split in R.SPLITS}
    return out, summary, records


def all_records(records):
    return [r for split in R.SPLITS for r in records[split].values()]


def test_records_have_every_ocid_ref_field_with_its_type(dataset):
    out, _, records = dataset
    ids = [key for split in R.SPLITS for key in records[split]]
    assert len(ids) == len(set(ids)) and all(key.isdigit() for key in ids)
    for r in all_records(records):
        assert set(r) == FIELDS
        assert type(r["take_id"]) is int and 0 <= r["take_id"] <= 20
        assert all(type(r[k]) is int for k in ("seq_id", "scene_id", "instance_id"))
        assert isinstance(r["bbox"], str)
        box = json.loads(r["bbox"])
        assert len(box) == 4 and all(type(v) is int for v in box)
        x1, y1, x2, y2 = box
        assert 0 <= x1 < x2 <= 640 and 0 <= y1 < y2 <= 480
        assert r["sentence"] == r["sentence"].lower() and r["tokens"] == r["sentence"].split()
        assert r["sentence_type"] in E.PHRASINGS
        assert r["scene_path"].startswith(r["sequence_path"] + "/rgb/") and r["scene_path"].endswith(".png")
        assert re.fullmatch(rf"{r['sub_dataset']}/table/top/seq\d\d", r["sequence_path"])
        assert r["class"] == r["new_class"].split()[-1] and r["class_instance"].startswith(r["class"] + "_")


def test_images_are_640x480_rgb_pngs_at_their_scene_path(dataset):
    out, summary, records = dataset
    paths = {r["scene_path"] for r in all_records(records)}
    for path in paths:
        with Image.open(out / "OCID-dataset" / path) as image:
            assert image.format == "PNG" and image.mode == "RGB" and image.size == (640, 480)
    assert len(list((out / "OCID-dataset").rglob("rgb/*.png"))) == summary["images"] == SEQUENCES * T.TAKES
    assert len(paths) == summary["images"]  # every take is referred to


def test_boxes_are_tight_on_the_segmentation_span_2x2_patches_and_show_the_named_colour(dataset):
    from eval.refer.data import box_to_224
    out, _, records = dataset
    names = list(T.COLOURS)
    palette = np.array([T.COLOURS[n] for n in names], dtype=float)
    for r in all_records(records):
        path = out / "OCID-dataset" / r["scene_path"]
        rgb = cv2.imread(str(path))[..., ::-1]
        label = cv2.imread(str(path).replace("/rgb/", "/label/"), cv2.IMREAD_UNCHANGED)
        mask = label == r["instance_id"]
        rows, cols = np.flatnonzero(mask.any(axis=1)), np.flatnonzero(mask.any(axis=0))
        box = [cols[0], rows[0], cols[-1] + 1, rows[-1] + 1]
        assert json.loads(r["bbox"]) == box
        assert box[2] - box[0] >= MIN_BOX_640 and box[3] - box[1] >= MIN_BOX_640, r
        assert min(box_to_224(tuple(int(v) for v in box))[2:]) >= MIN_BOX_224, r
        median = np.median(rgb[mask].astype(float), axis=0)
        assert names[np.linalg.norm(palette - median, axis=1).argmin()] == r["new_class"].split()[1]


def test_every_sentence_picks_out_exactly_one_visible_object(dataset):
    """Re-simulates one sequence, parses each sentence back with `PHRASINGS` and evaluates it on the
    scene's objects: the referent must be the only visible object that fits."""
    out, _, records = dataset
    seq = records["val"][next(iter(records["val"]))]["seq_id"]
    by_take = {}
    for r in records["val"].values():
        by_take.setdefault(r["take_id"], []).append(r)
    checked = set()
    for take in T.simulate_sequence(seq, seed=SEED, accept=E.describable):
        stored = cv2.imread(str(out / "OCID-dataset" / R.image_path(seq, take.take_id)))[..., ::-1]
        assert np.array_equal(stored, take.rgb)
        for r in by_take[take.take_id]:
            assert referents(take, r) == [r["instance_id"]], r["sentence"]
            checked.add(r["sentence_type"])
    assert {"colour_shape", "left_of", "on_top_of", "nearest"} <= checked


def test_every_image_has_at_least_12_expressions(dataset):
    _, summary, records = dataset
    per_image = Counter(r["scene_path"] for r in all_records(records))
    assert len(per_image) == SEQUENCES * T.TAKES and min(per_image.values()) >= MIN_EXPRESSIONS
    assert summary["expressions_per_image"]["min"] == min(per_image.values())


def test_every_named_attribute_of_the_referent_is_shared_by_another_visible_object(dataset):
    """Re-simulates the scenes for the objects' attributes, takes the visible objects from the stored
    label images, and parses each sentence for what it names of its referent (landmarks exempt)."""
    out, _, records = dataset
    by_image = {}
    for r in all_records(records):
        by_image.setdefault((r["seq_id"], r["take_id"]), []).append(r)
    for seq in range(SEQUENCES):
        for take in T.simulate_sequence(seq, seed=SEED, accept=E.describable):
            path = out / "OCID-dataset" / R.image_path(seq, take.take_id).replace("/rgb/", "/label/")
            ids, counts = np.unique(cv2.imread(str(path), cv2.IMREAD_UNCHANGED), return_counts=True)
            item = {o.instance_id: o.item for o in take.objects}
            seen = {int(i) for i, n in zip(ids, counts) if i and n >= T.MIN_PIXELS}
            for r in by_image[(seq, take.take_id)]:
                assert item[r["instance_id"]].name == r["new_class"]
                fields = parse(r["sentence"], r["sentence_type"])
                named = {k: v for k, v in (noun_phrase(fields["target"]) if "target" in fields else fields).items()
                         if k in ("colour", "size", "shape") and v is not None}
                sharing = set()
                for key, value in named.items():
                    others = {i for i in seen - {r["instance_id"]} if getattr(item[i], key) == value}
                    assert others, (r["sentence"], key)
                    sharing |= others
                assert r["distractors"] == sorted(sharing), r["sentence"]


def test_proxy_json_carries_the_sentence_type_distribution_of_the_records(dataset):
    out, summary, records = dataset
    assert json.loads((out / R.MARKER).read_text())["summary"] == summary
    counts = Counter(r["sentence_type"] for r in all_records(records))
    assert summary["sentence_types"] == {t: counts[t] for t in E.PHRASINGS}
    for split in R.SPLITS:
        counts = Counter(r["sentence_type"] for r in records[split].values())
        assert summary["splits"][split]["sentence_types"] == {t: counts[t] for t in E.PHRASINGS}
    assert sum(summary["sentence_types"].values()) == summary["expressions"]
    assert summary["box_short_side_patches_224"]["referents"]["min"] >= 2


def referents(take, record):
    """Instance ids of the objects the sentence could mean (empty when a landmark is ambiguous)."""
    fields = parse(record["sentence"], record["sentence_type"])
    visible = take.visible
    if "landmark" not in fields and "target" not in fields:
        return [o.instance_id for o in visible if fits(fields, o)]
    target = noun_phrase(fields["target"])
    if record["sentence_type"] in E.SUPERLATIVES:
        key, margin = {"nearest": (lambda o: o.camera_distance, E.NEAR_MARGIN),
                       "farthest": (lambda o: -o.camera_distance, E.NEAR_MARGIN),
                       "leftmost": (lambda o: o.image_x, E.LR_MARGIN),
                       "rightmost": (lambda o: -o.image_x, E.LR_MARGIN)}[record["sentence_type"]]
        ranked = sorted((o for o in visible if fits(target, o)), key=key)
        clear = len(ranked) >= 2 and key(ranked[1]) - key(ranked[0]) >= margin
        return [ranked[0].instance_id] if clear else []
    landmarks = [o for o in visible if fits(noun_phrase(fields["landmark"]), o)]
    if len(landmarks) != 1 or not landmarks[0].referable:
        return []
    landmark = landmarks[0]
    relation = relation_check(take, record["sentence_type"])
    fitting = [o for o in visible if o is not landmark and fits(target, o) and relation(o, landmark, False)]
    return [o.instance_id for o in fitting if relation(o, landmark, True)] if len(fitting) == 1 else []


def relation_check(take, sentence_type):
    def left(a, b, strict):
        return b.image_x - a.image_x >= E.LR_MARGIN if strict else a.image_x < b.image_x + E.LR_SLACK

    def touching(a, b, strict):
        return take.gap(a, b) < (T.TOUCH_STRICT if strict else E.TOUCH_LOOSE)

    def on(a, b, strict):
        return touching(a, b, strict) and a.height > b.height and (a.lifted or not strict)

    return {"left_of": left, "right_of": lambda a, b, s: left(b, a, s), "touching": touching, "on_top_of": on,
            "under": lambda a, b, s: on(b, a, s)}[sentence_type]


def parse(sentence, sentence_type):
    """The template fields of `sentence`, from the first phrasing of its type whose fields all parse."""
    for phrasing in E.PHRASINGS[sentence_type]:
        pattern = re.sub(r"\\\{(\w+)\\\}", r"(?P<\1>[a-z ]+?)", re.escape(phrasing))
        match = re.fullmatch(pattern, sentence)
        if match and all(noun_phrase(v) is not None if k in ("target", "landmark") else valid_word(k, v)
                         for k, v in match.groupdict().items()):
            fields = match.groupdict()
            if "size" in fields:
                fields["size"] = SIZE_OF_WORD[fields["size"]]
            return fields
    raise AssertionError(f"{sentence!r} fits no phrasing of {sentence_type}")


def valid_word(field, word):
    return word in {"colour": T.COLOURS, "size": SIZE_OF_WORD, "shape": T.SHAPES}[field]


def noun_phrase(phrase):
    """{'colour', 'size', 'shape'} named by e.g. 'small red box' or 'red object'; None if not one."""
    *adjectives, noun = phrase.split()
    if noun not in T.SHAPES and noun not in NOUNS:
        return None
    fields = {"shape": noun if noun in T.SHAPES else None}
    for word in adjectives:
        key = "colour" if word in T.COLOURS else "size" if word in SIZE_OF_WORD else None
        if key is None or key in fields:
            return None
        fields[key] = SIZE_OF_WORD.get(word, word)
    return fields


def fits(fields, obj):
    return all(fields.get(k) in (None, getattr(obj.item, k)) for k in ("colour", "size", "shape"))


def test_same_arguments_give_identical_bytes_and_a_complete_run_is_kept(dataset, tmp_path):
    out, summary, _ = dataset
    before = {p: p.stat().st_mtime_ns for p in out.rglob("*") if p.is_file()}
    assert R.generate(out, sequences=SEQUENCES, seed=SEED) == summary
    assert {p: p.stat().st_mtime_ns for p in out.rglob("*") if p.is_file()} == before
    assert max(before.values()) == before[out / R.MARKER]  # the marker is written last
    assert not [p for p in before if ".tmp-" in p.name]
    assert R.generate(tmp_path / "again", sequences=SEQUENCES, seed=SEED, workers=2) == summary   # any worker count
    assert tree_bytes(tmp_path / "again") == tree_bytes(out)


def test_splits_are_disjoint_by_sequence_and_val_test_hold_every_clutter_level(dataset):
    _, summary, records = dataset
    sequences = {split: {r["seq_id"] for r in records[split].values()} for split in R.SPLITS}
    assert set.union(*sequences.values()) == set(range(SEQUENCES))
    assert sum(len(s) for s in sequences.values()) == SEQUENCES
    for split in R.SPLITS:
        levels = {T.clutter_level(r["take_id"]) for r in records[split].values()}
        assert levels == set(T.CLUTTER_LEVELS)
        assert summary["splits"][split]["expressions"] == len(records[split])
        assert summary["splits"][split]["sequences"] == sorted(sequences[split])


def test_sequences_split_50_12_38():
    assert Counter(R._split_sequences(12, seed=0).values()) == {"train": 6, "val": 2, "test": 4}   # round half even
    assert Counter(R._split_sequences(48, seed=0).values()) == {"train": 24, "val": 6, "test": 18}
    assert Counter(R._split_sequences(3, seed=0).values()) == {"train": 1, "val": 1, "test": 1}
