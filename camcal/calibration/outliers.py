"""Stage 4 of calibration: outlier rejection that keeps clean data and never hides model error.

A corner is an outlier when its residual is far beyond the noise *and* unlike its neighbours'
on the board: further from what a plane fitted to its neighbours' residuals predicts for it
than noise explains. The second test is what
separates a bad corner from a lean model: the residual
field of a lens model that is too simple is smooth over the board (neighbouring corners move
together), whereas a displaced or mislabelled corner stands alone. Corners that are far beyond
the noise but consistent with their neighbours are kept, counted by image region, and reported
as evidence of model error.

The fit the residuals are judged at is itself robust (Cauchy IRLS, scale 3 sigma) whenever there
is anything to judge, so that gross outliers cannot drag the solution and make clean corners
look bad; the decision is re-made over every corner after each refit, so a corner rejected in an
early round comes back when the refit explains it.

For Gaussian noise ``|r|^2 / sigma^2`` is chi-square with 2 degrees of freedom, so a clean
corner exceeds ``threshold = 5.5`` sigma with probability ``exp(-5.5^2 / 2) = 2.7e-7``.
"""

from __future__ import annotations

import math

import numpy as np

from camcal._dataclass import dataclass
from camcal._rows import finite_rows, norms, select_rows
from camcal._stats import median, nanmedian
from camcal.calibration.problem import Observations

__all__ = [
    "robust_sigma", "Classification", "classify", "region_summary", "regional_test",
    "peripheral_cluster_test", "MAD_TO_SIGMA",
]

#: Median absolute deviation to standard deviation for a Gaussian.
MAD_TO_SIGMA = 1.482602218505602

# Neighbours on the board a corner's residual is compared with.
_NEIGHBOURS = 8


def robust_sigma(r: np.ndarray) -> float:
    """Noise per coordinate from residuals ``(M, 2)`` by the median absolute deviation."""
    r = select_rows(r, finite_rows(r))
    if r.size == 0:
        return float("nan")
    return float(MAD_TO_SIGMA * median(np.abs(r)))


@dataclass(eq=False)  # arrays: no field-wise ==
class Classification:
    """The verdict on every observation of one :class:`Observations`.

    Attributes
    ----------
    bad : (M,) bool
        Outlier corners (and every corner of a dropped view).
    consistent : (M,) bool
        Far beyond the noise but consistent with the neighbours: model-error evidence, kept.
    reasons : (M,) object array of str
    bad_views : dict (camera index, frame number) -> reason
    sigma : (C,) array
        Robust noise per camera, pixels per coordinate.
    alone : (M,) bool
        The outlier corners judged on their own (beyond the noise and their neighbours, or not
        projectable), as opposed to those rejected only with their view.
    """

    bad: np.ndarray
    consistent: np.ndarray
    reasons: np.ndarray
    bad_views: dict
    sigma: np.ndarray
    alone: np.ndarray


def _nearest(P: np.ndarray, k: int) -> np.ndarray:
    """Indices ``(n, k)`` of each point's ``k`` nearest other points (one board view: a few
    hundred points, so the full distance matrix is cheap, in blocks for large boards)."""
    n = P.shape[0]
    out = np.empty((n, k), dtype=np.intp)
    sq = np.sum(P * P, axis=1)
    for a in range(0, n, 1024):
        d = sq[a:a + 1024, None] + sq[None, :] - 2.0 * P[a:a + 1024] @ P.T
        d[np.arange(d.shape[0]), np.arange(a, a + d.shape[0])] = np.inf  # not itself
        idx = np.argpartition(d, k - 1, axis=1)[:, :k]
        order = np.argsort(np.take_along_axis(d, idx, axis=1), axis=1, kind="stable")
        out[a:a + 1024] = np.take_along_axis(idx, order, axis=1)
    return out


def _chi2_sf(x: float, dof: int) -> float:
    """Chi-square survival function by the Wilson-Hilferty cube-root normal approximation
    (Wilson & Hilferty 1931; relative error of a few per cent in the tail for ``dof >= 10``,
    which is all a 1e-3 threshold needs) - no SciPy import on the calibration path."""
    if dof <= 0:
        return 1.0
    h = 2.0 / (9.0 * dof)
    z = ((x / dof) ** (1.0 / 3.0) - (1.0 - h)) / math.sqrt(h)
    return 0.5 * math.erfc(z / math.sqrt(2.0))


def _binom_sf(k: int, n: int, p: float) -> float:
    """``P(X >= k)`` for ``X ~ Binomial(n, p)``, summed exactly in log space."""
    if k <= 0:
        return 1.0
    if p <= 0.0:
        return 0.0
    if p >= 1.0:
        return 1.0
    lp, lq = math.log(p), math.log1p(-p)
    terms = [math.lgamma(n + 1) - math.lgamma(j + 1) - math.lgamma(n - j + 1) + j * lp
             + (n - j) * lq for j in range(k, n + 1)]
    m = max(terms)
    return min(1.0, math.exp(m) * sum(math.exp(t - m) for t in terms))


def _local_residuals(obs: Observations, r: np.ndarray, rows: np.ndarray, limit: np.ndarray):
    """For the rows of one view, each corner's residual minus what its nearest board neighbours
    predict for it ``(n, 2)``: the value at the corner of a plane (affine in the board
    coordinates) fitted to the neighbours' residuals.

    A smooth residual field (a lean lens model) is predicted by its neighbourhood, to second
    order; an isolated bad corner is not; a scrambled view is predicted nowhere. Neighbours that
    stand out from their own neighbourhood's median by more than ``limit`` ``(n,)`` px are left
    out of the fits, so one bad corner cannot make its clean neighbours look bad.
    """
    P = obs.X[rows]
    R = r[rows]
    n = rows.size
    k = min(_NEIGHBOURS, n - 1)
    if k < 2:
        return R.copy()
    nb = _nearest(P, k)
    med = nanmedian(R[nb], axis=1)
    suspect = np.linalg.norm(R - med, axis=1) > limit
    # board coordinates of the plane the points span (planar targets: X, Y; else all three)
    d = 2 if np.ptp(P[:, 2]) <= 1e-9 * max(1.0, float(np.ptp(P))) else 3
    D = P[nb, :d] - P[:, None, :d]  # (n, k, d), centred on the corner
    A = np.concatenate([np.ones((n, k, 1)), D], axis=2)  # (n, k, d + 1)
    w = (~suspect[nb]).astype(np.float64)  # (n, k)
    AtW = A.transpose(0, 2, 1) * w[:, None, :]
    N = AtW @ A
    N[:, np.arange(d + 1), np.arange(d + 1)] += 1e-9 * np.maximum(
        np.trace(N, axis1=1, axis2=2), 1e-12)[:, None]
    enough = w.sum(axis=1) >= d + 2
    pred = med.copy()
    if np.any(enough):
        beta = np.linalg.solve(N[enough], AtW[enough] @ R[nb][enough])  # (m, d + 1, 2)
        pred[enough] = beta[:, 0, :]
    return R - pred


def classify(obs: Observations, r: np.ndarray, n_cameras: int, threshold: float,
             min_views: int = 3) -> Classification:
    """Judge every observation at residuals ``r`` ``(M, 2)`` (pixels, NaN where unprojectable).

    A corner is bad when ``|r| > threshold sigma`` and ``|r - what its neighbours predict| >
    threshold sigma`` (:func:`_local_residuals`; ``sigma``: the camera's robust noise, by the
    MAD), or when it cannot be projected. A view is dropped when more than half of its corners
    are bad (a wrong detection or point order), or - with at least ``min_views`` views of the
    camera - when its residuals have an RMS above 3 times the median view's and its corners
    depart from what their neighbours predict by more than ``threshold / 2`` noise sigmas RMS
    (what no smooth lens error explains).
    """
    M = r.shape[0]
    norm = norms(r)
    finite = np.isfinite(norm)
    sigma = np.array([robust_sigma(select_rows(r, obs.cam == c)) for c in range(n_cameras)])
    sig = np.maximum(np.nan_to_num(sigma, nan=1.0), 1e-9)[obs.cam]
    cand = ~finite | (norm > threshold * sig)
    bad = ~finite
    alone = ~finite
    consistent = np.zeros(M, bool)
    reasons = np.full(M, "", dtype=object)
    reasons[~finite] = "cannot be projected (behind the camera or outside the lens model's domain)"
    views = obs.cam.astype(np.int64) * (obs.n_frames + 1) + obs.frame
    order = np.argsort(views, kind="stable")
    bounds = np.flatnonzero(np.diff(views[order])) + 1
    starts = np.concatenate([[0], bounds])
    # plain view RMS over the projectable corners, every view at once; the neighbour test runs
    # only on views that have candidates or a suspicious RMS, so a clean calibration pays
    # nothing for it
    sq = np.where(finite, norm, 0.0)[order] ** 2
    n_fin = np.add.reduceat(finite[order].astype(np.int64), starts) if M else np.zeros(0, int)
    vrms = np.sqrt(np.add.reduceat(sq, starts) / np.maximum(n_fin, 1)) if M else np.zeros(0)
    vcam = obs.cam[order][starts].astype(int) if M else np.zeros(0, int)
    med = {c: float(median(vrms[vcam == c])) if np.any(vcam == c) else np.nan
           for c in range(n_cameras)}
    n_views_cam = np.bincount(vcam, minlength=n_cameras)
    med_of = np.array([med[c] for c in range(n_cameras)])[vcam]
    sig_of = np.maximum(np.asarray(sigma, dtype=np.float64), 1e-9)[vcam]
    suspicious_v = ((n_views_cam[vcam] >= min_views) & (vrms > 3.0 * med_of)
                    & (vrms > 0.5 * threshold * sig_of))
    has_cand = (np.add.reduceat((cand & finite)[order].astype(np.int64), starts) > 0
                if M else np.zeros(0, bool))
    bad_views = {}
    for g in np.flatnonzero(suspicious_v | has_cand):
        rows = order[starts[g]:(starts[g + 1] if g + 1 < starts.size else M)]
        c = int(vcam[g])
        suspicious = bool(suspicious_v[g])
        ok = finite[rows]
        loc = np.full((rows.size, 2), np.nan)
        if ok.sum() > 2:
            loc[ok] = _local_residuals(obs, r, rows[ok], threshold * sig[rows][ok])
        lnorm = np.linalg.norm(loc, axis=1)
        cm = cand[rows] & ok
        # beyond the noise, and beyond it too from what the neighbourhood predicts
        is_bad = cm & (lnorm > threshold * sig[rows])
        bad[rows[is_bad]] = True
        alone[rows[is_bad]] = True
        consistent[rows[cm & ~is_bad]] = True
        for j, rn, ln in zip(rows[is_bad], norm[rows[is_bad]], lnorm[is_bad], strict=True):
            reasons[j] = (f"residual {rn:.2f} px, {ln:.2f} px from its neighbours' > "
                          f"{threshold:g} x robust sigma {sig[j]:.3g} px")
        frame = obs.frames[int(obs.frame[rows[0]])]
        nb = int(np.count_nonzero(bad[rows]))
        # the view's departures from what its neighbourhoods predict, in noise sigmas: about 1
        # for noise and for a smooth (lean-model) error, large for a scrambled view
        scaled = lnorm[ok] / sig[rows][ok]
        lr = float(np.sqrt(np.nanmean(scaled**2))) if ok.any() else np.inf
        if nb > 0.5 * rows.size:
            bad_views[(c, frame)] = (f"{nb} of {rows.size} corners are outliers (a wrong "
                                     "detection or point order?)")
        elif suspicious and lr > threshold / 2.0:
            bad_views[(c, frame)] = (
                f"view rms {vrms[g]:.3g} px > 3 x the median view's {med[c]:.3g} px, and its "
                f"corners depart from what their neighbours predict by {lr:.2g} x the noise, "
                "which no smooth lens error explains (a wrong detection, or the board moved?)")
    for key, why in bad_views.items():
        c, frame = key
        rows = np.nonzero((obs.cam == c) & (np.asarray(obs.frames)[obs.frame] == frame))[0]
        bad[rows] = True
        consistent[rows] = False
        for j in rows:
            if not reasons[j]:
                reasons[j] = f"view dropped: {why}"
    return Classification(bad, consistent, reasons, bad_views, sigma, alone)


def region_summary(uv: np.ndarray, image_size, principal_point) -> str:
    """Where pixels ``(n, 2)`` lie: counts by radius from the principal point (centre, middle,
    periphery: thirds of the largest radius in the image) and by image quadrant."""
    if uv.shape[0] == 0:
        return "none"
    w, h = image_size
    pp = np.asarray(principal_point, dtype=np.float64)
    corners = np.array([[0, 0], [w - 1, 0], [0, h - 1], [w - 1, h - 1]], dtype=np.float64)
    rmax = np.max(np.linalg.norm(corners - pp, axis=1))
    rad = norms(uv - pp) / rmax
    counts = np.histogram(np.clip(rad, 0, 1), bins=[0, 1 / 3, 2 / 3, 1.0 + 1e-9])[0]
    left = uv[:, 0] < pp[0]
    top = uv[:, 1] < pp[1]
    quad = [int(np.count_nonzero(top & left)), int(np.count_nonzero(top & ~left)),
            int(np.count_nonzero(~top & left)), int(np.count_nonzero(~top & ~left))]
    return (f"{counts[0]} central, {counts[1]} middle, {counts[2]} peripheral (by radius from "
            f"the principal point); by quadrant top-left {quad[0]}, top-right {quad[1]}, "
            f"bottom-left {quad[2]}, bottom-right {quad[3]}")


def regional_test(uv: np.ndarray, r: np.ndarray, image_size, sigma: float,
                  cells=(20, 14), min_count: int = 3):
    """Whether the binned mean residual over the image is larger than noise explains.

    The image is cut into ``cells`` (mrcal's regional map: 20 x 14); in a cell with ``n`` corners
    and mean residual ``m``, ``n |m|^2 / sigma^2`` is chi-square with 2 degrees of freedom when
    the residuals are noise alone. The sum over the cells with at least ``min_count`` corners is
    tested against chi-square with ``2 K`` degrees of freedom (conservative: the fit itself takes
    some of the residuals' freedom).

    Returns
    -------
    statistic, dof, p_value : float, int, float
    """
    ok = finite_rows(r)
    uv, r = select_rows(uv, ok), select_rows(r, ok)
    if uv.shape[0] == 0 or not (sigma > 0):
        return 0.0, 0, 1.0
    w, h = image_size
    nx, ny = cells
    ix = np.clip((uv[:, 0] / w * nx).astype(int), 0, nx - 1)
    iy = np.clip((uv[:, 1] / h * ny).astype(int), 0, ny - 1)
    k = iy * nx + ix
    n = np.bincount(k, minlength=nx * ny)
    sx = np.bincount(k, weights=r[:, 0], minlength=nx * ny)
    sy = np.bincount(k, weights=r[:, 1], minlength=nx * ny)
    use = n >= min_count
    if not np.any(use):
        return 0.0, 0, 1.0
    stat = float(np.sum((sx[use] ** 2 + sy[use] ** 2) / n[use]) / sigma**2)
    dof = int(2 * np.count_nonzero(use))
    return stat, dof, _chi2_sf(stat, dof)


def peripheral_cluster_test(uv_rejected: np.ndarray, uv_all: np.ndarray, principal_point,
                            image_size) -> tuple[int, int, float]:
    """Whether rejected corners crowd the image periphery more than chance allows.

    Gross outliers (a bad corner, a reflection) fall anywhere; a lens model that is too lean
    fails first where the image is widest. With ``p0`` the share of all corners in the outer
    third of the radius from the principal point, the number of rejected corners there is
    binomial ``(n, p0)`` if rejection is blind to position.

    Returns
    -------
    k, n, p_value : int, int, float
        Rejected corners in the periphery, rejected corners, ``P(X >= k)``.
    """
    n = int(uv_rejected.shape[0])
    if n == 0 or uv_all.shape[0] == 0:
        return 0, n, 1.0
    pp = np.asarray(principal_point, dtype=np.float64)
    w, h = image_size
    corners = np.array([[0, 0], [w - 1, 0], [0, h - 1], [w - 1, h - 1]], dtype=np.float64)
    rmax = np.max(np.linalg.norm(corners - pp, axis=1))
    outer = 2.0 / 3.0 * rmax
    p0 = float(np.mean(norms(uv_all - pp) > outer))
    k = int(np.count_nonzero(norms(uv_rejected - pp) > outer))
    if p0 <= 0.0:
        return k, n, 0.0 if k else 1.0
    return k, n, _binom_sf(k, n, p0)
