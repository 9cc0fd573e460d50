"""Profile-likelihood intervals of the intrinsics: honest where the linearised sigma is not.

The classical sigma is Wald's: the curvature of the cost at the solution. It is exact when the
projection is linear in the parameters near the solution, and it fails where the model's
parameters trade along a curved valley. The rational model (``opencv8``) is the standard case:
multiplying its numerator and denominator by the same ``1 + a r^2`` leaves the projection almost
unchanged over the radii a board covers, so ``k1 .. k6`` move together along a valley whose
width changes along it. Seeds whose estimate has moved along the valley to where it is narrow
report a small sigma far from the truth (measured on 200 captures of ``bench/uncertainty.py``'s
lean scene fitted with ``opencv8``: the ``|z|`` of ``k1`` has its 90th percentile at 3.1, and
the Wald +-2 sigma covers the truth of k1, k3 .. k6 in 0.86-0.88 of captures).

The profile likelihood follows the valley instead of its tangent. For a parameter ``j``, the
profile cost ``c_j(v)`` is the minimum of the cost with ``theta_j = v`` held fixed and every
other parameter (intrinsics, poses, extrinsics) refined. With ``sigma^2`` the classical noise
estimate, the signed root ``z_j(v) = sign(v - theta_j) sqrt(2 (c_j(v) - c_min) / sigma^2)`` is
exactly ``(v - theta_j) / std_j`` when the problem is linear, so the interval
``{v : |z_j(v)| <= 2}`` is the "+-2 sigma" interval of the likelihood; it is asymmetric where
the valley bends (Venzon & Moolgavkar 1988; Bates & Watts 1988, ch. 6).

The view-robust version scales the likelihood-ratio statistic by ``(std_j / std_views_j)^2``
(the vertical adjustment of Chandler & Bate 2007 for clustered data): the interval
``{v : |z_j(v)| <= 2 std_views_j / std_j}``, which reduces to +-2 ``std_views_j`` when the
problem is linear.

Each side of each parameter is found by a secant search on ``z_j`` that walks out along the
valley: every refinement starts from the other parameters extrapolated through the last two
points of the same side (from the Wald trace at the first step), so it starts near the valley's
floor, where a start from the solution at a far ``v`` can fall off it. Where the profile is not
quadratic, each point is also refined from the last point and from the solution along the
Wald trace, and the lowest cost is kept: the rational model's valley is multi-modal, and the
profile is the minimum over everything else.

Measured on ``bench/uncertainty.py``'s lean scene (200 captures, ``model="auto"``): the
intervals cover the truth of every coefficient in 0.92-0.97 of captures (0.94-0.99 with the
view-robust scaling), where the Wald +-2 sigma covers k1, k3 .. k6 in 0.86-0.88.
"""

from __future__ import annotations

from dataclasses import replace

import numpy as np

from camcal.calibration.refine import Solution, refine
from camcal.optimize.robust import Loss

__all__ = ["profile_intervals"]

_MAX_STEPS = 12  # refinements per side and level; a linear problem needs 1-2
_REL_TOL = 0.01  # a bound is accepted when |z| is within 1 % of its level
# z within 1 % at z = 2 needs the cost to about 0.04 sigma^2, about 1e-5 of a typical cost
_SOLVE_TOL = 1e-9
# initial damping of the refits from the other starts: a start off the valley's floor with the
# solver's near-undamped first step can jump to another local minimum of a flat valley (seen on
# the rational model)
_MU0 = 1e-3
# within this share of the level, the bound is interpolated (secant through the point and the
# bracket's other end) instead of refined again: the error is second order, ~0.1 % of d
_SECANT_TOL = 0.05
# a side not bounded within this many linearised sigmas is reported unbounded (nan)
_MAX_SIGMAS = 1e4


def _fixed_at(sol: Solution, name: str, value: float, c: int = 0) -> Solution:
    """``sol`` with camera ``c``'s ``name`` held at ``value`` (with the aspect ratio fixed,
    ``fx`` and ``fy`` are held together at their ratio)."""
    cb = sol.cameras[c]
    names = cb.lens.param_names
    p = np.array(cb.params, dtype=float)
    held = {name}
    if cb.aspect and name in ("fx", "fy"):
        other = "fy" if name == "fx" else "fx"
        p[names.index(other)] *= value / p[names.index(name)]
        held.add(other)
    free = tuple(n for n in cb.free if n not in held)
    p[names.index(name)] = value
    cams = list(sol.cameras)
    cams[c] = replace(cb, params=p, free=free)
    return replace(sol, cameras=cams, problem=None, result=None, stages=[])


class _Walk:
    """The profile of one parameter on one side: the points refined so far, in order of
    distance from the solution, each ``(d, |z|, solution)``."""

    def __init__(self, sol: Solution, target: tuple[int, str], sign: float, std: float,
                 trace: np.ndarray, levels: tuple[float, float, Loss], max_iterations: int):
        # target: (camera, parameter); levels: (minimum cost, sigma^2, loss)
        (self.c, self.name), self.sign, self.std = target, sign, std
        self.c_min, self.sigma2, self.loss = levels
        self.j = sol.cameras[self.c].lens.param_names.index(self.name)
        self.theta = float(sol.cameras[self.c].params[self.j])
        self.trace = trace
        self.max_iterations = max_iterations
        self.pts = [(0.0, 0.0, sol)]

    def _predicted(self, lo, prev, value: float) -> Solution:
        """The start at ``value``: the other intrinsics extrapolated along the valley (the
        secant through the last two points, or at the solution the Wald trace, the linear
        prediction ``Sigma[:, j] / Sigma[j, j] dv``), the poses of the last point."""
        c = self.c
        p_lo = np.asarray(lo[2].cameras[c].params, dtype=float)
        if prev is None:
            p = p_lo + self.trace * (value - p_lo[self.j])
        else:
            p_prev = np.asarray(prev[2].cameras[c].params, dtype=float)
            dv = p_lo[self.j] - p_prev[self.j]
            p = p_lo + (p_lo - p_prev) * ((value - p_lo[self.j]) / dv) if dv else p_lo
        cams = list(lo[2].cameras)
        cams[c] = replace(cams[c], params=p)
        return replace(lo[2], cameras=cams)

    def _refit(self, start: Solution, value: float, d: float, mu0: float):
        res = refine(_fixed_at(start, self.name, value, self.c), self.loss, False,
                     self.max_iterations,
                     tol=_SOLVE_TOL, mu0=mu0)
        cost = float(res.result.cost) if res.result is not None else np.nan
        if not np.isfinite(cost):
            return None
        return d, float(np.sqrt(max(0.0, 2.0 * (cost - self.c_min) / self.sigma2))), res

    def point(self, lo, prev, d: float, check_above: float):
        """The profile at distance ``d``: refined from the predicted start and, when that
        lands at or above ``check_above`` where the profile is not the quadratic one (``|z|``
        more than 5 % from ``d / std``), also from the last point itself and from the solution
        shifted along the Wald trace, keeping the lowest cost. The profile is a minimum over
        everything else, and in a flat, multi-modal valley (the rational model's) one start
        alone can stop in a higher local minimum, which would put the bound too close; where
        the profile is quadratic the valley is a single smooth one and the other starts end
        at the same point. None when no start gives a finite cost."""
        value = self.theta + self.sign * d
        origin = self.pts[0]
        # the predicted start lies near the valley's floor: the solver's own (light) damping
        best = self._refit(self._predicted(lo, prev, value), value, d, None)
        quadratic = best is not None and abs(best[1] - d / self.std) <= 0.05 * d / self.std
        if best is None or (best[1] >= check_above and not quadratic):
            others = [lo[2]] + ([self._predicted(origin, None, value)] if prev is not None
                                else [])
            for start in others:
                q = self._refit(start, value, d, _MU0)
                if q is not None and (best is None or q[1] < best[1]):
                    best = q
        if best is not None:
            self.pts.append(best)
            self.pts.sort(key=lambda q: q[0])
        return best


def _side(walk: _Walk, levels):
    """The values ``v`` on the walk's side where ``|z(v)|`` reaches each of ``levels``
    (ascending); ``nan`` where the search fails (the cost cannot be evaluated, or the profile
    flattens out: the parameter is not bounded on that side at that level)."""
    std = walk.std
    out = []
    for level in levels:
        # the interval is the connected piece around theta: walk out from it to the first
        # point at or above the level; the last two points before it start the search
        pts = walk.pts
        k = next((i for i, q in enumerate(pts) if q[1] >= level), len(pts))
        hi = pts[k] if k < len(pts) else None
        lo = pts[k - 1]
        prev = pts[k - 2] if k > 1 else None
        # first guess: the linear prediction from the last slope (from std at the solution)
        slope = (lo[1] - prev[1]) / (lo[0] - prev[0]) if prev else 1.0 / std
        found = np.nan
        for _ in range(_MAX_STEPS):
            if hi is not None:  # bracketed: secant between the two, kept inside the bracket
                if hi[0] - lo[0] <= 1e-9 * max(std, hi[0]):
                    found = lo[0]  # the bracket has closed on a jump of the profile
                    break
                s = (hi[1] - lo[1]) / (hi[0] - lo[0])
                d = lo[0] + (level - lo[1]) / s if s > 0 else 0.5 * (lo[0] + hi[0])
                d = min(max(d, lo[0] + 0.05 * (hi[0] - lo[0])), hi[0] - 0.05 * (hi[0] - lo[0]))
            else:
                # not bracketed yet: extrapolate, at most 4x the distance walked so far
                d = lo[0] + (level - lo[1]) / slope if slope > 0 else 4.0 * max(lo[0], std)
                d = min(max(d, lo[0] + 1e-3 * std), lo[0] + 4.0 * max(lo[0], std))
            if d > _MAX_SIGMAS * std:
                break  # not bounded within _MAX_SIGMAS linearised sigmas: nan
            q = walk.point(lo, prev, d, (1.0 - _REL_TOL) * level)
            if q is None:
                hi = (d, np.inf, None)
                continue
            z = q[1]
            if abs(z - level) <= _REL_TOL * level:
                found = d
                break
            other = lo if z > level else hi
            if (abs(z - level) <= _SECANT_TOL * level and other is not None
                    and np.isfinite(other[1]) and other[1] != z):
                found = d + (level - z) * (other[0] - d) / (other[1] - z)
                break
            if z < level:
                slope = (z - lo[1]) / (d - lo[0]) if d > lo[0] else slope
                prev, lo = lo, q
            else:
                hi = q
        else:
            if hi is not None and np.isfinite(hi[1]):
                # close enough: interpolate inside the final bracket
                found = lo[0] + (level - lo[1]) * (hi[0] - lo[0]) / (hi[1] - lo[1])
        out.append(walk.theta + walk.sign * found if np.isfinite(found) else np.nan)
    return out


def profile_intervals(sol: Solution, loss: Loss, fitted_camera, sigma: float, camera: int = 0,
                      names=None, level: float = 2.0, max_iterations: int = 50):
    """Profile-likelihood intervals of camera ``camera``'s free intrinsics at ``+-level`` sigma.

    Parameters
    ----------
    sol : Solution
        The converged calibration (its ``result.cost`` is the minimum).
    loss : Loss
        The fit's loss; least squares only (see :func:`camcal.calibrate`).
    fitted_camera : CameraResult
        The camera's figures at the solution: ``std`` and ``std_views`` (the classical and
        view-robust one-sigma of the free intrinsics), and ``covariance`` over
        ``covariance_names`` (classical: its columns give the first step of each walk, the
        Wald trace).
    sigma : float
        The classical noise estimate per pixel coordinate.
    camera : int
        The camera's index in ``sol``.
    names : sequence of str, optional
        The parameters to profile (default: every free intrinsic).
    level : float
        The interval is ``{v : |z(v)| <= level}``: 2 is the +-2 sigma interval.

    Returns
    -------
    classical, views : dict
        Parameter name -> ``(low, high)``; a bound is ``nan`` where the profile does not reach
        the level on that side (the data do not bound the parameter there).
    """
    std, std_views = fitted_camera.std, fitted_camera.std_views
    covariance_names = list(fitted_camera.covariance_names)
    cb = sol.cameras[camera]
    if names is None:
        names = [n for n in cb.lens.param_names if n in cb.free and n in std]
    levels = (float(sol.result.cost), float(sigma) ** 2, loss)
    pnames = cb.lens.param_names
    cov = np.asarray(fitted_camera.covariance, dtype=float)
    rows = [(k, pnames.index(m)) for k, m in enumerate(covariance_names) if m in pnames]
    classical, views = {}, {}
    for n in names:
        s = float(std[n])
        sv = float(std_views.get(n, np.nan))
        if not (np.isfinite(s) and s > 0 and levels[1] > 0):
            classical[n] = views[n] = (np.nan, np.nan)
            continue
        lv = level * sv / s if np.isfinite(sv) and sv > 0 else np.nan
        want = sorted({level} | ({lv} if np.isfinite(lv) else set()))
        trace = np.zeros(len(pnames))
        jc = covariance_names.index(n)
        for k, i in rows:
            trace[i] = cov[k, jc] / cov[jc, jc]
        bounds = {}
        for sign in (-1.0, 1.0):
            walk = _Walk(sol, (camera, n), sign, s, trace, levels, max_iterations)
            bounds[sign] = dict(zip(want, _side(walk, want), strict=True))
        classical[n] = (bounds[-1.0][level], bounds[1.0][level])
        views[n] = ((bounds[-1.0][lv], bounds[1.0][lv]) if np.isfinite(lv)
                    else (np.nan, np.nan))
    return classical, views


# a bound farther than this share of 2 sigma from theta +- 2 sigma calls the sigma unreliable
_WALD_GAP = 0.25


def profile_notes(std: dict, values: dict, intervals: dict, level: float = 2.0) -> list[str]:
    """The warning text for the parameters whose profile interval is not the linearised one.

    ``values``: name -> estimate; ``intervals``: name -> ``(low, high)`` at ``+-level`` sigma.
    Empty when every interval is within ``_WALD_GAP`` of ``theta +- level std`` on both sides.
    """
    off, unbounded = [], []
    for n, (lo, hi) in intervals.items():
        th, s = values[n], std[n]
        if not (np.isfinite(lo) and np.isfinite(hi)):
            unbounded.append(n)
            continue
        gap = max(abs((th - lo) - level * s), abs((hi - th) - level * s)) / (level * s)
        if gap > _WALD_GAP:
            off.append(f"{n} [{lo:.6g}, {hi:.6g}] against {th:.6g} +- {level * s:.3g}")
    msgs = []
    if off:
        msgs.append("the linearised sigma is not reliable for " + ", ".join(off)
                    + f" (profile-likelihood +-{level:g} sigma intervals): the cost is not "
                    "quadratic there, as when a model's coefficients trade along a curved "
                    "valley (the rational model's numerator and denominator); quote the "
                    "profile intervals (profile_interval), or fit a leaner model")
    if unbounded:
        msgs.append("the data do not bound " + ", ".join(unbounded) + f" at +-{level:g} sigma "
                    "on at least one side (the profile likelihood flattens out): fix them, or "
                    "add views that constrain them")
    return msgs
