"""`python -m pipeline <stage> ...`: the command line of every data stage.

Exit codes: 0 success; 2 bad arguments or unreadable input (the message says which file and why);
3 `ingest --strict` found rejects; 1 anything unexpected (with a traceback).
"""
from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

from .errors import LayoutError, StrictError

EXIT_INPUT, EXIT_STRICT = 2, 3


def _common(p: argparse.ArgumentParser, part: bool = True) -> None:
    p.add_argument("--workers", type=int, default=1, help="worker processes on this machine")
    if part:
        p.add_argument("--part", default=None, metavar="I/N",
                       help="run only piece I (0-based) of N, e.g. as a SLURM array task")


def _flag(value: str) -> bool:
    if value.lower() not in ("true", "false"):
        raise argparse.ArgumentTypeError(f"expected true or false, got {value!r}")
    return value.lower() == "true"


def parser() -> argparse.ArgumentParser:
    ap = argparse.ArgumentParser(prog="python -m pipeline", description=__doc__.splitlines()[0])
    sub = ap.add_subparsers(dest="stage", required=True)

    p = sub.add_parser("sample", help="write the embedded sample dataset (MuJoCo-rendered, Sth-Sth layout)")
    p.add_argument("--out", type=Path, required=True, help="dataset folder to write (Sth-Sth-v2 layout)")
    p.add_argument("--clips", type=int, default=240, help="clips to render, all splits together (default %(default)s)")
    p.add_argument("--seed", type=int, default=0, help="seed of the clip ids, splits and renders (default %(default)s)")
    p.add_argument("--tasks", default=None, metavar="SET|a,b,...",
                   help="task set (sample, claims) or comma list of Meta-World tasks; default: sample")
    p.add_argument("--cameras", default=None, metavar="SET|x,y,...",
                   help="camera set (sample, claims) or comma list of cameras; default: sample")
    _common(p, part=False)

    p = sub.add_parser("proxy-grasp", help="an evaluation proxy: cluttered bins in the ARC suction-grasping layout")
    p.add_argument("--n-train", type=int, default=48, help="training images (default %(default)s)")
    p.add_argument("--n-test", type=int, default=16, help="test images (default %(default)s)")
    p.add_argument("--n-shift", type=int, default=0,
                   help="shifted test images (shift-split.txt): an unseen camera pose and striped, saturated "
                        "objects; 0 writes none (default %(default)s)")
    q = sub.add_parser("proxy-refer", help="an evaluation proxy: tabletop sequences in the OCID-Ref layout")
    q.add_argument("--sequences", type=int, default=12,
                   help="tabletop sequences, split whole into train/val/test; at least 3 (default %(default)s)")
    for p in (p, q):
        p.add_argument("--out", type=Path, required=True, help="dataset folder to write")
        p.add_argument("--seed", type=int, default=0, help="seed of every scene (default %(default)s)")
        _common(p, part=False)

    p = sub.add_parser("ingest", help="labels + probe every video -> clips.parquet, rejects.parquet")
    p.add_argument("--root", type=Path, required=True,
                   help="dataset root: a Sth-Sth folder (20BN or reference layout), or a generic manifest "
                        "(a .csv/.jsonl/.parquet file, or a folder holding manifest.csv|jsonl|parquet; docs/data.md)")
    p.add_argument("--manifests", type=Path, required=True,
                   help="manifests folder to write clips.parquet and rejects.parquet to")
    p.add_argument("--splits", default="train,validation", help="comma-separated splits to ingest")
    p.add_argument("--min-frames", type=int, default=5,
                   help="reject videos with fewer decodable frames (default %(default)s)")
    p.add_argument("--strict", action="store_true", help="exit with code 3 if any clip is rejected")
    p.add_argument("--val-fraction", type=float, default=0.1,
                   help="generic manifests: the share of rows without a split that a hash of the id sends to "
                        "validation (default %(default)s)")
    p.add_argument("--confine", nargs="?", const="true", default="false", type=_flag, metavar="true|false",
                   help="generic manifests: reject paths that leave the manifest's folder (default false)")
    p.add_argument("--max-caption-chars", type=int, default=512,
                   help="reject longer captions (default %(default)s)")
    _common(p)

    p = sub.add_parser("to-manifest", help="a Sth-Sth folder as a generic CSV manifest (path, caption, id, split)")
    p.add_argument("--root", type=Path, required=True, help="a Sth-Sth dataset folder (20BN or reference layout)")
    p.add_argument("--out", type=Path, required=True, help="the .csv to write; paths are relative to its folder")
    p.add_argument("--splits", default="train,validation", help="comma-separated splits to list")

    p = sub.add_parser("decode", help="accepted clips -> JPEG frame shards + frames.parquet")
    p.add_argument("--root", type=Path, required=True, help="dataset root the clips were ingested from")
    p.add_argument("--manifests", type=Path, required=True,
                   help="manifests folder (reads clips.parquet, writes frames.parquet)")
    p.add_argument("--shards", type=Path, required=True, help="folder to write the frames-XXXXXX.tar shards to")
    p.add_argument("--resolution", type=int, default=240,
                   help="v2: side of the centre square; v1: the crop size (224 for the released checkpoints)")
    p.add_argument("--quality", type=int, default=85, help="JPEG quality")
    p.add_argument("--clips-per-shard", type=int, default=512, help="clips per tar shard (default %(default)s)")
    p.add_argument("--threads", type=int, default=1, help="decoder threads per worker")
    p.add_argument("--preprocess", default="v2", metavar="v2|v1",
                   help="v2: scale + centre square; v1: the released checkpoints' rule (resize to "
                        "int(1.1*resolution) square, one seeded crop per clip)")
    p.add_argument("--crop-seed", type=int, default=0, help="v1: seed of the per-clip crop offsets")
    _common(p)

    p = sub.add_parser("index", help="data-locked epoch index files")
    p.add_argument("--manifests", type=Path, required=True,
                   help="manifests folder of a decoded dataset (writes index/)")
    p.add_argument("--epochs", type=int, required=True, help="number of epoch files to write")
    p.add_argument("--seed", type=int, required=True, help="seed of every epoch's frame draws and shuffles")
    p.add_argument("--mode", default="paper", choices=["paper", "reference"],
                   help="frame-sampling rule: the paper's or the authors' code's (default %(default)s)")
    p.add_argument("--val-clips", type=int, default=1000,
                   help="validation clips in validation.parquet (default %(default)s)")
    _common(p)

    p = sub.add_parser("tokenize", help="captions -> WordPiece ids + attention mask")
    p.add_argument("--manifests", type=Path, required=True,
                   help="manifests folder (reads clips.parquet, writes captions.parquet)")
    p.add_argument("--tokenizer", default="bundled", help="'bundled', a local folder, or a cached HF name")
    p.add_argument("--max-length", type=int, default=20,
                   help="tokens per caption, [CLS] and [SEP] included: pad or truncate to it (default %(default)s)")
    p.add_argument("--part", default=None, metavar="I/N", help="run only piece I (0-based) of N")

    p = sub.add_parser("embed", help="frozen language-model features of every caption (for pretraining)")
    p.add_argument("--manifests", type=Path, required=True,
                   help="manifests folder (reads captions.parquet, writes language/)")
    p.add_argument("--language", default="minilm", help="'minilm', 'distilbert' (local cache), or a folder")
    p.add_argument("--batch-size", type=int, default=64, help="captions per forward pass (default %(default)s)")
    p.add_argument("--threads", type=int, default=1, help="torch threads (default %(default)s)")

    p = sub.add_parser("sql", help="DuckDB SQL over the manifests")
    p.add_argument("--manifests", type=Path, required=True, help="manifests folder whose tables to query")
    p.add_argument("--format", default="table", choices=["table", "csv", "json"],
                   help="output format (default %(default)s)")
    p.add_argument("query", help="SQL over the views clips, rejects, frames, epochs, validation, captions")
    return ap


def run(a: argparse.Namespace) -> None:
    if a.stage == "sample":
        from .sample import generate
        s = generate(a.out, clips=a.clips, seed=a.seed, workers=a.workers, tasks=a.tasks, cameras=a.cameras)
        print(f"sample: {s['clips']} clips ({s['splits']}), {len(s['tasks'])} tasks, {len(s['cameras'])} cameras, "
              f"{len(s['templates'])} templates, {s['frames']} frames, {s['megabytes']} MB in {s['seconds']} s "
              f"-> {s['out']}")
    elif a.stage == "proxy-grasp":
        from .proxies.grasp import generate
        print(json.dumps(generate(a.out, n_train=a.n_train, n_test=a.n_test, n_shift=a.n_shift, seed=a.seed,
                                  workers=a.workers),
                         sort_keys=True, default=str))
    elif a.stage == "proxy-refer":
        from .proxies.refer import generate
        print(json.dumps(generate(a.out, sequences=a.sequences, seed=a.seed, workers=a.workers), sort_keys=True,
                         default=str))
    elif a.stage == "ingest":
        from .ingest import ingest
        from .parts import Part
        ingest(a.root, a.manifests, tuple(s for s in a.splits.split(",") if s), a.min_frames, a.workers,
               Part.parse(a.part), a.strict, a.val_fraction, a.confine, a.max_caption_chars)
    elif a.stage == "to-manifest":
        from .to_manifest import to_manifest
        n = to_manifest(a.root, a.out, tuple(s for s in a.splits.split(",") if s))
        print(f"to-manifest: {n} clips of {a.root} -> {a.out}")
    elif a.stage == "decode":
        from .decode import DecodeConfig, decode
        from .parts import Part
        cfg = DecodeConfig(a.resolution, a.quality, a.clips_per_shard, a.threads, a.preprocess, a.crop_seed)
        decode(a.root, a.manifests, a.shards, cfg, a.workers, Part.parse(a.part))
    elif a.stage == "index":
        from .index import build_index
        from .parts import Part
        build_index(a.manifests, a.epochs, a.seed, a.mode, a.val_clips, a.workers, Part.parse(a.part))
    elif a.stage == "tokenize":
        from .tokenize import tokenize
        from .parts import Part
        tokenize(a.manifests, a.tokenizer, a.max_length, Part.parse(a.part))
    elif a.stage == "embed":
        from .embed import embed
        embed(a.manifests, a.language, a.batch_size, a.threads)
    elif a.stage == "sql":
        from .sql import query, render
        print(render(*query(a.manifests, a.query), a.format))


def main(argv: list[str] | None = None) -> int:
    a = parser().parse_args(argv)
    try:
        run(a)
    except StrictError as e:
        print(f"error: {e}", file=sys.stderr)
        return EXIT_STRICT
    except (LayoutError, FileNotFoundError, ValueError) as e:
        print(f"error: {e}", file=sys.stderr)
        return EXIT_INPUT
    return 0


if __name__ == "__main__":
    sys.exit(main())
