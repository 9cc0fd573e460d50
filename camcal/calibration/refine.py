"""Stage 3 of calibration: Levenberg-Marquardt on the reprojection error, stage by stage.

A model with a first-stage declaration (:attr:`camcal.models.base.Model.start_free`) is refined
first with the intrinsic core and those coefficients only (a radial start before a model with
many terms, the equidistant core before a fisheye's coefficients), then in full.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import field, replace

import numpy as np

from camcal._dataclass import dataclass
from camcal.calibration.problem import CameraBlock, Observations, RigProblem
from camcal.calibration.result import Stage
from camcal.calibration.warp import WARP_NAMES, BoardWarp
from camcal.camera import project_camera_frame
from camcal.models.base import CORE_NAMES, Model
from camcal.optimize import LMResult, solve
from camcal.optimize.robust import Loss

__all__ = ["Solution", "stage_plan", "refine", "residuals_at", "final_residuals"]


@dataclass(eq=False)  # arrays: no field-wise ==
class Solution:
    """The state the stages pass on: cameras, extrinsics, frame poses and the observations
    they were fitted to, with the last solver run."""

    cameras: list[CameraBlock]
    cam_R: np.ndarray  # (C, 3, 3) cam_from_rig rotations (camera 0: identity)
    cam_t: np.ndarray  # (C, 3)
    obs: Observations
    R: np.ndarray  # (F, 3, 3) rig_from_board of obs.frames
    t: np.ndarray  # (F, 3)
    problem: RigProblem | None = None
    result: LMResult | None = None
    stages: list[Stage] = field(default_factory=list)
    #: The board's flex (None: a flat board); ``free``: estimated in the last stage.
    warp: BoardWarp | None = None

    @property
    def n_cameras(self) -> int:
        return len(self.cameras)


def stage_plan(lens: Model, free: Sequence[str]) -> list[tuple[str, tuple[str, ...]]]:
    """The sequence of ``(stage name, free parameters)`` for one camera: the model's first
    stage (:meth:`camcal.models.base.Model.first_stage`), then everything."""
    plan = []
    start = lens.first_stage(free)
    if start is not None and start != tuple(free):
        if not any(n in CORE_NAMES for n in start):
            name = "core held"
        else:
            name = "radial start" if lens.start_free else "core start"
        plan.append((name, start))
    plan.append(("full", tuple(free)))
    return plan


def _solve_stage(sol: Solution, frees: Sequence[tuple[str, ...]], loss: Loss, warp, **kw):
    cams = [replace(cb, free=tuple(f)) for cb, f in zip(sol.cameras, frees, strict=True)]
    prob = RigProblem(cams, sol.cam_R, sol.cam_t, sol.obs, warp)
    res = solve(prob, np.zeros(prob.n_shared), sol.R, sol.t, loss=loss, **kw)
    return prob, res


def rebase(sol: Solution, prob: RigProblem, res: LMResult) -> Solution:
    """The solution at the solver's end point, as the new base (every ``z`` folded in)."""
    z = res.z
    cams = [replace(cb, params=prob.camera_params(z, c)) for c, cb in enumerate(prob.cameras)]
    ext = [prob.extrinsics(z, c) for c in range(prob.n_cameras)]
    warp = sol.warp
    if prob.warp is not None:
        warp = warp.at(prob.warp_values(z))
    return replace(sol, cameras=cams, cam_R=np.stack([e[0] for e in ext]),
                   cam_t=np.stack([e[1] for e in ext]), R=res.R, t=res.t, problem=prob,
                   result=res, warp=warp)


def refine(sol: Solution, loss: Loss, staged: bool = True, max_iterations: int = 100,
           label: str | None = None, tol: float | None = None,
           mu0: float | None = None) -> Solution:
    """Refine every camera (and the extrinsics and frame poses) stage by stage; the last stage
    frees every free parameter and is solved to convergence.

    A stage whose solve cannot start (non-finite cost) is skipped, except the last. ``tol``
    and ``mu0`` (the initial damping) go to the last stage's solve.

    Returns
    -------
    Solution
        With ``problem`` and ``result`` of the last stage and one :class:`Stage` per stage run
        appended to ``stages``.
    """
    full = [cb.free for cb in sol.cameras]
    plans = [stage_plan(cb.lens, cb.free) if staged else [("full", cb.free)]
             for cb in sol.cameras]
    n = max(len(p) for p in plans)
    stages = list(sol.stages)
    prob = res = None
    for k in range(n):
        last = k == n - 1
        # cameras with a shorter plan are already in their last (full) stage
        frees = [p[min(k, len(p) - 1)][1] if not last else f for p, f in
                 zip(plans, full, strict=True)]
        name = next((p[k][0] for p in plans if k < len(p)), "full")
        if last:
            kw = {} if tol is None else {"ftol": tol, "xtol": tol, "gtol": tol}
            if mu0 is not None:
                kw["mu0"] = mu0
        else:
            kw = {"ftol": 1e-6, "xtol": 1e-6, "gtol": 1e-6}
        # the board's flex is freed in the last stage only (the planar starts assume it flat)
        warp = sol.warp if sol.warp is None or last else sol.warp.held()
        prob, res = _solve_stage(sol, frees, loss, warp,
                                 max_iterations=max_iterations if last else 30, **kw)
        if not last and not np.isfinite(res.cost):
            continue
        sol = rebase(sol, prob, res)
        rms = float(np.sqrt(2.0 * res.cost / max(1, np.count_nonzero(res.used))))
        free0 = tuple(frees[0]) + (WARP_NAMES if prob.warp is not None else ())
        stages.append(Stage(name if label is None else f"{label}", free0, res.status,
                            res.iterations, rms))
    if not np.isfinite(res.cost):
        sol = replace(sol, problem=prob, result=res)
    return replace(sol, stages=stages)


def residuals_at(sol: Solution, obs: Observations, frame_index: np.ndarray | None = None):
    """Projected minus observed pixels ``(M, 2)`` of ``obs`` at the solution (NaN where a point
    cannot be projected), in ``obs``'s order.

    ``frame_index`` maps each of ``obs.frame`` to a row of ``sol.R`` (default: the same
    kept-frame numbering as ``sol.obs``).
    """
    f = obs.frame if frame_index is None else frame_index
    X = obs.X if sol.warp is None else sol.warp.apply(obs.X)
    Y = np.einsum("mij,mj->mi", sol.R[f], X) + sol.t[f]
    r = np.full((obs.X.shape[0], 2), np.nan)
    for c, cb in enumerate(sol.cameras):
        m = obs.cam == c
        if not np.any(m):
            continue
        Xc = Y[m] @ sol.cam_R[c].T + sol.cam_t[c]
        uv, valid = project_camera_frame(cb.lens, cb.params, Xc)
        rc = uv - obs.uv[m]
        rc[~valid] = np.nan
        r[m] = rc
    return r


def final_residuals(sol: Solution) -> np.ndarray:
    """Residuals of the used observations at the solution, in ``sol.obs`` order ``(M, 2)``."""
    prob, res = sol.problem, sol.result
    r = res.residuals if res.residuals is not None else prob.residuals(res.z, res.R, res.t)[0]
    if prob.ordered:
        return r  # the problem's order is sol.obs's (one camera): the solver's own array
    out = np.empty_like(r)
    out[prob.order] = r
    return out
