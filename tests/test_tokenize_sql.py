import json
import subprocess
import sys

import pyarrow.parquet as pq
import pytest

from pipeline.parts import Part
from pipeline.sql import query, render
from pipeline.language_files import bundled_dir as bundled_tokenizer_dir
from pipeline.tokenize import load_tokenizer, tokenize


def test_captions_match_the_reference_tokenisation(built):
    _, m, _ = built
    caps = pq.read_table(m / "captions.parquet").to_pylist()
    clips = pq.read_table(m / "clips.parquet").to_pylist()
    assert [c["id"] for c in caps] == [c["id"] for c in clips]
    c = caps[0]
    assert c["label"] == "Opening a drawer"
    assert c["input_ids"] == [101, 3098, 1037, 13065, 102] + [0] * 15
    assert c["attention_mask"] == [1] * 5 + [0] * 15 and c["n_tokens"] == 5 and not c["truncated"]
    # a Sth-Sth caption with the ids the reference package's tokenizer gives it (padded to 20)
    tok = load_tokenizer()
    ids = tok("Putting a white remote into a cardboard box", padding="max_length", max_length=20)["input_ids"]
    assert ids == [101, 5128, 1037, 2317, 6556, 2046, 1037, 19747, 3482, 102] + [0] * 10


def test_truncation_and_local_tokenizer_folder(built, tmp_path):
    _, m, _ = built
    mm = tmp_path / "m"
    mm.mkdir()
    (mm / "clips.parquet").write_bytes((m / "clips.parquet").read_bytes())
    t = tokenize(mm, tokenizer=str(bundled_tokenizer_dir()), max_length=4).to_pylist()
    assert all(len(r["input_ids"]) == 4 and r["input_ids"][-1] == 102 for r in t)
    assert any(r["truncated"] for r in t)
    for i in range(3):                                      # --part pieces merge to the same bytes
        tokenize(mm, tokenizer="bundled", max_length=4, part=Part(i, 3))
    parted = (mm / "captions.parquet").read_bytes()
    tokenize(mm, tokenizer="bundled", max_length=4)
    assert (mm / "captions.parquet").read_bytes() == parted
    with pytest.raises(ValueError, match="nothing is downloaded"):
        load_tokenizer("no-such-org/no-such-model")


def test_sql_views_and_formats(built):
    _, m, _ = built
    cols, rows = query(m, "SELECT template, count(*) AS n FROM clips GROUP BY template ORDER BY template")
    assert cols == ["template", "n"] and sum(r[1] for r in rows) == 13
    (n,), = query(m, "SELECT count(*) FROM frames")[1]
    assert n == query(m, "SELECT sum(n_frames) FROM clips")[1][0][0]
    rows = query(m, "SELECT epoch, count(*) FROM epochs GROUP BY epoch ORDER BY epoch")[1]
    assert rows == [(0, 100), (1, 100), (2, 100)]
    rows = query(m, "SELECT count(*) FROM rejects")[1]
    assert rows == [(0,)]
    q = ("SELECT c.id, c.input_ids[1] FROM captions c JOIN clips USING (id) LIMIT 1")
    assert query(m, q)[1][0][1] == 101
    cols, rows = query(m, "SELECT id, frames FROM epochs WHERE epoch = 2 AND kind = 'quintet' ORDER BY id")
    assert len(rows) == 10 and all(len(f) == 5 for _, f in rows)
    assert render(["a", "b"], [(1, None)], "csv") == "a,b\n1,"
    assert json.loads(render(["a"], [(1,)], "json")) == [{"a": 1}]
    assert render(["a"], [(1,), (22,)]).splitlines() == ["a", "--", "1", "22", "(2 rows)"]
    with pytest.raises(ValueError, match="available views: captions, clips, epochs, frames"):
        query(m, "SELECT * FROM nope")


def test_sql_cli(built):
    _, m, _ = built
    p = subprocess.run([sys.executable, "-m", "pipeline", "sql", "--manifests", str(m), "--format", "json",
                        "SELECT split, count(*) AS n FROM clips GROUP BY split ORDER BY split"],
                       capture_output=True, text=True)
    assert p.returncode == 0, p.stderr
    assert json.loads(p.stdout) == [{"split": "train", "n": 10}, {"split": "validation", "n": 3}]
