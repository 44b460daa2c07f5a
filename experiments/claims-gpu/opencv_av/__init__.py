"""The part of PyAV's API that `pipeline/video.py` and `pipeline/frames.py` use, over OpenCV's FFmpeg;
named so that it is never imported as `av`: `VOLTRON_PYAV=opencv_av` makes `pipeline/video.py` use it.

Only for `experiments/claims-gpu/run.sh`: the GPU machine has OpenCV but not PyAV (36.6 MB, past what
can travel), so the decode stage reads the clips through `cv2.VideoCapture` there. Frames come out as
BGR (`format.name == "bgr24"`), so `pipeline.frames.centre_square_bgr` takes its swscale branch: the
pixels can differ by a rounding step from the CPU run's I420 conversion (tests/test_claims_gpu.py
measures it). Damage is reported the way PyAV would: a clip OpenCV cannot open raises `error.FFmpegError`,
and fewer frames than the container declares shows up as a short decoded duration.
"""
from __future__ import annotations

from fractions import Fraction
from types import SimpleNamespace

import cv2
import numpy as np

from . import error, logging  # noqa: F401  (av.error, av.logging)

time_base = 1_000_000            # av.time_base: container durations are in microseconds
__version__ = "0+opencv-shim"


class VideoFrame:
    """One decoded frame: BGR pixels, pts in milliseconds."""

    def __init__(self, bgr: np.ndarray, pts: int, duration: int):
        self._bgr = bgr
        self.height, self.width = bgr.shape[:2]
        self.format = SimpleNamespace(name="bgr24")
        self.pts, self.duration, self.time_base = pts, duration, Fraction(1, 1000)

    def to_ndarray(self, format: str = "bgr24") -> np.ndarray:
        if format == "bgr24":
            return self._bgr
        if format == "rgb24":
            return np.ascontiguousarray(self._bgr[..., ::-1])
        raise ValueError(f"the OpenCV shim gives bgr24 or rgb24 frames, not {format!r}")


class _Stream:
    def __init__(self, cap: cv2.VideoCapture):
        fourcc = int(cap.get(cv2.CAP_PROP_FOURCC))
        name = "".join(chr((fourcc >> 8 * i) & 0xFF) for i in range(4)).strip("\x00 ").lower() or "unknown"
        self.codec_context = SimpleNamespace(name={"vp80": "vp8", "vp90": "vp9"}.get(name, name), thread_count=1,
                                             width=int(cap.get(cv2.CAP_PROP_FRAME_WIDTH)),
                                             height=int(cap.get(cv2.CAP_PROP_FRAME_HEIGHT)))
        fps = cap.get(cv2.CAP_PROP_FPS)
        self.average_rate = Fraction(fps).limit_denominator(1001) if fps > 0 else None
        self.guessed_rate = self.average_rate
        self.thread_type = "NONE"
        self.frames = int(cap.get(cv2.CAP_PROP_FRAME_COUNT))


class InputContainer:
    def __init__(self, path: str):
        self._cap = cv2.VideoCapture(path, cv2.CAP_FFMPEG)
        if not self._cap.isOpened():
            raise error.FFmpegError(f"OpenCV's FFmpeg cannot open {path}")
        stream = _Stream(self._cap)
        self.streams = SimpleNamespace(video=[stream] if stream.codec_context.width > 0 else [])
        rate = stream.average_rate
        self.duration = int(round(stream.frames / rate * time_base)) if rate and stream.frames > 0 else None

    def decode(self, stream: _Stream):
        rate = stream.average_rate
        step = int(round(1000 / rate)) if rate else 0
        while True:
            ok, bgr = self._cap.read()
            if not ok:
                return
            pts = int(round(self._cap.get(cv2.CAP_PROP_POS_MSEC)))
            yield VideoFrame(bgr, pts, step)

    def close(self) -> None:
        self._cap.release()


def open(path: str, metadata_errors: str = "strict") -> InputContainer:  # noqa: A001  (av.open)
    return InputContainer(str(path))


container = SimpleNamespace(InputContainer=InputContainer)
video = SimpleNamespace(plane=SimpleNamespace(VideoPlane=object))
