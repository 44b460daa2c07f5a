"""Atomic, deterministic file output shared by every stage.

Outputs are written to a temporary name beside their final path and renamed into place, so a killed
run never leaves a half-written file under a final name. Parquet and JSON files are written with
fixed settings so that the same content gives the same bytes.
"""
from __future__ import annotations

import contextlib
import hashlib
import json
import os
import secrets
import socket
from pathlib import Path
from typing import Any, Iterator

import pyarrow as pa
import pyarrow.parquet as pq

TMP_MARK = ".tmp-"


def tmp_path_for(path: Path) -> Path:
    """A temporary name beside `path`, unique across processes and machines sharing the folder."""
    return path.with_name(f"{path.name}{TMP_MARK}{socket.gethostname()}-{os.getpid()}-{secrets.token_hex(4)}")


@contextlib.contextmanager
def atomic_output(path: str | os.PathLike) -> Iterator[Path]:
    """Yield a temporary path; on success fsync it and rename it to `path`, on error remove it."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = tmp_path_for(path)
    try:
        yield tmp
        with open(tmp, "rb+") as f:
            os.fsync(f.fileno())
        os.replace(tmp, path)
    finally:
        if tmp.exists():
            tmp.unlink()


def write_bytes(path: str | os.PathLike, data: bytes) -> None:
    with atomic_output(path) as tmp:
        tmp.write_bytes(data)


def json_text(obj: Any, *, sort_keys: bool = True, indent: int | None = 1, compact: bool = False,
              allow_nan: bool = True, ensure_ascii: bool = True) -> str:
    """The one JSON layout: keys sorted, indent 1, a trailing newline. `compact` (no spaces, no
    newlines) is for large per-item files; `sort_keys=False` keeps the caller's order where a format
    fixes it (the 20BN label files)."""
    if compact:
        return json.dumps(obj, sort_keys=sort_keys, separators=(",", ":"), allow_nan=allow_nan,
                          ensure_ascii=ensure_ascii) + "\n"
    return json.dumps(obj, sort_keys=sort_keys, indent=indent, allow_nan=allow_nan, ensure_ascii=ensure_ascii) + "\n"


def write_json(path: str | os.PathLike, obj: Any, **layout) -> None:
    """`obj` as JSON (`json_text` layout options), UTF-8, written atomically."""
    write_bytes(path, json_text(obj, **layout).encode("utf-8"))


def write_parquet(path: str | os.PathLike, table: pa.Table, metadata: dict[str, str] | None = None) -> None:
    """Write `table` with fixed settings (zstd, one row-group size, no pandas metadata; only the
    schema `metadata` given here)."""
    table = table.replace_schema_metadata(metadata).combine_chunks()   # chunking would change the bytes
    with atomic_output(path) as tmp:
        pq.write_table(table, tmp, compression="zstd", row_group_size=1 << 20, write_statistics=True)


def read_parquet(path: str | os.PathLike, columns: list[str] | None = None,
                 read_dictionary: list[str] | None = None) -> pa.Table:
    """`columns`: read only these; `read_dictionary`: read these string columns dictionary-encoded
    (one copy of each distinct value: what a table of millions of frames needs for its clip and shard names)."""
    path = Path(path)
    if not path.is_file():
        raise FileNotFoundError(f"{path} does not exist: run the stage that writes it first")
    return pq.read_table(path, columns=columns, read_dictionary=read_dictionary)


def sha256_file(path: str | os.PathLike, chunk: int = 1 << 20) -> str:
    h = hashlib.sha256()
    with open(path, "rb") as f:
        while block := f.read(chunk):
            h.update(block)
    return h.hexdigest()


def clear_stale_tmp(path: str | os.PathLike) -> None:
    """Delete temporary files an interrupted writer of `path` left beside it. Only the one owner of
    `path` (the part that writes it) calls this, so it never removes another live writer's file."""
    path = Path(path)
    for p in path.parent.glob(f"{path.name}{TMP_MARK}*"):
        p.unlink(missing_ok=True)
