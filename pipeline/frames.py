"""The per-frame transforms of the decode stage, JPEG-encoded.

`v2` (default): centre square of the frame, scaled to `resolution`. `v1`: the authors' v1 rule, which
the released checkpoints were trained on (see `transform_v1`).

In v2 only the centre square is colour-converted: VP9 gives yuv420p, so we take the planes as zero-copy
views, cut the smallest window with even borders that holds the square (chroma is subsampled 2x2),
convert that window with OpenCV, and slice the square out. OpenCV's I420 conversion upsamples chroma
by replication, so this gives exactly the pixels a full-frame conversion would, at a fraction of the
cost, and it works for odd widths such as Sth-Sth's 427 px, which a full-frame I420 conversion
cannot take (`tests/test_decode.py` checks both). Other pixel formats go through FFmpeg's swscale.
"""
from __future__ import annotations

import hashlib
from typing import TYPE_CHECKING

import cv2
import numpy as np

if TYPE_CHECKING:
    import av

cv2.setNumThreads(1)   # stages parallelise over processes; OpenCV's own threads only add contention


def _plane(p: av.video.plane.VideoPlane, rows: int, cols: int) -> np.ndarray:
    return np.frombuffer(p, np.uint8).reshape(-1, p.line_size)[:rows, :cols]


def centre_square_bgr(frame: av.VideoFrame) -> np.ndarray:
    """The centre min(h, w) square of `frame` as BGR uint8."""
    h, w = frame.height, frame.width
    side = min(h, w)
    top, left = (h - side) // 2, (w - side) // 2
    t0, l0 = top & ~1, left & ~1                                  # even-aligned window around it
    t1, l1 = (top + side + 1) & ~1, (left + side + 1) & ~1
    if frame.format.name != "yuv420p" or t1 > h or l1 > w:      # e.g. an odd short side
        return frame.to_ndarray(format="bgr24")[top:top + side, left:left + side]
    wh, ww = t1 - t0, l1 - l0
    ch, cw = (h + 1) // 2, (w + 1) // 2                           # chroma planes round up (odd widths)
    y = _plane(frame.planes[0], h, w)[t0:t1, l0:l1]
    u = _plane(frame.planes[1], ch, cw)[t0 // 2:t1 // 2, l0 // 2:l1 // 2]
    v = _plane(frame.planes[2], ch, cw)[t0 // 2:t1 // 2, l0 // 2:l1 // 2]
    i420 = np.empty(wh * ww * 3 // 2, np.uint8)           # one copy of each plane window
    ny, nc = wh * ww, wh * ww // 4
    i420[:ny].reshape(wh, ww)[:] = y
    i420[ny:ny + nc].reshape(wh // 2, ww // 2)[:] = u
    i420[ny + nc:].reshape(wh // 2, ww // 2)[:] = v
    bgr = cv2.cvtColor(i420.reshape(wh * 3 // 2, ww), cv2.COLOR_YUV2BGR_I420)
    return bgr[top - t0:top - t0 + side, left - l0:left - l0 + side]


def resize_square(img: np.ndarray, resolution: int) -> np.ndarray:
    """Scale a square image to resolution x resolution (area filter down, bilinear up)."""
    side = img.shape[0]
    if side == resolution:
        return img
    interp = cv2.INTER_AREA if side > resolution else cv2.INTER_LINEAR
    return cv2.resize(img, (resolution, resolution), interpolation=interp)


def encode_jpeg(img: np.ndarray, quality: int) -> bytes:
    ok, buf = cv2.imencode(".jpg", img, [cv2.IMWRITE_JPEG_QUALITY, quality])
    if not ok:
        raise RuntimeError("OpenCV failed to JPEG-encode a frame")
    return buf.tobytes()


def transform(frame: av.VideoFrame, resolution: int, quality: int) -> bytes:
    return encode_jpeg(resize_square(centre_square_bgr(frame), resolution), quality)


V1_SCALE = 1.1    # voltron/preprocessing/v1/transforms.py: get_pre_transform(..., scale_factor=1.1)


def v1_scaled(crop: int) -> int:
    """Side of the square every frame is first resized to (246 for crop 224), computed as the reference does."""
    return int(crop * V1_SCALE)


def v1_offset(clip_id: str, seed: int, crop: int) -> tuple[int, int]:
    """(top, left) of the one crop a clip's frames share. The reference draws
    `x1, y1 = np.random.randint(0, w - tw), np.random.randint(0, h - th)` from the global RNG
    (voltron/preprocessing/v1/transforms.py `RandomCropVideo`), so offsets lie in [0, scaled - crop),
    the last one excluded; we keep that range but derive the draw from a hash of (seed, clip id), so the
    bytes do not depend on workers, parts, reruns or the numpy version."""
    span = v1_scaled(crop) - crop
    d = hashlib.sha256(f"voltron-v1-crop/{seed}/{clip_id}".encode()).digest()
    left, top = (int.from_bytes(d[i:i + 8], "big") % span for i in (0, 8))
    return top, left


def transform_v1(frame: av.VideoFrame, crop: int, offset: tuple[int, int], quality: int) -> bytes:
    """The reference's v1 pre-transform, which the paper's checkpoints were trained with
    (voltron/preprocessing/v1/utils.py `process_video`, transforms.py `Scale`, `RandomCropVideo`): the
    full frame through FFmpeg's RGB conversion (`to_rgb()` there; bgr24 here gives the same pixels in
    OpenCV's order), `cv2.resize` to scaled x scaled with its default INTER_LINEAR (aspect ratio
    distorted), then the clip's crop x crop window at `offset`. The reference wrote with `cv2.imwrite`'s
    default JPEG quality (95); here `quality` stays the stage's parameter."""
    side, (top, left) = v1_scaled(crop), offset
    img = cv2.resize(frame.to_ndarray(format="bgr24"), (side, side))
    return encode_jpeg(img[top:top + crop, left:left + crop], quality)
