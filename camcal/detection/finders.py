"""Per-target finders: OpenCV's detectors on reduced copies, refinement at full resolution.

Every finder takes a :class:`~camcal.detection.images.Grey` image and a
:class:`~camcal.targets.Target` and returns a :class:`Found`. The coarse search runs on copies
reduced by an integer factor (bounded time on empty, dark or huge images); the sub-pixel
refinement (:mod:`camcal.detection.refine`) on the full-resolution, full-bit-depth image.

Chessboards: a ladder of searches, each tried only when the ones before failed, every one
bounded by the size of the copy it runs on (no wall-clock limits: a result must not depend on
the machine's load):

0. OpenCV's classic quad search (plain flags) on a copy of at most ``coarse_side`` (320)
   pixels, where it is smaller than the copy of rung 1: the search's cost grows with the
   quads the background offers as much as with the board, so on OpenCV's 26 sample images
   (640x480, a room behind the board) it took 2.1 ms of CPU on average with this rung first
   against 4.0 ms on the image itself (0.7-4.4 ms where it found the board, 24 of 26; 9.6 ms
   on the image itself where the room is busiest), and a miss costs that small search only;
1. OpenCV's classic quad search (``findChessboardCorners``, plain flags) on a copy of at most
   ``detect_side`` (640) pixels; it is super-linear in the number of quads and can take
   seconds on board-like clutter at full resolution;
2. the same on a copy of at most ``fallback_side`` (1024) pixels (steep views lose their far
   squares on the small copy);
3. the sector-based detector (``findChessboardCornersSB``, Duda & Frese, BMVC 2018), which
   copes better with blur, uneven light and steep tilts, with histogram normalisation, once,
   on the medium copy of rung 2 (at most ``fallback_side`` pixels): on rendered views (the
   hard sets scaled to 1024-1280 px, blurred and distant boards at 1280 and 4000 px) it found
   every board SB found on the small copy, and more, and an image without a board pays for
   one SB search instead of two (SB is the costliest search of the ladder, growing with the
   pixel count). On an image no larger than the small copy (nothing finer exists): with
   normalisation, then with its sub-pixel ``ACCURACY`` flag, which found more than twice as
   many steep views of rendered 640x480 images;
4. both detectors on a copy undistorted by a generic barrel model and shrunk inside a margin:
   strong barrel distortion bends the rows beyond what the detectors accept, and both reject
   boards whose corners come within a few pixels of the frame (a board cut by the image
   border), which the margin undoes (on rendered boards 2-5 px from the border it found 20
   of 20, OpenCV's two detectors 3); SB there only when a classic search saw a quarter of
   the board, so that an image without one pays a few milliseconds for this rung;
5. on an image larger than the small copy, SB on the copies earlier versions searched before
   rung 3 replaced them: the small copy, and the finer one (the medium size's integer
   reduction where that is finer than the small copy's, else one step finer than it: the
   image itself at 1280 px), where that is not rung 3's copy. A detection must never lose a
   board an earlier version found (``python bench/detect.py --baseline DIR`` lists them):
   on the steep views at 1280x960 SB on the medium copy missed three boards SB found on the
   image itself, and found one it missed. An image without a board pays for these two SB
   searches (0.05-0.3 s at 1280x960).

A grid a rung returns is accepted only if its cells alternate black and white (a detector
asked for fewer corners than the board has can string a grid through every other line) and
its corners survive refinement; otherwise the ladder goes on.

The SB detector builds a randomised k-d tree (FLANN) from OpenCV's per-thread random generator,
whose state every earlier call advances: the same image could give a different board, or none,
depending on what the process had detected before (so on the worker count and the order the
workers took the images). Every SB call here reseeds that generator first.

ChArUco (Garrido-Jurado et al., Pattern Recognition 47(6), 2014) and AprilGrid (AprilTag 36h11,
Olson, ICRA 2011, in Kalibr's layout, Furgale et al., IROS 2013): OpenCV's ArUco detectors on a
copy of at most ``2 fallback_side`` pixels; circle grids: ``findCirclesGrid`` on a copy of at
most ``fallback_side`` pixels.

Coordinates between a copy reduced by ``k`` and the full image follow the pixel-centre
convention: ``u_full = k (u_small + 0.5) - 0.5``.
"""

from __future__ import annotations

import math
from functools import lru_cache
from typing import NamedTuple

import cv2
import numpy as np

from camcal._rows import finite_rows, norms
from camcal._stats import median, small_median
from camcal.detection._serial import hold, native
from camcal.detection.images import Grey
from camcal.detection.refine import (
    METHODS,
    HomographyDesign,
    Window,
    _apply,
    _fit_homographies,
    _windows,
    homography_design,
    neighbours,
    refine,
)
from camcal.targets import AprilGrid, Charuco, Chessboard, CircleGrid, Target

__all__ = [
    "find",
    "reduce",
    "sharpness",
    "FinderOptions",
    "Found",
    "coarse_chessboard",
    "drop_inconsistent",
    "REFINEMENT",
]

# The refinement each board type gets by default: the one rendered truth measured as the more
# accurate (bench/detect.py prints the comparison).
REFINEMENT = {Chessboard: "symmetry", Charuco: "symmetry", AprilGrid: "symmetry"}

_SB_SEED = 0x5EED  # see the module docstring: every SB call starts from this generator state


class FinderOptions:
    """Tuning of the finders (defaults suit 0.3 - 50 Mpixel images).

    Attributes
    ----------
    coarse_side : int
        Long side of the copy the first classic search runs on (rung 0 of the chessboard
        ladder), pixels; 0 skips that rung.
    detect_side : int
        Long side of the reduced copy the fast detector runs on, pixels (OpenCV's classic
        chessboard search grows steeply with image size on board-like clutter: 0.2 s at 640
        px, 3 s at 1280 px).
    fallback_side : int
        Long side of the copy the robust detectors (chessboard SB, markers) run on.
    max_window : int
        Largest half-window of the sub-pixel refinement, pixels.
    min_points : int
        Fewest points a partial (coded) target must show to count as found.
    refine : str
        ``"auto"`` (the better method per board type, :data:`REFINEMENT`), or one of
        ``"symmetry"``, ``"saddle"``, ``"subpix"`` (see :mod:`camcal.detection.refine`).
    retries : bool
        Run the slower rungs of the chessboard ladder (4. in the module docstring) when the
        fast searches fail.
    """

    def __init__(self, detect_side=640, fallback_side=1024, max_window=10, min_points=4,
                 refine="auto", retries=True, coarse_side=320):
        self.coarse_side = int(coarse_side)
        self.detect_side = int(detect_side)
        self.fallback_side = int(fallback_side)
        self.max_window = int(max_window)
        self.min_points = int(min_points)
        if refine != "auto" and refine not in METHODS:
            raise ValueError(f"refine must be 'auto' or one of {METHODS}, got {refine!r}")
        self.refine = refine
        self.retries = bool(retries)

    def method(self, target: Target) -> str:
        return REFINEMENT.get(type(target), "symmetry") if self.refine == "auto" else self.refine


class Found(NamedTuple):
    """What a finder returns.

    Attributes
    ----------
    ids : (n,) int array or None
    pixels : (n, 2) array or None
    ambiguous : bool
    reason : str
        Why nothing was found (empty when found).
    warnings : tuple of str
        Corners dropped with their reason, a board larger than the spec, ...
    continues : tuple of str
        Sides of the board frame (``"-x"``, ``"+x"``, ``"-y"``, ``"+y"``) beyond which the
        chessboard pattern goes on: the printed board is larger than the spec.
    """

    ids: np.ndarray | None
    pixels: np.ndarray | None
    ambiguous: bool = False
    reason: str = ""
    warnings: tuple = ()
    continues: tuple = ()


def _none(reason: str) -> Found:
    return Found(None, None, False, reason)


def _factor(shape, max_side: int) -> int:
    return max(1, math.ceil(max(shape) / max_side))


def reduce(gray: np.ndarray, max_side: int, factor: int | None = None):
    """Box-averaged copy reduced by the smallest integer factor ``k`` that brings the long side
    to at most ``max_side``; returns ``(small, 1/k, 1/k)`` (the image itself when already
    small). An integer factor keeps OpenCV's area resampling on its fast path and makes the
    pixel mapping exact: small pixel ``i`` averages full pixels ``k i .. k i + k - 1`` (a few
    trailing rows/columns are dropped)."""
    h, w = gray.shape
    k = _factor(gray.shape, max_side) if factor is None else int(factor)
    if k <= 1:
        return gray, 1.0, 1.0
    sw, sh = w // k, h // k
    with native():
        small = cv2.resize(gray[: sh * k, : sw * k], (sw, sh), interpolation=cv2.INTER_AREA)
    return small, 1.0 / k, 1.0 / k


def _resize_to(gray: np.ndarray, max_side: int):
    """Area-resampled copy with its long side at most ``max_side`` (any scale, not only integer
    factors); returns ``(copy, sx, sy)`` with the exact per-axis scales of the resize."""
    h, w = gray.shape
    s = min(1.0, max_side / max(h, w))
    if s >= 1.0:
        return gray, 1.0, 1.0
    sw, sh = max(1, round(w * s)), max(1, round(h * s))
    with native():
        out = cv2.resize(gray, (sw, sh), interpolation=cv2.INTER_AREA)
    return out, sw / w, sh / h


def _medium(gray: np.ndarray, max_side: int):
    """The copy of at most ``max_side`` pixels the second classic search and the finer SB
    search share: reduced by an integer factor where that keeps at least three quarters of
    ``max_side`` (a 4000 px image: 1000 px, three times faster to make than an area resize to
    1024 px), else area-resampled to ``max_side`` (a 1280 px image: 1024 px, where the integer
    factor 2 would give no more than the small copy). Returns ``(copy, sx, sy)``."""
    k = _factor(gray.shape, max_side)
    if k > 1 and max(gray.shape) // k >= 0.75 * max_side:
        return reduce(gray, max_side, factor=k)
    return _resize_to(gray, max_side)


def _to_full(pts: np.ndarray, sx: float, sy: float) -> np.ndarray:
    out = np.empty_like(pts, dtype=np.float64)
    out[:, 0] = (pts[:, 0] + 0.5) / sx - 0.5
    out[:, 1] = (pts[:, 1] + 0.5) / sy - 0.5
    return out


def sharpness(gray: np.ndarray, pixels: np.ndarray, r: int = 4) -> float:
    """Median over points of max |grad I| / (max I - min I) in a ``(2r+1)^2`` patch, 1/px.

    The gradient is ``np.gradient``'s: central differences inside the patch, one-sided on its
    rim."""
    if pixels.shape[0] == 0:
        return float("nan")
    h, w = gray.shape
    c = np.rint(pixels).astype(np.int64)
    if c.min() >= r and c[:, 0].max() + r < w and c[:, 1].max() + r < h:
        patch = _windows(gray, 2 * r + 1)[c[:, 1] - r, c[:, 0] - r]
    else:
        off = np.arange(-r, r + 1)
        ys = np.clip(c[:, 1, None, None] + off[None, :, None], 0, h - 1)
        xs = np.clip(c[:, 0, None, None] + off[None, None, :], 0, w - 1)
        patch = gray[ys, xs]
    m = patch.shape[0]
    flat = patch.reshape(m, -1)
    contrast = flat.max(axis=1).astype(np.float64) - flat.min(axis=1)
    if patch.dtype == np.uint8:
        # In integers, as one difference of two gathers per sample and axis: exact, and the
        # steepest slope is then the square root of one exact sum of squares per point
        # (np.hypot on each sample is the costliest step of the float version, and rounds the
        # same values).
        plus, minus, scale = _gradient_taps(2 * r + 1)
        p = flat.astype(np.int32)
        d = np.take(p, plus, axis=1)
        d -= np.take(p, minus, axis=1)
        d *= scale
        d *= d
        k = flat.shape[1]
        g2 = np.add(d[:, :k], d[:, k:]).max(axis=1)
        slope = 0.5 * np.sqrt(g2.astype(np.float64))
    else:
        slope = np.hypot(*_gradient(patch.astype(np.float64))).max(axis=(1, 2))
    keep = contrast > 8
    return small_median(slope[keep] / contrast[keep]) if keep.any() else float("nan")


@lru_cache(maxsize=4)
def _gradient_taps(k: int):
    """Twice np.gradient's differences on a flat ``k x k`` patch as ``scale (p[plus] -
    p[minus])``, along x then along y: three ``(2 k^2,)`` arrays (central differences inside,
    twice the one-sided difference on the rim)."""
    flat = np.arange(k * k)
    j, i = np.divmod(flat, k)  # row j, column i of each flat sample
    plus, minus, scale = [], [], []
    for pos, step in ((i, 1), (j, k)):
        lo, hi = pos == 0, pos == k - 1
        plus.append(np.where(hi, flat, flat + step))
        minus.append(np.where(lo, flat, flat - step))
        scale.append(np.where(lo | hi, 2, 1))
    out = (np.concatenate(plus), np.concatenate(minus), np.concatenate(scale).astype(np.int32))
    for a in out:
        a.setflags(write=False)
    return out


def _gradient(p: np.ndarray):
    """np.gradient of ``(m, k, k)`` float patches along x and y, without its per-call
    overhead."""
    gx = np.empty_like(p)
    gy = np.empty_like(p)
    gx[:, :, 1:-1] = p[:, :, 2:] - p[:, :, :-2]
    gx[:, :, 1:-1] /= 2.0
    gx[:, :, 0] = p[:, :, 1] - p[:, :, 0]
    gx[:, :, -1] = p[:, :, -1] - p[:, :, -2]
    gy[:, 1:-1] = p[:, 2:] - p[:, :-2]
    gy[:, 1:-1] /= 2.0
    gy[:, 0] = p[:, 1] - p[:, 0]
    gy[:, -1] = p[:, -1] - p[:, -2]
    return gx, gy


def _bilinear(gray: np.ndarray, p: np.ndarray) -> np.ndarray:
    """Bilinear grey levels (float64) at ``(n, 2)`` points, clamped into the image."""
    h, w = gray.shape
    x = np.minimum(np.maximum(p[:, 0], 0), w - 1.001)
    y = np.minimum(np.maximum(p[:, 1], 0), h - 1.001)
    x0, y0 = np.floor(x).astype(np.intp), np.floor(y).astype(np.intp)
    fx, fy = x - x0, y - y0
    # index first, convert the few samples (never the whole image): the four neighbours in
    # one gather where the image is one block of memory
    if gray.flags.c_contiguous:
        i = y0 * w + x0
        g00, g01, g10, g11 = np.take(gray.reshape(-1), np.stack([i, i + 1, i + w, i + w + 1])
                                     ).astype(np.float64)
    else:
        g00, g01 = gray[y0, x0].astype(np.float64), gray[y0, x0 + 1].astype(np.float64)
        g10, g11 = gray[y0 + 1, x0].astype(np.float64), gray[y0 + 1, x0 + 1].astype(np.float64)
    ax, ay = 1 - fx, 1 - fy
    return g00 * ax * ay + g01 * fx * ay + g10 * ax * fy + g11 * fx * fy


# --- chessboard: the coarse ladder ------------------------------------------------------------


def _classic(img, size):
    with native():
        found, corners = cv2.findChessboardCorners(img, size, flags=0)
    return bool(found), corners


def _sb(img, size, flags):
    cv2.setRNGSeed(_SB_SEED)
    with native():
        found, corners = cv2.findChessboardCornersSB(img, size, flags=flags)
    return bool(found), corners


@lru_cache(maxsize=8)
def _barrel_maps(w: int, h: int, lam: float, pad: float):
    """Maps of a copy undistorted by the division model ``r_u = r_d / (1 + lam r_d^2)``
    (radii in half-diagonals about the image centre; ``lam < 0`` undoes barrel distortion) and
    shrunk so that the whole undistorted image plus a margin ``pad`` (a fraction) fits the
    same frame. Returns ``(map_x, map_y, scale)``: the copy's pixel ``q`` shows source pixel
    ``map(q)``, and ``scale`` maps copy radii to undistorted radii."""
    cx, cy = (w - 1) / 2.0, (h - 1) / 2.0
    half_diag = np.hypot(cx, cy)
    scale = (1.0 + pad) / (1.0 + lam)  # copy radius 1 (its corner) sees r_u = scale
    yy, xx = np.mgrid[0:h, 0:w].astype(np.float64)
    ux, uy = (xx - cx) / half_diag * scale, (yy - cy) / half_diag * scale
    f = _distort_factor(np.hypot(ux, uy), lam)
    mx = (cx + ux * f * half_diag).astype(np.float32)
    my = (cy + uy * f * half_diag).astype(np.float32)
    return mx, my, scale


def _distort_factor(ru: np.ndarray, lam: float) -> np.ndarray:
    """``r_d / r_u`` of the division model, solving ``lam r_u r_d^2 - r_d + r_u = 0``."""
    ru = np.asarray(ru, dtype=np.float64)
    with np.errstate(invalid="ignore", divide="ignore"):
        disc = np.sqrt(np.maximum(1.0 - 4.0 * lam * ru * ru, 0.0))
        f = np.where(ru * abs(lam) > 1e-12, (1.0 - disc) / (2.0 * lam * ru * ru), 1.0)
    return f


def _from_barrel_copy(pts: np.ndarray, w: int, h: int, lam: float, scale: float) -> np.ndarray:
    """Points of the undistorted copy back to the source copy (the maps' exact formula)."""
    cx, cy = (w - 1) / 2.0, (h - 1) / 2.0
    half_diag = np.hypot(cx, cy)
    ux = (pts[:, 0] - cx) / half_diag * scale
    uy = (pts[:, 1] - cy) / half_diag * scale
    f = _distort_factor(np.hypot(ux, uy), lam)
    return np.stack([cx + ux * f * half_diag, cy + uy * f * half_diag], axis=-1)


_BARREL = -0.2  # a strong barrel lens (OpenCV k1 about -0.35 at a 90-degree field of view)
_PAD = 0.06


def coarse_chessboard(gray: np.ndarray, t: Chessboard, opt: FinderOptions | None = None):
    """The first result of the ladder (module docstring) on a uint8 image, before refinement.

    Returns
    -------
    pixels : (cols rows, 2) array or None
        Full-resolution pixels in OpenCV's order (not yet canonical), None when no rung found
        the board.
    rung : str
        Which search found it (empty when none did).
    """
    for pts, rung in _ladder(gray, t, opt or FinderOptions()):
        return pts, rung
    return None, ""


def _ladder(gray: np.ndarray, t: Chessboard, opt: FinderOptions):
    """Yield ``(pixels, rung)`` for each search of the ladder that finds a board, in order;
    the caller stops at the first it accepts (a detector can return a grid that is not the
    board: SB asked for a smaller size than the board's sometimes strings every other row)."""
    size = (t.cols, t.rows)
    k1 = _factor(gray.shape, opt.detect_side)
    small, sx, sy = reduce(gray, opt.detect_side)
    seen = 0
    if opt.coarse_side > 0 and _factor(small.shape, opt.coarse_side) > 1:
        # 0. The classic search on the coarse copy (module docstring), reduced from the small
        # one: block means of block means are the block means of the image, and the pixel
        # mappings compose.
        coarse, cx, cy = reduce(small, opt.coarse_side)
        found, corners = _classic(coarse, size)
        seen = _count(corners)
        if found:
            yield _to_full(_to_full(_pts(corners), cx, cy), sx, sy), "classic-coarse"
    # 1-2. The plain classic quad search: cost bounded by the copy's size. No adaptive
    # threshold and no normalisation: they find no more boards on the small copy but can make
    # a hard view cost half a second (the search retries every threshold and dilation). Nor
    # FAST_CHECK: on steep views it rejects boards the search then finds in a millisecond.
    # A failed classic search still returns the corners it could order: how many tells
    # whether a board is there at all (used to gate the slowest rung).
    found, corners = _classic(small, size)
    seen = max(seen, _count(corners))
    if found:
        yield _to_full(_pts(corners), sx, sy), "classic"
    if k1 > 1:
        medium, mx, my = _medium(gray, opt.fallback_side)
        found, corners = _classic(medium, size)
        seen = max(seen, _count(corners))
        if found:
            yield _to_full(_pts(corners), mx, my), "classic-fine"
    # 3. The sector-based detector: once, on the medium copy, where there is one (it found
    # every board that SB found on the small copy, and more); else twice on the image itself.
    if k1 > 1:
        found, corners = _sb(medium, size, cv2.CALIB_CB_NORMALIZE_IMAGE)
        if found:
            yield _to_full(_pts(corners), mx, my), "sb-fine"
    else:
        found, corners = _sb(small, size, cv2.CALIB_CB_NORMALIZE_IMAGE)
        if found:
            yield _to_full(_pts(corners), sx, sy), "sb"
        found, corners = _sb(gray, size, cv2.CALIB_CB_ACCURACY)
        if found:
            yield _pts(corners), "sb-accuracy"
    if not opt.retries:
        return
    # 4. An undistorted copy with a margin, at the small copy's resolution: the classic search
    # always (a few milliseconds), SB only where a classic search saw a quarter of the board
    # (SB costs 0.03-0.1 s on an empty 640 px copy, and every image without a board pays it).
    h, w = small.shape
    map_x, map_y, scale = _barrel_maps(w, h, _BARREL, _PAD)
    with native():
        und = cv2.remap(small, map_x, map_y, cv2.INTER_LINEAR, borderMode=cv2.BORDER_REPLICATE)
    found, corners = _classic(und, size)
    seen = max(seen, _count(corners))
    if found:
        yield _to_full(_from_barrel_copy(_pts(corners), w, h, _BARREL, scale), sx, sy), (
            "classic-undistorted")
    if 4 * seen >= t.n_points:
        found, corners = _sb(und, size, cv2.CALIB_CB_NORMALIZE_IMAGE)
        if found:
            yield _to_full(_from_barrel_copy(_pts(corners), w, h, _BARREL, scale), sx, sy), (
                "sb-undistorted")
    if k1 > 1:
        # 5. The SB searches of earlier versions that rung 3 replaced (module docstring).
        found, corners = _sb(small, size, cv2.CALIB_CB_NORMALIZE_IMAGE)
        if found:
            yield _to_full(_pts(corners), sx, sy), "sb"
        k = _finer_factor(gray.shape, opt)
        if k != _medium_factor(gray.shape, opt.fallback_side):
            finer, fx, fy = reduce(gray, 0, factor=k)
            found, corners = _sb(finer, size, cv2.CALIB_CB_NORMALIZE_IMAGE)
            if found:
                yield _to_full(_pts(corners), fx, fy), "sb-finer"


def _finer_factor(shape, opt: FinderOptions) -> int:
    """The reduction of the finer SB copy of rung 5: the medium size's integer factor where
    that is finer than the small copy's, else one step finer than the small copy."""
    k1 = _factor(shape, opt.detect_side)
    k2 = _factor(shape, opt.fallback_side)
    return k2 if k2 < k1 else k1 - 1


def _medium_factor(shape, max_side: int):
    """The integer factor :func:`_medium` reduces by, or None where it resamples."""
    k = _factor(shape, max_side)
    return k if k > 1 and max(shape) // k >= 0.75 * max_side else None


def _count(corners) -> int:
    return 0 if corners is None else int(np.asarray(corners).size // 2)


def _pts(corners) -> np.ndarray:
    return np.asarray(corners, dtype=np.float64).reshape(-1, 2)


def _cell_greys(gray, P: np.ndarray) -> np.ndarray:
    """Grey level at the centre of each cell of a ``(rows, cols, 2)`` corner grid."""
    c = 0.25 * (P[:-1, :-1] + P[1:, :-1] + P[:-1, 1:] + P[1:, 1:])
    return _bilinear(gray, c.reshape(-1, 2)).reshape(c.shape[:2])


def _canonical_order(P: np.ndarray, g: np.ndarray, t: Chessboard) -> np.ndarray:
    """Index order that puts a ``(rows, cols, 2)`` corner grid into the target's frame.

    Handedness: the board's x and y axes appear counter-clockwise-to-clockwise as in a front
    view (image cross product of the x and y edges positive, since v points down); a mirrored
    ordering is fixed by reversing the rows. Colour: the inner square right-below corner
    ``(i, j)`` is black iff ``i + j`` is even (corner 0's outer square is black), so when
    ``cols + rows`` is odd the mean grey ``g`` of the expected-black cells decides between the
    two orderings related by a half turn.
    """
    idx = np.arange(t.rows * t.cols).reshape(t.rows, t.cols)
    ex = P[0, -1] - P[0, 0]
    ey = P[-1, 0] - P[0, 0]
    if ex[0] * ey[1] - ex[1] * ey[0] < 0:
        idx, g = idx[:, ::-1], g[:, ::-1]
    if (t.cols + t.rows) % 2 == 1:
        black = _parity(g.shape)
        if g[black].mean() > g[~black].mean():
            idx = idx[::-1, ::-1]
    return idx.ravel()


def _chessboard_window(t: Chessboard) -> Window:
    # Within 0.45 of a square of a corner the board is two straight edges crossing (the
    # outer row of squares is a whole square wide, so this holds at the board's edge too).
    return Window(half=0.45 * t.square, radius=1.5 * t.square, pitch=t.square)


def _find_chessboard(img: Grey, t: Chessboard, opt: FinderOptions) -> Found:
    win = _chessboard_window(t)
    for coarse, _ in _ladder(img.u8, t, opt):
        hold()  # the numpy part of this image begins (camcal.detection._serial)
        P = coarse.reshape(t.rows, t.cols, 2)
        g = _cell_greys(img.u8, P)
        contrast = _is_chessboard(g)
        if not contrast:
            continue
        coarse = coarse[_canonical_order(P, g, t)]
        pts, notes = refine(img.fine, coarse, t.object_points, win, opt.method(t),
                            opt.max_window, grid=(t.rows, t.cols))
        if len(notes) > _MAX_DROPPED * t.n_points:
            continue  # not the board: most of its "corners" are no X-junctions
        filled = np.where(np.isfinite(pts), pts, coarse) if notes else pts  # NaN: dropped
        continues = grid_continues(img.fine, filled, t, contrast=contrast, rough=bool(notes))
        warnings = [why for _, why in notes]
        if continues:
            warnings.append(_larger_warning(t, continues))
        return Found(t.ids.copy(), pts, not t.orientation_unique, "", tuple(warnings),
                     continues)
    return _none(f"no {t.cols}x{t.rows} chessboard found")


def _is_chessboard(g: np.ndarray, min_contrast: float = 10.0) -> float:
    """Whether a grid of corners is a chessboard, from the grey levels ``g`` at its cell
    centres: they must split into two classes by their parity (at least 90 % of the cells on
    their class's side of the midpoint, the classes at least ``min_contrast`` grey levels
    apart). A detector asked for the wrong size can return a grid through every other line or
    along the board's edge, whose cells are not alternately black and white. Returns the
    contrast between the classes, or 0 when it is not a chessboard."""
    even = _parity(g.shape)
    a, b = small_median(g[even]), small_median(g[~even])
    if not abs(a - b) >= min_contrast:  # NaN (no cells of a class, or NaN greys): not one
        return 0.0
    mid = 0.5 * (a + b)
    d = g - mid
    right = np.where(even, d * (a - mid) > 0, d * (b - mid) > 0)
    return abs(a - b) if right.sum() / right.size >= 0.9 else 0.0


@lru_cache(maxsize=16)
def _parity(shape) -> np.ndarray:
    """``(rows, cols)`` bool: the cells ``(j, i)`` with ``i + j`` even."""
    j, i = np.indices(shape)
    even = (i + j) % 2 == 0
    even.setflags(write=False)
    return even


_MAX_DROPPED = 0.1  # a detection that loses more of its corners in refinement is rejected


# --- a board larger than the spec ----------------------------------------------------------------

_SIDES = {"-x": "before its first column", "+x": "beyond its last column",
          "-y": "above its first row", "+y": "below its last row"}


def _larger_warning(t: Chessboard, sides) -> str:
    dx = sum(s in sides for s in ("-x", "+x"))
    dy = sum(s in sides for s in ("-y", "+y"))
    where = " and ".join(_SIDES[s] for s in sides)
    return (f"the chessboard pattern continues {where}: the board is larger than the "
            f"{t.cols}x{t.rows} inner corners of {t.spec} (at least "
            f"{t.cols + dx}x{t.rows + dy}); count the inner corners and fix the target spec")


def grid_continues(gray: np.ndarray, pixels: np.ndarray, t: Chessboard,
                   min_score: float = 0.5, contrast: float | None = None,
                   rough: bool = False) -> tuple:
    """Sides of the found corner grid beyond which the chessboard pattern goes on.

    On each side, the next line of corners (one square beyond the outermost detected one) is
    predicted from the nearest three lines, and each predicted point is tested
    for an X-junction: grey levels ``q`` sampled 0.3 squares diagonally into its four
    quadrants must be equal across the point (``q(+,+) = q(-,-)``, ``q(+,-) = q(-,+)``) and differ
    by the board's contrast between neighbouring quadrants. A board of the spec's size has its
    outer edge there instead: a T-junction (two quadrants on the white margin or the
    background), which the test rejects whatever lies beyond the margin.

    The probes are extrapolated from the 3 x 3 corners nearest each predicted point (the
    three outermost lines; the point's own line across them and its two neighbours) by the
    biquadratic through them (tensor-product Lagrange interpolation in board coordinates: a
    fixed linear map of the corners per board size, :func:`_beyond_geometry`), which follows
    perspective and lens distortion locally. Predicting the outermost detected line of the
    rendered and real test images (``python bench/detect.py``'s sets, OpenCV's samples) from
    the three lines inside it, it missed by at most 0.065 squares (steep views 0.05, a
    180-degree fisheye 0.065) where one least-squares homography of the three lines missed by
    up to 0.52 (steep) and 0.79 (fisheye). Interpolation passes the corners' errors on
    amplified (about five times), so with ``rough`` (some corners only roughly placed, e.g.
    detector positions filling dropped ones) the homography, which averages 27 of them, is
    used instead.

    Parameters
    ----------
    gray : (h, w) array
    pixels : (rows cols, 2) array
        Canonically ordered corners (no NaN).
    t : Chessboard
    min_score : float
        Median X-junction score (1 for a perfect junction, 0 or less for an edge or a uniform
        area) the predicted points must reach.
    contrast : float, optional
        The board's black-white contrast in grey levels (measured when not given).
    rough : bool
        Some corners are placed to a few tenths of a pixel only (see above).

    Returns
    -------
    tuple of str
        A subset of ``("-x", "+x", "-y", "+y")`` (board axes), in that order.
    """
    P = pixels.reshape(t.rows, t.cols, 2)
    h, w = gray.shape
    if contrast is None:
        contrast = _is_chessboard(_cell_greys(gray, P))
    if not contrast > 0:
        return ()
    sides = ("-x", "+x", "-y", "+y")
    geo = _beyond_geometry(t.cols, t.rows)
    n_max = geo.new.shape[1]
    if rough:
        dst = np.where(geo.valid[..., None], pixels[geo.sel], 0.0)
        H = _fit_homographies(geo.src, dst, geo.valid, check=False, design=geo.design)
        q = _apply(H, geo.probes).reshape(4, n_max, 4, 2)
    else:
        q = (geo.weights @ pixels).reshape(4, n_max, 4, 2)
    inside = geo.have & ((q >= 1) & (q <= (w - 2, h - 2))).all(axis=(2, 3))
    # every probe sampled (those of points off the image at a pixel inside, then zeroed):
    # cheaper than selecting the points inside first
    q = np.where(inside[..., None, None], q, 1.0)
    g = np.where(inside[..., None], _bilinear(gray, q.reshape(-1, 2)).reshape(4, n_max, 4), 0.0)
    x = np.abs(g[..., 0] + g[..., 1] - g[..., 2] - g[..., 3]) / 2.0
    asym = np.abs(g[..., 0::2] - g[..., 1::2]).sum(axis=-1)  # |g0 - g1| + |g2 - g3|
    score = (x - asym) / contrast
    # Per side, the median and the share of good points over the points inside the image
    # (sorted with the outside ones last: the median is the middle one or two of the first n);
    # four sides of a few points each: in Python.
    counts = inside.sum(axis=1).tolist()
    ranked = np.sort(np.where(inside, score, np.inf), axis=1).tolist()
    goods = ((score > 0.5 * min_score) & inside).sum(axis=1).tolist()
    out = []
    for side, n, srt, good in zip(sides, counts, ranked, goods, strict=True):
        lo, hi = srt[max(n - 1, 0) // 2], srt[n // 2]
        med = lo if n % 2 == 1 else (lo + hi) / 2.0
        if n >= 3 and med > min_score and good / max(n, 1) >= 0.7:
            out.append(side)
    return tuple(out)


class _Beyond(NamedTuple):
    """Per side of a grid (``-x, +x, -y, +y``), what :func:`grid_continues` needs."""

    sel: np.ndarray  # (4, 3 n) indices of the three outermost lines of corners
    src: np.ndarray  # (4, 3 n, 2) their board positions (squares)
    valid: np.ndarray  # (4, 3 n) which entries are used
    new: np.ndarray  # (4, n, 2) board positions of the next line beyond
    have: np.ndarray  # (4, n) which entries are used
    design: HomographyDesign  # of src and valid
    probes: np.ndarray  # (4, 4 n, 2) the four diagonal probes around each of ``new``
    weights: np.ndarray  # (4 n 4, cols rows) the probes' biquadratic map from the corners


_PROBES = np.array([[0.3, 0.3], [-0.3, -0.3], [0.3, -0.3], [-0.3, 0.3]])


def _lagrange(nodes: np.ndarray, t: np.ndarray) -> np.ndarray:
    """``t.shape + (len(nodes),)``: the Lagrange basis of ``nodes`` evaluated at ``t``."""
    t = np.asarray(t, float)
    out = np.ones(t.shape + (nodes.size,))
    for a in range(nodes.size):
        for b in range(nodes.size):
            if a != b:
                out[..., a] *= (t - nodes[b]) / (nodes[a] - nodes[b])
    return out


def _probe_weights(cols: int, rows: int) -> np.ndarray:
    """``(4 n 4, cols rows)``: for each side, each point of the next line beyond it and each
    of its four probes, the weights of the 3 x 3 nearest corners (the three outermost lines;
    the point's own line across them and its neighbours, clamped at the ends) in the
    biquadratic through them (fewer where the grid has fewer lines)."""
    n_max = max(rows, cols)
    weights = np.zeros((4, n_max, 4, rows * cols))
    index = np.arange(rows * cols).reshape(rows, cols)
    for k, side in enumerate(("-x", "+x", "-y", "+y")):
        along_x = side[1] == "x"  # the new line is a column (x = -1 or cols)
        n_lines, other = (cols, rows) if along_x else (rows, cols)
        lines = np.arange(min(3, n_lines))
        if side[0] == "+":
            lines = n_lines - 1 - lines
        nxt = -1 if side[0] == "-" else n_lines
        grid = index if along_x else index.T  # grid[position along the side, line]
        across, along = (_PROBES[:, 0], _PROBES[:, 1]) if along_x else (_PROBES[:, 1],
                                                                       _PROBES[:, 0])
        # each position c along the side uses the three positions from lo (clamped at the
        # ends): Lagrange on lo + 0..2 at c + along is Lagrange on 0..2 at c - lo + along
        c = np.arange(other)
        lo = np.minimum(np.maximum(c - 1, 0), max(other - 3, 0))
        m = min(3, other)
        near = lo[:, None] + np.arange(m)  # (other, m)
        wl = _lagrange(lines.astype(float), nxt + across)  # (4 probes, lines)
        wc = _lagrange(np.arange(m, dtype=float), (c - lo)[:, None] + along)  # (other, 4, m)
        cols_of = grid[near[:, :, None], lines[None, None, :]]  # (other, m, lines)
        weights[k, c[:, None, None, None], np.arange(4)[None, :, None, None],
                cols_of[:, None]] = wc[:, :, :, None] * wl[None, :, None, :]
    return weights.reshape(-1, rows * cols)


@lru_cache(maxsize=16)
def _beyond_geometry(cols: int, rows: int) -> _Beyond:
    """Per side of a ``cols x rows`` grid: the indices and board positions (squares) of its
    three outermost lines of corners, and the board positions of the next line beyond."""
    j, i = np.mgrid[0:rows, 0:cols]
    i, j = i.ravel(), j.ravel()
    n_max = max(rows, cols)
    sel = np.zeros((4, 3 * n_max), np.int64)
    src = np.zeros((4, 3 * n_max, 2))
    valid = np.zeros((4, 3 * n_max), bool)
    new = np.zeros((4, n_max, 2))
    have = np.zeros((4, n_max), bool)
    for k, side in enumerate(("-x", "+x", "-y", "+y")):
        along_x = side[1] == "x"
        n_lines = cols if along_x else rows
        lines = np.arange(min(3, n_lines))
        if side[0] == "+":
            lines = n_lines - 1 - lines
        nxt = -1 if side[0] == "-" else n_lines
        idx = np.flatnonzero(((i if along_x else j)[:, None] == lines[None, :]).any(axis=1))
        sel[k, : idx.size] = idx
        src[k, : idx.size] = np.stack([i[idx], j[idx]], -1)
        valid[k, : idx.size] = True
        other = rows if along_x else cols
        line = np.stack([np.full(other, nxt), np.arange(other)], -1)
        new[k, :other] = line if along_x else line[:, ::-1]
        have[k, :other] = True
    probes = (new[:, :, None, :] + _PROBES[None, None]).reshape(4, -1, 2)
    out = _Beyond(sel, src, valid, new, have, homography_design(src, valid), probes,
                  _probe_weights(cols, rows))
    for a in (*out[:5], *out.design, probes, out.weights):
        a.setflags(write=False)
    return out


# --- ChArUco ----------------------------------------------------------------------------


@lru_cache(maxsize=8)
def _charuco_detector(spec: str):
    from camcal.targets import parse

    t = parse(spec)
    d = cv2.aruco.getPredefinedDictionary(getattr(cv2.aruco, t.dictionary))
    board = cv2.aruco.CharucoBoard((t.squares_x, t.squares_y), t.square, t.marker, d)
    board.setLegacyPattern(t.legacy)
    return cv2.aruco.CharucoDetector(board)


def _charuco_window(t: Charuco, ids: np.ndarray) -> Window:
    """Markers sit in the white squares, ``(square - marker) / 2`` from a corner: the window's
    white quadrants keep only a strip that wide along the two edges."""
    sq = t.marker_squares()
    has = np.zeros((t.squares_y, t.squares_x), bool)
    has[sq[:, 1], sq[:, 0]] = True
    i = ids % (t.squares_x - 1)
    j = ids // (t.squares_x - 1)
    # corner (i, j) touches squares (i, j) top-left ... (i + 1, j + 1) bottom-right
    tl = has[j, i]
    return Window(half=0.45 * t.square, radius=1.5 * t.square, pitch=t.square,
                  charuco_gap=0.5 * (t.square - t.marker), charuco_marker_tl=tl)


def _find_charuco(img: Grey, t: Charuco, opt: FinderOptions) -> Found:
    small, sx, sy = reduce(img.u8, 2 * opt.fallback_side)
    detector = _charuco_detector(t.spec)
    with native():
        corners, ids, _, mids = detector.detectBoard(small)
    hold()
    if ids is None or len(ids) == 0:
        nm = 0 if mids is None else len(mids)
        return _none(f"no ChArUco corners found ({nm} markers of {t.dictionary} seen)")
    ids = np.asarray(ids, dtype=np.int64).reshape(-1)
    pts = _to_full(np.asarray(corners, dtype=np.float64).reshape(-1, 2), sx, sy)
    obj = t.object_points[ids]
    pts, notes = refine(img.fine, pts, obj, _charuco_window(t, ids), opt.method(t),
                        opt.max_window)
    pts = drop_inconsistent(pts, obj, 2.05 * t.square)
    order = np.argsort(ids)
    return Found(ids[order], pts[order], False, "", _id_notes(notes, ids))


def _id_notes(notes, ids) -> tuple:
    """Refinement notes speak of array indices; coded targets name point ids."""
    return tuple(why.replace(f"corner {k} ", f"point {int(ids[k])} ", 1) for k, why in notes)


def drop_inconsistent(pixels, obj, radius, tol_px=0.75, min_neighbours=6):
    """NaN out points that disagree with their neighbours.

    Each point is predicted by a homography fitted to the other points within ``radius`` on
    the board, robustly (:func:`_robust_predictions`), so that a wrong neighbour does not
    spoil it. A point farther from its prediction than ``max(tol_px, 4 x the median miss over
    the image)`` converged onto the wrong feature; the median term absorbs what a homography
    cannot model over the patch (strong lens distortion, a fisheye). A point found off is
    judged again from its neighbours that were not, and kept if it agrees with them. All
    points are fitted at once (per point, as ``cv2.findHomography`` with ``LMEDS`` did one
    call at a time, this check was three quarters of a ChArUco or AprilGrid detection's
    time); on views with wrong corners planted it finds more of them than those calls and
    drops fewer right ones (tests/test_drop_inconsistent.py). ``pixels`` ``(n, 2)``
    (NaN rows: not detected), ``obj`` ``(n, 3)``, ``radius`` in board units; returns a copy
    of ``pixels``.
    """
    out = pixels.copy()
    fin = finite_rows(pixels)
    nb = neighbours(obj, radius)
    safe, present = np.maximum(nb, 0), nb >= 0
    miss = _misses(pixels, obj, safe, present & fin[safe], fin, min_neighbours)
    if not np.any(np.isfinite(miss)):
        return out
    tol = max(tol_px, 4.0 * median(miss[np.isfinite(miss)]))
    off = np.isfinite(miss) & (miss > tol)
    for _ in range(3):
        # A second opinion on each point found off, from its neighbours that were not (five
        # suffice: a point on the board's edge has few): a right point whose neighbourhood
        # held a wrong one is kept, and may clear a neighbour of its own in the next round.
        if not off.any():
            break
        again = _misses(pixels, obj, safe, present & (fin & ~off)[safe], off, 5)
        cleared = again <= tol
        if not cleared.any():
            break
        off &= ~cleared
    out[off] = np.nan
    return out


def _misses(pixels, obj, safe, valid, judged, need) -> np.ndarray:
    """``(n,)``: each ``judged`` point's distance to its prediction from its ``valid``
    neighbours ``safe`` (:func:`_robust_predictions`); NaN where it has fewer than ``need``
    or no fit is supported."""
    valid = valid & judged[:, None]
    # five at least: four for a sample and one to judge it
    rows = np.flatnonzero(valid.sum(axis=1) >= max(need, 5))
    miss = np.full(pixels.shape[0], np.nan)
    for a in range(0, rows.size, 512):  # bounded memory: 33 fits of 512 points at a time
        r = rows[a : a + 512]
        miss[r] = norms(_robust_predictions(pixels, obj, r, safe[r], valid[r]) - pixels[r])
    return miss


# Random four-neighbour samples per point in _robust_predictions (OpenCV's LMEDS draws 55 for
# the 45 % of outliers it assumes at 99.5 % confidence); the least-squares fit on all
# neighbours is one more candidate, the best where none is wrong.
_ROBUST_SAMPLES = 32
_ROBUST_SEED = 0x5EED  # the same samples for every image: a detection depends on its image only


def _lower_median(r: np.ndarray, n: np.ndarray) -> np.ndarray:
    """Per row of ``r`` (``(..., k)``, absent values ``inf``), the ``(n - 1) // 2``-th
    smallest of its ``n`` present values (``n`` broadcast over the leading axes)."""
    srt = np.sort(r, axis=-1)
    at = np.broadcast_to(((n - 1) // 2)[..., None], srt.shape[:-1] + (1,))
    return np.take_along_axis(srt, at, axis=-1)[..., 0]


def _square_to_quad(q: np.ndarray) -> np.ndarray:
    """``(..., 3, 3)``: the projective maps of the unit square's corners (0, 0), (1, 0),
    (1, 1), (0, 1) to the four points ``q`` (``(..., 4, 2)``), in closed form (Heckbert,
    "Fundamentals of texture mapping", 1989); not finite where three of them are collinear."""
    x, y = q[..., 0], q[..., 1]
    sx = x[..., 0] - x[..., 1] + x[..., 2] - x[..., 3]
    sy = y[..., 0] - y[..., 1] + y[..., 2] - y[..., 3]
    dx1, dx2 = x[..., 1] - x[..., 2], x[..., 3] - x[..., 2]
    dy1, dy2 = y[..., 1] - y[..., 2], y[..., 3] - y[..., 2]
    den = dx1 * dy2 - dx2 * dy1
    g = (sx * dy2 - dx2 * sy) / den
    h = (dx1 * sy - sx * dy1) / den
    H = np.empty(q.shape[:-2] + (3, 3))
    H[..., 0, 0] = x[..., 1] - x[..., 0] + g * x[..., 1]
    H[..., 0, 1] = x[..., 3] - x[..., 0] + h * x[..., 3]
    H[..., 0, 2] = x[..., 0]
    H[..., 1, 0] = y[..., 1] - y[..., 0] + g * y[..., 1]
    H[..., 1, 1] = y[..., 3] - y[..., 0] + h * y[..., 3]
    H[..., 1, 2] = y[..., 0]
    H[..., 2, 0] = g
    H[..., 2, 1] = h
    H[..., 2, 2] = 1.0
    return H


def _adjugate3(M: np.ndarray) -> np.ndarray:
    """``(..., 3, 3)``: the adjugate (the inverse times the determinant: the same projective
    map as the inverse, without the division)."""
    a, b, c = M[..., 0, 0], M[..., 0, 1], M[..., 0, 2]
    d, e, f = M[..., 1, 0], M[..., 1, 1], M[..., 1, 2]
    g, h, i = M[..., 2, 0], M[..., 2, 1], M[..., 2, 2]
    out = np.empty_like(M)
    out[..., 0, 0], out[..., 0, 1], out[..., 0, 2] = e * i - f * h, c * h - b * i, b * f - c * e
    out[..., 1, 0], out[..., 1, 1], out[..., 1, 2] = f * g - d * i, a * i - c * g, c * d - a * f
    out[..., 2, 0], out[..., 2, 1], out[..., 2, 2] = d * h - e * g, b * g - a * h, a * e - b * d
    return out


def _four_point_homographies(src: np.ndarray, dst: np.ndarray) -> np.ndarray:
    """``(..., 3, 3)``: the homographies taking each four points ``src`` to ``dst`` (both
    ``(..., 4, 2)``), through the unit square; not finite where three are collinear."""
    H = _square_to_quad(dst) @ _adjugate3(_square_to_quad(src))
    return H / H[..., 2:3, 2:3]


def _robust_predictions(pixels, obj, rows, safe, valid) -> np.ndarray:
    """``(m, 2)``: where each point ``rows[i]`` is predicted by its neighbours ``safe[i]``
    (those with ``valid``, at least five), for all points at once.

    Least median of squares, judged on the neighbours a candidate was not fitted to: among
    homographies through random samples of four neighbours (and the least-squares one on all
    of them), the one whose held-out neighbours have the least lower median miss ``med``
    (with six neighbours, a sample's own four fit exactly and a median over all of them would
    be zero for every sample, wrong neighbour or not). Its inliers are the neighbours within
    ``2.5 x 1.4826 (1 + 5 / (n - 4)) med`` (OpenCV's rule for LMEDS); the prediction is the
    least-squares fit to them, and NaN where fewer than five are inliers (a fit that only its
    own sample supports judges nothing).
    """
    m, k = safe.shape
    src = obj[safe, :2] - obj[rows, None, :2]  # board offsets from the point: it sits at 0
    dst = np.where(valid[..., None], pixels[safe], 0.0)
    cnt = valid.sum(axis=1)
    keys = np.random.default_rng(_ROBUST_SEED).random((_ROBUST_SAMPLES, m, k))
    keys[:, ~valid] = 2.0  # absent neighbours sort last
    pick = np.argsort(keys, axis=2)[:, :, :4]  # four distinct neighbours per sample
    at = np.arange(m)[None, :, None]
    c = _ROBUST_SAMPLES + 1
    with np.errstate(invalid="ignore", divide="ignore", over="ignore"):
        # (a sample with three collinear neighbours has no finite homography: its misses are
        # inf below and it is never the best)
        H = np.concatenate([_four_point_homographies(src[at, pick], dst[at, pick]),
                            _fit_homographies(src, dst, valid, check=False)[None]])
        r = norms(_apply(H.reshape(c * m, 3, 3), np.broadcast_to(src, (c, m, k, 2))
                         .reshape(c * m, k, 2)).reshape(c, m, k, 2) - dst)
    r = np.where(valid & np.isfinite(r), r, np.inf)
    held = r.copy()
    np.put_along_axis(held[:-1], pick, np.inf, axis=2)  # a sample's own four are not judged
    n_held = np.concatenate([np.broadcast_to(cnt - 4, (c - 1, m)), cnt[None]])
    med = _lower_median(held, n_held)
    best = np.argmin(med, axis=0)
    i = np.arange(m)
    rb, mb = r[best, i], med[best, i]
    inl = valid & (rb <= 2.5 * 1.4826 * (1.0 + 5.0 / (cnt - 4.0))[:, None] * mb[:, None])
    Hf = _fit_homographies(src, dst, inl, check=False)
    with np.errstate(invalid="ignore", divide="ignore"):
        pred = Hf[:, :2, 2] / Hf[:, 2, 2:3]  # the homography at offset 0
    pred[(inl.sum(axis=1) < 5) | ~np.isfinite(mb)] = np.nan
    return pred


# --- AprilGrid --------------------------------------------------------------------------


@lru_cache(maxsize=2)
def _april_detector():
    d = cv2.aruco.getPredefinedDictionary(cv2.aruco.DICT_APRILTAG_36h11)
    p = cv2.aruco.DetectorParameters()
    p.markerBorderBits = 2  # Kalibr's tags have a two-bit black border
    return cv2.aruco.ArucoDetector(d, p)


def _april_window(t: AprilGrid) -> Window:
    # Around a tag corner: the tag's two-module black border (0.2 tag sizes) facing Kalibr's
    # corner square (spacing_ratio tag sizes), with the white gaps in between: point-symmetric
    # over the smaller of the two.
    half = 0.9 * min(0.2, t.spacing_ratio) * t.tag_size
    return Window(half=half, radius=1.5 * t.tag_size, pitch=t.tag_size)


def _find_aprilgrid(img: Grey, t: AprilGrid, opt: FinderOptions) -> Found:
    small, sx, sy = reduce(img.u8, 2 * opt.fallback_side)
    detector = _april_detector()
    with native():
        corners, tag_ids, _ = detector.detectMarkers(small)
    hold()
    if tag_ids is None or len(tag_ids) == 0:
        return _none("no tag36h11 tags found")
    tag_ids = np.asarray(tag_ids, dtype=np.int64).reshape(-1)
    keep = tag_ids < t.n_tags
    if not np.any(keep):
        return _none(f"tags seen ({tag_ids.tolist()}) are not on {t.spec}")
    c = np.concatenate([np.asarray(corners[k], dtype=np.float64).reshape(4, 2)
                        for k in np.flatnonzero(keep)])
    ids = t.tag_point_ids(tag_ids[keep]).reshape(-1)
    pts = _to_full(c, sx, sy)
    obj = t.object_points[ids]
    win = _april_window(t)
    pts = _grow_quads(img.fine, pts, obj, win, opt)
    pts, notes = refine(img.fine, pts, obj, win, opt.method(t), opt.max_window)
    pitch = (1.0 + t.spacing_ratio) * t.tag_size
    pts = drop_inconsistent(pts, obj, 1.05 * pitch * np.sqrt(2.0))
    order = np.argsort(ids)
    return Found(ids[order], pts[order], False, "", _id_notes(notes, ids))


def _grow_quads(gray, pts, obj, win, opt: FinderOptions):
    """Undo the shrink of OpenCV's marker quads on X-junction corners.

    The contour of a tag merged diagonally with Kalibr's corner squares is cut short at each
    corner, so the quad lies ~0.4 modules inside the tag. A first refinement tells how much
    (median ratio of refined to raw distance from each tag's centre over the converged
    corners); all quads are scaled by it before the final refinement.
    """
    q = pts.reshape(-1, 4, 2)
    c = q.mean(axis=1, keepdims=True)
    ref, _ = refine(gray, pts, obj, win, "subpix", opt.max_window)
    ref = ref.reshape(-1, 4, 2)
    ok = np.all(np.isfinite(ref), axis=-1)
    ratio = np.linalg.norm(ref - c, axis=-1) / np.maximum(np.linalg.norm(q - c, axis=-1), 1e-9)
    if not np.any(ok):
        return pts
    s = float(np.clip(median(ratio[ok]), 0.9, 1.2))
    return (c + (q - c) * s).reshape(-1, 2)


# --- circle grids -----------------------------------------------------------------------


def _px_per_unit(pixels: np.ndarray, obj: np.ndarray) -> np.ndarray:
    """Per point: the smallest image/board distance ratio to its nearest board neighbours
    (pixels per board unit, conservative under foreshortening)."""
    k = pixels.shape[0]
    if k < 2:
        return np.full(k, np.nan)
    d_obj = np.linalg.norm(obj[:, None, :2] - obj[None, :, :2], axis=-1)
    d_px = np.linalg.norm(pixels[:, None, :] - pixels[None, :, :], axis=-1)
    np.fill_diagonal(d_obj, np.inf)
    nearest = d_obj.min(axis=1, keepdims=True)
    near = d_obj <= 1.5 * nearest
    ratio = np.where(near, d_px / d_obj, np.inf)
    return ratio.min(axis=1)


def _refine_circles(gray, pts, radius_px):
    """Grey-weighted centroid of the dark disc around each centre at full resolution."""
    h, w = gray.shape
    out = pts.copy()
    for k in range(pts.shape[0]):  # a few dozen circles; each patch is a vectorised op
        r = max(2, int(np.ceil(1.6 * radius_px[k])))
        x0, y0 = int(round(pts[k, 0])), int(round(pts[k, 1]))
        xa, xb, ya, yb = max(0, x0 - r), min(w, x0 + r + 1), max(0, y0 - r), min(h, y0 + r + 1)
        patch = gray[ya:yb, xa:xb].astype(np.float64)
        if patch.size == 0:
            continue
        lo, hi = patch.min(), patch.max()
        if hi - lo < 8:
            continue
        wgt = np.clip((hi - patch) / (hi - lo) * 2.0 - 0.5, 0.0, 1.0)
        yy, xx = np.mgrid[ya:yb, xa:xb]
        s = wgt.sum()
        out[k] = ((wgt * xx).sum() / s, (wgt * yy).sum() / s)
    return out


def _find_circles(img: Grey, t: CircleGrid, opt: FinderOptions) -> Found:
    small, sx, sy = reduce(img.u8, opt.fallback_side)
    flags = cv2.CALIB_CB_ASYMMETRIC_GRID if t.asymmetric else cv2.CALIB_CB_SYMMETRIC_GRID
    # OpenCV's default blob detector; the clustering grid finder copes better with
    # perspective, the plain one with clutter, so try both.
    for f in (flags | cv2.CALIB_CB_CLUSTERING, flags):
        with native():
            found, centres = cv2.findCirclesGrid(small, (t.cols, t.rows), flags=f)
        if found:
            break
    if not found:
        return _none(f"no {t.cols}x{t.rows} circle grid found")
    hold()
    pts = _to_full(np.asarray(centres, dtype=np.float64).reshape(-1, 2), sx, sy)
    ex = pts[t.cols - 1] - pts[0]
    ey = pts[-t.cols] - pts[0]
    if ex[0] * ey[1] - ex[1] * ey[0] < 0 and not t.asymmetric:
        pts = pts.reshape(t.rows, t.cols, 2)[:, ::-1].reshape(-1, 2)
    ppu = _px_per_unit(pts, t.object_points)
    pts = _refine_circles(img.fine, pts, 0.5 * t.diameter * ppu)
    pts = _unbias_circle_centres(pts, t.object_points, 0.5 * t.diameter)
    return Found(t.ids.copy(), pts, not t.orientation_unique, "")


def _ellipse_centres(H: np.ndarray, centres: np.ndarray, radius: float) -> np.ndarray:
    """Image centres of the ellipses that circles ``(centres, radius)`` on the board map to
    under the homography ``H``: the conic ``C`` of each circle maps to ``H^-T C H^-1``, whose
    centre solves ``A c = -b`` for its upper-left 2x2 block ``A`` and first two last-column
    entries ``b``."""
    Hi = np.linalg.inv(H)
    out = np.empty((centres.shape[0], 2))
    for k, (x0, y0) in enumerate(centres[:, :2]):  # a 3x3 conic per circle
        C = np.array([[1.0, 0.0, -x0], [0.0, 1.0, -y0], [-x0, -y0, x0 * x0 + y0 * y0 - radius**2]])
        Q = Hi.T @ C @ Hi
        out[k] = np.linalg.solve(Q[:2, :2], -Q[:2, 2])
    return out


def _unbias_circle_centres(pts, obj, radius):
    """Remove the perspective bias of circle centres (Heikkila, PAMI 22(10) 2000, sec. 3).

    A circle's image is an ellipse whose centre is not the image of the circle's centre. With
    a homography fitted to the measured (ellipse) centres, the predicted offset between the
    two is subtracted from each measurement; one fixed-point step suffices because the offset
    changes slowly with the homography.
    """
    H, _ = cv2.findHomography(obj[:, :2], pts, 0)
    if H is None:
        return pts
    proj = obj[:, :2] @ H[:2, :2].T + H[:2, 2]
    proj /= (obj[:, :2] @ H[2, :2] + H[2, 2])[:, None]
    return pts - (_ellipse_centres(H, obj, radius) - proj)


_FINDERS = {
    Chessboard: _find_chessboard,
    Charuco: _find_charuco,
    AprilGrid: _find_aprilgrid,
    CircleGrid: _find_circles,
}


def find(img, target: Target, opt: FinderOptions | None = None) -> Found:
    """Find ``target`` in an image.

    Parameters
    ----------
    img : Grey or (h, w) uint8 array
    target : Target
    opt : FinderOptions, optional

    Returns
    -------
    Found
        Points that could not be refined are left out (their reasons are in ``warnings``); a
        target with fewer than ``min_points`` points left (coded targets), or than half its
        points (chessboards, circle grids), counts as not found.
    """
    opt = opt or FinderOptions()
    if not isinstance(img, Grey):
        img = Grey(img, img)
    r = _FINDERS[type(target)](img, target, opt)
    if r.ids is None:
        return r
    good = finite_rows(r.pixels)
    ids, pts = (r.ids, r.pixels) if good.all() else (r.ids[good], r.pixels[good])
    need = opt.min_points if target.partial_ok else max(opt.min_points, target.n_points // 2)
    if ids.size < need:
        why = f"only {ids.size} points of {target.spec} found (need {need})"
        if r.warnings:
            why += "; " + r.warnings[0]
        return _none(why)
    return Found(ids, pts, r.ambiguous, "", r.warnings, r.continues)
