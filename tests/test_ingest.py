import json
import subprocess
import sys

import pyarrow.parquet as pq
import pytest

from pipeline.ingest import StrictError, ingest
from pipeline.parts import Part
from synth import entry, make_clip, make_dataset, write_labels
from conftest import tree_bytes


def corrupt(data: bytes) -> bytes:
    b = bytearray(data)
    for k in range(len(b) // 3, len(b) // 3 + 2000, 7):
        b[k] ^= 0xFF
    return bytes(b)


@pytest.fixture
def bad_dataset(tmp_path):
    """One clip per reject reason, plus two good clips; returns (root, expected reason per id)."""
    root = tmp_path / "bad"
    vids = root / "20bn-something-something-v2"
    good = make_clip(vids / "1.webm", n_frames=10)
    make_clip(vids / "2.webm", n_frames=10, seed=1)
    expected = {}

    def add(clip_id, reason, **kw):
        expected[clip_id] = reason
        return {**entry(clip_id, 0), **kw}

    train = [entry("1", 0), entry("2", 1),
             add("3", "missing_file"),
             add("4", "empty_file"),
             add("5", "not_video"),
             add("6", "corrupt_stream"),
             add("7", "truncated"),
             add("8", "too_few_frames"),
             add("9", "empty_caption", label="   "),
             add("10", "empty_caption", label=None),
             add("11", "unknown_template", template="Juggling [something]"),
             add("12", "undecodable_caption", label="PLACEHOLDER_BAD_UTF8"),
             add("../13", "invalid_id"),
             "not an object"]
    validation = [add("1", "duplicate_id")]
    (vids / "4.webm").write_bytes(b"")
    (vids / "5.webm").write_text("this is not a video\n" * 20)
    (vids / "6.webm").write_bytes(corrupt(good.read_bytes()))
    (vids / "7.webm").write_bytes(good.read_bytes()[: good.stat().st_size // 2])
    make_clip(vids / "8.webm", n_frames=3)
    for i in ("9", "10", "11", "12"):
        (vids / f"{i}.webm").write_bytes(good.read_bytes())
    write_labels(root, {"train": train, "validation": validation, "test": [{"id": "99"}]})
    p = root / "something-something-v2-train.json"     # a label that is not valid UTF-8
    p.write_bytes(p.read_bytes().replace(b"PLACEHOLDER_BAD_UTF8", b"Opening a dr\xffawer"))
    expected["<row 13>"] = "malformed_record"
    return root, expected


def test_every_reject_reason_and_the_invariant(bad_dataset, tmp_path, capsys):
    root, expected = bad_dataset
    r = ingest(root, tmp_path / "m")
    clips = pq.read_table(tmp_path / "m" / "clips.parquet").to_pylist()
    rejects = pq.read_table(tmp_path / "m" / "rejects.parquet").to_pylist()
    assert [c["id"] for c in clips] == ["1", "2"]
    got = {(x["id"] or f"<row {x['row']}>"): x["reason"] for x in rejects if x["split"] == "train"}
    got.update({x["id"]: x["reason"] for x in rejects if x["split"] == "validation"})
    assert got == expected
    assert all(x["message"] and x["stage"] == "ingest" for x in rejects)
    assert r.listed == 15 == r.accepted + r.rejected == len(clips) + len(rejects)
    assert sorted(x["row"] for x in clips + rejects) == list(range(15))
    out = capsys.readouterr().out
    assert "listed 15 = accepted 2 + rejected 13" in out and "truncated: 1" in out


def test_accepted_clip_metadata(built):
    root, m, _ = built
    clips = pq.read_table(m / "clips.parquet").to_pylist()
    assert len(clips) == 13 and {c["split"] for c in clips} == {"train", "validation"}
    c = clips[0]
    assert (c["codec"], c["fps"], c["height"], c["width"]) == ("vp9", 12.0, 240, 320)
    assert c["n_frames"] == 12 and c["duration_s"] == pytest.approx(1.0)
    assert c["size_bytes"] == (root / c["path"]).stat().st_size and len(c["sha256"]) == 64
    assert {x["width"] for x in clips} == {320, 427}    # 427: an odd width, as in real Sth-Sth


def test_strict_exit_code_and_messages(bad_dataset, tmp_path):
    root, _ = bad_dataset
    with pytest.raises(StrictError, match="13 clip"):
        ingest(root, tmp_path / "m", strict=True)
    run = lambda *a: subprocess.run([sys.executable, "-m", "pipeline", "ingest", *a],  # noqa: E731
                                    capture_output=True, text=True)
    p = run("--root", str(root), "--manifests", str(tmp_path / "m2"), "--strict")
    assert p.returncode == 3 and "--strict: 13 clip(s) rejected" in p.stderr
    assert "listed 15 = accepted 2 + rejected 13" in p.stdout
    p = run("--root", str(root), "--manifests", str(tmp_path / "m3"))
    assert p.returncode == 0
    p = run("--root", str(tmp_path / "nowhere"), "--manifests", str(tmp_path / "m4"))
    assert p.returncode == 2 and "does not exist" in p.stderr and "Traceback" not in p.stderr
    p = run("--root", str(root), "--manifests", str(tmp_path / "m4"), "--part", "3/2")
    assert p.returncode == 2 and "--part 3/2" in p.stderr


def test_identical_bytes_across_workers_and_parts(bad_dataset, tmp_path):
    root, _ = bad_dataset
    ingest(root, tmp_path / "one", workers=1)
    ingest(root, tmp_path / "two", workers=2)
    for i in range(3):
        r = ingest(root, tmp_path / "parts", part=Part(i, 3))
        assert r.complete == (i == 2)
    ref = tree_bytes(tmp_path / "one")
    assert ref == tree_bytes(tmp_path / "two")
    parts = {k: v for k, v in tree_bytes(tmp_path / "parts").items() if not k.startswith(".parts")}
    assert parts == ref


def test_parts_on_nodes_that_mount_the_data_elsewhere_still_merge(bad_dataset, tmp_path):
    root, _ = bad_dataset
    elsewhere = tmp_path / "mnt" / "sthsth"
    elsewhere.parent.mkdir()
    elsewhere.symlink_to(root, target_is_directory=True)      # the same files under another path
    ingest(root, tmp_path / "one")
    assert not ingest(root, tmp_path / "parts", part=Part(0, 2)).complete
    assert ingest(elsewhere, tmp_path / "parts", part=Part(1, 2)).complete
    one, merged = tree_bytes(tmp_path / "one"), tree_bytes(tmp_path / "parts")
    assert merged["clips.parquet"] == one["clips.parquet"]
    # reject messages name the file as the node that probed it saw it
    got = pq.read_table(tmp_path / "parts" / "rejects.parquet").to_pylist()
    want = pq.read_table(tmp_path / "one" / "rejects.parquet").to_pylist()
    assert [{**r, "message": r["message"].replace(str(elsewhere), str(root))} for r in got] == want


def test_test_split_has_no_captions_but_can_be_listed(tmp_path):
    make_dataset(tmp_path / "d", n_train=2, n_val=1, n_test=2)
    r = ingest(tmp_path / "d", tmp_path / "m", splits=("test",))
    assert r.accepted == 2
    assert pq.read_table(tmp_path / "m" / "clips.parquet").column("label").to_pylist() == [None, None]
    with pytest.raises(ValueError, match="min_frames"):
        ingest(tmp_path / "d", tmp_path / "m", min_frames=0)


def test_parts_of_a_run_with_other_parameters_do_not_mix(bad_dataset, tmp_path):
    root, _ = bad_dataset
    m = tmp_path / "m"
    for i in range(2):
        ingest(root, m, min_frames=2, part=Part(i, 2))          # a complete earlier run
    r = ingest(root, m, min_frames=5, part=Part(0, 2))
    assert not r.complete, "part 1 of the min_frames=2 run must not complete the min_frames=5 run"
    assert ingest(root, m, min_frames=5, part=Part(1, 2)).complete
    reasons = pq.read_table(m / "rejects.parquet").column("reason").to_pylist()
    assert "too_few_frames" in reasons
