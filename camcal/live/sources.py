"""Live frame sources: a camera (OpenCV's ``VideoCapture``) or a video replayed as if it were one.

:func:`open_camera` opens what OpenCV's ``VideoCapture`` opens - a device number (``0``), a
V4L2 path (``/dev/video2``), a stream URL (``rtsp://...``, ``http://.../mjpg``) - and
:func:`open_replay` a video file, paced at its own frame rate (or as fast as the consumer
takes the frames). Both are opened at once and read their first frame, so a device that
cannot be opened or a stream that gives nothing fails before a page is served.

Iterating gives :class:`Captured` frames: the grey frame that triage and detection take (a
:class:`camcal.capture.Frame`, as :func:`camcal.capture.open_source` gives), the colour
picture when the camera gives one, and the moment it was read (``time.monotonic``), from
which the page's capture-to-display delay is measured. A replay reads the video through
:class:`camcal.capture.VideoSource`, the very frames ``camcal.capture.triage`` of the file
reads, so a replayed session keeps what the offline pipeline keeps.
"""

from __future__ import annotations

import os
import time
from collections.abc import Iterator
from typing import NamedTuple

import cv2
import numpy as np

from camcal.capture import Frame, VideoSource
from camcal.errors import InputError

__all__ = ["Captured", "LiveSource", "open_camera", "open_replay", "parse_device"]


class Captured(NamedTuple):
    """One frame as read from a live source.

    Attributes
    ----------
    frame : Frame
        Its grey image, number, timestamp (seconds from the start) and address.
    colour : (h, w, 3) uint8 array or None
        The BGR picture when the source gives colour (None: show ``frame.image``).
    t : float
        ``time.monotonic()`` when it was read, seconds.
    """

    frame: Frame
    colour: np.ndarray | None
    t: float

    @property
    def picture(self) -> np.ndarray:
        """What the page shows: the colour picture, else the grey frame."""
        return self.frame.image if self.colour is None else self.colour


class LiveSource:
    """Frames as they come, one at a time (base class).

    Attributes
    ----------
    name : str
        What messages and the page call the source.
    image_size : (width, height)
    fps : float
        Nominal frame rate (0 when unknown).
    paced : bool
        True when the frames come at the source's own rate (a camera, a replay in real time):
        a consumer that falls behind must drop frames; False when they come as fast as they
        are taken (``--as-fast-as-possible``): a consumer may hold the reader back instead.
    """

    name = "source"
    image_size: tuple[int, int] = (0, 0)
    fps = 0.0
    paced = True

    def __iter__(self) -> Iterator[Captured]:  # pragma: no cover - abstract
        raise NotImplementedError

    def close(self) -> None:
        """Release the device or file."""


def parse_device(spec: str) -> int | str:
    """A ``--device`` value as ``VideoCapture`` takes it: an index for digits, else the string
    (a V4L2 path, a stream URL, a GStreamer pipeline)."""
    s = str(spec).strip()
    if not s:
        raise InputError("an empty --device; give a device number (0), a path (/dev/video2) or "
                         "a stream URL")
    return int(s) if s.isdigit() else s


class CameraSource(LiveSource):
    """A camera through OpenCV's ``VideoCapture`` (see :func:`open_camera`)."""

    def __init__(self, spec: str, cap: cv2.VideoCapture, first: np.ndarray):
        self.spec, self.cap, self._first = spec, cap, first
        self.name = f"camera {spec}"
        h, w = first.shape[:2]
        self.image_size = (w, h)
        fps = cap.get(cv2.CAP_PROP_FPS)
        self.fps = float(fps) if fps and fps > 0 else 0.0
        label = f"camera{spec}" if str(spec).isdigit() else os.path.basename(str(spec)) or "camera"
        self._label = label

    def __iter__(self) -> Iterator[Captured]:
        t0 = time.monotonic()
        img, n = self._first, 0
        self._first = None
        while img is not None:
            t = time.monotonic()
            yield _captured(n, t - t0, img, f"{self._label}#{n}", t)
            n += 1
            ok, img = self.cap.read()
            if not ok:
                img = None

    def close(self) -> None:
        self.cap.release()


def _captured(n: int, ts: float, img: np.ndarray, source: str, t: float) -> Captured:
    if img.ndim == 3 and img.shape[2] == 3:
        return Captured(Frame(n, ts, cv2.cvtColor(img, cv2.COLOR_BGR2GRAY), source), img, t)
    if img.ndim == 3 and img.shape[2] == 4:
        colour = cv2.cvtColor(img, cv2.COLOR_BGRA2BGR)
        return Captured(Frame(n, ts, cv2.cvtColor(colour, cv2.COLOR_BGR2GRAY), source), colour, t)
    return Captured(Frame(n, ts, img, source), None, t)


def open_camera(spec) -> CameraSource:
    """Open a camera: a device number, a V4L2 path or a stream URL, as ``VideoCapture`` does.

    Parameters
    ----------
    spec : int or str
        ``0``, ``"0"``, ``"/dev/video2"``, ``"rtsp://host/stream"``.

    Returns
    -------
    CameraSource
        Its first frame already read.

    Raises
    ------
    InputError
        The device cannot be opened, or gives no frame.
    """
    dev = parse_device(spec) if isinstance(spec, str) else int(spec)
    cap = _quietly(cv2.VideoCapture, dev)
    if not cap.isOpened():
        cap.release()
        hint = ("no such device, or it is busy (another program has it open); list the "
                "devices with `v4l2-ctl --list-devices`" if isinstance(dev, int)
                or str(dev).startswith("/dev/") else
                "check the URL plays in a video player and the host is reachable")
        raise InputError(f"cannot open camera {spec}: {hint}")
    ok, img = _quietly(cap.read)
    if not ok or img is None or img.size == 0:
        cap.release()
        raise InputError(f"camera {spec} opened but gave no frame (the stream ended at once, or "
                         "the device needs another pixel format); check it in another viewer")
    return CameraSource(str(spec), cap, img)


def _quietly(fn, *args):
    """``fn(*args)`` with OpenCV's log held back: a device that cannot be opened makes each of
    its backends print a warning, where the command prints one line."""
    logging = cv2.utils.logging
    level = logging.getLogLevel()
    logging.setLogLevel(logging.LOG_LEVEL_SILENT)
    try:
        return fn(*args)
    finally:
        logging.setLogLevel(level)


class ReplaySource(LiveSource):
    """A video file replayed as a camera (see :func:`open_replay`)."""

    def __init__(self, path: str, realtime: bool = True):
        self.path = os.fspath(path)
        self.video = VideoSource(self.path, grey=True)
        self.name = self.path
        self.image_size = tuple(self.video.info.size)
        self.fps = self.video.info.fps
        self.paced = bool(realtime)
        self._it = iter(self.video)
        try:
            self._first = next(self._it)
        except StopIteration:
            self._first = None
        if self._first is None:
            self._it.close()
            raise InputError(f"{self.path}: the video has no frame; give a video that plays")

    def __iter__(self) -> Iterator[Captured]:
        t0 = time.monotonic()
        period = 1.0 / self.fps if self.fps > 0 else 1.0 / 30.0
        first, self._first = self._first, None
        frames = _chain(first, self._it)
        for f in frames:
            if self.paced:
                due = t0 + (f.timestamp if f.timestamp is not None else f.number * period)
                wait = due - time.monotonic()
                if wait > 0:
                    time.sleep(wait)
            yield Captured(f, None, time.monotonic())

    def close(self) -> None:
        self._it.close()


def _chain(first, rest):
    if first is not None:
        yield first
    yield from rest


def open_replay(path, realtime: bool = True) -> ReplaySource:
    """Replay a video as if it were the camera.

    Parameters
    ----------
    path : str or PathLike
    realtime : bool
        At the video's own frame rate (frame ``k`` read at its presentation time from the
        start); False: as fast as the consumer takes the frames.

    Raises
    ------
    InputError
        Missing, empty or unreadable video, or one without a frame.
    """
    return ReplaySource(path, realtime)
