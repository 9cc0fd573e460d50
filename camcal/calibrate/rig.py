"""Calibration of a camera rig: :func:`calibrate_rig`.

Initialisation: each camera's own calibration (or its given intrinsics, with the poses alone
refined), then the cameras' relative poses from the frames they share - a robust average over
the shared frames (Weiszfeld iterations of the geodesic rotation median and of the geometric
median of the translations), chained along the maximum spanning tree of the camera graph (edges
weighted by the number of shared frames) from camera 0. Then one joint refinement of every
camera's intrinsics, the extrinsics and the frame poses (:mod:`camcal.calibrate.problem`), the
outlier stage and the uncertainty, as for a single camera.
"""

from __future__ import annotations

import warnings
from collections.abc import Mapping

import numpy as np

from camcal._stats import median
from camcal.calibrate.fit import fit
from camcal.calibrate.initialise import Initial
from camcal.calibrate.problem import CameraBlock
from camcal.calibrate.projection import projection_model
from camcal.calibrate.result import RigResult
from camcal.calibrate.start import fit_camera, start_solution
from camcal.calibrate.summary import Summary, issue, validity_check
from camcal.calibrate.views import Views, check_views
from camcal.camera import Camera
from camcal.errors import DegenerateError, InputError, ModelErrorWarning
from camcal.geometry import so3
from camcal.geometry.pose import Pose
from camcal.rig import Rig

__all__ = ["calibrate_rig", "connect_cameras"]

_EXTRINSIC_NAMES = ("rx", "ry", "rz", "tx", "ty", "tz")
# Convergence of each camera's own fit: it only starts the joint one, which finishes the job.
_START_TOL = 1e-4
_START_ITERATIONS = 20


def _per_camera(value, names, what: str):
    if isinstance(value, Mapping):
        missing = [n for n in names if n not in value]
        extra = [n for n in value if n not in names]
        if missing or extra:
            raise InputError(f"{what} must name every camera {list(names)} (missing {missing}, "
                             f"unknown {extra}) or be one value for all")
        return {n: value[n] for n in names}
    return {n: value for n in names}


def _entry(e, name: str, f: int):
    """``(object_points, pixels)`` of one camera's view of one frame, or None."""
    if e is None:
        return None
    if hasattr(e, "ok") and hasattr(e, "pixels"):
        if not e.ok:
            return None
        return e.object_points, e.pixels
    if isinstance(e, tuple | list) and len(e) == 2:
        return e
    raise InputError(f"views[{name!r}][{f}] must be a Detection, an (object_points, pixels) "
                     f"pair or None, got {type(e).__name__}")


def _camera_views(views, names, image_sizes):
    lengths = {n: len(views[n]) for n in names}
    if len(set(lengths.values())) != 1:
        raise InputError(f"every camera needs one entry per frame (None where it did not see the "
                         f"board); got frame counts {lengths}")
    F = next(iter(lengths.values()))
    out = {}
    for n in names:
        entries = [_entry(e, n, f) for f, e in enumerate(views[n])]
        seen = [f for f, e in enumerate(entries) if e is not None]
        if not seen:
            raise InputError(f"camera {n!r} sees the board in none of the {F} frames; give its "
                             "views or leave the camera out")
        size = image_sizes[n]
        if size is None:
            dets = [views[n][f] for f in seen if hasattr(views[n][f], "image_size")]
            if not dets:
                raise InputError(f"image_sizes[{n!r}] is needed (the views are not Detections)")
            size = tuple(dets[0].image_size)
        v = check_views([entries[f][0] for f in seen], [entries[f][1] for f in seen], size)
        obj: list = [None] * F
        img: list = [None] * F
        for k, f in enumerate(seen):
            obj[f] = v.object_points[k]
            img[f] = v.image_points[k]
        out[n] = (Views(obj, img, v.image_size), seen, v)
    return out, F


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


def calibrate_rig(views, image_sizes=None, models="opencv5", fix=None, robust=None,
                  cameras=None, *, reject: bool = True, outlier_threshold: float = 5.5,
                  max_iterations: int = 100) -> RigResult:
    """Calibrate several cameras together from frames of a target seen by any of them.

    Parameters
    ----------
    views : dict name -> list
        One entry per frame (the same number for every camera): a ``Detection``, an
        ``(object_points (n, 3), pixels (n, 2))`` pair, or None where the camera did not see the
        board in that frame. The first camera defines the rig frame.
    image_sizes : (width, height) or dict name -> (width, height), optional
        Needed unless the views are Detections.
    models : str or dict name -> str
        Lens model per camera (any mix).
    fix : sequence of str or dict name -> sequence of str, optional
        Per camera, as ``calibrate``'s ``fix`` (``"intrinsics"`` fixes them all); default
        ``("skew",)``.
    robust : as for ``calibrate``
    cameras : dict name -> Camera, optional
        Known intrinsics, held fixed (only the extrinsics and poses are estimated for these).
    reject, outlier_threshold, max_iterations : as for ``calibrate``

    Returns
    -------
    RigResult

    Raises
    ------
    InputError
        Mismatched frame counts, a camera without views, unknown names, bad values.
    DegenerateError
        A camera is not connected to the others through shared frames (the message names it).
    """
    if not isinstance(views, Mapping) or not views:
        raise InputError("views must be a dict camera name -> list of per-frame views")
    names = list(views)
    sizes = _per_camera(image_sizes, names, "image_sizes")
    model_of = _per_camera(models, names, "models")
    fix_of = _per_camera(("skew",) if fix is None else fix, names, "fix")
    known = dict(cameras or {})
    unknown = [n for n in known if n not in names]
    if unknown:
        raise InputError(f"cameras names {unknown}, which are not in views {names}")
    for n, cam in known.items():
        if not isinstance(cam, Camera):
            raise InputError(f"cameras[{n!r}] must be a Camera, got {type(cam).__name__}")
        model_of[n] = cam.model
        if sizes[n] is None:
            sizes[n] = cam.image_size
    per, F = _camera_views(views, names, sizes)
    # 0. the camera graph must be connected: checked on which frames each camera sees, before
    # any work (the poses do not matter for it)
    spanning_tree(names, {n: set(per[n][1]) for n in names})
    # 1. each camera on its own
    own, blocks, inits, fixed_of = {}, [], [], {}
    for n in names:
        rig_views, seen, compact = per[n]
        f_n = ("intrinsics",) if n in known else fix_of[n]
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            # no outlier stage here: the joint fit judges every corner once, at a robust fit
            lens, fixed, _, fitted = fit_camera(compact, model_of[n], f_n, robust, False,
                                                outlier_threshold, known.get(n), True,
                                                _START_ITERATIONS, name=n, tol=_START_TOL)
        fixed_of[n] = fixed
        sol = fitted.sol
        # board poses of the views the camera's own fit kept, by frame number
        own[n] = {seen[v]: (sol.R[k], sol.t[k]) for k, v in enumerate(sol.obs.frames)}
        params = sol.cameras[0].params.copy()
        blocks.append(CameraBlock(n, lens, params, sol.cameras[0].free, sol.cameras[0].aspect,
                                  compact.image_size))
        inits.append(Initial(params, own[n], [], []))
    # 2. the cameras joined through the frames they share
    cam_from_rig = connect_cameras(names, own)
    frame_poses = {}
    for f in range(F):
        best = None
        for n in names:
            if f in own[n]:
                npts = per[n][0].object_points[f].shape[0]
                if best is None or npts > best[0]:
                    best = (npts, n)
        if best is not None:
            Rc, tc = cam_from_rig[best[1]]
            Rf, tf = own[best[1]][f]
            # rig_from_board = cam_from_rig^-1 @ cam_from_board
            frame_poses[f] = (Rc.T @ Rf, Rc.T @ (tf - tc))

    sol = start_solution([per[n][0] for n in names], inits, blocks,
                         np.stack([cam_from_rig[n][0] for n in names]),
                         np.stack([cam_from_rig[n][1] for n in names]), frame_poses)
    # 3. jointly
    fitted = fit(sol, robust, reject, outlier_threshold, False, max_iterations)
    counts = [[None if X is None else X.shape[0] for X in per[n][0].object_points]
              for n in names]
    summ = Summary(fitted, F, counts)
    return _rig_result(summ, names, fixed_of)


def _rig_result(summ: Summary, names, fixed_of) -> RigResult:
    sol, res = summ.sol, summ.sol.result
    prob = sol.problem
    cams = {n: Camera(cb.lens, params=cb.params, image_size=cb.image_size)
            for n, cb in zip(names, sol.cameras, strict=True)}
    poses = {n: (Pose.identity() if c == 0 else Pose._trusted(sol.cam_R[c], sol.cam_t[c]))
             for c, n in enumerate(names)}
    rig = Rig(cams, poses)
    # names of z, then the covariance in full-parameter coordinates for the intrinsics
    cov_names, blocks = [], []
    S = prob.n_shared
    T = np.zeros((0, S))
    rows = []
    for c, n in enumerate(names):
        cb = prob.cameras[c]
        o0, o1 = prob.intr_offsets[c], prob.intr_offsets[c + 1]
        B = prob.subs[c].basis
        free = [p for p in cb.lens.param_names if p in cb.free]
        for p in free:
            row = np.zeros(S)
            row[o0:o1] = B[cb.lens.param_names.index(p)]
            rows.append(row)
            cov_names.append(f"{n}.{p}")
    for c, n in enumerate(names):
        e = prob.ext_offsets[c]
        if e is None:
            continue
        for k, p in enumerate(_EXTRINSIC_NAMES):
            row = np.zeros(S)
            row[e + k] = 1.0
            rows.append(row)
            cov_names.append(f"{n}.{p}")
    T = np.array(rows) if rows else T
    cov = T @ summ.unc.classical @ T.T
    cov_v = T @ summ.unc.views @ T.T
    del blocks

    def std_of(C):
        out = {n: {} for n in names}
        sd = np.sqrt(np.abs(np.diag(C)))
        for name, s in zip(cov_names, sd, strict=True):
            cam, p = name.split(".", 1)
            out[cam][p] = float(np.degrees(s)) if p in ("rx", "ry", "rz") else float(s)
        return out

    msgs, model_msgs = [], []
    if res.status not in ("gradient", "cost", "step"):
        msgs.append(f"the optimiser did not converge ({res.message})")
    for c, n in enumerate(names):
        msgs += summ.messages(c, n)
        valid_msg, _ = validity_check(cams[n])
        if valid_msg:
            msgs.append(f"camera {n}: {valid_msg}")
        model_msgs += summ.model_error(c, n)
    issue(msgs, UserWarning, stacklevel=4)
    issue(model_msgs, ModelErrorWarning, stacklevel=4)
    return RigResult(
        rig=rig, rig_from_board=summ.poses, rms=summ.rms,
        per_camera_rms=dict(zip(names, summ.per_camera_rms, strict=True)),
        per_frame_rms=summ.per_frame_rms,
        residuals={n: summ.residuals[c] for c, n in enumerate(names)},
        outliers={n: summ.outliers[c] for c, n in enumerate(names)},
        covariance=cov, covariance_names=tuple(cov_names), std=std_of(cov), sigma=summ.unc.sigma,
        dof=summ.unc.dof, fixed=dict(fixed_of), status=res.status, message=res.message,
        iterations=sum(s.iterations for s in sol.stages), cost=res.cost, stages=sol.stages,
        warnings=msgs + model_msgs, covariance_views=cov_v, std_views=std_of(cov_v),
        model_error=model_msgs,
        projection={n: projection_model(summ, c) for c, n in enumerate(names)},
    )
