"""Random access to the stage outputs: "example k of epoch e" and the JPEG bytes of its frames.

This is what a training loop builds on: `EpochIndex` answers which clip and frames an example is,
`FrameStore` reads a frame's bytes with one seek through `frames.parquet`, checking its CRC-32, and
names the shard, clip and frame in every error.
"""
from __future__ import annotations

import zlib
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from .index import KINDS, epoch_name
from .io import read_parquet
from .manifest import frames_path, index_dir
from .tario import read_at


class FrameError(Exception):
    """A frame's bytes are missing or do not match the manifest."""


@dataclass(frozen=True)
class Example:
    epoch: int
    kind: str
    position: int
    id: str
    frames: tuple[int, ...]
    u: float


class EpochIndex:
    """The examples of one epoch file (`epoch=-1` reads the validation index)."""

    def __init__(self, manifests: str | Path, epoch: int):
        t = read_parquet(index_dir(Path(manifests)) / epoch_name(epoch))
        self.epoch = epoch
        kinds = t.column("kind").to_numpy(zero_copy_only=False)
        self._ids = t.column("id").to_numpy(zero_copy_only=False)
        self._frames = t.column("frames").to_pylist()
        self._u = t.column("u").to_numpy()
        self._start = {k: int(np.argmax(kinds == k)) for k in KINDS if (kinds == k).any()}
        self._len = {k: int((kinds == k).sum()) for k in KINDS}

    def __len__(self) -> int:
        return len(self._ids)

    def count(self, kind: str) -> int:
        return self._len[kind]

    def example(self, kind: str, k: int) -> Example:
        if kind not in KINDS:
            raise ValueError(f"unknown kind {kind!r}; choose from {KINDS}")
        if not 0 <= k < self._len[kind]:
            raise IndexError(f"epoch {self.epoch} has {self._len[kind]} {kind} examples, asked for {k}")
        row = self._start[kind] + k
        return Example(self.epoch, kind, k, str(self._ids[row]), tuple(self._frames[row]), float(self._u[row]))


class FrameStore:
    """JPEG bytes of (clip id, frame index), read by offset from the shards."""

    def __init__(self, manifests: str | Path, shards: str | Path):
        t = read_parquet(frames_path(Path(manifests)))
        self.shards = Path(shards)
        ids = t.column("id").to_numpy(zero_copy_only=False)
        self._shard = t.column("shard").to_numpy(zero_copy_only=False)
        self._offset = t.column("offset").to_numpy()
        self._size = t.column("size").to_numpy()
        self._crc = t.column("crc32").to_numpy()
        # frames.parquet holds each clip's frames as one run of rows: id -> (first row, frame count)
        starts = np.concatenate([[0], np.flatnonzero(ids[1:] != ids[:-1]) + 1]) if len(ids) else np.zeros(0, int)
        counts = np.diff(np.append(starts, len(ids)))
        self._first = {str(ids[a]): (int(a), int(n)) for a, n in zip(starts, counts)}
        self._files: dict[str, object] = {}

    def n_frames(self, clip_id: str) -> int:
        return self._first[clip_id][1]

    def frame(self, clip_id: str, index: int) -> bytes:
        if clip_id not in self._first:
            raise KeyError(f"clip {clip_id} is not in the shards (rejected, or not ingested)")
        first, n = self._first[clip_id]
        if not 0 <= index < n:
            raise IndexError(f"clip {clip_id} has {n} frames, asked for frame {index}")
        row = first + index
        shard = str(self._shard[row])
        where = f"shard {self.shards / shard}, clip {clip_id}, frame {index}"
        try:
            f = self._files.get(shard) or self._files.setdefault(shard, open(self.shards / shard, "rb"))
            data = read_at(f, int(self._offset[row]), int(self._size[row]))
        except (OSError, EOFError) as e:
            raise FrameError(f"{where}: cannot read the frame ({e})") from None
        if zlib.crc32(data) != int(self._crc[row]):
            raise FrameError(f"{where}: bytes do not match their CRC-32 in frames.parquet (corrupt shard)")
        return data

    def close(self) -> None:
        for f in self._files.values():
            f.close()
        self._files.clear()

    def __enter__(self) -> "FrameStore":
        return self

    def __exit__(self, *exc) -> None:
        self.close()
