"""From a request to written results: gather the detections, calibrate, check, write.

:func:`run` is what ``camcal calibrate`` does (one camera, or a rig with ``--camera``) and what
each job of a batch (:mod:`camcal.fleet`) does: the same stages in the same order, so the two
write the same camera file from the same inputs.

1. the detections (:mod:`camcal.workflow.sources`: images detected, a corners file read, a
   video triaged, a rig's frames paired);
2. the views (one camera: those that found the target, one image size; a chessboard larger
   than the spec stops here);
3. the calibration (:func:`camcal.calibrate` or :func:`camcal.calibrate_rig`), its warnings
   caught;
4. the checks of the result (:func:`check_result`: nothing is written for a result that
   cannot be right);
5. the files: camera or rig file, corners files, report.
"""

from __future__ import annotations

import warnings
from dataclasses import field, replace
from pathlib import Path

from camcal._dataclass import dataclass
from camcal.errors import CalibrationError, InputError
from camcal.workflow.request import Outputs, Request
from camcal.workflow.sources import (
    Gathered,
    found_views,
    gather_camera,
    gather_rig,
    views_to_calibrate,
)

__all__ = ["Outcome", "calibrate_quietly", "calibrate_views", "check_result", "rig_models",
           "run"]


@dataclass
class Outcome:
    """What :func:`run` did.

    Attributes
    ----------
    request : Request
    outputs : Outputs
    gathered : Gathered
        The detections.
    result : CalibrationResult or RigResult
    notes : list of str
        The calibration's warnings, each once.
    views : list of Detection, or dict name -> list
        What was calibrated from: one camera's found detections, in order; a rig's aligned
        detections per camera.
    image_size : (w, h) or None
        One camera's.
    output : Path or None
        The camera or rig file written (the native file beside, when the format asked for
        could not hold the camera).
    format : str or None
        Its format (one camera: as written; a rig: as asked).
    output_notes : list of str
        What writing that format changed or could not do.
    corners : dict name -> path
        A rig: each camera's corners file, as the rig file names them (given or written).
    written : list of (Path, str)
        Every file written and what it is, in order.
    selection : ViewSelection or None
        A video's informative view selection (:func:`camcal.select_views`), which chose
        ``views`` among the frames triage kept.
    selection_note : str or None
        Why a video's views were not selected (the selection failed: every kept frame was
        calibrated from).
    """

    request: Request
    outputs: Outputs
    gathered: Gathered
    result: object
    notes: list
    views: object
    image_size: tuple | None = None
    output: Path | None = None
    format: str | None = None
    output_notes: list = field(default_factory=list)
    corners: dict = field(default_factory=dict)
    written: list = field(default_factory=list)
    selection: object = None
    selection_note: str | None = None


def calibrate_quietly(fn, *args, **kwargs):
    """``fn(*args, **kwargs)`` (``camcal.calibrate`` or ``camcal.calibrate_rig``) with its
    warnings caught: ``(result, every warning's text once)``."""
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        res = fn(*args, **kwargs)
    notes = [str(w.message) for w in caught]
    for w in getattr(res, "warnings", None) or ():
        if w not in notes:
            notes.append(w)
    return res, notes


def check_result(res) -> None:
    """Raise CalibrationError when the solver did not converge, or when a camera's result
    cannot be right (:func:`camcal.calibration.summary.implausible`): nothing is written then,
    as a camera file that cannot be right is worse than none."""
    from camcal.calibration.summary import implausible

    rr = getattr(res, "rig_result", res)
    if not rr.success:
        raise CalibrationError(f"the solver did not converge ({rr.status}: {rr.message})")
    several = len(rr.camera_results) > 1
    problems = [(f"camera {n}: " if several else "") + p
                for n, cr in rr.camera_results.items() for p in implausible(cr)]
    if problems:
        raise CalibrationError("the result is implausible: " + "; ".join(problems))


def run(request: Request, outputs: Outputs | None = None, *, detect=None, triage=None,
        detected=None) -> Outcome:
    """Calibrate what ``request`` asks for and write ``outputs``.

    Parameters
    ----------
    request : Request
    outputs : Outputs, optional
        Default: nothing written.
    detect, triage : callable, optional
        :func:`camcal.detect` and :func:`camcal.capture.triage` or wrappers of them (the
        command line's progress bars); see :mod:`camcal.workflow.sources`.
    detected : list, or dict name -> list, optional
        The detections of every frame of the video(s), found elsewhere (a batch's chunks of
        frames); only with ``all_frames``: one camera's video, or a rig of videos paired by
        index.

    Returns
    -------
    Outcome

    Raises
    ------
    InputError, FormatError, DetectionError
        Bad input (nothing is written).
    CalibrationError
        The calibration failed or its result cannot be right (nothing is written).
    """
    outputs = outputs or Outputs()
    if request.is_rig:
        return _run_rig(request, outputs, detect, detected)
    return _run_camera(request, outputs, detect, triage, detected)


def stop_if_board_larger(dets, workers) -> None:
    """InputError when most images show a chessboard larger than the target spec."""
    from camcal.detection import check_board_size

    check = check_board_size(dets, workers=workers)
    if check.larger:
        raise InputError(check.message)


def _model_name(model) -> str:
    """A model's canonical name, or ``"auto"`` (checked before any work)."""
    from camcal import models

    if not isinstance(model, str):
        raise InputError(f"model must be a model name (one camera), got {model!r}")
    return "auto" if model.lower() == "auto" else models.get(model).name


def calibrate_views(ok: list, image_size, model: str, **options):
    """:func:`camcal.calibrate` on the found detections ``ok``, its warnings caught
    (:func:`calibrate_quietly`): ``(result, warnings)``."""
    from camcal.calibration import calibrate

    return calibrate_quietly(calibrate, [d.object_points for d in ok], [d.pixels for d in ok],
                             image_size, model=model, **options)


def _run_camera(req: Request, out: Outputs, detect, triage, detected) -> Outcome:
    model = _model_name(req.model)
    g = gather_camera(req, detect, triage, detected)
    ok, size = found_views(g.detections)
    stop_if_board_larger(g.detections, req.workers)
    sel = why = None
    if g.video and not req.all_frames:
        ok, sel, why = views_to_calibrate(ok, size, model, fix=req.fix,
                                          max_views=req.max_views)
    res, notes = calibrate_views(ok, size, model, **req.options)
    check_result(res)
    oc = Outcome(req, out, g, res, notes, ok, size, selection=sel, selection_note=why)
    _write_camera(oc)
    return oc


def _write_camera(oc: Outcome) -> None:
    from camcal import io

    out, res = oc.outputs, oc.result
    target = oc.gathered.target
    path = out.path(out.camera)
    if path is not None:
        fmt = out.format or io.format_from_path(path)
        # a format that cannot hold the result gets the native file beside it, not nothing
        path, fmt, why = io.save_camera_or_native(res, path, fmt, target=target)
        if why:
            oc.output_notes.append(why)
        oc.output_notes += io.format_notes(res.camera, fmt)
        oc.output, oc.format = path, fmt
        oc.written.append((path, "camera file"))
    if out.corners is not None:
        from camcal.detection import save_corners

        p = out.path(out.corners)
        save_corners(oc.gathered.detections, p)
        oc.written.append((p, "corners file"))
    _write_report(oc, oc.views)


def _write_report(oc: Outcome, corners) -> None:
    out = oc.outputs
    if out.report is not None:
        from camcal.report import write_report

        p = out.path(out.report)
        write_report(oc.result, p, corners=corners, command=out.command,
                     selection=oc.selection, guidance=_guidance(oc))
        oc.written.append((p, "report"))


def _guidance(oc: Outcome):
    """The report's "where to add views next" (:func:`camcal.guide` on the result; about a
    quarter of a second), or None where it cannot be given (no target spec, a result the
    guidance cannot linearise: then the report says the section is missing)."""
    from camcal.capture import guide

    if not oc.gathered.target:
        return None
    try:
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            return guide(oc.result, oc.gathered.target)
    except CalibrationError:
        return None


def rig_models(value, names: list[str], option: str = "--model"):
    """One model for every camera (``"opencv5"``), or one each: ``"left=opencv5,right=
    fisheye"`` or a mapping camera -> model naming every camera."""
    if isinstance(value, dict):
        unknown = [n for n in value if n not in names]
        missing = [n for n in names if n not in value]
        if unknown or missing:
            raise InputError(f"{option} {value!r}: give a model for each camera of {names}"
                             + (f" (unknown: {unknown})" if unknown else "")
                             + (f" (missing: {missing})" if missing else ""))
        return {n: str(value[n]) for n in names}
    if "=" not in value:
        return value
    out = {}
    for part in value.split(","):
        name, sep, v = part.partition("=")
        if not sep or name.strip() not in names:
            raise InputError(f"{option} {value!r}: give one value or NAME=VALUE for each camera "
                             f"of {names}")
        out[name.strip()] = v.strip()
    missing = [n for n in names if n not in out]
    if missing:
        raise InputError(f"{option} {value!r} names no value for camera(s) {missing}")
    return out


def _run_rig(req: Request, out: Outputs, detect, detected) -> Outcome:
    from camcal.calibration import calibrate_rig

    g = gather_rig(req, detect, detected)
    model = rig_models(req.model, list(g.views))
    sel = why = None
    if g.video and not req.all_frames:
        # a rig of videos: the frames are selected, each with every camera that sees it (a
        # frame seen by two cameras counts for the extrinsics); the corners files and the rig
        # file then hold the selected frames
        views, sel, why = views_to_calibrate(g.views, None, model, fix=req.fix,
                                             max_views=req.max_views)
        if sel is not None:
            keep = sorted(int(i) for i in sel)
            g = replace(g, detections=views, views=views,
                        numbers=[g.numbers[i] for i in keep])
    res, notes = calibrate_quietly(calibrate_rig, g.views, None, models=model, **req.options)
    check_result(res)
    oc = Outcome(req, out, g, res, notes, g.views, format=out.format, selection=sel,
                 selection_note=why)
    _write_rig(oc)
    return oc


def _write_rig(oc: Outcome) -> None:
    out, g = oc.outputs, oc.gathered
    path = out.path(out.camera)
    oc.corners = dict(g.files)
    if path is not None:
        from camcal.io import save_rig

        corners, written = _corners_files(path, out.format, g.detections, g.files)
        oc.written += [(p, "corners file") for p in written]
        if corners:
            oc.corners = corners
        save_rig(oc.result, path, out.format, target=g.target, views=g.views,
                 corners=corners or None)
        oc.output = path
        oc.written.append((path, "rig file"))
    _write_report(oc, g.views)


def _corners_files(out: Path, fmt, per: dict, files: dict) -> tuple[dict, list[Path]]:
    """Each camera's corners file for the native rig file, so that ``camcal report rig.yaml``
    can rebuild the residuals: the one given as its source, else the detections written
    beside the rig file as ``<rig>.<camera>.corners.json``. Other formats hold no such
    reference: nothing is written for them."""
    from camcal.io.rig import rig_format_from_path

    try:
        f = fmt or rig_format_from_path(out)
    except InputError:  # a folder: the formats that write one hold no corners reference
        return {}, []
    if f not in ("native", "json") or str(out) == "-":
        return {}, []
    from camcal.detection import save_corners

    written = []
    out_files = dict(files)
    for name, dets in per.items():
        if files.get(name) is None:
            p = out.with_name(f"{out.stem}.{name}.corners.json")
            save_corners(dets, p)
            written.append(p)
            out_files[name] = str(p)
    return out_files, written
