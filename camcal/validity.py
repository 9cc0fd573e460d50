"""Where a fitted lens model is valid: the part of the image on which its distortion is
monotonic and invertible.

A polynomial distortion fitted to board corners is only constrained where corners were seen.
Beyond, it extrapolates, and a strong fit (OpenCV's ``k1 < 0 < k2``, a fisheye with a negative
``k1``) can *fold*: the image radius stops growing with the off-axis angle, so pixels beyond
the fold have no ray, or two. camcal flags such pixels in ``Camera.unproject`` (see
``docs/conventions.md``, the domain rule); this module turns the flags and the model's
Jacobian into a region a user can see and a warning a user can read.

A pixel ``q`` is **valid** when all of these hold (each is tested from the lens-model
interface alone, the same way for every registered model):

1. ``unproject`` finds a ray ``v`` (its ``ok`` flag);
2. the round trip ``|project(v) - q|`` is at most ``tol`` (1e-6 px);
3. the Jacobian of the map from the unit sphere of rays to the normalised image plane
   ``m = K^-1 (q - c)``, taken in the oriented basis ``(e_theta, e_phi)`` of the sphere's
   tangent plane at ``v``, has a positive determinant: the map preserves orientation, so it
   is locally invertible and does not fold (for a perspective model this is the sign of
   ``det d m / d (x, y)`` of the distortion, since the sphere-to-plane map and ``K`` both
   preserve orientation);
4. the radial derivative ``d |m| / d theta`` along the meridian through ``v`` is positive: the
   image radius grows with the angle off the optical axis (for a radial polynomial
   ``r (1 + k1 r^2 + k2 r^4)`` this is the sign of its derivative ``1 + 3 k1 r^2 + 5 k2 r^4``).

The region is the set of valid pixels that can be reached from the principal point along a
straight line of valid pixels (star-shaped about the principal point), so a stretch of the
image beyond a fold is not counted even where a model happens to pass the tests there. Its
boundary is found along ``n_azimuths`` rays from the principal point: a march in steps of at
most 2 px, then bisection between the last valid and the first invalid sample, and at a fold
the fold's exact pixel radius from the forward map (see :func:`_edge`); an invalid band
narrower than the step could be missed. The smallest boundary radius is refined by re-sampling
azimuths around the smallest one. The outline is the boundary clipped to the image rectangle;
the covered fraction is its area over the image's.
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np

from camcal._checks import as_points
from camcal._dataclass import dataclass
from camcal.camera import Camera
from camcal.errors import InputError
from camcal.grid import DEFAULT_GRID, check_image_size, image_grid

__all__ = ["ValidRegion", "valid_region", "validity_warning", "valid_pixels"]

_MARCH_STEP = 2.0  # px
_MARCH_CHUNK = 16
_BISECT_TOL = 1e-9  # px
_COARSE_TOL = 1e-3  # px
_POLISH_CHECK = 1e-5  # px
_FOLD_DOUBLINGS = 20  # angle steps 1e-7 .. 0.1 rad
_AZIMUTH_ITER = 6
_REFINE_ROUNDS = 2
_REFINE_SAMPLES = 65

# Failure reasons, in the order they are tested.
REASONS: tuple[str, ...] = ("no_ray", "round_trip", "jacobian", "radial", "beyond_fold")


# --- the pointwise test ----------------------------------------------------------------------
def _criteria(cam: Camera, uv: np.ndarray, tol: float) -> tuple[np.ndarray, np.ndarray]:
    """The four tests of the module docstring at pixels ``uv (n, 2)``.

    Returns ``ok (n,)`` and ``reason (n,)``: the index in :data:`REASONS` of the first test
    that fails (-1 where all pass).
    """
    n = uv.shape[0]
    reason = np.full(n, -1, dtype=np.int64)
    rays, ok = cam.unproject(uv, return_ok=True)
    reason[~ok] = 0
    v = np.where(ok[:, None], rays, np.array([0.0, 0.0, 1.0]))
    fw = _forward(cam, v)
    fx, fy, cx, cy, skew = cam.params[:5]
    with np.errstate(invalid="ignore"):
        err = np.hypot(fx * fw.mx + skew * fw.my + cx - uv[:, 0], fy * fw.my + cy - uv[:, 1])
    bad = ok & ~(err <= tol)
    reason[bad] = 1
    ok &= ~bad
    det, radial = _local_tests(v, fw)
    bad = ok & ~(det > 0)
    reason[bad] = 2
    ok &= ~bad
    bad = ok & ~(radial > 0)
    reason[bad] = 3
    ok &= ~bad
    return ok, reason


class _Forward(NamedTuple):
    """The lens model's projection of unit rays: normalised ``mx, my (n,)``, ``valid (n,)``
    and ``a``, the six rows of ``d m / d p`` (``a00 a01 a02 a10 a11 a12``)."""

    mx: np.ndarray
    my: np.ndarray
    valid: np.ndarray
    a: tuple


def _forward(cam: Camera, v: np.ndarray) -> _Forward:
    # The tests need m and d m / d p only: the lens model's kernel gives both, without the
    # pixel and parameter Jacobians of Camera.project_jacobians (a third of this module's
    # time on a 12 x 9 grid) that would be scaled by K only to be scaled back, and ("xy")
    # without the coefficient Jacobian where the model can skip it.
    out = cam.lens._project_xyz(v[:, 0], v[:, 1], v[:, 2], cam.dist, "xy")
    return _Forward(out[0], out[1], out[2], out[4])


def _local_tests(v: np.ndarray, fw: _Forward) -> tuple[np.ndarray, np.ndarray]:
    """Tests 3 and 4 at unit rays ``v (n, 3)`` from their projection ``fw``: ``det`` of
    ``d m / d (theta, phi)`` and the radial derivative ``d |m| / d theta``."""
    # Oriented tangent basis of the sphere at v: e_theta (away from the optical axis) and
    # e_phi, with e_theta x e_phi = v. For a unit ray cos theta = z and sin theta = rho; at
    # the axis (rho = 0) phi = 0 still gives an orthonormal basis.
    vx, vy, ct = v[:, 0], v[:, 1], v[:, 2]
    st = np.hypot(vx, vy)
    axis = st == 0
    with np.errstate(invalid="ignore", divide="ignore"):
        cp = np.where(axis, 1.0, vx / st)
        sp = np.where(axis, 0.0, vy / st)
    a00, a01, a02, a10, a11, a12 = fw.a
    # d m / d theta = (d m / d p) e_theta, e_theta = (ct cp, ct sp, -st); d m / d phi with
    # e_phi = (-sp, cp, 0)
    dt0 = ct * (a00 * cp + a01 * sp) - a02 * st
    dt1 = ct * (a10 * cp + a11 * sp) - a12 * st
    dp0 = a01 * cp - a00 * sp
    dp1 = a11 * cp - a10 * sp
    det = dt0 * dp1 - dt1 * dp0
    mx, my = fw.mx, fw.my
    r = np.hypot(mx, my)
    # d|m|/dtheta = m_hat . dm/dtheta; on the axis the direction of the meridian (|m| has no
    # derivative at m = 0, and a few ulps of m there, as a tilted sensor leaves at its
    # principal point, point nowhere in particular)
    with np.errstate(invalid="ignore", divide="ignore"):
        on_axis = r < 1e-12
        radial = np.where(on_axis, cp * dt0 + sp * dt1, (mx * dt0 + my * dt1) / r)
    bad = ~fw.valid
    det[bad] = np.nan
    radial[bad] = np.nan
    return det, radial


def _forward_ok(cam: Camera, v: np.ndarray) -> np.ndarray:
    """Tests 3 and 4 (and a projection in the model's domain) at unit rays ``v (n, 3)``."""
    fw = _forward(cam, v)
    det, radial = _local_tests(v, fw)
    return fw.valid & (det > 0) & (radial > 0)


def valid_pixels(camera: Camera, pixels, tol: float = 1e-6) -> np.ndarray:
    """The pointwise tests of the module docstring (not the star-shaped region) at pixels.

    Parameters
    ----------
    camera : Camera
    pixels : (..., 2) array
    tol : float
        Round-trip tolerance, pixels.

    Returns
    -------
    (...,) bool array
    """
    uv = as_points(pixels, 2, "pixels")
    ok, _ = _criteria(camera, uv.reshape(-1, 2), tol)
    return ok.reshape(uv.shape[:-1])


# --- the boundary along rays from the principal point ---------------------------------------
def _along(pp: np.ndarray, phi: np.ndarray, rho: np.ndarray) -> np.ndarray:
    """Pixels ``pp + rho (cos phi, sin phi)``; ``phi`` and ``rho`` broadcast."""
    return np.stack(np.broadcast_arrays(pp[0] + rho * np.cos(phi), pp[1] + rho * np.sin(phi)), -1)


def _bisect(ok_at, lo, hi, tol):
    """Shrink brackets ``[lo, hi]`` (``ok_at`` True at ``lo``, False at ``hi``) to ``tol``."""
    lo, hi = lo.copy(), hi.copy()
    n_iter = int(np.ceil(np.log2(max(np.max(hi - lo, initial=0.0), 1e-300) / tol)))
    for _ in range(max(n_iter, 0)):
        mid = 0.5 * (lo + hi)
        ok = ok_at(mid)
        lo = np.where(ok, mid, lo)
        hi = np.where(ok, hi, mid)
    return lo, hi


def _edge(cam, pp, phi, lo, hi, tol, precision=_BISECT_TOL):
    """The first invalid radius along azimuths ``phi`` in brackets ``[lo, hi]`` (valid at
    ``lo``, invalid at ``hi``), to ``_BISECT_TOL``.

    Bisection on the pointwise tests narrows the bracket to ``_COARSE_TOL``. Right at a fold
    the inverse is ill-conditioned (a double root): ``unproject`` is slow there and may give
    up a fraction of a micro-pixel early. So a fold is then located on the forward map alone:
    from the last valid ray, along its meridian, to the angle where tests 3 and 4 (or the
    model's domain) end, and that angle's pixel radius, kept when it lies in the bracket and
    the pointwise tests hold ``_POLISH_CHECK`` inside it. Other edges (round-trip failures, an
    inverse restricted short of the forward fold) are bisected on to ``_BISECT_TOL``.
    """

    def ok_at(ph):
        return lambda r: _criteria(cam, _along(pp, ph, r), tol)[0]

    lo, hi = _bisect(ok_at(phi), lo, hi, max(_COARSE_TOL, precision))
    if precision >= _COARSE_TOL:  # a coarse outline is all that was asked for
        return lo
    out = lo.copy()
    r_fold = _forward_fold(cam, pp, phi, lo)
    polished = np.isfinite(r_fold) & (r_fold >= lo) & (r_fold <= hi + _BISECT_TOL)
    # The pointwise tests must still hold just inside the forward fold; where they stop
    # earlier (a model whose inverse is restricted more tightly than its forward fold), the
    # pointwise edge is the one that counts.
    # Just beyond it they must fail: where the forward map's edge is ill-conditioned in pixels
    # (an inverse whose angle peaks there, dtheta/dr = 0, puts the pixel radius at the square
    # root of the angle's rounding), the pixel-space bisection is the precise one.
    j = np.flatnonzero(polished)
    if j.size:
        near = np.maximum(r_fold[j] - _POLISH_CHECK, lo[j])
        polished[j] = ok_at(phi[j])(near) & ~ok_at(phi[j])(r_fold[j] + 10.0 * _BISECT_TOL)
    out[polished] = r_fold[polished]
    rest = np.flatnonzero(~polished)
    if rest.size:
        out[rest] = _bisect(ok_at(phi[rest]), lo[rest], hi[rest], precision)[0]
    return out


def _meridian_rays(theta: np.ndarray, az: np.ndarray) -> np.ndarray:
    """Unit rays at angle ``theta`` off the optical axis on the meridians ``az``."""
    st = np.sin(theta)
    return np.stack([st * np.cos(az), st * np.sin(az), np.cos(theta)], axis=1)


def _fold_angle(cam, theta0: np.ndarray, az: np.ndarray) -> np.ndarray:
    """Angle beyond ``theta0`` on each meridian ``az`` where tests 3 and 4 (or the model's
    domain) end; NaN where the tests fail at ``theta0`` or hold for 0.1 rad beyond it."""
    out = np.full(az.size, np.nan)
    start_ok = _forward_ok(cam, _meridian_rays(theta0, az))
    # Bracket by doubling an angle step, then bisect.
    step = np.full(az.size, 1e-7)
    found = np.zeros(az.size, dtype=bool)
    for _ in range(_FOLD_DOUBLINGS):
        found |= ~_forward_ok(cam, _meridian_rays(np.minimum(theta0 + step, np.pi), az))
        if found.all():
            break
        step = np.where(found, step, 2.0 * step)
    k = np.flatnonzero(found & start_ok)
    if k.size:
        a = az[k]
        out[k], _ = _bisect(
            lambda t: _forward_ok(cam, _meridian_rays(t, a)),
            theta0[k],
            np.minimum(theta0[k] + step[k], np.pi),
            1e-14,
        )
    return out


def _forward_fold(cam, pp, phi, rho):
    """Pixel radius of the fold beyond the valid pixels ``pp + rho (cos phi, sin phi)``, found
    on the forward map (NaN where none is found close by).

    The fold is searched along the meridian of the last valid pixel's ray; the meridian's
    image need not run exactly along the pixel's azimuth (tangential terms, skew), so the
    meridian is then turned, by a secant iteration, until its fold pixel lies on the azimuth.
    """
    out = np.full(phi.size, np.nan)
    v, ok = cam.unproject(_along(pp, phi, rho), return_ok=True)
    j = np.flatnonzero(ok)
    if j.size == 0:
        return out
    v, target = v[j], phi[j]
    # Start a little inside the last valid ray so a turned meridian starts inside too.
    theta0 = np.maximum(np.arctan2(np.hypot(v[:, 0], v[:, 1]), v[:, 2]) - 1e-3, 0.0)
    az = np.arctan2(v[:, 1], v[:, 0])

    def fold_pixel(a):
        rays = _meridian_rays(_fold_angle(cam, theta0, a), a)
        fin = np.all(np.isfinite(rays), axis=-1)
        q = np.full(rays.shape[:-1] + (2,), np.nan)
        if np.any(fin):  # a meridian without a fold angle has no fold pixel
            q[fin] = cam.project(rays[fin])
        d = q - pp
        err = np.angle(np.exp(1j * (np.arctan2(d[:, 1], d[:, 0]) - target)))
        return np.hypot(d[:, 0], d[:, 1]), err

    r, err = fold_pixel(az)
    az_prev = err_prev = None
    for _ in range(_AZIMUTH_ITER):
        todo = np.isfinite(err) & (np.abs(err) > 1e-13)
        if not todo.any():
            break
        if az_prev is None:
            az_new = az - err  # the meridian's image turns about as much as the meridian
        else:
            with np.errstate(divide="ignore", invalid="ignore"):
                slope = (err - err_prev) / (az - az_prev)
            slope = np.where(np.isfinite(slope) & (np.abs(slope) > 0.1), slope, 1.0)
            az_new = az - err / slope
        az_new = np.where(todo, az_new, az)
        r_new, err_new = fold_pixel(az_new)
        az_prev, err_prev = az, err
        az, r, err = az_new, r_new, err_new
    good = np.isfinite(r) & (np.abs(err) <= 1e-11)
    out[j[good]] = r[good]
    return out


def _boundary(cam, pp, phi, r_max, tol, precision=_BISECT_TOL):
    """First-failure radius along each azimuth (``inf``: none up to ``r_max``).

    The march goes outwards in chunks and drops an azimuth at its first failure, so the
    (slow, non-converging) inversions beyond a fold are paid for once per azimuth, not for
    the whole outer image.
    """
    n_steps = int(np.ceil(r_max / _MARCH_STEP)) + 1
    rho = np.linspace(0.0, r_max, n_steps)
    out = np.full(phi.size, np.inf)
    first_bad = np.full(phi.size, -1)
    active = np.arange(phi.size)
    for s0 in range(0, n_steps, _MARCH_CHUNK):
        if active.size == 0:
            break
        r = rho[s0 : s0 + _MARCH_CHUNK]
        q = _along(pp, phi[active, None], r[None, :]).reshape(-1, 2)
        ok = _criteria(cam, q, tol)[0].reshape(active.size, r.size)
        failed = ~ok.all(axis=1)
        first_bad[active[failed]] = s0 + np.argmin(ok[failed], axis=1)
        active = active[~failed]
    out[first_bad == 0] = 0.0
    j = np.flatnonzero(first_bad > 0)
    if j.size:
        k = first_bad[j]
        out[j] = _edge(cam, pp, phi[j], rho[k - 1], rho[k], tol, precision)
    return out


def _refine_min(cam, pp, phi, boundary, tol, precision=_BISECT_TOL):
    """The smallest boundary radius, re-sampling azimuths around the smallest sample."""
    j = int(np.argmin(boundary))
    best, best_phi = float(boundary[j]), float(phi[j])
    if not np.isfinite(best) or best == 0.0:
        return best
    y_m, y_p = boundary[j - 1], boundary[(j + 1) % boundary.size]
    curv = y_m + y_p - 2.0 * best
    if np.isfinite(curv) and (curv <= 0 or (y_p - y_m) ** 2 / (8.0 * curv) < _BISECT_TOL):
        # Flat about the smallest sample (a rotationally symmetric lens): nothing to gain.
        return best
    half = 2.0 * np.pi / phi.size  # one sample spacing either side
    for _ in range(_REFINE_ROUNDS):
        cand = best_phi + np.linspace(-half, half, _REFINE_SAMPLES)
        lo = np.full(cand.size, max(best - 2.0 * _MARCH_STEP, 0.0))
        hi = np.full(cand.size, best + 2.0 * _MARCH_STEP)
        ok_lo, _ = _criteria(cam, _along(pp, cand, lo), tol)
        ok_hi, _ = _criteria(cam, _along(pp, cand, hi), tol)
        use = ok_lo & ~ok_hi
        if not use.any():
            break
        r = _edge(cam, pp, cand[use], lo[use], hi[use], tol, precision)
        k = int(np.argmin(r))
        if r[k] < best:
            best, best_phi = float(r[k]), float(cand[use][k])
        half *= 2.0 / (_REFINE_SAMPLES - 1)
    return best


def _border_distance(pp: np.ndarray, phi: np.ndarray, image_size) -> np.ndarray:
    """Distance from ``pp`` along each azimuth to the image's outer edge (0 if outside)."""
    w, h = image_size
    d = np.stack([np.cos(phi), np.sin(phi)], axis=1)
    lo = np.array([-0.5, -0.5]) - pp
    hi = np.array([w - 0.5, h - 0.5]) - pp
    with np.errstate(divide="ignore", invalid="ignore"):
        t1, t2 = lo / d, hi / d
    t_exit = np.nanmin(np.where(d != 0, np.maximum(t1, t2), np.inf), axis=1)
    return np.maximum(t_exit, 0.0)


def _clip_to_image(poly: np.ndarray, image_size) -> np.ndarray:
    """Clip a closed polygon ``(n, 2)`` to the image ``[-0.5, w - 0.5] x [-0.5, h - 0.5]``.

    Sutherland & Hodgman (1974), "Reentrant polygon clipping", one pass per edge of the
    (convex) image rectangle; each pass is vectorised over the polygon's vertices.
    """
    w, h = image_size
    for axis, bound, keep_below in ((0, -0.5, False), (0, w - 0.5, True),
                                    (1, -0.5, False), (1, h - 0.5, True)):
        if poly.shape[0] == 0:
            break
        nxt = np.roll(poly, -1, axis=0)
        a, b = poly[:, axis] - bound, nxt[:, axis] - bound
        if keep_below:
            a, b = -a, -b
        inside, inside_next = a >= 0, b >= 0
        with np.errstate(divide="ignore", invalid="ignore"):
            f = a / (a - b)  # NaN rows (no crossing) are never used
            cross = poly + f[:, None] * (nxt - poly)
        cross[:, axis] = bound  # exactly on the edge
        # Per vertex, in order: the vertex if inside, then the crossing to the next if any.
        pts = np.stack([poly, cross], axis=1).reshape(-1, 2)
        use = np.stack([inside, inside != inside_next], axis=1).reshape(-1)
        poly = pts[use]
    return poly


def _area(poly: np.ndarray) -> float:
    """Area of a simple polygon ``(n, 2)`` (the shoelace formula)."""
    if poly.shape[0] < 3:
        return 0.0
    x, y = poly[:, 0], poly[:, 1]
    return 0.5 * abs(float(np.dot(x, np.roll(y, -1)) - np.dot(y, np.roll(x, -1))))


def _interp_periodic(phi: np.ndarray, values: np.ndarray, at: np.ndarray) -> np.ndarray:
    """Linear interpolation of a function of the azimuth sampled evenly on ``[-pi, pi)``."""
    big = np.where(np.isfinite(values), values, 1e300)
    return np.interp(at, phi, big, period=2.0 * np.pi)


# --- the result ------------------------------------------------------------------------------
@dataclass(frozen=True, eq=False)
class ValidRegion:
    """The part of an image where a camera's lens model is monotonic and invertible.

    Attributes
    ----------
    camera : Camera
    image_size : (width, height)
    pixels : (ny, nx, 2) array
        The grid the mask is evaluated on (:func:`camcal.grid.image_grid`).
    mask : (ny, nx) bool array
        Valid grid pixels (pointwise tests and inside the boundary).
    reasons : dict
        For each failure reason (``"no_ray"``, ``"round_trip"``, ``"jacobian"``, ``"radial"``,
        ``"beyond_fold"``) the number of grid pixels that fail first by it.
    fraction : float
        Fraction of the image's area inside ``polygon`` (the grid's ``mask.mean()`` is the
        same figure at the grid's resolution).
    radius : float
        The largest radius (pixels) about the principal point inside which every pixel is
        valid; ``inf`` when no invalid pixel was found up to ``search_radius``.
    search_radius : float
        How far from the principal point the boundary was searched: the distance to the
        farthest image corner.
    covers_image : bool
        Every pixel of the image is in the region.
    azimuths : (n,) array
        Directions from the principal point, radians (``atan2(dv, du)``, image axes).
    boundary : (n,) array
        First invalid radius along each azimuth, pixels (``inf``: none up to the search
        radius).
    polygon : (m, 2) array
        The region's outline in pixels: the boundary (one vertex per azimuth) clipped to the
        image rectangle, counter-clockwise in image axes (x right, y down);
        ``plt.fill(*polygon.T)`` draws it.
    """

    camera: Camera
    image_size: tuple[int, int]
    pixels: np.ndarray
    mask: np.ndarray
    reasons: dict
    fraction: float
    radius: float
    search_radius: float
    covers_image: bool
    azimuths: np.ndarray
    boundary: np.ndarray
    polygon: np.ndarray
    tol: float = 1e-6

    @property
    def principal_point(self) -> np.ndarray:
        """(2,) ``(cx, cy)``, the centre of the boundary's rays."""
        return np.array(self.camera.params[2:4], dtype=np.float64)

    def contains(self, pixels) -> np.ndarray:
        """Which pixels ``(..., 2)`` lie in the region: ``(...,)`` bool.

        The pointwise tests at each pixel and, along its line from the principal point, a
        radius inside the boundary (interpolated between the sampled azimuths).
        """
        uv = as_points(pixels, 2, "pixels")
        flat = uv.reshape(-1, 2)
        ok, _ = _criteria(self.camera, flat, self.tol)
        d = flat - self.principal_point
        rho = np.hypot(d[:, 0], d[:, 1])
        at = np.arctan2(d[:, 1], d[:, 0])
        ok &= rho <= _interp_periodic(self.azimuths, self.boundary, at)
        return ok.reshape(uv.shape[:-1])

    def to_dict(self) -> dict:
        """Figures and outline for a file or JSON (the grid mask is left out)."""
        return {
            "fraction": float(self.fraction),
            "radius_px": None if not np.isfinite(self.radius) else float(self.radius),
            "covers_image": bool(self.covers_image),
            "image_size": list(self.image_size),
            "polygon": np.round(self.polygon, 3).tolist(),
        }


def valid_region(
    camera: Camera,
    image_size=None,
    grid=DEFAULT_GRID,
    n_azimuths: int = 360,
    tol: float = 1e-6,
    precision: float = _BISECT_TOL,
) -> ValidRegion:
    """Where ``camera``'s lens model is monotonic and invertible (see the module docstring).

    Parameters
    ----------
    camera : Camera
    image_size : (width, height), optional
        Default: ``camera.image_size``.
    grid : (nx, ny), default (60, 40)
        The mask's grid.
    n_azimuths : int, default 360
        Rays from the principal point along which the boundary is searched.
    tol : float, default 1e-6
        Round-trip tolerance ``|project(unproject(q)) - q|``, pixels.
    precision : float, default 1e-9
        How closely each azimuth's boundary radius is located, pixels. From 1e-3 up the
        boundary is bisected on the pointwise tests only (no fold polish): an outline for a
        warning or a picture, several times faster where the model folds inside the image.

    Returns
    -------
    ValidRegion

    Raises
    ------
    InputError
        Not a Camera, no image size, bad grid, ``n_azimuths < 8`` or ``tol <= 0``.
    """
    if not isinstance(camera, Camera):
        raise InputError(
            f"camera must be a camcal.Camera, got {type(camera).__name__}; "
            "load one with camcal.load_camera(path)"
        )
    size = image_size if image_size is not None else camera.image_size
    if size is None:
        raise InputError(
            "the camera has no image_size: give Camera(..., image_size=(w, h)) or image_size="
        )
    size = check_image_size(size)
    n_azimuths = int(n_azimuths)
    if n_azimuths < 8:
        raise InputError(f"n_azimuths must be at least 8, got {n_azimuths}")
    tol = float(tol)
    if not tol > 0:
        raise InputError(f"tol must be a positive number of pixels, got {tol}")
    precision = float(precision)
    if not precision > 0:
        raise InputError(f"precision must be a positive number of pixels, got {precision}")

    pp = np.array(camera.params[2:4], dtype=np.float64)
    w, h = size
    corners = np.array([[-0.5, -0.5], [w - 0.5, -0.5], [-0.5, h - 0.5], [w - 0.5, h - 0.5]])
    r_max = float(np.max(np.hypot(*(corners - pp).T)))
    phi = -np.pi + 2.0 * np.pi * np.arange(n_azimuths) / n_azimuths
    boundary = _boundary(camera, pp, phi, r_max, tol, precision)
    radius = _refine_min(camera, pp, phi, boundary, tol, precision)
    border = _border_distance(pp, phi, size)
    # The star-shaped outline (radius beyond the farthest corner where nothing failed, so that
    # its sides clear the corners) clipped to the image rectangle.
    reach = r_max / np.cos(np.pi / n_azimuths) + 1.0
    polygon = _clip_to_image(_along(pp, phi, np.minimum(boundary, reach)), size)

    uv = image_grid(size, grid)
    flat = uv.reshape(-1, 2)
    ok, reason = _criteria(camera, flat, tol)
    d = flat - pp
    limit = _interp_periodic(phi, boundary, np.arctan2(d[:, 1], d[:, 0]))
    inside = np.hypot(d[:, 0], d[:, 1]) <= limit
    reason[ok & ~inside] = 4
    ok &= inside
    mask = ok.reshape(uv.shape[:-1])
    counts = {name: int(np.count_nonzero(reason == i)) for i, name in enumerate(REASONS)}
    covers = bool(mask.all() and np.all(boundary >= border))
    return ValidRegion(
        camera=camera,
        image_size=size,
        pixels=uv,
        mask=mask,
        reasons=counts,
        fraction=_area(polygon) / (w * h),
        radius=radius,
        search_radius=r_max,
        covers_image=covers,
        azimuths=phi,
        boundary=boundary,
        polygon=polygon,
        tol=tol,
    )


def validity_warning(region) -> str | None:
    """A warning text when the valid region does not cover the image, else None.

    Parameters
    ----------
    region : ValidRegion or Camera
        A Camera is analysed with :func:`valid_region` first.

    Returns
    -------
    str or None
    """
    if isinstance(region, Camera):
        region = valid_region(region)
    if not isinstance(region, ValidRegion):
        raise InputError(
            f"validity_warning takes a ValidRegion or a Camera, got {type(region).__name__}"
        )
    if region.covers_image:
        return None
    w, h = region.image_size
    where = (
        f"within {region.radius:.1f} px of the principal point"
        if np.isfinite(region.radius)
        else "in part of it"
    )
    failing = ", ".join(
        f"{n} {label}"
        for label, n in (
            ("without a ray", region.reasons["no_ray"]),
            ("failing the round trip", region.reasons["round_trip"]),
            ("where the distortion folds over", region.reasons["jacobian"]),
            ("where the image radius shrinks with the angle", region.reasons["radial"]),
            ("beyond a fold", region.reasons["beyond_fold"]),
        )
        if n
    )
    detail = f" ({failing} of {region.mask.size} grid pixels)" if failing else ""
    return (
        f"the fitted {region.camera.model} distortion is monotonic and invertible over only "
        f"{100.0 * region.fraction:.1f} % of the {w}x{h} image, {where}{detail}; beyond it "
        "pixels have no ray or the wrong one. The fit extrapolates there: add views with the "
        "board near the image corners, or fix the highest-order distortion coefficients"
    )
