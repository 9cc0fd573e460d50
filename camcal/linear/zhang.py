"""Zhang's closed-form calibration from homographies of a planar target (Zhang 2000).

Z. Zhang, "A flexible new technique for camera calibration", IEEE TPAMI 22(11), 2000.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

from camcal._checks import as_matrix, as_vector, as_view
from camcal._rows import sq_norms
from camcal.errors import DegenerateError, InputError
from camcal.geometry.pose import Pose

__all__ = ["zhang_intrinsics", "zhang_distortion"]

# b = (B11, B12, B22, B13, B23, B33), the upper triangle of B = K^-T K^-1 (Zhang eq. 7).
_B_NAMES = ("B11", "B12", "B22", "B13", "B23", "B33")


def _v(H: np.ndarray, i: int, j: int) -> np.ndarray:
    """Zhang's ``v_ij`` (eq. 7), so that ``h_i^T B h_j = v_ij^T b``; columns of ``H``.

    ``H`` is ``(3, 3)`` or a stack ``(V, 3, 3)`` (then ``(V, 6)``)."""
    hi, hj = H[..., :, i], H[..., :, j]
    return np.stack(
        [
            hi[..., 0] * hj[..., 0],
            hi[..., 0] * hj[..., 1] + hi[..., 1] * hj[..., 0],
            hi[..., 1] * hj[..., 1],
            hi[..., 2] * hj[..., 0] + hi[..., 0] * hj[..., 2],
            hi[..., 2] * hj[..., 1] + hi[..., 1] * hj[..., 2],
            hi[..., 2] * hj[..., 2],
        ],
        axis=-1,
    )


def _check_homographies(homographies) -> list[np.ndarray]:
    if isinstance(homographies, np.ndarray) and homographies.ndim == 2:
        homographies = [homographies]
    if (isinstance(homographies, np.ndarray) and homographies.ndim == 3
            and homographies.shape[1:] == (3, 3) and homographies.shape[0] > 0
            and np.isfinite(homographies).all()):
        # a stack (the calibration's own start): checked at once, not matrix by matrix
        stack = np.asarray(homographies, dtype=np.float64)
        Hs = list(stack)
    else:
        try:
            Hs = [as_matrix(H, (3, 3), f"homographies[{i}]") for i, H in enumerate(homographies)]
        except TypeError:
            raise InputError("homographies must be a list of 3x3 matrices") from None
        if not Hs:
            raise InputError("zhang_intrinsics needs at least one homography")
        stack = np.stack(Hs)
    # one batched SVD for every view's smallest singular value
    smallest = np.linalg.svd(stack, compute_uv=False)[:, 2]
    singular = np.flatnonzero(~(smallest > 1e-12 * np.linalg.norm(stack, axis=(1, 2))))
    if singular.size:
        raise DegenerateError(
            f"homographies[{int(singular[0])}] is singular (the board is seen edge-on)")
    return Hs


def _conditioner(Hs: list[np.ndarray], principal_point) -> np.ndarray:
    """An affine ``N`` (scale and shift of the image) that brings the B system to unit scale.

    Pixel-scale homographies make ``B11 ~ 1/f^2`` and ``B33 ~ 1`` differ by ~12 orders of
    magnitude, which costs digits in the SVD; we solve for ``K' = N K`` and undo ``N``.
    With a known principal point the shift moves it to the origin, which makes ``B13 = B23 = 0``.
    The scale comes from the images of the board origins; a view whose origin lies in the
    camera's focal plane (``H[2, 2] = 0``: its image is at infinity) is left out of it.
    """
    stack = np.stack(Hs)
    finite = stack[np.abs(stack[:, 2, 2]) > 1e-9 * np.linalg.norm(stack, axis=(1, 2))]
    if not finite.shape[0]:
        raise DegenerateError(
            "every homography has H[2, 2] = 0: the board origin lies in the camera's focal "
            "plane in every view (its image is at infinity); the views cannot be from a board "
            "in front of the camera - check the homographies (board -> pixel, not the inverse)"
        )
    centres = finite[:, :2, 2] / finite[:, 2:3, 2]  # images of the board origin
    c = centres.mean(axis=0) if principal_point is None else principal_point
    s = max(1.0, float(np.mean(np.abs(centres))))
    return np.array([[1.0 / s, 0.0, -c[0] / s], [0.0, 1.0 / s, -c[1] / s], [0.0, 0.0, 1.0]])


def _constraint_matrix(Hs: list[np.ndarray]) -> np.ndarray:
    """Zhang eq. (8): two rows per view, ``v12^T b = 0`` and ``(v11 - v22)^T b = 0``."""
    H = np.stack(Hs)
    Hn = H / np.linalg.norm(H, axis=(1, 2))[:, None, None]
    rows = np.empty((H.shape[0], 2, 6))
    rows[:, 0] = _v(Hn, 0, 1)
    rows[:, 1] = _v(Hn, 0, 0) - _v(Hn, 1, 1)
    return rows.reshape(-1, 6)


def _solve_b(V: np.ndarray, free: list[int], n_views: int) -> np.ndarray:
    """Null vector of ``V`` restricted to the ``free`` entries of ``b``, by the SVD."""
    # No column equilibration: after the conditioner all columns are O(1), and rescaling a
    # column that is zero for geometric reasons (a fronto-parallel board) would hide the
    # degeneracy from the rank test below.
    Vs = V[:, free]
    if Vs.shape[0] < len(free) - 1:
        raise DegenerateError(
            f"{n_views} view(s) give {Vs.shape[0]} constraints on {len(free) - 1} unknowns"
        )
    # The full V^T is needed only when there are fewer rows than unknowns (its last rows span
    # the null space); otherwise the thin SVD avoids a 2V x 2V factor.
    _, s, Vt = np.linalg.svd(Vs, full_matrices=Vs.shape[0] < Vs.shape[1])
    s_full = np.zeros(len(free))
    s_full[: s.size] = s
    if s_full[-2] <= 1e-7 * s_full[0]:
        raise DegenerateError(
            f"the {n_views} view(s) do not determine the intrinsics: the boards are (nearly) "
            "parallel to each other (views differ only by a translation or a rotation in the "
            "board plane), or a single board is parallel to the image plane; tilt the board "
            "differently (by 20-45 degrees about different axes) between views"
        )
    b = np.zeros(6)
    b[free] = Vt[-1]
    return b


def _k_from_b(b: np.ndarray) -> np.ndarray:
    """``K`` from ``B = K^-T K^-1`` (up to scale) by a Cholesky factorisation."""
    B = np.array([[b[0], b[1], b[3]], [b[1], b[2], b[4]], [b[3], b[4], b[5]]])
    if B[0, 0] < 0:
        B = -B
    try:
        L = np.linalg.cholesky(B)  # B = L L^T with L = K^-T (up to scale)
    except np.linalg.LinAlgError:
        raise DegenerateError(
            "the estimated B = K^-T K^-1 is not positive definite (too much noise or "
            "near-degenerate views); use more views with stronger tilts"
        ) from None
    K = np.linalg.inv(L.T)
    return K / K[2, 2]


def zhang_intrinsics(
    homographies: Sequence,
    zero_skew: bool = False,
    principal_point=None,
    image_size=None,
) -> np.ndarray:
    """Intrinsic matrix from board homographies, Zhang (2000) closed form.

    Each view's homography ``H = lambda K [r1 r2 t]`` gives two linear constraints on
    ``b = (B11, B12, B22, B13, B23, B33)``, ``B = K^-T K^-1`` (Zhang eqs. 3-4, 8); ``b`` is the
    null vector of the stacked ``2n x 6`` matrix ``V``, found by the SVD (never ``V^T V``), and
    ``K`` follows from ``B`` by a Cholesky factorisation (equivalent to Zhang's appendix B).

    The constraint set follows the number of views (section 3.1):

    - ``>= 3`` views: all five intrinsics, skew included.
    - 2 views: the skew is taken as zero (``B12 = 0``) automatically.
    - 1 view: the skew is zero and the principal point must be known: give ``principal_point``
      or ``image_size`` (then the image centre ``((w - 1) / 2, (h - 1) / 2)`` is used).

    Parameters
    ----------
    homographies : sequence of (3, 3) arrays
        Board-to-pixel homographies (any scale), e.g. from :func:`camcal.homography`.
    zero_skew : bool
        Force ``skew = 0`` (add ``B12 = 0``) even with 3 or more views.
    principal_point : (2,) array, optional
        Known ``(cx, cy)`` in pixels; then only the focal lengths (and the skew, with two or
        more views and ``zero_skew=False``) are estimated.
    image_size : (width, height), optional
        Used only to supply the principal point for a single view.

    Returns
    -------
    K : (3, 3) array
        ``[[fx, skew, cx], [0, fy, cy], [0, 0, 1]]``.

    Raises
    ------
    InputError
        Not 3x3 matrices, NaN; one view without principal point or image size.
    DegenerateError
        Too few views for the unknowns; boards all parallel (or one board parallel to the image
        plane); B not positive definite.
    """
    Hs = _check_homographies(homographies)
    n = len(Hs)
    if principal_point is not None:
        principal_point = as_vector(principal_point, 2, "principal_point")
    if n == 1 and principal_point is None:
        if image_size is None:
            raise InputError(
                "one view determines only fx and fy: give principal_point=(cx, cy) or "
                "image_size=(w, h) (the image centre is then used), or use more views"
            )
        w, h = as_vector(image_size, 2, "image_size")
        principal_point = np.array([(w - 1) / 2, (h - 1) / 2])
    skew_free = not zero_skew and (n >= 3 or (principal_point is not None and n >= 2))
    N = _conditioner(Hs, principal_point)
    V = _constraint_matrix([N @ H for H in Hs])
    free = [0, 1, 2, 3, 4, 5] if skew_free else [0, 2, 3, 4, 5]
    if principal_point is not None:
        free = [i for i in free if i not in (3, 4)]  # principal point at the origin after N
    Kn = _k_from_b(_solve_b(V, free, n))
    K = np.linalg.solve(N, Kn)
    K = K / K[2, 2]
    K[1, 0] = K[2, 0] = K[2, 1] = 0.0
    if not skew_free:
        K[0, 1] = 0.0
    if principal_point is not None:
        K[:2, 2] = principal_point
    return K


def zhang_distortion(K, poses: Sequence[Pose], object_points, image_points) -> np.ndarray:
    """Radial distortion ``(k1, k2)`` by linear least squares, Zhang (2000) section 3.3, eq. (13).

    With the ideal (undistorted) pixel ``(u, v)`` from ``K`` and the pose, the ideal normalised
    point ``(x, y)`` and ``r^2 = x^2 + y^2``, each observed pixel ``(ud, vd)`` gives

        ``[(u - cx) r^2, (u - cx) r^4] [k1, k2]^T = ud - u``
        ``[(v - cy) r^2, (v - cy) r^4] [k1, k2]^T = vd - v``

    which is exactly OpenCV's ``k1, k2`` (``x_d = x (1 + k1 r^2 + k2 r^4)``), skew included,
    because ``u - cx = fx x + skew y`` scales with the normalised point.

    Parameters
    ----------
    K : (3, 3) array
    poses : sequence of Pose
        ``cam_from_board`` per view.
    object_points : sequence of (n_i, 3) or (n_i, 2) arrays
        Board points (``Z = 0`` implied for 2 columns).
    image_points : sequence of (n_i, 2) arrays
        Observed (distorted) pixels.

    Returns
    -------
    (2,) array
        ``(k1, k2)``.

    Raises
    ------
    InputError
        Mismatched numbers of views or points, NaN, points behind the camera.
    DegenerateError
        All points at the principal point (no radial lever).
    """
    K = as_matrix(K, (3, 3), "K")
    poses = list(poses)
    obj = list(object_points)
    img = list(image_points)
    if not (len(poses) == len(obj) == len(img)):
        raise InputError(
            f"got {len(poses)} poses, {len(obj)} object point sets and {len(img)} image point "
            "sets; give one of each per view"
        )
    if not poses:
        raise InputError("zhang_distortion needs at least one view")
    checked = [as_view(X, uv, i) for i, (X, uv) in enumerate(zip(obj, img, strict=True))]
    return radial_from_views(K, np.stack([p.R for p in poses]), np.stack([p.t for p in poses]),
                             [X for X, _ in checked], [u for _, u in checked])


def radial_from_views(K: np.ndarray, R: np.ndarray, t: np.ndarray, object_points: list,
                      image_points: list) -> np.ndarray:
    """The least squares of :func:`zhang_distortion` on checked input: ``K (3, 3)``, poses
    ``R (V, 3, 3)``, ``t (V, 3)``, board points ``(n_i, 3)`` and pixels ``(n_i, 2)`` per view
    (what the calibration's own start has already validated).

    Raises
    ------
    InputError
        Points behind the camera.
    DegenerateError
        All points at one distance from the principal point.
    """
    counts = [X.shape[0] for X in object_points]
    X = np.concatenate(object_points)
    uv = np.concatenate(image_points)
    # every view at once: each point moved by its own view's pose
    view = np.repeat(np.arange(len(counts)), counts)
    Xc = np.einsum("nij,nj->ni", R[view], X) + t[view]
    behind = np.flatnonzero(Xc[:, 2] <= 0)
    if behind.size:
        i = int(view[behind[0]])
        raise InputError(f"view {i}: some points are behind the camera; check poses[{i}]")
    xy = Xc[:, :2] / Xc[:, 2:]
    r2 = sq_norms(xy)
    d = xy @ K[:2, :2].T  # ideal pixel minus principal point
    A = np.empty((2 * xy.shape[0], 2))
    A[0::2, 0] = d[:, 0] * r2
    A[0::2, 1] = d[:, 0] * r2**2
    A[1::2, 0] = d[:, 1] * r2
    A[1::2, 1] = d[:, 1] * r2**2
    y = (uv - (d + K[:2, 2])).reshape(-1)
    # lstsq's rank is matrix_rank's (the same SVD and tolerance): one factorisation, not two
    k, _, rank, _ = np.linalg.lstsq(A, y, rcond=None)
    if rank < 2:
        raise DegenerateError(
            "the points do not spread radially (all at one distance from the principal point); "
            "k1 and k2 cannot be separated - use points over the whole image"
        )
    return k
