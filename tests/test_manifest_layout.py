"""One's own clips through a generic manifest (pipeline/manifest_layout.py): videos of every container the
issue names and a folder of numbered frames, good rows and one bad row per reason, then every later stage
(decode, index, tokenize, embed, a few V-Cond steps, SQL) on what was kept."""
import csv
import json
import subprocess
import sys
from pathlib import Path

import av
import cv2
import lightning as L
import numpy as np
import pyarrow.parquet as pq
import pytest
import torch

from pipeline.decode import DecodeConfig, decode
from pipeline.embed import embed
from pipeline.index import build_index
from pipeline.ingest import ingest
from pipeline.sql import query
from pipeline.to_manifest import to_manifest
from pipeline.tokenize import tokenize
from synth import make_clip

CONTAINERS = {"mp4": "libx264", "mkv": "libvpx-vp9", "mov": "mpeg4", "avi": "mpeg4"}


def write_video(path: Path, n_frames: int = 12, fps: int = 12, seed: int = 0, size=(160, 120)) -> Path:
    """A moving gradient in the container `path`'s suffix names."""
    path.parent.mkdir(parents=True, exist_ok=True)
    codec = CONTAINERS[path.suffix[1:]]
    w, h = size
    yy, xx = np.mgrid[0:h, 0:w]
    with av.open(str(path), "w") as c:
        s = c.add_stream(codec, rate=fps)
        s.width, s.height, s.pix_fmt = w, h, "yuv420p"
        for i in range(n_frames):
            img = np.stack([(xx + 5 * i + seed) % 256, (yy + 3 * i) % 256, (xx + yy + 7 * i) % 256], -1).astype(np.uint8)
            for p in s.encode(av.VideoFrame.from_ndarray(img, format="rgb24")):
                c.mux(p)
        for p in s.encode():
            c.mux(p)
    return path


def write_frames(folder: Path, n: int, start: int = 0, skip: int | None = None, pattern="{:06d}.png") -> Path:
    folder.mkdir(parents=True, exist_ok=True)
    for i in range(start, start + n):
        if i != skip:
            img = np.full((96, 128, 3), (20 * i) % 256, np.uint8)
            img[:, : 8 * (i + 1)] = 255
            cv2.imwrite(str(folder / pattern.format(i)), img)
    return folder


GOOD = {  # id -> (path, extra columns, frames expected)
    "drawer-mp4": ("clips/a.mp4", {}, 12),
    "door-mkv": ("clips/b.mkv", {}, 12),
    "block-mov": ("clips/c.mov", {}, 12),
    "cup-avi": ("clips/d.avi", {}, 12),
    "episode-0": ("episodes/ep0", {"fps": "10"}, 10),
    "long-seconds": ("clips/long.mp4", {"start": "1", "end": "2.5"}, 18),      # 12 fps: frames 12..29
    "long-frames": ("clips/long.mp4", {"start_frame": "30", "end_frame": "40"}, 10),
    "episode-1": ("episodes/ep1", {"n_frames": "6"}, 6),                      # R3M's len: the first 6 of 8
}
BAD = {  # id -> (path, extra columns, reason)
    "gone": ("clips/missing.mp4", {}, "missing_file"),
    "empty": ("clips/empty.mp4", {}, "empty_file"),
    "text": ("clips/text.mkv", {}, "not_video"),
    "short": ("clips/short.mp4", {}, "too_few_frames"),
    "no-caption": ("clips/a.mp4", {"caption": " "}, "empty_caption"),
    "essay": ("clips/a.mp4", {"caption": "word " * 150}, "caption_too_long"),
    "drawer-mp4": ("clips/b.mkv", {}, "duplicate_id"),
    "backwards": ("clips/long.mp4", {"start": "3", "end": "1"}, "bad_cut"),
    "past-the-end": ("clips/long.mp4", {"start": "60", "end": "61"}, "bad_cut"),
    "outside": ("../elsewhere/e.mp4", {}, "outside_root"),
    "dev-split": ("clips/a.mp4", {"split": "dev"}, "invalid_split"),
    "gap": ("episodes/gap", {}, "missing_file"),
    "bad/id": ("clips/a.mp4", {}, "invalid_id"),
    "seconds-no-fps": ("episodes/ep0", {"start": "0", "end": "0.5"}, "bad_cut"),
    "more-than-held": ("episodes/ep1", {"n_frames": "9"}, "truncated"),
}


@pytest.fixture(scope="module")
def own(tmp_path_factory):
    """A folder of one's own clips and a manifest.csv listing good and bad rows: (folder, manifest)."""
    root = tmp_path_factory.mktemp("own") / "data"
    for k, (ext, _) in enumerate(CONTAINERS.items()):
        write_video(root / "clips" / f"{'abcd'[k]}.{ext}", seed=40 * k)
    write_video(root / "clips" / "long.mp4", n_frames=60)
    write_video(root / "clips" / "short.mp4", n_frames=3)
    write_video(root.parent / "elsewhere" / "e.mp4")
    (root / "clips" / "empty.mp4").write_bytes(b"")
    (root / "clips" / "text.mkv").write_text("not a video\n" * 50)
    write_frames(root / "episodes" / "ep0", 10)
    write_frames(root / "episodes" / "ep1", 8, start=1, pattern="frame_{}.jpg")
    write_frames(root / "episodes" / "gap", 8, skip=4)
    columns = ["path", "caption", "id", "split", "start", "end", "start_frame", "end_frame", "fps", "n_frames", "notes"]
    rows = [{"path": p, "caption": f"move the {i.split('-')[0]}", "id": i, "split": "train" if k % 3 else "validation",
             **extra} for k, (i, (p, extra, _)) in enumerate(GOOD.items())]
    rows += [{"path": p, "caption": "push the block", "id": i, **extra} for i, (p, extra, _) in BAD.items()]
    rows += [{"path": "clips/a.mp4", "caption": "the test split needs no caption", "id": "held-out", "split": "test"}]
    with open(root / "manifest.csv", "w", newline="") as f:
        w = csv.DictWriter(f, columns)
        w.writeheader()
        w.writerows(rows)
    return root, root / "manifest.csv"


def run_ingest(*args):
    return subprocess.run([sys.executable, "-m", "pipeline", "ingest", *map(str, args)], capture_output=True, text=True)


def test_ingest_keeps_the_good_rows_and_names_every_bad_one(own, tmp_path):
    root, manifest = own
    p = run_ingest("--root", root, "--manifests", tmp_path / "m", "--confine")    # the folder: its manifest.csv
    assert p.returncode == 0, p.stderr
    n_bad = len(BAD)
    assert f"listed {len(GOOD) + n_bad} = accepted {len(GOOD)} + rejected {n_bad}" in p.stdout
    assert "not read: column(s) notes" in p.stdout and "not ingested: 1 row(s) of split test" in p.stdout
    clips = pq.read_table(tmp_path / "m" / "clips.parquet").to_pylist()
    assert {c["id"]: c["n_frames"] for c in clips} == {i: n for i, (_, _, n) in GOOD.items()}
    by_id = {c["id"]: c for c in clips}
    assert by_id["long-seconds"]["first_frame"] == 12 and by_id["long-frames"]["first_frame"] == 30
    assert by_id["episode-0"]["fps"] == 10 and by_id["episode-1"]["fps"] is None
    assert by_id["drawer-mp4"]["path"] == "clips/a.mp4" and by_id["episode-0"]["codec"] == "png"
    rejects = pq.read_table(tmp_path / "m" / "rejects.parquet").to_pylist()
    got = {(r["id"], r["reason"]) for r in rejects}
    assert got == {(i, reason) for i, (_, _, reason) in BAD.items()}
    assert all(r["message"] for r in rejects)
    messages = {r["id"]: r["message"] for r in rejects}
    assert messages["backwards"].startswith("line ") and "start 3 >= end 1" in messages["backwards"]
    assert messages["gone"].startswith("line ") and "not found" in messages["gone"]     # a probe's reject too
    paths = {r["id"]: r["path"] for r in rejects}                        # a reject keeps the path as listed
    assert paths["outside"] == "../elsewhere/e.mp4" and paths["bad/id"] == paths["dev-split"] == "clips/a.mp4"
    assert paths["backwards"] == "clips/long.mp4"
    for i, (_, _, reason) in BAD.items():                                 # the summary names every bad row
        assert any(l.startswith(f"  rejected {i} (") and f": {reason}: " in l for l in p.stdout.splitlines()), i
    p = run_ingest("--root", manifest, "--manifests", tmp_path / "m2", "--strict")   # the file; not confined
    assert p.returncode == 3 and "--strict" in p.stderr
    assert "outside" not in {r["id"] for r in pq.read_table(tmp_path / "m2" / "rejects.parquet").to_pylist()}


def test_r3m_and_liv_manifests_read_unchanged(tmp_path):
    write_frames(tmp_path / "ep0", 8)
    write_frames(tmp_path / "ep1", 7)
    (tmp_path / "r3m.csv").write_text("path,len,txt\nep0,8,open the drawer\nep1,7,close the drawer\n")
    (tmp_path / "liv.jsonl").write_text('{"directory": "ep0", "num_frames": 8, "text": "open the drawer"}\n'
                                        '{"directory": "ep1", "num_frames": 7, "text": "close the drawer"}\n')
    ids = []
    for name in ("r3m.csv", "liv.jsonl"):
        r = ingest(tmp_path / name, tmp_path / name.split(".")[0], val_fraction=0.5)
        assert (r.listed, r.accepted) == (2, 2)
        clips = pq.read_table(tmp_path / name.split(".")[0] / "clips.parquet").to_pylist()
        assert [c["label"] for c in clips] == ["open the drawer", "close the drawer"]
        ids.append([(c["id"], c["split"]) for c in clips])
    assert ids[0] == ids[1]                        # ids and splits from path and hash, not from the format
    pq_path = tmp_path / "r3m.parquet"
    import pyarrow as pa
    pq.write_table(pa.table({"path": ["ep0"], "len": [8], "txt": ["open the drawer"]}), pq_path)
    assert ingest(pq_path, tmp_path / "pq").accepted == 1


@pytest.mark.parametrize("name, text, message", [
    ("m.csv", "video,caption\na.mp4,x\n", "m.csv: no path column (any of path, directory); columns: video, caption"),
    ("m.csv", "path,notes\n", "m.csv: no caption column (any of caption, txt, text); columns: path, notes"),
    ("m.csv", "path,caption,txt\n", "columns caption and txt both name the caption"),
    ("m.csv", "path,caption\na.mp4,x,extra\n", "m.csv:2: 3 fields, the header has 2"),
    ("m.jsonl", '{"path": "a.mp4", "caption": "x"}\n{"path": \n', "m.jsonl:2: not valid JSON"),
    ("m.jsonl", '["a.mp4", "x"]\n', "m.jsonl:1: expected a JSON object per line"),
    ("m.parquet", "not parquet", "m.parquet: not a readable Parquet file"),
])
def test_a_malformed_manifest_is_exit_2_naming_file_and_line(tmp_path, name, text, message):
    (tmp_path / name).write_text(text)
    p = run_ingest("--root", tmp_path / name, "--manifests", tmp_path / "m")
    assert p.returncode == 2 and message in p.stderr, p.stderr
    assert len(p.stderr.strip().splitlines()) == 1 and "Traceback" not in p.stderr


def test_sth_sth_as_a_manifest_gives_the_same_clips(built, tmp_path):
    root, m, _ = built
    assert to_manifest(root, tmp_path / "sample.csv") == 13
    ingest(tmp_path / "sample.csv", tmp_path / "m")
    keys = ("id", "split", "label", "n_frames", "fps", "width", "height", "sha256")
    direct = [{k: c[k] for k in keys} for c in pq.read_table(m / "clips.parquet").to_pylist()]
    generic = [{k: c[k] for k in keys} for c in pq.read_table(tmp_path / "m" / "clips.parquet").to_pylist()]
    assert generic == direct


def test_every_later_stage_runs_on_own_clips(own, tmp_path):
    """decode, index, tokenize, embed, a few V-Cond steps and SQL, on the good rows (an .mp4 and a frame folder among them)."""
    root, manifest = own
    m, s = tmp_path / "m", tmp_path / "shards"
    ingest(manifest, m, confine=True)
    r = decode(manifest, m, s, DecodeConfig(resolution=64, clips_per_shard=3))
    assert (r.clips, r.rejected, r.frames) == (len(GOOD), 0, sum(n for _, _, n in GOOD.values()))
    meta = [json.loads(line) for line in subprocess.run(["tar", "-xOf", str(s / "frames-000002.tar"), "--wildcards", "*.json"],
                                                        capture_output=True, text=True, check=True).stdout.splitlines()]
    assert {x["id"]: x["source"].get("first_frame") for x in meta}.get("long-frames") == 30
    build_index(m, epochs=2, seed=0, val_clips=2)
    tokenize(m)
    embed(m)
    from train.datamodule import PretrainData
    from train.module import PretrainModule
    module = PretrainModule(model="v-cond", size="tiny", resolution=64, warmup_epochs=1)
    trainer = L.Trainer(max_epochs=1, limit_train_batches=2, limit_val_batches=1, accelerator="cpu", logger=False,
                        enable_checkpointing=False, enable_progress_bar=False, reload_dataloaders_every_n_epochs=1,
                        use_distributed_sampler=False, deterministic=True)
    trainer.fit(module, PretrainData(str(m), str(s), batch_size=2))
    assert torch.isfinite(trainer.logged_metrics["train/loss_epoch"])
    cols, rows = query(m, "SELECT codec, count(*) AS n, sum(n_frames) AS frames FROM clips GROUP BY codec ORDER BY codec")
    assert cols == ["codec", "n", "frames"] and dict((c, n) for c, n, _ in rows)["png"] == 1
    _, rows = query(m, "SELECT reason, count(*) FROM rejects GROUP BY reason ORDER BY reason")
    assert ("bad_cut", 3) in rows and ("duplicate_id", 1) in rows


def test_first_frames_decoded_are_the_cut(own, tmp_path):
    """A cut clip's first shard frame is its source's frame `first_frame`, not frame 0."""
    root, manifest = own
    m, s = tmp_path / "m", tmp_path / "s"
    ingest(manifest, m, confine=True)
    decode(manifest, m, s, DecodeConfig(resolution=64, clips_per_shard=64))
    from pipeline.frames import transform
    from pipeline.source import source_frames
    want = [transform(f, 64, 85) for i, (_, f) in enumerate(source_frames(root / "clips" / "long.mp4")) if i == 30][0]
    got = subprocess.run(["tar", "-xOf", str(s / "frames-000000.tar"), "long-frames.000000.jpg"],
                         capture_output=True, check=True).stdout
    assert got == want
