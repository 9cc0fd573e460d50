"""Frame sources: image lists, folders, globs and videos as one stream of frames.

A :class:`FrameSource` is an iterable of :class:`Frame` (frame number, timestamp or None, the
image) that reads one frame at a time and keeps none of them: a consumer that drops each frame
once it has judged it holds a bounded amount of memory whatever the length of the capture.
:func:`open_source` makes one from whatever the user gave (a video, a folder, a glob, image
paths, arrays); a camera device (live calibration) is a later source of the same shape.

Videos are decoded by OpenCV's ``VideoCapture`` (its wheel carries FFmpeg: any container and
codec FFmpeg reads). Measured against PyAV on the same files (``python bench/capture.py
--decode``, 200 frames, a shared two-core machine): at a load of about 2, grey frames of an
H.264 1920x1080 video at 194 frames/s from OpenCV's luma plane against 207 from PyAV's luma
plane (taken by hand) and 158 from its grey conversion, MPEG-4 part 2 at 294 against 325 /
213, H.264 at 640x480 908 against 942; at a load of 9-10, 127 against 193 (1920x1080 MPEG-4)
and 132 against 193 (640x480 H.264), with OpenCV ahead on MJPEG (181 against 110 at
1920x1080). PyAV gains 5-50 % only through its luma plane by hand, and decoding is not what
bounds triage (OpenCV decodes 1920x1080 at three times the 40 frames/s triage needs), so
camcal has no dependency on it.

Grey frames are the decoder's luma plane as it is (``CAP_PROP_CONVERT_RGB = 0``), without a
round trip through BGR: the conversion costs a third of the decoding time at 1920x1080. For
the usual YUV videos the luma of a "TV range" stream spans 16-235, which the detectors do not
mind (every threshold is relative to the local contrast). Frames stored as BGR (FFV1 in
colour, PNG-in-AVI) are converted to grey with OpenCV's weights, as an image file is.
"""

from __future__ import annotations

import glob
import os
import re
from collections.abc import Iterable, Iterator
from pathlib import Path
from typing import NamedTuple

import cv2
import numpy as np

from camcal.errors import InputError
from camcal.frames.address import frame_address, is_video, parse_address

__all__ = [
    "Frame",
    "VideoInfo",
    "FrameSource",
    "ImageSource",
    "VideoSource",
    "IMAGE_EXTENSIONS",
    "expand_paths",
    "open_source",
    "read_frame",
    "video_info",
]

#: Extensions of image files taken from a folder.
IMAGE_EXTENSIONS = frozenset({".png", ".jpg", ".jpeg", ".bmp", ".tif", ".tiff", ".pgm", ".ppm",
                              ".pnm", ".webp", ".jp2", ".exr", ".hdr"})

# FFmpeg prints its own complaints ("moov atom not found") on standard error, where they would
# interleave with camcal's one-line message about the same file; quiet unless the user set it.
os.environ.setdefault("OPENCV_FFMPEG_LOGLEVEL", "-8")


class Frame(NamedTuple):
    """One frame of a source.

    Attributes
    ----------
    number : int
        Frame number in its video (presentation order, from 0), or the index of an image in
        its list.
    timestamp : float or None
        Presentation time from the start of the video, seconds; None for images.
    image : (h, w) or (h, w, 3) array, or None
        Grey (the default) or BGR; None when an image file could not be read (see ``reason``).
    source : str or int
        Its address: ``"capture.mp4#12"``, an image's path, or an array's index.
    reason : str
        Why ``image`` is None (empty otherwise).
    """

    number: int
    timestamp: float | None
    image: np.ndarray | None
    source: str | int
    reason: str = ""

    @property
    def frame(self) -> int | None:
        """The frame number when the frame comes from a video, else None."""
        return self.number if self.timestamp is not None else None


class FrameSource:
    """An iterable of :class:`Frame`, read one at a time (base class).

    Attributes
    ----------
    name : str
        What messages call the source (a path, ``"3 images"``).
    """

    name = "frames"

    def __iter__(self) -> Iterator[Frame]:  # pragma: no cover - abstract
        raise NotImplementedError

    def __len__(self) -> int:
        """Frames the source will yield: exact for image lists, the container's count for
        a video (after ``every`` and ``max_frames``)."""
        return 0

    def close(self) -> None:
        """Release the decoder (nothing for image lists)."""

    def __enter__(self):
        return self

    def __exit__(self, *exc) -> None:
        self.close()


def _select(n: int, every: int, max_frames: int | None) -> int:
    k = (n + every - 1) // every if n > 0 else 0
    return k if max_frames is None else min(k, max_frames)


class ImageSource(FrameSource):
    """Image files or arrays as frames (read when iterated, one at a time).

    Parameters
    ----------
    items : sequence of paths or arrays
    grey : bool
        Read files as grey (at their full bit depth), else as stored (colour stays BGR).
    every, max_frames : see :func:`open_source`.
    """

    def __init__(self, items, grey: bool = True, every: int = 1, max_frames: int | None = None):
        self.items = list(items)
        self.grey = grey
        self.every, self.max_frames = _check_every(every, max_frames)
        self.name = f"{len(self.items)} image(s)"

    def __len__(self) -> int:
        return _select(len(self.items), self.every, self.max_frames)

    def __iter__(self) -> Iterator[Frame]:
        for n, k in enumerate(range(0, len(self.items), self.every)):
            if self.max_frames is not None and n >= self.max_frames:
                return
            item = self.items[k]
            if isinstance(item, str | os.PathLike):
                img, reason = _read_image(os.fspath(item), self.grey)
                yield Frame(k, None, img, os.fspath(item), reason)
            else:
                yield Frame(k, None, np.asarray(item), k)


def _read_image(path: str, grey: bool):
    if not os.path.exists(path):
        return None, f"file not found: {path}"
    flags = cv2.IMREAD_GRAYSCALE | cv2.IMREAD_ANYDEPTH if grey else cv2.IMREAD_UNCHANGED
    try:
        img = cv2.imread(path, flags)
    except cv2.error as exc:
        return None, f"OpenCV could not decode {path}: {exc}"
    if img is None or img.size == 0:
        return None, f"not a readable image (unknown format or corrupt file): {path}"
    return img, ""


def _check_every(every, max_frames):
    if isinstance(every, bool) or not isinstance(every, int | np.integer) or every < 1:
        raise InputError(f"every must be a positive integer (1: every frame), got {every!r}")
    if max_frames is not None and (
        isinstance(max_frames, bool) or not isinstance(max_frames, int | np.integer)
        or max_frames < 1
    ):
        raise InputError(f"max_frames must be a positive integer or None, got {max_frames!r}")
    return int(every), None if max_frames is None else int(max_frames)


def _check_file(path: str, what: str = "video") -> None:
    if not os.path.exists(path):
        raise InputError(f"{what} {path} does not exist; check the path")
    if os.path.isdir(path):
        raise InputError(f"{what} {path} is a folder, not a {what} file")
    if os.path.getsize(path) == 0:
        raise InputError(f"{what} {path} is empty (0 bytes)")


def _open_capture(path: str) -> cv2.VideoCapture:
    _check_file(path)
    cap = cv2.VideoCapture(path, cv2.CAP_FFMPEG)
    if not cap.isOpened():
        cap.release()
        raise InputError(
            f"cannot read video {path}: not a video FFmpeg can open (unknown container, or a "
            "corrupt or truncated file: a truncated MP4 or MOV loses its index); check the file "
            "plays in a video player"
        )
    return cap


class VideoInfo(NamedTuple):
    """What a video's header says.

    Attributes
    ----------
    frames : int
        Frame count announced by the container (0 when it does not say).
    fps : float
        Nominal frame rate (0 when unknown).
    size : (width, height)
    codec : str
        FourCC of the stream, e.g. ``"avc1"``, ``"FFV1"``.
    """

    frames: int
    fps: float
    size: tuple[int, int]
    codec: str


def _info(cap: cv2.VideoCapture) -> VideoInfo:
    n = cap.get(cv2.CAP_PROP_FRAME_COUNT)
    fps = cap.get(cv2.CAP_PROP_FPS)
    code = int(cap.get(cv2.CAP_PROP_FOURCC)) & 0xFFFFFFFF
    codec = code.to_bytes(4, "little").decode("latin-1").strip("\0 ") if code else ""
    size = (int(cap.get(cv2.CAP_PROP_FRAME_WIDTH)), int(cap.get(cv2.CAP_PROP_FRAME_HEIGHT)))
    return VideoInfo(int(n) if n > 0 else 0, float(fps) if fps > 0 else 0.0, size, codec)


def video_info(path) -> VideoInfo:
    """The header of a video (frame count, frame rate, size, codec) without decoding it.

    Raises
    ------
    InputError
        Missing, empty or unreadable file.
    """
    cap = _open_capture(os.fspath(path))
    try:
        return _info(cap)
    finally:
        cap.release()


class VideoSource(FrameSource):
    """The frames of a video, decoded one at a time.

    Parameters
    ----------
    path : str or PathLike
    grey : bool
        Grey frames (the luma plane, see the module docstring), else BGR.
    every : int
        Keep frames ``0, every, 2 every, ...`` (the others are decoded but not converted).
    max_frames : int, optional
        Stop after this many kept frames.

    Raises
    ------
    InputError
        On opening: missing, empty, or not a video FFmpeg opens. While iterating: no frame
        could be decoded, or the video ends before the frame count its container announces
        (truncated or corrupt); the message names the file and the frame.
    """

    def __init__(self, path, grey: bool = True, every: int = 1, max_frames: int | None = None):
        self.path = os.fspath(path)
        self.grey = grey
        self.every, self.max_frames = _check_every(every, max_frames)
        self.name = self.path
        cap = _open_capture(self.path)
        self.info = _info(cap)
        cap.release()

    def __len__(self) -> int:
        return _select(self.info.frames, self.every, self.max_frames)

    def __iter__(self) -> Iterator[Frame]:
        cap = _open_capture(self.path)
        try:
            yield from self._frames(cap)
        finally:
            cap.release()

    def _frames(self, cap) -> Iterator[Frame]:
        luma = self.grey
        if luma:
            cap.set(cv2.CAP_PROP_CONVERT_RGB, 0)
        n, kept = 0, 0
        while self.max_frames is None or kept < self.max_frames:
            if n % self.every:
                if not cap.grab():
                    break
                n += 1
                continue
            ok, img = _read(cap) if luma else cap.read()
            if not ok or img is None:
                break
            ts = cap.get(cv2.CAP_PROP_POS_MSEC) / 1000.0
            if luma:
                img = self._grey(img)
            yield Frame(n, ts, img, frame_address(self.path, n))
            n += 1
            kept += 1
        else:
            return  # stopped at max_frames: the rest is not read
        self._check_end(n)

    def _grey(self, img: np.ndarray) -> np.ndarray:
        w, h = self.info.size
        if img.ndim == 2 and img.shape == (h, w):
            return img  # the luma plane
        if img.ndim == 3 and img.shape[:2] == (h, w) and img.shape[2] in (3, 4):
            code = cv2.COLOR_BGR2GRAY if img.shape[2] == 3 else cv2.COLOR_BGRA2GRAY
            return cv2.cvtColor(img, code)
        raise InputError(
            f"{self.path}: the decoder returned frames of shape {img.shape} for a {w}x{h} "
            "video, which camcal cannot read as grey; convert the video (e.g. to H.264)"
        )

    def _check_end(self, n: int) -> None:
        if n == 0:
            raise InputError(
                f"{self.path}#0: no frame could be decoded (corrupt video, or a codec this "
                "OpenCV's FFmpeg lacks); re-encode it (e.g. H.264 in MP4)"
            )
        if self.info.frames and n < self.info.frames:
            raise InputError(
                f"{frame_address(self.path, n)}: the video ends after {n} of the "
                f"{self.info.frames} frames its container announces (truncated or corrupt "
                "file); re-copy or re-encode it"
            )


def _read(cap):
    """``cap.read()`` with OpenCV's warnings held back: on the luma plane of a YUV frame
    (what camcal asks for) OpenCV warns once per process that it "will be treated as 8UC1",
    at the first read its log level lets the warning through."""
    logging = cv2.utils.logging
    level = logging.getLogLevel()
    if level <= logging.LOG_LEVEL_ERROR:
        return cap.read()
    logging.setLogLevel(logging.LOG_LEVEL_ERROR)
    try:
        return cap.read()
    finally:
        logging.setLogLevel(level)


class ChainSource(FrameSource):
    """Several sources one after the other (``every`` and ``max_frames`` over the whole)."""

    def __init__(self, sources: list[FrameSource], every: int = 1,
                 max_frames: int | None = None):
        self.sources = sources
        self.every, self.max_frames = _check_every(every, max_frames)
        self.name = ", ".join(s.name for s in sources)

    def __len__(self) -> int:
        return _select(sum(len(s) for s in self.sources), self.every, self.max_frames)

    def __iter__(self) -> Iterator[Frame]:
        kept = 0
        for k, f in enumerate(f for s in self.sources for f in s):
            if k % self.every:
                continue
            if self.max_frames is not None and kept >= self.max_frames:
                return
            kept += 1
            yield f


_DIGITS = re.compile(r"(\d+)")


def _natural(path: str):
    """Sort key putting ``f2.png`` before ``f10.png``."""
    return [int(s) if s.isdigit() else s for s in _DIGITS.split(path)]


def expand_paths(spec, what: str = "input") -> list[str]:
    """The files a path, folder or glob pattern stands for, in natural order.

    A folder gives its image and video files (not recursively); a pattern (``*``, ``?``,
    ``[``) that is not itself an existing file is globbed. Returns the path itself otherwise.

    Raises
    ------
    InputError
        A pattern matching nothing, a folder holding no image or video.
    """
    p = os.fspath(spec)
    if os.path.isdir(p):
        names = [os.path.join(p, n) for n in os.listdir(p)]
        hits = [n for n in names if os.path.isfile(n) and (
            Path(n).suffix.lower() in IMAGE_EXTENSIONS or is_video(n))]
        if not hits:
            raise InputError(f"folder {p} holds no image or video file; give the files "
                             f"(e.g. {p}/*.png)")
        return sorted(hits, key=_natural)
    if not os.path.exists(p) and any(c in p for c in "*?["):
        hits = [h for h in glob.glob(p) if os.path.isfile(h)]
        if not hits:
            raise InputError(f"no file matches {p!r}; check the pattern")
        return sorted(hits, key=_natural)
    return [p]


def open_source(spec, *, grey: bool = True, every: int = 1,
                max_frames: int | None = None) -> FrameSource:
    """A :class:`FrameSource` for whatever the user gave.

    Parameters
    ----------
    spec : FrameSource, path, folder, glob pattern, or a list of paths / arrays
        A video file (see :data:`~camcal.frames.address.VIDEO_EXTENSIONS`); a folder
        (its images and videos in natural order: ``f2.png`` before ``f10.png``); a pattern
        such as ``"frames/*.png"``; one image; or a list of any of these and arrays (videos
        in a list are read one after the other).
    grey : bool
        Grey frames (default), else as stored (BGR).
    every : int
        Keep every ``every``-th frame (1: all).
    max_frames : int, optional
        Stop after this many frames.

    Returns
    -------
    FrameSource

    Raises
    ------
    InputError
        A missing file, an unreadable video, an empty folder, a pattern matching nothing, a
        bad ``every`` / ``max_frames``.
    """
    if isinstance(spec, FrameSource):
        return spec
    if isinstance(spec, str | os.PathLike):
        items = expand_paths(spec)
    elif isinstance(spec, np.ndarray) and spec.ndim == 2:
        raise InputError("a single image array is no frame source; wrap it in [ ]")
    else:
        try:
            items = list(spec) if isinstance(spec, Iterable) else None
        except TypeError:
            items = None
        if items is None:
            raise InputError(f"cannot read frames from a {type(spec).__name__}; give a video, "
                             "a folder, a glob pattern or a list of images")
        items = [x for it in items for x in (
            expand_paths(it) if isinstance(it, str | os.PathLike) else [it])]
    if not items:
        raise InputError("no images or videos given")
    parts: list[FrameSource] = []
    run: list = []
    for it in items:
        if is_video(it):
            if run:
                parts.append(ImageSource(run, grey))
                run = []
            parts.append(VideoSource(it, grey))
        else:
            run.append(it)
    if run:
        parts.append(ImageSource(run, grey))
    if len(parts) == 1:
        part = parts[0]
        part.every, part.max_frames = _check_every(every, max_frames)
        return part
    return ChainSource(parts, every, max_frames)


def read_frame(address, grey: bool = True) -> np.ndarray:
    """The image at an address: frame ``N`` of ``"capture.mp4#N"`` (by seeking), or an image
    file.

    Raises
    ------
    InputError
        Unreadable video or image, a frame number past the end.
    """
    path, n = parse_address(address)
    if n is None:
        _check_file(path, "image")
        img, reason = _read_image(path, grey)
        if img is None:
            raise InputError(reason)
        return img
    cap = _open_capture(path)
    try:
        src = VideoSource.__new__(VideoSource)
        src.path, src.grey, src.info = path, grey, _info(cap)
        if grey:
            cap.set(cv2.CAP_PROP_CONVERT_RGB, 0)
        if n > 0:
            cap.set(cv2.CAP_PROP_POS_FRAMES, n)
        ok, img = _read(cap)
    finally:
        cap.release()
    if not ok or img is None:
        count = f" (it has {src.info.frames} frames, 0 to {src.info.frames - 1})" if (
            src.info.frames) else ""
        raise InputError(f"{frame_address(path, n)}: no such frame in {path}{count}")
    return src._grey(img) if grey else img
