"""The stage sequence both drivers run once the cameras are initialised: least squares stage by
stage, the optional robust loss, and the outlier stage (:mod:`camcal.calibration.outliers`)."""

from __future__ import annotations

from dataclasses import replace

import numpy as np

from camcal._dataclass import dataclass
from camcal.calibration.outliers import (
    Classification,
    classify,
    peripheral_cluster_test,
    robust_sigma,
)
from camcal.calibration.refine import Solution, final_residuals, refine, residuals_at
from camcal.errors import CalibrationError, DegenerateError
from camcal.optimize import get_loss
from camcal.optimize.robust import Cauchy, Loss

__all__ = ["Fit", "fit", "renumber"]

# Rounds of re-judging every corner after a refit.
_OUTLIER_ROUNDS = 3
# Scale of the Cauchy loss of the robust fit the corners are judged at, in robust sigmas.
_JUDGE_SCALE = 3.0
# Rejected corners crowding the periphery beyond chance (p below this, at least this many) are
# given back as model-error evidence.
_CLUSTER_P = 1e-3
_MIN_CLUSTER = 5


@dataclass(eq=False)  # arrays: no field-wise ==
class Fit:
    """What :func:`fit` ends with.

    ``all_obs`` holds every corner the cameras' kept views have (rejected ones included);
    ``verdict`` the outlier stage's classification of them (None without the stage);
    ``sol.obs`` the corners used.
    """

    sol: Solution
    all_obs: object
    verdict: Classification | None
    loss: Loss
    #: The verdict's robust noise per camera when it was judged on exactly the solution's
    #: residuals of the corners used (every corner used, none rejected): the summary reuses it.
    noise_at_solution: np.ndarray | None = None


def renumber(fitted: Fit, seen: list[int]) -> Fit:
    """``fitted`` (a camera's own fit on its compact views, view ``k`` being frame
    ``seen[k]``) with its views numbered by frame: its solution's and corners' frame numbers,
    and the outlier stage's dropped views."""
    def frames(obs):
        return replace(obs, frames=[seen[f] for f in obs.frames])

    sol = replace(fitted.sol, obs=frames(fitted.sol.obs))
    all_obs = sol.obs if fitted.all_obs is fitted.sol.obs else frames(fitted.all_obs)
    verdict = fitted.verdict
    if verdict is not None:
        verdict = replace(verdict, bad_views={(c, seen[f]): why for (c, f), why in
                                              verdict.bad_views.items()})
    return replace(fitted, sol=sol, all_obs=all_obs, verdict=verdict)


def _robust_loss(robust, sol: Solution) -> Loss | None:
    if robust is None:
        return None
    loss = get_loss(robust)
    if not (isinstance(robust, Loss) or isinstance(robust, tuple | list)):
        # a name only: the scale from the noise of the least-squares fit
        r = final_residuals(sol)
        used = np.empty(r.shape[0], bool)
        used[sol.problem.order] = sol.result.used
        loss = type(loss)(2.0 * max(robust_sigma(r[used]), 1e-6))
    return loss


def _frame_map(all_obs, sol: Solution) -> np.ndarray:
    """Row of ``sol.R`` of each of ``all_obs``'s frames (-1: the frame is no longer used)."""
    pos = {f: k for k, f in enumerate(sol.obs.frames)}
    return np.array([pos.get(f, -1) for f in all_obs.frames], dtype=np.intp)


def _residuals_all(all_obs, sol: Solution, previous: np.ndarray | None) -> np.ndarray:
    if previous is None and all_obs is sol.obs and np.all(sol.result.used):
        # every corner in the fit and used: the solver's own residuals at the solution
        return final_residuals(sol)
    fmap = _frame_map(all_obs, sol)[all_obs.frame]
    live = fmap >= 0
    r = np.full((all_obs.X.shape[0], 2), np.nan) if previous is None else previous.copy()
    if np.any(live):
        sub = all_obs.select(live, frames_kept=np.arange(all_obs.n_frames))
        r[live] = residuals_at(sol, sub, fmap[live])
    return r


def fit(sol: Solution, robust=None, reject: bool = True, threshold: float = 5.5,
        staged: bool = True, max_iterations: int = 100, tol: float | None = None) -> Fit:
    """Refine, then (optionally) the robust loss, then the outlier stage (``tol``: a looser
    convergence for a fit that only starts a later joint one).

    Raises
    ------
    CalibrationError
        The refinement could not start (no corner can be projected at the initial values).
    DegenerateError
        Every view was rejected.
    """
    plain = get_loss(None)
    all_obs = sol.obs
    sol = refine(sol, plain, staged, max_iterations, tol=tol)
    if not np.isfinite(sol.result.cost):
        raise CalibrationError(f"the refinement could not start: {sol.result.message}")
    robust_loss = _robust_loss(robust, sol)
    if robust_loss is not None:
        sol = refine(sol, robust_loss, False, max_iterations, label="robust " + robust_loss.name)
    final_loss = robust_loss or plain
    if not reject:
        return Fit(sol, all_obs, None, final_loss)
    C = sol.n_cameras
    r = _residuals_all(all_obs, sol, None)
    verdict = classify(all_obs, r, C, threshold)
    if not np.any(verdict.bad):
        same = all_obs is sol.obs and bool(np.all(sol.result.used))
        return Fit(sol, all_obs, verdict, final_loss, verdict.sigma if same else None)
    # Judge at a fit that the outliers cannot drag: Cauchy IRLS at a few robust sigmas.
    scale = _JUDGE_SCALE * float(np.nanmax(np.nan_to_num(verdict.sigma, nan=1.0)))
    judge = refine(sol, Cauchy(max(scale, 1e-6)), False, max_iterations, label="robust check")
    if np.isfinite(judge.result.cost):
        sol = judge
    else:
        judge = sol
        r = _residuals_all(all_obs, sol, r)
        verdict = classify(all_obs, r, C, threshold)
    for _ in range(_OUTLIER_ROUNDS):
        keep = ~verdict.bad
        if not np.any(keep):
            raise DegenerateError("every view was rejected as inconsistent: "
                                  + "; ".join(sorted(set(verdict.bad_views.values()))))
        # views that lost too many corners to determine their pose are dropped whole
        _drop_thin_views(all_obs, verdict)
        keep = ~verdict.bad
        used = all_obs.select(keep)
        sol = refine(_restrict(sol, used), final_loss, False, max_iterations,
                     label="after outliers")
        fitted = keep
        r = _residuals_all(all_obs, sol, r)
        again = classify(all_obs, r, C, threshold)
        # a dropped view stays dropped; its corners are not re-judged
        for key, why in verdict.bad_views.items():
            again.bad_views.setdefault(key, why)
        gone = _rows_of_views(all_obs, verdict.bad_views)
        again.bad |= gone
        again.consistent &= ~gone
        again.reasons[gone] = verdict.reasons[gone]
        again.alone[gone] = verdict.alone[gone]
        if np.array_equal(again.bad, verdict.bad):
            verdict = again
            break
        verdict = again
    if _restore_peripheral(all_obs, verdict, sol):
        # the restored corners may bring back dropped frames: start from the full solution
        sol = refine(_restrict(sol, all_obs.select(~verdict.bad), judge_frames=judge),
                     final_loss, False, max_iterations, label="after outliers")
    elif not np.array_equal(~verdict.bad, fitted):
        used = all_obs.select(~verdict.bad)
        sol = refine(_restrict(sol, used), final_loss, False, max_iterations,
                     label="after outliers")
    return Fit(sol, all_obs, verdict, final_loss)


def _restore_peripheral(all_obs, verdict: Classification, sol: Solution) -> bool:
    """Give back rejected corners that crowd the image periphery: there a lean lens model, not
    the detector, fails (:func:`camcal.calibration.outliers.peripheral_cluster_test`). They are
    kept as model-error evidence (``verdict.consistent``), with every view they belong to;
    gross outliers elsewhere stay rejected. Returns whether anything was given back."""
    changed = False
    frames = np.asarray(all_obs.frames)[all_obs.frame]
    for c, cb in enumerate(sol.cameras):
        m = all_obs.cam == c
        rej = verdict.bad & m
        if np.count_nonzero(rej) < _MIN_CLUSTER:
            continue
        pp = cb.params[2:4]
        k, n, p = peripheral_cluster_test(all_obs.uv[rej], all_obs.uv[m], pp, cb.image_size)
        if not (n >= _MIN_CLUSTER and p < _CLUSTER_P):
            continue
        w, h = cb.image_size
        corners = np.array([[0, 0], [w - 1, 0], [0, h - 1], [w - 1, h - 1]], dtype=np.float64)
        outer = 2.0 / 3.0 * np.max(np.linalg.norm(corners - pp, axis=1))
        back = rej & (np.linalg.norm(all_obs.uv - pp, axis=1) > outer)
        # a view dropped for its peripheral corners comes back whole: judged by the corners
        # rejected on their own (not those rejected only with their view), so a view whose bad
        # corners lie anywhere stays dropped
        own = rej & verdict.alone
        for key in [key for key in verdict.bad_views if key[0] == c]:
            rows = m & (frames == key[1])
            if np.count_nonzero(back & rows & own) >= 0.5 * np.count_nonzero(own & rows):
                back |= rows
                del verdict.bad_views[key]
        # the corners of a view that stays dropped stay out with it
        back &= ~_rows_of_views(all_obs, verdict.bad_views)
        if np.any(back):
            verdict.bad[back] = False
            verdict.consistent[back] = True
            verdict.reasons[back] = ""
            verdict.alone[back] = False
            changed = True
    return changed


def _rows_of_views(all_obs, bad_views: dict) -> np.ndarray:
    out = np.zeros(all_obs.X.shape[0], bool)
    frames = np.asarray(all_obs.frames)[all_obs.frame]
    for c, f in bad_views:
        out |= (all_obs.cam == c) & (frames == f)
    return out


def _drop_thin_views(all_obs, verdict: Classification, n_min: int = 4) -> None:
    """Drop, whole, the views left with fewer than ``n_min`` corners (their pose would not be
    determined)."""
    # corners left per (camera, frame) view, counted in one pass; only thin views are visited
    key = all_obs.cam.astype(np.int64) * all_obs.n_frames + all_obs.frame
    size = (int(all_obs.cam.max()) + 1) * all_obs.n_frames
    left_per = np.bincount(key, weights=~verdict.bad, minlength=size)
    seen = np.bincount(key, minlength=size) > 0
    for k in np.nonzero(seen & (left_per < n_min))[0]:
        c, f = int(k // all_obs.n_frames), int(all_obs.frames[k % all_obs.n_frames])
        if (c, f) in verdict.bad_views:
            continue
        rows = key == k
        left = int(left_per[k])
        why = f"only {left} corners left after removing outliers"
        verdict.bad_views[(c, f)] = why
        verdict.bad[rows] = True
        verdict.reasons[rows & (verdict.reasons == "")] = f"view dropped: {why}"


def _restrict(sol: Solution, used, judge_frames: Solution | None = None) -> Solution:
    """The solution's state on the observations ``used`` (a subset of its frames, or of those
    of ``judge_frames``, a solution over more frames whose poses fill in the others)."""
    pos = {f: k for k, f in enumerate(sol.obs.frames)}
    R = np.empty((len(used.frames), 3, 3))
    t = np.empty((len(used.frames), 3))
    other = {} if judge_frames is None else {f: k for k, f in enumerate(judge_frames.obs.frames)}
    for i, f in enumerate(used.frames):
        if f in pos:
            R[i], t[i] = sol.R[pos[f]], sol.t[pos[f]]
        else:
            k = other[f]
            R[i], t[i] = judge_frames.R[k], judge_frames.t[k]
    return replace(sol, obs=used, R=R, t=t, problem=None, result=None)
