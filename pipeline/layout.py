"""Reading a dataset root into one list of clip records: the two on-disk layouts of
Something-Something-v2, or a generic manifest of one's own clips (pipeline/manifest_layout.py).

20BN release (what the dataset download unpacks to)::

    ROOT/something-something-v2-labels.json      {"Opening something": "0", ...}
    ROOT/something-something-v2-{train,validation}.json   [{id, label, template, placeholders}]
    ROOT/something-something-v2-test.json        [{id}]
    ROOT/20bn-something-something-v2/<id>.webm

(the label files may also sit in ROOT/labels/). The reference code's layout::

    ROOT/labels/{train,validation}.json  (and optionally labels.json, test.json)
    ROOT/videos/<id>.webm

A generic manifest is a CSV, JSONL or Parquet file (`ROOT` itself, or `ROOT/manifest.{csv,jsonl,parquet}`)
with one row per clip (`path`, `caption`, ...); paths resolve against the manifest's folder.

Records keep their listing order (split order, then file order): that order is the canonical order
of every later stage.
"""
from __future__ import annotations

import json
import re
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from .errors import LayoutError  # noqa: F401  (re-exported: `pipeline.layout.LayoutError`)
from .reasons import Reason

SPLITS = ("train", "validation", "test")
ID_RE = re.compile(r"^[A-Za-z0-9_-]{1,64}$")
_SLOT_RE = re.compile(r"\[(.*?)\]")
_CONTROL_RE = re.compile(r"[\x00-\x08\x0b-\x1f\x7f]")
MAX_CAPTION_CHARS = 512          # longer is a paragraph or a path in the caption column, not a caption


MANIFEST_SUFFIXES = (".csv", ".jsonl", ".parquet")


@dataclass(frozen=True)
class Layout:
    kind: str                      # "20bn", "reference" or "manifest"
    root: Path                     # the folder clip paths are relative to
    video_dir: Path
    split_files: dict[str, Path]   # split -> label list file (only the splits present)
    templates_file: Path | None
    manifest: Path | None = None   # the generic manifest file

    def video_path(self, clip_id: str) -> Path:
        return self.video_dir / f"{clip_id}.webm"


@dataclass
class Record:
    row: int                       # position in the listing (canonical order)
    id: str
    split: str
    label: str | None = None
    template: str | None = None
    placeholders: list[str] = field(default_factory=list)
    class_id: int | None = None
    reason: Reason | None = None   # set when the record is rejected before probing
    message: str = ""
    path: Path | None = None       # generic manifests: the video or frame folder (else video_dir/<id>.webm)
    cut: object | None = None      # generic manifests: a `pipeline.source.Cut`
    fps: float | None = None       # generic manifests: a frame folder's rate
    listed_frames: int | None = None   # generic manifests: R3M's `len`, LIV's `num_frames`
    where: str = ""                # generic manifests: "line N" (or "row N"), which reject messages name


def manifest_file(root: Path) -> Path | None:
    """The generic manifest `root` names: the file itself, or the one manifest.* in the folder."""
    if root.is_file():
        if root.suffix.lower() not in MANIFEST_SUFFIXES:
            raise LayoutError(f"{root}: a manifest must be one of {', '.join(MANIFEST_SUFFIXES)}")
        return root
    found = [root / f"manifest{s}" for s in MANIFEST_SUFFIXES if (root / f"manifest{s}").is_file()]
    if len(found) > 1:
        raise LayoutError(f"{root} holds {' and '.join(p.name for p in found)}: keep one manifest")
    return found[0] if found else None


def clip_root(root: str | Path) -> Path:
    """The folder the clips' manifest paths are relative to: `root`, or a manifest file's folder."""
    root = Path(root)
    return root.parent if root.is_file() else root


def detect(root: str | Path) -> Layout:
    root = Path(root)
    if not root.exists():
        raise LayoutError(f"dataset root {root} does not exist")
    if (manifest := manifest_file(root)) is not None:
        return Layout("manifest", manifest.parent, manifest.parent, {}, None, manifest)
    for labels_dir in (root, root / "labels"):
        files = {s: labels_dir / f"something-something-v2-{s}.json" for s in SPLITS}
        if any(p.is_file() for p in files.values()):
            tmpl = labels_dir / "something-something-v2-labels.json"
            return Layout("20bn", root, root / "20bn-something-something-v2",
                          {s: p for s, p in files.items() if p.is_file()}, tmpl if tmpl.is_file() else None)
    files = {s: root / "labels" / f"{s}.json" for s in SPLITS}
    if any(p.is_file() for p in files.values()):
        tmpl = root / "labels" / "labels.json"
        return Layout("reference", root, root / "videos",
                      {s: p for s, p in files.items() if p.is_file()}, tmpl if tmpl.is_file() else None)
    raise LayoutError(
        f"{root} holds no known layout: expected something-something-v2-train.json (20BN release), "
        f"labels/train.json (reference layout) or manifest.csv|jsonl|parquet (a generic manifest)")


def normalise_template(template: str) -> str:
    """'Putting [something] into [something]' -> 'Putting something into something' (labels.json keys)."""
    return _SLOT_RE.sub(r"\1", template).strip()


def _load_json(path: Path) -> Any:
    # surrogateescape keeps invalid UTF-8 bytes inside strings, so one bad caption rejects one clip
    text = path.read_bytes().decode("utf-8", errors="surrogateescape")
    try:
        return json.loads(text)
    except json.JSONDecodeError as e:
        raise LayoutError(f"{path}: not valid JSON ({e})") from None


def load_templates(layout: Layout) -> dict[str, int] | None:
    if layout.templates_file is None:
        return None
    data = _load_json(layout.templates_file)
    if not isinstance(data, dict):
        raise LayoutError(f"{layout.templates_file}: expected an object mapping template -> class id")
    try:
        return {normalise_template(str(k)): int(v) for k, v in data.items()}
    except (TypeError, ValueError) as e:
        raise LayoutError(f"{layout.templates_file}: class ids must be integers ({e})") from None


def caption_problem(label: Any, max_chars: int = MAX_CAPTION_CHARS) -> tuple[Reason, str] | None:
    if not isinstance(label, str) or not label.strip():
        return Reason.EMPTY_CAPTION, f"caption is {label!r}"
    if len(label.strip()) > max_chars:
        return Reason.CAPTION_TOO_LONG, f"caption has {len(label.strip())} characters > max_caption_chars {max_chars}"
    try:
        label.encode("utf-8")
    except UnicodeEncodeError:
        return Reason.UNDECODABLE_CAPTION, f"caption has bytes that are not UTF-8: {label!r}"
    if "\ufffd" in label or _CONTROL_RE.search(label):
        return Reason.UNDECODABLE_CAPTION, f"caption has replacement or control characters: {label!r}"
    return None


def _record(row: int, split: str, raw: Any, templates: dict[str, int] | None, max_chars: int) -> Record:
    if not isinstance(raw, dict) or "id" not in raw:
        return Record(row, "", split, reason=Reason.MALFORMED_RECORD, message=f"entry {raw!r:.80}")
    clip_id = str(raw["id"])
    rec = Record(row, clip_id, split)
    if not ID_RE.match(clip_id):
        rec.reason, rec.message = Reason.INVALID_ID, f"id {clip_id!r}"
        return rec
    if split == "test":        # the test split is released without captions
        return rec
    problem = caption_problem(raw.get("label"), max_chars)
    if problem:
        rec.reason, rec.message = problem
        return rec
    rec.label = raw["label"].strip()
    tmpl, ph = raw.get("template"), raw.get("placeholders", [])
    rec.template = tmpl if isinstance(tmpl, str) else None
    rec.placeholders = [str(p) for p in ph] if isinstance(ph, list) else []
    if templates is not None:
        if rec.template is None:
            rec.reason, rec.message = Reason.UNKNOWN_TEMPLATE, "record has no template"
        elif (cid := templates.get(normalise_template(rec.template))) is None:
            rec.reason, rec.message = Reason.UNKNOWN_TEMPLATE, f"template {rec.template!r} not in labels file"
        else:
            rec.class_id = cid
    return rec


def mark_duplicates(records: list[Record]) -> list[Record]:
    """Reject every later record of an id listed before (the first is kept)."""
    seen: dict[str, int] = {}
    for rec in records:
        if rec.reason is None and rec.id in seen:
            rec.reason, rec.message = Reason.DUPLICATE_ID, f"first listed at row {seen[rec.id]}"
        elif rec.id and rec.id not in seen:
            seen[rec.id] = rec.row
    return records


def read_records(layout: Layout, splits: tuple[str, ...] = ("train", "validation"),
                 max_caption_chars: int = MAX_CAPTION_CHARS) -> list[Record]:
    """All records of `splits` in listing order, with label-level rejects (and duplicates) marked."""
    unknown = set(splits) - set(SPLITS)
    if unknown:
        raise LayoutError(f"unknown split(s) {sorted(unknown)}; choose from {SPLITS}")
    missing = [s for s in splits if s not in layout.split_files]
    if missing:
        raise LayoutError(f"{layout.root} ({layout.kind} layout) has no label file for split(s) {missing}")
    templates = load_templates(layout)
    records: list[Record] = []
    for split in splits:
        data = _load_json(layout.split_files[split])
        if not isinstance(data, list):
            raise LayoutError(f"{layout.split_files[split]}: expected a JSON list of clip entries")
        records += [_record(len(records) + k, split, raw, templates, max_caption_chars) for k, raw in enumerate(data)]
    return mark_duplicates(records)
