"""The data path at Something-Something size: `pipeline index` and the training dataset with cached
language features on manifests of 168,913 training clips of ~45 frames.

    python benchmarks/scale.py                        # synthesise from the built sample (manifests/, shards/)
    python benchmarks/scale.py --manifests DIR --shards DIR   # measure manifests built elsewhere

The synthetic manifests replicate the sample's clips under new ids: each clip's frames point at the
sample's shard bytes (frame k at the source clip's frame k mod n, so every clip has --frames frames),
every caption is distinct (as real captions mostly are), and the cached features are DistilBERT-sized
(--dim 768, fp16, 20 tokens: ~5 GB) in a sparse safetensors file, so they take no disk. Each
measurement runs in a fresh process; peak RSS is the kernel's high-water mark (VmHWM) of every process.

Targets (issue 16): index one epoch <= 60 s and <= 1 GB; the dataset through a 2-worker DataLoader
<= 1 GB in any process. Prints one JSON object.
"""
from __future__ import annotations

import argparse
import json
import os
import struct
import subprocess
import sys
import tempfile
import time
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(REPO))

import numpy as np  # noqa: E402
import pyarrow as pa  # noqa: E402

from pipeline.io import read_parquet, write_parquet  # noqa: E402
from pipeline.manifest import CLIPS, FRAMES, captions_path, clips_path, frames_path  # noqa: E402

TARGET_S, TARGET_GB = 60.0, 1.0


def synthesize(src: Path, out: Path, n_train: int, n_val: int, n_frames: int, dim: int) -> None:
    """Manifests of n_train + n_val clips made from the sample's rows in `src` (see the module docstring)."""
    clips = read_parquet(clips_path(src))
    frames = read_parquet(frames_path(src))
    caps = read_parquet(captions_path(src))
    n = n_train + n_val
    src_of = np.arange(n) % clips.num_rows                       # new clip i copies source clip src_of[i]
    ids = pa.array([f"{900000 + i}" for i in range(n)], pa.string())
    new_clips = clips.take(pa.array(src_of)).set_column(clips.schema.get_field_index("id"), "id", ids)
    split = pa.array(["train"] * n_train + ["validation"] * n_val, pa.string())
    new_clips = new_clips.set_column(new_clips.schema.get_field_index("split"), "split", split)
    new_clips = new_clips.set_column(0, "row", pa.array(np.arange(n), pa.int64()))
    new_clips = new_clips.set_column(new_clips.schema.get_field_index("n_frames"), "n_frames",
                                     pa.array(np.full(n, n_frames), pa.int32()))
    write_parquet(clips_path(out), new_clips.cast(CLIPS))
    # frames: the source rows of clip c start at first[c]; frame k of a new clip is source frame k mod count
    fid = frames.column("id").to_numpy(zero_copy_only=False)
    order = {c: i for i, c in enumerate(clips.column("id").to_pylist())}
    starts = np.flatnonzero(np.r_[True, fid[1:] != fid[:-1]])
    counts = np.diff(np.r_[starts, len(fid)])
    first = np.zeros(clips.num_rows, np.int64)
    count = np.ones(clips.num_rows, np.int64)
    for a, c in zip(starts, counts):
        first[order[fid[a]]], count[order[fid[a]]] = a, c
    k = np.tile(np.arange(n_frames), n)
    clip = np.repeat(np.arange(n), n_frames)
    rows = first[src_of[clip]] + k % count[src_of[clip]]
    t = frames.take(pa.array(rows))
    t = t.set_column(0, "id", ids.take(pa.array(clip))).set_column(1, "frame", pa.array(k, pa.int32()))
    write_parquet(frames_path(out), t.cast(FRAMES))
    # captions: the source's token rows, every label distinct
    c = caps.take(pa.array(src_of))
    labels = pa.array([f"{lab} #{i}" for i, lab in enumerate(c.column("label").to_pylist())], pa.string())
    c = c.set_column(c.schema.get_field_index("id"), "id", ids).set_column(c.schema.get_field_index("label"),
                                                                            "label", labels)
    c = c.set_column(c.schema.get_field_index("split"), "split", split).set_column(0, "row", new_clips.column("row"))
    write_parquet(captions_path(out), c)
    length = len(c.column("input_ids")[0])
    sparse_features(out / "language", n, length, dim)
    write_parquet(out / "language" / "index.parquet",
                  pa.table({"id": ids, "row": pa.array(np.arange(n), pa.int32())}))


def sparse_features(folder: Path, rows: int, length: int, dim: int) -> None:
    """A valid features.safetensors of fp16 [rows, length, dim] whose data is a hole (reads as zeros)."""
    folder.mkdir(parents=True, exist_ok=True)
    size = rows * length * dim * 2
    meta = {"language": "minilm", "dim": str(dim), "captions": str(rows)}
    header = {"__metadata__": {"embed": json.dumps(meta, sort_keys=True)},
              "features": {"dtype": "F16", "shape": [rows, length, dim], "data_offsets": [0, size]}}
    raw = json.dumps(header).encode()
    raw += b" " * (-len(raw) % 8)
    with open(folder / "features.safetensors", "wb") as f:
        f.write(struct.pack("<Q", len(raw)) + raw)
        f.truncate(8 + len(raw) + size)


def hwm_gb(pid: int | str = "self") -> float:
    for line in Path(f"/proc/{pid}/status").read_text().splitlines():
        if line.startswith("VmHWM:"):
            return int(line.split()[1]) / 2**20
    return float("nan")


def measure_index(manifests: Path) -> dict:
    code = ("import sys, time, json; sys.path.insert(0, %r); from benchmarks.scale import hwm_gb; "
            "from pipeline.index import build_index; t = time.perf_counter(); "
            "build_index(%r, epochs=1, seed=0, val_clips=1000); "
            "print(json.dumps({'seconds': time.perf_counter() - t, 'peak_rss_gb': hwm_gb()}))") % (str(REPO), str(manifests))
    t0 = time.perf_counter()
    p = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    r = json.loads(p.stdout.strip().splitlines()[-1])
    return {"seconds": round(r["seconds"], 2), "wall_with_imports_s": round(time.perf_counter() - t0, 2),
            "peak_rss_gb": round(r["peak_rss_gb"], 3)}


LOADER = r"""
import json, sys, time
sys.path.insert(0, {repo!r})
from pathlib import Path
from torch.utils.data import DataLoader
from benchmarks.scale import hwm_gb
from train.data import Captions, EpochDataset, EpochSampler, Transform
from pipeline.reader import FrameStore
t = time.perf_counter()
store, caps = FrameStore({m!r}, {s!r}), Captions(Path({m!r}), True)
ds = EpochDataset({m!r}, {s!r}, 0, "single", Transform(224), True, True, 0.0, 196, 0, store=store, captions=caps)
built = time.perf_counter() - t
dl = DataLoader(ds, batch_size={batch}, sampler=EpochSampler(len(ds)), num_workers={workers}, drop_last=True)
it = iter(dl)
t = time.perf_counter()
for i in range({batches}):
    b = next(it)
seconds = time.perf_counter() - t
workers = [hwm_gb(w.pid) for w in getattr(it, "_workers", [])]
print(json.dumps({{"build_s": built, "examples_per_s": {batches} * {batch} / seconds, "main_gb": hwm_gb(),
                  "workers_gb": workers, "examples": len(ds), "feature_shape": list(b["lang_features"].shape)}}))
"""


def measure_loader(manifests: Path, shards: Path, batches: int, batch: int, workers: int) -> dict:
    code = LOADER.format(repo=str(REPO), m=str(manifests), s=str(shards), batch=batch, batches=batches, workers=workers)
    p = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    r = json.loads(p.stdout.strip().splitlines()[-1])
    peak = max([r["main_gb"], *r["workers_gb"]])
    return {"examples": r["examples"], "build_s": round(r["build_s"], 2), "examples_per_s": round(r["examples_per_s"], 1),
            "main_rss_gb": round(r["main_gb"], 3), "worker_rss_gb": [round(w, 3) for w in r["workers_gb"]],
            "peak_rss_gb": round(peak, 3), "batches": batches, "batch": batch, "workers": workers,
            "feature_shape": r["feature_shape"]}


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--source", type=Path, default=REPO / "manifests", help="the built sample's manifests")
    ap.add_argument("--shards", type=Path, default=REPO / "shards", help="the shards the frames point at")
    ap.add_argument("--manifests", type=Path, help="measure these manifests instead of synthesising them")
    ap.add_argument("--clips", type=int, default=168_913, help="training clips to synthesise")
    ap.add_argument("--val-clips", type=int, default=24_777, help="validation clips to synthesise")
    ap.add_argument("--frames", type=int, default=45, help="frames per synthesised clip")
    ap.add_argument("--dim", type=int, default=768, help="width of the synthesised language features")
    ap.add_argument("--batches", type=int, default=100, help="batches read through the DataLoader")
    ap.add_argument("--batch", type=int, default=128, help="DataLoader batch size")
    ap.add_argument("--workers", type=int, default=2, help="DataLoader workers")
    a = ap.parse_args(argv)
    with tempfile.TemporaryDirectory(prefix="scale-") as tmp:
        manifests = a.manifests
        result = {"benchmark": "scale"}
        if manifests is None:
            if not clips_path(a.source).is_file():
                print(f"error: --source {a.source}: no built sample there (run `dvc repro decode`)", file=sys.stderr)
                return 2
            manifests = Path(tmp) / "manifests"
            t = time.perf_counter()
            synthesize(a.source, manifests, a.clips, a.val_clips, a.frames, a.dim)
            result["synthesised"] = {"train_clips": a.clips, "validation_clips": a.val_clips, "frames_per_clip": a.frames,
                                     "feature_file_gb": round((manifests / "language/features.safetensors").stat().st_size
                                                              / 2**30, 2), "seconds": round(time.perf_counter() - t, 1)}
        elif not clips_path(manifests).is_file():
            print(f"error: --manifests {manifests}: no clips.parquet there", file=sys.stderr)
            return 2
        result["index_one_epoch"] = measure_index(manifests)
        result["loader"] = measure_loader(manifests, a.shards, a.batches, a.batch, a.workers)
        result["targets"] = {"index_s": TARGET_S, "index_rss_gb": TARGET_GB, "loader_rss_gb": TARGET_GB}
        result["met"] = {"index_s": result["index_one_epoch"]["seconds"] <= TARGET_S,
                         "index_rss": result["index_one_epoch"]["peak_rss_gb"] <= TARGET_GB,
                         "loader_rss": result["loader"]["peak_rss_gb"] <= TARGET_GB}
    print(json.dumps(result, indent=1))
    return 0


if __name__ == "__main__":
    sys.exit(main())
