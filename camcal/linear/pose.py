"""Poses from closed forms: the board pose from a homography (Zhang 2000, section 3.1)."""

from __future__ import annotations

import numpy as np

from camcal._checks import as_matrix
from camcal._rows import norms
from camcal.errors import DegenerateError, InputError
from camcal.geometry.pose import Pose

__all__ = [
    "pose_from_homography", "poses_from_homographies", "nearest_rotation", "plane_from_points",
]


def nearest_rotation(Q) -> np.ndarray:
    """The rotation closest to ``Q`` in the Frobenius norm: ``U V^T`` from ``Q = U S V^T``.

    Zhang (2000), appendix C; the sign of the last singular vector is flipped if needed so that
    ``det R = +1``.
    """
    U, _, Vt = np.linalg.svd(np.asarray(Q, dtype=np.float64))
    D = np.diag([1.0, 1.0, np.sign(np.linalg.det(U @ Vt)) or 1.0])
    return U @ D @ Vt


def pose_from_homography(K, H) -> Pose:
    """The board pose ``cam_from_board`` from ``K`` and the board's homography.

    Zhang (2000), section 3.1 / equation (2): with ``H = lambda K [r1 r2 t]`` for the board in
    the plane ``Z = 0``, ``r1 = lambda K^-1 h1``, ``r2 = lambda K^-1 h2``, ``r3 = r1 x r2``,
    ``t = lambda K^-1 h3``. ``lambda`` is ``1 / sqrt(|K^-1 h1| |K^-1 h2|)`` (the geometric mean
    of the two column norms) with its sign chosen so that the board is in front of the camera
    (``t_z > 0``); the rotation is made orthonormal by the SVD (appendix C).

    Parameters
    ----------
    K : (3, 3) array
        Intrinsic matrix (skew allowed).
    H : (3, 3) array
        Homography from board coordinates ``(X, Y, 1)`` to pixels, any scale and sign.

    Returns
    -------
    Pose
        ``cam_from_board``: ``X_cam = R [X, Y, 0]^T + t``, ``t`` in the board's unit.

    Raises
    ------
    InputError
        Wrong shapes, NaN, singular ``K``.
    DegenerateError
        ``H`` is rank deficient (the board seen edge-on).
    """
    K = as_matrix(K, (3, 3), "K")
    H = as_matrix(H, (3, 3), "H")
    if abs(np.linalg.det(K)) <= 1e-12 * np.linalg.norm(K) ** 3:
        raise InputError(
            "K is singular; give [[fx, skew, cx], [0, fy, cy], [0, 0, 1]] with fx, fy > 0"
        )
    A = np.linalg.solve(K, H)
    if not (np.linalg.norm(A[:, 0]) > 0 and np.linalg.norm(A[:, 1]) > 0):
        raise DegenerateError("H has a zero column; it is not the homography of a board")
    R, t, ok = poses_from_homographies(K, H[None])
    if not ok[0]:
        raise DegenerateError(
            "the homography's first two columns are parallel after removing K: the board is "
            "seen edge-on; use views where the board faces the camera"
        )
    return Pose(R[0], t[0])


def poses_from_homographies(K: np.ndarray, H: np.ndarray):
    """Batched :func:`pose_from_homography`: ``cam_from_plane`` of many homographies at once.

    Parameters
    ----------
    K : (3, 3) array
    H : (V, 3, 3) array

    Returns
    -------
    R : (V, 3, 3) array, t : (V, 3) array
        Meaningless where ``ok`` is False.
    ok : (V,) bool array
        False for a homography with a zero column or a board seen edge-on.
    """
    A = np.linalg.solve(K, H)
    n1 = norms(A[:, :, 0])
    n2 = norms(A[:, :, 1])
    ok = (n1 > 0) & (n2 > 0)
    lam = 1.0 / np.sqrt(np.where(ok, n1 * n2, 1.0))
    lam = np.where(A[:, 2, 2] < 0, -lam, lam)  # t_z = lam A[2, 2] > 0: the board in front
    r1 = lam[:, None] * A[:, :, 0]
    r2 = lam[:, None] * A[:, :, 1]
    Q = np.stack([r1, r2, np.cross(r1, r2)], axis=2)
    # the nearest rotation (Zhang 2000, appendix C), batched
    U, sv, Vt = np.linalg.svd(Q)
    d = np.sign(np.linalg.det(U @ Vt))
    U[:, :, 2] *= np.where(d == 0, 1.0, d)[:, None]
    ok &= sv[:, 2] > 1e-9
    return U @ Vt, lam[:, None] * A[:, :, 2], ok


def plane_from_points(X: np.ndarray, rel_tol: float = 1e-6) -> Pose | None:
    """``plane_from_world`` putting coplanar points ``(n, 3)`` at ``z = 0``; None if they are
    not coplanar (smallest singular value of the centred points above ``rel_tol`` relative).

    Points already at ``Z = 0`` (a board in its own frame, the usual case) get the identity. Else
    the plane origin is the world origin's projection onto the plane, so the user's choice of
    origin is kept as far as it can be (Tsai's method needs it away from the optical axis).

    Raises
    ------
    DegenerateError
        All points on one line.
    """
    X = np.asarray(X, dtype=np.float64)
    line = DegenerateError(
        f"all {X.shape[0]} target points lie on one line; use a planar grid or a 3-D target")
    if np.all(np.abs(X[:, 2]) <= 1e-12 * max(1.0, float(np.abs(X).max()))):
        # at Z = 0 already (the usual case): only the line test, from the 2x2 scatter matrix
        # (its eigenvalues are the squared singular values) instead of an SVD of every point
        xy = X[:, :2]
        Q = xy - (np.ones(len(xy)) @ xy) / len(xy)  # the mean by a product: see homography
        ev = np.linalg.eigvalsh(Q.T @ Q)
        if not ev[1] > 0 or ev[0] <= rel_tol**2 * ev[1]:
            raise line
        return Pose.identity()
    c = X.mean(axis=0)
    _, s, Vt = np.linalg.svd(X - c, full_matrices=False)
    if s.size < 2 or s[1] <= rel_tol * s[0]:
        raise line
    if s.size == 3 and s[2] > rel_tol * s[0]:
        return None
    n = Vt[2] if Vt.shape[0] == 3 else np.cross(Vt[0], Vt[1])
    R = nearest_rotation(np.vstack([Vt[0], np.cross(n, Vt[0]), n]))
    return Pose(R, [0.0, 0.0, -(R @ c)[2]])
