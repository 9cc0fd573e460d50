"""Camera calibration from target observations: :func:`calibrate` and :func:`calibrate_rig`.

Both are short drivers over one pipeline of named stages, each a module:

1. :mod:`~camcal.calibrate.views` - validate the observations and the names in ``fix=``;
2. :mod:`~camcal.calibrate.initialise` - closed-form starts, as each lens model declares
   (homographies and Zhang, the DLT, or the ray-based wide-angle start); for a rig, the
   cameras' relative poses from the frames they share (:mod:`~camcal.calibrate.rig`);
3. :mod:`~camcal.calibrate.refine` - Levenberg-Marquardt on one reprojection problem for
   cameras x frames (:mod:`~camcal.calibrate.problem`; a single camera is the case C = 1);
4. :mod:`~camcal.calibrate.outliers` - rejection that keeps clean data and reports model error;
5. :mod:`~camcal.calibrate.uncertainty` and :mod:`~camcal.calibrate.summary` - classical and
   view-robust covariances, RMS, residuals and warnings, in the
   :mod:`~camcal.calibrate.result` types.
"""

from __future__ import annotations

import importlib
import warnings

import numpy as np

from camcal.calibrate.initialise import Initial, initialise, initialise_fisheye, initialise_rays
from camcal.calibrate.outliers import robust_sigma
from camcal.calibrate.projection import projection_model
from camcal.calibrate.result import CalibrationResult, RigResult, Stage
from camcal.calibrate.start import fit_camera, observations, start_solution
from camcal.calibrate.summary import Summary, issue, next_richer_model, validity_check
from camcal.calibrate.views import Outlier, Views, check_views, resolve_fix
from camcal.camera import Camera
from camcal.errors import InputError, ModelErrorWarning
from camcal.models.base import Model

__all__ = [
    "CalibrationResult",
    "Initial",
    "Outlier",
    "RigResult",
    "Stage",
    "Views",
    "calibrate",
    "calibrate_rig",
    "check_views",
    "initialise",
    "initialise_fisheye",
    "initialise_rays",
    "observations",
    "fit_camera",
    "start_solution",
    "resolve_fix",
    "robust_sigma",
]


def __getattr__(name: str):
    # The rig driver is imported on first use: a single-camera calibration (the command
    # line's usual job) does not pay for it. Model ranking, cross-validation and the
    # jackknife are imported where they are asked for, in calibrate.
    if name == "calibrate_rig":
        return importlib.import_module("camcal.calibrate.rig").calibrate_rig
    raise AttributeError(f"module 'camcal.calibrate' has no attribute {name!r}")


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
        calibration (:mod:`camcal.calibrate.selection`), and ``opencv5`` is kept unless another
        is significantly better; the ranking is in ``model_ranking``.
    fix : sequence of str
        Parameters held at their initial value: names and groups (see :func:`resolve_fix`):
        ``"skew"``, ``"principal_point"`` (held at the image centre), ``"aspect"``,
        ``"focal"``, ``"tangential"``, ``"k3"``, ``"intrinsics"``, any parameter name. A given
        ``fix`` replaces the default ``("skew",)``: ``fix=("tangential",)`` estimates the skew.
    robust : None, "huber", "cauchy", (name, scale_px) or Loss
        Robust loss by IRLS. With a name only, the scale is twice the noise level estimated
        by the MAD of the residuals of a first least-squares solution.
    reject : bool
        Run the outlier stage (:mod:`camcal.calibrate.outliers`): corners far beyond the noise
        and unlike their neighbours are removed, views that do not fit are dropped, and the
        model is refined again; corners far beyond the noise that move with their neighbours
        are kept and reported as model error.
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
        uncertainty (``cross_validation``, :func:`camcal.calibrate.selection.compare_halves`);
        halves that differ by more than twice it raise
        :class:`~camcal.errors.ModelErrorWarning`.
    jackknife : bool
        Also estimate the intrinsics' sigma by the leave-one-view-out jackknife, warm-started
        from the solution (``std_jackknife``; :mod:`camcal.calibrate.jackknife`).
    profile : bool
        Also compute the profile-likelihood +-2 sigma interval of every free intrinsic
        (``profile_interval``, and the view-robust ``profile_interval_views``;
        :mod:`camcal.calibrate.profile`): each parameter held at trial values with everything
        else refined, warm-started. Honest where the linearised sigma is not (a curved cost
        valley, as the rational model's); a warning names the parameters whose interval is not
        ``theta +- 2 sigma``. Least squares only (``robust=None``).

    Returns
    -------
    CalibrationResult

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
    if profile and robust is not None:
        raise InputError("profile=True needs the least-squares fit (robust=None): the profile "
                         "of a Huber or Cauchy cost is not a likelihood; quote std_views for a "
                         "robust fit")
    views = check_views(object_points, image_points, image_size)
    ranking = None
    if isinstance(model, str) and model.lower() == "auto":
        if initial_camera is not None:
            raise InputError("model='auto' chooses the model; initial_camera fixes one - give "
                             "one or the other")

        def judge(v, m, f):
            return fit_camera(v, m, f, robust, reject, outlier_threshold, None, stages,
                              max_iterations)[3]

        from camcal.calibrate.selection import rank_models

        model, ranking = rank_models(views, _as_fix(fix), judge)
    result = _calibrate_views(views, model, fix, robust, reject, outlier_threshold,
                              initial_camera, stages, max_iterations, stacklevel=4,
                              jackknife=jackknife, halves=cross_validate, profile=profile)
    if ranking is not None:
        result.model_ranking = [s.to_dict() for s in ranking]
        note = (f"model 'auto' chose {model!r} by held-out reprojection error: "
                + ", ".join(f"{s.model} {s.rms:.4f} px" for s in ranking if np.isfinite(s.rms)))
        result.warnings.append(note)
    cv = result.cross_validation
    if cv is not None:
        from camcal.calibrate.selection import CROSS_RATIO

        if cv["ratio"] > CROSS_RATIO:
            richer = next_richer_model(result.camera.model)
            msg = (f"two halves of the views calibrated apart differ by {cv['ratio']:.1f} x "
                   f"their predicted uncertainty ({cv['difference_rms_px']:.3g} px RMS over the "
                   f"central 80 % of the image against {cv['predicted_rms_px']:.3g} px "
                   "predicted): the lens model "
                   f"is too lean, or the board not flat; "
                   + (f"try model {richer!r}" if richer else "try a model with more coefficients"))
            warnings.warn(msg, ModelErrorWarning, stacklevel=2)
            result.warnings.append(msg)
            result.model_error.append(msg)
    return result


def _as_fix(fix) -> tuple[str, ...]:
    return (fix,) if isinstance(fix, str) else tuple(fix or ())


def _calibrate_views(views, model, fix, robust, reject, outlier_threshold, initial_camera,
                     stages, max_iterations, stacklevel: int = 3,
                     jackknife: bool = False, halves: bool = False,
                     profile: bool = False) -> CalibrationResult:
    lens, fixed, init, fitted = fit_camera(views, model, fix, robust, reject, outlier_threshold,
                                           initial_camera, stages, max_iterations,
                                           stacklevel=stacklevel + 1)
    counts = [[X.shape[0] for X in views.object_points]]
    summ = Summary(fitted, views.n_views, counts)
    result = single_result(summ, views, init, fixed)
    result.views = views
    if jackknife:
        from camcal.calibrate.jackknife import jackknife_std

        result.std_jackknife = jackknife_std(fitted.sol, fitted.loss)
    if profile:
        from camcal.calibrate.profile import profile_intervals, profile_notes

        result.profile_interval, result.profile_interval_views = profile_intervals(
            fitted.sol, fitted.loss, result.std, result.std_views, result.sigma,
            result.covariance, result.covariance_names)
        notes = profile_notes(result.std, {n: result.camera[n] for n in result.std},
                              result.profile_interval)
        issue(notes, stacklevel=stacklevel)
        result.warnings += notes
    if halves:
        # the halves are warm-started from this fit (selection.cross_validate)
        from camcal.calibrate.selection import cross_validate

        result.cross_validation = cross_validate(fitted, views).to_dict()
    return result


def single_result(summ: Summary, views: Views, init: Initial, fixed) -> CalibrationResult:
    """The :class:`CalibrationResult` of a one-camera :class:`Summary`; issues its warnings."""
    sol, res = summ.sol, summ.sol.result
    cb = sol.cameras[0]
    camera = Camera(cb.lens, params=cb.params, image_size=views.image_size)
    names, cov = summ.camera_block_cov(0, "classical")
    _, cov_v = summ.camera_block_cov(0, "views")
    std = {n: float(v) for n, v in zip(names, np.sqrt(np.abs(np.diag(cov))), strict=True)}
    std_v = {n: float(v) for n, v in zip(names, np.sqrt(np.abs(np.diag(cov_v))), strict=True)}
    msgs = list(init.notes)
    if res.status not in ("gradient", "cost", "step"):
        msgs.append(f"the optimiser did not converge ({res.message}); the result may not be "
                    "a minimum - check the views or raise max_iterations")
    msgs += summ.messages(0)
    valid_msg, region = validity_check(camera)
    if valid_msg:
        msgs.append(valid_msg)
    model_msgs = summ.model_error(0)
    issue(msgs, UserWarning, stacklevel=4)
    issue(model_msgs, ModelErrorWarning, stacklevel=4)
    outliers = list(init.dropped) + summ.outliers[0]
    result = CalibrationResult(
        camera=camera, cam_from_board=summ.poses, rms=summ.rms,
        per_view_rms=summ.per_frame_rms[:, 0].copy(), residuals=summ.residuals[0],
        outliers=outliers, covariance=cov, covariance_names=tuple(names), std=std,
        sigma=summ.unc.sigma, dof=summ.unc.dof, fixed=tuple(fixed), status=res.status,
        message=res.message, iterations=sum(s.iterations for s in sol.stages), cost=res.cost,
        stages=sol.stages, warnings=msgs + model_msgs, initial_params=init.params,
        covariance_views=cov_v, std_views=std_v, rms_all=summ.rms_all,
        rejected_regions=summ.rejected_regions[0], model_error=model_msgs,
        projection=projection_model(summ, 0), validity=region,
    )
    return result
