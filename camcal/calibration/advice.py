"""Model-error advice that was tried: before a warning proposes a richer lens model or the
board's flex, both are fitted, and the warning says what each gave.

A model-error test (:meth:`camcal.calibration.summary.Summary.model_error`) says that the
residuals hold structure that noise does not explain; it cannot say why. Proposing "the next
richer model" blindly sends a user round a chain of suggestions that may not help (on a board
that is not flat, no polynomial order does). So each candidate remedy is fitted here, warm from
the calibration, and judged as ``model="auto"`` judges models: by the reprojection error on
held-out views (two halves balanced for coverage, each fitted on one half and tested on the
other with the intrinsics held; :func:`camcal.calibration.selection._held_out`), paired over the
views (:func:`camcal.calibration.selection._better`). The candidates: the family's next richer
model, and the board's flex (:mod:`camcal.calibration.warp`) for a planar target when it was
not estimated. The advice names the remedies that predict held-out views significantly better,
with the figures, or says that neither did.
"""

from __future__ import annotations

from dataclasses import replace

import numpy as np

from camcal import models
from camcal._dataclass import dataclass
from camcal.calibration.refine import Solution
from camcal.calibration.views import CameraViews
from camcal.calibration.warp import BoardWarp
from camcal.errors import CalibrationError, InputError
from camcal.optimize.robust import Loss

__all__ = ["Trial", "advise", "camera_alone"]


@dataclass
class Trial:
    """One remedy, fitted: its held-out RMS (px) and whether it is significantly better."""

    name: str
    held_out_rms: float
    better: bool


def camera_alone(sol: Solution, c: int) -> Solution:
    """Camera ``c`` of a joint solution as a single-camera solution: its corners, its board
    poses ``cam_from_board = cam_from_rig @ rig_from_board``."""
    if sol.n_cameras == 1:
        return replace(sol, problem=None, result=None, stages=[])
    obs = sol.obs
    mine = obs.cam == c
    frames = np.unique(obs.frame[mine])
    sub = obs.select(mine, frames_kept=frames)
    sub = replace(sub, cam=np.zeros_like(sub.cam))
    Rc, tc = sol.cam_R[c], sol.cam_t[c]
    R = Rc @ sol.R[frames]
    t = sol.t[frames] @ Rc.T + tc
    return replace(sol, cameras=[sol.cameras[c]], cam_R=np.eye(3)[None], cam_t=np.zeros((1, 3)),
                   obs=sub, R=R, t=t, problem=None, result=None, stages=[])


def _scores(start: Solution, halves, loss: Loss) -> np.ndarray:
    from camcal.calibration.selection import _held_out

    ia, ib = halves
    m1, _ = _held_out(start, ia, ib, loss, 50)
    m2, _ = _held_out(start, ib, ia, loss, 50)
    return np.concatenate([m1, m2])


def _candidates(sol: Solution, cv: CameraViews, fix) -> list[tuple[str, Solution]]:
    from camcal.calibration.selection import _model_fix, with_model
    from camcal.calibration.summary import next_richer_model

    out = []
    richer = next_richer_model(sol.cameras[0].lens.name)
    if richer:
        lens = models.get(richer)
        out.append((f"model {richer!r}", with_model(sol, lens, _model_fix(lens, fix))))
    if sol.warp is None:
        try:
            flat = BoardWarp.of_points(cv.compact.object_points)
        except InputError:  # not a planar target: no flex to try
            flat = None
        if flat is not None:
            out.append(("the board's flex", replace(sol, warp=flat)))
    return out


def advise(sol: Solution, c: int, cv: CameraViews, fix, loss: Loss) -> str:
    """The advice for camera ``c`` of the fitted solution ``sol`` (``cv``: its views, ``fix``:
    what the user held), after trying each remedy (see the module docstring)."""
    from camcal.calibration.selection import ModelScore, _better, split_views

    alone = camera_alone(sol, c)
    ia, ib = split_views(cv.compact)
    halves = ([cv.seen[k] for k in ia], [cv.seen[k] for k in ib])
    try:
        base = _scores(alone, halves, loss)
    except (CalibrationError, InputError, ValueError, np.linalg.LinAlgError):
        return _untried(sol)
    trials = []
    for name, start in _candidates(alone, cv, fix):
        try:
            mse = _scores(start, halves, loss)
        except (CalibrationError, InputError, ValueError, np.linalg.LinAlgError):
            continue
        if not (np.all(np.isfinite(mse)) and np.all(mse > 0) and mse.size == base.size):
            continue
        better = _better(ModelScore(name, 0, 0.0, "", mse), ModelScore("base", 0, 0.0, "", base))
        trials.append(Trial(name, float(np.sqrt(mse.mean())), better))
    if not trials:
        return _untried(sol)
    return _text(trials, float(np.sqrt(base.mean())), sol.cameras[0].lens.name)


def _untried(sol: Solution) -> str:
    from camcal.calibration.summary import next_richer_model

    richer = next_richer_model(sol.cameras[0].lens.name)
    return f"try model {richer!r}" if richer else "try a model with more coefficients"


def _text(trials: list[Trial], base_rms: float, model: str) -> str:
    tried = ", ".join(f"{t.name} ({t.held_out_rms:.4f} px)" for t in trials)
    head = (f"tried, by the reprojection error on held-out views (this calibration "
            f"{base_rms:.4f} px): {tried}; ")
    good = [t for t in trials if t.better]
    if not good:
        causes = [f"the order of {model!r}" if t.name.startswith("model") else
                  "the board's flatness" for t in trials]
        verdict = (f"it does not predict the held-out views significantly better, so "
                   f"{causes[0]} is not the cause" if len(causes) == 1 else
                   "neither predicts the held-out views significantly better, so neither "
                   + " nor ".join(causes) + " is the cause")
        return (head + verdict + " (a detector bias, or a lens no model of this family "
                "describes; a generic model such as 'splined' was not tried)")
    best = min(good, key=lambda t: t.held_out_rms)
    action = ("calibrate with board_warp=True (--board-warp): the board is not flat"
              if best.name == "the board's flex" else f"use {best.name}")
    return head + f"{best.name} predicts them significantly better: {action}"
