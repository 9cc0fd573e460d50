"""The live session's calculations on the views kept so far: the selection, a calibration, the
guidance - and the calibration the "Calibrate" button asks for.

The views are a list of :class:`~camcal.Detection` for one camera, or for a rig a dict camera
name -> list with one entry per view (None where that camera did not see the board), as
:func:`camcal.select_views` and :func:`camcal.calibrate_rig` take them.

Both run the offline pipeline's library calls with its defaults, so a session replaying a
video keeps and calibrates exactly what the pipeline does on the file:
:func:`camcal.select_views` on the detections triage kept (every one a candidate), then
:func:`camcal.calibrate` on the chosen ones in the order chosen, then
:func:`camcal.guide` on that result. Views kept by hand (the page's space bar) are candidates
like the others and are always calibrated from, chosen or not: the user asked for them.

Each call takes the views as a list and returns plain values; nothing here holds a lock or a
thread, so the session runs them wherever suits it (a worker thread, off the page's event
loop).
"""

from __future__ import annotations

import contextlib
import math
import threading
import time
import warnings
from collections.abc import Mapping, Sequence
from pathlib import Path

import numpy as np

from camcal._dataclass import dataclass
from camcal.errors import CalibrationError, DegenerateError, InputError

__all__ = ["MIN_VIEWS", "Progress", "Summary", "calibrate_views", "choose", "progress",
           "progress_of", "summary"]

#: Fewer views than this and no calibration is tried (three poses fix a pinhole's intrinsics).
MIN_VIEWS = 3
#: Suggestions the page draws.
N_SUGGESTIONS = 3
# warnings.catch_warnings swaps process-wide state: two threads of a session inside it at once
# would let each other's warnings out (printed under the command's output) or lose them.
_QUIET = threading.Lock()


@contextlib.contextmanager
def _quiet():
    """Hold every warning back (the results carry theirs in ``.warnings``), one thread at a
    time; yields the list the warnings are recorded in."""
    with _QUIET, warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        yield caught


def n_views(dets) -> int:
    """Views in ``dets`` (a list, or a rig's dict of lists per view)."""
    if isinstance(dets, Mapping):
        return len(next(iter(dets.values()), []))
    return len(dets)


def _cameras(res) -> dict:
    """name -> Camera of a result (one camera: ``{"camera": res.camera}``)."""
    return dict(res.cameras) if hasattr(res, "cam_from_rig") else {"camera": res.camera}


def choose(dets, forced: Sequence[int] = ()) -> tuple[list[int], object | None]:
    """The views to calibrate from: :func:`camcal.select_views`'s choice, most informative
    first, then the ``forced`` ones it did not choose.

    Returns
    -------
    (indices, selection)
        ``selection`` is the :class:`~camcal.capture.ViewSelection` (its ``predicted`` is the
        worst-case projection uncertainty after each chosen view).
    """
    from camcal.capture import select_views

    sel = select_views({n: list(v) for n, v in dets.items()} if isinstance(dets, Mapping)
                       else list(dets))
    chosen = [int(i) for i in sel]
    chosen += [int(i) for i in forced if int(i) not in set(chosen)]
    return chosen, sel


def calibrate_views(dets, chosen: Sequence[int], model: str = "opencv5"):
    """``camcal.calibrate`` on ``dets[chosen]`` with its defaults (a rig: ``calibrate_rig``);
    returns ``(result, notes)``, every warning's text once."""
    from camcal.calibration import calibrate, calibrate_rig

    with _quiet() as caught:
        if isinstance(dets, Mapping):
            res = calibrate_rig({n: [v[i] for i in chosen] for n, v in dets.items()},
                                models=model)
        else:
            views = [dets[i] for i in chosen]
            res = calibrate([d.object_points for d in views],
                                   [d.pixels for d in views], views[0].image_size, model=model)
    notes = []
    for text in [str(w.message) for w in caught] + list(res.warnings or ()):
        if text not in notes:
            notes.append(text)
    return res, notes


@dataclass(eq=False)
class Progress:
    """Where the views so far stand (what the page shows while frames arrive).

    Attributes
    ----------
    n_candidates : int
        Views offered to the selection.
    chosen : list of int
        Indices of the views the selection keeps (with the ones kept by hand).
    worst : float or None
        Worst-case 1-sigma projection uncertainty over the image, pixels.
    enough : float or None
        The threshold below which the views are enough, pixels.
    is_enough : bool
    suggestions : list of dict
        The next poses: ``outline`` (k, 2) and ``corners`` (n, 2) pixels, ``description``,
        ``predicted`` (px).
    rms : float or None
        Of the calibration on the chosen views, pixels.
    message : str
        Why there is no figure yet (too few views, a failed calibration), else empty.
    seconds : float
        What the calculation took.
    result : CalibrationResult or None
    """

    n_candidates: int
    chosen: list
    worst: float | None = None
    enough: float | None = None
    is_enough: bool = False
    suggestions: list = None
    rms: float | None = None
    message: str = ""
    seconds: float = 0.0
    result: object = None

    def to_dict(self) -> dict:
        return {"n_candidates": self.n_candidates, "chosen": list(self.chosen),
                "worst_px": _num(self.worst), "enough_px": _num(self.enough),
                "is_enough": self.is_enough, "rms_px": _num(self.rms),
                "message": self.message, "seconds": round(self.seconds, 3),
                "suggestions": [{"outline": _round(s["outline"]),
                                 "outlines": {n: _round(o) for n, o in
                                              s.get("outlines", {}).items()},
                                 "description": s["description"],
                                 "predicted_px": _num(s["predicted"])}
                                for s in self.suggestions or ()]}


def _num(v):
    return None if v is None or not math.isfinite(v) else float(v)


def _round(a: np.ndarray) -> list:
    a = np.asarray(a, dtype=np.float64)
    return np.round(np.where(np.isfinite(a), a, -1e6), 1).tolist()


def progress(dets, target, forced: Sequence[int] = (), model: str = "opencv5",
             n: int = N_SUGGESTIONS) -> Progress:
    """Select, calibrate and guide on the views so far; never raises for want of views.

    Parameters
    ----------
    dets : list of Detection, or dict name -> list
        The views kept so far (triage's and the ones kept by hand): one camera's, or a rig's
        per camera (module docstring).
    target : Target
    forced : sequence of int
        Indices into ``dets`` kept by hand.
    model : str
    n : int
        Suggestions.
    """
    t0 = time.perf_counter()
    k = n_views(dets)
    if k < MIN_VIEWS:
        return Progress(k, list(range(k)),
                        message=f"{k} of the {MIN_VIEWS} views needed for a first "
                        "calibration: move the board through the picture",
                        seconds=time.perf_counter() - t0)
    try:
        with _quiet():
            chosen, _ = choose(dets, forced)
        res, _ = calibrate_views(dets, chosen, model)
        return progress_of(res, k, chosen, target, n, t0)
    except (InputError, DegenerateError, CalibrationError) as exc:
        return Progress(k, list(range(k)),
                        message=f"no calibration yet: {_first_line(exc)}",
                        seconds=time.perf_counter() - t0)


def progress_of(res, n_candidates: int, chosen: Sequence[int], target, n: int = N_SUGGESTIONS,
                t0: float | None = None) -> Progress:
    """:class:`Progress` from a calibration already made (the guidance on its result).

    Raises
    ------
    InputError
        No pose of the guidance's dictionary keeps the board in view.
    """
    t0 = time.perf_counter() if t0 is None else t0
    with _quiet():
        g = _guide(res, target, n)
    sugg = [_suggestion(res, target, s) for s in g]
    return Progress(n_candidates, list(chosen), float(g.current), float(g.enough),
                    g.is_enough, sugg, float(res.rms), "", time.perf_counter() - t0, res)


def _suggestion(res, target, s) -> dict:
    """A suggestion as the page draws it: per camera that sees the pose, the board's outline
    and its corners (:func:`camcal.live.preview.nearness` compares the live corners with
    them)."""
    cams = _cameras(res)
    if hasattr(res, "cam_from_rig"):  # s.pose is the first camera's cam_from_board
        first = next(iter(cams))
        rig_from_board = res.cam_from_rig[first].inverse() @ s.pose
        poses = {n: res.cam_from_rig[n] @ rig_from_board for n in cams}
        outlines = dict(s.outlines)
    else:
        poses, outlines = {"camera": s.pose}, {"camera": s.outline}
    corners = {n: cams[n].project(target.object_points, poses[n]) for n in outlines}
    return {"outline": s.outline, "outlines": outlines, "description": s.description,
            "predicted": s.predicted, "corners": corners}


def _guide(res, target, n):
    from camcal.capture import guide

    return guide(res, target, n=n)


def _first_line(exc: BaseException) -> str:
    lines = [s.strip() for s in str(exc).splitlines() if s.strip()]
    return lines[0] if lines else type(exc).__name__


@dataclass(eq=False)
class Summary:
    """What the "Calibrate" button gives: the result, the files written, the page's summary.

    Attributes
    ----------
    result : CalibrationResult
    chosen : list of int
        Indices of the views calibrated from, in the order given to the calibration.
    notes : list of str
        The calibration's warnings.
    camera_file, report_file : Path or None
    seconds : float
    """

    result: object
    chosen: list
    notes: list
    camera_file: Path | None
    report_file: Path | None
    seconds: float

    def to_dict(self) -> dict:
        res = self.result
        std = res.std if hasattr(res, "cam_from_rig") else {"camera": res.std}
        cams = []
        for name, cam in _cameras(res).items():
            sd = std.get(name, {})
            params = [{"name": p, "value": float(v), "std": _num(sd.get(p)) if p in sd else None}
                      for p, v in zip(cam.param_names, cam.params, strict=True)]
            if hasattr(res, "cam_from_rig") and name != next(iter(std)):
                pose = res.cam_from_rig[name]
                values = [*np.degrees(pose.rvec), *pose.t]
                params += [{"name": p, "value": float(v), "std": _num(sd.get(p))}
                           for p, v in zip(("rx", "ry", "rz", "tx", "ty", "tz"), values,
                                           strict=True)]
            cams.append({"name": name, "model": str(cam.model),
                         "image_size": list(cam.image_size), "params": params})
        return {"rms_px": float(res.rms), "model": cams[0]["model"],
                "image_size": cams[0]["image_size"], "n_views": len(self.chosen),
                "params": cams[0]["params"], "cameras": cams, "warnings": list(self.notes),
                "camera_file": None if self.camera_file is None else str(self.camera_file),
                "report_file": None if self.report_file is None else str(self.report_file),
                "seconds": round(self.seconds, 2)}


def summary(dets, target, forced: Sequence[int] = (), model: str = "opencv5",
            camera_file=None, report_file=None, command: str | None = None) -> Summary:
    """Calibrate the views kept so far (select, calibrate) and write the camera file and the
    report.

    Raises
    ------
    InputError
        Fewer than :data:`MIN_VIEWS` views, or a file cannot be written.
    DegenerateError, CalibrationError
        The calibration fails (the message says why).
    """
    from camcal.io import save_camera, save_rig

    t0 = time.perf_counter()
    k = n_views(dets)
    if k < MIN_VIEWS:
        raise InputError(f"{k} view(s) kept; a calibration needs at least {MIN_VIEWS}: "
                         "move the board through the picture (or press space to keep a frame)")
    with _quiet():
        chosen, _ = choose(dets, forced)
    res, notes = calibrate_views(dets, chosen, model)
    if not res.success:
        raise CalibrationError(f"the solver did not converge ({res.status}: {res.message})")
    rig = isinstance(dets, Mapping)
    used = {n: [v[i] for i in chosen] for n, v in dets.items()} if rig else \
        [dets[i] for i in chosen]
    cam_path = None
    if camera_file is not None:
        if rig:
            cam_path = Path(save_rig(res, camera_file, target=target.spec)[0])
        else:
            cam_path = Path(save_camera(res, camera_file, target=target.spec))
    rep_path = None
    if report_file is not None:
        with _quiet():
            rep_path = Path(res.report(report_file, corners=used, command=command))
    return Summary(res, chosen, notes, cam_path, rep_path, time.perf_counter() - t0)
