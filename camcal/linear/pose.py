"""Poses from closed forms: the board pose from a homography (Zhang 2000, section 3.1)."""

from __future__ import annotations

import numpy as np

from camcal._checks import as_matrix
from camcal.errors import DegenerateError, InputError
from camcal.geometry.pose import Pose

__all__ = ["pose_from_homography", "nearest_rotation"]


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
    n1, n2 = np.linalg.norm(A[:, 0]), np.linalg.norm(A[:, 1])
    if not (n1 > 0 and n2 > 0):
        raise DegenerateError("H has a zero column; it is not the homography of a board")
    lam = 1.0 / np.sqrt(n1 * n2)
    if A[2, 2] < 0:  # t_z = lam * A[2, 2] must be positive: the board is in front
        lam = -lam
    r1 = lam * A[:, 0]
    r2 = lam * A[:, 1]
    t = lam * A[:, 2]
    Q = np.column_stack([r1, r2, np.cross(r1, r2)])
    if np.linalg.svd(Q, compute_uv=False)[2] <= 1e-9:
        raise DegenerateError(
            "the homography's first two columns are parallel after removing K: the board is "
            "seen edge-on; use views where the board faces the camera"
        )
    return Pose(nearest_rotation(Q), t)
