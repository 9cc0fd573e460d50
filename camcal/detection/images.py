"""Reading images for detection: any path or array, of any bit depth, as grey levels.

OpenCV's detectors need 8 bits; sub-pixel refinement does better on every bit the sensor gave.
So an image becomes a :class:`Grey` pair: ``u8``, the 8-bit copy the detectors search, and
``fine``, the same image at full precision on the same 0-255 scale (the very same array when
the input already is 8-bit).

Scaling (issue: a 12-bit image in a uint16 array must not be shifted right by 8 bits, and a
float image above 1 must not be clipped):

* uint8: as is;
* other integers: full scale ``2**b - 1`` of the stated ``bit_depth`` ``b``, or else of the
  smallest bit depth of at least 8 that holds the image's maximum (a 12-bit sensor's values
  up to 4095 are 12-bit; a 16-bit image is 16-bit); negative values (signed types) are shifted
  to start at 0;
* float: ``[0, 1]`` when the values lie there, else their real range ``[min(0, lo), hi]``; a
  stated ``bit_depth`` means values in ``[0, 2**b - 1]`` (a 12-bit image stored as float).
"""

from __future__ import annotations

import os
from typing import NamedTuple

import cv2
import numpy as np

__all__ = ["Grey", "as_detection_image", "read_detection_image", "to_gray", "read_gray"]


class Grey(NamedTuple):
    """An image ready for detection.

    Attributes
    ----------
    u8 : (h, w) uint8 array
        What OpenCV's detectors search.
    fine : (h, w) uint8 or float32 array
        The same image, grey levels on the 0-255 scale at the source's full precision (``u8``
        itself for 8-bit sources); sub-pixel refinement samples it.
    """

    u8: np.ndarray
    fine: np.ndarray


def _check_depth(bit_depth):
    if bit_depth is None:
        return None
    if int(bit_depth) != bit_depth or not (1 <= bit_depth <= 32):
        return f"bit_depth must be an integer from 1 to 32, got {bit_depth!r}"
    return None


def _scaled(a: np.ndarray, bit_depth: int | None) -> tuple[np.ndarray | None, str]:
    """Grey levels on the 0-255 scale (uint8 when exact, else float32), or a reason."""
    if a.dtype == np.uint8 and bit_depth in (None, 8):
        return a, ""
    if a.dtype == bool:
        return a.astype(np.uint8) * np.uint8(255), ""
    if np.issubdtype(a.dtype, np.floating):
        if not np.all(np.isfinite(a)):
            return None, "image array holds NaN or inf"
        lo, hi = float(a.min()), float(a.max())
        if bit_depth is not None:
            lo, hi = 0.0, float(2**bit_depth - 1)
        elif lo >= 0.0 and hi <= 1.0:
            lo, hi = 0.0, 1.0
        else:
            lo = min(0.0, lo)
    elif np.issubdtype(a.dtype, np.integer):
        lo = min(0, int(a.min()))
        top = int(a.max()) - lo
        bits = int(bit_depth) if bit_depth is not None else max(8, top.bit_length())
        hi = float(lo + 2**bits - 1)
    else:
        return None, f"unsupported image dtype {a.dtype}"
    if hi <= lo:
        hi = lo + 1.0
    g = (a.astype(np.float32) - np.float32(lo)) * np.float32(255.0 / (hi - lo))
    return np.clip(g, 0.0, 255.0, out=g), ""


def _to_grey_channels(g: np.ndarray) -> np.ndarray:
    if g.ndim == 3:
        if g.shape[2] == 1:
            g = g[..., 0]
        elif g.shape[2] == 3:
            g = cv2.cvtColor(np.ascontiguousarray(g), cv2.COLOR_BGR2GRAY)
        else:
            g = cv2.cvtColor(np.ascontiguousarray(g), cv2.COLOR_BGRA2GRAY)
    return np.ascontiguousarray(g)


def as_detection_image(a, bit_depth: int | None = None) -> tuple[Grey | None, str]:
    """An array as a :class:`Grey` image, or ``(None, reason)``.

    Parameters
    ----------
    a : array_like
        ``(h, w)``, ``(h, w, 3)`` BGR or ``(h, w, 4)`` BGRA; uint8, any other integer type,
        bool, or float (see the module docstring for the scaling).
    bit_depth : int, optional
        Bits per sample of the source (e.g. 12 for a 12-bit sensor in a uint16 array); by
        default inferred from the values.
    """
    bad = _check_depth(bit_depth)
    if bad:
        return None, bad
    try:
        a = np.asarray(a)
    except Exception as exc:  # noqa: BLE001 - anything unconvertible is a per-image failure
        return None, f"not an image array: {exc}"
    if a.ndim not in (2, 3) or a.size == 0 or min(a.shape[:2]) == 0:
        return None, f"empty or malformed image array of shape {a.shape}"
    if a.ndim == 3 and a.shape[2] not in (1, 3, 4):
        return None, f"image array of shape {a.shape} has {a.shape[2]} channels (need 1, 3 or 4)"
    g, reason = _scaled(a, bit_depth)
    if g is None:
        return None, reason
    fine = _to_grey_channels(g)
    if fine.dtype == np.uint8:
        return Grey(fine, fine), ""
    u8 = np.empty(fine.shape, np.uint8)
    np.rint(fine, out=u8, casting="unsafe")
    return Grey(u8, fine), ""


def read_detection_image(path, bit_depth: int | None = None) -> tuple[Grey | None, str]:
    """Read an image file as :class:`Grey` at its full bit depth (16-bit PNG/TIFF stay 16-bit
    until scaled), or ``(None, reason)`` (missing, empty, unreadable). A frame address
    ``"capture.mp4#123"`` reads frame 123 of the video (:mod:`camcal.frames.address`)."""
    p = os.fspath(path)
    if "#" in p:
        from camcal.frames.address import parse_address

        if parse_address(p)[1] is not None:
            return _read_video_frame(p, bit_depth)
    if not os.path.exists(p):
        return None, f"file not found: {p}"
    if os.path.isdir(p):
        return None, f"is a directory, not an image: {p}"
    if os.path.getsize(p) == 0:
        return None, f"empty file (0 bytes): {p}"
    try:
        img = cv2.imread(p, cv2.IMREAD_GRAYSCALE | cv2.IMREAD_ANYDEPTH)
    except cv2.error as exc:
        return None, f"OpenCV could not decode {p}: {exc}"
    if img is None or img.size == 0:
        return None, f"not a readable image (unknown format or corrupt file): {p}"
    return as_detection_image(img, bit_depth)


def _read_video_frame(address: str, bit_depth):
    from camcal.errors import InputError
    from camcal.frames.sources import read_frame

    try:
        img = read_frame(address, grey=True)
    except InputError as exc:
        return None, str(exc)
    return as_detection_image(img, bit_depth)


def to_gray(a, bit_depth: int | None = None) -> tuple[np.ndarray | None, str]:
    """An array as a uint8 grey image (scaled as :func:`as_detection_image`), or
    ``(None, reason)``."""
    g, reason = as_detection_image(a, bit_depth)
    return (None, reason) if g is None else (g.u8, "")


def read_gray(path, bit_depth: int | None = None) -> tuple[np.ndarray | None, str]:
    """Read an image file (or a video's frame, ``"capture.mp4#123"``) as uint8 grey (scaled as
    :func:`as_detection_image`), or ``(None, reason)``."""
    g, reason = read_detection_image(path, bit_depth)
    return (None, reason) if g is None else (g.u8, "")
