"""Double sphere camera model (Usenko, Demmel & Cremers, 3DV 2018), as Basalt and Kalibr (``ds``).

Usenko, Demmel & Cremers, "The double sphere camera model", 3DV 2018, eqs. 40-47::

    d1 = sqrt(X^2 + Y^2 + Z^2)
    k  = xi d1 + Z
    d2 = sqrt(X^2 + Y^2 + k^2)
    m  = (X, Y) / (alpha d2 + (1 - alpha) k)            -1 <= xi <= 1, 0 <= alpha <= 1

The point is projected onto a unit sphere, shifted by ``xi`` along the axis onto a second
sphere, then through the unified model with ``alpha`` (:mod:`camcal.models.ucm`). Domain
(eq. 43): ``Z > -w2 d1`` with ``w2 = (w1 + xi) / sqrt(2 w1 xi + xi^2 + 1)`` and ``w1 = alpha /
(1 - alpha)`` for ``alpha <= 0.5``, ``(1 - alpha) / alpha`` beyond. Unprojection is closed form
(eqs. 44-47), for ``alpha <= 0.5`` everywhere and otherwise for ``|m|^2 < 1 / (2 alpha - 1)``.

Kalibr's camchain stores ``ds-none`` intrinsics as ``[xi, alpha, fu, fv, pu, pv]``.
"""

from __future__ import annotations

import numpy as np

from camcal.models.base import Model, register
from camcal.models.ucm import _w, equidistant_fit

__all__ = ["DoubleSphere"]


def _w2(xi: float, alpha: float) -> float:
    w1 = _w(alpha)
    return (w1 + xi) / np.sqrt(2.0 * w1 * xi + xi * xi + 1.0)


@register
class DoubleSphere(Model):
    """Double sphere model with coefficients ``(xi, alpha)``."""

    name = "ds"
    dist_names = ("xi", "alpha")
    groups = {}
    description = "double sphere (Usenko 2018; Basalt/Kalibr ds), closed form both ways"
    # the 640x480 image reaches 112 degrees off-axis at its corners; the domain ends at
    # 150 degrees
    example = (190.0, 189.0, 321.3, 238.7, 0.2, 0.2, 0.55)
    family = "ds"
    formats = {"kalibr": "ds-none", "basalt": "ds"}
    initialisation = "rays"
    start_free = ()
    bounds = {"xi": (-1.0, 1.0), "alpha": (0.0, 1.0)}
    #: Kalibr's intrinsics order.
    kalibr_order = ("xi", "alpha", "fx", "fy", "cx", "cy")
    format_layouts = {"kalibr": kalibr_order}

    def default_dist(self) -> np.ndarray:
        """``xi = 0, alpha = 0``: the pinhole camera."""
        return np.zeros(2)

    def initial_dist(self, max_angle: float) -> np.ndarray:
        """``(xi, alpha)`` of the double sphere closest to the equidistant projection up to
        ``max_angle`` radians, with a free scale (:func:`camcal.models.ucm.equidistant_fit`),
        on the branch ``xi < 0`` of the fisheye lenses calibrated in the literature.

        The double sphere fits a given radial curve on two branches (for the equidistant one,
        ``xi ~ -0.2 .. -0.4, alpha ~ 0.55`` and ``xi ~ 0.8, alpha ~ 0.72``, the latter with a
        focal length 2.5x larger); refinement stays on the branch it starts on, so the start
        picks it. (At ``fx = fy`` the equidistant focal length the fit would be ``xi ~ 0``,
        the saddle between the branches.)
        """
        return equidistant_fit(self, max_angle, [-0.2, 0.57], free_scale=True)

    def max_angle(self, dist) -> float:
        """End of the projection domain, radians off the axis: ``arccos(-w2)``."""
        xi, alpha = (float(v) for v in self.check_dist(dist))
        return float(np.arccos(np.clip(-_w2(xi, alpha), -1.0, 1.0)))

    def _project_xyz(self, X, Y, Z, dist, jacobian):
        xi, alpha = (float(v) for v in dist)
        r2 = X * X + Y * Y
        d1 = np.sqrt(r2 + Z * Z)
        valid = Z > -_w2(xi, alpha) * d1
        all_valid = bool(valid.all())
        if not all_valid:
            # Off-domain rows are computed on the axis and masked by the caller.
            X, Y, Z = (np.where(valid, c, v) for c, v in ((X, 0.0), (Y, 0.0), (Z, 1.0)))
            r2 = X * X + Y * Y
            d1 = np.sqrt(r2 + Z * Z)
        k = xi * d1 + Z
        d2 = np.sqrt(r2 + k * k)
        n = alpha * d2 + (1.0 - alpha) * k
        inv_n = 1.0 / n
        mx = X * inv_n
        my = Y * inv_n
        if not jacobian:
            return mx, my, valid, all_valid
        inv_d1 = 1.0 / d1
        inv_d2 = 1.0 / d2
        # d k / d X = xi X / d1; d d2 / d X = X (1 + k xi / d1) / d2; likewise Y
        # d n / d X = X A,  A = alpha (1 + xi k / d1) / d2 + (1 - alpha) xi / d1
        A = (alpha * (1.0 + xi * k * inv_d1) * inv_d2 + (1.0 - alpha) * xi * inv_d1) * inv_n
        # d n / d Z = (xi Z / d1 + 1) (alpha k / d2 + 1 - alpha)
        c = alpha * k * inv_d2 + (1.0 - alpha)
        B = (xi * Z * inv_d1 + 1.0) * c * inv_n
        mxa = mx * A
        j00 = inv_n - X * mxa
        j01 = -Y * mxa
        j11 = inv_n - Y * (my * A)
        J = (j00, j01, -mx * B, j01, j11, -my * B)
        Jd = np.empty((2, 2) + X.shape)
        # d n / d xi = d1 (alpha k / d2 + 1 - alpha); d n / d alpha = d2 - k
        t = d1 * c * inv_n
        np.multiply(mx, -t, out=Jd[0, 0])
        np.multiply(my, -t, out=Jd[1, 0])
        t = (d2 - k) * inv_n
        np.multiply(mx, -t, out=Jd[0, 1])
        np.multiply(my, -t, out=Jd[1, 1])
        return mx, my, valid, all_valid, J, Jd

    def unproject(self, m, dist):
        """Closed form (Usenko et al. eqs. 44-47): the unified model's ray ``(mx, my, mz)``
        scaled onto the second sphere and shifted back by ``xi``."""
        xi, alpha = (float(v) for v in self.check_dist(dist))
        m = np.asarray(m, dtype=np.float64)
        mx, my = m[..., 0], m[..., 1]
        r2 = mx * mx + my * my
        q = 1.0 - (2.0 * alpha - 1.0) * r2
        ok = np.isfinite(r2) & (q > 0.0)
        r2 = np.where(ok, r2, 0.0)
        mz = (1.0 - alpha * alpha * r2) / (alpha * np.sqrt(np.where(ok, q, 1.0)) + 1.0 - alpha)
        mz2 = mz * mz
        s = mz2 + (1.0 - xi * xi) * r2
        ok &= s >= 0.0
        kk = (mz * xi + np.sqrt(np.where(ok, s, 0.0))) / (mz2 + r2)
        rays = np.stack([kk * mx, kk * my, kk * mz - xi], axis=-1)
        # on the unit sphere by construction; the division only removes rounding
        rays /= np.linalg.norm(np.where(ok[..., None], rays, 1.0), axis=-1, keepdims=True)
        rays[~ok] = np.nan
        return rays, ok

