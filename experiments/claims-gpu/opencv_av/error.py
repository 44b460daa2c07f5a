"""av.error: the one exception class `pipeline/video.py` catches."""


class FFmpegError(Exception):
    pass
