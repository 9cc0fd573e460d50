"""Frame addresses: ``"capture.mp4#123"`` names frame 123 of a video, in one place.

A frame of a video is addressed by the video's path, ``#`` and its frame number: the index of
the frame in presentation order, counted from 0 (the frame OpenCV's ``VideoCapture`` returns
after seeking to ``CAP_PROP_POS_FRAMES = 123``). Corners files, reports and messages write
sources this way, and :func:`camcal.detection.images.read_gray` reads them back. An image file is
its own address (a ``#`` in an image's name stays part of the name: only a path whose part
before the last ``#`` is a video, by its extension, is a frame address).
"""

from __future__ import annotations

import os
from pathlib import Path

__all__ = ["VIDEO_EXTENSIONS", "is_video", "frame_address", "parse_address"]

#: File extensions read as videos (any container FFmpeg reads; the extension decides, so that a
#: folder listing never has to open a file to know what it is).
VIDEO_EXTENSIONS = frozenset({
    ".mp4", ".m4v", ".mov", ".avi", ".mkv", ".webm", ".mpg", ".mpeg", ".ts", ".mts", ".m2ts",
    ".wmv", ".flv", ".3gp", ".ogv", ".mxf", ".y4m",
})


def is_video(path) -> bool:
    """Whether ``path`` names a video file by its extension (case-insensitive)."""
    if not isinstance(path, str | os.PathLike):
        return False
    return Path(os.fspath(path)).suffix.lower() in VIDEO_EXTENSIONS


def frame_address(video, frame: int) -> str:
    """The address of frame ``frame`` of ``video``: ``"capture.mp4#123"``."""
    return f"{os.fspath(video)}#{int(frame)}"


def parse_address(source) -> tuple[str, int | None]:
    """Split an address into ``(path, frame)``; ``frame`` is None for an image (or any source
    that is not ``video#N`` with a non-negative integer ``N``)."""
    text = os.fspath(source) if isinstance(source, os.PathLike) else str(source)
    path, sep, number = text.rpartition("#")
    if sep and number.isdigit() and number.isascii() and is_video(path):
        return path, int(number)
    return text, None
