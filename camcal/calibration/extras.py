"""Stage 6 of calibration: what was asked for on top of the fit, for every camera - the
leave-one-frame-out jackknife (:mod:`~camcal.calibration.jackknife`), profile-likelihood
intervals (:mod:`~camcal.calibration.profile`) and the cross-validation of two halves
(:mod:`~camcal.calibration.selection`).

Each adds its figures to the cameras' results and its messages to ``later`` as
``(text, category)`` pairs (category None: recorded, not issued), which the driver issues.
"""

from __future__ import annotations

from camcal.calibration.fit import Fit
from camcal.calibration.options import CalibrationOptions
from camcal.calibration.result import RigResult
from camcal.errors import CalibrationError, ModelErrorWarning

__all__ = ["add_uncertainty_extras", "add_cross_validation"]


def _prefix(result: RigResult, name: str) -> str:
    return "" if len(result.camera_results) == 1 else f"camera {name}: "


def add_uncertainty_extras(result: RigResult, fitted: Fit, opts: CalibrationOptions,
                           later: list) -> None:
    """The jackknife sigma and the profile-likelihood intervals, where asked for."""
    crs = list(result.camera_results.values())
    if opts.jackknife:
        from camcal.calibration.jackknife import jackknife_std

        for cr, std in zip(crs, jackknife_std(fitted.sol, fitted.loss), strict=True):
            cr.std_jackknife = std
    if opts.profile:
        from camcal.calibration.profile import profile_intervals, profile_notes

        for c, cr in enumerate(crs):
            cr.profile_interval, cr.profile_interval_views = profile_intervals(
                fitted.sol, fitted.loss, cr, result.sigma, camera=c)
            notes = profile_notes(cr.std, {n: cr.camera[n] for n in cr.std}, cr.profile_interval)
            later += [(_prefix(result, cr.name) + m, UserWarning) for m in notes]


def add_cross_validation(result: RigResult, fitted: Fit, cams, later: list) -> None:
    """The halves' verdict for every camera; a ratio above ``CROSS_RATIO`` is model-error
    evidence (:class:`~camcal.errors.ModelErrorWarning`)."""
    from camcal.calibration.selection import CROSS_RATIO, cross_validate
    from camcal.calibration.summary import next_richer_model

    crs = list(result.camera_results.values())
    try:
        if len(cams) == 1:
            # halves of the camera's views, numbered by frame as the fit is
            from camcal.calibration.selection import split_views

            cv0 = cams[0]
            ia, ib = split_views(cv0.compact)
            cvs = cross_validate(fitted, cv0.compact, ([cv0.seen[k] for k in ia],
                                                       [cv0.seen[k] for k in ib]))
        else:
            cvs = cross_validate(fitted, cams)
    except CalibrationError as exc:
        later.append((f"cross-validation was not possible: {exc}", UserWarning))
        return
    for cr, cv in zip(crs, cvs if isinstance(cvs, list) else [cvs], strict=True):
        cr.cross_validation = cv.to_dict()
        if cv.ratio <= CROSS_RATIO:
            continue
        richer = next_richer_model(cr.camera.model)
        msg = (f"{_prefix(result, cr.name)}two halves of the views calibrated apart differ by "
               f"{cv.ratio:.1f} x their predicted uncertainty ({cv.difference_rms:.3g} px RMS "
               f"over the central 80 % of the image against {cv.predicted_rms:.3g} px "
               "predicted): the lens model is too lean, or the board not flat; "
               + (f"try model {richer!r}" if richer else "try a model with more coefficients"))
        later.append((msg, ModelErrorWarning))
        cr.model_error.append(msg)
