"""The one calibration pipeline: :func:`calibrate` (one camera) and :func:`calibrate_rig` (any
number) are conveniences over :func:`run`, and a single camera is a rig of one on every path.

Stages, each a module:

1. :mod:`~camcal.calibration.views` - validate the observations (per camera, per frame);
2. :mod:`~camcal.calibration.selection` - with ``model="auto"``, choose each camera's model by
   held-out error;
3. :mod:`~camcal.calibration.start` - each camera on its own: closed form
   (:mod:`~camcal.calibration.initialise`), refinement, robust loss, outlier stage. A single
   camera's own fit is its calibration; a rig's cameras are fitted loosely, joined through the
   frames they share (:mod:`~camcal.calibration.extrinsics`) and refined jointly
   (:mod:`~camcal.calibration.fit`: Levenberg-Marquardt on one reprojection problem for
   cameras x frames, :mod:`~camcal.calibration.problem`, then the outlier stage);
4. :mod:`~camcal.calibration.summary` and :mod:`~camcal.calibration.assemble` - classical and
   view-robust covariances, RMS, residuals and the warnings, in one
   :class:`~camcal.calibration.result.RigResult`;
5. :mod:`~camcal.calibration.extras` - what was asked for on top, for every camera: the
   jackknife, profile-likelihood intervals, cross-validation of two halves.

Every warning is issued once, at the end, attributed to the user's call (:mod:`camcal._warn`);
the BLAS runs on one thread inside (:mod:`camcal._threads`).
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import replace

import numpy as np

from camcal import _warn
from camcal._alloc import keep_freed_memory
from camcal._threads import blas_threads
from camcal.calibration.assemble import Messages, rig_result
from camcal.calibration.extras import add_cross_validation, add_uncertainty_extras
from camcal.calibration.extrinsics import connect_cameras, frame_poses, spanning_tree
from camcal.calibration.fit import Fit, fit, renumber
from camcal.calibration.initialise import Initial
from camcal.calibration.options import CalibrationOptions, CameraSpec
from camcal.calibration.problem import CameraBlock
from camcal.calibration.result import CalibrationResult, RigResult
from camcal.calibration.start import CameraStart, fit_camera, start_solution
from camcal.calibration.summary import Summary
from camcal.calibration.views import (
    CameraViews,
    check_rig_views,
    check_views,
    per_camera,
    single_camera,
)
from camcal.camera import Camera
from camcal.errors import InputError, ModelErrorWarning
from camcal.models.base import Model

__all__ = ["calibrate", "calibrate_rig", "run"]

_DEFAULTS = CalibrationOptions()


def _options(options: CalibrationOptions | None, **kw) -> CalibrationOptions:
    """``options``, or the keyword arguments as options; not both."""
    if options is None:
        return CalibrationOptions(**kw)
    if not isinstance(options, CalibrationOptions):
        raise InputError(f"options must be a CalibrationOptions, got {type(options).__name__}")
    given = [k for k, v in kw.items() if v != getattr(_DEFAULTS, k)]
    if given:
        raise InputError(f"give the options either as options= or as keywords, not both "
                         f"({', '.join(given)} given as keywords)")
    return options


def calibrate(
    object_points,
    image_points,
    image_size,
    model: str | Model = "opencv5",
    fix=("skew",),
    robust=None,
    *,
    reject: bool = True,
    outlier_threshold: float = 5.5,
    initial_camera: Camera | None = None,
    stages: bool = True,
    max_iterations: int = 100,
    cross_validate: bool = False,
    jackknife: bool = False,
    profile: bool = False,
    board_warp: bool = False,
    options: CalibrationOptions | None = None,
) -> CalibrationResult:
    """Calibrate one camera from views of a target (the input of ``cv2.calibrateCamera``).

    Parameters
    ----------
    object_points : sequence of (n_i, 3) arrays
        Target points per view, in the target's frame (any unit; the poses come out in it).
        ``(n_i, 2)`` means ``Z = 0``.
    image_points : sequence of (n_i, 2) arrays
        Their pixels (OpenCV convention: ``(0, 0)`` is the centre of the top-left pixel).
    image_size : (width, height)
    model : str or Model
        A name from ``camcal.models.names()``, or ``"auto"``: every registered model of the
        data's kind (perspective models for a normal lens; all of them for a wide one) is
        judged by its reprojection error on held-out views, warm-started from one ``opencv5``
        calibration (:mod:`camcal.calibration.selection`), and ``opencv5`` is kept unless
        another is significantly better; the ranking is in ``model_ranking``.
    fix : sequence of str
        Parameters held at their initial value: names and groups (see
        :func:`camcal.calibration.views.resolve_fix`): ``"skew"``, ``"principal_point"`` (held
        at the image centre), ``"aspect"``, ``"focal"``, ``"tangential"``, ``"k3"``,
        ``"intrinsics"``, any parameter name. A given ``fix`` replaces the default
        ``("skew",)``: ``fix=("tangential",)`` estimates the skew.
    robust : None, "huber", "cauchy", (name, scale_px) or Loss
        Robust loss by IRLS. With a name only, the scale is twice the noise level estimated
        by the MAD of the residuals of a first least-squares solution.
    reject : bool
        Run the outlier stage (:mod:`camcal.calibration.outliers`): corners far beyond the
        noise and unlike their neighbours are removed, views that do not fit are dropped, and
        the model is refined again; corners far beyond the noise that move with their
        neighbours are kept and reported as model error.
    outlier_threshold : float
        In robust sigmas of the residual norm.
    initial_camera : Camera, optional
        Start from these intrinsics (they also give the fixed values and the aspect ratio)
        instead of the closed form.
    stages : bool
        Refine stage by stage (a first stage with the model's ``start_free`` coefficients).
    max_iterations : int
        Per stage.
    cross_validate : bool
        Also calibrate two halves of the views (balanced for coverage; each warm-started from
        this calibration, on the corners it kept) and compare them against their predicted
        uncertainty (``cross_validation``, :func:`camcal.calibration.selection.compare_halves`);
        halves that differ by more than twice it raise
        :class:`~camcal.errors.ModelErrorWarning`.
    jackknife : bool
        Also estimate the intrinsics' sigma by the leave-one-view-out jackknife, warm-started
        from the solution (``std_jackknife``; :mod:`camcal.calibration.jackknife`).
    profile : bool
        Also compute the profile-likelihood +-2 sigma interval of every free intrinsic
        (``profile_interval``, and the view-robust ``profile_interval_views``;
        :mod:`camcal.calibration.profile`): each parameter held at trial values with everything
        else refined, warm-started. Honest where the linearised sigma is not (a curved cost
        valley, as the rational model's); a warning names the parameters whose interval is not
        ``theta +- 2 sigma``. Least squares only (``robust=None``).
    board_warp : bool
        Also estimate the board's flex: mrcal's two-parameter ``calobject_warp`` (the middle
        of the board standing out of the plane of its edges by ``board_warp`` along x and y,
        in the target's unit; :mod:`camcal.calibration.warp`), freed in the last stages after
        the planar closed forms (``board_warp``, ``board_warp_std`` in the result).
    options : CalibrationOptions, optional
        All of ``robust`` .. ``board_warp`` as one object, instead of the keywords.

    Returns
    -------
    CalibrationResult
        The single-camera view of the :class:`~camcal.calibration.result.RigResult`
        (``rig_result``) that ``calibrate_rig`` returns for the same camera.

    Raises
    ------
    InputError
        Bad input (shapes, lengths, NaN, image size, unknown model or ``fix`` names).
    DegenerateError
        No view can be initialised.
    CalibrationError
        The solver fails from the start (every corner behind the camera).

    Warns
    -----
    UserWarning
        A dropped view, a parameter combination the data do not determine, a failed closed
        form.
    ModelErrorWarning
        The residuals say the lens model is too lean (see :class:`camcal.errors.
        ModelErrorWarning`).
    """
    opts = _options(options, robust=robust, reject=reject, outlier_threshold=outlier_threshold,
                    stages=stages, max_iterations=max_iterations, cross_validate=cross_validate,
                    jackknife=jackknife, profile=profile, board_warp=board_warp)
    spec = CameraSpec("camera", model, fix, initial_camera)
    views = check_views(object_points, image_points, image_size)
    return CalibrationResult(run([single_camera(views)], [spec], opts))


def calibrate_rig(views, image_sizes=None, models="opencv5", fix=None, robust=None,
                  cameras=None, *, reject: bool = True, outlier_threshold: float = 5.5,
                  stages: bool = True, max_iterations: int = 100, cross_validate: bool = False,
                  jackknife: bool = False, profile: bool = False, board_warp: bool = False,
                  options: CalibrationOptions | None = None) -> RigResult:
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
        Lens model per camera (any mix; ``"auto"`` chooses a camera's model by held-out error).
    fix : sequence of str or dict name -> sequence of str, optional
        Per camera, as ``calibrate``'s ``fix`` (``"intrinsics"`` fixes them all); default
        ``("skew",)``.
    robust : as for ``calibrate``
    cameras : dict name -> Camera, optional
        Known intrinsics, held fixed (only the extrinsics and poses are estimated for these).
    reject, outlier_threshold, stages, max_iterations, cross_validate, jackknife, profile,
    board_warp, options : as for ``calibrate``; ``cross_validate``, ``jackknife`` and
        ``profile`` work on every camera (the halves are halves of the frames); the board's
        flex is one, shared by every camera that sees the board.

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
    opts = _options(options, robust=robust, reject=reject, outlier_threshold=outlier_threshold,
                    stages=stages, max_iterations=max_iterations, cross_validate=cross_validate,
                    jackknife=jackknife, profile=profile, board_warp=board_warp)
    if not isinstance(views, Mapping) or not views:
        raise InputError("views must be a dict camera name -> list of per-frame views")
    names = list(views)
    specs = _rig_specs(names, models, fix, cameras)
    sizes = per_camera(image_sizes, names, "image_sizes")
    for s in specs:
        if s.known and sizes[s.name] is None:
            sizes[s.name] = s.initial_camera.image_size
    return run(check_rig_views(views, sizes), specs, opts)


def _rig_specs(names, models, fix, cameras) -> list[CameraSpec]:
    model_of = per_camera(models, names, "models")
    fix_of = per_camera(("skew",) if fix is None else fix, names, "fix")
    known = dict(cameras or {})
    unknown = [n for n in known if n not in names]
    if unknown:
        raise InputError(f"cameras names {unknown}, which are not in views {names}")
    specs = []
    for n in names:
        cam = known.get(n)
        if cam is not None and not isinstance(cam, Camera):
            raise InputError(f"cameras[{n!r}] must be a Camera, got {type(cam).__name__}")
        specs.append(CameraSpec(n, model_of[n] if cam is None else cam.model, fix_of[n], cam,
                                known=cam is not None))
    return specs


def run(cams: list[CameraViews], specs: list[CameraSpec], opts: CalibrationOptions
        ) -> RigResult:
    """Calibrate the cameras ``cams`` (checked views, one :class:`CameraSpec` each).

    The stages of the module docstring; every warning is issued at the end.
    """
    keep_freed_memory()  # the solver's temporaries reused, not faulted in anew (camcal._alloc)
    with blas_threads(opts.blas_threads):
        if len(cams) > 1:
            # the camera graph must be connected: checked on which frames each camera sees,
            # before any work (the poses do not matter for it)
            spanning_tree([cv.name for cv in cams], {cv.name: set(cv.seen) for cv in cams})
        specs, rankings = _choose_models(cams, specs, opts)
        fitted, starts = _fit_cameras(cams, specs, opts)
        summ = Summary(fitted, cams[0].n_frames, [cv.counts() for cv in cams])
        result, msgs = rig_result(summ, cams, starts, _advice(fitted, cams, specs, opts))
        later: list[tuple[str, type[Warning] | None]] = []
        add_uncertainty_extras(result, fitted, opts, later)
        for name, (ranking, note) in rankings.items():
            result.camera_results[name].model_ranking = ranking
            later.append((note, None))
        if opts.cross_validate:
            add_cross_validation(result, fitted, cams, later)
    _finish(result, msgs, later)
    return result


def _finish(result: RigResult, msgs: Messages, later) -> None:
    """The result's warnings, in the order the stages found them, issued once."""
    result.warnings[:] = msgs.all + [m for m, _ in later]
    result.model_error[:] = msgs.model_error + [m for m, cat in later
                                                if cat is ModelErrorWarning]
    _warn.warn_all(msgs.general)
    _warn.warn_all(msgs.model_error, ModelErrorWarning)
    for m, cat in later:
        if cat is not None:
            _warn.warn(m, cat)


def _advice(fitted: Fit, cams, specs, opts):
    """``advice(c)`` for the model-error warnings: each remedy tried (``opts.advise``), or the
    untried next richer model."""
    if not opts.advise:
        return None
    from camcal.calibration.advice import advise

    return lambda c: advise(fitted.sol, c, cams[c], specs[c].fix, fitted.loss)


def _choose_models(cams, specs, opts) -> tuple[list[CameraSpec], dict]:
    """Each ``model="auto"`` camera's model, chosen on its own views by held-out error; and
    per such camera ``(ranking, note)``."""
    out, rankings = [], {}
    for cv, spec in zip(cams, specs, strict=True):
        if not spec.auto:
            out.append(spec)
            continue
        from camcal.calibration.selection import rank_models

        def judge(v, m, f, _name=spec.name):
            return fit_camera(v, CameraSpec(_name, m, f), opts).fitted

        model, ranking = rank_models(cv.compact, spec.fix, judge)
        who = "" if len(cams) == 1 else f"camera {cv.name}: "
        note = (f"{who}model 'auto' chose {model!r} by held-out reprojection error: "
                + ", ".join(f"{s.model} {s.rms:.4f} px" for s in ranking if np.isfinite(s.rms)))
        rankings[cv.name] = ([s.to_dict() for s in ranking], note)
        out.append(replace(spec, model=model))
    return out, rankings


def _fit_cameras(cams, specs, opts) -> tuple[Fit, list[CameraStart]]:
    """The fitted calibration and each camera's own start."""
    if len(cams) == 1:
        # a rig of one: its camera's own fit is the joint fit (there is nothing to join); its
        # views are numbered by frame where it did not see every frame
        start = fit_camera(cams[0].compact, specs[0], opts, final=True)
        seen = cams[0].seen
        if seen != list(range(len(seen))):
            start = replace(start, fitted=renumber(start.fitted, seen))
        return start.fitted, [start]
    starts = [fit_camera(cv.compact, spec, opts, final=False)
              for cv, spec in zip(cams, specs, strict=True)]
    fitted = fit(_joined(cams, starts, opts.board_warp), opts.robust, opts.reject,
                 opts.outlier_threshold, False, opts.max_iterations)
    return fitted, starts


def _joined(cams: list[CameraViews], starts: list[CameraStart], warp: bool = False):
    """The joint solution at the cameras' own fits, joined through the frames they share."""
    names = [cv.name for cv in cams]
    own, blocks, inits = {}, [], []
    for cv, st in zip(cams, starts, strict=True):
        sol = st.fitted.sol
        # board poses of the views the camera's own fit kept, by frame number
        own[cv.name] = {cv.seen[v]: (sol.R[k], sol.t[k]) for k, v in enumerate(sol.obs.frames)}
        cb = sol.cameras[0]
        params = cb.params.copy()
        blocks.append(CameraBlock(cv.name, cb.lens, params, cb.free, cb.aspect, cv.image_size))
        inits.append(Initial(params, own[cv.name], [], []))
    cam_from_rig = connect_cameras(names, own)
    poses = frame_poses(names, cam_from_rig, own, {cv.name: cv.counts() for cv in cams},
                        cams[0].n_frames)
    return start_solution([cv.by_frame for cv in cams], inits, blocks,
                          np.stack([cam_from_rig[n][0] for n in names]),
                          np.stack([cam_from_rig[n][1] for n in names]), poses, warp)
