"""Unified camera model (UCM) in Basalt's ``alpha`` form, with Kalibr's ``omni`` (Mei) conversion.

Geyer & Daniilidis, "A unifying theory for central panoramic systems", ECCV 2000; Mei & Rives,
"Single view point omnidirectional camera calibration from planar grids", ICRA 2007; in the
``alpha`` parametrisation of Usenko, Demmel & Cremers, "The double sphere camera model",
3DV 2018, section 3.2 (Basalt's ``UnifiedCamera``)::

    d = sqrt(X^2 + Y^2 + Z^2)
    m = (X, Y) / (alpha d + (1 - alpha) Z)                  0 <= alpha <= 1

The point is projected onto the unit sphere and then perspectively from a centre ``xi`` above
the sphere's centre, ``xi = alpha / (1 - alpha)``; Mei's (Kalibr's ``omni``) normalised point
is ``(1 - alpha) m``, so an ``omni`` camera ``(xi, fu, fv, pu, pv)`` is the ``ucm`` camera
``fx = fu / (1 + xi)``, ``fy = fv / (1 + xi)``, ``cx = pu``, ``cy = pv``, ``alpha = xi / (1 +
xi)`` (:func:`to_omni`, :func:`from_omni`, :func:`xi_from_alpha`, :func:`alpha_from_xi`).
``alpha = 0`` is the pinhole camera; ``alpha = 0.5`` the stereographic projection
``|m| = 2 tan(theta / 2)``.

Domain (Usenko et al. eq. 20): ``Z > -w d`` with ``w = alpha / (1 - alpha)`` for ``alpha <=
0.5`` (where the projection centre is inside the sphere, the denominator stays positive) and
``w = (1 - alpha) / alpha`` beyond (where the sphere folds as seen from the centre). The
camera centre is outside it. Unprojection is closed form; for ``alpha > 0.5`` only
``|m|^2 < 1 / (2 alpha - 1)`` has a ray. (Basalt's documentation states this bound for Mei's
scaled radius ``(1 - alpha) |m|``, where it reads ``(1 - alpha)^2 / (2 alpha - 1)``; its code
tests the scaled radius against ``1 / (2 alpha - 1)``, which admits pixels whose square root
is of a negative number, and returns NaN rays for them marked valid. camcal uses the bound
above, strictly: on it the ray lies on the domain's boundary, where the projection is
singular.)

The extended model (:mod:`camcal.models.eucm`) replaces ``d`` by ``sqrt(beta (X^2 + Y^2) +
Z^2)``; both share the kernels of this module (``beta = 1`` here).
"""

from __future__ import annotations

import numpy as np

from camcal.errors import InputError
from camcal.models.base import FILE_CORE, FormatAlias, Model, register

__all__ = [
    "UnifiedCamera",
    "alpha_from_xi",
    "equidistant_fit",
    "from_omni",
    "to_omni",
    "unified_project",
    "unified_unproject",
    "xi_from_alpha",
]


def xi_from_alpha(alpha):
    """Mei's / Kalibr's ``xi = alpha / (1 - alpha)`` (``inf`` at ``alpha = 1``)."""
    a = np.asarray(alpha, dtype=np.float64)
    with np.errstate(divide="ignore"):
        out = a / (1.0 - a)
    return float(out) if out.ndim == 0 else out


def alpha_from_xi(xi):
    """Basalt's ``alpha = xi / (1 + xi)``, the inverse of :func:`xi_from_alpha`."""
    x = np.asarray(xi, dtype=np.float64)
    out = np.where(np.isinf(x), 1.0, x / (1.0 + x))
    return float(out) if out.ndim == 0 else out


def to_omni(params) -> np.ndarray:
    """A ``ucm`` parameter vector ``(fx, fy, cx, cy, skew, alpha)`` as Kalibr's ``omni``
    intrinsics ``[xi, fu, fv, pu, pv]`` (skew is dropped: Kalibr has none).

    Raises
    ------
    InputError
        ``alpha >= 1`` (``xi`` would be infinite) or ``alpha < 0``.
    """
    p = np.asarray(params, dtype=np.float64).reshape(-1)
    fx, fy, cx, cy, _, alpha = p
    if not 0.0 <= alpha < 1.0:
        raise InputError(f"omni (Mei) needs 0 <= alpha < 1 (xi = alpha / (1 - alpha)); got {alpha}")
    s = 1.0 / (1.0 - alpha)  # = 1 + xi
    return np.array([xi_from_alpha(alpha), fx * s, fy * s, cx, cy])


def from_omni(intrinsics) -> np.ndarray:
    """Kalibr's ``omni`` intrinsics ``[xi, fu, fv, pu, pv]`` as a ``ucm`` parameter vector
    ``(fx, fy, cx, cy, 0, alpha)``.

    Raises
    ------
    InputError
        Not five values, or ``xi < 0`` (Kalibr's own check).
    """
    v = np.asarray(intrinsics, dtype=np.float64).reshape(-1)
    if v.size != 5:
        raise InputError(f"omni intrinsics are [xi, fu, fv, pu, pv]; got {v.size} values")
    xi, fu, fv, pu, pv = v
    if not xi >= 0.0:
        raise InputError(f"omni needs xi >= 0, got {xi}")
    s = 1.0 + xi
    return np.array([fu / s, fv / s, pu, pv, 0.0, alpha_from_xi(xi)])


def _w(alpha: float) -> float:
    """The domain's slope: points with ``Z > -w d`` project (see the module docstring)."""
    return (1.0 - alpha) / alpha if alpha > 0.5 else alpha / (1.0 - alpha)


def unified_project(X, Y, Z, alpha: float, beta: float, jacobian: bool):
    """Component kernel of the (extended) unified model on flat ``(n,)`` arrays.

    ``m = (X, Y) / (alpha rho + (1 - alpha) Z)``, ``rho = sqrt(beta (X^2 + Y^2) + Z^2)``.

    Returns ``(mx, my, valid, all_valid)`` and with ``jacobian`` also the six entries of
    ``d m / d (X, Y, Z)`` and ``d m / d (alpha, beta)`` as ``(2, 2, n)``.
    """
    r2 = X * X + Y * Y
    rho = np.sqrt(beta * r2 + Z * Z)
    valid = (Z > -_w(alpha) * rho) & np.isfinite(rho)
    all_valid = bool(valid.all())
    if not all_valid:
        # Off-domain rows are computed on the axis and masked by the caller: no 0/0 escapes.
        X, Y, Z = (np.where(valid, c, v) for c, v in ((X, 0.0), (Y, 0.0), (Z, 1.0)))
        r2 = X * X + Y * Y
        rho = np.sqrt(beta * r2 + Z * Z)
    n = alpha * rho + (1.0 - alpha) * Z
    inv_n = 1.0 / n
    mx = X * inv_n
    my = Y * inv_n
    if not jacobian:
        return mx, my, valid, all_valid
    inv_rho = 1.0 / rho
    # d n / d X = alpha beta X / rho, likewise Y; d n / d Z = alpha Z / rho + 1 - alpha
    a = alpha * beta * inv_rho * inv_n  # (1/X) (d n / d X) / n
    nz = (alpha * Z * inv_rho + (1.0 - alpha)) * inv_n  # (d n / d Z) / n
    mxa = mx * a
    j00 = inv_n - X * mxa
    j01 = -Y * mxa  # = j10
    j11 = inv_n - Y * (my * a)
    J = (j00, j01, -mx * nz, j01, j11, -my * nz)
    Jd = np.empty((2, 2) + X.shape)
    # d n / d alpha = rho - Z; d n / d beta = alpha r^2 / (2 rho)
    t = (rho - Z) * inv_n
    np.multiply(mx, -t, out=Jd[0, 0])
    np.multiply(my, -t, out=Jd[1, 0])
    t = 0.5 * alpha * r2 * inv_rho * inv_n
    np.multiply(mx, -t, out=Jd[0, 1])
    np.multiply(my, -t, out=Jd[1, 1])
    return mx, my, valid, all_valid, J, Jd


def unified_unproject(m: np.ndarray, alpha: float, beta: float):
    """Closed-form inverse of :func:`unified_project` (Usenko et al. 2018, eq. 21 with
    ``beta``; Khomenko et al. 2016): the ray ``(mx, my, mz)`` with

        mz = (1 - alpha^2 beta r^2) / (alpha sqrt(1 - (2 alpha - 1) beta r^2) + 1 - alpha),

    ``r^2 = |m|^2``, the root of ``alpha rho + (1 - alpha) mz = 1`` in a form that needs no
    division by ``2 alpha - 1``. For ``alpha > 0.5`` only ``beta r^2 < 1 / (2 alpha - 1)``
    has a ray.

    Returns
    -------
    rays : (..., 3) unit vectors, NaN where ``ok`` is False
    ok : (...,) bool
    """
    m = np.asarray(m, dtype=np.float64)
    mx, my = m[..., 0], m[..., 1]
    r2 = mx * mx + my * my
    q = 1.0 - (2.0 * alpha - 1.0) * beta * r2
    ok = np.isfinite(r2) & (q > 0.0)
    q = np.where(ok, q, 1.0)
    mz = (1.0 - alpha * alpha * beta * np.where(ok, r2, 0.0)) / (alpha * np.sqrt(q) + 1.0 - alpha)
    rays = np.stack([mx, my, mz], axis=-1)
    rays /= np.linalg.norm(np.where(ok[..., None], rays, 1.0), axis=-1, keepdims=True)
    rays[~ok] = np.nan
    return rays, ok


def equidistant_fit(lens: Model, max_angle: float, x0, cap: float = 0.75 * np.pi,
                    free_scale: bool = False) -> np.ndarray:
    """Distortion coefficients of ``lens`` closest to the equidistant ``|m| = theta``.

    A small bounded least-squares fit (``scipy.optimize.least_squares`` within the model's
    :attr:`~camcal.models.base.Model.bounds`) of ``|m(theta)| - theta`` at 64 angles in
    ``(0, min(max_angle, cap)]``, at ``fx = fy`` equal to the equidistant focal length; angles
    outside the model's domain cost as much as a radius error of ``pi``.

    Parameters
    ----------
    lens : Model
    max_angle : float
        Largest angle off the axis to approximate, radians.
    x0 : (D,) array
        Starting coefficients.
    cap : float
        Upper limit on the fitted range, radians.
    free_scale : bool
        Fit ``c |m(theta)|`` with a free factor ``c`` (the focal length the refinement's first
        stage then finds), for models whose slope at the axis depends on the coefficients.
    """
    from scipy.optimize import least_squares

    x0 = np.asarray(x0, dtype=np.float64)
    top = float(np.clip(max_angle, 0.1, cap)) if np.isfinite(max_angle) else cap
    theta = np.linspace(0.0, top, 65)[1:]
    rays = np.column_stack([np.sin(theta), np.zeros_like(theta), np.cos(theta)])
    lo = np.array([lens.bounds.get(n, (-np.inf, np.inf))[0] for n in lens.dist_names])
    hi = np.array([lens.bounds.get(n, (-np.inf, np.inf))[1] for n in lens.dist_names])
    x0 = np.clip(x0, lo, hi)
    if free_scale:
        x0, lo, hi = np.append(x0, 1.0), np.append(lo, 0.1), np.append(hi, 10.0)

    def res(x):
        d, c = (x[:-1], x[-1]) if free_scale else (x, 1.0)
        m, valid = lens.project(rays, d)
        return np.where(valid, c * np.nan_to_num(m[:, 0]) - theta, np.pi)

    fit = least_squares(res, x0, bounds=(lo, hi), method="trf", x_scale=1.0)
    best = fit.x if np.sum(res(fit.x) ** 2) <= np.sum(res(x0) ** 2) else x0
    return np.asarray(best[: lens.n_dist], dtype=np.float64)


@register
class UnifiedCamera(Model):
    """Unified camera model with one coefficient ``alpha`` in ``[0, 1]``."""

    name = "ucm"
    dist_names = ("alpha",)
    groups = {}
    description = "unified camera model (Mei / Kalibr omni), alpha in [0, 1], closed-form inverse"
    # alpha = 0.53 (xi = 1.13): the 640x480 image reaches 109 degrees off-axis at its corners;
    # the domain ends at 152 degrees, the unprojection at |m| = 4.08
    example = (160.0, 159.0, 321.3, 238.7, 0.2, 0.53)
    family = "ucm"
    formats = {"kalibr": "omni-none", "basalt": "ucm"}
    # alpha = 1/2 is the stereographic projection |m| = 2 tan(theta / 2), mrcal's
    format_aliases = {"mrcal": {"LENSMODEL_STEREOGRAPHIC": FormatAlias(FILE_CORE, {"alpha": 0.5})}}
    initialisation = "rays"
    start_free = ()  # the core first, from the equidistant fit of alpha; then alpha
    bounds = {"alpha": (0.0, 1.0)}

    def default_dist(self) -> np.ndarray:
        """``alpha = 0``: the pinhole camera."""
        return np.zeros(1)

    def initial_dist(self, max_angle: float) -> np.ndarray:
        """``alpha`` closest to the equidistant projection up to ``max_angle`` radians
        (:func:`equidistant_fit`; ``2/3`` matches it to third order at the axis)."""
        return equidistant_fit(self, max_angle, [2.0 / 3.0])

    def max_angle(self, dist) -> float:
        """End of the projection domain, radians off the axis: ``arccos(-w)``."""
        return float(np.arccos(-_w(float(self.check_dist(dist)[0]))))

    def _project_xyz(self, X, Y, Z, dist, jacobian):
        out = unified_project(X, Y, Z, float(dist[0]), 1.0, jacobian)
        if not jacobian:
            return out
        return out[:5] + (out[5][:, :1],)

    def unproject(self, m, dist):
        """Closed form (:func:`unified_unproject` with ``beta = 1``)."""
        dist = self.check_dist(dist)
        return unified_unproject(m, float(dist[0]), 1.0)

    # --- file formats ------------------------------------------------------------------
    def format_layout(self, fmt: str) -> tuple[str, ...]:
        """What format ``fmt`` lists: Kalibr's ``omni`` quantities ``(xi, fu, fv, pu, pv)``
        (not this model's parameters: :meth:`to_format` converts), else the parameters."""
        if fmt == "kalibr":
            return ("xi", "fu", "fv", "pu", "pv")
        return super().format_layout(fmt)

    def to_format(self, fmt: str, params) -> np.ndarray:
        """The values format ``fmt`` lists: Kalibr's ``omni`` ``[xi, fu, fv, pu, pv]``
        (:func:`to_omni`); other formats list the parameters themselves (Basalt's ``ucm`` is
        this ``alpha`` form)."""
        if fmt == "kalibr":
            return to_omni(params)
        return super().to_format(fmt, params)

    def from_format(self, fmt: str, values) -> np.ndarray:
        """Inverse of :meth:`to_format` (:func:`from_omni` for Kalibr)."""
        if fmt == "kalibr":
            return from_omni(values)
        return super().from_format(fmt, values)
