"""Where a clip's frames come from: a video file any container PyAV reads (webm, mp4, mkv, mov, avi), or a
folder of numbered frames (pipeline/frame_folder.py), optionally cut to one span.

A cut is `[start, end)` in seconds (a frame's presentation time; a folder's times are i / fps) or in frame
numbers (0-based positions in the source): ingest resolves it once to (first frame, frame count), which
decode reads back, so both stages agree on the frames whatever the unit was.
"""
from __future__ import annotations

from dataclasses import dataclass
from itertools import islice
from pathlib import Path
from typing import Iterator

from .frame_folder import folder_frames
from .video import StreamInfo, iter_frames

@dataclass(frozen=True)
class Cut:
    start: float
    end: float
    unit: str = "s"       # "s": seconds; "frame": frame numbers

    def holds(self, index: int, seconds: float | None) -> bool | None:
        """Whether the frame is in the cut; None when its time is unknown (a folder without fps)."""
        value = index if self.unit == "frame" else seconds
        return None if value is None else self.start <= value < self.end

    def __str__(self) -> str:
        return f"[{self.start:g}, {self.end:g}) {'s' if self.unit == 's' else 'frames'}"


def source_frames(path: Path, threads: int = 1, fps: float | None = None) -> Iterator[tuple[StreamInfo, object]]:
    """Every frame of the video or frame folder at `path`, as (info, av.VideoFrame)."""
    return folder_frames(path, fps) if path.is_dir() else iter_frames(path, threads)


def frame_seconds(frame, index: int, fps: float) -> float | None:
    """A frame's presentation time: its timestamp if it has one, else index / fps (None without either)."""
    if getattr(frame, "pts", None) is not None and getattr(frame, "time_base", None) is not None:
        return float(frame.pts * frame.time_base)
    return index / fps if fps else None


def clip_frames(path: Path, first: int, count: int, threads: int = 1,
                fps: float | None = None) -> Iterator[tuple[StreamInfo, object]]:
    """The `count` frames from frame `first` on: the clip ingest accepted."""
    return islice(source_frames(path, threads, fps), first, first + count)
