"""Stages 1-4 for one camera on its own (:func:`fit_camera`), and the state every fit starts from:
the observations of the cameras' kept views and the solution at their starts.

A single camera's own fit *is* its calibration; a rig's cameras are each fitted on their own
(loosely, without the outlier stage) only to start the joint fit
(:mod:`camcal.calibration.driver`).
"""

from __future__ import annotations

from dataclasses import replace

import numpy as np

from camcal import models
from camcal._dataclass import dataclass
from camcal._stats import unique_indices
from camcal.calibration.fit import Fit, fit
from camcal.calibration.initialise import Initial, initialise
from camcal.calibration.options import CalibrationOptions, CameraSpec
from camcal.calibration.problem import CameraBlock, Observations
from camcal.calibration.refine import Solution
from camcal.calibration.views import Views, resolve_fix
from camcal.calibration.warp import BoardWarp
from camcal.camera import Camera
from camcal.errors import CalibrationError, InputError
from camcal.models.base import Model

__all__ = ["CameraStart", "observations", "start_solution", "fit_camera", "check_determined"]

# Convergence of a rig camera's own fit: it only starts the joint one, which finishes the job.
_START_TOL = 1e-4
_START_ITERATIONS = 20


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
                   cam_R=None, cam_t=None, frame_poses=None, warp: bool = False) -> Solution:
    """The solution at the closed-form start: each camera's kept views; frame poses from
    ``frame_poses`` (frame -> (R, t)) or, for one camera, from its initialisation; with
    ``warp``, a flat board whose flex the last stage estimates."""
    keep = [sorted(init.poses) for init in inits]
    obs = observations(per_camera, keep)
    C = len(blocks)
    if frame_poses is None:
        frame_poses = inits[0].poses
    R = np.stack([frame_poses[f][0] for f in obs.frames])
    t = np.stack([frame_poses[f][1] for f in obs.frames])
    cam_R = np.tile(np.eye(3), (C, 1, 1)) if cam_R is None else cam_R
    cam_t = np.zeros((C, 3)) if cam_t is None else cam_t
    flex = BoardWarp.of_points([X for v in per_camera for X in v.object_points]) if warp \
        else None
    return Solution(blocks, cam_R, cam_t, obs, R, t, warp=flex)


@dataclass(eq=False)  # arrays: no field-wise ==
class CameraStart:
    """One camera fitted on its own: its model, what is held, its closed-form start and fit."""

    lens: Model
    fixed: tuple[str, ...]
    init: Initial
    fitted: Fit


@dataclass(frozen=True)
class _Settings:
    """How :func:`fit` runs for one camera's own fit."""

    robust: object
    reject: bool
    threshold: float
    stages: bool
    max_iterations: int
    tol: float | None
    warp: bool = False

    def run(self, sol: Solution) -> Fit:
        return fit(sol, self.robust, self.reject, self.threshold, self.stages,
                   self.max_iterations, self.tol)


def _settings(opts: CalibrationOptions, final: bool) -> _Settings:
    if final:
        return _Settings(opts.robust, opts.reject, opts.outlier_threshold, opts.stages,
                         opts.max_iterations, None, opts.board_warp)
    # no outlier stage in a rig camera's own fit: the joint fit judges every corner once, at
    # a robust fit
    return _Settings(opts.robust, False, opts.outlier_threshold, True, _START_ITERATIONS,
                     _START_TOL)


def fit_camera(views: Views, spec: CameraSpec, opts: CalibrationOptions,
               final: bool = True) -> CameraStart:
    """Stages 1-4 for one camera: closed form, refinement, robust loss, outlier stage.

    ``final``: this fit is the calibration (a single camera). Otherwise it starts a rig's joint
    fit and runs loosely (20 iterations per stage, tolerance 1e-4, no outlier stage).

    Raises
    ------
    InputError
        An ``initial_camera`` of another model, too few views for the free intrinsics.
    DegenerateError, CalibrationError
        From the stages.
    """
    lens = models.get(spec.model)
    if lens.initialisation == "seeded" and spec.initial_camera is None:
        return _fit_seeded(views, spec, opts, final)
    fixed, aspect = resolve_fix(lens, spec.held)
    initial_camera = spec.initial_camera
    if initial_camera is not None and initial_camera.model != lens.name:
        raise InputError(f"initial_camera has model {initial_camera.model!r}, not {lens.name!r}")
    free = tuple(n for n in lens.param_names if n not in fixed)
    init = initialise(views, lens, fixed, aspect, initial_camera)
    check_determined(init, lens, free, aspect)
    block = CameraBlock(spec.name, lens, init.params, free, aspect, views.image_size)
    run = _settings(opts, final)
    fitted = run.run(start_solution([views], [init], [block], warp=run.warp))
    if initial_camera is None and {"fx", "fy"} & set(free) and (
            _near_degenerate(init) or not fitted.sol.result.success):
        fitted = _restart(views, lens, fixed, aspect, init, block, fitted, run)
    return CameraStart(lens, fixed, init, fitted)


def _fit_seeded(views: Views, spec: CameraSpec, opts: CalibrationOptions,
                final: bool) -> CameraStart:
    """A seeded model (a splined one), as mrcal calibrates it: the lean ``seed_model`` in
    full (closed form, stages, outliers), this model fitted to its projection
    (:meth:`~camcal.models.base.Model.seed_from`), then refined on the corners the seed kept,
    from its poses: the model's first stage (the knots with the core held), then everything."""
    from camcal.calibration.selection import _model_fix

    lens = models.get(spec.model)
    seed_lens = models.get(lens.seed_model)
    seed = fit_camera(views, replace(spec, model=seed_lens.name,
                                     fix=_model_fix(seed_lens, spec.fix)), opts, final)
    fixed, aspect = resolve_fix(lens, spec.held)
    free = tuple(n for n in lens.param_names if n not in fixed)
    sol = seed.fitted.sol
    cb = sol.cameras[0]
    params = lens.seed_from(Camera(cb.lens, params=cb.params, image_size=views.image_size))
    block = CameraBlock(spec.name, lens, params, free, aspect, views.image_size)
    # the seed's stages stay in the record, named as such
    stages = [replace(st, name=f"{seed_lens.name} seed, {st.name}") for st in sol.stages]
    start = replace(sol, cameras=[block], problem=None, result=None, stages=stages)
    run = _settings(opts, final)
    fitted = fit(start, opts.robust, run.reject, run.threshold, True, run.max_iterations,
                 run.tol)
    init = Initial(params, seed.init.poses, seed.init.dropped, seed.init.notes,
                   seed.init.planar)
    return CameraStart(lens, fixed, init, fitted)


# Extra starts for a nearly fronto-parallel capture: scales of the closed-form focal length,
# and focal lengths in units of the image's larger side (a normal lens is about 1).
_FOCAL_RESTARTS = (0.8, 1.25)
_SIDE_RESTARTS = (0.6, 1.0, 1.6)
# Largest board tilt (degrees) below which a capture counts as nearly fronto-parallel.
_FRONTO_TILT = 20.0


def _restart(views: Views, lens: Model, fixed, aspect: bool, init: Initial,
             block: CameraBlock, fitted: Fit, run: _Settings) -> Fit:
    """The best of ``fitted`` and fits from other focal lengths.

    A nearly fronto-parallel capture leaves the focal length weakly tied to the data and the
    cost can have more than one minimum (and the closed form is least reliable there): start
    again from other focal lengths and keep the lowest cost.
    """
    f0 = float(np.sqrt(init.params[0] * init.params[1]))
    side = float(max(views.image_size))
    starts = [f0 * k for k in _FOCAL_RESTARTS] + [side * k for k in _SIDE_RESTARTS]
    for f in starts:
        if abs(f / f0 - 1) < 0.1:
            continue
        p = init.params.copy()
        # square pixels and the image centre: the closed form's aspect and principal point are
        # as doubtful as its focal length here, and its distortion belongs to its K
        p[:2] = f
        p[2:4] = [(views.image_size[0] - 1) / 2.0, (views.image_size[1] - 1) / 2.0]
        if "skew" in block.free:
            p[4] = 0.0
        p[5:] = lens.default_dist()
        try:
            alt_init = initialise(views, lens, fixed, aspect,
                                  Camera(lens, params=p, image_size=views.image_size))
            alt = run.run(start_solution([views], [alt_init], [replace(block, params=p)],
                                         warp=run.warp))
        except CalibrationError:
            continue
        if _better_fit(alt, fitted):
            fitted = alt
    return fitted


def _better_fit(a_fit: Fit, b_fit: Fit) -> bool:
    """A converged solution beats one that is not; then the lower cost on as many corners."""
    a, b = a_fit.sol.result, b_fit.sol.result
    kept_a = np.count_nonzero(~a_fit.verdict.bad) if a_fit.verdict is not None else 0
    kept_b = np.count_nonzero(~b_fit.verdict.bad) if b_fit.verdict is not None else 0
    return bool((a.success and not b.success) or (
        a.success == b.success and a.cost < b.cost * (1.0 - 1e-9) and kept_a >= kept_b))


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
