"""Per-target finders: OpenCV's detectors on a reduced copy, refinement at full resolution.

Every finder takes a uint8 grey image and a :class:`~camcal.targets.Target` and returns
``(ids, pixels, ambiguous, reason)``. Detection runs on box-reduced copies (integer factor):

* chessboard: OpenCV's classic quad search (``findChessboardCorners``, plain flags) on
  a copy of at most ``detect_side`` (640) pixels, then the sector-based detector
  (``findChessboardCornersSB``, Duda & Frese, BMVC 2018) on that copy and on a finer one of at
  most ``fallback_side`` (1024) pixels; the classic search is super-linear in the number of
  quads and can take seconds on board-like clutter at full resolution;
* ChArUco (Garrido-Jurado et al., Pattern Recognition 47(6), 2014) and AprilGrid (AprilTag
  36h11, Olson, ICRA 2011, in Kalibr's layout, Furgale et al., IROS 2013): OpenCV's ArUco
  detectors on a copy of at most ``2 fallback_side`` pixels;
* circle grids: ``findCirclesGrid`` on a copy of at most ``fallback_side`` pixels.

Each point is then refined at full resolution with ``cv2.cornerSubPix`` (Forstner & Gulch
1987: the corner ``p`` minimises ``sum_q (grad I(q) . (q - p))^2`` over a window) with a
half-window sized from the local scale of the board so that it never reaches a neighbouring
feature, and for coded targets checked against a homography of its neighbours.

Coordinates between a copy reduced by ``k`` and the full image follow the pixel-centre
convention: ``u_full = k (u_small + 0.5) - 0.5``.
"""

from __future__ import annotations

from functools import lru_cache

import cv2
import numpy as np

from camcal.targets import AprilGrid, Charuco, Chessboard, CircleGrid, Target

__all__ = ["find", "reduce", "refine_corners", "sharpness", "FinderOptions"]


class FinderOptions:
    """Tuning of the finders (defaults suit 0.3 - 50 Mpixel images).

    Attributes
    ----------
    detect_side : int
        Long side of the reduced copy the fast detector runs on, pixels (OpenCV's classic
        chessboard search grows steeply with image size on board-like clutter: 0.2 s at 640
        px, 3 s at 1280 px).
    fallback_side : int
        Long side of the copy the robust detectors (chessboard SB, markers) run on.
    max_window : int
        Largest ``cornerSubPix`` half-window, pixels.
    min_points : int
        Fewest points a partial (coded) target must show to count as found.
    """

    def __init__(self, detect_side=640, fallback_side=1024, max_window=11, min_points=4):
        self.detect_side = int(detect_side)
        self.fallback_side = int(fallback_side)
        self.max_window = int(max_window)
        self.min_points = int(min_points)


_SUBPIX_CRITERIA = (cv2.TERM_CRITERIA_EPS + cv2.TERM_CRITERIA_COUNT, 50, 1e-4)


def _factor(shape, max_side: int) -> int:
    return max(1, int(np.ceil(max(shape) / max_side)))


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
    return cv2.resize(gray, (sw, sh), interpolation=cv2.INTER_AREA), sw / w, sh / h


def _to_full(pts: np.ndarray, sx: float, sy: float) -> np.ndarray:
    out = np.empty_like(pts, dtype=np.float64)
    out[:, 0] = (pts[:, 0] + 0.5) / sx - 0.5
    out[:, 1] = (pts[:, 1] + 0.5) / sy - 0.5
    return out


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


def refine_corners(gray, pixels, half_windows, max_window) -> np.ndarray:
    """``cv2.cornerSubPix`` with a half-window per point (grouped by size)."""
    out = np.asarray(pixels, dtype=np.float64).copy()
    hw = np.clip(np.nan_to_num(half_windows, nan=2.0), 2, max_window).astype(int)
    for size in np.unique(hw):
        sel = hw == size
        p = out[sel].astype(np.float32).reshape(-1, 1, 2)
        p = cv2.cornerSubPix(gray, p, (int(size), int(size)), (-1, -1), _SUBPIX_CRITERIA)
        out[sel] = np.asarray(p, dtype=np.float64).reshape(-1, 2)
    return out


def sharpness(gray: np.ndarray, pixels: np.ndarray, r: int = 4) -> float:
    """Median over points of max |grad I| / (max I - min I) in a ``(2r+1)^2`` patch, 1/px."""
    if pixels.shape[0] == 0:
        return float("nan")
    h, w = gray.shape
    c = np.rint(pixels).astype(np.int64)
    off = np.arange(-r, r + 1)
    ys = np.clip(c[:, 1, None, None] + off[None, :, None], 0, h - 1)
    xs = np.clip(c[:, 0, None, None] + off[None, None, :], 0, w - 1)
    patch = gray[ys, xs].astype(np.float64)
    gy, gx = np.gradient(patch, axis=(1, 2))
    slope = np.hypot(gx, gy).max(axis=(1, 2))
    contrast = patch.max(axis=(1, 2)) - patch.min(axis=(1, 2))
    with np.errstate(invalid="ignore", divide="ignore"):
        s = np.where(contrast > 8, slope / contrast, np.nan)
    return float(np.nanmedian(s)) if np.any(np.isfinite(s)) else float("nan")


def _bilinear(gray: np.ndarray, p: np.ndarray) -> np.ndarray:
    h, w = gray.shape
    x = np.clip(p[:, 0], 0, w - 1.001)
    y = np.clip(p[:, 1], 0, h - 1.001)
    x0, y0 = np.floor(x).astype(int), np.floor(y).astype(int)
    fx, fy = x - x0, y - y0
    g = gray  # index first, convert the few samples (never the whole image)
    return (
        g[y0, x0].astype(np.float64) * (1 - fx) * (1 - fy)
        + g[y0, x0 + 1].astype(np.float64) * fx * (1 - fy)
        + g[y0 + 1, x0].astype(np.float64) * (1 - fx) * fy
        + g[y0 + 1, x0 + 1].astype(np.float64) * fx * fy
    )


# --- chessboard -------------------------------------------------------------------------


def _canonical_chessboard(gray, P: np.ndarray, t: Chessboard) -> np.ndarray:
    """Reorder a ``(rows, cols, 2)`` corner grid into the target's frame.

    Handedness: the board's x and y axes appear counter-clockwise-to-clockwise as in a front
    view (image cross product of the x and y edges positive, since v points down); a mirrored
    ordering is fixed by reversing the rows. Colour: the inner square right-below corner
    ``(i, j)`` is black iff ``i + j`` is even (corner 0's outer square is black), so when
    ``cols + rows`` is odd the mean grey of the expected-black squares decides between the two
    orderings related by a half turn.
    """
    ex = P[0, -1] - P[0, 0]
    ey = P[-1, 0] - P[0, 0]
    if ex[0] * ey[1] - ex[1] * ey[0] < 0:
        P = P[:, ::-1]
    if (t.cols + t.rows) % 2 == 1:
        centres = 0.25 * (P[:-1, :-1] + P[1:, :-1] + P[:-1, 1:] + P[1:, 1:])
        j, i = np.mgrid[0 : t.rows - 1, 0 : t.cols - 1]
        black = (i + j) % 2 == 0
        g = _bilinear(gray, centres.reshape(-1, 2)).reshape(black.shape)
        if g[black].mean() > g[~black].mean():
            P = P[::-1, ::-1]
    return P


def _find_chessboard(gray, t: Chessboard, opt: FinderOptions):
    size = (t.cols, t.rows)
    # The plain classic quad search on the reduced copy: its cost is bounded by the copy's
    # size (under 0.1 s on a 640 px copy of dense clutter). No adaptive threshold and no
    # normalisation: they find no more boards on the small copy but can make a hard view cost
    # half a second (the search retries every threshold and dilation). Nor FAST_CHECK: on
    # steep views it rejects boards the search then finds in a millisecond, and it costs more
    # than the search itself (measured on rendered 46-49 degree views).
    flags = 0
    small, sx, sy = reduce(gray, opt.detect_side)
    found, corners = cv2.findChessboardCorners(small, size, flags=flags)
    if not found and max(gray.shape) > max(small.shape):
        # Steep views lose their far squares on the small copy; the same search on a copy of
        # at most fallback_side pixels finds them in a few ms (and stays bounded on clutter,
        # unlike full resolution, where a dark frame alone costs 0.7 s at 1280x960).
        medium, sx, sy = _resize_to(gray, opt.fallback_side)
        found, corners = cv2.findChessboardCorners(medium, size, flags=flags)
    # The sector-based detector (Duda & Frese 2018) copes better with blur, uneven light,
    # steep tilts and small boards, and its time grows only linearly with the image: tried
    # on the same small copy, then on a larger one.
    k1 = _factor(gray.shape, opt.detect_side)
    k2 = _factor(gray.shape, opt.fallback_side)
    for k in (k1, k2 if k2 < k1 else max(1, k1 - 1)):  # the second copy is always finer
        if found:
            break
        small, sx, sy = reduce(gray, 0, factor=k)
        sb_flags = cv2.CALIB_CB_NORMALIZE_IMAGE
        found, corners = cv2.findChessboardCornersSB(small, size, flags=sb_flags)
    scale = (sx, sy)
    if not found:
        return None, None, False, f"no {t.cols}x{t.rows} chessboard found"
    pts = _to_full(np.asarray(corners, dtype=np.float64).reshape(-1, 2), *scale)
    ppu = _px_per_unit(pts, t.object_points)
    pts = refine_corners(gray, pts, 0.4 * t.square * ppu, opt.max_window)
    P = _canonical_chessboard(gray, pts.reshape(t.rows, t.cols, 2), t)
    return t.ids.copy(), P.reshape(-1, 2), not t.orientation_unique, ""


# --- ChArUco ----------------------------------------------------------------------------


@lru_cache(maxsize=8)
def _charuco_detector(spec: str):
    from camcal.targets import parse

    t = parse(spec)
    d = cv2.aruco.getPredefinedDictionary(getattr(cv2.aruco, t.dictionary))
    board = cv2.aruco.CharucoBoard((t.squares_x, t.squares_y), t.square, t.marker, d)
    board.setLegacyPattern(t.legacy)
    return cv2.aruco.CharucoDetector(board)


def _find_charuco(gray, t: Charuco, opt: FinderOptions):
    small, sx, sy = reduce(gray, 2 * opt.fallback_side)
    corners, ids, _, mids = _charuco_detector(t.spec).detectBoard(small)
    if ids is None or len(ids) == 0:
        nm = 0 if mids is None else len(mids)
        return None, None, False, f"no ChArUco corners found ({nm} markers of {t.dictionary} seen)"
    ids = np.asarray(ids, dtype=np.int64).reshape(-1)
    pts = _to_full(np.asarray(corners, dtype=np.float64).reshape(-1, 2), sx, sy)
    obj = t.object_points[ids]
    # The window must stay off the markers, which start (square - marker)/2 from a corner.
    gap = 0.5 * (t.square - t.marker)
    ppu = _px_per_unit(pts, obj)
    pts = _refine_partial(gray, pts, 0.85 * gap * ppu, opt, sx)
    pts = drop_inconsistent(pts, obj, 2.05 * t.square)
    return ids, pts, False, ""


def _refine_partial(gray, pts, half_windows, opt: FinderOptions, scale: float):
    """Refine, then drop points that wandered off: moved beyond their window, or not at a
    fixed point of the refinement (a second pass moves them again)."""
    hw = np.clip(np.nan_to_num(half_windows, nan=2.0), 2, opt.max_window)
    ref = refine_corners(gray, pts, hw, opt.max_window)
    again = refine_corners(gray, ref, hw, opt.max_window)
    moved = np.linalg.norm(ref - pts, axis=1)
    drift = np.linalg.norm(again - ref, axis=1)
    good = (moved <= 0.9 * hw) & (drift <= 0.1)
    return np.where(good[:, None], ref, np.nan)


def drop_inconsistent(pixels, obj, radius, tol_px=0.75, min_neighbours=6):
    """NaN out points that disagree with their neighbours.

    Each point is predicted by a homography (least median of squares, so a wrong neighbour
    does not spoil it) fitted to the other points within ``radius`` on the board. A point
    farther from its prediction than ``max(tol_px, 4 x the median miss over the image)``
    converged onto the wrong feature; the median term absorbs what a homography cannot
    model over the patch (strong lens distortion, a fisheye).
    """
    out = pixels.copy()
    fin = np.all(np.isfinite(pixels), axis=1)
    d_obj = np.linalg.norm(obj[:, None, :2] - obj[None, :, :2], axis=-1)
    miss = np.full(pixels.shape[0], np.nan)
    for i in np.flatnonzero(fin):  # one small fit per point, not per pixel
        nb = fin & (d_obj[i] <= radius)
        nb[i] = False
        if np.count_nonzero(nb) < min_neighbours:
            continue
        H, _ = cv2.findHomography(obj[nb, :2], pixels[nb], cv2.LMEDS)
        if H is None:
            continue
        q = H @ np.array([obj[i, 0], obj[i, 1], 1.0])
        miss[i] = np.inf if abs(q[2]) < 1e-12 else np.linalg.norm(q[:2] / q[2] - pixels[i])
    if np.any(np.isfinite(miss)):
        tol = max(tol_px, 4.0 * float(np.median(miss[np.isfinite(miss)])))
        out[~(np.isnan(miss) | (miss <= tol))] = np.nan
    return out


# --- AprilGrid --------------------------------------------------------------------------


@lru_cache(maxsize=2)
def _april_detector():
    d = cv2.aruco.getPredefinedDictionary(cv2.aruco.DICT_APRILTAG_36h11)
    p = cv2.aruco.DetectorParameters()
    p.markerBorderBits = 2  # Kalibr's tags have a two-bit black border
    return cv2.aruco.ArucoDetector(d, p)


def _find_aprilgrid(gray, t: AprilGrid, opt: FinderOptions):
    small, sx, sy = reduce(gray, 2 * opt.fallback_side)
    corners, tag_ids, _ = _april_detector().detectMarkers(small)
    if tag_ids is None or len(tag_ids) == 0:
        return None, None, False, "no tag36h11 tags found"
    tag_ids = np.asarray(tag_ids, dtype=np.int64).reshape(-1)
    keep = tag_ids < t.n_tags
    if not np.any(keep):
        return None, None, False, f"tags seen ({tag_ids.tolist()}) are not on {t.spec}"
    c = np.concatenate([np.asarray(corners[k], dtype=np.float64).reshape(4, 2)
                        for k in np.flatnonzero(keep)])
    ids = t.tag_point_ids(tag_ids[keep]).reshape(-1)
    pts = _to_full(c, sx, sy)
    # The window must stay inside the two-bit tag border (data bits start two modules, 0.2
    # tag sizes, from the corner; the window's diagonal reaches further than its side) and
    # inside Kalibr's corner square. OpenCV's quad corners on these X-junctions sit about 0.4
    # modules inside the tag, well within the window's reach.
    feature = min(0.12, 0.8 * t.spacing_ratio) * t.tag_size
    ppu = _px_per_unit(pts, t.object_points[ids])
    pts = _grow_quads(gray, pts, feature * ppu, opt)
    pts = _refine_partial(gray, pts, feature * ppu, opt, sx)
    pitch = (1.0 + t.spacing_ratio) * t.tag_size
    pts = drop_inconsistent(pts, t.object_points[ids], 1.05 * pitch * np.sqrt(2.0))
    order = np.argsort(ids)
    return ids[order], pts[order], False, ""


def _grow_quads(gray, pts, hw, opt: FinderOptions):
    """Undo the shrink of OpenCV's marker quads on X-junction corners.

    The contour of a tag merged diagonally with Kalibr's corner squares is cut short at each
    corner, so the quad lies ~0.4 modules inside the tag. A first refinement tells how much
    (median ratio of refined to raw distance from each tag's centre over the converged
    corners); all quads are scaled by it before the final refinement.
    """
    q = pts.reshape(-1, 4, 2)
    c = q.mean(axis=1, keepdims=True)
    ref = refine_corners(gray, pts, hw, opt.max_window).reshape(-1, 4, 2)
    moved = np.linalg.norm(ref - q, axis=-1)
    ok = moved <= 0.9 * hw.reshape(-1, 4)
    ratio = np.linalg.norm(ref - c, axis=-1) / np.maximum(np.linalg.norm(q - c, axis=-1), 1e-9)
    if not np.any(ok):
        return pts
    s = float(np.clip(np.median(ratio[ok]), 0.9, 1.2))
    return (c + (q - c) * s).reshape(-1, 2)


# --- circle grids -----------------------------------------------------------------------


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


def _find_circles(gray, t: CircleGrid, opt: FinderOptions):
    small, sx, sy = reduce(gray, opt.fallback_side)
    flags = cv2.CALIB_CB_ASYMMETRIC_GRID if t.asymmetric else cv2.CALIB_CB_SYMMETRIC_GRID
    # OpenCV's default blob detector; the clustering grid finder copes better with
    # perspective, the plain one with clutter, so try both.
    for f in (flags | cv2.CALIB_CB_CLUSTERING, flags):
        found, centres = cv2.findCirclesGrid(small, (t.cols, t.rows), flags=f)
        if found:
            break
    if not found:
        return None, None, False, f"no {t.cols}x{t.rows} circle grid found"
    pts = _to_full(np.asarray(centres, dtype=np.float64).reshape(-1, 2), sx, sy)
    ex = pts[t.cols - 1] - pts[0]
    ey = pts[-t.cols] - pts[0]
    if ex[0] * ey[1] - ex[1] * ey[0] < 0 and not t.asymmetric:
        pts = pts.reshape(t.rows, t.cols, 2)[:, ::-1].reshape(-1, 2)
    ppu = _px_per_unit(pts, t.object_points)
    pts = _refine_circles(gray, pts, 0.5 * t.diameter * ppu)
    pts = _unbias_circle_centres(pts, t.object_points, 0.5 * t.diameter)
    return t.ids.copy(), pts, not t.orientation_unique, ""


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


def find(gray: np.ndarray, target: Target, opt: FinderOptions | None = None):
    """Find ``target`` in a uint8 grey image.

    Returns
    -------
    ids : (n,) int array or None
    pixels : (n, 2) array or None
    ambiguous : bool
    reason : str
        Empty when found.
    """
    opt = opt or FinderOptions()
    ids, pts, amb, reason = _FINDERS[type(target)](gray, target, opt)
    if ids is None:
        return None, None, False, reason
    good = np.all(np.isfinite(pts), axis=1)
    ids, pts = ids[good], pts[good]
    need = opt.min_points if target.partial_ok else target.n_points
    if ids.size < need:
        return None, None, False, f"only {ids.size} points of {target.spec} found (need {need})"
    return ids, pts, amb, ""
