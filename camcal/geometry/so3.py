"""Rotations: rotation vector <-> matrix <-> quaternion, with Jacobians.

Conventions (see ``docs/conventions.md``): a rotation vector ``r`` has direction the rotation
axis and norm the angle in radians, exactly as ``cv2.Rodrigues``. Quaternions are Hamilton,
scalar first ``(w, x, y, z)``, unit norm, with ``w >= 0`` on output.

All functions broadcast over leading axes: rotation vectors are ``(..., 3)``, matrices
``(..., 3, 3)``, quaternions ``(..., 4)``.
"""

from __future__ import annotations

import numpy as np

from camcal._rows import norms
from camcal.errors import InputError

__all__ = [
    "hat",
    "exp",
    "log",
    "rotvec_to_matrix",
    "matrix_to_rotvec",
    "quaternion_to_matrix",
    "matrix_to_quaternion",
    "rotvec_to_quaternion",
    "unit_quaternion_to_rotvec",
    "quaternion_to_rotvec",
    "left_jacobian",
    "exp_times",
]

# Below these angles the closed-form coefficients lose digits to cancellation; their Taylor
# series are then exact to double precision.
_SMALL = 1e-2


def hat(v: np.ndarray) -> np.ndarray:
    """Skew-symmetric cross-product matrix: ``hat(v) @ w == cross(v, w)``.

    Parameters
    ----------
    v : (..., 3) array

    Returns
    -------
    (..., 3, 3) array
    """
    v = np.asarray(v, dtype=np.float64)
    out = np.zeros(v.shape[:-1] + (3, 3))
    out[..., 0, 1] = -v[..., 2]
    out[..., 0, 2] = v[..., 1]
    out[..., 1, 0] = v[..., 2]
    out[..., 1, 2] = -v[..., 0]
    out[..., 2, 0] = -v[..., 1]
    out[..., 2, 1] = v[..., 0]
    return out


def _coefficients(theta: np.ndarray, need: int = 4):
    """Return a = sin t / t, b = (1 - cos t) / t^2, c = a'/t, d = b'/t, stable at t -> 0;
    only the first ``need`` of them (the rest None): the solver calls this for every step.

    Below ``_SMALL`` the Taylor series, above it the closed forms; when every angle is on one
    side (the usual case: a converging solver's steps are all small) only that side is
    evaluated."""
    t2 = theta * theta
    small = theta < _SMALL
    n_small = int(np.count_nonzero(small))
    series = (
        lambda: 1 - t2 / 6 * (1 - t2 / 20 * (1 - t2 / 42)),
        lambda: 0.5 - t2 / 24 * (1 - t2 / 30 * (1 - t2 / 56)),
        lambda: -1 / 3 + t2 / 30 - t2 * t2 / 840 + t2**3 / 45360,
        lambda: -1 / 12 + t2 / 180 - t2 * t2 / 6720 + t2**3 / 453600,
    )
    if n_small == small.size:
        return tuple([series[k]() for k in range(need)] + [None] * (4 - need))
    ts = np.where(small, 1.0, theta) if n_small else theta  # no 0/0 in a discarded branch
    s, co = np.sin(ts), np.cos(ts)
    closed = (
        lambda: s / ts,
        lambda: (1 - co) / ts**2,
        lambda: (ts * co - s) / ts**3,
        lambda: (ts * s - 2 * (1 - co)) / ts**4,
    )
    out = []
    for k in range(4):
        if k >= need:
            out.append(None)
        elif n_small:
            out.append(np.where(small, series[k](), closed[k]()))
        else:
            out.append(closed[k]())
    return tuple(out)


def rotvec_to_matrix(rvec: np.ndarray, jacobian: bool = False):
    """Rotation matrix of a rotation vector (Rodrigues' formula), as ``cv2.Rodrigues``.

    Parameters
    ----------
    rvec : (..., 3) array
        Rotation vectors, radians.
    jacobian : bool
        Also return the derivative of the matrix with respect to the vector.

    Returns
    -------
    R : (..., 3, 3) array
    dR : (..., 3, 3, 3) array, only when ``jacobian``
        ``dR[..., i, j, k] = d R[i, j] / d rvec[k]``.
    """
    r = np.asarray(rvec, dtype=np.float64)
    theta = norms(r)
    a, b, c, d = _coefficients(theta, 4 if jacobian else 2)
    if not jacobian:
        # K^2 = r r^T - theta^2 I, so R = (1 - b theta^2) I + a K + b r r^T: no matrix
        # product (the solver calls this for every view at every step)
        R = (b[..., None, None] * r[..., :, None]) * r[..., None, :]
        diag = 1.0 - b * theta * theta
        ar = a[..., None] * r
        R[..., 0, 0] += diag
        R[..., 1, 1] += diag
        R[..., 2, 2] += diag
        R[..., 0, 1] -= ar[..., 2]
        R[..., 0, 2] += ar[..., 1]
        R[..., 1, 0] += ar[..., 2]
        R[..., 1, 2] -= ar[..., 0]
        R[..., 2, 0] -= ar[..., 1]
        R[..., 2, 1] += ar[..., 0]
        return R
    K = hat(r)
    K2 = K @ K
    eye = np.eye(3)
    R = eye + a[..., None, None] * K + b[..., None, None] * K2
    if not jacobian:
        return R
    # R = I + a(t) K + b(t) K^2 with K = hat(r): differentiate each factor; da/dr_k = c r_k.
    E = hat(np.eye(3))  # E[k] = hat(e_k)
    Kk = K[..., None, :, :]
    dK2 = E @ Kk + Kk @ E  # (..., 3(k), 3, 3)
    dR = (
        a[..., None, None, None] * E
        + b[..., None, None, None] * dK2
        + (c[..., None] * r)[..., :, None, None] * Kk
        + (d[..., None] * r)[..., :, None, None] * K2[..., None, :, :]
    )
    return R, np.moveaxis(dR, -3, -1)


def matrix_to_rotvec(R: np.ndarray) -> np.ndarray:
    """Rotation vector of a rotation matrix, stable for all angles in [0, pi].

    Parameters
    ----------
    R : (..., 3, 3) array
        Rotation matrices (orthonormal, det +1).

    Returns
    -------
    (..., 3) array
        Rotation vectors with norm in [0, pi].
    """
    R = np.asarray(R, dtype=np.float64)
    # sin(theta) * axis from the antisymmetric part, cos(theta) from the trace: atan2 keeps
    # full precision everywhere except near pi, where the axis comes from the symmetric part.
    flat = R.reshape(R.shape[:-2] + (9,))
    # the antisymmetric part's entries (2,1)-(1,2), (0,2)-(2,0), (1,0)-(0,1) at once
    w = 0.5 * (flat[..., [7, 2, 3]] - flat[..., [5, 6, 1]])
    s = norms(w)
    # the trace, its entries added left to right (as np.trace adds them)
    co = np.clip(0.5 * (flat[..., 0] + flat[..., 4] + flat[..., 8] - 1.0), -1.0, 1.0)
    theta = np.arctan2(s, co)
    a, *_ = _coefficients(theta, 1)
    out = w / a[..., None]

    near_pi = co < -0.5
    if np.any(near_pi):
        Rp = R[near_pi]
        thp = theta[near_pi]
        cp = co[near_pi]
        # R + R^T = 2 cos(t) I + 2 (1 - cos t) n n^T
        nn = (0.5 * (Rp + np.swapaxes(Rp, -1, -2)) - cp[:, None, None] * np.eye(3)) / (
            1.0 - cp
        )[:, None, None]
        idx = np.argmax(np.diagonal(nn, axis1=-2, axis2=-1), axis=-1)
        col = np.take_along_axis(nn, idx[:, None, None], axis=-1)[..., 0]
        n = col / np.linalg.norm(col, axis=-1, keepdims=True)
        # Choose the sign that agrees with sin(theta) * n from the antisymmetric part.
        sign = np.where(np.sum(n * w[near_pi], axis=-1) < 0, -1.0, 1.0)
        out[near_pi] = n * (sign * thp)[:, None]
    return out


def left_jacobian(rvec: np.ndarray) -> np.ndarray:
    """Left Jacobian ``J_l(r)`` of SO(3): ``exp(r + e) = exp(J_l(r) e) exp(r)`` to first order.

    ``J_l = (sin t / t) I + ((1 - cos t) / t^2) [r]_x + ((t - sin t) / t^3) r r^T``
    (Barfoot, *State Estimation for Robotics*, eq. 7.77a), so that
    ``d (R(r) X) / d r = -[R(r) X]_x J_l(r)``.

    Parameters
    ----------
    rvec : (..., 3) array

    Returns
    -------
    (..., 3, 3) array
    """
    r = np.asarray(rvec, dtype=np.float64)
    theta = np.linalg.norm(r, axis=-1)
    a, b, _, _ = _coefficients(theta, 2)
    t2 = theta * theta
    small = theta < _SMALL
    ts = np.where(small, 1.0, theta)
    # (t - sin t) / t^3, by its series near 0 where the closed form cancels
    e = np.where(
        small, 1 / 6 - t2 / 120 * (1 - t2 / 42 * (1 - t2 / 72)), (ts - np.sin(ts)) / ts**3
    )
    return (
        a[..., None, None] * np.eye(3)
        + b[..., None, None] * hat(r)
        + e[..., None, None] * r[..., :, None] * r[..., None, :]
    )


exp = rotvec_to_matrix
log = matrix_to_rotvec


# hat(r) of (V, 3) rotation vectors as one product: the flat (V, 9) matrices are r @ _HAT
_HAT = np.zeros((3, 9))
_HAT[2, 1] = _HAT[1, 6] = _HAT[0, 5] = -1.0
_HAT[1, 2] = _HAT[2, 3] = _HAT[0, 7] = 1.0
_HAT.setflags(write=False)


def exp_times(rvec: np.ndarray, R: np.ndarray) -> np.ndarray:
    """``exp(rvec) @ R`` for rotation vectors ``(V, 3)`` and matrices ``(V, 3, 3)``.

    The solver applies a pose step to every view at every iteration; this is
    ``rotvec_to_matrix(rvec) @ R`` (to rounding) in a third fewer array operations:
    ``R + a K R + b K (K R)`` with ``K = hat(rvec)`` (the coefficients of
    :func:`_coefficients`), without forming the rotation matrices.
    """
    r = np.asarray(rvec, dtype=np.float64)
    a, b, _, _ = _coefficients(norms(r), 2)
    K = (r @ _HAT).reshape(-1, 3, 3)
    KR = K @ R
    return R + a[:, None, None] * KR + b[:, None, None] * (K @ KR)


def _unit_quaternion(q) -> np.ndarray:
    """``q / |q|``; a zero or non-finite quaternion is no rotation and an error (the division
    would give NaN silently)."""
    q = np.asarray(q, dtype=np.float64)
    if q.ndim == 0 or q.shape[-1] != 4:
        raise InputError(f"quaternions must have shape (..., 4) (w, x, y, z), got {q.shape}")
    n = np.linalg.norm(q, axis=-1, keepdims=True)
    bad = ~(np.isfinite(n) & (n > 1e-300))
    if np.any(bad):
        raise InputError(
            f"{int(np.count_nonzero(bad))} quaternion(s) are zero or hold NaN/inf; a rotation "
            "quaternion (w, x, y, z) has a non-zero norm (the identity is (1, 0, 0, 0))"
        )
    return q / n


def quaternion_to_matrix(q: np.ndarray) -> np.ndarray:
    """Rotation matrix of a quaternion ``(w, x, y, z)`` (normalised first).

    Parameters
    ----------
    q : (..., 4) array

    Returns
    -------
    (..., 3, 3) array

    Raises
    ------
    InputError
        A zero or non-finite quaternion.
    """
    q = _unit_quaternion(q)
    w, x, y, z = np.moveaxis(q, -1, 0)
    return np.stack(
        [
            np.stack([1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y)], -1),
            np.stack([2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x)], -1),
            np.stack([2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y)], -1),
        ],
        axis=-2,
    )


def matrix_to_quaternion(R: np.ndarray) -> np.ndarray:
    """Unit quaternion ``(w, x, y, z)`` with ``w >= 0`` of a rotation matrix (Shepperd's method).

    Parameters
    ----------
    R : (..., 3, 3) array

    Returns
    -------
    (..., 4) array
    """
    R = np.asarray(R, dtype=np.float64)
    tr = np.trace(R, axis1=-2, axis2=-1)
    d = np.stack([tr, R[..., 0, 0], R[..., 1, 1], R[..., 2, 2]], axis=-1)
    # 4 candidate formulas; the one with the largest pivot is the well-conditioned one.
    cand = np.stack(
        [
            np.stack([1 + tr, R[..., 2, 1] - R[..., 1, 2], R[..., 0, 2] - R[..., 2, 0],
                      R[..., 1, 0] - R[..., 0, 1]], -1),
            np.stack([R[..., 2, 1] - R[..., 1, 2], 1 + 2 * R[..., 0, 0] - tr,
                      R[..., 0, 1] + R[..., 1, 0], R[..., 0, 2] + R[..., 2, 0]], -1),
            np.stack([R[..., 0, 2] - R[..., 2, 0], R[..., 0, 1] + R[..., 1, 0],
                      1 + 2 * R[..., 1, 1] - tr, R[..., 1, 2] + R[..., 2, 1]], -1),
            np.stack([R[..., 1, 0] - R[..., 0, 1], R[..., 0, 2] + R[..., 2, 0],
                      R[..., 1, 2] + R[..., 2, 1], 1 + 2 * R[..., 2, 2] - tr], -1),
        ],
        axis=-2,
    )
    # 4 w^2, 4 x^2, 4 y^2, 4 z^2 (up to the common +1): 1 + tr, 1 + 2 R_ii - tr
    sq = d * np.array([1.0, 2.0, 2.0, 2.0]) - np.array([0.0, 1.0, 1.0, 1.0]) * tr[..., None]
    pivot = np.argmax(sq, axis=-1)
    q = np.take_along_axis(cand, pivot[..., None, None], axis=-2)[..., 0, :]
    q = q / np.linalg.norm(q, axis=-1, keepdims=True)
    return np.where(q[..., :1] < 0, -q, q)


def rotvec_to_quaternion(rvec: np.ndarray) -> np.ndarray:
    """Unit quaternion ``(w, x, y, z)`` of a rotation vector ``(..., 3)``."""
    r = np.asarray(rvec, dtype=np.float64)
    theta = np.linalg.norm(r, axis=-1)
    half = 0.5 * theta
    small = theta < _SMALL
    # sin(t/2)/t, exact near zero by its series
    k = np.where(small, 0.5 - theta**2 / 48, np.sin(half) / np.where(small, 1.0, theta))
    q = np.concatenate([np.cos(half)[..., None], k[..., None] * r], axis=-1)
    return np.where(q[..., :1] < 0, -q, q)


def quaternion_to_rotvec(q: np.ndarray) -> np.ndarray:
    """Rotation vector ``(..., 3)`` of a quaternion ``(w, x, y, z)`` ``(..., 4)``; InputError
    for a zero or non-finite quaternion."""
    return unit_quaternion_to_rotvec(_unit_quaternion(q))


def unit_quaternion_to_rotvec(q: np.ndarray) -> np.ndarray:
    """:func:`quaternion_to_rotvec` of quaternions already of unit norm (not checked: for
    loops that keep them so)."""
    q = np.where(q[..., :1] < 0, -q, q)
    v = q[..., 1:]
    s = np.linalg.norm(v, axis=-1)
    theta = 2 * np.arctan2(s, q[..., 0])
    small = s < 1e-8
    scale = np.where(small, 2.0 / np.maximum(q[..., 0], 1e-300), theta / np.where(small, 1.0, s))
    return v * scale[..., None]
