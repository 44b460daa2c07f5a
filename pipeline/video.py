"""Opening and decoding one video with PyAV, with FFmpeg's own error reports turned into failures.

FFmpeg decodes a truncated or damaged WebM without raising: it logs "File ended prematurely" or
"Invalid track number" and stops early. We capture FFmpeg's error-level log lines and compare the
decoded duration with the container's declared duration, so such clips are caught, not half-used.

`$VOLTRON_PYAV` names another module with the part of PyAV's API used here (default `av`, PyAV
itself): the GPU experiment decodes through OpenCV with `experiments/claims-gpu/opencv_av`, which is
never importable as `av`.
"""
from __future__ import annotations

import contextlib
import importlib
import os
from dataclasses import dataclass
from pathlib import Path
from typing import Iterator

from .reasons import Reason

av = importlib.import_module(os.environ.get("VOLTRON_PYAV", "av"))
importlib.import_module(av.__name__ + ".logging")
av.logging.set_level(av.logging.ERROR)   # keep FFmpeg's error lines so Capture() can see them
av.logging.set_skip_repeated(False)      # ...every time, not only the first time a message repeats


class VideoError(Exception):
    def __init__(self, reason: Reason, message: str):
        super().__init__(message)
        self.reason = reason


@dataclass(frozen=True)
class StreamInfo:
    codec: str
    width: int
    height: int
    fps: float
    declared_duration_s: float | None


@contextlib.contextmanager
def open_video(path: Path, threads: int = 1) -> Iterator[tuple[av.container.InputContainer, StreamInfo]]:
    try:
        container = av.open(str(path), metadata_errors="ignore")
    except (av.error.FFmpegError, ValueError) as e:
        raise VideoError(Reason.NOT_VIDEO, f"FFmpeg cannot open it: {e}") from None
    try:
        if not container.streams.video:
            raise VideoError(Reason.NOT_VIDEO, "container has no video stream")
        stream = container.streams.video[0]
        stream.thread_type = "SLICE" if threads > 1 else "NONE"
        stream.codec_context.thread_count = threads
        rate = stream.average_rate or stream.guessed_rate
        declared = container.duration / av.time_base if container.duration else None
        info = StreamInfo(stream.codec_context.name, stream.codec_context.width, stream.codec_context.height,
                          float(rate) if rate else 0.0, declared)
        yield container, info
    finally:
        container.close()


def iter_frames(path: Path, threads: int = 1) -> Iterator[tuple[StreamInfo, av.VideoFrame]]:
    """Yield (info, frame) for every frame; raise VideoError if FFmpeg reports damage or stops early."""
    with av.logging.Capture() as logs, open_video(path, threads) as (container, info):
        stream = container.streams.video[0]
        last = None
        try:
            for last in container.decode(stream):
                yield info, last
        except av.error.FFmpegError as e:
            raise VideoError(Reason.CORRUPT_STREAM, f"decoder error: {e}") from None
        end = 0.0
        if last is not None and last.pts is not None and last.time_base is not None:
            end = float((last.pts + (last.duration or 0)) * last.time_base)
        errors = list(dict.fromkeys(msg.strip() for level, _, msg in logs if level <= av.logging.ERROR))
        damage = [m for m in errors if "prematurely" not in m]
        if damage:
            raise VideoError(Reason.CORRUPT_STREAM, "FFmpeg: " + "; ".join(damage)[:300])
        if info.declared_duration_s and info.fps:
            missing = (info.declared_duration_s - end) * info.fps
            if missing > 1.5:
                raise VideoError(Reason.TRUNCATED, f"decoded {end:.3f}s of a declared "
                                                   f"{info.declared_duration_s:.3f}s ({missing:.0f} frames short)")
        if errors:
            raise VideoError(Reason.TRUNCATED, "FFmpeg: " + "; ".join(errors)[:300])
