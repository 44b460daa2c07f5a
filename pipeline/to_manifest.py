"""A Sth-Sth folder as a generic manifest (`python -m pipeline to-manifest`): one CSV row per listed clip
(`path, caption, id, split`, paths relative to the CSV's folder), so the embedded sample can show the
generic route end to end (docs/data.md) and ingesting either gives the same clips.

Every listed record with an id is written; one whose caption the layout rejected is written without a
caption, so ingest rejects it too. Entries without an id (no path can be built) are left out.
"""
from __future__ import annotations

import csv
import io
import os
from pathlib import Path

from . import layout as L
from .io import write_bytes


def to_manifest(root: Path, out: Path, splits: tuple[str, ...] = ("train", "validation")) -> int:
    lay = L.detect(root)
    if lay.kind == "manifest":
        raise L.LayoutError(f"{root} is already a generic manifest ({lay.manifest})")
    if out.suffix.lower() != ".csv":
        raise ValueError(f"--out {out}: to-manifest writes a .csv")
    records = [r for r in L.read_records(lay, splits) if r.id]
    base = out.resolve().parent
    buf = io.StringIO()
    w = csv.writer(buf, lineterminator="\n")
    w.writerow(["path", "caption", "id", "split"])
    for r in records:
        path = Path(os.path.relpath(lay.video_path(r.id).resolve(), base))
        w.writerow([path.as_posix(), r.label or "", r.id, r.split])
    write_bytes(out, buf.getvalue().encode("utf-8", errors="surrogateescape"))
    return len(records)
