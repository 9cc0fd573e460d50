"""Stage 2 of calibration: closed-form starts for the refinement.

Each lens model declares how it is seeded (:attr:`camcal.models.base.Model.initialisation`):

- ``"perspective"``: a planar target gives homographies and Zhang's intrinsics (Zhang, TPAMI
  2000, sections 3.1 and 3.3), a non-coplanar target the DLT and its decomposition (Hartley &
  Zisserman, 2nd ed., sections 7.1 and 6.2.4);
- ``"rays"``: an equidistant start found without a pinhole assumption
  (:func:`initialise_rays`), for wide-angle lenses.

Views that cannot be initialised are dropped with a reason. For a rig,
:func:`initialise_extrinsics` joins the cameras' own starts through the frames they share.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

from camcal._dataclass import dataclass
from camcal._stats import median, unique_indices
from camcal.calibration.views import Outlier, Views
from camcal.camera import Camera
from camcal.errors import DegenerateError, InputError
from camcal.geometry.pose import Pose
from camcal.linear import decompose_projection, dlt, zhang_intrinsics
from camcal.linear.homography import (
    homographies,
    ray_homographies,
    ray_homography,
)
from camcal.linear.pose import nearest_rotation, plane_from_points, poses_from_homographies
from camcal.linear.zhang import radial_from_views
from camcal.models.base import Model

__all__ = ["Initial", "initialise", "initialise_rays", "initialise_fisheye"]

# The closed forms only seed the optimiser; beyond this many views they gain nothing but time
# (Zhang's intrinsics, and his linear k1, k2).
_INIT_VIEWS = 30
_DIST_VIEWS = 10


def _image_centre(size) -> np.ndarray:
    return np.array([(size[0] - 1) / 2.0, (size[1] - 1) / 2.0])


def _plane(views: Views):
    """``(plane_from_board, planar)`` of the target over all views."""
    pose = plane_from_points(np.concatenate(views.object_points))
    return (Pose.identity(), False) if pose is None else (pose, True)


def _in_plane(views: Views, idx, plane_from_board: Pose) -> dict:
    """Board points of the views ``idx`` in the plane's own frame, ``(n, 2)`` each."""
    if np.array_equal(plane_from_board.R, np.eye(3)) and not np.any(plane_from_board.t):
        return {i: views.object_points[i][:, :2] for i in idx}
    return {i: plane_from_board.apply(views.object_points[i])[:, :2] for i in idx}


@dataclass(eq=False)  # arrays: no field-wise ==
class Initial:
    """Output of :func:`initialise`: a parameter vector, poses of the kept views and why the
    others were dropped."""

    params: np.ndarray
    poses: dict[int, tuple[np.ndarray, np.ndarray]]  # view -> (R, t) of cam_from_board
    dropped: list[Outlier]
    notes: list[str]
    planar: bool = True


def _subset(ids: list[int], n: int) -> list[int]:
    """Up to ``n`` views spread evenly over ``ids``."""
    if len(ids) <= n:
        return list(ids)
    pick = unique_indices(np.linspace(0, len(ids) - 1, n).round().astype(int))
    return [ids[k] for k in pick]


def _min_points(planar: bool) -> int:
    return 4 if planar else 6


def initialise(views: Views, lens: Model, fixed: Sequence[str], aspect: bool,
               initial_camera: Camera | None = None) -> Initial:
    """Closed-form start for every view that allows one, as the model declares it.

    ``"perspective"`` models: planar target - per-view homographies
    (:func:`camcal.linear.homography.homographies`), Zhang's intrinsics
    (:func:`camcal.zhang_intrinsics` on up to 30 views; with the principal point at the image
    centre when it is fixed, skew zero when fixed) and poses
    (:func:`camcal.linear.pose.poses_from_homographies`); then the model's ``linear_radial``
    pair by Zhang's linear least squares (section 3.3, :func:`camcal.zhang_distortion` on up to
    10 views). Non-coplanar target: per-view DLT and RQ decomposition; ``K`` is the median over
    views. ``"rays"`` models: :func:`initialise_rays`.

    Returns
    -------
    Initial

    Raises
    ------
    DegenerateError
        No view could be initialised.
    """
    if lens.initialisation == "rays":
        return initialise_rays(views, lens, fixed, aspect, initial_camera)
    plane_from_board, planar = _plane(views)
    dropped, notes = [], []
    n_min = _min_points(planar)
    idx = []
    for i, X in enumerate(views.object_points):
        if X.shape[0] < n_min:
            dropped.append(Outlier(i, None, f"only {X.shape[0]} points; a "
                                   f"{'planar' if planar else 'non-coplanar'} target needs "
                                   f"at least {n_min} per view"))
        else:
            idx.append(i)
    ctx = _Context(fixed, aspect, _image_centre(views.image_size),
                   None if initial_camera is None else initial_camera.K, dropped, notes)
    if planar:
        K, poses = _init_planar(views, idx, plane_from_board, ctx)
    else:
        K, poses = _init_dlt(views, idx, ctx)
    if not poses:
        reasons = "; ".join(f"view {o.view}: {o.reason}" for o in dropped)
        raise DegenerateError(f"no view could be initialised ({reasons})")
    p = np.zeros(lens.n_params)
    p[:5] = K[0, 0], K[1, 1], K[0, 2], K[1, 2], K[0, 1]
    if initial_camera is not None:
        p[5:] = initial_camera.params[5:]
    elif lens.linear_radial and not set(lens.linear_radial) & set(fixed):
        keep = _subset(sorted(poses), _DIST_VIEWS)
        try:
            # the views are checked (check_views): the least squares itself, on stacked poses
            k = radial_from_views(K, np.stack([poses[i][0] for i in keep]),
                                  np.stack([poses[i][1] for i in keep]),
                                  [views.object_points[i] for i in keep],
                                  [views.image_points[i] for i in keep])
            if np.all(np.isfinite(k)) and np.all(np.abs(k) < 10):
                for name, value in zip(lens.linear_radial, k, strict=True):
                    p[lens.param_names.index(name)] = value
        except (DegenerateError, InputError) as exc:
            notes.append(f"no linear {', '.join(lens.linear_radial)} start ({exc}); starting "
                         "from zero distortion")
    return Initial(p, poses, dropped, notes, planar)


@dataclass(eq=False)  # arrays: no field-wise ==
class _Context:
    """What the closed forms of one camera share: what is held, where the image centre is,
    given intrinsics ``K0`` (or None), and what they report (views dropped, notes)."""

    fixed: Sequence[str]
    aspect: bool
    centre: np.ndarray
    K0: np.ndarray | None
    dropped: list
    notes: list


def _init_planar(views, idx, plane_from_board: Pose, ctx: _Context):
    # Board points in the plane's own frame, so that a board not at Z = 0 works too:
    # cam_from_board = cam_from_plane @ plane_from_board.
    planes = _in_plane(views, idx, plane_from_board)
    Hl, why = homographies([planes[i] for i in idx], [views.image_points[i] for i in idx])
    Hs = {}
    for i, H, reason in zip(idx, Hl, why, strict=True):
        if H is None:
            ctx.dropped.append(Outlier(i, None, f"no homography: {reason}"))
        else:
            Hs[i] = H
    if not Hs:
        return None, {}
    ids = sorted(Hs)
    if ctx.K0 is not None:
        K = ctx.K0.copy()
    else:
        sub = _subset(ids, _INIT_VIEWS)
        K = _zhang_start(np.stack([Hs[i] for i in sub]), [planes[i] for i in sub],
                         [views.image_points[i] for i in sub], ctx, views.image_size)
    R, t, ok = poses_from_homographies(K, np.stack([Hs[i] for i in ids]))
    Rp, tp = plane_from_board.R, plane_from_board.t
    t = t + np.einsum("vij,j->vi", R, tp)
    R = R @ Rp
    poses = {}
    for k, i in enumerate(ids):
        if ok[k]:
            poses[i] = (R[k], t[k])
        else:
            ctx.dropped.append(Outlier(i, None, "no pose from the homography: the board is "
                                       "seen edge-on"))
    return K, poses


def _homography_rms(Hs, planes, pixels) -> float:
    """Median over views of the RMS distance between the pixels and their homography fit."""
    out = []
    for H, P, uv in zip(Hs, planes, pixels, strict=True):
        q = np.column_stack([P, np.ones(len(P))]) @ H.T
        with np.errstate(all="ignore"):
            fit = q[:, :2] / q[:, 2:3]
        out.append(np.sqrt(np.nanmean(np.sum((fit - uv) ** 2, axis=1))))
    return float(median(out)) if out else float("nan")


def _zhang_start(Hs, planes, pixels, ctx: _Context, size):
    fixed, aspect, centre, notes = ctx.fixed, ctx.aspect, ctx.centre, ctx.notes
    zero_skew = "skew" in fixed
    pp = centre if ("cx" in fixed and "cy" in fixed) else None
    attempts = [(zero_skew, pp), (True, pp), (True, centre)]
    K = None
    for zs, p in attempts:
        try:
            K = zhang_intrinsics(Hs, zero_skew=zs, principal_point=p, image_size=size)
        except (DegenerateError, InputError):
            continue
        if np.all(np.isfinite(K)) and K[0, 0] > 0 and K[1, 1] > 0:
            break
        K = None
    if K is None:
        f = float(max(size))
        K = np.array([[f, 0.0, centre[0]], [0.0, f, centre[1]], [0.0, 0.0, 1.0]])
        fit = _homography_rms(Hs, planes, pixels)
        if fit > 0.5:
            # A homography cannot follow a distorted board: its misfit is the distortion.
            why = (f"the lens distortion is strong (homographies fit the corners only to "
                   f"{fit:.2g} px RMS, and the closed form assumes a pinhole); the refinement, "
                   "which models the distortion, copes with this start")
        else:
            why = ("the views are nearly parallel to the image plane; add views with the board "
                   "tilted 30-50 degrees in different directions")
        notes.append(f"Zhang's closed form could not determine the focal length: {why}; "
                     f"started from f = {f:.0f} px, the image's larger side")
    if "skew" in fixed:
        K[0, 1] = 0.0
    if pp is not None:
        K[:2, 2] = centre
    if aspect:
        f = np.sqrt(K[0, 0] * K[1, 1])
        K[0, 0] = K[1, 1] = f
    return K


def _init_dlt(views, idx, ctx: _Context):
    fixed, centre, K0, dropped = ctx.fixed, ctx.centre, ctx.K0, ctx.dropped
    Ks, poses = {}, {}
    for i in idx:
        try:
            M = dlt(views.object_points[i], views.image_points[i])
            Ki, pose = decompose_projection(M)
        except DegenerateError as exc:
            dropped.append(Outlier(i, None, f"no DLT: {exc}"))
            continue
        depth = views.object_points[i] @ pose.R[2] + pose.t[2]
        if np.mean(depth > 0) < 0.5:
            # M ~ K [R | t] with det R = -1: no rigid motion puts the points in front.
            dropped.append(Outlier(i, None, (
                "the target's coordinates are mirrored (a left-handed frame): with det R = +1 "
                "the points fall behind the camera; flip one axis of object_points (e.g. Z -> -Z)"
            )))
            continue
        Ks[i] = Ki
        poses[i] = (pose.R, pose.t)
    if not poses:
        return None, {}
    K = median(np.array(list(Ks.values())), axis=0) if K0 is None else K0.copy()
    if "skew" in fixed and K0 is None:
        K[0, 1] = 0.0
    if "cx" in fixed and "cy" in fixed and K0 is None:
        K[:2, 2] = centre
    if K0 is not None or len(Ks) > 1:
        # Re-derive each pose for the common K: [R | t] ~ K^-1 M, made a rotation.
        for i in poses:
            Mi = Ks[i] @ np.hstack([poses[i][0], poses[i][1][:, None]])
            A = np.linalg.solve(K, Mi)
            s = np.cbrt(np.linalg.det(A[:, :3]))
            poses[i] = (nearest_rotation(A[:, :3] / s), A[:, 3] / s)
    return K, poses


def _equidistant_rays(uv: np.ndarray, f: float, centre: np.ndarray) -> np.ndarray:
    m = (uv - centre) / f
    theta = np.linalg.norm(m, axis=1)
    s = np.where(theta > 0, np.sin(theta) / np.where(theta > 0, theta, 1.0), 1.0)
    return np.column_stack([m * s[:, None], np.cos(theta)])


def _fisheye_scores(fs: np.ndarray, planes: list, pixels: list, centre: np.ndarray):
    """Sum over views of the ray homographies' departure from orthonormal first columns, for
    each equidistant focal length in ``fs`` (F,): :func:`camcal.linear.homography.
    ray_homographies` batched over F x V (views zero-padded to a common point count)."""
    V, n = len(planes), max(p.shape[0] for p in planes)
    P = np.zeros((V, n, 2))
    U = np.zeros((V, n, 2))
    mask = np.zeros((V, n))
    for v, (Pv, uv) in enumerate(zip(planes, pixels, strict=True)):
        P[v, : len(Pv)] = Pv
        U[v, : len(Pv)] = uv
        mask[v, : len(Pv)] = 1.0
    m = (U - centre)[None] / fs[:, None, None, None]  # (F, V, n, 2)
    theta = np.linalg.norm(m, axis=-1)
    sinc = np.sin(theta) / np.where(theta > 0, theta, 1.0)
    sinc = np.where(theta > 0, sinc, 1.0)
    a = np.concatenate([m * sinc[..., None], np.cos(theta)[..., None]], axis=-1)
    H = ray_homographies([p[: int(w.sum())] for p, w in zip(P, mask, strict=True)], a, mask)
    h1, h2 = H[..., 0], H[..., 1]
    n1, n2 = np.sum(h1 * h1, -1), np.sum(h2 * h2, -1)
    err = ((n1 - n2) / (n1 + n2)) ** 2 + np.sum(h1 * h2, -1) ** 2 / (n1 * n2)
    return err.sum(axis=1)


def _orthonormality_error(H: np.ndarray) -> float:
    h1, h2 = H[:, 0], H[:, 1]
    n1, n2 = h1 @ h1, h2 @ h2
    return float(((n1 - n2) / (n1 + n2)) ** 2 + (h1 @ h2) ** 2 / (n1 * n2))


def initialise_rays(views: Views, lens: Model, fixed: Sequence[str], aspect: bool,
                    initial_camera: Camera | None = None) -> Initial:
    """Start for wide-angle lenses that does not assume a pinhole (no pixel homography).

    With the principal point at the image centre and the equidistant projection
    ``r = f theta`` (Kannala & Brandt 2006, eq. 3, all ``k = 0``), every pixel has a ray on the
    unit sphere, valid up to 180 degrees off the axis. For the right ``f`` the rays of a planar
    board satisfy ``ray ~ [r1 r2 t] [X, Y, 1]^T`` with orthonormal ``r1, r2``; ``f`` is found by
    a one-dimensional search minimising the departure of the ray homographies' first two columns
    from orthonormality (Zhang's two constraints with ``K = I``). The poses then follow from the
    same ray homographies. Only planar targets are supported.

    Returns
    -------
    Initial

    Raises
    ------
    DegenerateError
        A non-coplanar target, or no view could be initialised.
    """
    plane_from_board, planar = _plane(views)
    if not planar:
        raise DegenerateError(
            f"the ray-based initialisation of {lens.name!r} supports planar targets only (its "
            "poses come from ray homographies); calibrate with a planar board"
        )
    dropped, notes = [], []
    idx = []
    for i, X in enumerate(views.object_points):
        if X.shape[0] < 4:
            dropped.append(Outlier(i, None, f"only {X.shape[0]} points; need at least 4"))
        else:
            idx.append(i)
    if not idx:
        raise DegenerateError("no view has the 4 points a fisheye start needs")
    planes = _in_plane(views, idx, plane_from_board)
    if initial_camera is not None:
        f0 = 0.5 * (initial_camera.params[0] + initial_camera.params[1])
        centre = initial_camera.params[2:4].copy()
    else:
        centre = _image_centre(views.image_size)
        # The search uses up to 8 views spread over the list, all candidate f at once.
        probe = idx[:: max(1, len(idx) // 8)][:8]
        P = [planes[i] for i in probe]
        U = [views.image_points[i] for i in probe]
        # f from half the diagonal / pi to 4x the half diagonal: fields of view (at the image
        # corners) from 360 down to about 29 degrees; then a finer grid around the best.
        half_diag = 0.5 * float(np.hypot(*views.image_size))
        grid = np.geomspace(half_diag / np.pi, 4.0 * half_diag, 48)
        k = int(np.argmin(_fisheye_scores(grid, P, U, centre)))
        fine = np.linspace(grid[max(k - 1, 0)], grid[min(k + 1, grid.size - 1)], 48)
        f0 = float(fine[np.argmin(_fisheye_scores(fine, P, U, centre))])
    poses = {}
    for i in idx:
        H = ray_homography(planes[i], _equidistant_rays(views.image_points[i], f0, centre))
        n1, n2 = np.linalg.norm(H[:, 0]), np.linalg.norm(H[:, 1])
        lam = 1.0 / np.sqrt(n1 * n2)
        r1, r2 = lam * H[:, 0], lam * H[:, 1]
        Q = np.column_stack([r1, r2, np.cross(r1, r2)])
        if np.linalg.svd(Q, compute_uv=False)[2] <= 1e-9:
            dropped.append(Outlier(i, None, "the board is seen edge-on"))
            continue
        pose = Pose(nearest_rotation(Q), lam * H[:, 2]) @ plane_from_board
        poses[i] = (pose.R, pose.t)
    if not poses:
        raise DegenerateError("no view could be initialised (all boards seen edge-on)")
    p = np.zeros(lens.n_params)
    p[:4] = f0, f0, centre[0], centre[1]
    if initial_camera is not None:
        p[:] = initial_camera.params
    else:
        # the model's own coefficients closest to the equidistant start it was found with
        half_diag = 0.5 * float(np.hypot(*views.image_size))
        p[5:] = lens.initial_dist(half_diag / f0)
    return Initial(p, poses, dropped, notes)


#: The former name of :func:`initialise_rays` (the fisheye model was its first user).
initialise_fisheye = initialise_rays
