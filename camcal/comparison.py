"""Comparing two calibrations: the projection difference field after the implied transform.

Two calibrations of one lens (two sessions, two halves of the views, two lens models) never
share a camera frame exactly: each solve places its frame a little differently, and that alone
moves every projection by pixels. A fair comparison first fits the transform that best maps one
camera's frame onto the other's and reports what is left. With ``b_from_a`` that transform,
the difference at a pixel ``q`` of camera a is (Kogan, mrcal, "Model differencing";
``mrcal.projection_diff``)::

    v     = unproject_a(q)                     unit ray of camera a
    p_a   = d v            (d: the distance)   or just the direction v at infinity
    p_b   = R p_a + t                          the same point in camera b's frame
    diff  = project_b(p_b) - q                 pixels

At infinity only the rotation matters (``t`` is fixed at 0); at a finite distance the
translation is fitted too. A single finite distance leaves a near-ambiguity between a small
rotation and a sideways translation (both shift a distant sphere of points alike); the field
is still well defined, but the split between ``R`` and ``t`` is then poorly determined. Give
several distances (``distance=(1.0, 10.0)``) to pin it down, as mrcal does.

camcal's fit (:func:`implied_transform`): the rotation from the weighted closed form of the
Wahba / Kabsch problem on the two cameras' rays of the same pixels (Kabsch 1976; Umeyama 1991,
with its sign correction ``diag(1, 1, det U V^T)``), then Gauss-Newton on the pixel residuals
``project_b(R p_a + t) - q`` themselves, so the transform minimises exactly the figure that is
reported. Fit region: the central
``central`` fraction (default 80 %) of the image, where the two calibrations are valid, unless
``fit_region`` says otherwise. The fit and the statistics use the same region: the reported
RMS is that of the best transform over the part of the image a user relies on, and the far
periphery, where calibrations extrapolate and differ most, does not drive the rotation. mrcal
fits a smaller disc by default (radius ``min(w, h) / 6``) and rejects outliers; pass
``fit_region`` for that behaviour.
"""

from __future__ import annotations

from dataclasses import field

import numpy as np

from camcal._checks import as_points
from camcal._dataclass import dataclass
from camcal.camera import Camera
from camcal.errors import DegenerateError, InputError
from camcal.geometry import so3
from camcal.geometry.pose import Pose
from camcal.grid import DEFAULT_GRID, central_mask, image_grid

__all__ = ["Comparison", "compare", "implied_transform"]

# Gauss-Newton on a handful of parameters converges quadratically from the closed form; these
# bound the work on pathological inputs.
_MAX_ITER = 30
_MAX_HALVINGS = 12
_STEP_TOL = 1e-11  # px


# --- the result ------------------------------------------------------------------------------
@dataclass(frozen=True, eq=False)
class Comparison:
    """The projection difference of camera b relative to camera a, from :func:`compare`.

    Attributes
    ----------
    cam_a, cam_b : Camera
        The cameras compared (``cam_b`` rescaled to ``cam_a``'s image when ``rescale=True``).
    b_from_a : Pose
        The transform from camera a's frame to camera b's, fitted (or given):
        ``p_b = R p_a + t``; ``t`` in the distance's unit, zero at infinity.
    distance : float or None
        Distance along each ray of camera a at which the field is evaluated (None: infinity).
    fit_distances : tuple of (float or None)
        All distances the transform was fitted at (the first is ``distance``).
    transform : str
        ``"fit"``, ``"identity"`` or ``"given"``: how ``b_from_a`` was obtained.
    pixels : (..., 2) array
        Pixels of camera a where the field is evaluated; ``(ny, nx, 2)`` for the default grid.
    diff : (..., 2) array
        ``project_b(b_from_a (d unproject_a(q))) - q``, pixels; NaN where ``valid`` is False.
    valid : (...,) bool array
        Camera a has a ray at the pixel and camera b a projection of it.
    central : (...,) bool array
        Pixels in the central region the statistics are taken over.
    fit_mask : (...,) bool array
        Pixels the transform was fitted on (all False unless ``transform == "fit"``).
    sigma : (...,) array or None
        Per-pixel 1-sigma of the difference (pixels) passed to :func:`compare`; then
        ``normalized`` is ``magnitude / sigma`` and the fit was weighted by ``1 / sigma^2``.
    """

    cam_a: Camera
    cam_b: Camera
    b_from_a: Pose
    distance: float | None
    fit_distances: tuple
    transform: str
    pixels: np.ndarray
    diff: np.ndarray
    valid: np.ndarray
    central: np.ndarray
    fit_mask: np.ndarray
    sigma: np.ndarray | None = None
    _stats: dict = field(default_factory=dict, repr=False)

    # --- figures -----------------------------------------------------------------------------
    @property
    def magnitude(self) -> np.ndarray:
        """(...,) length of the difference vectors, pixels (NaN where not valid)."""
        return np.hypot(self.diff[..., 0], self.diff[..., 1])

    @property
    def normalized(self) -> np.ndarray | None:
        """(...,) ``magnitude / sigma`` when per-pixel sigma was given, else None."""
        if self.sigma is None:
            return None
        return self.magnitude / self.sigma

    def _rms_max(self, values: np.ndarray, mask: np.ndarray) -> tuple[float, float]:
        v = values[mask & np.isfinite(values)]
        if v.size == 0:
            return float("nan"), float("nan")
        return float(np.sqrt(np.mean(v * v))), float(v.max())

    @property
    def rms(self) -> float:
        """RMS of ``magnitude`` over the valid pixels of the central region, pixels."""
        return self._rms_max(self.magnitude, self.central)[0]

    @property
    def max(self) -> float:
        """Largest ``magnitude`` over the valid pixels of the central region, pixels."""
        return self._rms_max(self.magnitude, self.central)[1]

    @property
    def rms_all(self) -> float:
        """RMS of ``magnitude`` over every valid pixel, pixels."""
        return self._rms_max(self.magnitude, self.valid)[0]

    @property
    def max_all(self) -> float:
        """Largest ``magnitude`` over every valid pixel, pixels."""
        return self._rms_max(self.magnitude, self.valid)[1]

    @property
    def fit_rms(self) -> float:
        """RMS of ``magnitude`` over the pixels the transform was fitted on (NaN: no fit)."""
        return self._rms_max(self.magnitude, self.fit_mask)[0]

    @property
    def rms_normalized(self) -> float | None:
        """RMS of ``normalized`` over the central region (None without sigma)."""
        n = self.normalized
        return None if n is None else self._rms_max(n, self.central)[0]

    @property
    def max_normalized(self) -> float | None:
        """Largest ``normalized`` over the central region (None without sigma)."""
        n = self.normalized
        return None if n is None else self._rms_max(n, self.central)[1]

    @property
    def n_valid(self) -> int:
        """Number of pixels where the difference is defined."""
        return int(np.count_nonzero(self.valid))

    @property
    def rotation_angle(self) -> float:
        """Angle of ``b_from_a.R``, radians."""
        return float(np.linalg.norm(self.b_from_a.rvec))

    @property
    def rotation_axis(self) -> np.ndarray:
        """(3,) unit axis of ``b_from_a.R`` (``(0, 0, 1)`` for the identity)."""
        r = self.b_from_a.rvec
        n = np.linalg.norm(r)
        return r / n if n > 0 else np.array([0.0, 0.0, 1.0])

    # --- evaluation --------------------------------------------------------------------------
    def at(self, pixels, distance: float | None | str = "same") -> np.ndarray:
        """The difference vectors at other pixels of camera a, with the same transform.

        Parameters
        ----------
        pixels : (..., 2) array
        distance : float or None, optional
            Default: the comparison's ``distance``; None means infinity.

        Returns
        -------
        (..., 2) array
            Pixels; NaN where camera a has no ray or camera b no projection.

        Raises
        ------
        InputError
            Bad pixels or distance.
        """
        uv = as_points(pixels, 2, "pixels")
        d = self.distance if isinstance(distance, str) and distance == "same" else distance
        d = _distances(d)[0]
        rays, ok = _rays(self.cam_a, uv)
        diff, _ = _difference(self.cam_b, rays, ok, uv, self.b_from_a, d)
        return diff

    def to_dict(self) -> dict:
        """Plain figures for JSON: models, transform, RMS and maximum (no per-pixel arrays)."""

        def num(x):
            return None if x is None or not np.isfinite(x) else float(x)

        out = {
            "model_a": self.cam_a.model,
            "model_b": self.cam_b.model,
            "image_size": list(self.cam_a.image_size) if self.cam_a.image_size else None,
            "distance": self.distance,
            "fit_distances": list(self.fit_distances),
            "transform": self.transform,
            "rotation_deg": float(np.degrees(self.rotation_angle)),
            "rotation_axis": self.rotation_axis.tolist(),
            "rvec": self.b_from_a.rvec.tolist(),
            "translation": (
                self.b_from_a.t.tolist()
                if any(d is not None for d in self.fit_distances)
                else None
            ),
            "rms": num(self.rms),
            "max": num(self.max),
            "rms_all": num(self.rms_all),
            "max_all": num(self.max_all),
            "fit_rms": num(self.fit_rms),
            "n_pixels": int(self.valid.size),
            "n_valid": self.n_valid,
            "n_central": int(np.count_nonzero(self.central)),
        }
        if self.sigma is not None:
            out["rms_normalized"] = num(self.rms_normalized)
            out["max_normalized"] = num(self.max_normalized)
        return out


# --- the fit ---------------------------------------------------------------------------------
def implied_transform(
    cam_b: Camera,
    rays_a,
    pixels_b,
    distance=None,
    weights=None,
) -> Pose:
    """The transform ``b_from_a`` that best maps points along camera a's rays onto the pixels
    where camera b should see them.

    Minimises ``sum_i w_i |project_b(R p_i + s_i t) - q_i|^2`` with ``p_i = d_i v_i`` at a
    finite distance (``s_i = 1``) and ``p_i = v_i`` at infinity (``s_i = 0``, where ``t``
    has no effect). Start: ``R`` from the weighted Kabsch / Wahba closed form on ``v_i`` and
    camera b's rays of ``q_i`` (SVD of ``sum w v_b v_a^T`` with Umeyama's 1991 sign
    correction), ``t = 0``; then Gauss-Newton with step halving on the pixel residuals, the
    rotation updated on the left (``R <- exp([delta]_x) R``). The translation is fitted only
    when some distance is finite.

    Parameters
    ----------
    cam_b : Camera
    rays_a : (n, 3) array
        Directions in camera a's frame (need not be unit); rows holding NaN are ignored.
    pixels_b : (n, 2) array
        Where camera b should see each point, pixels.
    distance : None, float or (n,) array
        Distance along each ray (the unit of ``t``); None or ``inf`` means infinity.
    weights : (n,) array, optional
        Non-negative weights (e.g. ``1 / sigma^2``); rows with weight 0 or NaN are ignored.

    Returns
    -------
    Pose
        ``b_from_a``.

    Raises
    ------
    InputError
        Shapes that do not match, negative weights.
    DegenerateError
        Fewer than 3 usable rows (6 with a translation), or all rays along one line.
    """
    v = np.asarray(rays_a, dtype=np.float64).reshape(-1, 3)
    q = np.asarray(pixels_b, dtype=np.float64).reshape(-1, 2)
    n = v.shape[0]
    if q.shape[0] != n:
        raise InputError(f"pixels_b has {q.shape[0]} rows but rays_a has {n}; give one per ray")
    d = np.full(n, np.inf) if distance is None else np.broadcast_to(
        np.asarray(distance, dtype=np.float64), (n,)
    ).copy()
    if np.any(d <= 0):
        raise InputError("distances must be positive (None or inf for infinity)")
    w = np.ones(n) if weights is None else np.broadcast_to(
        np.asarray(weights, dtype=np.float64), (n,)
    ).copy()
    if np.any(w < 0):
        raise InputError("weights must be non-negative")
    use = np.isfinite(v).all(axis=1) & np.isfinite(q).all(axis=1) & np.isfinite(w) & (w > 0)
    use &= ~np.isnan(d)
    v, q, d, w = v[use], q[use], d[use], w[use]
    with np.errstate(invalid="ignore", divide="ignore"):
        v = v / np.linalg.norm(v, axis=1, keepdims=True)
    finite = np.isfinite(d)
    P = np.where(finite[:, None], v * np.where(finite, d, 1.0)[:, None], v)
    s = finite.astype(np.float64)
    fit_t = bool(finite.any())
    # Each row gives two equations: 3 rows determine a rotation and a translation.
    if v.shape[0] < 3:
        raise DegenerateError(
            f"only {v.shape[0]} usable pixels to fit the transform between the cameras; "
            "give more pixels, or a fit region where both cameras are valid"
        )
    R = _kabsch(cam_b, v, q, w)
    return _gauss_newton(cam_b, P, s, q, w, R, fit_t)


def _kabsch(cam_b: Camera, v_a: np.ndarray, q: np.ndarray, w: np.ndarray) -> np.ndarray:
    """Rotation ``R`` minimising ``sum w |v_b - R v_a|^2`` with ``v_b`` camera b's rays of ``q``.

    Pixels camera b cannot unproject are left out; with fewer than 3 left, ``R = I``.
    """
    v_b, ok = cam_b.unproject(q, return_ok=True)
    if np.count_nonzero(ok) < 3:
        return np.eye(3)
    M = (w[ok, None] * v_b[ok]).T @ v_a[ok]
    U, sv, Vt = np.linalg.svd(M)
    if sv[1] <= 1e-12 * max(sv[0], 1e-300):
        raise DegenerateError(
            "the rays of the fit region all lie along one line, which fixes no rotation; "
            "fit over a region of the image, not a single pixel or line"
        )
    D = np.diag([1.0, 1.0, np.sign(np.linalg.det(U @ Vt))])
    return U @ D @ Vt


def _residuals(cam_b: Camera, P, s, q, R, t, jacobian: bool):
    """Pixel residuals ``project_b(R P + s t) - q`` and, with ``jacobian``, their derivative
    with respect to ``(delta, t)`` for the left update ``R <- exp([delta]_x) R``."""
    Y = P @ R.T
    X = Y + s[:, None] * t
    if not jacobian:
        uv = cam_b.project(X)
        return uv - q, np.isfinite(uv).all(axis=1)
    pj = cam_b.project_jacobians(X)
    r = pj.uv - q
    Dp = np.ascontiguousarray(pj.d_points)  # (n, 2, 3)
    # d X / d delta = -[Y]_x (exp([delta]_x) Y ~ Y + delta x Y); d X / d t = s I
    J_rot = -np.einsum("nij,njk->nik", Dp, so3.hat(Y))
    J = np.concatenate([J_rot, Dp * s[:, None, None]], axis=2)
    return r, pj.valid, J


def _normal_step(J: np.ndarray, r: np.ndarray, w: np.ndarray) -> np.ndarray:
    """Gauss-Newton step ``argmin sum w |r + J step|^2`` from the normal equations.

    The columns are scaled to unit norm first (Jacobi scaling: rotation and translation
    columns differ by the distance) and the small system is solved by SVD, so the weakly
    determined rotation / translation direction at a single finite distance gets the
    minimum-norm step instead of a blow-up.
    """
    k = J.shape[-1]
    A = (J * w[:, None, None]).reshape(-1, k).T @ J.reshape(-1, k)
    g = (J * w[:, None, None]).reshape(-1, k).T @ r.reshape(-1)
    s = np.sqrt(np.diag(A))
    s = np.where(s > 0, s, 1.0)
    step = np.linalg.lstsq(A / np.outer(s, s), -g / s, rcond=1e-14)[0]
    return step / s


def _gauss_newton(cam_b, P, s, q, w, R, fit_t: bool) -> Pose:
    """Gauss-Newton with step halving, from ``(R, t = 0)``; returns the best pose found."""
    t = np.zeros(3)
    k = 6 if fit_t else 3
    r, valid, J = _residuals(cam_b, P, s, q, R, t, True)
    if np.count_nonzero(valid) < 3:
        raise DegenerateError(
            "camera b sees too few of camera a's rays (they fall outside its domain); "
            "check that the two cameras describe the same lens and image"
        )
    # The fit set is fixed by the start: a step that loses one of its points is rejected.
    keep = valid
    P, s, q, w = P[keep], s[keep], q[keep], w[keep]
    r, J = r[keep], J[keep]
    cost = float(np.sum(w[:, None] * r * r))
    w_sum = float(np.sum(w))
    for _ in range(_MAX_ITER):
        step = _normal_step(J[:, :, :k], r, w)
        # The decrease the step predicts, sum w |J step|^2: once it is at the rounding level
        # of the cost (or moves the pixels by under _STEP_TOL px) no step can be seen to
        # help; take it and stop.
        gain = float(np.sum(w[:, None] * (J[:, :, :k] @ step) ** 2))
        if gain <= max(1e-12 * cost, _STEP_TOL**2 * w_sum):
            R = so3.rotvec_to_matrix(step[:3]) @ R
            t = t + step[3:] if fit_t else t
            break
        accepted = False
        for _h in range(_MAX_HALVINGS):
            R_new = so3.rotvec_to_matrix(step[:3]) @ R
            t_new = t + step[3:] if fit_t else t
            r_new, ok_new = _residuals(cam_b, P, s, q, R_new, t_new, False)
            if ok_new.all():
                cost_new = float(np.sum(w[:, None] * r_new * r_new))
                if cost_new <= cost:
                    accepted = True
                    break
            step = 0.5 * step
        if not accepted:
            break
        R, t, cost = R_new, t_new, cost_new
        r, _, J = _residuals(cam_b, P, s, q, R, t, True)
    # Re-orthonormalise away the rounding of many small products.
    U, _, Vt = np.linalg.svd(R)
    return Pose(U @ Vt, t)


# --- the field -------------------------------------------------------------------------------
def _rays(cam: Camera, uv: np.ndarray):
    """Unit rays of ``cam`` at ``uv`` with placeholders ``(0, 0, 1)`` where it has none."""
    rays, ok = cam.unproject(uv, return_ok=True)
    rays = np.where(ok[..., None], rays, np.array([0.0, 0.0, 1.0]))
    return rays, ok


def _difference(cam_b: Camera, rays, ok, uv, pose: Pose, d: float | None):
    """``project_b(pose (d rays)) - uv`` and its validity; NaN where not valid."""
    P = rays if d is None else rays * d
    X = P @ pose.R.T
    if d is not None:
        X = X + pose.t
    q = cam_b.project(X)
    valid = ok & np.isfinite(q).all(axis=-1)
    diff = np.where(valid[..., None], q - uv, np.nan)
    return diff, valid


# --- input handling --------------------------------------------------------------------------
def _distances(distance) -> tuple:
    """``distance`` as a non-empty tuple of positive floats or None (infinity)."""
    items = distance if isinstance(distance, (list, tuple, np.ndarray)) else [distance]
    if len(items) == 0:
        raise InputError("distance must be None, a positive number, or a non-empty list of them")
    out = []
    for x in items:
        if x is None or (isinstance(x, float) and np.isinf(x) and x > 0):
            out.append(None)
            continue
        try:
            xf = float(x)
        except (TypeError, ValueError):
            raise InputError(f"distance must be None or a positive number, got {x!r}") from None
        if not xf > 0 or np.isnan(xf):
            raise InputError(f"distance must be positive (None for infinity), got {x!r}")
        out.append(None if np.isinf(xf) else xf)
    return tuple(out)


def _rescaled(cam: Camera, image_size: tuple[int, int]) -> Camera:
    """``cam`` at another resolution of the same sensor: the intrinsic core scales with the
    image, about the image's outer corner ``(-0.5, -0.5)`` (pixel centres at integers); the
    distortion, which acts on normalised coordinates, is unchanged."""
    sx = image_size[0] / cam.image_size[0]
    sy = image_size[1] / cam.image_size[1]
    p = np.array(cam.params, dtype=np.float64)
    p[0] *= sx
    p[1] *= sy
    p[2] = (p[2] + 0.5) * sx - 0.5
    p[3] = (p[3] + 0.5) * sy - 0.5
    p[4] *= sx
    return Camera(cam.lens, params=p, image_size=image_size)


def _common_cameras(cam_a, cam_b, rescale: bool):
    """Check the two cameras describe the same image; returns ``cam_a, cam_b, image_size``."""
    for name, c in (("cam_a", cam_a), ("cam_b", cam_b)):
        if not isinstance(c, Camera):
            raise InputError(
                f"{name} must be a camcal.Camera, got {type(c).__name__}; "
                "load one with camcal.load_camera(path)"
            )
    sa, sb = cam_a.image_size, cam_b.image_size
    if sa is None or sb is None or sa == sb:
        return cam_a, cam_b, sa if sa is not None else sb
    same_aspect = abs(sa[0] / sa[1] - sb[0] / sb[1]) <= 0.01 * sa[0] / sa[1]
    if rescale and same_aspect:
        return cam_a, _rescaled(cam_b, sa), sa
    if rescale:
        raise InputError(
            f"cam_a's image is {sa[0]}x{sa[1]} but cam_b's is {sb[0]}x{sb[1]}, a different "
            "aspect ratio, so one is not a rescaled copy of the other; if one image is a crop, "
            "shift that camera's principal point by the crop offset and give it the other's "
            "image_size"
        )
    raise InputError(
        f"cam_a's image is {sa[0]}x{sa[1]} but cam_b's is {sb[0]}x{sb[1]}: a pixel of one is "
        "not the same pixel of the other, so their difference has no meaning. If both are the "
        "same sensor at two resolutions, pass rescale=True (cam_b is scaled to cam_a's image); "
        "if one image is a crop, shift that camera's principal point by the crop offset and "
        "give both the same image_size"
    )


def _sigma(sigma, shape: tuple[int, ...]) -> np.ndarray | None:
    if sigma is None:
        return None
    try:
        s = np.broadcast_to(np.asarray(sigma, dtype=np.float64), shape).copy()
    except (TypeError, ValueError):
        raise InputError(
            f"sigma must be a per-pixel array of shape {shape} (or broadcast to it), "
            f"got shape {np.shape(sigma)}"
        ) from None
    if np.any(s <= 0):
        raise InputError("sigma must be positive (NaN marks pixels without a sigma)")
    return s


def _fit_region(fit_region, central: np.ndarray, shape: tuple[int, ...]) -> np.ndarray:
    if fit_region is None:
        return central
    if isinstance(fit_region, str):
        if fit_region == "all":
            return np.ones(shape, dtype=bool)
        if fit_region == "central":
            return central
        raise InputError(
            f"fit_region must be None, 'central', 'all' or a boolean mask, got {fit_region!r}"
        )
    m = np.asarray(fit_region)
    if m.dtype != bool or m.shape != shape:
        raise InputError(
            f"fit_region must be a boolean mask of shape {shape} (one flag per pixel), "
            f"got {m.dtype} of shape {m.shape}"
        )
    return m


# --- the driver ------------------------------------------------------------------------------
def compare(
    cam_a: Camera,
    cam_b: Camera,
    distance=None,
    *,
    pixels=None,
    grid=DEFAULT_GRID,
    central: float = 0.8,
    fit_region=None,
    transform="fit",
    sigma=None,
    rescale: bool = False,
) -> Comparison:
    """The projection difference of ``cam_b`` relative to ``cam_a`` after the implied transform.

    For each pixel ``q`` of camera a: its ray, a point on it at ``distance``, that point moved
    into camera b's frame by the fitted ``b_from_a``, projected by camera b, minus ``q`` (see
    the module docstring and mrcal's ``projection_diff``). The cameras may use different lens
    models.

    Parameters
    ----------
    cam_a, cam_b : Camera
        Two calibrations of the same image (same ``image_size``, or one of them unset).
    distance : None, float or sequence of them, optional
        Distance along camera a's rays, in the unit of the calibration target; None (default)
        means infinity, where only a rotation is fitted. A sequence fits the transform at all
        of them together (pins the rotation / translation split) and evaluates the field at the
        first.
    pixels : (..., 2) array, optional
        Pixels of camera a where the field is evaluated. Default: a ``grid`` over the image.
    grid : (nx, ny), default (60, 40)
        Size of the default grid (:func:`camcal.grid.image_grid`).
    central : float, default 0.8
        Fraction of the image's width and height, centred, over which the statistics (and by
        default the fit) are taken (:func:`camcal.grid.central_mask`).
    fit_region : None, "central", "all" or (...,) bool array, optional
        Pixels to fit the transform on (default: the central region). Pixels where either
        camera is invalid are always left out.
    transform : "fit", "identity" or Pose, default "fit"
        ``"identity"`` compares the intrinsics alone (mrcal's ``intrinsics_only``); a Pose is
        used as ``b_from_a`` as given (e.g. from a rig calibration).
    sigma : (...,) array, optional
        Per-pixel 1-sigma of the difference expected from noise (e.g. the two calibrations'
        combined projection uncertainty), pixels. The fit is weighted by ``1 / sigma^2`` and
        the result gives ``normalized = magnitude / sigma`` and its RMS; NaN entries are left
        out of the fit.
    rescale : bool, default False
        If the cameras' image sizes differ but have the same aspect ratio, treat them as one
        sensor at two resolutions and scale ``cam_b`` to ``cam_a``'s image.

    Returns
    -------
    Comparison
        The fitted transform, the field and its statistics (``rms``, ``max`` over the central
        region; ``rms_all``, ``max_all`` over the image), and ``at(pixels)`` to evaluate more.

    Raises
    ------
    InputError
        Not cameras; image sizes that differ (the message says how to fix it); no image size
        and no pixels; bad distance, sigma, fit region or transform.
    DegenerateError
        Too few pixels where both cameras are valid to fit the transform.
    """
    cam_a, cam_b, image_size = _common_cameras(cam_a, cam_b, rescale)
    distances = _distances(distance)
    if pixels is None:
        if image_size is None:
            raise InputError(
                "neither camera has an image_size: give one (Camera(..., image_size=(w, h))) "
                "or pass pixels="
            )
        uv = image_grid(image_size, grid)
    else:
        uv = as_points(pixels, 2, "pixels")
    shape = uv.shape[:-1]
    if image_size is not None:
        cmask = central_mask(uv, image_size, central)
    else:
        cmask = np.ones(shape, dtype=bool)
    sig = _sigma(sigma, shape)
    rays, ok = _rays(cam_a, uv)

    if isinstance(transform, Pose):
        pose, how, fit_mask = transform, "given", np.zeros(shape, dtype=bool)
    elif isinstance(transform, str) and transform == "identity":
        pose, how, fit_mask = Pose.identity(), "identity", np.zeros(shape, dtype=bool)
    elif isinstance(transform, str) and transform == "fit":
        fit_mask = _fit_region(fit_region, cmask, shape) & ok
        if sig is not None:
            fit_mask &= np.isfinite(sig)
        pose = _fit(cam_b, rays, uv, fit_mask, distances, sig)
        how = "fit"
    else:
        raise InputError(f"transform must be 'fit', 'identity' or a camcal.Pose, got {transform!r}")

    diff, valid = _difference(cam_b, rays, ok, uv, pose, distances[0])
    if how == "fit":
        fit_mask = fit_mask & valid
    return Comparison(
        cam_a=cam_a,
        cam_b=cam_b,
        b_from_a=pose,
        distance=distances[0],
        fit_distances=distances,
        transform=how,
        pixels=uv,
        diff=diff,
        valid=valid,
        central=cmask & valid,
        fit_mask=fit_mask,
        sigma=sig,
    )


def _fit(cam_b, rays, uv, fit_mask, distances, sig) -> Pose:
    """Stack the fit pixels once per distance and call :func:`implied_transform`."""
    v = rays[fit_mask]
    q = uv[fit_mask]
    w = None if sig is None else 1.0 / sig[fit_mask] ** 2
    if v.shape[0] < 3:
        raise DegenerateError(
            f"only {v.shape[0]} pixels of the fit region have a ray in camera a; "
            "widen the fit region (fit_region='all') or check the camera"
        )
    m = len(distances)
    d = np.repeat([np.inf if x is None else x for x in distances], v.shape[0])
    return implied_transform(
        cam_b,
        np.tile(v, (m, 1)),
        np.tile(q, (m, 1)),
        distance=d,
        weights=None if w is None else np.tile(w, m),
    )
