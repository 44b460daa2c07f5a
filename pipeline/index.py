"""Index: the data-locked epoch files every model reads.

For epoch e, everything is drawn from one generator seeded by (seed, e): the five frames of each
training clip (`pipeline.sampling`), then three example lists derived from them -- `single` (each
of the 5 frames), `pair` ((first, later) for the 4 later frames) and `quintet` (all 5) -- each in
its own shuffled order, each example with a uniform draw `u` that language-generation models compare
with their alpha. One Parquet file per epoch, rows ordered by (kind, position): "example k of epoch e"
for a model is row `position == k` of its kind. `validation.parquet` is the same for the first
`val_clips` validation clips, from a fixed seed. Every file's schema metadata records the frame rule
(`mode`) and seed, which training checks against its recipe's `data.frame_rule`.
"""
from __future__ import annotations

import json
import re
from dataclasses import dataclass
from functools import partial
from pathlib import Path

import numpy as np
import pyarrow as pa
import pyarrow.compute as pc

from .io import clear_stale_tmp, read_parquet, write_parquet
from .manifest import clips_path, frames_path, index_dir, schema_record
from .parts import Part, parallel_map
from .progress import progress
from .sampling import MODES, quintets

KINDS = ("single", "pair", "quintet")
VALIDATION_STREAM = 0x76616C                 # SeedSequence key of the validation index ("val")
EPOCH_RE = re.compile(r"^epoch-(\d{3,})\.parquet$")
SCHEMA = pa.schema([("epoch", pa.int32()), ("kind", pa.string()), ("position", pa.int64()),
                    ("id", pa.string()), ("frames", pa.list_(pa.int32())), ("u", pa.float64())])


@dataclass(frozen=True)
class Clips:
    ids: pa.Array          # clip ids, in manifest order (Arrow strings: no Python object per clip)
    n_frames: np.ndarray

    def head(self, n: int) -> "Clips":
        return Clips(self.ids.slice(0, n), self.n_frames[:n])


def epoch_name(e: int) -> str:
    """Epoch e's index file; epoch -1 is the validation epoch."""
    return "validation.parquet" if e == -1 else f"epoch-{e:03d}.parquet"


def decoded_clips(manifests: Path, split: str) -> Clips:
    """Clips of `split` that made it into the shards, with their decoded frame counts."""
    clips = read_parquet(clips_path(manifests), columns=["id", "split"])
    frames = read_parquet(frames_path(manifests), columns=["id"]).group_by("id").aggregate([("id", "count")])
    ids = clips.filter(pc.equal(clips.column("split"), split)).column("id").combine_chunks()
    at = pc.index_in(ids, value_set=frames.column("id").combine_chunks())
    kept = pc.is_valid(at)
    counts = frames.column("id_count").combine_chunks().take(at.filter(kept))
    return Clips(ids.filter(kept), counts.to_numpy().astype(np.int64))


def _frame_lists(frames: np.ndarray) -> pa.Array:
    """[M, k] frame indices as a list<int32> column without a Python list per row."""
    m, k = frames.shape
    return pa.ListArray.from_arrays(pa.array(np.arange(0, m * k + 1, k, dtype=np.int32)),
                                    pa.array(frames.reshape(-1).astype(np.int32)))


def examples(rng: np.random.Generator, clips: Clips, epoch: int, mode: str) -> pa.Table:
    q = quintets(rng, clips.n_frames, mode)                       # [N, 5]
    n = len(clips.ids)
    lists = {
        "single": (np.repeat(np.arange(n), 5), q.reshape(-1, 1)),
        "pair": (np.repeat(np.arange(n), 4),
                 np.stack([np.repeat(q[:, 0], 4), q[:, 1:].reshape(-1)], axis=1)),
        "quintet": (np.arange(n), q),
    }
    parts = []
    for kind in KINDS:
        clip_idx, frames = lists[kind]
        order = rng.permutation(len(clip_idx))
        u = rng.random(len(clip_idx))
        m = len(order)
        parts.append(pa.table({
            "epoch": pa.array(np.full(m, epoch), pa.int32()),
            "kind": pa.array([kind], pa.string()).take(pa.array(np.zeros(m, dtype=np.int64))),
            "position": pa.array(np.arange(m), pa.int64()),
            "id": clips.ids.take(pa.array(clip_idx[order])),
            "frames": _frame_lists(frames[order]),
            "u": pa.array(u, pa.float64()),
        }, schema=SCHEMA))
    return pa.concat_tables(parts)


def record(mode: str, seed: int) -> dict[str, str]:
    """Schema metadata of every index file: the frame rule and seed that drew it."""
    return {"index": json.dumps({"mode": mode, "seed": seed}, sort_keys=True)}


def frame_rule_of(manifests: Path) -> str | None:
    """The frame rule (`mode`) the index of `manifests` was drawn with (None: not recorded)."""
    rec = schema_record(index_dir(Path(manifests)) / epoch_name(0), "index")
    return None if rec is None else rec["mode"]


def _write_epoch(epoch: int, clips: Clips, out: Path, seed: int, mode: str) -> None:
    rng = np.random.default_rng(np.random.SeedSequence([seed, epoch]))
    clear_stale_tmp(out / epoch_name(epoch))
    write_parquet(out / epoch_name(epoch), examples(rng, clips, epoch, mode), record(mode, seed))


def build_index(manifests: Path, epochs: int, seed: int, mode: str = "paper", val_clips: int = 1000,
                workers: int = 1, part: Part = Part()) -> list[Path]:
    manifests = Path(manifests)
    if epochs < 1 or val_clips < 0:
        raise ValueError(f"need epochs >= 1 and val_clips >= 0 (got {epochs}, {val_clips})")
    if mode not in MODES:
        raise ValueError(f"unknown mode {mode!r}; choose from {MODES}")
    out = index_dir(manifests)
    out.mkdir(parents=True, exist_ok=True)
    train = decoded_clips(manifests, "train")
    if len(train.ids) == 0:
        raise ValueError(f"no decoded training clips in {manifests}: run ingest and decode first")
    mine = [e for e in range(epochs) if part.owns(e)]
    list(progress(parallel_map(partial(_write_epoch, clips=train, out=out, seed=seed, mode=mode), mine, workers,
                               chunksize=1), len(mine), "index" + ("" if part.whole else f" {part.tag}"), "epoch"))
    if part.owns(0):
        val = decoded_clips(manifests, "validation")
        val = val.head(val_clips)
        rng = np.random.default_rng(np.random.SeedSequence([seed, VALIDATION_STREAM]))
        clear_stale_tmp(out / epoch_name(-1))
        write_parquet(out / epoch_name(-1), examples(rng, val, -1, mode), record(mode, seed))
        for p in out.iterdir():                      # epochs left over from a run with more epochs
            if (m := EPOCH_RE.match(p.name)) and int(m.group(1)) >= epochs:
                p.unlink(missing_ok=True)
    print(f"index: {len(mine)} epoch file(s) ({mode} rule, seed {seed}) for {len(train.ids)} training clips "
          f"-> {len(train.ids) * 10} examples per epoch (5 single, 4 pair, 1 quintet per clip)")
    return [out / epoch_name(e) for e in mine]
