"""Stage 2b of calibration, for a rig: the cameras' relative poses from the frames they share.

Each camera's own fit gives its board poses; two cameras that see the same frame give one
estimate of their relative pose. The estimates are averaged robustly (the geodesic median of
the rotations and the geometric median of the translations) and chained along
the maximum spanning tree of the camera graph (edges weighted by the number of shared frames)
from camera 0, which defines the rig frame.
"""

from __future__ import annotations

import math

import numpy as np

from camcal._stats import median
from camcal.errors import DegenerateError
from camcal.geometry import so3

__all__ = ["connect_cameras", "frame_poses", "spanning_tree"]


def _rotation_median(Rs: np.ndarray, iterations: int = 4) -> np.ndarray:
    """Geodesic L1 mean of rotations ``(n, 3, 3)`` (Hartley et al., "Rotation averaging",
    IJCV 2013, algorithm 3), started at the mean of their quaternions.

    Hartley's Weiszfeld step is taken in the tangent space at the current mean. Here the
    tangent vectors ``log(R_i R^T)`` (those of ``q_i conj(q)`` on unit quaternions) are formed
    once per centring and their geometric median is solved there (:func:`_median_3d`); the
    mean then moves to it and the vectors are formed again. At the geodesic median that step is
    zero, and each centring shrinks it by a factor of the rotations' spread, so two or three
    centrings (``iterations`` at most) reach it."""
    q = so3.matrix_to_quaternion(Rs)  # (n, 4)
    # the start: the quaternions' mean, each taken on the hemisphere of the first (q and -q are
    # one rotation); only the iterations' speed depends on it, not where they end
    m = (q * np.where(q @ q[0] < 0.0, -1.0, 1.0)[:, None]).sum(axis=0)
    m /= math.sqrt(float(m @ m))
    for _ in range(iterations):
        v = so3.unit_quaternion_to_rotvec(q @ _times_conjugate(m))  # (n, 3) tangents
        step = _median_3d(v, np.zeros(3), 1e-10)
        if math.sqrt(float(step @ step)) < 1e-9:  # far below what the joint refinement starts from
            break
        m = _product(_exp_quaternion(step), m)  # exp(step) R
    return so3.quaternion_to_matrix(m)


def _times_conjugate(m: np.ndarray) -> np.ndarray:
    """The (4, 4) matrix ``A`` with ``p A = p conj(m)`` for row quaternions ``p`` (w, x, y, z)."""
    w, x, y, z = m[0], -m[1], -m[2], -m[3]  # conj(m)
    return np.array([[w, x, y, z], [-x, w, -z, y], [-y, z, w, -x], [-z, -y, x, w]])


def _exp_quaternion(r: np.ndarray) -> tuple:
    """:func:`camcal.geometry.so3.rotvec_to_quaternion` of one rotation vector ``(3,)`` in
    Python floats (the array function's overhead is most of its cost for one vector)."""
    x, y, z = (float(v) for v in r)
    theta = math.sqrt(x * x + y * y + z * z)
    k = 0.5 - theta * theta / 48.0 if theta < 1e-6 else math.sin(0.5 * theta) / theta
    return (math.cos(0.5 * theta), k * x, k * y, k * z)


def _product(a, b) -> np.ndarray:
    """The quaternion product ``a b`` (w, x, y, z): the rotation ``b``, then ``a``."""
    aw, ax, ay, az = a
    bw, bx, by, bz = b
    return np.array([aw * bw - ax * bx - ay * by - az * bz, aw * bx + ax * bw + ay * bz - az * by,
                     aw * by - ax * bz + ay * bw + az * bx, aw * bz + ax * by - ay * bx + az * bw])


def _median_3d(P: np.ndarray, x: np.ndarray, tol: float, iterations: int = 50) -> np.ndarray:
    """Geometric median of points ``P (n, 3)`` from ``x (3,)``, until a step is below ``tol``
    (absolute): Newton's method on the summed distances, which converges in a few steps where
    Weiszfeld's iteration converges linearly (tens of steps for a few frames, each a handful of
    array operations whose call overhead is the whole cost). A Newton step that does not lower
    the sum (far from the median, or next to a point, where the Hessian is nearly singular) is
    replaced by Weiszfeld's step."""
    eye = np.eye(3)
    D, d, f = _distances(x, P)
    for _ in range(iterations):
        w = 1.0 / d
        U = D * w[:, None]  # unit vectors from the points to x
        H = float(w.sum()) * eye - (U * w[:, None]).T @ U
        try:
            x_new = x - np.linalg.solve(H, U.sum(axis=0))
        except np.linalg.LinAlgError:
            x_new = (w @ P) / w.sum()
        D_new, d_new, f_new = _distances(x_new, P)
        if not f_new <= f:
            x_new = (w @ P) / w.sum()  # Weiszfeld's step from x
            D_new, d_new, f_new = _distances(x_new, P)
        step = x_new - x
        x, D, d, f = x_new, D_new, d_new, f_new
        if float(step @ step) < tol * tol:
            break
    return x


def _distances(x: np.ndarray, P: np.ndarray):
    """``x - P (n, 3)``, the distances ``(n,)`` (at least 1e-12) and their sum."""
    D = x - P
    d = np.maximum(np.sqrt(np.einsum("ij,ij->i", D, D)), 1e-12)
    return D, d, float(d.sum())


def _geometric_median(P: np.ndarray, iterations: int = 50) -> np.ndarray:
    """Geometric median of points ``(n, 3)`` from their componentwise median, to 1e-9
    relative (:func:`_median_3d`)."""
    x = median(P, axis=0)
    return _median_3d(P, x, 1e-9 * (1.0 + math.sqrt(float(x @ x))), iterations)


def spanning_tree(names, seen: dict) -> list:
    """The edges ``(src, dst, shared frames)`` of the maximum spanning tree of the camera graph
    from camera 0 (Prim's algorithm, weighted by the number of frames two cameras share), in
    the order they join it.

    Parameters
    ----------
    names : sequence of str
    seen : dict name -> set of frame numbers the camera saw

    Raises
    ------
    DegenerateError
        The graph is not connected; the message names the cameras that are cut off and the
        view that would join them.
    """
    names = list(names)
    shared = {}
    for i, a in enumerate(names):
        for b in names[i + 1:]:
            common = sorted(seen[a] & seen[b])
            if common:
                shared[(a, b)] = common
    done = {names[0]}
    edges = []
    while len(done) < len(names):
        best = None
        for (a, b), common in shared.items():
            for src, dst in ((a, b), (b, a)):
                if src in done and dst not in done and (best is None or len(common) > best[2]):
                    best = (src, dst, len(common), common)
        if best is None:
            cut = [n for n in names if n not in done]
            joined = [n for n in names if n in done]
            raise DegenerateError(
                f"cameras {cut} are not connected to camera {names[0]!r} through mutual "
                f"observations: no frame shows the board to one of {cut} and one of {joined} at "
                f"the same time; add a frame in which the board is seen by {cut[0]!r} and "
                f"{joined[-1]!r} together (the board in their overlapping field of view)")
        src, dst, _, common = best
        done.add(dst)
        edges.append((src, dst, common))
    return edges


def connect_cameras(names, poses: dict) -> dict:
    """``cam_from_rig`` of every camera from per-camera ``cam_from_board`` poses.

    Parameters
    ----------
    names : sequence of str
        Camera 0 defines the rig frame.
    poses : dict name -> dict frame -> (R (3, 3), t (3,))
        Each camera's board poses.

    Returns
    -------
    dict name -> (R (3, 3), t (3,))

    Raises
    ------
    DegenerateError
        The camera graph is not connected; the message names the cameras that are cut off and
        the view that would join them.
    """
    names = list(names)
    done = {names[0]: (np.eye(3), np.zeros(3))}
    for src, dst, common in spanning_tree(names, {n: set(poses[n]) for n in names}):
        Rs = np.stack([poses[src][f][0] for f in common])
        ts = np.stack([poses[src][f][1] for f in common])
        Rd = np.stack([poses[dst][f][0] for f in common])
        td = np.stack([poses[dst][f][1] for f in common])
        # dst_from_src = cam_from_board_dst @ cam_from_board_src^-1, per shared frame
        Rrel = Rd @ Rs.transpose(0, 2, 1)
        trel = td - np.einsum("fij,fj->fi", Rrel, ts)
        R = _rotation_median(Rrel)
        t = _geometric_median(trel)
        R0, t0 = done[src]
        done[dst] = (R @ R0, R @ t0 + t)
    return {n: done[n] for n in names}


def frame_poses(names, cam_from_rig: dict, own: dict, counts: dict, n_frames: int) -> dict:
    """``rig_from_board`` of every frame some camera's own fit placed, from the camera that saw
    most of its corners: ``rig_from_board = cam_from_rig^-1 @ cam_from_board``.

    Parameters
    ----------
    names : sequence of str
    cam_from_rig : dict name -> (R (3, 3), t (3,))
    own : dict name -> dict frame -> (R, t)
        Each camera's board poses.
    counts : dict name -> list of int or None
        Corners per frame.
    n_frames : int

    Returns
    -------
    dict frame -> (R (3, 3), t (3,))
    """
    out = {}
    for f in range(n_frames):
        best = None
        for n in names:
            if f in own[n]:
                npts = counts[n][f]
                if best is None or npts > best[0]:
                    best = (npts, n)
        if best is not None:
            Rc, tc = cam_from_rig[best[1]]
            Rf, tf = own[best[1]][f]
            out[f] = (Rc.T @ Rf, Rc.T @ (tf - tc))
    return out
