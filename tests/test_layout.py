import json

import pytest

from pipeline import layout as L
from synth import make_dataset


def test_20bn_layout_is_read_in_listing_order(tmp_path):
    splits = make_dataset(tmp_path, n_train=3, n_val=2, n_test=1)
    lay = L.detect(tmp_path)
    assert lay.kind == "20bn" and lay.video_dir.name == "20bn-something-something-v2"
    recs = L.read_records(lay)
    assert [r.id for r in recs] == [e["id"] for e in splits["train"] + splits["validation"]]
    assert [r.row for r in recs] == list(range(5))
    assert {r.split for r in recs} == {"train", "validation"}
    r = recs[0]
    assert r.label == "Opening a drawer" and r.template == "Opening [something]" and r.placeholders == ["a drawer"]
    assert r.class_id == sorted(synth_templates()).index("Opening [something]")
    assert all(x.reason is None for x in recs)


def synth_templates():
    from synth import TEMPLATES
    return TEMPLATES


def test_reference_layout_and_labels_subfolder(tmp_path):
    splits = make_dataset(tmp_path / "ref", n_train=2, n_val=1, n_test=0, layout="reference")
    lay = L.detect(tmp_path / "ref")
    assert lay.kind == "reference" and lay.video_dir.name == "videos"
    assert [r.id for r in L.read_records(lay)] == [e["id"] for e in splits["train"] + splits["validation"]]
    # 20BN label files inside labels/ are found too
    make_dataset(tmp_path / "sub", n_train=2, n_val=1, n_test=0)
    (tmp_path / "sub" / "labels").mkdir()
    for p in (tmp_path / "sub").glob("something-something-v2-*.json"):
        p.rename(tmp_path / "sub" / "labels" / p.name)
    assert L.detect(tmp_path / "sub").kind == "20bn"


def test_reference_layout_without_labels_file_skips_template_check(tmp_path):
    make_dataset(tmp_path, n_train=2, n_val=1, n_test=0, layout="reference")
    (tmp_path / "labels" / "labels.json").unlink()
    recs = L.read_records(L.detect(tmp_path))
    assert all(r.reason is None and r.class_id is None for r in recs)


def test_templates_match_with_or_without_brackets():
    assert L.normalise_template("Putting [something] into [something]") == "Putting something into something"


def test_layout_errors_are_clear(tmp_path):
    with pytest.raises(L.LayoutError, match="does not exist"):
        L.detect(tmp_path / "missing")
    with pytest.raises(L.LayoutError, match="holds no known layout.*manifest.csv"):
        L.detect(tmp_path)
    (tmp_path / "labels.txt").write_text("x")
    with pytest.raises(L.LayoutError, match="labels.txt: a manifest must be one of .csv, .jsonl, .parquet"):
        L.detect(tmp_path / "labels.txt")
    (tmp_path / "labels.txt").unlink()
    make_dataset(tmp_path, n_train=1, n_val=0, n_test=0)
    (tmp_path / "something-something-v2-validation.json").unlink()
    with pytest.raises(L.LayoutError, match="no label file for split"):
        L.read_records(L.detect(tmp_path))
    (tmp_path / "something-something-v2-train.json").write_text("{not json")
    with pytest.raises(L.LayoutError, match="not valid JSON"):
        L.read_records(L.detect(tmp_path), ("train",))
    (tmp_path / "something-something-v2-train.json").write_text(json.dumps({"a": 1}))
    with pytest.raises(L.LayoutError, match="expected a JSON list"):
        L.read_records(L.detect(tmp_path), ("train",))
