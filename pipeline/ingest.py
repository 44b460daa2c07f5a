"""Ingest: read the label files (or a generic manifest), probe every listed clip, and split the listing
into accepted clips (`clips.parquet`) and rejects with a reason (`rejects.parquet`). Nothing is dropped
silently: listed = accepted + rejected, checked and printed.

A generic manifest's clips.parquet has one more column, `first_frame` (where a cut clip starts in its
source), so a Sth-Sth manifest keeps its bytes.
"""
from __future__ import annotations

from collections import Counter
from dataclasses import dataclass
from functools import partial
from pathlib import Path

import pyarrow as pa

from . import layout as L
from .errors import StrictError  # noqa: F401  (re-exported: `from pipeline.ingest import StrictError`)
from .io import sha256_file, write_parquet
from .manifest import CLIPS, CLIPS_CUT, REJECTS, clips_path, parts_dir, rejects_path
from .manifest_layout import VAL_FRACTION, Listing, read_manifest
from .parts import Part, gather, parallel_map, run_key
from .progress import progress
from .probe import probe
from .video import VideoError


@dataclass(frozen=True)
class IngestResult:
    listed: int
    accepted: int
    rejected: int
    reasons: dict[str, int]
    complete: bool = True      # False for a --part run whose siblings have not all finished


def _listed_path(path: Path, root: Path) -> str:
    """`path` relative to the root when inside it (as stored in the manifests), else as given."""
    return str(path.relative_to(root)) if path.is_relative_to(root) else str(path)


def _probe_record(rec: L.Record, root: Path, video_dir: Path | None, min_frames: int) -> dict:
    """`video_dir`: a Sth-Sth layout's video folder (None: a generic manifest, whose records carry paths)."""
    path = rec.path if video_dir is None else video_dir / f"{rec.id}.webm"
    row = {"row": rec.row, "id": rec.id, "split": rec.split,
           "path": _listed_path(path, root) if path is not None and (rec.id or rec.path) else ""}
    if rec.reason is None:
        try:
            p = probe(path, min_frames, rec.cut, rec.fps, rec.listed_frames)
        except VideoError as e:
            rec.reason, rec.message = e.reason, (f"{rec.where}: {e}" if rec.where else str(e))
        else:
            row.update(label=rec.label, template=rec.template, placeholders=rec.placeholders,
                       class_id=rec.class_id, n_frames=p.n_frames, fps=p.fps, width=p.width, height=p.height,
                       duration_s=p.duration_s, codec=p.codec, size_bytes=p.size_bytes, sha256=p.sha256)
            if video_dir is None:
                row["first_frame"] = p.first_frame
            return row
    row.update(stage="ingest", reason=rec.reason.value, message=rec.message)
    return row


def _tables(rows: list[dict], schema: pa.Schema) -> tuple[pa.Table, pa.Table]:
    rows = sorted(rows, key=lambda r: r["row"])
    acc = [r for r in rows if "reason" not in r]
    rej = [r for r in rows if "reason" in r]
    return pa.Table.from_pylist(acc, schema=schema), pa.Table.from_pylist(rej, schema=REJECTS)


def listing(lay: L.Layout, splits: tuple[str, ...], val_fraction: float = VAL_FRACTION, confine: bool = False,
            max_caption_chars: int = L.MAX_CAPTION_CHARS) -> Listing:
    """Every record the layout lists for `splits`, label- and row-level rejects marked."""
    if lay.kind == "manifest":
        return read_manifest(lay, splits, val_fraction, confine, max_caption_chars)
    return Listing(L.read_records(lay, splits, max_caption_chars))


def ingest(root: Path, manifests: Path, splits: tuple[str, ...] = ("train", "validation"),
           min_frames: int = 5, workers: int = 1, part: Part = Part(), strict: bool = False,
           val_fraction: float = VAL_FRACTION, confine: bool = False,
           max_caption_chars: int = L.MAX_CAPTION_CHARS) -> IngestResult:
    root, manifests = Path(root), Path(manifests)
    if min_frames < 1:
        raise ValueError(f"min_frames must be >= 1, got {min_frames}")
    if max_caption_chars < 1:
        raise ValueError(f"max_caption_chars must be >= 1, got {max_caption_chars}")
    lay = L.detect(root)
    listed = listing(lay, splits, val_fraction, confine, max_caption_chars)
    records = listed.records
    mine = part.select(records)
    fn = partial(_probe_record, root=lay.root, video_dir=None if lay.kind == "manifest" else lay.video_dir,
                 min_frames=min_frames)
    desc = "ingest" + ("" if part.whole else f" {part.tag}")
    rows = list(progress(parallel_map(fn, mine, workers, chunksize=8), len(mine), desc, "clip"))
    clips, rejects = _tables(rows, CLIPS_CUT if lay.kind == "manifest" else CLIPS)
    if not part.whole:
        # not the root's path: nodes may mount the dataset elsewhere; its split files identify it
        key = run_key(lay.video_dir.name, splits, min_frames, *(sha256_file(p) for p in lay.split_files.values()),
                      sha256_file(lay.templates_file) if lay.templates_file else None,
                      *((sha256_file(lay.manifest), val_fraction, confine) if lay.manifest else ()),
                      *((max_caption_chars,) if max_caption_chars != L.MAX_CAPTION_CHARS else ()))
        merged = gather(parts_dir(manifests, "ingest") / key, part, {"clips": clips, "rejects": rejects})
        if merged is None:
            print(f"ingest {part.tag}: {len(mine)} clips probed; waiting for the other parts")
            return IngestResult(len(mine), 0, 0, {}, complete=False)
        clips, rejects = merged["clips"], merged["rejects"]
    if clips.num_rows + rejects.num_rows != len(records):
        raise AssertionError(f"listed {len(records)} != accepted {clips.num_rows} + rejected {rejects.num_rows}")
    write_parquet(rejects_path(manifests), rejects)
    write_parquet(clips_path(manifests), clips)
    reasons = dict(sorted(Counter(rejects.column("reason").to_pylist()).items()))
    result = IngestResult(len(records), clips.num_rows, rejects.num_rows, reasons)
    print(summary(result, lay, listed.notes, rejects.to_pylist()))
    if strict and result.rejected:
        raise StrictError(f"--strict: {result.rejected} clip(s) rejected, see {rejects_path(manifests)}")
    return result


SHOWN_REJECTS = 20     # rejects named one per line in the summary; all of them are in rejects.parquet


def summary(r: IngestResult, lay: L.Layout, notes: list[str] = (), rejects: list[dict] = ()) -> str:
    lines = [f"ingest ({lay.kind} layout, {lay.manifest or lay.root}): listed {r.listed} = accepted {r.accepted} "
             f"+ rejected {r.rejected}"]
    lines += [f"  {reason:>20}: {n}" for reason, n in r.reasons.items()]
    lines += [f"  rejected {x['id'] or '(no id)'} ({x['path'] or 'no path'}): {x['reason']}: {x['message']}"
              for x in rejects[:SHOWN_REJECTS]]
    if len(rejects) > SHOWN_REJECTS:
        lines.append(f"  ... and {len(rejects) - SHOWN_REJECTS} more rejects: python -m pipeline sql "
                     f"--manifests MANIFESTS \"SELECT * FROM rejects\"")
    return "\n".join([*lines, *notes])
