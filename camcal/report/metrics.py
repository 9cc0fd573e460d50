"""The numbers behind the report's pictures: pure numpy, vectorised over corners and pixels.

Every function takes plain arrays (or a :class:`camcal.report.data.CameraData`) and returns
arrays or small named tuples; :mod:`camcal.report.plots` draws them. The regional map and the
binned statistics follow mrcal's residual diagnostics (mrcal ``doc/tour.org``: residuals
binned over the imager reveal model error that the RMS hides).
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np

from camcal.camera import Camera

__all__ = [
    "Regional",
    "Radial",
    "Coverage",
    "DistortionField",
    "UncertaintyField",
    "rms",
    "summary",
    "regional",
    "coverage",
    "radial",
    "gaussian_pdf",
    "distortion_field",
    "uncertainty_field",
    "working_distance",
    "board_outlines",
    "worst_corners",
    "robust_sigma",
    "REGION_CELLS",
]

#: Cells of the regional map and the coverage map, (across, down), as mrcal's regional plot.
REGION_CELLS = (20, 14)

_MAD_TO_SIGMA = 1.482602218505602


def rms(r: np.ndarray) -> float:
    """``sqrt(mean |r_i|^2)`` over the finite rows of ``r`` ``(M, 2)``, pixels (NaN if none):
    the RMS that ``cv2.calibrateCamera`` returns."""
    r = np.asarray(r, float).reshape(-1, 2)
    r = r[np.all(np.isfinite(r), axis=1)]
    return float(np.sqrt(np.mean(np.sum(r * r, axis=1)))) if r.size else float("nan")


def robust_sigma(r: np.ndarray) -> float:
    """Noise per coordinate by the median absolute deviation of the residual coordinates."""
    r = np.asarray(r, float).reshape(-1)
    r = r[np.isfinite(r)]
    return float(_MAD_TO_SIGMA * np.median(np.abs(r))) if r.size else float("nan")


#: The drop reason of a rig frame in which the camera did not see the board.
NOT_SEEN = "not seen by this camera"


def summary(cd) -> dict:
    """Counts and RMS of one camera: views used/dropped, corners kept/rejected, RMS over the
    kept corners and over all corners of the used views (rejected ones included)."""
    used = cd.used
    # a rig camera that did not see a frame has no view of it: neither used nor dropped
    unseen = sum(1 for why in cd.drop_reasons.values() if why == NOT_SEEN)
    out = {
        "views": int(used.size) - unseen,
        "views_used": int(used.sum()),
        "views_dropped": int((~used).sum()) - unseen,
        "frames_not_seen": unseen,
        "corners": int(cd.r.shape[0]) if cd.has_residuals else None,
        "corners_kept": int(cd.kept.sum()) if cd.has_residuals else None,
        "corners_rejected": len(cd.rejected),
        "rms_kept": cd.rms,
        "rms_all": None,
    }
    if cd.has_residuals:
        inside = used[cd.view]
        out["rms_all"] = rms(cd.r[inside])
        if out["rms_kept"] is None:
            out["rms_kept"] = rms(cd.r[cd.kept])
    return out


def _cell_index(uv: np.ndarray, image_size, cells):
    """Cell ``(row, col)`` of each pixel over ``[-0.5, w - 0.5] x [-0.5, h - 0.5]``; ``ok``
    False outside the image or for NaN pixels."""
    w, h = image_size
    nx, ny = cells
    cx = np.floor((uv[:, 0] + 0.5) * nx / w)
    cy = np.floor((uv[:, 1] + 0.5) * ny / h)
    ok = np.isfinite(cx) & np.isfinite(cy) & (cx >= 0) & (cx < nx) & (cy >= 0) & (cy < ny)
    return np.where(ok, cy, 0).astype(int), np.where(ok, cx, 0).astype(int), ok


class Regional(NamedTuple):
    """Residuals binned over the image (arrays ``(ny, nx)``, row 0 at the top).

    ``mean`` ``(ny, nx, 2)`` is the mean residual vector, ``spread`` the RMS of the residuals
    about that mean per coordinate (a noise estimate per cell), ``count`` the corners;
    ``bias_z`` is ``|mean| / (spread / sqrt(count))``: how many standard errors the mean is
    from zero (cells with fewer than 3 corners: NaN). ``x_edges`` ``(nx + 1,)``, ``y_edges``
    ``(ny + 1,)`` in pixels.
    """

    count: np.ndarray
    mean: np.ndarray
    spread: np.ndarray
    bias_z: np.ndarray
    x_edges: np.ndarray
    y_edges: np.ndarray


def regional(uv: np.ndarray, r: np.ndarray, image_size, cells=REGION_CELLS) -> Regional:
    """Mean residual vector and spread in each of ``cells`` (across, down) over the image.

    Parameters
    ----------
    uv : (M, 2) observed pixels
    r : (M, 2) residuals, pixels
    image_size : (width, height)
    cells : (nx, ny)

    Returns
    -------
    Regional
    """
    uv = np.asarray(uv, float).reshape(-1, 2)
    r = np.asarray(r, float).reshape(-1, 2)
    nx, ny = cells
    row, col, ok = _cell_index(uv, image_size, cells)
    ok &= np.all(np.isfinite(r), axis=1)
    k = (row * nx + col)[ok]
    rr = r[ok]
    n = np.bincount(k, minlength=nx * ny).astype(float)
    s1 = np.stack([np.bincount(k, rr[:, j], nx * ny) for j in range(2)], axis=1)
    s2 = np.bincount(k, np.sum(rr * rr, axis=1), nx * ny)
    with np.errstate(invalid="ignore", divide="ignore"):
        mean = s1 / n[:, None]
        var = (s2 - n * np.sum(mean * mean, axis=1)) / np.maximum(2.0 * (n - 1.0), 1.0)
        spread = np.sqrt(np.maximum(var, 0.0))
        z = np.linalg.norm(mean, axis=1) / (spread / np.sqrt(n))
    mean[n == 0] = np.nan
    spread[n < 2] = np.nan
    z[n < 3] = np.nan
    w, h = image_size
    return Regional(
        n.reshape(ny, nx).astype(int), mean.reshape(ny, nx, 2), spread.reshape(ny, nx),
        z.reshape(ny, nx), np.linspace(-0.5, w - 0.5, nx + 1), np.linspace(-0.5, h - 0.5, ny + 1))


class Coverage(NamedTuple):
    """Corners per cell ``count`` ``(ny, nx)``, ``covered`` fraction of cells with any corner,
    the cell edges, and ``empty`` ``(ny, nx)`` bool: cells no corner reached."""

    count: np.ndarray
    covered: float
    empty: np.ndarray
    x_edges: np.ndarray
    y_edges: np.ndarray


def coverage(uv: np.ndarray, image_size, cells=REGION_CELLS) -> Coverage:
    """Where the observed corners lie: a count per cell over the image.

    Parameters
    ----------
    uv : (M, 2) pixels (NaN rows ignored)
    image_size : (width, height)
    cells : (nx, ny)
    """
    uv = np.asarray(uv, float).reshape(-1, 2)
    nx, ny = cells
    row, col, ok = _cell_index(uv, image_size, cells)
    n = np.bincount((row * nx + col)[ok], minlength=nx * ny).reshape(ny, nx)
    w, h = image_size
    return Coverage(n, float(np.mean(n > 0)), n == 0, np.linspace(-0.5, w - 0.5, nx + 1),
                    np.linspace(-0.5, h - 0.5, ny + 1))


class Radial(NamedTuple):
    """Residuals against the distance from the principal point.

    Per corner: ``radius`` ``(M,)`` pixels, ``radial`` (component along the outward direction;
    positive: projected farther out than observed) and ``norm``. Binned: ``centres``, ``rms``,
    ``mean_radial`` and ``count`` per bin of ``edges``.
    """

    radius: np.ndarray
    radial: np.ndarray
    norm: np.ndarray
    edges: np.ndarray
    centres: np.ndarray
    rms: np.ndarray
    mean_radial: np.ndarray
    count: np.ndarray


def radial(uv: np.ndarray, r: np.ndarray, centre, n_bins: int = 16) -> Radial:
    """Residual norm and radial component against the radius from ``centre`` (the principal
    point). A systematic radial component that changes with the radius means the radial
    distortion model does not fit (Kalibr plots the same against the polar angle)."""
    uv = np.asarray(uv, float).reshape(-1, 2)
    r = np.asarray(r, float).reshape(-1, 2)
    ok = np.all(np.isfinite(uv), axis=1) & np.all(np.isfinite(r), axis=1)
    d = uv[ok] - np.asarray(centre, float)
    rad = np.linalg.norm(d, axis=1)
    with np.errstate(invalid="ignore", divide="ignore"):
        unit = np.where(rad[:, None] > 0, d / rad[:, None], 0.0)
    comp = np.sum(r[ok] * unit, axis=1)
    norm = np.linalg.norm(r[ok], axis=1)
    top = float(rad.max()) if rad.size else 1.0
    edges = np.linspace(0.0, top * (1 + 1e-9) if top > 0 else 1.0, n_bins + 1)
    b = np.clip(np.searchsorted(edges, rad, side="right") - 1, 0, n_bins - 1)
    cnt = np.bincount(b, minlength=n_bins).astype(float)
    with np.errstate(invalid="ignore", divide="ignore"):
        brms = np.sqrt(np.bincount(b, norm**2, n_bins) / cnt)
        bmean = np.bincount(b, comp, n_bins) / cnt
    return Radial(rad, comp, norm, edges, 0.5 * (edges[1:] + edges[:-1]), brms, bmean,
                  cnt.astype(int))


def gaussian_pdf(x: np.ndarray, sigma: float) -> np.ndarray:
    """Density of ``N(0, sigma^2)`` at ``x``."""
    x = np.asarray(x, float)
    return np.exp(-0.5 * (x / sigma) ** 2) / (sigma * np.sqrt(2.0 * np.pi))


def _grid(image_size, n=(60, 40)):
    w, h = image_size
    gx = np.linspace(-0.5, w - 0.5, n[0])
    gy = np.linspace(-0.5, h - 0.5, n[1])
    X, Y = np.meshgrid(gx, gy)
    return gx, gy, np.stack([X, Y], axis=-1)


class DistortionField(NamedTuple):
    """How far the lens moves each pixel against a pinhole camera with the same ``K``.

    ``x`` ``(nx,)``, ``y`` ``(ny,)`` pixel grid; ``shift`` ``(ny, nx, 2)`` distorted minus
    pinhole pixel (NaN where the ray is at or beyond 90 degrees, where a pinhole has no image);
    ``magnitude`` ``(ny, nx)``; ``invertible`` ``(ny, nx)`` bool: where camcal can invert the
    model (``Camera.unproject`` flags); ``max_angle`` degrees off-axis at the image corners.
    """

    x: np.ndarray
    y: np.ndarray
    shift: np.ndarray
    magnitude: np.ndarray
    invertible: np.ndarray
    max_angle: float


def distortion_field(camera: Camera, n=(60, 40)) -> DistortionField:
    """Pixels moved by the distortion over the image: each pixel's ray, projected by the pinhole
    ``K`` of the same camera, against the pixel itself.

    Parameters
    ----------
    camera : Camera
        With an ``image_size``.
    n : (nx, ny) grid points
    """
    gx, gy, uv = _grid(camera.image_size, n)
    rays, ok = camera.unproject(uv, return_ok=True)
    fx, fy, cx, cy, skew = (float(v) for v in camera.params[:5])
    with np.errstate(invalid="ignore", divide="ignore"):
        z = rays[..., 2]
        front = ok & (z > 1e-6)
        x = rays[..., 0] / z
        y = rays[..., 1] / z
        pin = np.stack([fx * x + skew * y + cx, fy * y + cy], axis=-1)
        shift = np.where(front[..., None], uv - pin, np.nan)
        ang = np.degrees(np.arccos(np.clip(z, -1.0, 1.0)))
    mag = np.linalg.norm(shift, axis=-1)
    corners = ang[[0, 0, -1, -1], [0, -1, 0, -1]]
    return DistortionField(gx, gy, shift, mag, ok, float(np.nanmax(corners)) if
                           np.any(np.isfinite(corners)) else float("nan"))


def correction_field(camera: Camera, n=(60, 40)) -> DistortionField | None:
    """Pixels a generic model's correction moves each pixel by against its own core
    (:meth:`camcal.models.base.Model.correction`: a splined model's B-spline field), as a
    :class:`DistortionField`; None for a model without one."""
    gx, gy, uv = _grid(camera.image_size, n)
    rays, ok = camera.unproject(uv, return_ok=True)
    shift = camera.lens.correction(camera.params, np.where(ok[..., None], rays, [0, 0, 1.0]))
    if shift is None:
        return None
    shift = np.where(ok[..., None], shift, np.nan)
    return DistortionField(gx, gy, shift, np.linalg.norm(shift, axis=-1), ok, float("nan"))


class UncertaintyField(NamedTuple):
    """Projection uncertainty over a pixel grid: ``sigma`` ``(ny, nx)`` pixels at ``distance``
    (None: at infinity)."""

    x: np.ndarray
    y: np.ndarray
    sigma: np.ndarray
    distance: float | None


def _as_sigma(out, shape) -> np.ndarray:
    """The 1-sigma map from what ``projection_uncertainty`` returns: an array of the grid's
    shape, a ``(worst, rms)`` pair, an object with ``.worst`` (or ``.sigma``), or the grid's
    shape plus a trailing 2 (the largest of the two is taken)."""
    for name in ("worst", "sigma"):
        if hasattr(out, name):
            out = getattr(out, name)
            break
    if isinstance(out, tuple | list) and len(out) and np.shape(out[0]) == shape:
        out = out[0]
    a = np.asarray(out, float)
    if a.shape == shape:
        return a
    if a.shape == shape + (2,):
        return a.max(axis=-1)
    raise ValueError(f"projection_uncertainty returned shape {a.shape} for a grid of {shape}")


def uncertainty_field(func, image_size, distance: float | None, n=(60, 40)) -> UncertaintyField:
    """``func(pixels, distance=...)`` (a result's ``projection_uncertainty``) on a grid."""
    gx, gy, uv = _grid(image_size, n)
    sig = _as_sigma(func(uv, distance=distance), uv.shape[:-1])
    return UncertaintyField(gx, gy, sig, distance)


def working_distance(cd) -> float | None:
    """Median distance from the camera to the board centre over the used views (the target's
    unit); None without poses."""
    d = []
    for i, p in enumerate(cd.poses):
        if p is None:
            continue
        c = np.zeros(3)
        if cd.object_points is not None and len(cd.object_points[i]):
            X = np.asarray(cd.object_points[i], float)
            c = 0.5 * (X.min(axis=0) + X.max(axis=0))
        d.append(float(np.linalg.norm(p.R @ c + p.t)))
    return float(np.median(d)) if d else None


def board_outlines(cd) -> list:
    """Per used view, the board's bounding rectangle in the camera frame ``(4, 3)`` (None
    for dropped views); from the board points when known, else a unit square at the origin
    scaled to a tenth of the distance."""
    out = []
    for i, p in enumerate(cd.poses):
        if p is None:
            out.append(None)
            continue
        if cd.object_points is not None and len(cd.object_points[i]):
            X = np.asarray(cd.object_points[i], float)
            lo, hi = X.min(axis=0), X.max(axis=0)
        else:
            s = 0.1 * float(np.linalg.norm(p.t))
            lo, hi = np.array([0.0, 0.0, 0.0]), np.array([s, s, 0.0])
        rect = np.array([[lo[0], lo[1], 0], [hi[0], lo[1], 0], [hi[0], hi[1], 0],
                         [lo[0], hi[1], 0]], float)
        out.append(rect @ p.R.T + p.t)
    return out


def worst_corners(cd, n: int = 10) -> np.ndarray:
    """Indices (into the flat corner arrays) of the ``n`` largest finite residuals."""
    norm = np.linalg.norm(cd.r, axis=1)
    norm = np.where(np.isfinite(norm), norm, -1.0)
    k = min(n, int(np.count_nonzero(norm >= 0)))
    if k == 0:
        return np.zeros(0, int)
    idx = np.argpartition(-norm, k - 1)[:k]
    return idx[np.argsort(-norm[idx])]
