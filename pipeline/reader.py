"""Random access to the stage outputs: "example k of epoch e" and the JPEG bytes of its frames.

This is what a training loop builds on: `EpochIndex` answers which clip and frames an example is,
`FrameStore` reads a frame's bytes with one seek through `frames.parquet`, checking its CRC-32, and
names the shard, clip and frame in every error.
"""
from __future__ import annotations

import os
import zlib
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import pyarrow as pa
import pyarrow.compute as pc
import pyarrow.parquet as pq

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


def list_column(col: pa.ChunkedArray) -> tuple[np.ndarray, np.ndarray]:
    """A list<int> column as (values, offsets): row r is values[offsets[r]:offsets[r + 1]]."""
    arr = col.combine_chunks()
    offsets = arr.offsets.to_numpy()
    return arr.values.to_numpy()[offsets[0]:offsets[-1]], offsets - offsets[0]


class ClipKeys:
    """Clip ids -> positions by binary search over a sorted NumPy bytes array: no Python object per clip,
    so forked workers share the pages (reference counts would otherwise copy them into every worker)."""

    def __init__(self, ids: pa.Array | pa.ChunkedArray, where: str = "clip ids"):
        keys = np.asarray(ids.to_numpy(zero_copy_only=False), dtype="S") if len(ids) else np.zeros(0, "S1")
        self._order = np.argsort(keys, kind="stable")
        self._sorted = keys[self._order]
        if len(keys) > 1 and (self._sorted[1:] == self._sorted[:-1]).any():
            dup = self._sorted[1:][self._sorted[1:] == self._sorted[:-1]][0].decode()
            raise ValueError(f"{where}: clip {dup} appears more than once (each clip must be one run of rows)")

    def __len__(self) -> int:
        return len(self._sorted)

    def find(self, clip_id: str) -> int | None:
        """The position of `clip_id` among the ids given, or None."""
        key = clip_id.encode()
        i = int(np.searchsorted(self._sorted, key))
        return int(self._order[i]) if i < len(self._sorted) and self._sorted[i] == key else None


class EpochIndex:
    """The examples of one epoch file (`epoch=-1` reads the validation index), held as columns."""

    def __init__(self, manifests: str | Path, epoch: int):
        t = read_parquet(index_dir(Path(manifests)) / epoch_name(epoch))
        self.epoch = epoch
        kinds = t.column("kind")
        self._ids = t.column("id").combine_chunks()
        self._values, self._offsets = list_column(t.column("frames"))
        self._u = t.column("u").to_numpy()
        self._start, self._len = {}, {}
        for k in KINDS:
            mine = pc.equal(kinds, k).to_numpy(zero_copy_only=False)
            self._len[k] = int(mine.sum())
            if self._len[k]:
                self._start[k] = int(np.argmax(mine))
        del t, kinds
        pa.default_memory_pool().release_unused()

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
        frames = self._values[self._offsets[row]:self._offsets[row + 1]]
        return Example(self.epoch, kind, k, self._ids[row].as_py(), tuple(int(f) for f in frames), float(self._u[row]))


@dataclass
class FrameTable:
    """frames.parquet as NumPy columns: per frame its shard (a code into `shard_names`), offset, size and
    CRC; per clip (a run of rows) its id, first row and frame count."""
    shard_names: list[str]
    shard: np.ndarray
    offset: np.ndarray
    size: np.ndarray
    crc: np.ndarray
    clip_ids: pa.Array
    first: np.ndarray
    count: np.ndarray

    @classmethod
    def read(cls, path: Path, batch_rows: int = 1 << 20) -> "FrameTable":
        """Streamed a million rows at a time into preallocated arrays, the names dictionary-encoded,
        so reading 7.6 M frames peaks at the arrays' size, not at a table of strings."""
        if not path.is_file():
            raise FileNotFoundError(f"{path} does not exist: run the stage that writes it first")
        pf = pq.ParquetFile(path, read_dictionary=["id", "shard"])
        n = pf.metadata.num_rows
        shard, offset = np.empty(n, np.int32), np.empty(n, np.int64)
        size, crc = np.empty(n, np.int32), np.empty(n, np.uint32)
        names: dict[str, int] = {}
        starts, clip_ids, last, at = [], [], None, 0
        for batch in pf.iter_batches(batch_size=batch_rows, columns=["id", "shard", "offset", "size", "crc32"]):
            m = batch.num_rows
            sh = batch.column("shard")
            local = np.array([names.setdefault(v, len(names)) for v in sh.dictionary.to_pylist()], np.int32)
            shard[at:at + m] = local[sh.indices.to_numpy()] if len(local) else 0
            offset[at:at + m] = batch.column("offset").to_numpy()
            size[at:at + m] = batch.column("size").to_numpy()
            crc[at:at + m] = batch.column("crc32").to_numpy()
            ids = batch.column("id")
            codes = ids.indices.to_numpy()
            new = np.flatnonzero(np.r_[True, codes[1:] != codes[:-1]]) if m else np.zeros(0, np.int64)
            if m and last is not None and ids.dictionary[codes[0]].as_py() == last:
                new = new[1:]                        # the batch goes on with the previous batch's clip
            if len(new):
                starts.append(new + at)
                clip_ids.append(ids.dictionary.take(pa.array(codes[new])))
            if m:
                last = ids.dictionary[codes[-1]].as_py()
            at += m
        first = np.concatenate(starts).astype(np.int64) if starts else np.zeros(0, np.int64)
        ids = pa.concat_arrays(clip_ids) if clip_ids else pa.array([], pa.string())
        pa.default_memory_pool().release_unused()
        return cls(list(names), shard, offset, size, crc, ids, first, np.diff(np.append(first, n)))


class FrameStore:
    """JPEG bytes of (clip id, frame index), read by offset from the shards. The frame table is NumPy
    columns built once (shard names dictionary-encoded); file handles are opened lazily by each
    process that reads, so a store built before the DataLoader forks its workers serves them all."""

    def __init__(self, manifests: str | Path, shards: str | Path):
        self.shards = Path(shards)
        t = FrameTable.read(frames_path(Path(manifests)))
        self._shard_names, self._shard, self._offset, self._size, self._crc = (
            t.shard_names, t.shard, t.offset, t.size, t.crc)
        self._first, self._count = t.first, t.count
        self._keys = ClipKeys(t.clip_ids, str(frames_path(Path(manifests))))
        self._files: dict[str, object] = {}
        self._pid = os.getpid()

    def _clip(self, clip_id: str) -> tuple[int, int] | None:
        i = self._keys.find(clip_id)
        return None if i is None else (int(self._first[i]), int(self._count[i]))

    def n_frames(self, clip_id: str) -> int:
        where = self._clip(clip_id)
        if where is None:
            raise KeyError(f"clip {clip_id} is not in the shards (rejected, or not ingested)")
        return where[1]

    def _file(self, shard: str):
        if self._pid != os.getpid():               # a forked worker: the parent's handles share its offsets
            self._files, self._pid = {}, os.getpid()
        return self._files.get(shard) or self._files.setdefault(shard, open(self.shards / shard, "rb"))

    def frame(self, clip_id: str, index: int) -> bytes:
        where_clip = self._clip(clip_id)
        if where_clip is None:
            raise KeyError(f"clip {clip_id} is not in the shards (rejected, or not ingested)")
        first, n = where_clip
        if not 0 <= index < n:
            raise IndexError(f"clip {clip_id} has {n} frames, asked for frame {index}")
        row = first + index
        shard = self._shard_names[self._shard[row]]
        where = f"shard {self.shards / shard}, clip {clip_id}, frame {index}"
        try:
            data = read_at(self._file(shard), int(self._offset[row]), int(self._size[row]))
        except (OSError, EOFError) as e:
            raise FrameError(f"{where}: cannot read the frame ({e})") from None
        if zlib.crc32(data) != int(self._crc[row]):
            raise FrameError(f"{where}: bytes do not match their CRC-32 in frames.parquet (corrupt shard)")
        return data

    def __getstate__(self):                         # file handles stay in the process that opened them
        return {**self.__dict__, "_files": {}}

    def close(self) -> None:
        for f in self._files.values():
            f.close()
        self._files.clear()

    def __enter__(self) -> "FrameStore":
        return self

    def __exit__(self, *exc) -> None:
        self.close()
