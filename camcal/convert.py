"""Conversion of a camera to another lens model: the target model's parameters fitted so that it
projects the source camera's rays to the same pixels.

A calibrated camera is a map from rays to pixels. Another model holds the same camera when its
parameters reproduce that map over the part of the image the source is valid on; the fit
minimises the reprojection difference over a dense grid of rays (mrcal calls this fitting one
model to another, Kogan, mrcal documentation "Differencing", and its ``mrcal-convert-lensmodel``
does the same to observations):

1. the rays: the source's valid region (:func:`camcal.validity.valid_region`: where its
   distortion is monotonic and invertible) sampled on a ``grid``, unprojected;
2. the domain: a perspective target (``Z > 0``) cannot hold a ray at or beyond 90 degrees off
   the axis, so such a region is refused before fitting; for the other models a ray the fitted
   model leaves outside its domain is refused after;
3. the start: for a target of the source's family, the source's own parameters (the
   coefficients they share carried over, the others zero); and the intrinsic core from the
   source's paraxial projection (its pixel and Jacobian at the optical axis, which for every
   model is ``K`` of its undistorted limit) with the target's undistorted coefficients and,
   where they differ, those of the equidistant projection
   (:meth:`camcal.models.Model.initial_dist`), each followed by one Gauss-Newton step on the
   distortion alone - the linear least-squares fit for a model linear in its coefficients (the
   polynomial OpenCV models, Kannala-Brandt);
4. the fit: Levenberg-Marquardt (trust-region reflective, within the model's parameter bounds)
   on every parameter with the models' analytic Jacobians
   (:func:`camcal.camera.project_camera_frame`), from the better of the starts; skew is held at
   0 unless the source has skew;
5. the verdict: the fit error at every ray and at the centre of every grid cell inside the
   region, rays the fit did not see (so that a model with many coefficients, a spline, is held
   to the lens between the fitted rays too): RMS and worst, pixels, and a map over the grid; a
   worst error above ``tol`` (default :data:`DEFAULT_TOL`, 0.1 px: below what a calibration
   resolves, so the converted camera is the same camera) is refused with the figures, unless
   ``tol=None``.

Only the camera's own projection is fitted: a camera file holds no board observations, so the
fit weighs the image uniformly over the valid region rather than where a calibration saw the
board.
"""

from __future__ import annotations

import numpy as np

from camcal import models
from camcal._dataclass import dataclass
from camcal.camera import Camera, project_camera_frame
from camcal.errors import InputError
from camcal.models.base import PerspectiveModel

__all__ = ["DEFAULT_GRID", "DEFAULT_TOL", "ModelConversion", "convert_model"]

#: Refuse a conversion whose worst reprojection difference over the region exceeds this, px.
DEFAULT_TOL: float = 0.1
#: ``(nx, ny)``: the grid of pixels whose rays are fitted (and the error map's).
DEFAULT_GRID: tuple[int, int] = (80, 60)
# A ray this close to 90 degrees (in cos) has no useful perspective image.
_PERSPECTIVE_LIMIT = 1e-6
_FAR = 1e4  # px: the residual of a ray the trial parameters leave outside the model's domain
_STILL = 1e-9  # px: a step that moves no projection by more than this ends the fit
_BLAS_COLUMNS = 40


@dataclass(frozen=True, eq=False)
class ModelConversion:
    """A camera fitted to another camera's projection (:func:`convert_model`).

    Attributes
    ----------
    camera : Camera
        The converted camera (the target model), same image size.
    source : Camera
    rms : float
        Root mean square over the fitted rays of the reprojection difference, px.
    worst : float
        Largest reprojection difference, px.
    pixels : (n, 2) array
        The source pixels where the difference was measured: the fitted grid's, then the
        centres of its cells (rays the fit did not see).
    errors : (n,) array
        The difference at each, px.
    n_fitted : int
        How many of them (the first) were fitted.
    grid : (ny, nx, 2) array
        The grid the pixels were taken from (:func:`camcal.grid.image_grid`).
    error_map : (ny, nx) array
        ``errors`` on the grid, NaN outside the region (``plt.imshow(error_map)``).
    max_angle : float
        The largest angle off the optical axis among the fitted rays, degrees.
    tol : float or None
        The tolerance the conversion was held to, px.
    """

    camera: Camera
    source: Camera
    rms: float
    worst: float
    pixels: np.ndarray
    errors: np.ndarray
    n_fitted: int
    grid: np.ndarray
    error_map: np.ndarray
    max_angle: float
    tol: float | None

    def summary(self) -> str:
        """One line: the models, the fit error and the region."""
        return (f"{self.source.model} -> {self.camera.model}: fit error rms {self.rms:.3g} px, "
                f"worst {self.worst:.3g} px over {self.errors.size} rays ({self.n_fitted} "
                f"fitted) up to {self.max_angle:.1f} degrees off the axis")


def convert_model(camera: Camera, model, region=None, *, grid=DEFAULT_GRID,
                  tol: float | None = DEFAULT_TOL) -> ModelConversion:
    """Fit lens model ``model`` to ``camera``'s projection (see the module docstring).

    Parameters
    ----------
    camera : Camera
        The source; needs its ``image_size``.
    model : str or Model
        The target model (``camcal.models.names()``).
    region : ValidRegion, optional
        Where to fit: by default the source's valid region
        (``camcal.validity.valid_region(camera, grid=grid)``); a region computed on another
        grid gives its own grid.
    grid : (nx, ny), default (80, 60)
    tol : float or None, default 0.1
        The largest reprojection difference accepted, px; None accepts any fit (the domain is
        still checked).

    Returns
    -------
    ModelConversion
        ``.camera``, ``.rms``, ``.worst`` and the error map.

    Raises
    ------
    InputError
        Not a Camera, no image size, unknown model, an empty region; the target's domain
        cannot hold the region's rays (a 190-degree fisheye into ``opencv5``); the fit error
        exceeds ``tol`` (the message gives the RMS and worst error and what to do).
    """
    from camcal.validity import ValidRegion, valid_region

    if not isinstance(camera, Camera):
        raise InputError(f"convert_model needs a camcal.Camera, got {type(camera).__name__}; "
                         "load one with camcal.load_camera(path)")
    if camera.image_size is None:
        raise InputError("the camera has no image_size: the region to fit over is its image; "
                         "build it with Camera(..., image_size=(width, height))")
    lens = models.get(model)
    if tol is not None and not (np.isfinite(tol) and tol > 0):
        raise InputError(f"tol must be a positive number of pixels or None, got {tol!r}")
    if region is None:
        region = valid_region(camera, grid=grid, precision=1e-3)
    elif not isinstance(region, ValidRegion) or region.camera is not camera and \
            region.camera != camera:
        raise InputError("region must be camcal.validity.valid_region(camera) of this camera")
    uv = region.pixels[region.mask]
    rays, ok = camera.unproject(uv, return_ok=True) if uv.size else (np.zeros((0, 3)), None)
    if uv.size:
        uv, rays = uv[ok], rays[ok]
    if uv.shape[0] < 10:
        raise InputError(
            f"the {camera.model} camera is valid on {uv.shape[0]} of the grid's pixels: too few "
            "to fit another model to; check the camera (camcal show) or its valid region"
        )
    angles = np.degrees(np.arccos(np.clip(rays[:, 2], -1.0, 1.0)))
    max_angle = float(angles.max())
    _check_domain(camera, lens, rays, max_angle)
    params = _fit(camera, lens, rays, uv)
    fitted = Camera(lens, params=params, image_size=camera.image_size)
    proj, valid = project_camera_frame(lens, params, rays)
    if not valid.all():
        worst_angle = float(angles[~valid].min())
        raise InputError(
            f"cannot convert the {camera.model} camera to {lens.name}: its valid region reaches "
            f"{max_angle:.1f} degrees off the axis and the best {lens.name} fit leaves rays "
            f"from {worst_angle:.1f} degrees outside its domain; convert to a model whose "
            f"domain holds them ({_wider(lens, max_angle)})"
        )
    err = np.hypot(*(proj - uv).T)
    held_uv, held_err = _held_out(camera, lens, params, region)
    all_err = np.concatenate([err, held_err])
    rms, worst = float(np.sqrt(np.mean(all_err**2))), float(all_err.max())
    if tol is not None and worst > tol:
        raise InputError(
            f"cannot convert the {camera.model} camera to {lens.name} within {tol:g} px: the "
            f"best fit is off by {worst:.3g} px at worst (rms {rms:.3g} px) over its valid "
            f"region ({all_err.size} rays up to {max_angle:.1f} degrees off the axis); "
            f"{lens.name} cannot represent this lens there - choose a model with more "
            "coefficients, or accept the error with tol= (camcal convert --tol)"
        )
    emap = np.full(region.mask.shape, np.nan)
    where = np.flatnonzero(region.mask.ravel())
    where = where[ok] if ok is not None else where
    emap.ravel()[where] = err
    return ModelConversion(camera=fitted, source=camera, rms=rms, worst=worst,
                           pixels=np.concatenate([uv, held_uv]), errors=all_err,
                           n_fitted=uv.shape[0], grid=region.pixels, error_map=emap,
                           max_angle=max_angle, tol=tol)


def _held_out(camera: Camera, lens, params, region) -> tuple[np.ndarray, np.ndarray]:
    """The difference at the centres of the grid's cells inside the region: pixels whose rays
    the fit did not see. A ray the fitted model cannot project counts as infinitely wrong."""
    g = region.pixels
    centres = 0.25 * (g[:-1, :-1] + g[1:, :-1] + g[:-1, 1:] + g[1:, 1:]).reshape(-1, 2)
    centres = centres[region.contains(centres)]
    rays, ok = camera.unproject(centres, return_ok=True)
    centres, rays = centres[ok], rays[ok]
    proj, valid = project_camera_frame(lens, params, rays)
    err = np.full(centres.shape[0], np.inf)
    err[valid] = np.hypot(*(proj[valid] - centres[valid]).T)
    return centres, err


def _wider(lens, max_angle: float) -> str:
    """Registered models that are not perspective (for the refusal's suggestion)."""
    out = [m for m in models.names() if not isinstance(models.get(m), PerspectiveModel)
           and m != lens.name]
    return ", ".join(out) or "none registered"


def _check_domain(camera: Camera, lens, rays: np.ndarray, max_angle: float) -> None:
    if isinstance(lens, PerspectiveModel) and np.any(rays[:, 2] <= _PERSPECTIVE_LIMIT):
        raise InputError(
            f"cannot convert the {camera.model} camera to {lens.name}: its valid region reaches "
            f"{max_angle:.1f} degrees off the axis, and {lens.name} is a perspective model, "
            f"which holds only rays in front of the camera (below 90 degrees); convert to a "
            f"wide-angle model ({_wider(lens, max_angle)})"
        )


# --- the fit ------------------------------------------------------------------------------------
def _paraxial_core(camera: Camera) -> np.ndarray:
    """``(fx, fy, cx, cy, skew)`` of the source's projection at the optical axis: its pixel and
    its derivative in ``(X, Y)`` at the point ``(0, 0, 1)``."""
    jac = camera.project_jacobians(np.array([[0.0, 0.0, 1.0]]))
    (u, v), J = jac.uv[0], jac.d_points[0]
    return np.array([J[0, 0], J[1, 1], u, v, J[0, 1]])


def _residuals(lens, params, rays, uv, free, jacobian: bool):
    # trial parameters may put a ray on the domain's edge, where a model's kernel divides by
    # zero before flagging the ray invalid
    with np.errstate(divide="ignore", invalid="ignore", over="ignore"):
        out = project_camera_frame(lens, params, rays, jacobian)
    r = (out[0] - uv).ravel()
    bad = ~np.repeat(out[1], 2)
    r[bad] = _FAR
    if not jacobian:
        return r, bad
    J = np.ascontiguousarray(out[3]).reshape(-1, lens.n_params)[:, free]
    J[bad] = 0.0
    return r, bad, J


def _start(camera: Camera, lens, rays, uv, free, dist0) -> np.ndarray:
    p = np.concatenate([_paraxial_core(camera), dist0])
    if not free[4]:
        p[4] = 0.0
    d = np.arange(5, lens.n_params)
    if d.size:
        # one Gauss-Newton step on the distortion alone: the least-squares fit of a model
        # linear in its coefficients
        r, bad, J = _residuals(lens, p, rays, uv, np.r_[np.zeros(5, bool), np.ones(d.size, bool)],
                               True)
        keep = ~bad
        if keep.any():
            H, g = _normal_equations(J[keep], r[keep])
            try:
                step = np.linalg.solve(H + 1e-12 * np.diag(np.diag(H)), -g)
            except np.linalg.LinAlgError:
                step = np.zeros(d.size)
            trial = p.copy()
            trial[d] = _in_bounds(lens, d, p[d] + step)
            if _cost(lens, trial, rays, uv) < _cost(lens, p, rays, uv):
                p = trial
    return p


def _normal_equations(J: np.ndarray, r: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """``J^T J`` and ``J^T r``: by summation for a dozen columns (a threaded BLAS on a busy
    machine was measured 50x slower than one thread on 9600 x 18), by BLAS for many (a
    spline's hundreds, where its flops win)."""
    if J.shape[1] > _BLAS_COLUMNS:
        return J.T @ J, J.T @ r
    return np.einsum("ki,kj->ij", J, J), np.einsum("ki,k->i", J, r)


def _in_bounds(lens, idx, values) -> np.ndarray:
    out = np.array(values, dtype=np.float64)
    for k, i in enumerate(idx):
        lo, hi = lens.bounds.get(lens.param_names[i], (-np.inf, np.inf))
        out[k] = np.clip(out[k], lo, hi)
    return out


def _cost(lens, params, rays, uv) -> float:
    r, _ = _residuals(lens, params, rays, uv, None, False)
    return float(r @ r)


def _fit(camera: Camera, lens, rays, uv) -> np.ndarray:
    free = np.ones(lens.n_params, dtype=bool)
    free[4] = camera.params[4] != 0.0  # skew only where the source has it
    starts = [lens.default_dist()]
    angle = float(np.arccos(np.clip(rays[:, 2].min(), -1.0, 1.0)))
    wide = lens.initial_dist(angle)
    if not np.array_equal(wide, starts[0]):
        starts.append(wide)
    lo = np.array([lens.bounds.get(n, (-np.inf, np.inf))[0] for n in lens.param_names])
    hi = np.array([lens.bounds.get(n, (-np.inf, np.inf))[1] for n in lens.param_names])
    lo[:2] = np.maximum(lo[:2], 1e-9)  # positive focal lengths
    if lens.initialisation == "seeded":
        # a generic model fits another's projection linearly (its seed, a splined model's
        # knots by least squares): the one start, refined
        p = _levenberg_marquardt(lens, lens.seed_from(camera), free, lo, hi, rays, uv, 30)
        return p
    inits = [_start(camera, lens, rays, uv, free, dist0) for dist0 in starts]
    carried = _carried(camera, lens)
    if carried is not None:
        inits.insert(0, carried)
    best, best_cost = None, np.inf
    for p0 in inits:
        p = _levenberg_marquardt(lens, p0, free, lo, hi, rays, uv)
        cost = _cost(lens, p, rays, uv)
        if cost < best_cost:
            best, best_cost = p, cost
    return best


def _carried(camera: Camera, lens) -> np.ndarray | None:
    """The source's own parameters, for a target of its family (``opencv5`` to ``opencv8``:
    the coefficients the two share carried over, the others zero): the exact answer when the
    target holds the source, which the rational terms' near-degenerate trade-offs would
    otherwise blur."""
    src = camera.lens
    if not src.family or src.family != lens.family:
        return None
    p = np.concatenate([camera.params[:5], lens.default_dist()])
    for i, n in enumerate(lens.dist_names):
        if n in src.dist_names:
            p[5 + i] = camera[n]
    return p


def _levenberg_marquardt(lens, p0, free, lo, hi, rays, uv, max_iter: int = 200) -> np.ndarray:
    """Levenberg-Marquardt with Marquardt's diagonal scaling on the normal equations (a dozen
    parameters, thousands of rays: the ``P x P`` system is the cheap part), steps clipped to
    the parameter bounds (Madsen, Nielsen & Tingleff, "Methods for non-linear least squares
    problems", 2004, section 3.2)."""
    p = np.clip(p0, lo, hi)
    r, bad, J = _residuals(lens, p, rays, uv, free, True)
    cost = float(r @ r)
    lam = None
    for _ in range(max_iter):
        H, g = _normal_equations(J, r)
        d = np.maximum(np.diag(H), 1e-30)
        lam = 1e-3 if lam is None else lam
        improved = False
        while lam < 1e30:
            try:
                step = np.linalg.solve(H + lam * np.diag(d), -g)
            except np.linalg.LinAlgError:
                lam *= 10.0
                continue
            trial = p.copy()
            trial[free] = np.clip(p[free] + step, lo[free], hi[free])
            r_t, _ = _residuals(lens, trial, rays, uv, free, False)
            cost_t = float(r_t @ r_t)
            if cost_t < cost:
                # converged when the step moves no pixel by more than _STILL
                moved = float(np.max(np.abs(r_t - r)))
                p, cost = trial, cost_t
                r, bad, J = _residuals(lens, p, rays, uv, free, True)
                lam = max(lam / 10.0, 1e-15)
                improved = moved > _STILL
                break
            lam *= 10.0
        if not improved:
            break
    return p


