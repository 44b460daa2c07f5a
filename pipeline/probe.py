"""Probing one clip for the ingest manifest: file checks, a full decode, and the content hash.

A clip is a video file or a folder of numbered frames (pipeline/source.py), optionally cut to one span;
`first_frame` and `n_frames` are the cut's frames in the source. A cut clip is decoded only to its end.
"""
from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

from .frame_folder import folder_digest, frame_files
from .io import sha256_file
from .reasons import Reason
from .source import Cut, frame_seconds, source_frames
from .video import VideoError


@dataclass(frozen=True)
class Probe:
    n_frames: int
    fps: float | None
    width: int
    height: int
    duration_s: float | None
    codec: str
    size_bytes: int
    sha256: str
    first_frame: int = 0


def _size_and_hash(path: Path) -> tuple[int, str]:
    if path.is_dir():
        return folder_digest(frame_files(path))
    if not path.is_file():
        raise VideoError(Reason.MISSING_FILE, f"{path} not found")
    size = path.stat().st_size
    if size == 0:
        raise VideoError(Reason.EMPTY_FILE, f"{path} has zero bytes")
    return size, None


def probe(path: Path, min_frames: int, cut: Cut | None = None, fps: float | None = None,
          listed: int | None = None) -> Probe:
    """Decode `path` (frames are not converted, so this is cheap) or raise VideoError. `fps`: a frame
    folder's rate (the manifest's); `listed`: the frame count the manifest lists (R3M's `len`), of which
    the source must hold at least that many; the clip is then its first `listed` frames."""
    size, digest = _size_and_hash(path)
    if cut is None and listed is not None:
        cut = Cut(0, listed, "frame")
    n, first, info, total = 0, None, None, 0
    for i, (info, frame) in enumerate(source_frames(path, fps=fps)):
        total = i + 1
        if cut is None:
            n += 1
            continue
        inside = cut.holds(i, frame_seconds(frame, i, info.fps))
        if inside is None:
            raise VideoError(Reason.BAD_CUT, f"cut {cut} of {path}: a frame folder needs its fps for a cut in seconds")
        if inside:
            first, n = (i if first is None else first), n + 1
        elif first is not None:
            break                         # past the cut: the rest is never decoded
    if info is None:
        raise VideoError(Reason.NOT_VIDEO, f"{path}: no decodable frames")
    if listed is not None and n < listed:
        raise VideoError(Reason.TRUNCATED, f"{path}: the manifest lists {listed} frames, it holds {total}")
    if cut is not None and n == 0:
        raise VideoError(Reason.BAD_CUT, f"cut {cut} holds no frame of {path} ({total} frames)")
    if n < min_frames:
        raise VideoError(Reason.TOO_FEW_FRAMES, f"{n} frames < min_frames {min_frames}")
    if path.is_dir():                     # a folder's clock is the manifest's fps, if it gives one
        rate, duration = (info.fps or None), (n / info.fps if info.fps else None)
    else:
        rate, duration = info.fps, (n / info.fps if info.fps else 0.0)
    return Probe(n, rate, info.width, info.height, duration, info.codec, size, digest or sha256_file(path), first or 0)
