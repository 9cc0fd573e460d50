"""Sub-pixel refinement of X-junction corners (chessboard, ChArUco, AprilGrid) at full resolution.

Every corner gets a window that follows the board, not the image: the board-frame square
``[-h, h]^2`` around the corner (``h`` a fraction of a square, see :class:`Window`) is mapped
into the image by an affine frame fitted to the corner and its detected grid neighbours
(:func:`local_frames`), so the window shrinks along a foreshortened axis and never reaches a
neighbouring corner, a ChArUco marker, or past the board's outer edge (the outer row of
squares is a whole square wide); samples outside the image are not used.

The refinements of the corner inside that window:

* ``"symmetry"`` (the default for every board type): the corner is the centre of point
  symmetry of the image, after Schops, Larsson, Pollefeys and Sattler, "Why having 10,000
  parameters in your camera model is better than twelve", CVPR 2020, sec. 4.1, who minimise
  ``sum_d (I(c + d) - I(c - d))^2`` over mirrored samples, corrected for an off-axis flare
  (below). A blurred image of two straight edges crossing at ``c`` is point-symmetric about
  ``c`` whatever the perspective and the blur (any symmetric point-spread function), so the
  minimiser is unbiased where the window holds only the crossing. Here the offsets ``d`` are
  whole pixels and both samples are interpolated bilinearly at the same sub-pixel phase: the
  leading interpolation error is then the same at ``c + d`` and ``c - d`` and cancels, which
  sampling at arbitrary offsets would not do. Gauss-Newton on ``c`` (two unknowns per
  corner), all corners at once.
* ``"symmetry-plain"``: the same without the correction (the default before issue 26).
* ``"saddle"``: the stationary point of a quadratic fitted (weighted least squares, Gaussian
  weights) to the bilinearly interpolated intensity around ``c``, re-centred until it stops
  moving (the saddle-point detector of Lucchese & Mitra, ICIP 2002, and of ROCHADE, Placht et
  al., ECCV 2014).
* ``"subpix"``: OpenCV's ``cornerSubPix`` (Forstner & Gulch 1987) with, per corner, the largest
  axis-aligned square half-window that fits inside the window above.

The flare. Real lenses do not have a point-symmetric point-spread function off the axis. On
OpenCV's sample images (``left*.jpg``, ``right*.jpg``) the edges facing the axis (their normal
within 30 degrees of the radius) spread more and lopsidedly with the distance from it: at
200-300 px their line-spread function has a standard deviation of 1.50 px (1.17 px within
120 px of the axis) and 9 % of it lies beyond 2 px outwards against 3.5 % inwards, while the
edges along the radius stay symmetric (1.0-1.1 px). That is a sharp core with a faint broad
flare on its outer side: lateral chromatic aberration (a band of the spectrum imaged
magnified) mixed into grey with its defocus (longitudinal colour), as a grey sensor without
an infrared-cut filter sees it; :func:`camcal.synth.render` models it with ``bands``. The
point symmetry of such an image is that of its edges' median (the half-way grey level),
which the flare moves outwards, where cornerSubPix's squared gradients weight the sharp core
(the geometric image the lens model describes) more: on the sample images the plain symmetry
corners lay outside cornerSubPix's 5x5 ones by +0.035 px within 100 px of the principal point
and +0.19 px at 250-300 px; on renders with a fifth of the light magnified by 0.8 % and
defocused (1.8 px) the plain symmetry was off the truth by +0.07 px near the axis and +0.24 px
at 250-300 px, cornerSubPix 5x5 by -0.01 to +0.01 px.

The correction: the point symmetry of the image high-passed by ``I - G * I`` (``G`` a
Gaussian of 0.7 px), which keeps the core's edges and drops the flare's broad ones (on those
renders +0.02 to +0.03 px off the truth), gives per corner the plain symmetry's flare offset,
but noisily (2-3 times its spread on clean renders): so the default takes the plain corner
less that offset averaged over the board (an affine least-squares fit over the corners
within three squares, at the corner, without offsets far from their neighbourhood's median),
which follows a flare that grows across the image, shrunk by the share of the averaged
offsets' spread that their own noise explains (:func:`_shrunk`: about nothing is left of
them on a clean image, all of a flare's). The high-passed refinement starts at the plain
corner and takes two damped Gauss-Newton steps (up to four where a strong flare moved it).
On the flare renders the default is +0.017 to +0.038 px off the truth at every radius, and
under a strong flare (three tenths of the light magnified 1.5 % and defocused 2.5 px, a 13x12
board of 20 mm squares, where the plain symmetry is +0.16 px off near the axis and +0.61 px
at 300-400 px) +0.011 to +0.032 px; on the sample images +0.005 px from cornerSubPix
5x5 within 100 px and +0.046 px at 250-300 px (left), +0.008 and +0.008 (right); on clean
renders 0.023 px RMS at 640x480 (plain 0.022) and 0.015 px at 1280x960 (plain 0.014); it
costs about 1 ms per 9x6 board. ``python bench/detect.py --psf`` prints the comparison. A
calibration absorbs a per-view smooth offset into the poses: on the left sample images the
calibrated k2 (k3 fixed) is 0.108 from the default's corners and from the plain ones, 0.100
from cornerSubPix 5x5's: 1.3 of its sigma (0.006), and not the radial trend's doing (the
default removes the trend and leaves k2 where it was).

On rendered truth without a flare (``python bench/detect.py --refine``, corner RMS, px) the
default and the plain symmetry are within a few thousandths of each other and ahead of
cornerSubPix everywhere: chessboards at 1280x960 0.013 (saddle 0.013, cornerSubPix 0.035),
ChArUco 0.017 (0.020, 0.20), AprilGrid 0.016 (0.016, 0.041), and where the saddle fit fails,
steep 0.017 (0.030), border-cut 0.014 (0.032), low-contrast 0.049 (0.079) and fisheye views
0.032 (0.037); the saddle fit is also pulled by a flare more than the plain symmetry.

:func:`refine` runs one of them, then checks every corner: one that did not move at all from
its start (a flat or saturated window), moved by more than ``max_move`` of the local square,
did not converge, or ended more than a quarter square from where its refined neighbours put
it (a corner that settled on the wrong feature) is refined again from that prediction, and
dropped (NaN, with a reason) when that fails too; the default's flare correction follows, on
the corners kept.
"""

from __future__ import annotations

from functools import lru_cache
from typing import NamedTuple

import cv2
import numpy as np

from camcal._dataclass import dataclass
from camcal._rows import finite_rows, norms
from camcal._stats import median, small_median
from camcal.detection._serial import native

__all__ = [
    "METHODS",
    "Window",
    "LocalFrames",
    "neighbours",
    "local_frames",
    "predict_from_neighbours",
    "refine",
]

METHODS = ("symmetry", "symmetry-plain", "saddle", "subpix")

_SUBPIX_CRITERIA = (cv2.TERM_CRITERIA_EPS + cv2.TERM_CRITERIA_COUNT, 50, 1e-4)


@dataclass(frozen=True)
class Window:
    """Where a corner's neighbourhood is point-symmetric, in board units around the corner.

    Attributes
    ----------
    half : float
        Half side ``h`` of the board-frame square window (board units).
    radius : float
        Board distance within which other points are neighbours for the local frames.
    pitch : float
        The board's square (or tag) size, board units: sets the scale of "a fraction of a
        square" in the checks.
    charuco_gap : float or None
        ChArUco only: distance from a corner to the markers in the white squares (board units);
        samples in a white square farther than that from both of its edges are masked.
    charuco_marker_tl : (n,) bool array or None
        ChArUco only, per point: whether the top-left / bottom-right squares around the corner
        hold markers (else the top-right / bottom-left ones do).
    """

    half: float
    radius: float
    pitch: float
    charuco_gap: float | None = None
    charuco_marker_tl: np.ndarray | None = None


class LocalFrames(NamedTuple):
    """Per corner: a map from board offsets (units, relative to the corner) to pixels.

    Attributes
    ----------
    H : (n, 3, 3) array
    J : (n, 2, 2) array
        The map's Jacobian at the corner: pixels per board unit along the board's x (first
        column) and y (second column).
    scale : (n,) array
        Pixels per board unit at the corner (square root of the Jacobian's determinant).
    ok : (n,) bool array
        False where too few neighbours were found to fit a frame (the frame is then an
        isotropic scale from the other corners).
    """

    H: np.ndarray
    J: np.ndarray
    scale: np.ndarray
    ok: np.ndarray


# --- neighbourhoods and local homographies ----------------------------------------------------


_NEIGHBOURS: dict = {}


def neighbours(obj: np.ndarray, radius: float) -> np.ndarray:
    """``(n, k)`` indices of the points within ``radius`` on the board of each point (itself
    excluded), padded with -1. Cached: most images of a set show the same points."""
    key = (obj.shape, obj.tobytes(), float(radius))
    hit = _NEIGHBOURS.get(key)
    if hit is None:
        hit = _neighbours(obj, radius)
        if len(_NEIGHBOURS) > 64:
            _NEIGHBOURS.clear()
        _NEIGHBOURS[key] = hit
    return hit


def _neighbours(obj: np.ndarray, radius: float) -> np.ndarray:
    # Pairwise distances in blocks of rows (no SciPy on the detection path; a board has at
    # most a few thousand points and the result is cached).
    xy = np.ascontiguousarray(obj[:, :2], dtype=np.float64)
    n = xy.shape[0]
    blocks = []
    for a in range(0, n, 512):  # bounded memory: 512 x n distances at a time
        d = np.linalg.norm(xy[a : a + 512, None, :] - xy[None, :, :], axis=-1)
        d[np.arange(d.shape[0]), a + np.arange(d.shape[0])] = np.inf
        blocks.append(d <= radius * (1.0 + 1e-9))
    near = np.concatenate(blocks) if blocks else np.zeros((0, 0), bool)
    width = max(1, int(near.sum(axis=1).max(initial=0)))
    order = np.argsort(~near, axis=1, kind="stable")[:, :width]
    return np.where(np.take_along_axis(near, order, axis=1), order, -1)


_RIDGE = np.eye(8) * 1e-12


class HomographyDesign(NamedTuple):
    """The source side of a batched homography fit (:func:`homography_design`): what depends
    on the board offsets and the mask alone, so that fits to many point sets on the same
    board layout share it."""

    w: np.ndarray  # (m, k) 0/1 weights
    cnt: np.ndarray  # (m,) points per fit (at least 1)
    sw: np.ndarray  # (1, m, k, 2) normalised board offsets, zero where masked
    A: np.ndarray  # (m, 2, k, 8) the design's source columns (the last two are filled per fit)
    Ts: np.ndarray  # (m, 3, 3) the sources' normalisation


def homography_design(src: np.ndarray, valid: np.ndarray) -> HomographyDesign:
    """The source side of :func:`_fit_homographies` for ``(m, k, 2)`` board offsets with a
    ``(m, k)`` mask."""
    w = valid.astype(np.float64)
    cnt = np.maximum(w.sum(axis=1), 1.0)
    ms = (src * w[..., None]).sum(axis=1) / cnt[:, None]
    ss = np.sqrt((((src - ms[:, None]) ** 2).sum(-1) * w).sum(axis=1) / cnt) + 1e-12
    s = (src - ms[:, None]) / ss[:, None, None]
    m, k = w.shape
    A = np.zeros((m, 2, k, 8))  # rows of the x and of the y equations, then stacked
    A[:, 0, :, 0:2] = s
    A[:, 0, :, 2] = 1.0
    A[:, 1, :, 3:5] = s
    A[:, 1, :, 5] = 1.0
    A *= w[:, None, :, None]
    Ts = np.zeros((m, 3, 3))
    Ts[:, 0, 0] = Ts[:, 1, 1] = 1.0 / ss
    Ts[:, :2, 2] = -ms / ss[:, None]
    Ts[:, 2, 2] = 1.0
    return HomographyDesign(w, cnt, (s * w[..., None])[None], A, Ts)


def _fit_homographies(src: np.ndarray, dst: np.ndarray, valid: np.ndarray,
                      check: bool = True, design: HomographyDesign | None = None) -> np.ndarray:
    """Batched normalised linear homography fit (Hartley & Zisserman, Alg. 4.2, with
    ``h33 = 1`` in coordinates centred on the points): ``(m, k, 2)`` board offsets and pixels
    with a ``(m, k)`` mask -> ``(m, 3, 3)``; with ``check``, NaN where the
    fit does not reproduce its points (degenerate configurations). ``design``, when given, is
    :func:`homography_design` of ``src`` and ``valid``."""
    d = homography_design(src, valid) if design is None else design
    w, cnt = d.w, d.cnt
    mu = (dst * w[..., None]).sum(axis=1) / cnt[:, None]
    e = dst - mu[:, None]
    sig = np.sqrt(((e * e).sum(-1) * w).sum(axis=1) / cnt) + 1e-12
    ut = np.transpose(e, (2, 0, 1)) / sig[:, None]  # (2, m, k): normalised pixels, x, y
    m, k = w.shape
    A = d.A.copy()
    # the x and the y equations' last two columns, -u s (zero where masked)
    A[..., 6:8] = np.transpose(-ut[..., None] * d.sw, (1, 0, 2, 3))
    A = A.reshape(m, 2 * k, 8)
    b = (np.transpose(ut, (1, 0, 2)) * w[:, None, :]).reshape(m, 2 * k, 1)
    At = np.transpose(A, (0, 2, 1))
    N = At @ A
    rhs = At @ b
    ridge = np.trace(N, axis1=1, axis2=2)[:, None, None] * _RIDGE
    Hn = np.ones((m, 9))
    Hn[:, :8] = np.linalg.solve(N + ridge, rhs)[..., 0]
    Td = np.zeros((m, 3, 3))
    Td[:, 0, 0] = Td[:, 1, 1] = sig
    Td[:, :2, 2] = mu
    Td[:, 2, 2] = 1.0
    H = Td @ Hn.reshape(m, 3, 3) @ d.Ts
    with np.errstate(divide="ignore", invalid="ignore"):
        H = H / H[:, 2:3, 2:3]
    bad = ~np.isfinite(H).all(axis=(1, 2))
    if check:
        # A fit that does not reproduce its own points (collinear or repeated points) is
        # unusable.
        pred = _apply(H, src)
        miss = np.linalg.norm(np.where(np.isfinite(pred), pred, 1e9) - dst, axis=-1)
        bad |= np.any((miss > 0.5 * sig[:, None] + 2.0) & valid, axis=1) & (cnt > 4)
    H[bad] = np.nan
    return H


def _fit_affine(src: np.ndarray, dst: np.ndarray, valid: np.ndarray) -> np.ndarray:
    """Batched least-squares affine maps (as ``(m, 3, 3)`` homographies), NaN where the
    points are degenerate (fewer than three, or collinear). Closed form in centred
    coordinates: the linear part is ``B^T C^-1`` with ``C`` the covariance of the sources and
    ``B`` their cross-covariance with the targets."""
    w = valid.astype(np.float64)
    cnt = np.maximum(w.sum(axis=1), 1.0)
    ms = np.einsum("mk,mkj->mj", w, src) / cnt[:, None]
    md = np.einsum("mk,mkj->mj", w, dst) / cnt[:, None]
    s = (src - ms[:, None]) * w[..., None]
    d = dst - md[:, None]
    C = np.einsum("mki,mkj->mij", s, src - ms[:, None])
    B = np.einsum("mki,mkj->mij", s, d)  # [i, j]: source axis i, target axis j
    det = C[:, 0, 0] * C[:, 1, 1] - C[:, 0, 1] * C[:, 1, 0]
    good = (cnt >= 3) & (np.abs(det) > 1e-12 * (C[:, 0, 0] + C[:, 1, 1]) ** 2)
    H = np.full((src.shape[0], 3, 3), np.nan)
    if np.any(good):
        det, C, B = det[good], C[good], B[good]
        Ci = np.stack([np.stack([C[:, 1, 1], -C[:, 0, 1]], -1),
                       np.stack([-C[:, 1, 0], C[:, 0, 0]], -1)], 1) / det[:, None, None]
        A = np.transpose(Ci @ B, (0, 2, 1))  # target = A source
        H[good, :2, :2] = A
        H[good, :2, 2] = md[good] - np.einsum("mij,mj->mi", A, ms[good])
        H[good, 2] = (0.0, 0.0, 1.0)
    return H


def _apply(H: np.ndarray, s: np.ndarray) -> np.ndarray:
    """``(n, 3, 3)`` homographies on ``(n, ..., 2)`` points."""
    shp = s.shape
    q = s.reshape(shp[0], 1, -1, 2)
    # the three rows at once, each as h0 x + h1 y + h2 in that order
    t = H[:, :, 0, None] * q[..., 0] + H[:, :, 1, None] * q[..., 1] + H[:, :, 2, None]
    return np.moveaxis(t[:, :2] / t[:, 2:], 1, -1).reshape(shp)


def _jacobian(H: np.ndarray) -> np.ndarray:
    """``d pixel / d offset`` of each homography at board offset 0."""
    with np.errstate(invalid="ignore", divide="ignore"):
        w = H[:, 2:3, 2:3]
        return (H[:, :2, :2] - H[:, :2, 2:3] * H[:, 2:3, :2] / w) / w


def _frames(pixels, obj, nb) -> LocalFrames:
    """Affine frames fitted to each corner and its neighbours (the window needs only the
    first order at the corner)."""
    n = pixels.shape[0]
    fin = finite_rows(pixels)
    idx = np.concatenate([np.arange(n)[:, None], nb], axis=1)
    safe = np.maximum(idx, 0)
    valid = (idx >= 0) & fin[safe]
    src = obj[safe, :2] - obj[:, None, :2]
    dst = np.where(valid[..., None], pixels[safe], 0.0)
    ok = valid.sum(axis=1) >= 3
    H = np.full((n, 3, 3), np.nan)
    if np.any(ok):
        H[ok] = _fit_affine(src[ok], dst[ok], valid[ok])
    J = _jacobian(H)
    det = J[:, 0, 0] * J[:, 1, 1] - J[:, 0, 1] * J[:, 1, 0]
    ok &= np.isfinite(det) & (np.abs(det) > 0)
    scale = np.where(ok, np.sqrt(np.abs(np.where(ok, det, 1.0))), np.nan)
    return LocalFrames(H, J, scale, ok)


def local_frames(pixels: np.ndarray, obj: np.ndarray, nb: np.ndarray) -> LocalFrames:
    """Local frame per corner: an affine map fitted to the corner and its neighbours (at
    least three points in all).

    Parameters
    ----------
    pixels : (n, 2) array
        Current corner estimates (NaN: missing).
    obj : (n, 3) array
        Board points.
    nb : (n, k) int array
        From :func:`neighbours`.

    Returns
    -------
    LocalFrames
        Each frame is re-centred so that offset 0 maps exactly to its corner. Corners with too
        few neighbours get an isotropic frame of the median scale and ``ok`` False.
    """
    H, J, scale, ok = _frames(pixels, obj, nb)
    fin = finite_rows(pixels)
    bad = ~ok & fin
    if np.any(bad):
        s = median(scale[ok]) if np.any(ok) else 10.0
        H[bad] = np.diag([s, s, 1.0])
        J[bad] = np.diag([s, s])
        scale[bad] = s
    # Re-centre each frame on its corner (the fit passes near, not through, it): an affine
    # frame maps offset 0 to its translation.
    use = fin & np.isfinite(H[:, 0, 0])
    H[use, :2, 2] = pixels[use]
    return LocalFrames(H, J, scale, ok)


def predict_from_neighbours(pixels: np.ndarray, obj: np.ndarray, nb: np.ndarray,
                            affine: bool = False, rows: np.ndarray | None = None) -> np.ndarray:
    """``(n, 2)`` position of each point predicted from its neighbours alone: by a homography
    where five or more are known (perspective), else by an affine map (three or four: four
    neighbours of a corner on the board's edge have three on one line, which leaves a
    homography undetermined), or always affine when ``affine``; NaN where fewer than three.
    With ``rows`` (indices), ``(len(rows), 2)``: those points only (each fit is its own
    point's, so they are the same as the whole board's rows).
    """
    if rows is not None:
        nb, at = nb[rows], obj[rows]
    else:
        at = obj
    n = nb.shape[0]
    fin = finite_rows(pixels)
    safe = np.maximum(nb, 0)
    valid = (nb >= 0) & fin[safe]
    src = obj[safe, :2] - at[:, None, :2]
    dst = np.where(valid[..., None], pixels[safe], 0.0)
    cnt = valid.sum(axis=1)
    out = np.full((n, 2), np.nan)
    for fit, sel in ((_fit_affine, (cnt >= 3) & ((cnt < 5) | affine)),
                     (_fit_homographies, (cnt >= 5) & (not affine))):
        if np.any(sel):
            H = fit(src[sel], dst[sel], valid[sel])
            with np.errstate(invalid="ignore", divide="ignore"):
                out[sel] = H[:, :2, 2] / H[:, 2, 2:3]
    return out


def _predict(pixels: np.ndarray, obj: np.ndarray, nb: np.ndarray, radius: float,
             affine: bool = False, rows: np.ndarray | None = None) -> np.ndarray:
    """:func:`predict_from_neighbours`, and from the points within twice ``radius`` (``nb``'s
    radius) where the near ones cannot predict: a corner on the board's edge whose two
    neighbours along the edge were rejected keeps three known ones, all on the next line, and
    without this its own position, wrong or right, went unchecked (three wrong corners side
    by side on the bottom row of a view under a flare, each ten pixels off, were kept: the
    one nobody could check was the start the other two were restarted from). ``rows``: as
    :func:`predict_from_neighbours`'s (the few corners to restart need only their own)."""
    pred = predict_from_neighbours(pixels, obj, nb, affine, rows)
    fill = ~finite_rows(pred)
    if fill.any():
        at = np.flatnonzero(fill) if rows is None else np.asarray(rows)[fill]
        pred[fill] = predict_from_neighbours(pixels, obj, neighbours(obj, 2.0 * radius), affine,
                                             at)
    return pred


# --- the window: which pixel offsets around a corner are usable -------------------------------


def _window_mask(frames: LocalFrames, win: Window, R: int, margin_px: float, sel):
    """``(m, 2R+1, 2R+1)`` bool: offsets ``d`` (pixels, row = dy, column = dx) whose board
    offset ``J^-1 d`` lies inside the window (and off ChArUco markers). Over a window smaller
    than a square the perspective differs from this first order by a fraction of the
    margin, and a linear map keeps the mask point-symmetric (``d`` and ``-d`` are both in or
    both out), as the cost needs."""
    every = len(sel) == frames.J.shape[0]  # sel: sorted distinct indices, so all of them
    J = frames.J if every else frames.J[sel]
    scale = frames.scale if every else frames.scale[sel]
    det = J[:, 0, 0] * J[:, 1, 1] - J[:, 0, 1] * J[:, 1, 0]
    marg = margin_px / np.maximum(scale, 1e-9)
    half = win.half - marg
    if win.charuco_gap is None:
        # The window is convex, so it holds the whole grid exactly when it holds the grid's
        # four corners, offsets (+-R, +-R), where |J^-1 d| peaks at R (|a| + |b|) for each row
        # (a, b) of J^-1 = adj(J) / det: those corners (all but steep views') skip the
        # per-offset test. The margin, far above float32 rounding, keeps the mask the
        # per-offset test's.
        reach = R * np.abs(J).sum(axis=1)[:, ::-1] / np.abs(det)[:, None]
        full = (reach <= (half * (1.0 - 1e-5))[:, None]).all(axis=1)
        if full.all():
            return _full_mask(J.shape[0], R)
    inv = (np.stack([J[:, 1, 1], -J[:, 0, 1], -J[:, 1, 0], J[:, 0, 0]], -1)
           / det[:, None]).astype(np.float32)
    if win.charuco_gap is None:
        inside = np.ones((J.shape[0], 2 * R + 1, 2 * R + 1), bool)
        part = np.flatnonzero(~full)
        sx, sy = _board_offsets(inv[part], R)
        h = half[part, None, None]
        inside[part] = (np.abs(sx) <= h) & (np.abs(sy) <= h)
        return inside
    sx, sy = _board_offsets(inv, R)
    h = half[:, None, None]
    inside = (np.abs(sx) <= h) & (np.abs(sy) <= h)
    tl = win.charuco_marker_tl[sel][:, None, None]
    q_tl = (sx * sy) > 0  # top-left or bottom-right quadrant (the same colour)
    white = np.where(tl, q_tl, ~q_tl)
    near_edge = np.minimum(np.abs(sx), np.abs(sy)) < (win.charuco_gap - marg)[:, None, None]
    inside &= ~white | near_edge
    return inside


@lru_cache(maxsize=8)
def _full_mask(m: int, R: int) -> np.ndarray:
    """The window mask of ``m`` corners whose windows hold their whole grid (read-only)."""
    out = np.ones((m, 2 * R + 1, 2 * R + 1), bool)
    out.setflags(write=False)
    return out


@lru_cache(maxsize=8)
def _full_weights(m: int, R: int) -> tuple[np.ndarray, np.ndarray]:
    """:func:`_symmetry`'s weights (:func:`_flat_weights`) for :func:`_full_mask`."""
    return _flat_weights(_full_mask(m, R), R)


def _flat_weights(mask: np.ndarray, R: int) -> tuple[np.ndarray, np.ndarray]:
    """``(wx, wy)``, ``(m, (R + 2)(2R + 2))`` float32 each (read-only), laid out as the first
    ``R + 2`` rows of :func:`_interpolate_flat`'s samples: the mask's upper half of the grid,
    its middle row at half weight, zero on the padding column and the row below; ``wx``, the
    weight of the x-gradient, also zero on the first and last column (whose central
    differences would reach beyond the grid)."""
    m, n = mask.shape[0], 2 * R + 1
    wy = np.zeros((m, R + 2, n + 1), np.float32)
    wy[:, : R + 1, :n] = mask[:, : R + 1]
    wy[:, R] *= 0.5
    wx = wy.copy()
    wx[:, :, 0] = 0.0
    wx[:, :, n - 1] = 0.0
    wx, wy = wx.reshape(m, -1), wy.reshape(m, -1)
    wx.setflags(write=False)
    wy.setflags(write=False)
    return wx, wy


def _board_offsets(inv: np.ndarray, R: int):
    """Board offsets ``J^-1 d`` of the grid ``d`` in ``[-R, R]^2``: ``(sx, sy)``, each
    ``(m, 2R+1, 2R+1)`` float32, from the rows of ``J^-1`` in ``inv`` (``(m, 4)`` float32)."""
    g = np.arange(-R, R + 1, dtype=np.float32)
    gx, gy = g[None, None, :], g[None, :, None]
    inv = inv[:, :, None, None]
    return inv[:, 0] * gx + inv[:, 1] * gy, inv[:, 2] * gx + inv[:, 3] * gy


def _radius_px(frames: LocalFrames, win: Window, cap: int, sel) -> np.ndarray:
    """Per corner, the pixel half-size of the box holding the mapped board window."""
    J = np.abs(frames.J[sel])
    r = win.half * np.maximum(J[:, 0, 0] + J[:, 0, 1], J[:, 1, 0] + J[:, 1, 1])
    r = np.where(np.isfinite(r), r, 2.0)
    return np.minimum(np.maximum(np.ceil(r), 2), cap).astype(int)


# --- bilinear patches --------------------------------------------------------------------------


def _windows(img: np.ndarray, k: int) -> np.ndarray:
    """Read-only view ``(h - k + 1, w - k + 1, k, k)`` of every ``k x k`` block of ``img``:
    indexing it by the blocks' top-left pixels gathers all patches in one copy, without an
    index array per sample."""
    h, w = img.shape
    s0, s1 = img.strides
    shape, strides = (h - k + 1, w - k + 1, k, k), (s0, s1, s0, s1)
    if img.flags.c_contiguous:
        # The array constructor on the image's buffer: a tenth of the cost of as_strided,
        # which these small batches pay every iteration.
        view = np.ndarray(shape, img.dtype, img, 0, strides)
        view.flags.writeable = False
        return view
    return np.lib.stride_tricks.as_strided(img, shape, strides, writeable=False)


def _samples(img: np.ndarray, c: np.ndarray, R: int, windows: np.ndarray | None = None,
             flat: bool = False):
    """Bilinear values (float32) on the grid ``c + d``, ``d`` in ``[-R, R]^2`` whole pixels,
    ``(m, 2R+1, 2R+1)``, and their validity (None when every sample is inside the image); all
    samples of a corner share its sub-pixel phase. ``windows``: ``_windows(img, 2R + 2)``, when
    the caller has it. With ``flat``, the values as :func:`_interpolate_flat` gives them
    (the validity as before)."""
    h, w = img.shape
    S = 2 * R + 2
    base = np.floor(c).astype(np.int64)
    f = (c - base).astype(np.float32)
    corner = base - R  # each patch's top-left pixel
    hi = corner.max(axis=0)
    inside = corner.min() >= 0 and hi[0] <= w - S and hi[1] <= h - S
    if inside:
        P = (_windows(img, S) if windows is None else windows)[corner[:, 1], corner[:, 0]]
    else:
        off = np.arange(S)
        ys, xs = corner[:, 1, None] + off, corner[:, 0, None] + off
        P = img[np.clip(ys, 0, h - 1)[:, :, None], np.clip(xs, 0, w - 1)[:, None, :]]
    value = (_interpolate_flat if flat else _interpolate)(P, f)
    if inside:
        return value, None
    return value, _inside(ys, xs, h, w)


def _interpolate(P: np.ndarray, f: np.ndarray) -> np.ndarray:
    """Bilinear values (float32) at the sub-pixel phases ``f`` (``(m, 2)``, x then y) of the
    ``(m, S, S)`` pixel patches ``P``: ``(m, S - 1, S - 1)``."""
    m, S = P.shape[0], P.shape[1]
    return _interpolate_flat(P, f).reshape(m, S, S)[:, : S - 1, : S - 1]


def _interpolate_flat(P: np.ndarray, f: np.ndarray) -> np.ndarray:
    """:func:`_interpolate`'s values as ``(m, S S)``, contiguous: row ``i`` of a patch's values
    at ``[S i, S i + S - 1)``, each row followed by one finite value that is not a sample."""
    m, S = P.shape[0], P.shape[1]
    # (a gather of a uint8 image, or already a new float32 array: not copied again)
    P = P.astype(np.float32, copy=False).reshape(-1)
    # Separable: along x, then along y, each as whole-batch passes over the flat patches
    # (element k + 1 is the right neighbour of k, k + S the one below; the values that mix
    # the end of one row or patch with the next fall in the last row and column, which are
    # not returned). Contiguous passes cost half of the same passes on (m, S, S - 1) slices.
    q = np.empty(m * S * S, np.float32)
    np.subtract(P[1:], P[:-1], out=q[:-1])
    q[-1] = 0.0
    qm = q.reshape(m, -1)
    qm *= f[:, 0, None]
    q += P
    v = np.empty(m * S * S, np.float32)
    np.subtract(q[S:], q[:-S], out=v[:-S])
    v[-S:] = 0.0
    vm = v.reshape(m, -1)
    vm *= f[:, 1, None]
    v += q
    return vm


def _inside(ys: np.ndarray, xs: np.ndarray, h: int, w: int) -> np.ndarray:
    """``(m, S - 1, S - 1)``: which bilinear samples of patches on the pixel rows ``ys`` and
    columns ``xs`` (``(m, S)`` each) use pixels of the image only."""
    iny = (ys >= 0) & (ys < h)
    inx = (xs >= 0) & (xs < w)
    vy = iny[:, :-1] & iny[:, 1:]
    vx = inx[:, :-1] & inx[:, 1:]
    return vy[:, :, None] & vx[:, None, :]


class _HighPass:
    """The high-passed image ``I - G * I`` (``G`` a Gaussian of :data:`_HP_SIGMA` px) on patches
    around ``m`` corners, each reaching ``R + reach`` px from its start: what
    :func:`_symmetry` samples for :func:`_unbias` (filtering the patches costs a fraction of
    filtering a large image). Outside the image the patches repeat its border pixels, and the
    samples that use them are marked invalid as :func:`_samples` does."""

    def __init__(self, img: np.ndarray, centres: np.ndarray, R: int, reach: int = 2):
        h, w = img.shape
        k = _HP_RADIUS
        self.base = np.floor(centres).astype(np.int64)
        lo = self.base - (R + reach + k)  # each raw patch's top-left pixel
        Q = 2 * (R + reach + k) + 2
        m = lo.shape[0]
        if lo.min() >= 0 and lo[:, 0].max() <= w - Q and lo[:, 1].max() <= h - Q:
            P = _windows(img, Q)[lo[:, 1], lo[:, 0]]
        else:
            off = np.arange(Q)
            ys = np.clip(lo[:, 1, None] + off, 0, h - 1)
            xs = np.clip(lo[:, 0, None] + off, 0, w - 1)
            P = img[ys[:, :, None], xs[:, None, :]]
        # (in float32 here: OpenCV's blur of uint8 patches narrower than 32 px differs from
        # that of their float32 values in the last bit)
        P = P.astype(np.float32).reshape(m * Q, Q)
        # The patches stacked into one column: a row of the blur near a patch's top or bottom
        # mixes in its neighbour's rows, but only in the k rows dropped below. The blur and the
        # difference are OpenCV's: about a tenth of a millisecond per 9x6 board in which
        # another image's numpy part runs.
        g = _hp_taps()
        with native():
            blur = cv2.sepFilter2D(P, cv2.CV_32F, g, g, borderType=cv2.BORDER_REPLICATE)
            hp = cv2.subtract(P, blur, dtype=cv2.CV_32F)
        F = Q - 2 * k
        p = hp.reshape(m, Q, Q)[:, k : k + F, k : k + F]
        # every (2R + 2)^2 block of every patch, as a view: a sample is one gather of blocks
        S = 2 * R + 2
        s0, s1, s2 = p.strides
        self.blocks = np.lib.stride_tricks.as_strided(
            p, (m, F - S + 1, F - S + 1, S, S), (s0, s1, s2, s1, s2), writeable=False)
        self.origin = lo + k  # the image pixel of each patch's [0, 0]
        self.lo = self.base - reach  # the lowest whole pixel a corner may reach
        self.hi = self.base + reach
        self.R, self.shape = R, (h, w)

    def samples(self, c: np.ndarray, ia: np.ndarray, R: int, flat: bool = False):
        """As :func:`_samples` for the corners ``ia`` at ``c`` (``R`` as built); a corner
        that moved beyond the patch's reach gets no valid sample."""
        h, w = self.shape
        S = 2 * R + 2
        base = np.floor(c).astype(np.int64)
        f = (c - base).astype(np.float32)
        lo, hi = self.lo[ia], self.hi[ia]
        moved = ((base < lo) | (base > hi)).any(axis=1)
        if moved.any():
            base = np.minimum(np.maximum(base, lo), hi)
        corner = base - lo  # within [0, 2 reach] of each patch's blocks
        value = (_interpolate_flat if flat else _interpolate)(
            self.blocks[ia, corner[:, 1], corner[:, 0]], f)
        top = base - R
        if not moved.any() and top.min() >= 0 and top[:, 0].max() <= w - S and (
                top[:, 1].max() <= h - S):
            return value, None
        off = np.arange(S)
        valid = _inside(top[:, 1, None] + off, top[:, 0, None] + off, h, w)
        valid[moved] = False
        return value, valid


# The high-passed refinement starts at the image's corners, a few hundredths of a pixel away:
# two damped steps reach its fixed point (the first overshoots, the second comes back), and a
# corner whose second step is below a tenth of a pixel counts as settled. Under a strong flare
# the start is up to 0.6 px away far from the axis: those corners go on, up to four steps
# (with two they were left out, and kept the whole flare while the inner ones were
# corrected: a trend across the image that a calibration takes for distortion).
_HP_STEPS = 2
_HP_MAX_STEPS = 4
_HP_SETTLE = 0.1
_HP_SIGMA = 0.7  # px: the high-pass of _unbias (see the module docstring)
_HP_RADIUS = 3  # taps on each side of the Gaussian (4.3 sigma)


@lru_cache(maxsize=1)
def _hp_taps() -> np.ndarray:
    x = np.arange(-_HP_RADIUS, _HP_RADIUS + 1, dtype=np.float64)
    g = np.exp(-0.5 * (x / _HP_SIGMA) ** 2)
    g = (g / g.sum()).astype(np.float32)
    g.setflags(write=False)
    return g


# --- the three refinements -----------------------------------------------------------------------


def _symmetry(img, c0, mask, R, max_iter=10, tol=5e-2, highpass=False):
    """Gauss-Newton on ``sum_d (I(c + d) - I(c - d))^2`` over the masked offsets.

    The Jacobian is taken from the symmetric part ``M(d) = (I(c + d) + I(c - d)) / 2`` of the
    samples (``dr/dc = 2 grad M`` for a symmetric image), not from the gradient of the noisy
    samples themselves: the symmetric and antisymmetric parts of the noise are uncorrelated, so
    the estimating equation ``sum_d grad M(d) r(d) = 0`` stays unbiased, where the samples' own
    gradient would correlate with the residual in every flat area of the window and pull the
    corner towards the middle of a pixel at low contrast. Gauss-Newton converges in two or
    three steps from a start within the window; ``tol`` (pixels) ends it once a step is that
    small, the next being smaller by orders of magnitude.

    With ``highpass``, of the image high-passed on patches around the starts
    (:class:`_HighPass`, for the flare correction), with damped steps (:func:`_damped`).
    """
    source = _HighPass(img, c0, R) if highpass else None
    if highpass:
        max_iter = min(max_iter, _HP_MAX_STEPS)
    c = c0.astype(np.float64)  # a copy
    m = c.shape[0]
    conv = np.zeros(m, bool)
    # r is odd and grad M even in d: the upper half of the grid (the middle row at half weight)
    # holds every mirrored pair once.
    n = 2 * R + 1
    base_w = _full_weights(m, R) if mask is _full_mask(m, R) else _flat_weights(mask, R)
    step = np.full(m, np.inf)
    windows = None if highpass else _windows(img, n + 1)
    if highpass:
        prev = np.zeros((m, 2))
        damp = np.ones(m)
    ia = np.arange(m)  # the corners still iterating, in order
    for it in range(max_iter):
        k = ia.size
        if k == 0:
            break
        every = k == m
        if source is None:
            v, valid = _samples(img, c if every else c[ia], R, windows, flat=True)
        else:
            v, valid = source.samples(c if every else c[ia], ia, R, flat=True)
        wgt = base_w if every else (base_w[0][ia], base_w[1][ia])
        axx, axy, ayy, bx, by = _normal_equations(v, valid, wgt, R)
        # dr/dc = 2 grad M = (central difference of 2M) / 2: the step is -2 A^-1 b, by
        # Cramer's rule: (ayy bx - axy by, axx by - axy bx) / det.
        det = axx * ayy - axy * axy
        good = det > 1e-9 * (axx + ayy) ** 2 + 1e-300
        # (dividing by 1 where the system is singular, whose step is zero)
        scale = np.divide(-2.0, det, out=np.zeros(k), where=good)
        d = np.empty((k, 2))
        np.multiply(ayy * bx - axy * by, scale, out=d[:, 0])
        np.multiply(axx * by - axy * bx, scale, out=d[:, 1])
        if highpass:
            d = _damped(d, ia, prev, damp)
        st = np.hypot(d[:, 0], d[:, 1])
        big = st > 1.0  # at most 1 px per step
        if big.any():
            d[big] *= (1.0 / st[big])[:, None]
        small = st < tol
        if every:
            c += d
            step = st
            conv = good & small
        else:
            c[ia] += d
            step[ia] = st
            conv[ia] = good & small
        ia = ia[good & ~small]
        if highpass and it + 1 == _HP_STEPS and ia.size:
            settled = step[ia] < _HP_SETTLE
            conv[ia[settled]] = True
            ia = ia[~settled]
    # Bilinear interpolation makes the cost piecewise smooth: a corner still taking steps of
    # a hundredth of a pixel after max_iter has settled as well as the image allows.
    if ia.size:
        conv[ia] |= step[ia] < (_HP_SETTLE if highpass else 0.01)
    return c, conv


def _normal_equations(v, valid, wgt, R):
    """The Gauss-Newton system of :func:`_symmetry` for ``k`` corners: its five distinct sums
    ``(axx, axy, ayy, bx, by)`` as the rows of one ``(5, k)`` float64 array (``A = [[axx, axy],
    [axy, ayy]]``, ``b = (bx, by)``), from the flat samples ``v`` (``(k, (2R + 2)^2)``, as
    :func:`_interpolate_flat` gives them), their validity ``valid`` (``(k, 2R + 1, 2R + 1)`` or
    None) and the weights ``wgt`` (:func:`_flat_weights`: ``(wx, wy)``, ``(k, (R + 2)(2R + 2))``
    float32 each)."""
    k, n = v.shape[0], 2 * R + 1
    S = n + 1  # the row length of the flat samples
    K = (R + 1) * S  # the upper half of the grid
    L = K + S  # and the row below it, which its y-differences reach
    end = (S + 1) * (n - 1)  # the flat index of the last sample: d = (R, R)
    wx, wy = wgt
    if valid is not None:
        both = np.zeros((k, L), np.float32)
        both.reshape(k, R + 2, S)[:, : R + 1, :n] = (valid & valid[:, ::-1, ::-1])[:, : R + 1]
        wx, wy = wx * both, wy * both
    # The first L samples of each corner and those at -d (the flat rows reversed from the last
    # sample: row i, column j -> row n - 1 - i, column n - 1 - j; the values between the rows
    # fall on the padding column, of weight zero), each copied once into contiguous rows of
    # L, so that every pass below runs over the whole batch as one 1-d array: numpy buffers
    # its passes over 2-d slices and broadcasts, at two to three times the cost.
    x = np.empty((k, L), np.float32)
    x[:] = v[:, :L]
    u = np.empty((k, L), np.float32)
    u[:] = v[:, end : end - L : -1]
    x, u = x.reshape(-1), u.reshape(-1)
    # Twice the symmetric part; its central differences are 2 grad M. Those that run into
    # the next row or patch or onto the padding column are finite and have weight zero in
    # ``wx`` (the first and last column) or are set to zero here (the first row of ``jy``).
    M = x + u
    jx = np.empty(k * L, np.float32)
    np.subtract(M[2:], M[:-2], out=jx[1:-1])
    jx[0] = jx[-1] = 0.0
    jy = np.empty(k * L, np.float32)
    np.subtract(M[2 * S :], M[: -2 * S], out=jy[S:-S])
    jy[-S:] = 0.0
    jy.reshape(k, L)[:, :S] = 0.0
    r = np.subtract(x, u, out=u)
    # The sums over the upper half; the weighted gradients overwrite M and then jx, once done
    # with (fewer buffers of the batch's size: with more, glibc returned the heap's top to
    # the system and faulted its pages in again every iteration).
    X, Y, Rr = (a.reshape(k, L)[:, :K] for a in (jx, jy, r))
    out = np.empty((5, k), np.float32)
    GX = np.multiply(wx.reshape(-1), jx, out=M).reshape(k, L)[:, :K]
    np.vecdot(GX, X, out=out[0])
    np.vecdot(GX, Y, out=out[1])
    np.vecdot(GX, Rr, out=out[3])
    GY = np.multiply(wy.reshape(-1), jy, out=jx).reshape(k, L)[:, :K]
    np.vecdot(GY, Y, out=out[2])
    np.vecdot(GY, Rr, out=out[4])
    return out.astype(np.float64)


def _damped(d, ia, prev, damp):
    """The Gauss-Newton steps ``d`` of the rows ``ia``, damped where they oscillate; ``prev``
    and ``damp`` (per row) are updated in place.

    The central differences that give the Jacobian underestimate the slopes of the
    high-passed image, whose edges are narrower than a pixel's spacing can resolve, so its
    steps overshoot (by about 1.7 on the renders of the module docstring): a step against the
    previous one with ratio ``rho = -|d| / |d_prev|`` is cut, for it and the next, to ``1 / (1 -
    rho)`` of itself, which reaches the fixed point of a linear oscillation at once."""
    step = d * damp[ia, None]
    p = prev[ia]
    back = step[:, 0] * p[:, 0] + step[:, 1] * p[:, 1] < 0
    if back.any():
        a = np.linalg.norm(p[back], axis=1)
        b = np.linalg.norm(step[back], axis=1)
        factor = np.clip(a / np.maximum(a + b, 1e-300), 0.25, 1.0)
        step[back] *= factor[:, None]
        damp[ia[back]] *= factor
    prev[ia] = step
    return step


def _saddle(img, c0, mask, R, scale, max_iter=12, tol=2e-4):
    """Stationary point of a weighted quadratic fit, re-centred until it stops moving."""
    c = c0.astype(np.float64).copy()
    m = c.shape[0]
    g = np.arange(-R, R + 1, dtype=np.float64)
    dy, dx = np.meshgrid(g, g, indexing="ij")
    basis = np.stack([dx * dx, dx * dy, dy * dy, dx, dy, np.ones_like(dx)], axis=-1)
    # Gaussian weights over a third of the window: a quadratic holds near the crossing only.
    sig = np.maximum(R / 2.0, 1.5)
    gw = np.exp(-(dx * dx + dy * dy) / (2.0 * sig * sig))
    active = np.ones(m, bool)
    conv = np.zeros(m, bool)
    for _ in range(max_iter):
        if not np.any(active):
            break
        ia = np.flatnonzero(active)
        v, valid = _samples(img, c[ia], R)
        v = v.astype(np.float64)
        wgt = (mask[ia] if valid is None else mask[ia] & valid).astype(np.float64) * gw
        A = np.einsum("mij,ijp,ijq->mpq", wgt, basis, basis)
        b = np.einsum("mij,ijp,mij->mp", wgt, basis, v)
        try:
            coef = np.linalg.solve(A + 1e-9 * np.eye(6), b[..., None])[..., 0]
        except np.linalg.LinAlgError:
            break
        a2, ab, b2, e, f = coef[:, 0], coef[:, 1], coef[:, 2], coef[:, 3], coef[:, 4]
        det = 4.0 * a2 * b2 - ab * ab
        saddle = det < 0  # a corner is a saddle, not an extremum
        with np.errstate(divide="ignore", invalid="ignore"):
            sx = np.where(saddle, -(2.0 * b2 * e - ab * f) / det, 0.0)
            sy = np.where(saddle, -(2.0 * a2 * f - ab * e) / det, 0.0)
        step = np.hypot(sx, sy)
        lim = np.minimum(1.0, 1.0 / np.maximum(step, 1e-300))
        c[ia, 0] += sx * lim
        c[ia, 1] += sy * lim
        done = (step < tol) | ~saddle
        conv[ia] = saddle & (step < tol)
        active[ia[done]] = False
    return c, conv


def _subpix_half_windows(frames: LocalFrames, win: Window, cap: int, sel) -> np.ndarray:
    """Largest axis-aligned square half-window (pixels) inside the window's parallelogram
    ``J [-h, h]^2``: for each edge with unit normal ``n`` at distance ``delta`` from the corner,
    a square of half-side ``a`` fits when ``a (|n_x| + |n_y|) <= delta``."""
    J = frames.J[sel]
    h = win.half
    out = np.full(J.shape[0], np.inf)
    for k in (0, 1):  # the parallelogram's two pairs of edges, along the other axis
        e = J[:, :, 1 - k]
        nrm = np.stack([e[:, 1], -e[:, 0]], -1)
        nrm /= np.linalg.norm(nrm, axis=-1, keepdims=True) + 1e-300
        delta = h * np.abs(np.einsum("mj,mj->m", J[:, :, k], nrm))
        out = np.minimum(out, delta / (np.abs(nrm[:, 0]) + np.abs(nrm[:, 1])))
    out = np.where(np.isfinite(out), out, 2.0)
    return np.clip(np.floor(out), 2, cap).astype(int)


def _subpix(img, c0, hw):
    out = c0.astype(np.float64).copy()
    src = img if img.dtype in (np.uint8, np.float32) else img.astype(np.float32)
    for size in sorted(set(hw.tolist())):  # not np.unique: see camcal._stats
        sel = hw == size
        p = out[sel].astype(np.float32).reshape(-1, 1, 2)
        with native():
            p = cv2.cornerSubPix(src, p, (int(size), int(size)), (-1, -1), _SUBPIX_CRITERIA)
        out[sel] = np.asarray(p, dtype=np.float64).reshape(-1, 2)
    return out, np.ones(out.shape[0], bool)


def _classes(radius: np.ndarray, cap: int) -> np.ndarray:
    """Round each half-size up to one of three classes (the mask trims each corner's window
    to its own size), so an image costs at most three vectorised batches."""
    edges = _class_edges(cap)
    return edges[np.searchsorted(edges, np.minimum(radius, cap))]


@lru_cache(maxsize=8)
def _class_edges(cap: int) -> np.ndarray:
    edges = np.array(sorted({min(4, cap), min(8, cap), cap}))
    edges.setflags(write=False)
    return edges


@dataclass(frozen=True)
class _Sampling:
    """How the windows are sampled: their geometry ``win``, the cap on their half-size
    ``cap`` (pixels) and the margin ``margin_px`` kept from their edges."""

    win: object
    cap: float
    margin_px: float


@dataclass(frozen=True)
class _Pass:
    """The first refinement of the corners ``sel`` (indices) from ``start``: the corners
    ``ref``, which converged (``conv``), each corner's square size in the image
    (``square_px``, every corner), and for the symmetry method those of the high-passed image
    (``hp``, ``hp_conv``)."""

    sel: np.ndarray
    start: np.ndarray
    ref: np.ndarray
    conv: np.ndarray
    square_px: np.ndarray
    hp: np.ndarray | None = None
    hp_conv: np.ndarray | None = None


def _run(method, img, c0, frames, sampling: _Sampling, sel, pair=False):
    """One refinement of the corners ``sel`` (indices) from ``c0`` (their starts): ``(pixels,
    converged)``; with ``pair`` (symmetry only) also those of the high-passed image, started at
    the image's, ``(pixels, converged, pixels_hp, converged_hp)``."""
    win, cap, margin_px = sampling.win, sampling.cap, sampling.margin_px
    if method == "subpix":
        hw = _subpix_half_windows(frames, win, cap, sel)
        return _subpix(img, c0, hw)
    fit = _saddle if method == "saddle" else _symmetry
    plan = _plan(frames, win, cap, margin_px, sel)
    out, conv = _batches(fit, img, c0, plan, frames, sel)
    if not pair:
        return out, conv
    # from the image's corners: the high-passed ones are a few hundredths of a pixel away
    hp, hp_conv = _batches(_symmetry, img, out, plan, frames, sel, highpass=True)
    return out, conv, hp, hp_conv


def _plan(frames, win, cap, margin_px, sel) -> list:
    """The vectorised batches of the corners ``sel``, one per window size class: ``(R, k,
    mask)`` with ``k`` the batch's positions in ``sel`` (None: all of them) and ``mask`` its
    :func:`_window_mask` (both passes of the default refinement share them)."""
    radius = _classes(_radius_px(frames, win, cap, sel), cap)
    classes = sorted(set(radius.tolist()))
    if len(classes) == 1:  # the usual case: one batch, no index copies
        R = int(classes[0])
        return [(R, None, _window_mask(frames, win, R, margin_px, sel))]
    plan = []
    for R in classes:
        k = np.flatnonzero(radius == R)
        plan.append((int(R), k, _window_mask(frames, win, int(R), margin_px, sel[k])))
    return plan


def _batches(fit, img, c0, plan, frames, sel, **kw):
    """``fit`` (:func:`_symmetry` or :func:`_saddle`) of the corners ``sel`` from ``c0`` in the
    batches of ``plan`` (:func:`_plan`)."""
    extra = (lambda k: (frames.scale[sel[k]],)) if fit is _saddle else (lambda k: ())
    if plan[0][1] is None:
        R, _, mask = plan[0]
        return fit(img, c0, mask, R, *extra(slice(None)), **kw)
    out = c0.astype(np.float64).copy()
    conv = np.zeros(len(sel), bool)
    for R, k, mask in plan:
        out[k], conv[k] = fit(img, c0[k], mask, R, *extra(k), **kw)
    return out, conv


def refine(
    img: np.ndarray,
    pixels: np.ndarray,
    obj: np.ndarray,
    win: Window,
    method: str = "symmetry",
    max_window: int = 10,
    max_move: float = 0.3,
    margin_px: float = 1.0,
    grid: tuple[int, int] | None = None,
):
    """Refine corners and check each one; retry failures from a better start or drop them.

    Parameters
    ----------
    img : (h, w) uint8 or float32 array
        Full-resolution grey levels.
    pixels : (n, 2) array
        Starting positions (NaN: missing).
    obj : (n, 3) array
        Their board points.
    win : Window
    method : {"symmetry", "symmetry-plain", "saddle", "subpix"}
    max_window : int
        Cap on the window's half-size, pixels.
    max_move : float
        Largest accepted move, as a fraction of the local square size in the image.
    margin_px : float
        Samples closer than this (pixels) to the window's edge, to a ChArUco marker, or to
        the image border are not used (the blur of the optics spreads features).
    grid : (rows, cols), optional
        The points are a whole ``rows x cols`` grid of pitch ``win.pitch``, row-major (a
        chessboard): the frames and the first neighbour check then come from differences
        along the rows and columns, which gives the same maps at a fraction of the cost.

    Returns
    -------
    pixels : (n, 2) array
        Refined corners; NaN where a corner was dropped.
    notes : list of (int, str)
        ``(index, reason)`` for each dropped corner.
    """
    if method not in METHODS:
        raise ValueError(f"unknown refinement {method!r}; choose one of {METHODS}")
    pixels = np.asarray(pixels, dtype=np.float64)
    n = pixels.shape[0]
    notes: list[tuple[int, str]] = []
    fin = finite_rows(pixels)
    if not fin.any():
        return np.full((n, 2), np.nan), notes
    every = bool(fin.all())
    whole = grid is not None and every and grid[0] >= 3 and grid[1] >= 3
    # a whole grid needs the neighbourhoods only to restart corners its checks reject
    nb = None if whole else neighbours(obj, win.radius)
    frames = _grid_frames(pixels, grid, win.pitch) if whole else local_frames(pixels, obj, nb)
    sel = np.flatnonzero(fin)
    start = pixels if every else pixels[sel]
    pair = method == "symmetry"
    sampling = _Sampling(win, max_window, margin_px)
    ref, conv, *hp = _run(method, img, start, frames, sampling, sel, pair)
    if every:
        out = ref.copy()
    else:
        out = np.full((n, 2), np.nan)
        out[sel] = ref
    first_pass = _Pass(sel, start, ref, conv, frames.scale * win.pitch, *hp)
    first = _check(out, first_pass, obj, nb, max_move, img.shape, grid if whole else None,
                   win.radius)
    if not first:
        if pair:
            out = _unbias(out, first_pass, first, obj, win.pitch)
        return out, notes
    if nb is None:
        nb = neighbours(obj, win.radius)
    # Retry from where the accepted neighbours say the corner is, with a fresh frame there;
    # a corner whose neighbours were rejected too waits for them (a few rounds).
    todo = np.array(sorted(first), dtype=np.int64)
    out[todo] = np.nan
    for _ in range(3):
        if todo.size == 0:
            break
        start = _predict(out, obj, nb, win.radius, rows=todo)
        can = np.all(np.isfinite(start), axis=1)
        if not np.any(can):
            break
        retry, start = todo[can], start[can]
        begin = out.copy()
        begin[retry] = start
        fr2 = local_frames(begin, obj, nb)
        ref2, conv2 = _run(method, img, start, fr2, sampling, retry)
        why2 = _verdicts(ref2, start, conv2, fr2.scale[retry] * win.pitch, start, max_move,
                         img.shape)
        for k, i in enumerate(retry):
            if why2[k]:
                notes.append((int(i), f"corner {i} dropped: its refinement {first[int(i)]}, and "
                                      f"restarted from its neighbours' prediction it {why2[k]}"))
            else:
                out[i] = ref2[k]
        todo = todo[~can]
    for i in todo:
        notes.append((int(i), f"corner {i} dropped: its refinement {first[int(i)]}, and too few "
                              "of its neighbours were refined to restart it from their prediction"))
    notes.sort()
    if pair:
        out = _unbias(out, first_pass, first, obj, win.pitch)
    return out, notes


_POOL = 3.0  # squares: the neighbourhood over which _unbias averages its correction


def _unbias(out, first: _Pass, rejected, obj, pitch):
    """The refined corners ``out`` less the flare offset of the ``first`` pass (module
    docstring): its symmetry corners ``ref`` of the corners ``sel`` less those of the
    high-passed image ``hp``, where both converged, the corner was not ``rejected`` and the
    offset is below 2 px and 0.15 squares, pooled over the board by :func:`_robust_pool`
    (corners restarted after a rejection get their neighbours')."""
    ref, conv, hp, hp_conv = first.ref, first.conv, first.hp, first.hp_conv
    sel, square_px = first.sel, first.square_px
    n = out.shape[0]
    every = sel.size == n
    d = ref - hp if every else np.zeros((n, 2))
    if not every:
        d[sel] = ref - hp
    ds, sq = (d, square_px) if every else (d[sel], square_px[sel])
    with np.errstate(invalid="ignore"):
        ok = conv & hp_conv & (norms(ds) <= np.minimum(2.0, 0.15 * sq))
    good = ok if every else np.zeros(n, bool)
    if not every:
        good[sel] = ok
    if rejected:
        good[list(rejected)] = False
    fin = finite_rows(out)
    if not good[fin].any():
        return out
    if fin.all():
        return out - _shrunk(*_robust_pool(d, good, obj, pitch), d)
    res = out.copy()
    res[fin] -= _shrunk(*_robust_pool(d[fin], good[fin], obj[fin], pitch), d[fin])
    return res


def _shrunk(fit, lever, used, d):
    """The pooled offsets ``fit`` shrunk by the share of their spread that is not their own
    noise (positive-part James-Stein, one factor per board): each offset's noise is
    ``sigma^2 lever`` per axis, ``sigma^2`` estimated from the residuals ``d - fit`` of the
    ``used`` points (whose expected square is ``2 sigma^2 (1 - lever)``).

    Pooled over neighbouring corners the noise of the high-passed corners is smooth over the
    board, which a calibration cannot tell from a view's geometry: on clean renders of the
    CLI demo it doubled the error of the focal lengths and principal point when applied in
    full. Where there is a flare its offsets stand far above that noise and the factor is
    about 1; where there is none it is about 0."""
    if used.all():  # (the same sums as over the copies below)
        du, fu, lu = d, fit, lever
    elif used.any():
        du, fu, lu = d[used], fit[used], lever[used]
    else:
        return fit
    r = du - fu
    sigma2 = float((r * r).sum()) / max(2.0 * float((1.0 - lu).sum()), 1e-12)
    total = float((fu * fu).sum())
    noise = 2.0 * sigma2 * float(lu.sum())
    factor = max(0.0, 1.0 - noise / total) if total > 0 else 0.0
    return fit * factor


def _robust_pool(d, good, obj, pitch):
    """:func:`_pooled` without the offsets far from their neighbourhood's median (a high-passed
    corner that settled on another feature): more than 0.1 px and five times the median such
    distance. Returns the pooled offsets, their leverages and the points used."""
    miss = norms(d - _local_medians(d, good, obj, _POOL * pitch))
    with np.errstate(invalid="ignore"):
        astray = good & (miss > max(0.1, 5.0 * small_median(miss[good])))
    used = good & ~astray
    fit, lever = _pooled(d, used, obj, pitch)
    return fit, lever, used


def _local_medians(d, good, obj, radius):
    """``(m, 2)``: per point, the median of each component of ``d`` over the ``good`` points
    within ``radius`` on the board, itself included (NaN where there are none)."""
    safe, present = _pool_index(obj, radius)
    m, k = safe.shape
    valid = present & good[safe]
    # Both components' neighbourhoods as the rows of one (2 m, k) array, gathered from the
    # flat components with a NaN slot after each for the points not there, and sorted along
    # its contiguous rows (NaN last): gathers and sorts over other axes, or with a
    # broadcast mask, cost several times as much.
    ext = np.empty((2, m + 1))
    ext[:, :m] = d.T
    ext[:, m] = np.nan
    at = np.where(valid, safe, m)
    vals = ext.reshape(-1)[np.concatenate([at, at + (m + 1)])]
    vals.sort(axis=1)
    cnt = valid.sum(axis=1)
    lo = np.maximum(cnt - 1, 0) // 2
    hi = np.minimum(cnt // 2, k - 1)
    start = np.arange(0, 2 * m * k, k)
    flat = vals.reshape(-1)
    lo = flat[start + np.concatenate([lo, lo])]
    hi = flat[start + np.concatenate([hi, hi])]
    return (0.5 * (lo + hi)).reshape(2, m).T


_POOL_INDEX: dict = {}


def _pool_index(obj: np.ndarray, radius: float):
    """``(safe, present)``, ``(m, k)`` each (read-only): per point, itself and its
    :func:`neighbours` within ``radius`` (absent ones as index 0), and which are there.
    Cached per board layout."""
    key = (obj.shape, obj.tobytes(), float(radius))
    hit = _POOL_INDEX.get(key)
    if hit is None:
        m = obj.shape[0]
        idx = np.concatenate([np.arange(m)[:, None], neighbours(obj, radius)], axis=1)
        hit = (np.maximum(idx, 0), idx >= 0)
        for a in hit:
            a.setflags(write=False)
        if len(_POOL_INDEX) > 64:
            _POOL_INDEX.clear()
        _POOL_INDEX[key] = hit
    return hit


def _pooled(d: np.ndarray, good: np.ndarray, obj: np.ndarray, pitch: float):
    """``(m, 2)``: per point, the affine least-squares fit of ``d`` over the ``good`` points
    within :data:`_POOL` squares of it on the board, at the point (the mean where those are
    too few or collinear, zero where there are none); and ``(m,)``, the weight of the point's
    own ``d`` in it (its leverage). Both from :func:`_pool_hat`, cached as one matrix when
    every point is good."""
    if good.all():
        W = _pool_weights(obj, pitch)
        return W @ d, np.diagonal(W)
    safe, h = _pool_hat(good, obj, pitch)
    return np.einsum("mk,mkj->mj", h, d[safe]), h[:, 0]


def _pool_hat(good: np.ndarray, obj: np.ndarray, pitch: float):
    """The weights of :func:`_pooled`'s fits, which are linear in the offsets: ``(safe, h)``, both
    ``(m, k)``, with point ``i``'s fit ``sum_k h[i, k] d[safe[i, k]]`` (column 0 is the point
    itself; ``h`` is zero where a neighbour is absent or not good).

    The affine fit ``d ~ a + A s`` over the board offsets ``s_k`` (in squares) from the point,
    with weights ``w_k``, takes at ``s = 0`` the value ``a = md - A ms``; as ``A = B^T C^-1``
    (``C`` the sources' covariance, ``B`` their cross-covariance with ``d``) and the centred
    sources sum to zero, ``a = sum_k w_k d_k (1 / n - (s_k - ms)^T C^-1 ms)``. Where fewer
    than three points are good or they are collinear, the fit is their mean (``w_k / n``);
    with none, zero. In closed form for every point at once: the weights of the whole board
    cost what one fit did (they were found from one fit per unit vector, quadratic in the
    number of points: 0.2 s for a 13x12 chessboard, for every new set of detected points)."""
    m = obj.shape[0]
    nb = neighbours(obj, _POOL * pitch)
    idx = np.concatenate([np.arange(m)[:, None], nb], axis=1)
    safe = np.maximum(idx, 0)
    w = ((idx >= 0) & good[safe]).astype(np.float64)
    src = (obj[safe, :2] - obj[:, None, :2]) / pitch
    cnt = w.sum(axis=1)
    n = np.maximum(cnt, 1.0)
    ms = np.einsum("mk,mkj->mj", w, src) / n[:, None]
    c = src - ms[:, None]
    C = np.einsum("mk,mki,mkj->mij", w, c, c)
    det = C[:, 0, 0] * C[:, 1, 1] - C[:, 0, 1] * C[:, 1, 0]
    fit = (cnt >= 3) & (np.abs(det) > 1e-12 * (C[:, 0, 0] + C[:, 1, 1]) ** 2)
    # C^-1 ms by the adjugate (1 where the fit is the mean, whose term is dropped below)
    dt = np.where(fit, det, 1.0)
    q = np.stack([C[:, 1, 1] * ms[:, 0] - C[:, 0, 1] * ms[:, 1],
                  C[:, 0, 0] * ms[:, 1] - C[:, 1, 0] * ms[:, 0]], -1) / dt[:, None]
    lever = np.where(fit[:, None], np.einsum("mkj,mj->mk", c, q), 0.0)
    h = w * (1.0 / n[:, None] - lever)
    return safe, h


_POOL_WEIGHTS: dict = {}


def _pool_weights(obj: np.ndarray, pitch: float) -> np.ndarray:
    """``(m, m)``: :func:`_pooled`'s fits with every point good as one linear map, from
    :func:`_pool_hat`; cached per board layout."""
    key = (obj.shape, obj.tobytes(), float(pitch))
    hit = _POOL_WEIGHTS.get(key)
    if hit is None:
        m = obj.shape[0]
        safe, h = _pool_hat(np.ones(m, bool), obj, pitch)
        hit = np.zeros((m, m))
        # absent neighbours point at 0 with weight 0; no point is listed twice in a row
        np.add.at(hit, (np.repeat(np.arange(m), safe.shape[1]), safe.reshape(-1)),
                  h.reshape(-1))
        if len(_POOL_WEIGHTS) > 16:
            _POOL_WEIGHTS.clear()
        hit.setflags(write=False)
        _POOL_WEIGHTS[key] = hit
    return hit


_MAX_OFF = 0.25  # farthest a corner may lie from its neighbours' prediction (in squares)


def _grid_frames(pixels: np.ndarray, grid: tuple[int, int], pitch: float) -> LocalFrames:
    """Frames of a whole grid from central differences along its rows and columns (one-sided
    on the border): the affine fit of a corner's 3x3 neighbourhood, to first order."""
    rows, cols = grid
    P = pixels.reshape(rows, cols, 2)
    J = np.empty((rows, cols, 2, 2))  # [..., :, 0]: along the rows (x), [..., :, 1]: along y
    gx, gy = J[..., 0], J[..., 1]
    np.subtract(P[:, 2:], P[:, :-2], out=gx[:, 1:-1])
    gx[:, 1:-1] *= 0.5
    np.subtract(P[:, 1], P[:, 0], out=gx[:, 0])
    np.subtract(P[:, -1], P[:, -2], out=gx[:, -1])
    np.subtract(P[2:], P[:-2], out=gy[1:-1])
    gy[1:-1] *= 0.5
    np.subtract(P[1], P[0], out=gy[0])
    np.subtract(P[-1], P[-2], out=gy[-1])
    J = J.reshape(-1, 2, 2)
    J /= pitch
    det = J[:, 0, 0] * J[:, 1, 1] - J[:, 0, 1] * J[:, 1, 0]
    ok = np.abs(det) > 0
    H = np.zeros((J.shape[0], 3, 3))
    H[:, :2, :2] = J
    H[:, :2, 2] = pixels
    H[:, 2, 2] = 1.0
    scale = np.sqrt(np.abs(det))
    return LocalFrames(H, J, scale, ok)


def _grid_predict(pixels: np.ndarray, grid: tuple[int, int]) -> np.ndarray:
    """Each corner of a whole grid predicted from its row and column neighbours alone: the
    mean of the midpoints of its two neighbours along each axis (linear extrapolation from
    the next two on the border)."""
    rows, cols = grid
    P = pixels.reshape(rows, cols, 2)
    px = np.empty_like(P)
    py = np.empty_like(P)
    px[:, 1:-1] = 0.5 * (P[:, 2:] + P[:, :-2])
    px[:, 0] = 2.0 * P[:, 1] - P[:, 2]
    px[:, -1] = 2.0 * P[:, -2] - P[:, -3]
    py[1:-1] = 0.5 * (P[2:] + P[:-2])
    py[0] = 2.0 * P[1] - P[2]
    py[-1] = 2.0 * P[-2] - P[-3]
    return (0.5 * (px + py)).reshape(-1, 2)


def _check(out, first: _Pass, obj, nb, max_move, shape, grid=None, radius=None) -> dict:
    """``{index: reason}`` of the corners ``first.sel`` refined by the ``first`` pass not to
    accept; those are set to NaN in ``out``. ``nb`` may be None (then ``neighbours(obj,
    radius)`` when needed).

    A corner that settled on the wrong feature (or stayed on a blank start) disagrees with
    where its neighbours put it; one wrong neighbour among several moves a prediction by a
    fraction of its error, but two wrong ones side by side (the far corner of a steep view)
    can hide each other: so the check is repeated without the corners it rejected until it
    rejects no more.
    """
    ref, start, conv, square_px, sel = (first.ref, first.start, first.conv, first.square_px,
                                        first.sel)
    why = _verdicts(ref, start, conv, square_px[sel], None, max_move, shape)
    bad = {int(sel[k]): w for k, w in enumerate(why) if w} if any(why) else {}
    if bad:
        out[list(bad)] = np.nan
    for rnd in range(4):
        keep = (np.arange(len(sel)) if rnd == 0 and not bad
                else np.flatnonzero(finite_rows(out[sel])))
        if grid is not None and keep.size == out.shape[0]:
            # the whole grid (sel and keep are every corner)
            d = out - _grid_predict(out, grid)
            sq = square_px
        else:
            if nb is None:
                nb = neighbours(obj, radius)
            pred = _predict(out, obj, nb, radius, affine=True, rows=sel[keep])
            d = out[sel[keep]] - pred
            sq = square_px[sel[keep]]
        off = norms(d)
        astray = np.flatnonzero(np.isfinite(off) & (off > _MAX_OFF * sq))
        if astray.size == 0:
            break
        for k in astray:
            i = int(sel[keep[k]])
            bad[i] = (f"ended {off[k]:.1f} px ({off[k] / sq[k]:.2f} of a square) from where its "
                      "neighbours put it")
        out[sel[keep[astray]]] = np.nan
    return bad


def _verdicts(ref, start, conv, square_px, pred, max_move, shape) -> list[str]:
    """Per corner, why its refinement is not accepted (empty string: accepted); ``pred``:
    where its neighbours put it, or None (no such check)."""
    h, w = shape
    sq = np.maximum(square_px, 1e-9)
    moved = norms(ref - start)
    with np.errstate(invalid="ignore"):
        # NaN fails every comparison: a corner lost to NaN has left the image too
        x, y = ref[:, 0], ref[:, 1]
        gone = ~((x >= 0) & (x <= w - 1) & (y >= 0) & (y <= h - 1))
        still = moved == 0.0
        far = moved > max_move * sq
        bad = gone | still | far | ~conv
        if pred is not None:
            off = norms(ref - pred)
            astray = np.isfinite(off) & (off > _MAX_OFF * sq)
            bad |= astray
    out = [""] * ref.shape[0]
    if not bad.any():
        return out
    for k in np.flatnonzero(bad):  # strings for the failures only
        if gone[k]:
            out[k] = "left the image"
        elif still[k]:
            out[k] = "did not move from its start (a flat or saturated window)"
        elif far[k]:
            out[k] = f"moved {moved[k]:.1f} px ({moved[k] / sq[k]:.2f} of a square)"
        elif not conv[k]:
            out[k] = "did not converge"
        else:
            out[k] = (f"ended {off[k]:.1f} px ({off[k] / sq[k]:.2f} of a square) from where "
                      "its neighbours put it")
    return out
