"""File output shared by the proxy generators (`grasp`, `refer`), so both keep the same guarantees:
PNGs encoded with fixed settings (reruns give the same bytes), every file written atomically
(`pipeline.io.write_bytes`), and a ``proxy.json`` marker written last that tells a complete run with
the same parameters, which is then kept, from an interrupted or different one, which is redone.
"""
from __future__ import annotations

import json
from pathlib import Path

import cv2
import numpy as np

MARKER = "proxy.json"
PNG_COMPRESSION = 3


def png(image: np.ndarray) -> bytes:
    """PNG bytes of a uint8 or uint16 image (3 channels are taken as BGR, as by OpenCV)."""
    ok, encoded = cv2.imencode(".png", np.ascontiguousarray(image), [cv2.IMWRITE_PNG_COMPRESSION, PNG_COMPRESSION])
    if not ok:
        raise RuntimeError("PNG encoding failed")
    return encoded.tobytes()


def finished_summary(marker: Path, parameters: dict) -> dict | None:
    """The summary `marker` records if a complete run with `parameters` wrote it; otherwise None, and
    a marker of a run with other parameters is removed first, so an interrupted redo never looks done."""
    if not marker.is_file():
        return None
    recorded = json.loads(marker.read_text())
    if recorded["parameters"] == parameters:
        return recorded["summary"]
    marker.unlink()
    return None
