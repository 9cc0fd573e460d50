"""mrcal's splined stereographic lens model, identical to ``mrcal.project``.

The model of ``LENSMODEL_SPLINED_STEREOGRAPHIC_order=O_Nx=NX_Ny=NY_fov_x_deg=F`` (mrcal,
``doc/splined-models.org`` and ``mrcal.c``), named ``splined:order=O:nx=NX:ny=NY:fov=F`` here.
A camera-frame point ``p`` is first projected stereographically::

    theta = angle of p off the optical axis
    u     = 2 tan(theta / 2) p_xy / |p_xy| = 2 p_xy / (|p| + p_z)

then corrected by two uniform B-spline surfaces of ``u`` and mapped through the core::

    m = u + delta_u(u)             (camcal's distorted normalised coordinates)
    q = (fx m_x + skew m_y + cx,  fy m_y + cy)

With ``delta_u = 0`` this is the stereographic projection. The surfaces are tensor-product
B-splines of degree ``order`` (2 or 3) on a fixed grid of ``nx`` x ``ny`` control points
("knots") in ``u``, evenly spaced by ``1 / segments_per_u`` in both directions::

    u_edge         = 2 tan(fov / 4)            (fov in radians: the edge at fov/2 off-axis)
    segments_per_u = (nx - 1 - extra) / (2 u_edge),   extra = 1 (order 2) or 2 (order 3)
    knot (iy, ix) at u = (ix - (nx - 1) / 2, iy - (ny - 1) / 2) / segments_per_u

so the horizontal field of view ``fov`` is covered by whole spline segments with the extra
control points the B-spline needs beyond it. A point is evaluated on the patch of
``(order + 1)^2`` control points around it; past the grid the nearest patch is used (its
polynomial is extrapolated: continuous, and quickly meaningless). The knot layout does not
depend on the image size; only :meth:`Splined.regularization` does (the principal point is
pulled to the image centre).

Parameters: the core ``(fx, fy, cx, cy, skew)`` and then the ``2 nx ny`` control-point values in
mrcal's order: knot rows ``iy = 0 .. ny-1`` (top to bottom), in each row ``ix = 0 .. nx-1`` (left
to right), and for each knot ``delta_u_x`` then ``delta_u_y``, named ``dux_{iy}_{ix}`` and
``duy_{iy}_{ix}``. Distortion coefficient ``2 (iy nx + ix) + c`` is knot ``(iy, ix)``, component
``c``. mrcal's intrinsics vector has no skew: ``mrcal = (fx, fy, cx, cy, *params[5:])`` and
``params = (fx, fy, cx, cy, 0, *mrcal[4:])``; the two give the same pixels exactly when
``skew = 0`` (a camera with skew has no mrcal equivalent).

Domain: every direction except straight behind the camera (``|p| + p_z > 0``), as mrcal projects
behind the camera; the origin and the backward axis are invalid (NaN). Unprojection inverts
``u + delta_u(u) = m`` by damped Newton and flags (NaN) where it fails, lands beyond a fold, or
lands outside the knot grid (:meth:`Splined.knot_extent`): there the projection depends on no
knot of its own, only on an edge patch's extrapolated polynomial, so no ray is claimed for such
a pixel (choose ``fov`` to cover the lens's horizontal field of view, as mrcal advises; a 4:3
image on the default 16 x 12 grid then stays inside it).

mrcal's documentation warns that the projection uncertainty of a splined model "wiggles" with
the knot layout (``doc/splined-models.org``, "Uncertainty wiggles"): between knots the model has
less freedom than on them, so a sigma map shows the grid. That is the model, not noise.
"""

from __future__ import annotations

import functools
import math
import re
from typing import ClassVar, NamedTuple

import numpy as np

from camcal.errors import InputError
from camcal.models._solve import newton_2d
from camcal.models.base import Model, get, names, register, register_configured

__all__ = [
    "CONFIG_KEYS", "DEFAULT", "Regularization", "SparseProjection", "Splined", "model",
    "parse_name",
]

#: The configuration keys, in the order the canonical name writes them.
CONFIG_KEYS: tuple[str, ...] = ("order", "nx", "ny", "fov")
#: The default configuration (mrcal's ``order=3_Nx=16_Ny=12_fov_x_deg=120``); ``names()`` lists it.
DEFAULT: dict[str, int] = {"order": 3, "nx": 16, "ny": 12, "fov": 120}

_FAMILY = "splined"
_GRAMMAR = (
    "write splined:order=O:nx=NX:ny=NY:fov=DEG with the keys order (spline degree, 2 or 3), "
    "nx and ny (control points across and down, at least order + 1), fov (horizontal field of "
    "view the knots span, whole degrees, 1..359), e.g. splined:order=3:nx=16:ny=12:fov=120"
)

# mrcal's regularisation constants (mrcal.c, optimizer_callback, "Regularization"): the
# regularisation should add about 0.5 % of the reprojection cost expected at 1 px rms, shared
# equally between the distortion and the principal-point terms, assuming knot values of about
# 0.2 and principal points about 500 px from the image centre; tangential knot components are
# penalised 10 times more strongly than radial ones.
_REG_SHARE = 0.005
_REG_TYPES = 2
_REG_KNOT = 0.2
_REG_CENTRE = 500.0
_REG_TANGENTIAL = 10.0


class SparseProjection(NamedTuple):
    """Projection with the distortion Jacobian in the knots' sparse form.

    Attributes
    ----------
    m : (..., 2) array
        Distorted normalised coordinates ``u + delta_u``; NaN outside the domain.
    valid : (...,) bool array
    J_p : (..., 2, 3) array
        ``d m / d p_cam``.
    knots : (..., K) int array
        The ``K = (order + 1)^2`` knots the point depends on, as flat knot numbers
        ``iy nx + ix`` (each knot once). Its ``delta_u_x`` is distortion coefficient ``2 k``
        (parameter ``5 + 2 k``), its ``delta_u_y`` coefficient ``2 k + 1``.
    weights : (..., K) array
        ``d m_x / d dux_k = d m_y / d duy_k = weight``; ``m_x`` does not depend on ``duy`` nor
        ``m_y`` on ``dux``. So the point's 2 x 2K block is ``weights`` (x) identity(2); in
        pixels ``d u / d dux_k = fx w``, ``d u / d duy_k = skew w``, ``d v / d duy_k = fy w``.
        Zero on invalid points (their ``knots`` are 0).
    """

    m: np.ndarray
    valid: np.ndarray
    J_p: np.ndarray
    knots: np.ndarray
    weights: np.ndarray

    def pixel_blocks(self, params: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """The knot part of ``d (u, v) / d params`` per point, as a solver stores it.

        Parameters
        ----------
        params : (P,) array
            The camera's full parameter vector (its core scales the weights).

        Returns
        -------
        cols : (..., 2K) int array
            Parameter indices: ``5 + 2 k`` and ``5 + 2 k + 1`` for each knot ``k``, interleaved.
        J : (..., 2, 2K) array
            ``d (u, v) / d params[cols]``: ``(fx w, skew w)`` in the ``u`` row, ``(0, fy w)``
            in the ``v`` row, per knot. Every other knot column of the point is zero.
        """
        fx, fy, skew = float(params[0]), float(params[1]), float(params[4])
        cols = np.empty(self.knots.shape[:-1] + (2 * self.knots.shape[-1],), dtype=np.intp)
        cols[..., 0::2] = 5 + 2 * self.knots
        cols[..., 1::2] = 6 + 2 * self.knots
        J = np.zeros(cols.shape[:-1] + (2,) + cols.shape[-1:])
        J[..., 0, 0::2] = fx * self.weights
        J[..., 0, 1::2] = skew * self.weights
        J[..., 1, 1::2] = fy * self.weights
        return cols, J


class Regularization(NamedTuple):
    """mrcal's regularisation terms of one camera, to append to the reprojection residuals.

    Attributes
    ----------
    residuals : (R,) array
        Per knot ``(iy, ix)`` in parameter order: the radial then the tangential component
        of ``delta_u`` (times their scales), then ``cx``'s and ``cy``'s offsets from the image
        centre (times theirs). Terms of parameters that are not free are left out.
    rows, cols, values : (nnz,) arrays
        The Jacobian ``d residuals / d params`` as coordinates (``cols`` index the full
        parameter vector, core included); constant, since every term is linear.
    scale_knots, scale_centre : float
        mrcal's ``scale_regularization_distortion`` and ``scale_regularization_centerpixel``
        (0 when that part is not free).
    """

    residuals: np.ndarray
    rows: np.ndarray
    cols: np.ndarray
    values: np.ndarray
    scale_knots: float
    scale_centre: float

    def jacobian(self, n_params: int) -> np.ndarray:
        """The Jacobian as a dense ``(R, n_params)`` array."""
        J = np.zeros((self.residuals.size, n_params))
        J[self.rows, self.cols] = self.values
        return J


class Splined(Model):
    """mrcal's splined stereographic model for one configuration (see the module docstring).

    Not registered itself: :func:`model` (or ``camcal.models.get("splined:...")``) returns
    the model of a configuration, a subclass made once per configuration.
    """

    order: ClassVar[int] = 0
    nx: ClassVar[int] = 0
    ny: ClassVar[int] = 0
    fov: ClassVar[int] = 0
    #: ``2 tan(fov / 4)``, the stereographic radius at half the field of view.
    u_edge: ClassVar[float] = 0.0
    segments_per_u: ClassVar[float] = 0.0
    #: mrcal's name of this configuration (``LENSMODEL_SPLINED_STEREOGRAPHIC_order=3_Nx=16...``),
    #: also its ``formats["mrcal"]``.
    mrcal_lensmodel: ClassVar[str] = ""
    # Each configuration is its own family: no configuration is a prefix of another.
    family = ""
    # mrcal's way: a lean model calibrated in full, the spline fitted to its projection, then
    # the knots refined with the core held, then everything
    initialisation = "seeded"
    seed_model = "opencv8"
    start_free = ()
    auto_select = False  # chosen by name: hundreds of parameters, regularised, staged
    knot_sparse = True  # a point touches the (order + 1)^2 knots of its patch only

    @classmethod
    def from_format_name(cls, fmt: str, name: str) -> str | None:
        """The camcal name of the configuration mrcal calls ``name``
        (``LENSMODEL_SPLINED_STEREOGRAPHIC_order=3_Nx=16_Ny=12_fov_x_deg=120``), or None."""
        m = _MRCAL_NAME.fullmatch(str(name)) if fmt == "mrcal" else None
        return None if m is None else _canonical(*(int(g) for g in m.groups()))

    # --- the knot layout -----------------------------------------------------------------

    @classmethod
    def knots(cls) -> tuple[np.ndarray, np.ndarray]:
        """Knot positions in ``u``: ``(ux (nx,), uy (ny,))``, as mrcal's
        ``knots_for_splined_models`` gives them."""
        return _knots(cls.nx, cls.ny, cls.segments_per_u)

    @classmethod
    def spline_domain(cls) -> tuple[float, float]:
        """Half-widths ``(ux_max, uy_max)`` of the region of ``u`` that the spline covers with
        its own patches (beyond it the edge patches are extrapolated); ``ux_max = u_edge``."""
        return _domain(cls.order, cls.nx, cls.ny, cls.segments_per_u)

    @classmethod
    def knot_extent(cls) -> tuple[float, float]:
        """Half-widths ``(ux_max, uy_max)`` of the knot grid (its outermost knots): the region
        of ``u`` the model is unprojected in. Beyond it a ray's projection depends on no knot
        of its own, only on an extrapolated edge polynomial."""
        ux, uy = cls.knots()
        return float(ux[-1]), float(uy[-1])

    def __repr__(self) -> str:
        return f"<lens model {self.name!r}: {self.n_params} parameters>"

    # --- the spline surface --------------------------------------------------------------

    def _patch(self, ux, uy):
        """Patch lookup: the knots and basis weights of each point (flat arrays ``(n,)``).

        Returns ``knots (K, n)`` int, ``Bx, dBx (o+1, n)``, ``By, dBy (o+1, n)`` where the
        weight of knot ``(b, a)`` of the patch is ``By[b] Bx[a]`` (``K = (o+1)^2``, row-major).
        ``dB`` are derivatives in knot-index units.
        """
        o = self.order
        ix = ux * self.segments_per_u + (self.nx - 1) / 2.0
        iy = uy * self.segments_per_u + (self.ny - 1) / 2.0
        # (fmax / fmin: a NaN or inf coordinate gets a valid patch and a NaN value, no warning)
        if o == 3:
            # mrcal: the segment [ix0, ix0 + 1] with 1 <= ix0 <= nx - 3 (clamped past the edge)
            ix0 = np.fmin(np.fmax(np.floor(ix), 1.0), self.nx - 3)
            iy0 = np.fmin(np.fmax(np.floor(iy), 1.0), self.ny - 3)
        else:
            # quadratic: centred on the nearest knot, 1 <= ix0 <= nx - 2
            ix0 = np.fmin(np.fmax(np.floor(ix + 0.5), 1.0), self.nx - 2)
            iy0 = np.fmin(np.fmax(np.floor(iy + 0.5), 1.0), self.ny - 2)
        Bx, dBx = _basis(ix - ix0, o)
        By, dBy = _basis(iy - iy0, o)
        first = (iy0.astype(np.intp) - 1) * self.nx + (ix0.astype(np.intp) - 1)
        knots = first + self._offsets[:, None]
        return knots, Bx, dBx, By, dBy

    @functools.cached_property
    def _offsets(self) -> np.ndarray:
        """Flat-knot offsets of a patch's ``(b, a)`` entries from its first knot."""
        k = np.arange(self.order + 1)
        return (k[:, None] * self.nx + k[None, :]).reshape(-1)

    def _delta(self, ux, uy, dist, derivatives: bool):
        """``delta_u(u)`` on flat arrays, optionally with ``d delta_u / d u`` and the patch."""
        cx = dist[0::2]
        cy = dist[1::2]
        knots, Bx, dBx, By, dBy = self._patch(ux, uy)
        o1 = self.order + 1
        n = ux.shape[0]
        Cx = cx[knots].reshape(o1, o1, n)  # [b, a, point]
        Cy = cy[knots].reshape(o1, o1, n)
        # Rows first (along x), then the column through them (along y), as mrcal does.
        Rx = np.einsum("an,ban->bn", Bx, Cx)
        Ry = np.einsum("an,ban->bn", Bx, Cy)
        dx = np.einsum("bn,bn->n", By, Rx)
        dy = np.einsum("bn,bn->n", By, Ry)
        if not derivatives:
            return dx, dy
        s = self.segments_per_u
        Sx = np.einsum("an,ban->bn", dBx, Cx)
        Sy = np.einsum("an,ban->bn", dBx, Cy)
        dxx = s * np.einsum("bn,bn->n", By, Sx)  # d delta_x / d u_x
        dyx = s * np.einsum("bn,bn->n", By, Sy)  # d delta_y / d u_x
        dxy = s * np.einsum("bn,bn->n", dBy, Rx)  # d delta_x / d u_y
        dyy = s * np.einsum("bn,bn->n", dBy, Ry)  # d delta_y / d u_y
        weights = (By[:, None, :] * Bx[None, :, :]).reshape(o1 * o1, n)
        return dx, dy, (dxx, dxy, dyx, dyy), knots, weights

    def delta_u(self, u: np.ndarray, dist: np.ndarray) -> np.ndarray:
        """The correction field ``delta_u`` at stereographic coordinates ``u (..., 2)``.

        Multiplied by ``(fx, fy)`` it is the lens picture's correction in pixels (mrcal's
        ``mrcal-show-splined-model-correction``). Returns ``(..., 2)``.
        """
        u = np.asarray(u, dtype=np.float64)
        dist = self.check_dist(dist)
        shape = u.shape[:-1]
        dx, dy = self._delta(u[..., 0].reshape(-1), u[..., 1].reshape(-1), dist, False)
        return np.stack([dx.reshape(shape), dy.reshape(shape)], axis=-1)

    def correction(self, params: np.ndarray, rays: np.ndarray) -> np.ndarray:
        """``delta_u`` at the rays' stereographic coordinates, in pixels (``fx, fy``; the
        skew's share of the x pixel included)."""
        p = np.asarray(rays, dtype=np.float64)
        u = 2.0 * p[..., :2] / (np.linalg.norm(p, axis=-1) + p[..., 2])[..., None]
        d = self.delta_u(u, np.asarray(params, dtype=np.float64)[5:])
        fx, fy, skew = float(params[0]), float(params[1]), float(params[4])
        return np.stack([fx * d[..., 0] + skew * d[..., 1], fy * d[..., 1]], axis=-1)

    # --- projection ----------------------------------------------------------------------

    def _stereographic(self, X, Y, Z, jacobian: bool):
        """``u`` of flat points, ``valid`` and, with ``jacobian``, ``d u / d p`` (six arrays)."""
        rho2 = X * X + Y * Y
        mag = np.sqrt(rho2 + Z * Z)
        # |p| + z, without the cancellation behind the camera: |p| + z = rho^2 / (|p| - z).
        if Z.min(initial=0.0) >= 0:
            den = mag + Z
        else:
            with np.errstate(divide="ignore", invalid="ignore"):
                den = np.where(Z >= 0, mag + Z, rho2 / (mag - Z))
        valid = den > 0
        all_valid = bool(valid.all())
        if not all_valid:
            # Off-domain rows are computed on the axis and masked by the caller.
            X, Y, Z = (np.where(valid, c, v) for c, v in ((X, 0.0), (Y, 0.0), (Z, 1.0)))
            mag = np.where(valid, mag, 1.0)
            den = np.where(valid, den, 2.0)
        scale = 2.0 / den
        ux = X * scale
        uy = Y * scale
        if not jacobian:
            return ux, uy, valid, all_valid, None
        # d scale / d p = A e_z + B p, A = -scale^2 / 2, B = A / |p| (mrcal's derivation)
        A = -0.5 * scale * scale
        B = A / mag
        BX, BY = B * X, B * Y
        BZA = B * Z + A
        du = (X * BX + scale, X * BY, X * BZA, Y * BX, Y * BY + scale, Y * BZA)
        return ux, uy, valid, all_valid, du

    def _project_core(self, X, Y, Z, dist, jacobian: bool):
        ux, uy, valid, all_valid, du = self._stereographic(X, Y, Z, jacobian)
        if not jacobian:
            dx, dy = self._delta(ux, uy, dist, False)
            return ux + dx, uy + dy, valid, all_valid
        dx, dy, (dxx, dxy, dyx, dyy), knots, weights = self._delta(ux, uy, dist, True)
        # d m / d p = (I + d delta / d u) d u / d p
        u00, u01, u02, u10, u11, u12 = du
        gxx = 1.0 + dxx
        gyy = 1.0 + dyy
        Jp = (gxx * u00 + dxy * u10, gxx * u01 + dxy * u11, gxx * u02 + dxy * u12,
              dyx * u00 + gyy * u10, dyx * u01 + gyy * u11, dyx * u02 + gyy * u12)
        return ux + dx, uy + dy, valid, all_valid, Jp, knots, weights

    def _project_xyz(self, X, Y, Z, dist, jacobian):
        out = self._project_core(X, Y, Z, dist, jacobian)
        if not jacobian:
            return out
        mx, my, valid, all_valid, Jp, knots, weights = out
        n = X.shape[0]
        # The dense fallback of the generic API: (2, D, n), two non-zero rows per knot.
        Jd = np.zeros((2, self.n_dist, n))
        cols = np.arange(n)
        Jd[0, 2 * knots, cols] = weights
        Jd[1, 2 * knots + 1, cols] = weights
        return mx, my, valid, all_valid, Jp, Jd

    def _project_sparse_xyz(self, X, Y, Z, dist):
        """Component kernel of :meth:`project_sparse` on flat ``(n,)`` arrays (the solver's hot
        path). Returns ``(mx, my, valid, all_valid, J_p, knots (K, n), weights (K, n))`` with
        ``J_p`` the six entries of ``d m / d p`` as in :meth:`Model._project_xyz`; invalid
        rows hold anything (callers mask them)."""
        return self._project_core(X, Y, Z, dist, True)

    def project_sparse(self, p_cam: np.ndarray, dist: np.ndarray) -> SparseProjection:
        """:meth:`project` with the distortion Jacobian in the knots' sparse form.

        Parameters
        ----------
        p_cam : (..., 3) array
            Points in the camera frame.
        dist : (D,) array
            Knot values, ``D = 2 nx ny``.

        Returns
        -------
        SparseProjection
            ``m``, ``valid``, ``J_p`` as :meth:`project` gives them, and per point the
            ``(order + 1)^2`` knots it depends on with their weights. Invalid points have NaN
            ``m`` and ``J_p``, knot 0 and weight 0.
        """
        p = np.asarray(p_cam, dtype=np.float64)
        shape = p.shape[:-1]
        dist = self.check_dist(dist)
        X, Y, Z = (p[..., i].reshape(-1) for i in range(3))
        mx, my, valid, all_valid, Jp, knots, weights = self._project_sparse_xyz(X, Y, Z, dist)
        m = np.stack([mx, my], axis=-1)
        J_p = np.stack(Jp, axis=-1).reshape(-1, 2, 3)
        knots = np.ascontiguousarray(knots.T)
        weights = np.ascontiguousarray(weights.T)
        if not all_valid:
            m[~valid] = np.nan
            J_p[~valid] = np.nan
            knots[~valid] = 0
            weights[~valid] = 0.0
        K = knots.shape[-1]
        return SparseProjection(m.reshape(shape + (2,)), valid.reshape(shape),
                                J_p.reshape(shape + (2, 3)), knots.reshape(shape + (K,)),
                                weights.reshape(shape + (K,)))

    # --- unprojection --------------------------------------------------------------------

    def unproject(self, m, dist):
        """Solve ``u + delta_u(u) = m`` by damped Newton from ``u = m``, then invert the
        stereographic projection: ``ray ~ (u_x, u_y, 1 - |u|^2 / 4)``.

        ``ok`` is False (ray NaN) where the iteration did not converge or converged beyond a
        fold of the correction (``det(I + d delta_u / d u) <= 0``).
        """
        m = np.asarray(m, dtype=np.float64)
        dist = self.check_dist(dist)
        shape = m.shape[:-1]
        tx = m[..., 0].reshape(-1)
        ty = m[..., 1].reshape(-1)

        def fun(x, y):
            dx, dy, (dxx, dxy, dyx, dyy), _, _ = self._delta(x, y, dist, True)
            return x + dx, y + dy, 1.0 + dxx, dxy, dyx, 1.0 + dyy

        ux, uy, ok = newton_2d(fun, tx, ty, tx, ty)
        ok &= self._on_inner_branch(ux, uy, dist)
        rays = np.empty(shape + (3,))
        flat = rays.reshape(-1, 3)
        flat[:, 0] = ux
        flat[:, 1] = uy
        flat[:, 2] = 1.0 - 0.25 * (ux * ux + uy * uy)
        flat /= np.linalg.norm(flat, axis=-1, keepdims=True)
        flat[~ok] = np.nan
        return rays, ok.reshape(shape)

    def _on_inner_branch(self, ux, uy, dist) -> np.ndarray:
        """False where a solution ``u`` beyond the spline's domain is not reached from the
        centre along its meridian with the image radius growing.

        Past its knots the spline extrapolates a polynomial, which can fold back (a barrel
        lens's edge patch turns the radius down and then up again, wrapping the image round):
        a Newton solution there maps back to its pixel exactly but is the wrong ray. The
        meridian of the ray is the segment from 0 to ``u`` (the stereographic projection keeps
        the azimuth), so it is sampled (every quarter knot spacing, 8 to 64 samples) and the
        image radius must grow along it, ``m . (I + d delta_u / d u) u_hat > 0``: the radial
        test that :mod:`camcal.validity` asks of every valid pixel, here of every ray on the
        way out. Inside the domain a calibrated spline does not fold and nothing is sampled.
        """
        ex_x, ex_y = self.knot_extent()
        with np.errstate(invalid="ignore"):
            ok = (np.abs(ux) <= ex_x) & (np.abs(uy) <= ex_y)
        ax, ay = self.spline_domain()
        with np.errstate(invalid="ignore"):
            out = np.flatnonzero(ok & ((np.abs(ux) > ax) | (np.abs(uy) > ay)))
        if out.size == 0:
            return ok
        sx, sy = ux[out], uy[out]
        r = np.hypot(sx, sy)
        ex, ey = sx / r, sy / r
        # Each point's own samples (its result must not depend on the rest of the batch);
        # the shorter segments repeat their last sample, the solution itself.
        n_i = np.clip(np.ceil(4 * self.segments_per_u * r), 8, 64)
        n_s = int(n_i.max())
        t = np.minimum(np.arange(1, n_s + 1)[:, None], n_i) / n_i
        px, py = (t * sx).reshape(-1), (t * sy).reshape(-1)
        dx, dy, (dxx, dxy, dyx, dyy), _, _ = self._delta(px, py, dist, True)
        # d m / d t along the meridian, projected on m: d|m|/dt (times |m|)
        mx, my = px + dx, py + dy
        tx = ((1.0 + dxx).reshape(n_s, -1) * ex + dxy.reshape(n_s, -1) * ey)
        ty = (dyx.reshape(n_s, -1) * ex + (1.0 + dyy).reshape(n_s, -1) * ey)
        radial = mx.reshape(n_s, -1) * tx + my.reshape(n_s, -1) * ty
        ok[out] = np.all(radial > 0, axis=0)
        return ok

    # --- seeding -------------------------------------------------------------------------

    def first_stage(self, free) -> tuple[str, ...] | None:
        """The knots alone, the core held at the seed's (mrcal's "core held, spline freed")."""
        knots = tuple(n for n in free if n in self.dist_names)
        return knots if knots and len(knots) < len(tuple(free)) else None

    def seed_from(self, camera, grid: tuple[int, int] = (48, 36)) -> np.ndarray:
        """Parameters reproducing ``camera``'s projection: its ``K`` as the core (skew
        included) and the knots fitted (:meth:`fit_knots`) to its rays over the image (a
        ``grid`` of pixels that it unprojects).

        Raises
        ------
        InputError
            The camera has no image size, or unprojects too few of the pixels.
        """
        from camcal.grid import image_grid

        if camera.image_size is None:
            raise InputError("seeding a splined model needs the seed camera's image size")
        px = image_grid(camera.image_size, grid).reshape(-1, 2)
        rays, ok = camera.unproject(px, return_ok=True)
        if np.count_nonzero(ok) < 16:
            raise InputError(f"the seed camera ({camera.model}) unprojects only "
                             f"{np.count_nonzero(ok)} of {px.shape[0]} pixels: no spline can "
                             "be fitted to it")
        K = camera.K
        core = np.array([K[0, 0], K[1, 1], K[0, 2], K[1, 2], K[0, 1]])
        rays = rays[ok]
        m = np.empty((rays.shape[0], 2))
        m[:, 1] = (px[ok, 1] - core[3]) / core[1]
        m[:, 0] = (px[ok, 0] - core[2] - core[4] * m[:, 1]) / core[0]
        u = 2.0 * rays[:, :2] / (np.linalg.norm(rays, axis=1) + rays[:, 2])[:, None]
        return np.concatenate([core, self.fit_knots(u, m)])

    def fit_knots(self, u: np.ndarray, m: np.ndarray, ridge: float = 1e-9) -> np.ndarray:
        """Knot values whose model maps the stereographic coordinates ``u`` closest to ``m``.

        Linear least squares: ``m = u + delta_u(u)`` is linear in the knots. ``ridge``
        (relative to the normal matrix's largest diagonal entry) keeps knots no sample reaches
        at 0. Used to seed the model from another lens (mrcal fits its splined model after a
        lean one) and by :meth:`initial_dist`.

        Parameters
        ----------
        u, m : (n, 2) arrays
            Samples of the map to reproduce.

        Returns
        -------
        dist : (2 nx ny,) array
        """
        u = np.asarray(u, dtype=np.float64).reshape(-1, 2)
        target = np.asarray(m, dtype=np.float64).reshape(-1, 2) - u
        knots, Bx, _, By, _ = self._patch(u[:, 0], u[:, 1])
        o1 = self.order + 1
        w = (By[:, None, :] * Bx[None, :, :]).reshape(o1 * o1, -1)
        nk = self.nx * self.ny
        # Normal equations accumulated sample by sample (each touches K knots), never the
        # dense samples x knots design matrix.
        pair = (knots[:, None, :] * nk + knots[None, :, :]).reshape(-1)
        N = np.bincount(pair, (w[:, None, :] * w[None, :, :]).reshape(-1), nk * nk)
        N = N.reshape(nk, nk)
        N[np.diag_indices(nk)] += ridge * max(float(N.diagonal().max()), 1.0)
        rhs = np.stack([np.bincount(knots.reshape(-1), (w * t).reshape(-1), nk)
                        for t in target.T], axis=-1)
        c = np.linalg.solve(N, rhs)  # (nk, 2): x and y components
        return c.reshape(-1)

    def initial_dist(self, max_angle: float) -> np.ndarray:
        """Knots approximating the equidistant projection ``|m| = theta`` up to ``max_angle``
        (the start of the ``"rays"`` initialisation), fitted over the spline's domain."""
        ux_max, uy_max = self.spline_domain()
        r_max = 2.0 * math.tan(min(float(max_angle), 0.99 * math.pi) / 2.0)
        g = np.linspace(-1.0, 1.0, 4 * max(self.nx, self.ny))
        uu = np.stack(np.meshgrid(g * ux_max, g * uy_max), axis=-1).reshape(-1, 2)
        r = np.hypot(uu[:, 0], uu[:, 1])
        uu = uu[r <= max(r_max, 1e-3)]
        r = np.hypot(uu[:, 0], uu[:, 1])
        with np.errstate(divide="ignore", invalid="ignore"):
            k = np.where(r > 0, 2.0 * np.arctan(0.5 * r) / r, 1.0)
        return self.fit_knots(uu, uu * k[:, None])

    # --- regularisation ------------------------------------------------------------------

    def regularization(self, params, image_size, n_measurements, *, free_core: bool = True,
                       free_knots: bool = True, n_cameras: int = 1) -> Regularization:
        """mrcal's regularisation of this camera: residuals and their (constant) Jacobian.

        As mrcal's optimiser adds them (``mrcal.c``, ``optimizer_callback``, 2.4-2.5): for
        each knot the component of ``delta_u`` along the direction from the grid centre to
        the knot (radial) and across it (tangential, 10 times stronger; the centre knot of an
        odd grid has neither direction and is penalised isotropically along x and y), then
        ``cx - (W - 1) / 2`` and ``cy - (H - 1) / 2``. The scales make the regularisation
        about 0.5 % of the cost of ``n_measurements`` residuals at 1 px::

            scale_knots  = sqrt(N 0.005 / 2 / (C 2 nx ny 0.2^2))
            scale_centre = sqrt(N 0.005 / 2 / (C 2 500^2))

        with ``N = n_measurements`` and ``C = n_cameras``. A part that is not free has no
        terms (and scale 0), as in mrcal.

        Parameters
        ----------
        params : (P,) array
            The full parameter vector, core included.
        image_size : (width, height)
            Pixels; the principal point is pulled to ``((W - 1) / 2, (H - 1) / 2)``.
        n_measurements : int
            Number of non-regularisation residuals of the whole problem (2 per observed
            point, outliers included, as mrcal counts them).
        free_core, free_knots : bool
            Whether the core's ``cx, cy`` / the knots are optimised (mrcal's
            ``do_optimize_intrinsics_core`` / ``_distortions``).
        n_cameras : int
            Cameras of the problem sharing this model (mrcal's ``Ncameras_intrinsics``).

        Returns
        -------
        Regularization

        Raises
        ------
        InputError
            Bad ``image_size``, ``n_measurements`` or parameter count.
        """
        params = np.asarray(params, dtype=np.float64).reshape(-1)
        if params.size != self.n_params:
            raise InputError(f"model {self.name!r} takes {self.n_params} parameters, "
                             f"got {params.size}")
        try:
            W, H = (int(v) for v in image_size)
        except (TypeError, ValueError):
            raise InputError(f"image_size must be (width, height), got {image_size!r}") from None
        if W <= 0 or H <= 0 or int(n_measurements) <= 0 or int(n_cameras) <= 0:
            raise InputError(
                f"regularization needs a positive image size, measurement count and camera "
                f"count, got {image_size!r}, {n_measurements!r}, {n_cameras!r}")
        expected = float(n_measurements)  # 1 px per residual
        C = int(n_cameras)
        res, rows, cols, vals = [], [], [], []
        s_k = s_c = 0.0
        if free_knots:
            s_k = math.sqrt(expected * _REG_SHARE / _REG_TYPES / (C * self.n_dist * _REG_KNOT**2))
            nr, cl, vl = self._knot_terms(s_k)
            d = params[5:]
            res.append(np.einsum("rk,rk->r", vl.reshape(-1, 2), d[cl.reshape(-1, 2) - 5]))
            rows.append(nr)
            cols.append(cl)
            vals.append(vl)
        if free_core:
            s_c = math.sqrt(expected * _REG_SHARE / _REG_TYPES / (C * 2 * _REG_CENTRE**2))
            r0 = sum(r.size for r in res)
            res.append(s_c * (params[2:4] - 0.5 * (np.array([W, H], dtype=np.float64) - 1.0)))
            rows.append(np.array([r0, r0 + 1]))
            cols.append(np.array([2, 3]))
            vals.append(np.array([s_c, s_c]))
        if not res:
            empty = np.zeros(0)
            return Regularization(empty, empty.astype(np.intp), empty.astype(np.intp), empty,
                                  0.0, 0.0)
        return Regularization(np.concatenate(res), np.concatenate(rows), np.concatenate(cols),
                              np.concatenate(vals), s_k, s_c)

    def _knot_terms(self, scale: float):
        """Rows, parameter columns and values of the knot terms (two per knot, two entries
        each), in mrcal's order."""
        iy, ix = np.divmod(np.arange(self.nx * self.ny), self.nx)
        ex = (2 * ix - self.nx + 1).astype(np.float64)
        ey = (2 * iy - self.ny + 1).astype(np.float64)
        centre = (ex == 0) & (ey == 0)
        mag = np.hypot(ex, ey)
        mag[centre] = 1.0
        ex /= mag
        ey /= mag
        ex[centre] = 1.0  # mrcal: direction (1, 0), no tangential boost
        st = np.where(centre, scale, _REG_TANGENTIAL * scale)
        k = np.arange(ix.size)
        rows = np.stack([2 * k, 2 * k, 2 * k + 1, 2 * k + 1], axis=-1).reshape(-1)
        cx, cy = 5 + 2 * k, 6 + 2 * k
        cols = np.stack([cx, cy, cx, cy], axis=-1).reshape(-1)
        vals = np.stack([scale * ex, scale * ey, st * ey, -st * ex], axis=-1).reshape(-1)
        return rows, cols, vals


def _basis(t: np.ndarray, order: int):
    """Uniform B-spline basis on the local coordinate ``t`` and its derivative, ``(o+1, n)``.

    Cubic: ``t`` in [0, 1] between the 2nd and 3rd control points; quadratic: ``t`` in
    [-1/2, 1/2] around the middle one (mrcal's ``sample_bspline_surface_*``).
    """
    if order == 3:
        t2 = t * t
        t3 = t2 * t
        B = np.stack([(-t3 + 3 * t2 - 3 * t + 1) / 6, (3 * t3 / 2 - 3 * t2 + 2) / 3,
                      (-3 * t3 + 3 * t2 + 3 * t + 1) / 6, t3 / 6])
        dB = np.stack([-t2 / 2 + t - 0.5, 3 * t2 / 2 - 2 * t, -3 * t2 / 2 + t + 0.5, t2 / 2])
        return B, dB
    t2 = t * t
    B = np.stack([(4 * t2 - 4 * t + 1) / 8, (3 - 4 * t2) / 4, (4 * t2 + 4 * t + 1) / 8])
    dB = np.stack([t - 0.5, -2.0 * t, t + 0.5])
    return B, dB


def _canonical(order: int, nx: int, ny: int, fov: int) -> str:
    return f"{_FAMILY}:order={order}:nx={nx}:ny={ny}:fov={fov}"


def parse_name(name: str) -> dict[str, int]:
    """The configuration of a splined model name: ``{"order", "nx", "ny", "fov"}``.

    Keys may come in any order, each once; values are whole numbers.

    Raises
    ------
    InputError
        A missing, unknown, repeated or invalid key; the message lists the valid keys.
    """
    text = str(name).strip().lower()
    family, _, rest = text.partition(":")
    if family != _FAMILY:
        raise InputError(f"{name!r} is not a splined model name; {_GRAMMAR}")
    if not rest:
        raise InputError(f"model 'splined' needs its configuration; {_GRAMMAR}")
    cfg: dict[str, int] = {}
    for item in rest.split(":"):
        key, eq, value = item.partition("=")
        if key not in CONFIG_KEYS:
            raise InputError(f"unknown key {key!r} in splined model name {name!r}; {_GRAMMAR}")
        if key in cfg:
            raise InputError(f"key {key!r} given twice in splined model name {name!r}")
        try:
            if not eq or not value.strip().isdigit():
                raise ValueError
            cfg[key] = int(value)
        except ValueError:
            raise InputError(f"{key}={value!r} in {name!r} is not a whole number; "
                             f"{_GRAMMAR}") from None
    missing = [k for k in CONFIG_KEYS if k not in cfg]
    if missing:
        raise InputError(f"splined model name {name!r} lacks {', '.join(missing)}; {_GRAMMAR}")
    _check_config(**cfg, name=name)
    return cfg


def _check_config(order: int, nx: int, ny: int, fov: int, name=None) -> None:
    what = f" in {name!r}" if name else ""
    if order not in (2, 3):
        raise InputError(f"order={order}{what}: mrcal's splines are of order 2 or 3; {_GRAMMAR}")
    if min(nx, ny) < order + 1:
        raise InputError(f"nx={nx}, ny={ny}{what}: an order-{order} spline needs at least "
                         f"{order + 1} control points each way; {_GRAMMAR}")
    if nx > 10000 or ny > 10000:
        raise InputError(f"nx={nx}, ny={ny}{what}: at most 10000 control points each way")
    if not 0 < fov < 360:
        raise InputError(f"fov={fov}{what}: the field of view must be 1..359 degrees; {_GRAMMAR}")


def _knots(nx: int, ny: int, spu: float) -> tuple[np.ndarray, np.ndarray]:
    return ((np.arange(nx) - (nx - 1) / 2.0) / spu, (np.arange(ny) - (ny - 1) / 2.0) / spu)


def _domain(order: int, nx: int, ny: int, spu: float) -> tuple[float, float]:
    extra = order - 1  # control points past the last whole segment on each side, both sides
    return (nx - 1 - extra) / 2.0 / spu, (ny - 1 - extra) / 2.0 / spu


def _example(order: int, nx: int, ny: int, spu: float) -> tuple[float, ...]:
    """A plausible, strongly distorting camera of this configuration on a 640x480 image:
    the image fills most of the spline's domain; the knots hold a barrel and a non-radial
    field, both odd in ``u`` so that the optical axis still lands on ``(cx, cy)``."""
    ux_max, uy_max = _domain(order, nx, ny, spu)
    # the image's edges at 87 % of the spline's domain across (its rows then reach a little
    # past the domain's top and bottom, as a 4:3 image does on mrcal's 16 x 12 default grid)
    f = 1.15 * min(319.5 / ux_max, 239.5 / uy_max)
    gx, gy = np.meshgrid(*_knots(nx, ny, spu))
    r2 = gx * gx + gy * gy
    # about -7 % of the radius at the domain's horizontal edge
    k1, q = -0.07 / ux_max**2, 0.02 / ux_max**2
    dx = k1 * r2 * gx + q * gx * gy * gy
    dy = k1 * r2 * gy - q * gy * gx * gx
    knots = np.stack([dx, dy], axis=-1).reshape(-1)
    return (f, 0.998 * f, 321.3, 238.7, 0.0, *(round(float(v), 12) for v in knots))


def _mrcal_name(order: int, nx: int, ny: int, fov: int) -> str:
    return f"LENSMODEL_SPLINED_STEREOGRAPHIC_order={order}_Nx={nx}_Ny={ny}_fov_x_deg={fov}"


_MRCAL_NAME = re.compile(r"LENSMODEL_SPLINED_STEREOGRAPHIC_order=(\d+)_Nx=(\d+)_Ny=(\d+)"
                         r"_fov_x_deg=(\d+)")


def _make(order: int, nx: int, ny: int, fov: int) -> type[Splined]:
    u_edge = 2.0 * math.tan(math.radians(fov) / 4.0)
    extra = 1 if order == 2 else 2  # mrcal's NextraIntervals
    spu = (nx - 1 - extra) / (2.0 * u_edge)
    dist_names = tuple(f"du{c}_{iy}_{ix}" for iy in range(ny) for ix in range(nx) for c in "xy")
    name = _canonical(order, nx, ny, fov)
    ns = {
        "order": order, "nx": nx, "ny": ny, "fov": fov, "u_edge": u_edge, "segments_per_u": spu,
        "name": name,
        "dist_names": dist_names,
        "groups": {"spline": dist_names, "spline_x": dist_names[0::2],
                   "spline_y": dist_names[1::2]},
        "description": (f"mrcal's splined stereographic model, order-{order} B-spline "
                        f"corrections on {nx} x {ny} knots spanning {fov} degrees across"),
        "example": _example(order, nx, ny, spu),
        "mrcal_lensmodel": _mrcal_name(order, nx, ny, fov),
        "formats": {"mrcal": _mrcal_name(order, nx, ny, fov)},
        "__module__": __name__,
        "__doc__": f"The splined model ``{name}`` (see :class:`Splined`).",
    }
    return type(f"Splined_order{order}_{nx}x{ny}_fov{fov}", (Splined,), ns)


@functools.cache
def _configured(order: int, nx: int, ny: int, fov: int) -> Splined:
    name = _canonical(order, nx, ny, fov)
    if name in names():
        return get(name)
    return _make(order, nx, ny, fov)()


def model(order: int = 3, nx: int = 16, ny: int = 12, fov: int = 120) -> Splined:
    """The splined model of one configuration (made once, then the same object).

    Parameters
    ----------
    order : 2 or 3
        Degree of the B-spline.
    nx, ny : int
        Control points across and down (at least ``order + 1``).
    fov : int
        Horizontal field of view spanned by the knots, whole degrees (mrcal's ``fov_x_deg``).

    Raises
    ------
    InputError
        An invalid configuration (the message lists the keys and their ranges).
    """
    vals = []
    for key, v in zip(CONFIG_KEYS, (order, nx, ny, fov), strict=True):
        if isinstance(v, bool) or not float(v).is_integer():
            raise InputError(f"{key}={v!r} is not a whole number; {_GRAMMAR}")
        vals.append(int(v))
    _check_config(*vals)
    return _configured(*vals)


def _from_name(name: str) -> Splined:
    cfg = parse_name(name)
    return _configured(*(cfg[k] for k in CONFIG_KEYS))


register(_make(**DEFAULT))
register_configured(_FAMILY, _from_name)
