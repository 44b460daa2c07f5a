"""Schemas and paths of the manifest files, in one place so every stage agrees on them."""
from __future__ import annotations

import json
from pathlib import Path

import pyarrow as pa
import pyarrow.parquet as pq

CLIPS = pa.schema([
    ("row", pa.int64()), ("id", pa.string()), ("split", pa.string()), ("label", pa.string()),
    ("template", pa.string()), ("placeholders", pa.list_(pa.string())), ("class_id", pa.int32()),
    ("path", pa.string()), ("n_frames", pa.int32()), ("fps", pa.float64()), ("width", pa.int32()),
    ("height", pa.int32()), ("duration_s", pa.float64()), ("codec", pa.string()),
    ("size_bytes", pa.int64()), ("sha256", pa.string()),
])
CLIPS_CUT = CLIPS.append(pa.field("first_frame", pa.int32()))   # generic manifests: a cut's first source frame
REJECTS = pa.schema([
    ("row", pa.int64()), ("id", pa.string()), ("split", pa.string()), ("path", pa.string()),
    ("stage", pa.string()), ("reason", pa.string()), ("message", pa.string()),
])
FRAMES = pa.schema([
    ("id", pa.string()), ("frame", pa.int32()), ("shard", pa.string()), ("member", pa.string()),
    ("offset", pa.int64()), ("size", pa.int64()), ("crc32", pa.uint32()),
])


def clips_path(manifests: Path) -> Path:
    return Path(manifests) / "clips.parquet"


def rejects_path(manifests: Path) -> Path:
    return Path(manifests) / "rejects.parquet"


def decode_rejects_path(manifests: Path) -> Path:
    return Path(manifests) / "decode-rejects.parquet"


def frames_path(manifests: Path) -> Path:
    return Path(manifests) / "frames.parquet"


def captions_path(manifests: Path) -> Path:
    return Path(manifests) / "captions.parquet"


def index_dir(manifests: Path) -> Path:
    return Path(manifests) / "index"


def parts_dir(manifests: Path, stage: str) -> Path:
    return Path(manifests) / ".parts" / stage


def schema_record(path: Path, key: str) -> dict | None:
    """The JSON record a stage wrote under `key` in a Parquet file's schema metadata (None: none)."""
    meta = pq.read_schema(path).metadata or {}
    return json.loads(meta[key.encode()]) if key.encode() in meta else None


def preprocess_of(manifests: Path) -> dict:
    """The frame preprocessing that produced `frames.parquet`: the v1 record, or {"preprocess": "v2"}."""
    return schema_record(frames_path(Path(manifests)), "decode") or {"preprocess": "v2"}
