"""Writing a video atomically: frames go to a temporary file beside the output, which is
moved into place only when every frame was written (a failure leaves nothing behind)."""

from __future__ import annotations

import os
import tempfile
from pathlib import Path

import cv2
import numpy as np

from camcal.errors import InputError

__all__ = ["VideoWriter", "DEFAULT_FOURCC"]

#: Codec by container: what OpenCV's FFmpeg (the opencv-python wheel) can encode. H.264 is
#: missing from that wheel (its encoder is not bundled), so MP4 and MOV get MPEG-4 part 2.
DEFAULT_FOURCC = {".mp4": "mp4v", ".m4v": "mp4v", ".mov": "mp4v", ".avi": "MJPG",
                  ".mkv": "FFV1"}


class VideoWriter:
    """``with VideoWriter(path, fps, size) as w: w.write(frame)``; grey or BGR uint8 frames.

    Parameters
    ----------
    path : str or PathLike
        Output; its extension picks the container.
    fps : float
    size : (width, height)
    colour : bool
        BGR frames (else grey).
    fourcc : str, optional
        Four-character codec code (``"FFV1"`` lossless, ``"mp4v"``, ``"MJPG"``); default
        from the extension (:data:`DEFAULT_FOURCC`).

    Raises
    ------
    InputError
        The folder does not exist or is not writable, OpenCV has no encoder for the codec and
        container, a frame of another size.
    """

    def __init__(self, path, fps: float, size: tuple[int, int], colour: bool = False,
                 fourcc: str | None = None):
        self.path = Path(path)
        ext = self.path.suffix.lower()
        self.fourcc = fourcc or DEFAULT_FOURCC.get(ext)
        if self.fourcc is None or len(self.fourcc) != 4:
            raise InputError(f"cannot write {self.path}: give a video extension camcal writes "
                             f"({', '.join(sorted(DEFAULT_FOURCC))}) or a four-character codec")
        folder = self.path.parent
        if not folder.is_dir():
            raise InputError(f"cannot write {self.path}: folder {folder} does not exist")
        self.size = (int(size[0]), int(size[1]))
        self.colour = bool(colour)
        fd, tmp = tempfile.mkstemp(prefix=f".{self.path.stem}.", suffix=ext, dir=folder)
        os.close(fd)
        self.tmp = Path(tmp)
        self.frames = 0
        self._w = cv2.VideoWriter(str(self.tmp), cv2.VideoWriter_fourcc(*self.fourcc),
                                  float(fps) if fps and fps > 0 else 30.0, self.size,
                                  isColor=self.colour)
        if not self._w.isOpened():
            self._discard()
            raise InputError(f"cannot write {self.path}: this OpenCV has no {self.fourcc} "
                             f"encoder for {ext} files; try .mkv (FFV1), .avi (MJPG) or .mp4 "
                             "(mp4v)")

    def write(self, frame: np.ndarray) -> None:
        f = np.asarray(frame)
        if f.shape[1::-1] != self.size:
            raise InputError(f"{self.path}: frame {self.frames} is {f.shape[1]}x{f.shape[0]}, "
                             f"the video {self.size[0]}x{self.size[1]}")
        if f.dtype != np.uint8:
            raise InputError(f"{self.path}: frames must be 8-bit, got {f.dtype}")
        if self.colour and f.ndim == 2:
            f = cv2.cvtColor(f, cv2.COLOR_GRAY2BGR)
        elif not self.colour and f.ndim == 3:
            f = cv2.cvtColor(f, cv2.COLOR_BGR2GRAY if f.shape[2] == 3 else cv2.COLOR_BGRA2GRAY)
        self._w.write(np.ascontiguousarray(f))
        self.frames += 1

    def close(self) -> Path:
        """Finish the file and move it into place.

        Raises
        ------
        InputError
            The finished file cannot be moved onto ``path`` (it is then removed).
        """
        self._w.release()
        try:
            os.replace(self.tmp, self.path)
        except OSError as exc:
            self._discard()
            raise InputError(f"cannot write {self.path}: {exc.strerror or exc}; choose a "
                             "writable output path") from None
        return self.path

    def _discard(self) -> None:
        self._w.release() if hasattr(self, "_w") else None
        try:
            os.unlink(self.tmp)
        except OSError:
            pass

    def __enter__(self):
        return self

    def __exit__(self, kind, exc, tb) -> None:
        if kind is None:
            self.close()
        else:
            self._discard()
