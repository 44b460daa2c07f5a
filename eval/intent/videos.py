"""A folder of real videos to score (WHiRL-style): ``<name>.mp4|.webm`` plus ``<name>.txt``.

The text file has one utterance per line, the first the true one (blank lines are skipped). There is
no progress ground truth, so these only get curves (and, given distractors, whether the true
utterance ends on top). Frames are decoded through `pipeline.video.iter_frames`, which turns
FFmpeg's silent half-decoding of a truncated or damaged file into a `VideoError` (reported here as a
one-line `DataError` naming the file), `max_frames` of them evenly spaced from the first to the
last, scaled to a short side of `short_side` (the scorers resize again for their model).
"""
from __future__ import annotations

import os
from pathlib import Path

import numpy as np

from eval.images import DataError
from pipeline.video import VideoError, iter_frames

from .episodes import Episode

SUFFIXES = (".mp4", ".webm")


def load_videos(folder: str | os.PathLike, max_frames: int = 32, short_side: int = 224) -> list[Episode]:
    folder = Path(folder)
    if not folder.is_dir():
        raise DataError(f"{folder}: not a folder")
    files = sorted(p for p in folder.iterdir() if p.suffix.lower() in SUFFIXES)
    if not files:
        raise DataError(f"{folder}: no {' or '.join(SUFFIXES)} videos")
    stems = [p.stem for p in files]
    if len(set(stems)) < len(stems):
        raise DataError(f"{folder}: two videos share a name: {sorted({s for s in stems if stems.count(s) > 1})}")
    out = []
    for i, path in enumerate(files):
        text = path.with_suffix(".txt")
        if not text.is_file():
            raise DataError(f"{path}: missing {text.name} (one utterance per line, the true one first)")
        utterances = [line.strip() for line in text.read_text(encoding="utf-8").splitlines() if line.strip()]
        if not utterances:
            raise DataError(f"{text}: no utterances")
        out.append(Episode(path.stem, decode_frames(path, max_frames, short_side), utterances, 0, i))
    return out


def decode_frames(path: Path, max_frames: int, short_side: int) -> np.ndarray:
    """[T, 3, H, W] uint8: `max_frames` frames evenly spaced over the video (all, if it has fewer).

    Two passes: the first counts the frames (and checks the whole file decodes), the second keeps
    the chosen ones."""
    if max_frames < 2:
        raise ValueError(f"max_frames (--video-frames) must be >= 2, got {max_frames}")
    try:
        n = sum(1 for _ in iter_frames(path))
        keep = set(np.linspace(0, n - 1, min(n, max_frames)).round().astype(int).tolist())
        frames = []
        for t, (_, frame) in enumerate(iter_frames(path)):
            if t in keep:
                s = short_side / min(frame.width, frame.height)
                frames.append(frame.reformat(width=max(1, round(frame.width * s)),
                                             height=max(1, round(frame.height * s)),
                                             format="rgb24").to_ndarray().transpose(2, 0, 1))
    except VideoError as e:
        raise DataError(f"{path}: cannot decode ({e.reason.value}: {e})") from None
    if len(frames) < 2:
        raise DataError(f"{path}: {len(frames)} frame(s); a score curve needs >= 2")
    return np.stack(frames)
