"""Motion blur of a detected board, measured as the width of its edges in pixels.

Motion blur spreads an edge along the direction of motion only: an edge parallel to the motion
stays sharp, so a measure taking the steepest slope in any direction (as
:attr:`camcal.detection.Detection.sharpness` does) sees a board moving along one of its axes as
sharp. Here each edge is measured across itself. A chessboard (or ChArUco) edge between two
neighbouring corners separates a black and a white square; a grey-level profile through its
midpoint, along its normal, sampled every half pixel (bilinear), gives its width as the
profile's contrast (max - min) over its steepest slope: ``L`` for an edge spread into a linear
ramp ``L`` pixels wide, 1 to 1.5 px for a box-filtered sharp edge, about ``2.5 sigma`` for a
Gaussian blur of ``sigma``. The edges fall into two families (along the board's rows and along
its columns); a family's width is the median over its edges, and the board's edge width the
larger of the two: a motion of ``L`` pixels widens the family whose normal it is closer to by
at least ``0.7 L`` (at 45 degrees to both) and up to ``L``.

A lens and sensor blur every frame alike (the 13 left OpenCV sample images at 640x480 measure
2.0 to 3.0 px, sharp renders 1.0-1.5 px), so a frame is judged by the blur beyond the sharpest
board of the capture: ``blur = sqrt(width^2 - base^2)``, with ``base`` the smallest width seen
so far in the capture and at most :data:`BASE_PX` (motion widens a ramp roughly in quadrature
with the optics' own width; with ``BASE_PX`` = 2 px the softest sample image reads 2.2 px of
blur). On 640x480 renders a streak of ``L`` px in any direction read 0.55-1.0 ``L`` of blur,
and sharp frames under 1 px. A frame whose blur exceeds :data:`MAX_BLUR_PX` (3 px) is
rejected: a corner moving 3 px during the exposure is also displaced by the rolling shutter
of the camera that blurred it (the motion during the readout), which no calibration models.

Targets without square edges (circle grids, AprilGrids) are measured by
:func:`directional_widths`: the widths along 0, 45, 90 and 135 degrees in a patch around each
point (contrast over the largest difference between neighbouring pixels along the direction;
the diagonals over sqrt(2) pixels), the largest of the four directions' medians.
"""

from __future__ import annotations

import math

import cv2
import numpy as np

from camcal.detection.refine import _windows

__all__ = [
    "BASE_PX",
    "MAX_BLUR_PX",
    "blur_beyond",
    "board_edge_width",
    "directional_widths",
    "grid_edges",
    "object_edges",
    "profile_widths",
]

#: Largest edge width taken as the optics' own (the ``base`` of the module docstring), pixels.
BASE_PX = 2.0
#: Default largest motion blur of a kept frame, pixels (module docstring).
MAX_BLUR_PX = 3.0


def grid_edges(rows: int, cols: int) -> tuple[np.ndarray, np.ndarray]:
    """Neighbouring corners of a ``rows x cols`` grid in row-major order: two ``(m, 2)``
    index arrays, the edges along the rows and those along the columns."""
    idx = np.arange(rows * cols).reshape(rows, cols)
    along_rows = np.stack([idx[:, :-1].ravel(), idx[:, 1:].ravel()], axis=1)
    along_cols = np.stack([idx[:-1].ravel(), idx[1:].ravel()], axis=1)
    return along_rows, along_cols


def object_edges(object_points: np.ndarray, pitch: float) -> tuple[np.ndarray, np.ndarray]:
    """Neighbouring points of a square grid of pitch ``pitch`` (board units), found from their
    board coordinates (the points a detection kept, in any order): as :func:`grid_edges`."""
    obj = np.asarray(object_points, dtype=np.float64).reshape(-1, 3)
    g = np.rint(obj[:, :2] / pitch).astype(np.int64)
    g -= g.min(axis=0) if g.size else 0
    span = int(g[:, 1].max()) + 2 if g.size else 1
    key = g[:, 0] * span + g[:, 1]
    order = np.argsort(key)
    sk = key[order]
    out = []
    for step in (span, 1):  # +1 along x (the board's rows), then +1 along y
        pos = np.searchsorted(sk, key + step)
        pos = np.minimum(pos, max(sk.size - 1, 0))
        hit = sk[pos] == key + step if sk.size else np.zeros(0, bool)
        out.append(np.stack([np.flatnonzero(hit), order[pos[hit]]], axis=1))
    return out[0], out[1]


def profile_widths(gray: np.ndarray, pixels: np.ndarray, edges: np.ndarray) -> np.ndarray:
    """Width of each edge between two neighbouring corners, across the edge, pixels.

    Parameters
    ----------
    gray : (h, w) array
    pixels : (n, 2) array
        Corners (coarse ones do: a pixel off along the normal only shifts the profile).
    edges : (m, 2) int array
        Index pairs of neighbouring corners (:func:`grid_edges`, :func:`object_edges`).

    Returns
    -------
    (m,) array
        Contrast over the steepest slope of the profile through the edge's midpoint along its
        normal, half-pixel steps over ``+-0.4`` of the edge's length (2 to 12 px); NaN where
        the profile leaves the image, a corner is not finite, or the contrast is under 8 grey
        levels (0-255 scale).
    """
    p = np.asarray(pixels, dtype=np.float64).reshape(-1, 2)
    a, b = p[edges[:, 0]], p[edges[:, 1]]
    d = b - a
    length = np.hypot(d[:, 0], d[:, 1])
    with np.errstate(invalid="ignore", divide="ignore"):
        normal = np.stack([-d[:, 1], d[:, 0]], axis=1) / length[:, None]
    half = np.clip(0.4 * length, 2.0, 12.0)
    half = np.where(np.isfinite(half), half, 2.0)
    steps = np.arange(-24, 25) * 0.5  # +-12 px; each edge uses the part within its half
    mid = 0.5 * (a + b)
    pts = mid[:, None, :] + steps[None, :, None] * normal[:, None, :]
    h, w = gray.shape
    g = gray if gray.dtype in (np.uint8, np.uint16, np.float32) else gray.astype(np.float32)
    mx = np.nan_to_num(pts[..., 0], nan=-10.0).astype(np.float32)
    my = np.nan_to_num(pts[..., 1], nan=-10.0).astype(np.float32)
    prof = cv2.remap(g, mx, my, cv2.INTER_LINEAR, borderMode=cv2.BORDER_CONSTANT,
                     borderValue=0).astype(np.float32)
    within = np.abs(steps)[None, :] <= half[:, None]
    inside = ((mx >= 0) & (mx <= w - 1) & (my >= 0) & (my <= h - 1)) | ~within
    hi = np.where(within, prof, -np.inf).max(axis=1)
    lo = np.where(within, prof, np.inf).min(axis=1)
    slope = np.abs(np.diff(prof, axis=1)) * 2.0
    slope = np.where(within[:, 1:] & within[:, :-1], slope, 0.0).max(axis=1)
    contrast = hi - lo
    ok = inside.all(axis=1) & np.isfinite(length) & (contrast * (255.0 / _full_scale(g.dtype))
                                                     > 8.0) & (slope > 0)
    with np.errstate(invalid="ignore", divide="ignore"):
        return np.where(ok, contrast / slope, np.nan)


def board_edge_width(gray: np.ndarray, pixels: np.ndarray, families) -> tuple[float, float]:
    """A board's edge width: the larger of its two edge families' median widths, and the
    smaller (pixels); NaN when a family has no measurable edge.

    ``families``: the two index arrays of :func:`grid_edges` or :func:`object_edges`.
    """
    meds = []
    for e in families:
        wv = profile_widths(gray, pixels, e) if len(e) else np.zeros(0)
        wv = wv[np.isfinite(wv)]
        meds.append(float(np.median(wv)) if wv.size else float("nan"))
    if not all(math.isfinite(m) for m in meds):
        good = [m for m in meds if math.isfinite(m)]
        return (good[0], good[0]) if good else (float("nan"), float("nan"))
    return max(meds), min(meds)


def blur_beyond(width: float, base: float) -> float:
    """Motion blur beyond the optics' own width, pixels: ``sqrt(width^2 - base^2)`` (0 when
    the board is as sharp as the base)."""
    return math.sqrt(max(width * width - base * base, 0.0))


def patch_radius(pixels: np.ndarray, lo: int = 3, hi: int = 10) -> int:
    """Half-size of the patches of :func:`directional_widths`: 0.4 of the median distance
    between neighbouring points, clipped to ``[lo, hi]`` pixels."""
    p = np.asarray(pixels, dtype=np.float64).reshape(-1, 2)
    p = p[np.isfinite(p).all(axis=1)]
    if p.shape[0] < 2:
        return hi
    d = np.linalg.norm(p[:, None] - p[None], axis=-1)
    np.fill_diagonal(d, np.inf)
    return int(np.clip(round(0.4 * float(np.median(d.min(axis=1)))), lo, hi))


def directional_widths(gray: np.ndarray, pixels: np.ndarray, r: int | None = None) -> float:
    """Edge width of points without square edges (circle centres, tag corners), pixels: the
    largest over 0, 45, 90 and 135 degrees of the median over points of the patch contrast
    over the largest neighbour difference along the direction (module docstring); NaN when
    no point has a patch of at least 8 grey levels of contrast inside the image."""
    p = np.asarray(pixels, dtype=np.float64).reshape(-1, 2)
    p = p[np.isfinite(p).all(axis=1)]
    if r is None:
        r = patch_radius(p)
    k = 2 * r + 1
    h, w = gray.shape
    c = np.rint(p).astype(np.int64) - r
    inside = (c[:, 0] >= 0) & (c[:, 1] >= 0) & (c[:, 0] + k <= w) & (c[:, 1] + k <= h)
    if not inside.any():
        return float("nan")
    patch = _windows(np.ascontiguousarray(gray), k)[c[inside, 1], c[inside, 0]].astype(
        np.float32)
    contrast = patch.max(axis=(1, 2)) - patch.min(axis=(1, 2))
    s2 = np.float32(1.0 / math.sqrt(2.0))
    slopes = np.stack([
        np.abs(patch[:, :, 1:] - patch[:, :, :-1]).max(axis=(1, 2)),
        np.abs(patch[:, 1:, 1:] - patch[:, :-1, :-1]).max(axis=(1, 2)) * s2,
        np.abs(patch[:, 1:, :] - patch[:, :-1, :]).max(axis=(1, 2)),
        np.abs(patch[:, 1:, :-1] - patch[:, :-1, 1:]).max(axis=(1, 2)) * s2,
    ], axis=1)
    ok = (contrast * (255.0 / _full_scale(gray.dtype)) > 8.0) & (slopes.min(axis=1) > 0)
    if not ok.any():
        return float("nan")
    return float(np.median(contrast[ok, None] / slopes[ok], axis=0).max())


def _full_scale(dtype) -> float:
    if dtype == np.uint8:
        return 255.0
    if np.issubdtype(dtype, np.integer):
        return float(np.iinfo(dtype).max)
    return 255.0
