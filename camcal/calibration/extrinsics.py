"""Stage 2b of calibration, for a rig: the cameras' relative poses from the frames they share.

Each camera's own fit gives its board poses; two cameras that see the same frame give one
estimate of their relative pose. The estimates are averaged robustly (Weiszfeld iterations of
the geodesic rotation median and of the geometric median of the translations) and chained along
the maximum spanning tree of the camera graph (edges weighted by the number of shared frames)
from camera 0, which defines the rig frame.
"""

from __future__ import annotations

import numpy as np

from camcal._stats import median
from camcal.errors import DegenerateError
from camcal.geometry import so3

__all__ = ["connect_cameras", "frame_poses", "spanning_tree"]


def _rotation_median(Rs: np.ndarray, iterations: int = 8) -> np.ndarray:
    """Geodesic L1 mean of rotations ``(n, 3, 3)`` by Weiszfeld iterations (Hartley et al.,
    "Rotation averaging", IJCV 2013, algorithm 3), started at the chordal mean."""
    U, _, Vt = np.linalg.svd(Rs.sum(axis=0))
    R = U @ np.diag([1.0, 1.0, np.sign(np.linalg.det(U @ Vt)) or 1.0]) @ Vt
    for _ in range(iterations):
        v = so3.log(Rs @ R.T)  # (n, 3) tangent vectors at R
        d = np.linalg.norm(v, axis=1)
        w = 1.0 / np.maximum(d, 1e-12)
        step = (w[:, None] * v).sum(axis=0) / w.sum()
        if np.linalg.norm(step) < 1e-9:  # far below what the joint refinement starts from
            break
        R = so3.exp(step) @ R
    return R


def _geometric_median(P: np.ndarray, iterations: int = 50) -> np.ndarray:
    """Geometric median of points ``(n, 3)`` by Weiszfeld iterations, to 1e-6 relative (a
    micrometre a metre away): far below what the joint refinement starts from (Weiszfeld
    converges linearly, so a tighter stop only costs iterations)."""
    x = median(P, axis=0)
    for _ in range(iterations):
        d = np.maximum(np.linalg.norm(P - x, axis=1), 1e-12)
        x_new = (P / d[:, None]).sum(axis=0) / (1.0 / d).sum()
        if np.linalg.norm(x_new - x) < 1e-6 * (1.0 + np.linalg.norm(x)):
            return x_new
        x = x_new
    return x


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
