"""The generic manifest layout: one's own clips listed one per row in a CSV, JSONL or Parquet file.

Columns (a row's empty value counts as absent):
- `path`: a video file any container PyAV reads, or a folder of numbered frames (pipeline/frame_folder.py);
  a relative path resolves against the manifest's folder;
- `caption`: the clip's language annotation;
- optional `id` (default: the path's name and a hash of path and cut), `split` (train, validation or test;
  default: a hash of the id against `val_fraction`, so the split never depends on row order), `start` / `end`
  (a cut in seconds) or `start_frame` / `end_frame` (a cut in frame numbers, 0-based, end excluded), `fps`
  (a frame folder's rate), `n_frames` (the frames the source must hold; the clip is its first n_frames).

R3M's manifests (`path, len, txt`) and LIV's (`directory, num_frames, text`) read unchanged: their names are
aliases of `path`, `n_frames` and `caption`. Other columns are named in the summary and not read. A row that
cannot be a clip is a reject with a reason (pipeline/reasons.py); a file that cannot be a manifest (no path or
caption column, a line that is not JSON, an unreadable Parquet file) is a `LayoutError` naming file and line.
"""
from __future__ import annotations

import csv
import hashlib
import json
import math
import os
import re
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import pyarrow as pa
import pyarrow.parquet as pq

from .errors import LayoutError
from .layout import ID_RE, MAX_CAPTION_CHARS, SPLITS, Layout, Record, caption_problem, mark_duplicates
from .reasons import Reason
from .source import Cut

ALIASES = {"path": ("path", "directory"), "caption": ("caption", "txt", "text"),
           "n_frames": ("n_frames", "len", "num_frames")}
CUT_COLUMNS = ("start", "end", "start_frame", "end_frame")
OPTIONAL = ("id", "split", *CUT_COLUMNS, "fps")
VAL_FRACTION = 0.1


@dataclass
class Listing:
    records: list[Record]
    notes: list[str] = field(default_factory=list)    # what the summary says beside the counts


class BadRow(Exception):
    def __init__(self, reason: Reason, message: str):
        super().__init__(message)
        self.reason = reason


def _csv_rows(path: Path) -> tuple[list[str], list[tuple[str, dict]]]:
    with open(path, newline="", encoding="utf-8", errors="surrogateescape") as f:
        reader = csv.DictReader(f)
        if reader.fieldnames is None:
            raise LayoutError(f"{path}: empty file, expected a header line naming path and caption")
        rows = []
        for raw in reader:
            if None in raw:
                raise LayoutError(f"{path}:{reader.line_num}: {len(reader.fieldnames) + len(raw[None])} fields, "
                                  f"the header has {len(reader.fieldnames)}")
            rows.append((f"line {reader.line_num}", raw))
        return list(reader.fieldnames), rows


def _jsonl_rows(path: Path) -> tuple[list[str], list[tuple[str, dict]]]:
    text = path.read_bytes().decode("utf-8", errors="surrogateescape")
    rows = []
    for n, line in enumerate(text.splitlines(), 1):
        if not line.strip():
            continue
        try:
            raw = json.loads(line)
        except json.JSONDecodeError as e:
            raise LayoutError(f"{path}:{n}: not valid JSON ({e.msg} at column {e.colno})") from None
        if not isinstance(raw, dict):
            raise LayoutError(f"{path}:{n}: expected a JSON object per line, got {type(raw).__name__}")
        rows.append((f"line {n}", raw))
    return list(dict.fromkeys(k for _, raw in rows for k in raw)), rows


def _parquet_rows(path: Path) -> tuple[list[str], list[tuple[str, dict]]]:
    try:
        table = pq.read_table(path)
    except (pa.ArrowException, OSError) as e:
        raise LayoutError(f"{path}: not a readable Parquet file ({str(e).splitlines()[0]})") from None
    return table.schema.names, [(f"row {n}", raw) for n, raw in enumerate(table.to_pylist(), 1)]


READERS = {".csv": _csv_rows, ".jsonl": _jsonl_rows, ".parquet": _parquet_rows}


def _columns(path: Path, names: list[str]) -> tuple[dict[str, str], list[str]]:
    """{our name: the manifest's column} and the columns that are not read; LayoutError if a required one is missing."""
    chosen: dict[str, str] = {}
    for name, aliases in ALIASES.items():
        present = [a for a in aliases if a in names]
        if len(present) > 1:
            raise LayoutError(f"{path}: columns {' and '.join(present)} both name the {name}; keep one")
        if present:
            chosen[name] = present[0]
    for need in ("path", "caption"):
        if need not in chosen:
            raise LayoutError(f"{path}: no {need} column (any of {', '.join(ALIASES[need])}); "
                              f"columns: {', '.join(names) or 'none'}")
    chosen.update({o: o for o in OPTIONAL if o in names})
    known = set(chosen.values())
    unknown = [n for n in names if n not in known]
    return chosen, unknown


def _value(raw: dict, column: str | None) -> Any:
    v = raw.get(column) if column else None
    if v is None or (isinstance(v, float) and math.isnan(v)) or (isinstance(v, str) and not v.strip()):
        return None
    return v.strip() if isinstance(v, str) else v


def _number(value: Any, what: str, integer: bool = False) -> float | int | None:
    if value is None:
        return None
    reason = Reason.BAD_CUT if what in CUT_COLUMNS else Reason.MALFORMED_RECORD
    try:
        x = float(value)
    except (TypeError, ValueError):
        raise BadRow(reason, f"{what} {value!r} is not a number") from None
    if not math.isfinite(x) or x < 0 or (integer and x != int(x)):
        raise BadRow(reason, f"{what} {value!r} is not {'a whole number' if integer else 'a number'} >= 0")
    return int(x) if integer else x


def _cut(raw: dict, cols: dict) -> Cut | None:
    seconds = [_number(_value(raw, cols.get(k)), k) for k in ("start", "end")]
    frames = [_number(_value(raw, cols.get(k)), k, integer=True) for k in ("start_frame", "end_frame")]
    if any(v is not None for v in seconds) and any(v is not None for v in frames):
        raise BadRow(Reason.BAD_CUT, "a cut in seconds (start/end) and in frames (start_frame/end_frame): give one")
    (start, end), unit = (seconds, "s") if any(v is not None for v in seconds) else (frames, "frame")
    if start is None and end is None:
        return None
    start, end = start or 0, math.inf if end is None else end
    if start >= end:
        raise BadRow(Reason.BAD_CUT, f"start {start:g} >= end {end:g}")
    return Cut(start, end, unit)


def _resolve(value: str, base: Path) -> Path:
    path = Path(os.path.expanduser(value))
    return path if path.is_absolute() else base / path


def _confined(path: Path, value: str, base: Path) -> None:
    if not path.resolve().is_relative_to(base.resolve()):
        raise BadRow(Reason.OUTSIDE_ROOT, f"{value} leaves {base} (--confine)")


def default_id(path_value: str, cut: Cut | None) -> str:
    """The path's name (made a valid shard member name) and 8 hex digits of a hash of path and cut."""
    stem = re.sub(r"[^A-Za-z0-9_-]+", "-", Path(path_value).stem or "clip").strip("-")[:48] or "clip"
    digest = hashlib.sha256(f"{path_value}|{cut}".encode()).hexdigest()[:8]
    return f"{stem}-{digest}"


def hash_split(clip_id: str, val_fraction: float) -> str:
    """`validation` for a fixed `val_fraction` of ids, `train` for the rest: by hash, not by row order."""
    u = int.from_bytes(hashlib.sha256(f"voltron-split/{clip_id}".encode()).digest()[:8], "big") / 2 ** 64
    return "validation" if u < val_fraction else "train"


def _record(row: int, where: str, raw: dict, cols: dict, base: Path, val_fraction: float, confine: bool,
            max_chars: int) -> Record:
    rec = Record(row, "", "", where=where)
    path_value, given = _value(raw, cols["path"]), _value(raw, cols.get("id"))
    rec.id = str(given) if given is not None else (default_id(str(path_value), None) if path_value else "")
    rec.path = _resolve(str(path_value), base) if path_value is not None else None   # a reject keeps its path
    try:
        cut = _cut(raw, cols)
        if given is None and path_value and cut is not None:
            rec.id = default_id(str(path_value), cut)
        split = _value(raw, cols.get("split"))
        rec.split = str(split) if split is not None else hash_split(rec.id, val_fraction)
        if path_value is None:
            raise BadRow(Reason.MALFORMED_RECORD, "the row has no path")
        if given is not None and not ID_RE.match(rec.id):
            raise BadRow(Reason.INVALID_ID, f"id {rec.id!r}")
        if rec.split not in SPLITS:
            raise BadRow(Reason.INVALID_SPLIT, f"split {rec.split!r}; choose from {', '.join(SPLITS)}")
        rec.cut = cut
        if confine:
            _confined(rec.path, str(path_value), base)
        fps = _number(_value(raw, cols.get("fps")), "fps")
        if fps == 0:
            raise BadRow(Reason.MALFORMED_RECORD, "fps 0")
        rec.fps = fps
        rec.listed_frames = _number(_value(raw, cols.get("n_frames")), cols.get("n_frames", "n_frames"), integer=True)
        caption = _value(raw, cols["caption"])
        if rec.split != "test" or caption is not None:
            if problem := caption_problem(caption, max_chars):
                raise BadRow(*problem)
            rec.label = caption.strip()
    except BadRow as e:
        rec.reason, rec.message = e.reason, f"{where}: {e}"
    return rec


def read_manifest(layout: Layout, splits: tuple[str, ...] = ("train", "validation"),
                  val_fraction: float = VAL_FRACTION, confine: bool = False,
                  max_caption_chars: int = MAX_CAPTION_CHARS) -> Listing:
    """The manifest's rows of `splits` as records in file order (rows of other splits are counted, not listed)."""
    path = layout.manifest
    if not 0 <= val_fraction < 1:
        raise LayoutError(f"val_fraction must be in [0, 1), got {val_fraction}")
    names, rows = READERS[path.suffix.lower()](path)
    cols, unknown = _columns(path, names)
    records, skipped = [], {}
    for where, raw in rows:
        rec = _record(len(records), where, raw, cols, layout.root, val_fraction, confine, max_caption_chars)
        if rec.reason is None and rec.split not in splits:
            skipped[rec.split] = skipped.get(rec.split, 0) + 1
            continue
        records.append(rec)
    notes = [f"  not read: column(s) {', '.join(unknown)}"] if unknown else []
    notes += [f"  not ingested: {n} row(s) of split {s} (--splits {','.join(splits)})" for s, n in sorted(skipped.items())]
    return Listing(mark_duplicates(records), notes)
