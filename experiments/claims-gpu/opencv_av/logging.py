"""av.logging: levels and a Capture that records nothing (OpenCV keeps FFmpeg's log to itself)."""
from __future__ import annotations

import contextlib

ERROR = 16            # FFmpeg's AV_LOG_ERROR


def set_level(level: int) -> None:
    pass


def set_skip_repeated(skip: bool) -> None:
    pass


@contextlib.contextmanager
def Capture():        # noqa: N802  (av.logging.Capture)
    yield []
