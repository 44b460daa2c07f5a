"""Atomic, byte-reproducible output files: VP9 WebM videos and JSON listings.

Each file is written atomically (`pipeline.io`), so an interrupted run never leaves a half-written
file under a final name. Videos are encoded with
single-threaded libvpx in realtime mode (fast, and deterministic) and muxed with ``+bitexact``, which
drops the random Matroska track/segment UIDs, so the same frames always give the same bytes.
"""
from __future__ import annotations

from pathlib import Path
from typing import Sequence

import av
import numpy as np

from ..io import atomic_output

FPS = 12
VP9_OPTIONS = {
    "deadline": "realtime", "cpu-used": "8", "threads": "1", "row-mt": "0", "lag-in-frames": "0",
    "auto-alt-ref": "0", "crf": "32", "b": "0", "g": "120", "flags": "+bitexact",
}


def write_webm(path: Path, frames: Sequence[np.ndarray], fps: int = FPS) -> None:
    """Encode RGB uint8 frames (all the same size) as VP9/yuv420p WebM at `fps`."""
    height, width, _ = frames[0].shape
    with atomic_output(path) as tmp:
        with av.open(str(tmp), "w", format="webm", options={"fflags": "+bitexact"}) as container:
            stream = container.add_stream("libvpx-vp9", rate=fps)
            stream.width, stream.height, stream.pix_fmt = width, height, "yuv420p"
            stream.codec_context.thread_count = 1
            stream.codec_context.options = dict(VP9_OPTIONS)
            for i, rgb in enumerate(frames):
                frame = av.VideoFrame.from_ndarray(rgb, format="rgb24")
                frame.pts = i
                container.mux(stream.encode(frame))
            container.mux(stream.encode(None))

