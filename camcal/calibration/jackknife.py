"""Leave-one-frame-out jackknife of every camera's intrinsics: the check the view-robust sigma
is built to pass (Efron & Stein 1981; the delete-one-cluster jackknife of Cameron & Miller 2015).

Each frame (a view, for a single camera) is left out in turn and the calibration refined again
from the full solution (warm start: a few Levenberg-Marquardt iterations, the poses of the other
frames kept). With ``theta_(v)`` the estimate without frame ``v`` and ``theta_(.)`` their mean,
the jackknife variance is ``(V - 1) / V sum_v (theta_(v) - theta_(.))^2``.
"""

from __future__ import annotations

from dataclasses import replace

import numpy as np

from camcal.calibration.refine import Solution, refine
from camcal.errors import InputError
from camcal.optimize.robust import Loss

__all__ = ["jackknife_std"]


def jackknife_std(sol: Solution, loss: Loss, max_iterations: int = 50) -> list[dict]:
    """One sigma of every free intrinsic of every camera by the leave-one-frame-out jackknife.

    A frame whose removal leaves the refit without a finite cost (a camera seen in that frame
    only) gives no replicate; the variance is over the replicates there are.

    Returns
    -------
    list of dict
        Per camera, parameter name -> jackknife sigma (empty with fewer than 3 replicates).
    """
    obs = sol.obs
    F = obs.n_frames
    free = [([n for n in cb.lens.param_names if n in cb.free],
             [cb.lens.param_names.index(n) for n in cb.lens.param_names if n in cb.free])
            for cb in sol.cameras]
    if F < 3 or not any(names for names, _ in free):
        return [{} for _ in sol.cameras]
    est = []
    for f in range(F):
        keep = obs.frame != f
        frames = [k for k in range(F) if k != f]
        sub = obs.select(keep, frames_kept=frames)
        start = replace(sol, obs=sub, R=sol.R[frames], t=sol.t[frames], problem=None,
                        result=None, stages=[])
        try:
            out = refine(start, loss, False, max_iterations)
        except InputError:  # a camera left without a frame: no replicate
            continue
        if np.isfinite(out.result.cost):
            est.append([cb.params[idx] for cb, (_, idx) in zip(out.cameras, free, strict=True)])
    if len(est) < 3:
        return [{} for _ in sol.cameras]
    out = []
    for c, (names, _) in enumerate(free):
        e = np.array([row[c] for row in est])
        n = e.shape[0]
        var = (n - 1) / n * np.sum((e - e.mean(axis=0)) ** 2, axis=0)
        out.append({k: float(v) for k, v in zip(names, np.sqrt(var), strict=True)})
    return out
