"""OpenCV's Brown-Conrady family: ``opencv4``, ``opencv5``, ``opencv8``, ``opencv12``, ``opencv14``.

One class, :class:`OpenCVModel`, declares the distortion of ``cv2.projectPoints`` with all
fourteen coefficients ``(k1, k2, p1, p2, k3, k4, k5, k6, s1, s2, s3, s4, tau_x, tau_y)``; the
five registered models are that class truncated to its first 4, 5, 8, 12 or 14 coefficients,
exactly as OpenCV interprets a shorter ``distCoeffs`` vector (missing coefficients are zero).

With ``r^2 = x^2 + y^2`` (Brown 1966, Conrady 1919; rational terms after Claus & Fitzgibbon
2005; thin prism after Weng, Cohen & Herniou 1992, eq. 8)::

    c   = (1 + k1 r^2 + k2 r^4 + k3 r^6) / (1 + k4 r^2 + k5 r^4 + k6 r^6)
    x'' = x c + 2 p1 x y + p2 (r^2 + 2 x^2) + s1 r^2 + s2 r^4
    y'' = y c + p1 (r^2 + 2 y^2) + 2 p2 x y + s3 r^2 + s4 r^4

followed by the tilted-sensor homography of ``cv::computeTiltProjectionMatrix`` (Scheimpflug
tilt by ``tau_x`` about the x axis and ``tau_y`` about the y axis):
``(a, b, w)^T = T (x'', y'', 1)^T`` and ``m = (a / w, b / w)``. The sensor skew lives in the
intrinsic core (``cv2.projectPoints`` ignores ``K[0, 1]``; camcal applies it in
:func:`camcal.camera.apply_intrinsics`).
"""

from __future__ import annotations

import functools
from typing import ClassVar

import numpy as np

from camcal.models._solve import smallest_positive_root
from camcal.models.base import FILE_CORE, FormatAlias, PerspectiveModel, register

__all__ = ["OpenCVModel", "tilt_matrix"]

ALL_NAMES: tuple[str, ...] = (
    "k1", "k2", "p1", "p2", "k3", "k4", "k5", "k6", "s1", "s2", "s3", "s4", "tau_x", "tau_y",
)
_GROUPS: dict[str, tuple[str, ...]] = {
    "radial": ("k1", "k2", "k3", "k4", "k5", "k6"),
    "tangential": ("p1", "p2"),
    "rational": ("k4", "k5", "k6"),
    "thin_prism": ("s1", "s2", "s3", "s4"),
    "tilt": ("tau_x", "tau_y"),
}


def tilt_matrix(tau_x: float, tau_y: float, derivatives: bool = False):
    """The tilted-sensor homography ``T`` of ``cv::computeTiltProjectionMatrix``.

    ``T = P_z(R) R`` with ``R = R_y(tau_y) R_x(tau_x)`` and ``P_z`` the projection back onto the
    plane ``z = 1`` along the tilted optical axis (Louhichi et al. 2007 / OpenCV docs,
    "Scheimpflug" model).

    Parameters
    ----------
    tau_x, tau_y : float
        Tilt angles, radians.
    derivatives : bool
        Also return ``dT/dtau_x`` and ``dT/dtau_y``.

    Returns
    -------
    T : (3, 3) array
    dT_dx, dT_dy : (3, 3) arrays, only when ``derivatives``
    """
    cx, sx = np.cos(tau_x), np.sin(tau_x)
    cy, sy = np.cos(tau_y), np.sin(tau_y)
    Rx = np.array([[1.0, 0.0, 0.0], [0.0, cx, sx], [0.0, -sx, cx]])
    Ry = np.array([[cy, 0.0, -sy], [0.0, 1.0, 0.0], [sy, 0.0, cy]])
    R = Ry @ Rx

    def proj(Rm):
        return np.array(
            [[Rm[2, 2], 0.0, -Rm[0, 2]], [0.0, Rm[2, 2], -Rm[1, 2]], [0.0, 0.0, 0.0]]
        )

    P = proj(R)
    P[2, 2] = 1.0
    T = P @ R
    if not derivatives:
        return T
    dRx = np.array([[0.0, 0.0, 0.0], [0.0, -sx, cx], [0.0, -cx, -sx]])
    dRy = np.array([[-sy, 0.0, -cy], [0.0, 0.0, 0.0], [cy, 0.0, -sy]])
    dR_dx = Ry @ dRx
    dR_dy = dRy @ Rx
    # P is linear in R's entries (its constant 1 has zero derivative).
    dT_dx = proj(dR_dx) @ R + P @ dR_dx
    dT_dy = proj(dR_dy) @ R + P @ dR_dy
    return T, dT_dx, dT_dy


# Polynomials as low-order-first coefficient arrays; products are np.convolve (numpy.polynomial
# would cost a command-line run its import for three one-line operations).
def _poly_der(c: np.ndarray) -> np.ndarray:
    return c[1:] * np.arange(1, c.size)


def _poly_add(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    out = np.zeros(max(a.size, b.size))
    out[:a.size] += a
    out[:b.size] += b
    return out


@functools.lru_cache(maxsize=64)
def _fold_radius(k1, k2, k3, k4, k5, k6) -> float:
    num = np.array([1.0, k1, k2, k3])
    den = np.array([1.0, k4, k5, k6])
    # d (r c(r^2)) / dr = Q(u) / den(u)^2 with u = r^2 and
    # Q = num den + 2 u (num' den - num den'); the radial map folds where Q first vanishes.
    cross = _poly_add(np.convolve(_poly_der(num), den), -np.convolve(num, _poly_der(den)))
    Q = _poly_add(np.convolve(num, den), np.convolve([0.0, 2.0], cross))
    u = min(smallest_positive_root(Q), smallest_positive_root(den))
    return float(np.sqrt(u))


class OpenCVModel(PerspectiveModel):
    """Brown-Conrady distortion as ``cv2.projectPoints``, first ``n_coeffs`` coefficients.

    Subclassed once per coefficient count by :func:`_declare`; not registered itself.

    Projection is defined for every ``Z > 0`` exactly as OpenCV's. Unprojection is restricted
    to the lens's physical branch: ideal radii below :meth:`fold_radius`, where the radial
    map ``r c(r)`` stops increasing (or the rational denominator vanishes). Strong polynomial
    fits (``k1 < 0 < k2``) rise again far outside the image; a Newton solution on that outer
    branch reproduces the pixel exactly yet is the wrong ray, so it is flagged, not returned.
    """

    n_coeffs: ClassVar[int] = 14

    def fold_radius(self, dist: np.ndarray) -> float:
        """Ideal radius ``sqrt(x^2 + y^2)`` where the radial part first folds (``inf``: never).

        The tangential, thin-prism and tilt terms are small perturbations and are left out.
        """
        d = np.zeros(8)
        n = min(self.n_coeffs, 8)
        d[:n] = np.asarray(dist, dtype=np.float64)[:n]
        k1, k2, _, _, k3, k4, k5, k6 = (float(v) for v in d)
        return _fold_radius(k1, k2, k3, k4, k5, k6)

    def undistort(self, m, dist):
        """Newton inverse (see :meth:`PerspectiveModel.undistort`) on the physical branch only:
        solutions at or beyond :meth:`fold_radius` are flagged and NaN."""
        xy, ok = super().undistort(m, dist)
        rmax = self.fold_radius(dist)
        if np.isfinite(rmax):
            with np.errstate(invalid="ignore"):
                ok &= np.sum(xy * xy, axis=-1) < rmax * rmax
            xy[~ok] = np.nan
        return xy, ok

    def _distort_xy(self, x, y, dist, jacobian):
        n = self.n_coeffs
        d = np.zeros(14)
        d[:n] = dist
        t = _Terms(x, y, d, n)
        xd, yd = t.distorted()
        J = t.point_jacobian() if jacobian else None
        Jd = t.coefficient_jacobian() if jacobian and jacobian != "xy" else None
        if not t.tilt:
            if not jacobian:
                return xd, yd
            return xd, yd, J, Jd
        return _tilted(xd, yd, d[12], d[13], J, Jd, jacobian)


class _Terms:
    """The Brown-Conrady polynomial's intermediates at normalised points ``(x, y)``, shared
    by the distorted point and its derivatives (coefficients ``d``: OpenCV's 14, zero-padded;
    ``n`` of them in the model)."""

    def __init__(self, x, y, d, n: int):
        self.x, self.y, self.d, self.n = x, y, d, n
        # the coefficients as Python floats: the same double arithmetic, without NumPy's
        # per-operation cost on its scalars (a dozen scalar products per evaluation)
        self.k = k1, k2, p1, p2, k3, k4, k5, k6 = d[:8].tolist()
        self.rational, self.prism, self.tilt = n >= 8, n >= 12, n >= 14
        self.x2 = x * x
        self.y2 = y * y
        self.r2 = r2 = self.x2 + self.y2
        self.xy = x * y
        # Horner form of OpenCV's 1 + k1 r^2 + k2 r^4 + k3 r^6.
        num = 1.0 + r2 * (k1 + r2 * (k2 + r2 * k3))
        if self.rational:
            self.iden = 1.0 / (1.0 + r2 * (k4 + r2 * (k5 + r2 * k6)))
            self.c = num * self.iden
        else:
            self.c = num
        self.two_xy = 2.0 * self.xy

    def distorted(self):
        x, y, r2, c, two_xy = self.x, self.y, self.r2, self.c, self.two_xy
        p1, p2 = self.k[2], self.k[3]
        xd = x * c + p1 * two_xy + p2 * (r2 + 2.0 * self.x2)
        yd = y * c + p1 * (r2 + 2.0 * self.y2) + p2 * two_xy
        if self.prism:
            s1, s2, s3, s4 = self.d[8:12]
            self.r4 = r2 * r2
            xd += r2 * (s1 + s2 * r2)
            yd += r2 * (s3 + s4 * r2)
        return xd, yd

    def point_jacobian(self):
        """``(j00, j01, j10, j11)``: d (x'', y'') / d (x, y)."""
        k1, k2, p1, p2, k3, k4, k5, k6 = self.k
        x, y, r2, c = self.x, self.y, self.r2, self.c
        dnum = k1 + r2 * (2.0 * k2 + 3.0 * k3 * r2)
        if self.rational:
            dden = k4 + r2 * (2.0 * k5 + 3.0 * k6 * r2)
            dc = (dnum - c * dden) * self.iden  # d c / d r^2
        else:
            dc = dnum
        e = 2.0 * dc
        cross = e * self.xy + 2.0 * (p1 * x + p2 * y)
        j00 = c + e * self.x2 + 2.0 * p1 * y + 6.0 * p2 * x
        j01 = cross
        j10 = cross.copy()
        j11 = c + e * self.y2 + 6.0 * p1 * y + 2.0 * p2 * x
        if self.prism:
            s1, s2, s3, s4 = self.d[8:12]
            gx = 2.0 * s1 + 4.0 * s2 * r2  # d (s1 r^2 + s2 r^4) / d r^2, times 2
            gy = 2.0 * s3 + 4.0 * s4 * r2
            j00 += gx * x
            j01 += gx * y
            j10 += gy * x
            j11 += gy * y
        return j00, j01, j10, j11

    def coefficient_jacobian(self):
        """``(2, n) + x.shape``: d (x'', y'') / d coefficients (before the tilt)."""
        x, y, r2, n = self.x, self.y, self.r2, self.n
        Jd = np.empty((2, n) + x.shape)
        # d/dk_i of x c: x r^(2i) / den; of the denominator terms: -x c r^(2i) / den.
        rr = r2 if not self.rational else r2 * self.iden
        Jd[0, 0] = x * rr
        Jd[1, 0] = y * rr
        rr2 = rr * r2
        Jd[0, 1] = x * rr2
        Jd[1, 1] = y * rr2
        Jd[0, 2] = self.two_xy
        Jd[1, 2] = r2 + 2.0 * self.y2
        Jd[0, 3] = r2 + 2.0 * self.x2
        Jd[1, 3] = self.two_xy
        if n >= 5:
            rr3 = rr2 * r2
            Jd[0, 4] = x * rr3
            Jd[1, 4] = y * rr3
        if self.rational:
            q = -self.c * r2 * self.iden
            for col in (5, 6, 7):
                Jd[0, col] = x * q
                Jd[1, col] = y * q
                q = q * r2
        if self.prism:
            r4 = self.r4
            Jd[0, 8] = r2
            Jd[1, 8] = 0.0
            Jd[0, 9] = r4
            Jd[1, 9] = 0.0
            Jd[0, 10] = 0.0
            Jd[1, 10] = r2
            Jd[0, 11] = 0.0
            Jd[1, 11] = r4
        return Jd


def _tilted(xd, yd, tau_x: float, tau_y: float, Jxy, Jd, jacobian):
    """The tilted sensor's homography (``tilt_matrix``) applied to the distorted point, with
    the chain rule through ``Jxy`` (d (x'', y'') / d (x, y)) and ``Jd`` (by coefficient)."""
    T, dTx, dTy = tilt_matrix(tau_x, tau_y, derivatives=True)
    a = T[0, 0] * xd + T[0, 1] * yd + T[0, 2]
    b = T[1, 0] * xd + T[1, 1] * yd + T[1, 2]
    w = T[2, 0] * xd + T[2, 1] * yd + T[2, 2]
    iw = 1.0 / w
    mx = a * iw
    my = b * iw
    if not jacobian:
        return mx, my
    j00, j01, j10, j11 = Jxy
    # d m / d (x'', y'') of the homography, then the chain rule.
    g00 = (T[0, 0] - mx * T[2, 0]) * iw
    g01 = (T[0, 1] - mx * T[2, 1]) * iw
    g10 = (T[1, 0] - my * T[2, 0]) * iw
    g11 = (T[1, 1] - my * T[2, 1]) * iw
    J = (
        g00 * j00 + g01 * j10,
        g00 * j01 + g01 * j11,
        g10 * j00 + g11 * j10,
        g10 * j01 + g11 * j11,
    )
    if jacobian == "xy":
        return mx, my, J, None
    u0 = Jd[0, :12].copy()
    u1 = Jd[1, :12]
    Jd[0, :12] = g00 * u0 + g01 * u1
    Jd[1, :12] = g10 * u0 + g11 * u1
    for col, dT in ((12, dTx), (13, dTy)):
        da = dT[0, 0] * xd + dT[0, 1] * yd + dT[0, 2]
        db = dT[1, 0] * xd + dT[1, 1] * yd + dT[1, 2]
        dw = dT[2, 0] * xd + dT[2, 1] * yd + dT[2, 2]
        Jd[0, col] = (da - mx * dw) * iw
        Jd[1, col] = (db - my * dw) * iw
    return mx, my, J, Jd


# A strong rational lens (k1 > 0 with k4 > 0, the usual shape of rational fits); the shorter
# models use an equally strong polynomial barrel. Both are invertible over a 640x480 image.
_EXAMPLE_CORE = (520.0, 515.0, 321.3, 238.7, 0.4)
_EXAMPLE_POLY = (-0.32, 0.13, 0.0012, -0.0009, -0.025)
_EXAMPLE_FULL = (
    0.45, -0.12, 0.0012, -0.0009, 0.02, 0.75, -0.05, 0.03,
    0.002, -0.0004, -0.0015, 0.0003, 0.012, -0.009,
)


# Names of the members of the family in other file formats (each format's model holding exactly
# these coefficients); ``opencv`` FileStorage uses camcal's own names. MATLAB's
# cameraParameters has two or three radial coefficients and the tangential pair, named here by
# its NumRadialDistortionCoefficients.
_FORMAT_NAMES: dict[int, dict[str, str]] = {
    4: {"kalibr": "pinhole-radtan", "colmap": "OPENCV", "mrcal": "LENSMODEL_OPENCV4",
        "matlab": "NumRadialDistortionCoefficients=2"},
    5: {"ros": "plumb_bob", "mrcal": "LENSMODEL_OPENCV5",
        "matlab": "NumRadialDistortionCoefficients=3"},
    8: {"ros": "rational_polynomial", "colmap": "FULL_OPENCV", "mrcal": "LENSMODEL_OPENCV8"},
    12: {"mrcal": "LENSMODEL_OPENCV12"},
}
# COLMAP's single-focal models with leading radial terms only (read as fx = fy, the rest 0).
_FORMAT_ALIASES: dict[int, dict[str, dict[str, FormatAlias]]] = {
    4: {"colmap": {
        "SIMPLE_RADIAL": FormatAlias((("fx", "fy"),) + FILE_CORE[2:] + ("k1",)),
        "RADIAL": FormatAlias((("fx", "fy"),) + FILE_CORE[2:] + ("k1", "k2")),
    }},
}


def _declare(n: int, description: str) -> type[OpenCVModel]:
    dist_names = ALL_NAMES[:n]
    example = _EXAMPLE_CORE + (_EXAMPLE_POLY[:n] if n <= 5 else _EXAMPLE_FULL[:n])
    groups = {
        g: tuple(p for p in members if p in dist_names)
        for g, members in _GROUPS.items()
        if any(p in dist_names for p in members)
    }
    cls = type(
        f"OpenCV{n}",
        (OpenCVModel,),
        {
            "name": f"opencv{n}",
            "n_coeffs": n,
            "dist_names": dist_names,
            "groups": groups,
            "description": description,
            "example": example,
            "family": "opencv",
            "formats": {"opencv": f"opencv{n}", **_FORMAT_NAMES.get(n, {})},
            "format_aliases": _FORMAT_ALIASES.get(n, {}),
            "opencv_api": "calib3d",
            "linear_radial": ("k1", "k2"),
            # many coefficients: a radial start (core + k1, k2) before the full model
            "start_free": ("k1", "k2") if n > 5 else None,
            "__doc__": f"OpenCV distortion with coefficients ({', '.join(dist_names)}).",
        },
    )
    return register(cls)


OpenCV4 = _declare(4, "OpenCV k1, k2 radial + p1, p2 tangential")
OpenCV5 = _declare(5, "OpenCV k1, k2, k3 radial + p1, p2 tangential (calibrateCamera default)")
OpenCV8 = _declare(8, "OpenCV rational radial (CALIB_RATIONAL_MODEL)")
OpenCV12 = _declare(12, "OpenCV rational + thin prism (CALIB_THIN_PRISM_MODEL)")
OpenCV14 = _declare(14, "OpenCV rational + thin prism + tilted sensor (CALIB_TILTED_MODEL)")
