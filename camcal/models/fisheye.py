"""Kannala-Brandt equidistant fisheye, identical to ``cv2.fisheye.projectPoints``.

Kannala & Brandt, "A generic camera model and calibration method for conventional, wide-angle,
and fish-eye lenses", IEEE TPAMI 2006, eq. 6 with four terms::

    theta   = atan2(sqrt(X^2 + Y^2), Z)          angle off the optical axis
    theta_d = theta (1 + k1 theta^2 + k2 theta^4 + k3 theta^6 + k4 theta^8)
    m       = theta_d (X, Y) / sqrt(X^2 + Y^2)

For ``Z > 0`` this is OpenCV's ``theta = atan(r)``, ``r = |(X/Z, Y/Z)|``; using ``atan2`` keeps the
model valid beyond 90 degrees off-axis. OpenCV's fisheye skew ``alpha`` enters its ``K`` as
``K[0, 1] = alpha fx``, which is camcal's ``skew`` in the intrinsic core.

Domain: ``0 <= theta < theta_max`` where ``theta_max`` is the first angle at which
``d theta_d / d theta`` vanishes (the image radius stops growing and the map folds), capped at
``pi``. Points beyond it, the origin, and the ray straight behind the camera are invalid (NaN).
"""

from __future__ import annotations

import functools

import numpy as np

from camcal.models._solve import newton_monotone, smallest_positive_root
from camcal.models.base import Model, register

__all__ = ["Fisheye"]

# Below this off-axis ratio rho / Z the closed forms of the Jacobian cancel; their Taylor series
# (in t^2, t = rho / Z) are exact to double precision there.
_SMALL_T = 1e-2


@functools.lru_cache(maxsize=64)
def _max_angle(k1: float, k2: float, k3: float, k4: float) -> float:
    u = smallest_positive_root([1.0, 3.0 * k1, 5.0 * k2, 7.0 * k3, 9.0 * k4])
    return float(min(np.pi, np.sqrt(u)))


@register
class Fisheye(Model):
    """Kannala-Brandt / OpenCV fisheye with coefficients ``(k1, k2, k3, k4)``."""

    name = "fisheye"
    dist_names = ("k1", "k2", "k3", "k4")
    groups = {"radial": ("k1", "k2", "k3", "k4")}
    description = "Kannala-Brandt equidistant fisheye (cv2.fisheye), valid beyond 90 degrees"
    # fx = 190 px: the 640x480 image reaches 116 degrees off-axis at its corners
    example = (190.0, 189.0, 321.3, 238.7, 0.2, 0.03, -0.006, 0.0008, -0.0001)
    family = "fisheye"
    formats = {"opencv": "fisheye", "ros": "equidistant", "kalibr": "pinhole-equi",
               "colmap": "OPENCV_FISHEYE", "basalt": "kb4"}
    opencv_api = "fisheye"
    initialisation = "rays"
    start_free = ()  # the equidistant core first, then k1..k4

    @staticmethod
    def max_angle(dist: np.ndarray) -> float:
        """``theta_max``: end of the monotonic domain of ``theta_d(theta)``, at most ``pi``."""
        return _max_angle(*(float(v) for v in dist))

    def _project_xyz(self, X, Y, Z, dist, jacobian):
        k1, k2, k3, k4 = (float(v) for v in dist)
        rho2 = X * X + Y * Y
        n2 = rho2 + Z * Z
        rho = np.sqrt(rho2)
        theta = np.arctan2(rho, Z)
        valid = (theta < self.max_angle(dist)) & (n2 > 0)
        all_valid = bool(valid.all())
        if not all_valid:
            # Off-domain rows are computed at a harmless point and masked by the caller, so
            # no 0 * inf warning escapes.
            X, Y, Z = (np.where(valid, c, v) for c, v in ((X, 0.1), (Y, 0.1), (Z, 1.0)))
            rho2 = X * X + Y * Y
            n2 = rho2 + Z * Z
            rho = np.sqrt(rho2)
            theta = np.arctan2(rho, Z)
        th2 = theta * theta
        f = 1.0 + th2 * (k1 + th2 * (k2 + th2 * (k3 + th2 * k4)))  # theta_d / theta
        if rho.all():
            h = theta / rho
        else:
            # On the optical axis (rho = 0, Z > 0 here) theta / rho -> 1 / Z.
            pos = rho > 0
            h = np.where(pos, theta / np.where(pos, rho, 1.0), 1.0 / Z)
        g = f * h
        mx = g * X
        my = g * Y
        if not jacobian:
            return mx, my, valid, all_valid
        inv_n2 = 1.0 / n2
        zn = Z * inv_n2
        with np.errstate(divide="ignore", invalid="ignore"):
            # s = (1/rho) d h / d rho = (Z / n^2 - h) / rho^2, by series where it cancels
            s = zn - h
            s /= rho2
        small = rho < _SMALL_T * Z
        if small.any():
            t2 = rho2[small] / (Z[small] * Z[small])
            ser = -2 / 3 + t2 * (4 / 5 + t2 * (-6 / 7 + t2 * (8 / 9 - t2 * 10 / 11)))
            s[small] = ser / Z[small] ** 3
        ftheta = 2.0 * k1 + th2 * (4.0 * k2 + th2 * (6.0 * k3 + th2 * 8.0 * k4))  # f'(t) / t
        # A = (1/X) d g / d X = (1/Y) d g / d Y
        A = ftheta * h
        A *= h
        A *= zn
        s *= f
        A += s
        # d g / d Z = -theta_d'(theta) / n^2, theta_d' = f + t f'(t)
        gZ = ftheta * th2
        gZ += f
        gZ *= -inv_n2
        XA = X * A
        YA = Y * A
        j00 = X * XA
        j00 += g
        j11 = Y * YA
        j11 += g
        j01 = Y * XA  # = j10: the same array, callers only read it
        J = (j00, j01, X * gZ, j01, j11, Y * gZ)
        Jd = np.empty((2, 4) + X.shape)
        hX = h * X
        hY = h * Y
        q = th2
        for col in range(4):
            # d m / d k_i = theta^(2i) h (X, Y)
            np.multiply(q, hX, out=Jd[0, col])
            np.multiply(q, hY, out=Jd[1, col])
            if col < 3:
                q = q * th2
        return mx, my, valid, all_valid, J, Jd

    def unproject(self, m, dist):
        """Solve ``theta_d(theta) = |m|`` on ``[0, theta_max)`` by safeguarded Newton.

        Returns unit rays ``(sin theta m / |m|, cos theta)``; ``ok`` is False (ray NaN) where
        ``|m| >= theta_d(theta_max)`` (outside the image circle of the model) or the solver did
        not converge.
        """
        m = np.asarray(m, dtype=np.float64)
        dist = self.check_dist(dist)
        k1, k2, k3, k4 = dist
        shape = m.shape[:-1]
        mx = m[..., 0].reshape(-1)
        my = m[..., 1].reshape(-1)
        rd = np.hypot(mx, my)
        tmax = self.max_angle(dist)

        def theta_d(th, idx):
            t2 = th * th
            val = th * (1.0 + t2 * (k1 + t2 * (k2 + t2 * (k3 + t2 * k4))))
            der = 1.0 + t2 * (3.0 * k1 + t2 * (5.0 * k2 + t2 * (7.0 * k3 + t2 * 9.0 * k4)))
            return val, der

        # Outside the image circle of the model there is no angle to find.
        rd_max = theta_d(np.array([tmax]), None)[0][0]
        rd = np.where(rd < rd_max, rd, np.nan)
        theta, ok = newton_monotone(theta_d, rd, tmax, rd)
        ok &= theta < tmax
        sin_t = np.sin(theta)
        pos = rd > 0
        with np.errstate(divide="ignore", invalid="ignore"):
            k = np.where(pos, sin_t / np.where(pos, rd, 1.0), 0.0)
        rays = np.empty(shape + (3,))
        flat = rays.reshape(-1, 3)
        flat[:, 0] = k * mx
        flat[:, 1] = k * my
        flat[:, 2] = np.cos(theta)
        flat[~ok] = np.nan
        return rays, ok.reshape(shape)
