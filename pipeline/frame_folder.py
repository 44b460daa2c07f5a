"""A folder of numbered image frames as a clip: how robot episodes are often stored (R3M's and LIV's
manifests point at such folders, `<dir>/000012.jpg` or `<dir>/12.png`).

The frames are the folder's image files in the order of the last number in their names, so `frame_10.png`
follows `frame_9.png`. The numbers must run without a gap (a gap is a lost frame, not a shorter clip), every
file must decode, and every frame must have the first one's size. Each frame is handed on as an
`av.VideoFrame`, so decode's transforms (pipeline/frames.py) treat it exactly as a decoded video frame.
"""
from __future__ import annotations

import hashlib
import re
from pathlib import Path
from typing import Iterator

import av
import cv2

from .reasons import Reason
from .video import StreamInfo, VideoError

IMAGE_SUFFIXES = (".jpg", ".jpeg", ".png", ".webp", ".bmp")
_LAST_NUMBER = re.compile(r"(\d+)\D*$")


def frame_files(folder: Path) -> list[Path]:
    """The folder's frames in order, or VideoError naming the first file that breaks the numbering."""
    images = [p for p in folder.iterdir() if p.is_file() and p.suffix.lower() in IMAGE_SUFFIXES]
    if not images:
        raise VideoError(Reason.NOT_VIDEO, f"{folder} holds no image frames ({', '.join(IMAGE_SUFFIXES)})")
    numbered: dict[int, Path] = {}
    for p in sorted(images):
        m = _LAST_NUMBER.search(p.stem)
        if m is None:
            raise VideoError(Reason.NOT_VIDEO, f"{p} has no frame number in its name")
        k = int(m.group(1))
        if k in numbered:
            raise VideoError(Reason.NOT_VIDEO, f"{p.name} and {numbered[k].name} are both frame {k}")
        numbered[k] = p
    first, last = min(numbered), max(numbered)
    if len(numbered) != last - first + 1:
        gap = next(k for k in range(first, last + 1) if k not in numbered)
        raise VideoError(Reason.MISSING_FILE, f"{folder}: frame {gap} missing (frames {first}..{last})")
    return [numbered[k] for k in range(first, last + 1)]


def folder_digest(files: list[Path]) -> tuple[int, str]:
    """(total bytes, sha256 over every frame's name and bytes in order): the folder's content hash."""
    h, size = hashlib.sha256(), 0
    for p in files:
        data = p.read_bytes()
        size += len(data)
        h.update(p.name.encode() + b"\0" + hashlib.sha256(data).digest())
    return size, h.hexdigest()


def folder_frames(folder: Path, fps: float | None = None) -> Iterator[tuple[StreamInfo, av.VideoFrame]]:
    """Yield (info, frame) for every frame of `folder`; `fps` is the manifest's (folders have no clock)."""
    info = None
    for p in frame_files(folder):
        img = cv2.imread(str(p), cv2.IMREAD_COLOR)
        if img is None:
            raise VideoError(Reason.CORRUPT_STREAM, f"{p} does not decode as an image")
        h, w = img.shape[:2]
        if info is None:
            info = StreamInfo(p.suffix.lower().lstrip("."), w, h, float(fps or 0.0), None)
        elif (w, h) != (info.width, info.height):
            raise VideoError(Reason.CORRUPT_STREAM, f"{p.name} is {w}x{h}, the first frame {info.width}x{info.height}")
        yield info, av.VideoFrame.from_ndarray(img, format="bgr24")
