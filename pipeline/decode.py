"""Decode: every accepted clip decoded once into WebDataset tar shards of JPEG frames.

Shard k holds clips [k*C, (k+1)*C) of `clips.parquet` (C = clips_per_shard), so what a shard holds
depends only on the manifest and the parameters, never on `--workers` or `--part`. Each shard is
one sample per clip: `<id>.000000.jpg`, `<id>.000001.jpg`, ... then `<id>.json` (the clip's metadata).

A finished shard is `frames-XXXXXX.tar` plus its sidecar `frames-XXXXXX.parquet` (frame rows, the
clips that failed, the parameter fingerprint and the tar's sha256), written in that order, each
atomically. A rerun keeps a shard only if its sidecar's fingerprint and hash match the tar on disk,
so a killed run resumes and ends byte-identical to an uninterrupted one. The merge step concatenates
the sidecars in shard order into `frames.parquet` and `decode-rejects.parquet`.

`preprocess` picks the frame rule (pipeline/frames.py): `v2`, the default, or `v1`, the authors' rule the
released checkpoints were trained on (voltron-robotics' `voltron/preprocessing/v1`: every frame squashed
to a 246 x 246 square, then one random 224 crop per clip), where `resolution` is the crop size (224 for
those checkpoints). A v1 run records itself in each clip's JSON (with its crop) and in the schema metadata
of the sidecars and `frames.parquet` under `decode`; v2 output carries no such record, so it stays
byte-identical to the output from before the option existed (`preprocess_of` reads either).
"""
from __future__ import annotations

import hashlib
import json
import re
from dataclasses import asdict, dataclass
from functools import partial
from pathlib import Path

import pyarrow as pa
import pyarrow.parquet as pq

from .frames import transform, transform_v1, v1_offset, v1_scaled
from .io import atomic_output, clear_stale_tmp, read_parquet, sha256_file, write_parquet
from .manifest import (FRAMES, REJECTS, clips_path, decode_rejects_path, frames_path, preprocess_of,  # noqa: F401
                       rejects_path)
from .parts import Part, parallel_map
from .progress import progress
from .reasons import Reason
from .layout import clip_root
from .source import clip_frames, source_frames
from .tario import TarWriter
from .video import VideoError

FORMAT_VERSION = 1
SHARD_RE = re.compile(r"^frames-(\d{6})\.(tar|parquet)$")
PREPROCESS = ("v2", "v1")


@dataclass(frozen=True)
class DecodeConfig:
    resolution: int = 240
    quality: int = 85
    clips_per_shard: int = 512
    threads: int = 1            # decoder threads per worker process
    preprocess: str = "v2"      # "v1": resize to int(1.1 * resolution) square, one seeded crop per clip
    crop_seed: int = 0          # v1 only: the crop offsets are a hash of (crop_seed, clip id)

    def __post_init__(self):
        if self.preprocess not in PREPROCESS:
            raise ValueError(f"preprocess must be one of {', '.join(PREPROCESS)}, got {self.preprocess!r}")
        if not 16 <= self.resolution <= 4096:
            raise ValueError(f"resolution must be in [16, 4096], got {self.resolution}")
        if not 1 <= self.quality <= 100:
            raise ValueError(f"quality must be in [1, 100], got {self.quality}")
        if self.clips_per_shard < 1 or self.threads < 1:
            raise ValueError("clips_per_shard and threads must be >= 1")


@dataclass(frozen=True)
class DecodeResult:
    shards: int
    decoded_shards: int         # shards written by this run (the rest were verified and kept)
    clips: int
    frames: int
    rejected: int
    complete: bool = True


def shard_name(k: int, ext: str) -> str:
    return f"frames-{k:06d}.{ext}"


def fingerprint_params(cfg: DecodeConfig) -> dict:
    """The parameters a shard's fingerprint covers. v2 leaves out the fields added with v1, so its
    fingerprints (and sidecars) are the ones written before they existed and old v2 shards are kept."""
    params = asdict(cfg)
    if cfg.preprocess == "v2":
        del params["preprocess"], params["crop_seed"]
    return params


def fingerprint(cfg: DecodeConfig, clips: list[dict]) -> str:
    keys = [(c["id"], c["sha256"], c["n_frames"], c["split"], c["label"], *_cut_key(c)) for c in clips]
    blob = json.dumps([FORMAT_VERSION, fingerprint_params(cfg), keys], sort_keys=True).encode()
    return hashlib.sha256(blob).hexdigest()


def _cut_key(c: dict) -> tuple:
    """A generic manifest's clip: where in its source it starts (Sth-Sth clips have no such column)."""
    return (c["first_frame"],) if c.get("first_frame") is not None else ()


def preprocess_record(cfg: DecodeConfig) -> dict | None:
    """What a v1 run stores under `decode` in the sidecar / frames.parquet metadata (None for v2)."""
    if cfg.preprocess == "v2":
        return None
    return {"preprocess": cfg.preprocess, "resolution": cfg.resolution, "scaled": v1_scaled(cfg.resolution),
            "crop_seed": cfg.crop_seed}


def clip_crop(c: dict, cfg: DecodeConfig) -> tuple[int, int] | None:
    return v1_offset(c["id"], cfg.crop_seed, cfg.resolution) if cfg.preprocess == "v1" else None


def clip_metadata(c: dict, cfg: DecodeConfig) -> bytes:
    meta = {k: c[k] for k in ("id", "split", "label", "template", "placeholders", "class_id", "n_frames",
                              "fps", "width", "height", "sha256")}
    meta["source"] = {"width": meta.pop("width"), "height": meta.pop("height"), "sha256": meta.pop("sha256")}
    if _cut_key(c):
        meta["source"].update(path=c["path"], first_frame=c["first_frame"])
    meta.update(resolution=cfg.resolution, quality=cfg.quality)
    if (crop := clip_crop(c, cfg)) is not None:     # v2 JSON keeps its pre-v1 bytes
        meta.update(preprocess_record(cfg), crop={"top": crop[0], "left": crop[1], "size": cfg.resolution})
    return (json.dumps(meta, sort_keys=True) + "\n").encode()


def _write_clip(tar: TarWriter, c: dict, root: Path, cfg: DecodeConfig) -> list[dict]:
    rows, crop = [], clip_crop(c, cfg)
    if crop is None:
        encode = partial(transform, resolution=cfg.resolution, quality=cfg.quality)
    else:
        encode = partial(transform_v1, crop=cfg.resolution, offset=crop, quality=cfg.quality)
    path = root / c["path"]          # a Sth-Sth clip is decoded to its end, so late damage still rejects it
    frames = clip_frames(path, *_cut_key(c), c["n_frames"], cfg.threads, c["fps"]) if _cut_key(c) else \
        source_frames(path, cfg.threads)
    for i, (_, frame) in enumerate(frames):
        m = tar.add(f"{c['id']}.{i:06d}.jpg", encode(frame))
        rows.append({"id": c["id"], "frame": i, "member": m.name, "offset": m.offset, "size": m.size,
                     "crc32": m.crc32})
    if len(rows) != c["n_frames"]:
        raise VideoError(Reason.DECODE_FAILED, f"decoded {len(rows)} frames, ingest counted {c['n_frames']}")
    tar.add(f"{c['id']}.json", clip_metadata(c, cfg))
    return rows


def write_shard(k: int, clips: list[dict], root: Path, shards: Path, cfg: DecodeConfig) -> bool:
    """Write shard k unless a verified copy exists; return True if it was (re)written."""
    fp = fingerprint(cfg, clips)
    if verified_sidecar(shards, k, fp) is not None:
        return False
    name = shard_name(k, "tar")
    for ext in ("tar", "parquet"):
        clear_stale_tmp(shards / shard_name(k, ext))
    rows, rejects = [], []
    with atomic_output(shards / name) as tmp, open(tmp, "wb") as f:
        tar = TarWriter(f)
        for c in clips:
            mark = tar.mark()
            try:
                rows += _write_clip(tar, c, root, cfg)
            except VideoError as e:
                tar.rollback(mark)
                rejects.append({"row": c["row"], "id": c["id"], "split": c["split"], "path": c["path"],
                                "stage": "decode", "reason": Reason.DECODE_FAILED.value,
                                "message": f"{e.reason.value}: {e}"})
        tar.close()
    table = pa.Table.from_pylist([{**r, "shard": name} for r in rows], schema=FRAMES)
    meta = {"fingerprint": fp, "tar_sha256": sha256_file(shards / name),
            "tar_size": str((shards / name).stat().st_size), "rejects": json.dumps(rejects)}
    if (record := preprocess_record(cfg)) is not None:
        meta["decode"] = json.dumps(record, sort_keys=True)
    with atomic_output(shards / shard_name(k, "parquet")) as tmp:
        pq.write_table(table.replace_schema_metadata(meta), tmp, compression="zstd")
    return True


def _sidecar(shards: Path, k: int) -> pa.Table | None:
    p = shards / shard_name(k, "parquet")
    try:
        return pq.read_table(p) if p.is_file() else None
    except (pa.ArrowInvalid, OSError):
        return None       # a damaged sidecar means the shard is redone


def verified_sidecar(shards: Path, k: int, fp: str, full: bool = True) -> pa.Table | None:
    """Shard k's sidecar if the shard on disk is complete and was written from exactly these clips
    and parameters, else None. `full` re-hashes the tar; without it (shards another part wrote and
    verified) the fingerprint and the tar's size must match."""
    side, tar = _sidecar(shards, k), shards / shard_name(k, "tar")
    if side is None or not tar.is_file():
        return None
    meta = {key.decode(): v.decode() for key, v in (side.schema.metadata or {}).items()}
    if meta.get("fingerprint") != fp or meta.get("tar_size") != str(tar.stat().st_size):
        return None
    if full and meta.get("tar_sha256") != sha256_file(tar):
        return None
    return side


def plan(clips: pa.Table, per_shard: int) -> list[list[dict]]:
    rows = clips.to_pylist()
    return [rows[i:i + per_shard] for i in range(0, len(rows), per_shard)]


def _job(job: tuple[int, list[dict]], root: Path, shards: Path, cfg: DecodeConfig) -> bool:
    return write_shard(job[0], job[1], root, shards, cfg)


def decode(root: Path, manifests: Path, shards: Path, cfg: DecodeConfig = DecodeConfig(),
           workers: int = 1, part: Part = Part()) -> DecodeResult:
    root, manifests, shards = clip_root(root), Path(manifests), Path(shards)
    clips = read_parquet(clips_path(manifests))
    jobs = list(enumerate(plan(clips, cfg.clips_per_shard)))
    shards.mkdir(parents=True, exist_ok=True)
    mine = part.select(jobs)
    written = sum(progress(parallel_map(partial(_job, root=root, shards=shards, cfg=cfg), mine, workers, chunksize=1),
                           len(mine), "decode" + ("" if part.whole else f" {part.tag}"), "shard"))
    sides = [verified_sidecar(shards, k, fingerprint(cfg, c), full=False) for k, c in jobs]
    if any(side is None for side in sides):
        print(f"decode {part.tag}: {written} shard(s) written; merge runs once all parts have finished")
        return DecodeResult(len(jobs), written, 0, 0, 0, complete=False)
    return merge(manifests, shards, jobs, sides, written, preprocess_record(cfg))


def merge(manifests: Path, shards: Path, jobs, sides: list[pa.Table], written: int,
          record: dict | None = None) -> DecodeResult:
    for p in shards.iterdir():           # shards left over from a run with more clips or other params
        m = SHARD_RE.match(p.name)
        if m and int(m.group(1)) >= len(jobs):
            p.unlink(missing_ok=True)     # two parts that finish together may both merge (same bytes)
    frames = pa.concat_tables([s.replace_schema_metadata(None) for s in sides]) if sides else FRAMES.empty_table()
    rejects = [r for s in sides for r in json.loads(s.schema.metadata[b"rejects"])]
    write_parquet(decode_rejects_path(manifests), pa.Table.from_pylist(rejects, schema=REJECTS))
    write_parquet(frames_path(manifests), frames,
                  None if record is None else {"decode": json.dumps(record, sort_keys=True)})
    n_clips = sum(len(c) for _, c in jobs) - len(rejects)
    result = DecodeResult(len(jobs), written, n_clips, frames.num_rows, len(rejects))
    ingest_rejects = read_parquet(rejects_path(manifests)).num_rows if rejects_path(manifests).is_file() else 0
    print(f"decode: {result.shards} shard(s) ({written} written, {result.shards - written} verified and kept), "
          f"{n_clips} clips, {frames.num_rows} frames; rejected at decode {len(rejects)}; "
          f"listed {n_clips + len(rejects) + ingest_rejects} = decoded {n_clips} + rejected "
          f"{len(rejects) + ingest_rejects} (ingest {ingest_rejects}, decode {len(rejects)})")
    return result
