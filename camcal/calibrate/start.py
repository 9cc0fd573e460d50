"""The state every driver starts from: the observations of the cameras' kept views and the
solution at their closed-form starts; and :func:`fit_camera`, stages 1-4 for one camera."""

from __future__ import annotations

import warnings
from dataclasses import replace

import numpy as np

from camcal import models
from camcal._stats import unique_indices
from camcal.calibrate.fit import fit
from camcal.calibrate.initialise import Initial, initialise
from camcal.calibrate.problem import CameraBlock, Observations
from camcal.calibrate.refine import Solution
from camcal.calibrate.views import Views, resolve_fix
from camcal.camera import Camera
from camcal.errors import CalibrationError, InputError
from camcal.models.base import Model

__all__ = ["observations", "start_solution", "fit_camera", "check_determined"]


def observations(per_camera: list[Views | None], keep: list[dict[int, int] | list[int]]
                 ) -> Observations:
    """Flat observations of cameras' kept views.

    Parameters
    ----------
    per_camera : list of Views
    keep : list, per camera, of the input view numbers to use.
    """
    Xs, us, cam, frame, n = [], [], [], [], []
    for c, (views, ids) in enumerate(zip(per_camera, keep, strict=True)):
        for i in ids:
            Xs.append(views.object_points[i])
            us.append(views.image_points[i])
            cam.append(c)
            frame.append(i)
            n.append(views.object_points[i].shape[0])
    # per-view labels, repeated over each view's points at once
    n = np.asarray(n, dtype=np.intp)
    frame_in = np.repeat(np.asarray(frame, dtype=np.intp), n)
    start = np.repeat(np.cumsum(n) - n, n)
    frames = unique_indices(frame_in)
    return Observations(np.concatenate(Xs), np.concatenate(us),
                        np.repeat(np.asarray(cam, dtype=np.intp), n),
                        np.searchsorted(frames, frame_in), np.arange(int(n.sum())) - start,
                        [int(f) for f in frames])


def start_solution(per_camera: list[Views], inits: list[Initial], blocks: list[CameraBlock],
                   cam_R=None, cam_t=None, frame_poses=None) -> Solution:
    """The solution at the closed-form start: each camera's kept views; frame poses from
    ``frame_poses`` (frame -> (R, t)) or, for one camera, from its initialisation."""
    keep = [sorted(init.poses) for init in inits]
    obs = observations(per_camera, keep)
    C = len(blocks)
    if frame_poses is None:
        frame_poses = inits[0].poses
    R = np.stack([frame_poses[f][0] for f in obs.frames])
    t = np.stack([frame_poses[f][1] for f in obs.frames])
    cam_R = np.tile(np.eye(3), (C, 1, 1)) if cam_R is None else cam_R
    cam_t = np.zeros((C, 3)) if cam_t is None else cam_t
    return Solution(blocks, cam_R, cam_t, obs, R, t)


def fit_camera(views: Views, model, fix, robust, reject: bool, outlier_threshold: float,
               initial_camera: Camera | None, stages: bool, max_iterations: int, name="camera",
               stacklevel: int = 3, tol: float | None = None):
    """Stages 1-4 for one camera: ``(lens, fixed, Initial, Fit)``; warns on dropped views."""
    lens = models.get(model)
    fixed, aspect = resolve_fix(lens, fix)
    if initial_camera is not None and initial_camera.model != lens.name:
        raise InputError(f"initial_camera has model {initial_camera.model!r}, not {lens.name!r}")
    free = tuple(n for n in lens.param_names if n not in fixed)
    init = initialise(views, lens, fixed, aspect, initial_camera)
    check_determined(init, lens, free, aspect)
    for o in init.dropped:
        warnings.warn(f"view {o.view} dropped: {o.reason}", stacklevel=stacklevel)
    block = CameraBlock(name, lens, init.params, free, aspect, views.image_size)
    fitted = fit(start_solution([views], [init], [block]), robust, reject, outlier_threshold,
                 stages, max_iterations, tol)
    if initial_camera is None and {"fx", "fy"} & set(free) and (
            _near_degenerate(init) or not fitted.sol.result.success):
        # A nearly fronto-parallel capture leaves the focal length weakly tied to the data and
        # the cost can have more than one minimum (and the closed form is least reliable
        # there): start again from other focal lengths and keep the lowest cost.
        f0 = float(np.sqrt(init.params[0] * init.params[1]))
        side = float(max(views.image_size))
        starts = [f0 * k for k in _FOCAL_RESTARTS] + [side * k for k in _SIDE_RESTARTS]
        for f in starts:
            if any(abs(f / g - 1) < 0.1 for g in [f0]):
                continue
            p = init.params.copy()
            # square pixels and the image centre: the closed form's aspect and principal point
            # are as doubtful as its focal length here, and its distortion belongs to its K
            p[:2] = f
            p[2:4] = [(views.image_size[0] - 1) / 2.0, (views.image_size[1] - 1) / 2.0]
            if "skew" in free:
                p[4] = 0.0
            p[5:] = lens.default_dist()
            try:
                alt_init = initialise(views, lens, fixed, aspect,
                                      Camera(lens, params=p, image_size=views.image_size))
                alt = fit(start_solution([views], [alt_init], [replace(block, params=p)]),
                          robust, reject, outlier_threshold, stages, max_iterations, tol)
            except CalibrationError:
                continue
            a, b = alt.sol.result, fitted.sol.result
            kept_a = np.count_nonzero(~alt.verdict.bad) if alt.verdict is not None else 0
            kept_b = np.count_nonzero(~fitted.verdict.bad) if fitted.verdict is not None else 0
            # a converged solution beats one that is not; then the lower cost on as many corners
            if (a.success and not b.success) or (
                    a.success == b.success and a.cost < b.cost * (1.0 - 1e-9) and kept_a >= kept_b):
                fitted = alt
    return lens, fixed, init, fitted


# Extra starts for a nearly fronto-parallel capture: scales of the closed-form focal length,
# and focal lengths in units of the image's larger side (a normal lens is about 1).
_FOCAL_RESTARTS = (0.8, 1.25)
_SIDE_RESTARTS = (0.6, 1.0, 1.6)
# Largest board tilt (degrees) below which a capture counts as nearly fronto-parallel.
_FRONTO_TILT = 20.0


def _near_degenerate(init: Initial) -> bool:
    """Every board within 20 degrees of facing the camera (by the closed form's poses), or the
    closed form failed."""
    if any("closed form could not" in n for n in init.notes):
        return True
    R = np.stack([p[0] for p in init.poses.values()])
    tilt = np.degrees(np.arccos(np.clip(np.abs(R[:, 2, 2]), 0.0, 1.0)))
    return bool(np.max(tilt) < _FRONTO_TILT)


def check_determined(init: Initial, lens: Model, free, aspect: bool) -> None:
    """Refuse a planar capture with fewer views than its free intrinsic core needs.

    Each view of a plane gives two constraints on the intrinsic core (Zhang 2000, section 3.1),
    so ``V`` views determine at most ``2 V`` of ``fx, fy, cx, cy, skew`` (``aspect`` ties
    ``fx`` to ``fy``).

    Raises
    ------
    InputError
        Too few views; the message says how many are needed, or what to fix.
    """
    core = [n for n in ("fx", "fy", "cx", "cy", "skew") if n in free]
    if aspect and "fx" in core and "fy" in core:
        core.remove("fx")
    V = len(init.poses)
    if init.planar and len(core) > 2 * V:
        need = -(-len(core) // 2)
        raise InputError(
            f"{V} view(s) of a planar target determine at most {2 * V} of the intrinsics, but "
            f"{len(core)} are free ({', '.join(core)}); give at least {need} views with the board "
            "at different tilts, or fix some (e.g. fix=('skew', 'principal_point'), which holds "
            "the principal point at the image centre)")

