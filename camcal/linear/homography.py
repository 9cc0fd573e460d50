"""Plane-to-image homography by the normalised DLT (Hartley & Zisserman, section 4.4)."""

from __future__ import annotations

import numpy as np

from camcal._checks import as_points
from camcal._rows import norms
from camcal.errors import DegenerateError, InputError

__all__ = ["homography", "homographies", "normalizing_transform", "normalizing_transforms",
           "ray_homography", "ray_homographies"]


def normalizing_transforms(points: np.ndarray):
    """Hartley's isotropic normalisation of point sets ``(V, n, d)``, batched (H&Z 4.4.4).

    Returns
    -------
    T : (V, d+1, d+1) array
        Similarities that move each set's centroid to the origin and scale it so that the mean
        distance from it is ``sqrt(d)`` (scale 1 for a set whose points all coincide).
    normalised : (V, n, d) array
        The normalised points.
    """
    P = np.asarray(points, dtype=np.float64)
    d = P.shape[-1]
    n = P.shape[-2]
    # the centroid as a product with ones: NumPy's mean over the middle axis of (V, n, 2)
    # reduces 2-element rows one by one, many times slower
    c = (np.ones((1, n)) @ P) / max(n, 1)
    Pc = P - c
    mean_dist = np.mean(norms(Pc), axis=-1)
    s = np.sqrt(d) / np.where(mean_dist > 0, mean_dist, np.sqrt(d))
    T = np.zeros(P.shape[:-2] + (d + 1, d + 1))
    idx = np.arange(d)
    T[..., idx, idx] = s[..., None]
    T[..., :d, d] = -s[..., None] * c[..., 0, :]
    T[..., d, d] = 1.0
    return T, Pc * s[..., None, None]


def normalizing_transform(points: np.ndarray) -> np.ndarray:
    """Hartley's isotropic normalisation of ``(n, d)`` points (H&Z section 4.4.4).

    Returns the ``(d+1, d+1)`` similarity that moves the centroid to the origin and scales the
    points so that their mean distance from it is ``sqrt(d)``.

    Raises
    ------
    DegenerateError
        If all points coincide.
    """
    P = np.asarray(points, dtype=np.float64)
    if not np.any(P != P[:1]):
        raise DegenerateError(
            f"all {P.shape[0]} points coincide; spread the points over the target"
        )
    return normalizing_transforms(P[None])[0][0]


def _check_pair(a, b, dim_a: int, name_a: str, name_b: str, n_min: int):
    A = as_points(a, dim_a, name_a)
    B = as_points(b, 2, name_b)
    if A.ndim != 2 or B.ndim != 2:
        raise InputError(
            f"{name_a} and {name_b} must be 2-D arrays (n, {dim_a}) and (n, 2), "
            f"got shapes {A.shape} and {B.shape}"
        )
    if A.shape[0] != B.shape[0]:
        raise InputError(
            f"{name_b} has {B.shape[0]} points but {name_a} has {A.shape[0]}; "
            "give one pixel per point, in the same order"
        )
    if A.shape[0] < n_min:
        raise DegenerateError(f"got {A.shape[0]} point(s); at least {n_min} are needed")
    return A, B


def _collinear(P: np.ndarray, rel_tol: float = 1e-9) -> bool:
    """True if the 2-D points ``(n, 2)`` lie on one line (second singular value ~ 0)."""
    Q = P - P.mean(axis=0)
    s = np.linalg.svd(Q, compute_uv=False)
    return s[0] == 0 or s[1] <= rel_tol * s[0]


def homography(points_on_plane, pixels) -> np.ndarray:
    """Homography ``H`` with ``pixels ~ H [X, Y, 1]^T`` from ``n >= 4`` correspondences.

    The normalised DLT of Hartley & Zisserman (2003), algorithm 4.2: both point sets are
    normalised (isotropic scaling, section 4.4.4), the ``2n x 9`` system ``A h = 0`` is solved by
    the SVD of ``A`` (right singular vector of the smallest singular value), and the
    normalisation is undone. This is also Zhang (2000), appendix A, before refinement.

    Parameters
    ----------
    points_on_plane : (n, 2) array
        Target coordinates ``(X, Y)`` in the board plane ``Z = 0`` (any unit).
    pixels : (n, 2) array
        Their images, in pixels.

    Returns
    -------
    H : (3, 3) array
        Scaled so that ``H[2, 2] = 1`` (and, when ``H[2, 2]`` is near zero, to unit Frobenius
        norm with ``H[2, 2] >= 0``).

    Raises
    ------
    InputError
        Wrong shapes, mismatched lengths, NaN or inf.
    DegenerateError
        Fewer than 4 points; all points (on the plane or in the image) on one line; or a
        configuration that leaves the homography undetermined (rank of ``A`` below 8), e.g.
        three of four points collinear.
    """
    X, uv = _check_pair(points_on_plane, pixels, 2, "points_on_plane", "pixels", 4)
    n = X.shape[0]
    for P, name in ((X, "points_on_plane"), (uv, "pixels")):
        if _collinear(P):
            raise DegenerateError(
                f"all {n} {name} lie on one line; a homography needs points spread over the "
                "plane (at least 4, no 3 of 4 collinear)"
            )
    if n == 4:
        _check_no_three_collinear(X, "points_on_plane")
        _check_no_three_collinear(uv, "pixels")
    T1 = normalizing_transform(X)
    T2 = normalizing_transform(uv)
    Xn = X @ T1[:2, :2].T + T1[:2, 2]
    un = uv @ T2[:2, :2].T + T2[:2, 2]
    A = _homography_system(Xn, un)
    if A.shape[0] < 9:  # n = 4: pad to square so that Vt holds the null vector
        A = np.vstack([A, np.zeros((9 - A.shape[0], 9))])
    _, s, Vt = np.linalg.svd(A, full_matrices=False)
    # A has 9 columns; a unique solution needs rank 8, i.e. s[7] clearly above zero.
    if s[7] <= 1e-10 * s[0]:
        raise DegenerateError(
            f"the {n} correspondences do not determine a homography (three of four points "
            "collinear or repeated points); use at least 4 points with no 3 of any 4 on a line"
        )
    Hn = Vt[-1].reshape(3, 3)
    sh = np.linalg.svd(Hn, compute_uv=False)
    if sh[2] <= 1e-10 * sh[0]:
        raise DegenerateError(
            f"the best fit to the {n} correspondences is a singular matrix (points collinear "
            "in one set but not the other, or gross mismatches); check the point order"
        )
    H = np.linalg.solve(T2, Hn @ T1)
    if abs(H[2, 2]) > 1e-12 * np.linalg.norm(H):
        return H / H[2, 2]
    H = H / np.linalg.norm(H)
    return H if H[2, 2] >= 0 else -H


def _check_no_three_collinear(P: np.ndarray, name: str) -> None:
    """With exactly 4 points, a homography is determined only if no 3 of them are collinear."""
    scale = np.max(np.abs(P - P.mean(axis=0))) ** 2
    for skip in range(4):
        a, b, c = np.delete(P, skip, axis=0)
        area2 = abs((b[0] - a[0]) * (c[1] - a[1]) - (b[1] - a[1]) * (c[0] - a[0]))
        if area2 <= 1e-9 * scale:
            raise DegenerateError(
                f"three of the 4 {name} lie on one line (all but point {skip}); a homography "
                "from 4 points needs no 3 of them collinear - add points or move one"
            )


def _homography_system(X: np.ndarray, uv: np.ndarray) -> np.ndarray:
    """The ``2n x 9`` DLT matrix, two rows per correspondence (H&Z equation 4.3)."""
    n = X.shape[0]
    Xh = np.hstack([X, np.ones((n, 1))])
    z = np.zeros((n, 3))
    u = uv[:, :1]
    v = uv[:, 1:]
    r1 = np.hstack([Xh, z, -u * Xh])
    r2 = np.hstack([z, Xh, -v * Xh])
    A = np.empty((2 * n, 9))
    A[0::2] = r1
    A[1::2] = r2
    return A


def homographies(points_on_plane, pixels) -> tuple[list, list]:
    """Homographies of many views at once, each as :func:`homography` computes it.

    Views with the same number of points are solved together: the normalised DLT (Hartley &
    Zisserman, algorithm 4.2) with ``h33 = 1`` (section 4.1.2) by the 8x8 normal equations of
    the normalised system, batched. After Hartley's normalisation these are well conditioned and
    ``h33`` (the image of the board's centroid, in front of the camera) is far from zero. With
    ``p = (X, Y, 1)`` the rows of the system are ``(p, 0, -u p)`` and ``(0, p, -v p)``, so its
    Gram matrix is made of four 3x3 moment matrices: no ``2n x 9`` matrix is built. A view that
    is degenerate in the batch (points on a line, rank deficient) goes through
    :func:`homography` itself, which names the degeneracy.

    Parameters
    ----------
    points_on_plane : sequence of (n_i, 2) arrays
    pixels : sequence of (n_i, 2) arrays

    Returns
    -------
    H : list of (3, 3) arrays or None
        ``H[2, 2] = 1``; None for a view without a homography.
    reasons : list of str or None
        Why a view has none (the :class:`DegenerateError` message).
    """
    V = len(points_on_plane)
    Hs: list = [None] * V
    why: list = [None] * V
    by_n: dict[int, list[int]] = {}
    for i, P in enumerate(points_on_plane):
        by_n.setdefault(P.shape[0], []).append(i)
    for n, ids in by_n.items():
        T1, Pn = normalizing_transforms(np.stack([points_on_plane[i] for i in ids]))
        T2, Un = normalizing_transforms(np.stack([pixels[i] for i in ids]))
        p = np.concatenate([Pn, np.ones(Pn.shape[:-1] + (1,))], axis=-1)
        u, v = Un[..., 0:1], Un[..., 1:2]
        pt = p.transpose(0, 2, 1)
        S = pt @ p
        Su = pt @ (u * p)
        Sv = pt @ (v * p)
        Suv = pt @ ((u * u + v * v) * p)
        G = np.zeros((len(ids), 9, 9))
        G[:, 0:3, 0:3] = S
        G[:, 3:6, 3:6] = S
        G[:, 0:3, 6:9] = -Su
        G[:, 6:9, 0:3] = -Su
        G[:, 3:6, 6:9] = -Sv
        G[:, 6:9, 3:6] = -Sv
        G[:, 6:9, 6:9] = Suv
        # After the normalisation the 2x2 second moments are O(1): a small determinant means
        # the points are (nearly) collinear in the plane or in the image.
        spread = np.minimum(_second_moment_det(Pn), _second_moment_det(Un))
        good = (spread > 1e-6) & (n >= 5)
        h8 = np.zeros((len(ids), 8))
        try:
            h8[good] = np.linalg.solve(G[good, :8, :8], -G[good, :8, 8:9])[..., 0]
        except np.linalg.LinAlgError:
            good[:] = False
        Hn = np.concatenate([h8, np.ones((len(ids), 1))], axis=1).reshape(-1, 3, 3)
        H = np.linalg.solve(T2, Hn @ T1)
        with np.errstate(all="ignore"):
            H = H / H[:, 2:3, 2:3]
        good &= np.all(np.isfinite(H), axis=(1, 2))
        for k, i in enumerate(ids):
            if good[k]:
                Hs[i] = H[k]
                continue
            try:
                Hs[i] = homography(points_on_plane[i], pixels[i])
            except DegenerateError as exc:
                why[i] = str(exc)
    return Hs, why


def _second_moment_det(P: np.ndarray) -> np.ndarray:
    """``det(P^T P / n)`` per view of centred ``(V, n, 2)`` points."""
    n = P.shape[1]
    a = np.sum(P[..., 0] ** 2, axis=1) / n
    b = np.sum(P[..., 0] * P[..., 1], axis=1) / n
    c = np.sum(P[..., 1] ** 2, axis=1) / n
    return a * c - b * b


def ray_homography(points_on_plane: np.ndarray, rays: np.ndarray) -> np.ndarray:
    """``H`` with ``rays ~ H [X, Y, 1]`` (positive scale) by the DLT on ``ray x H p = 0``.

    The cross-product form (Hartley & Zisserman, 2nd ed., section 4.1, equation 4.1 with all
    three rows) holds for rays in any direction, including beyond 90 degrees off the axis,
    where a pixel homography has no meaning. The plane's points are normalised (section
    4.4.4); the null vector is the last right singular vector of the ``3n x 9`` system.

    Parameters
    ----------
    points_on_plane : (n, 2) array
    rays : (n, 3) array
        Directions (any length), one per point.

    Returns
    -------
    H : (3, 3) array, with ``sum_i rays_i . H p_i > 0``
    """
    P = points_on_plane
    T, Pn = normalizing_transforms(P[None])
    T, Pn = T[0], Pn[0]
    p = np.column_stack([Pn, np.ones(len(P))])
    a = rays
    z = np.zeros_like(p)
    A = np.vstack([
        np.hstack([z, -a[:, 2:3] * p, a[:, 1:2] * p]),
        np.hstack([a[:, 2:3] * p, z, -a[:, 0:1] * p]),
        np.hstack([-a[:, 1:2] * p, a[:, 0:1] * p, z]),
    ])
    _, _, Vt = np.linalg.svd(A, full_matrices=False)
    H = Vt[-1].reshape(3, 3) @ T
    if np.sum(np.einsum("ij,nj,ni->n", H, np.column_stack([P, np.ones(len(P))]), a)) < 0:
        H = -H
    return H


def ray_homographies(points_on_plane, rays: np.ndarray, mask: np.ndarray) -> np.ndarray:
    """:func:`ray_homography`'s system for many ray sets over the same views at once: each by
    the eigenvector of the smallest eigenvalue of its ``9 x 9`` Gram matrix (batched; the
    sign is left free).

    Parameters
    ----------
    points_on_plane : list of V (n_v, 2) arrays
    rays : (..., V, n, 3) array
        Ray sets over the views, each zero-padded to ``n`` points (zero rows leave a Gram
        matrix unchanged).
    mask : (V, n) array
        1 where a view has a point, 0 in the padding.

    Returns
    -------
    H : (..., V, 3, 3) array
    """
    V, n = mask.shape
    T = np.zeros((V, 3, 3))
    Pn = np.zeros((V, n, 3))
    for v, P in enumerate(points_on_plane):
        Tv, Pv = normalizing_transforms(P[None])
        T[v] = Tv[0]
        Pn[v, : len(P), :2] = Pv[0]
        Pn[v, : len(P), 2] = 1.0
    a = rays * mask[..., None]
    p = np.broadcast_to(Pn, a.shape)
    lead = a.shape[:-2]
    A = np.zeros(lead + (n, 3, 9))
    A[..., 0, 3:6] = -a[..., 2:3] * p
    A[..., 0, 6:9] = a[..., 1:2] * p
    A[..., 1, 0:3] = a[..., 2:3] * p
    A[..., 1, 6:9] = -a[..., 0:1] * p
    A[..., 2, 0:3] = -a[..., 1:2] * p
    A[..., 2, 3:6] = a[..., 0:1] * p
    A = A.reshape((-1, 3 * n, 9))
    _, vec = np.linalg.eigh(np.matmul(A.transpose(0, 2, 1), A))
    return vec[:, :, 0].reshape(lead + (3, 3)) @ T
