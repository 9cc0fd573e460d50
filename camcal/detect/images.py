"""Reading images for detection: any path or array to an 8-bit grey image, or a reason why not."""

from __future__ import annotations

import os

import cv2
import numpy as np

__all__ = ["to_gray", "read_gray"]


def to_gray(a) -> tuple[np.ndarray | None, str]:
    """An array (``(h, w)``, ``(h, w, 3)`` BGR or ``(h, w, 4)``; uint8, uint16 or float in
    ``[0, 1]``) as a contiguous uint8 grey image, or ``(None, reason)``."""
    try:
        a = np.asarray(a)
    except Exception as exc:  # noqa: BLE001 - anything unconvertible is a per-image failure
        return None, f"not an image array: {exc}"
    if a.ndim not in (2, 3) or a.size == 0 or min(a.shape[:2]) == 0:
        return None, f"empty or malformed image array of shape {a.shape}"
    if a.ndim == 3 and a.shape[2] not in (1, 3, 4):
        return None, f"image array of shape {a.shape} has {a.shape[2]} channels (need 1, 3 or 4)"
    if a.dtype == np.uint8:
        g = a
    elif a.dtype == np.uint16:
        g = (a >> 8).astype(np.uint8)
    elif np.issubdtype(a.dtype, np.floating):
        if not np.all(np.isfinite(a)):
            return None, "image array holds NaN or inf"
        scale = 255.0 if a.max() <= 1.0 else 1.0
        g = np.clip(a * scale, 0, 255).astype(np.uint8)
    elif np.issubdtype(a.dtype, np.integer) or a.dtype == bool:
        g = np.clip(a, 0, 255).astype(np.uint8)
    else:
        return None, f"unsupported image dtype {a.dtype}"
    if g.ndim == 3:
        if g.shape[2] == 1:
            g = g[..., 0]
        elif g.shape[2] == 3:
            g = cv2.cvtColor(np.ascontiguousarray(g), cv2.COLOR_BGR2GRAY)
        else:
            g = cv2.cvtColor(np.ascontiguousarray(g), cv2.COLOR_BGRA2GRAY)
    return np.ascontiguousarray(g), ""


def read_gray(path) -> tuple[np.ndarray | None, str]:
    """Read an image file as uint8 grey, or ``(None, reason)`` (missing, empty, unreadable)."""
    p = os.fspath(path)
    if not os.path.exists(p):
        return None, f"file not found: {p}"
    if os.path.isdir(p):
        return None, f"is a directory, not an image: {p}"
    if os.path.getsize(p) == 0:
        return None, f"empty file (0 bytes): {p}"
    try:
        img = cv2.imread(p, cv2.IMREAD_GRAYSCALE)
    except cv2.error as exc:
        return None, f"OpenCV could not decode {p}: {exc}"
    if img is None or img.size == 0:
        return None, f"not a readable image (unknown format or corrupt file): {p}"
    return img, ""
