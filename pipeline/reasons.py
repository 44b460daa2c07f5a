"""Reject reason codes: every clip that does not make it into the manifests carries one of these."""
from __future__ import annotations

from enum import Enum


class Reason(str, Enum):
    MALFORMED_RECORD = "malformed_record"        # label entry is not an object with an id
    INVALID_ID = "invalid_id"                    # id unusable as a file / shard member name
    DUPLICATE_ID = "duplicate_id"                # id listed before (first occurrence is kept)
    EMPTY_CAPTION = "empty_caption"              # label missing, not text, or blank
    UNDECODABLE_CAPTION = "undecodable_caption"  # label is not valid text (bad UTF-8, control characters)
    UNKNOWN_TEMPLATE = "unknown_template"        # template not in the labels (template -> class id) file
    CAPTION_TOO_LONG = "caption_too_long"        # caption longer than ingest's max_caption_chars
    INVALID_SPLIT = "invalid_split"              # a manifest row's split is not train, validation or test
    BAD_CUT = "bad_cut"                          # start/end unreadable, negative, start >= end, or past the end
    OUTSIDE_ROOT = "outside_root"                # --confine: the path leaves the manifest's folder tree
    MISSING_FILE = "missing_file"                # no video file (or frame folder) for the clip
    EMPTY_FILE = "empty_file"                    # video file has zero bytes
    NOT_VIDEO = "not_video"                      # not a container FFmpeg can open, or no video stream
    CORRUPT_STREAM = "corrupt_stream"            # decoder or demuxer error while decoding
    TRUNCATED = "truncated"                      # stream ends before its declared duration
    TOO_FEW_FRAMES = "too_few_frames"            # fewer decodable frames than a clip needs
    DECODE_FAILED = "decode_failed"              # failed in the decode stage after passing ingest


DESCRIPTIONS = {
    Reason.MALFORMED_RECORD: "label entry is not an object with an id",
    Reason.INVALID_ID: "id must be 1-64 characters of [A-Za-z0-9_-]",
    Reason.DUPLICATE_ID: "id listed more than once; the first occurrence is kept",
    Reason.EMPTY_CAPTION: "caption missing, not a string, or blank",
    Reason.UNDECODABLE_CAPTION: "caption is not valid UTF-8 text",
    Reason.UNKNOWN_TEMPLATE: "template is not in the labels file",
    Reason.CAPTION_TOO_LONG: "caption longer than max_caption_chars",
    Reason.INVALID_SPLIT: "split is not train, validation or test",
    Reason.BAD_CUT: "start/end is not a cut of the clip (start >= end, negative, past the end)",
    Reason.OUTSIDE_ROOT: "path leaves the manifest's folder (--confine)",
    Reason.MISSING_FILE: "video file not found",
    Reason.EMPTY_FILE: "video file has zero bytes",
    Reason.NOT_VIDEO: "file is not a readable video",
    Reason.CORRUPT_STREAM: "decoder reported corrupt data",
    Reason.TRUNCATED: "stream ends before its declared duration",
    Reason.TOO_FEW_FRAMES: "fewer frames than min_frames",
    Reason.DECODE_FAILED: "decode stage failed on this clip",
}
