"""Vectorised root finders shared by the lens models' inverses.

Both solvers iterate over the *whole batch* at once (one Python loop per iteration, never per
point) and shrink to the points still active, so a few hard points near the image corners do
not slow the easy majority. Every point gets a convergence flag; a point that does not converge
is reported, never returned silently wrong.
"""

from __future__ import annotations

import numpy as np

# Newton's method converges quadratically: a step of relative size 1e-12 leaves an error of order
# 1e-24 once it is taken, i.e. pure rounding. Demanding a smaller step could flag points whose
# residual already sits at the rounding floor.
_STEP_TOL = 1e-12
_MAX_ITER = 60


def smallest_positive_root(coeffs_low_first) -> float:
    """Smallest positive real root of ``sum(c_i u^i)``, or ``inf`` when there is none.

    Used for the end of a model's monotonic domain (where ``d r_out / d r_in`` first vanishes).
    """
    c = np.trim_zeros(np.asarray(coeffs_low_first, dtype=np.float64), "b")
    if c.size <= 1:
        return np.inf
    roots = np.roots(c[::-1])
    real = roots[np.abs(roots.imag) <= 1e-9 * np.maximum(1.0, np.abs(roots.real))].real
    real = real[real > 0]
    return float(real.min()) if real.size else np.inf


def newton_monotone(fun, target: np.ndarray, hi: float, x0: np.ndarray):
    """Solve ``g(x) = target`` for ``x`` in ``[0, hi]`` where ``g`` increases monotonically.

    Safeguarded Newton (Numerical Recipes ``rtsafe``): a Newton step that leaves the current
    bracket is replaced by bisection, so the iteration cannot diverge.

    Parameters
    ----------
    fun : callable
        ``fun(x, idx) -> (g(x), g'(x))`` for the points ``idx`` of the batch.
    target : (n,) array
        Right-hand sides, ``0 <= target``; a target with no root in ``[0, hi]`` comes back
        not converged.
    hi : float
        Upper end of the monotonic domain (``inf`` allowed).
    x0 : (n,) array
        Starting points.

    Returns
    -------
    x : (n,) array
        Roots; NaN where not converged.
    ok : (n,) bool array
    """
    n = target.shape[0]
    x = np.clip(np.array(x0, dtype=np.float64), 0.0, hi)
    # (the 1D solves are a small share of the work; no blocking needed)
    lo_b = np.zeros(n)
    hi_b = np.full(n, hi)
    ok = np.zeros(n, dtype=bool)
    idx = np.flatnonzero(np.isfinite(target))
    for _ in range(_MAX_ITER):
        if idx.size == 0:
            break
        xa = x[idx]
        g, dg = fun(xa, idx)
        f = g - target[idx]
        below = f < 0
        lo_b[idx] = np.where(below, xa, lo_b[idx])
        hi_b[idx] = np.where(below, hi_b[idx], xa)
        with np.errstate(divide="ignore", invalid="ignore"):
            xn = xa - f / dg
        la, ha = lo_b[idx], hi_b[idx]
        outside = ~((xn >= la) & (xn <= ha) & np.isfinite(xn))
        if np.any(outside):
            mid = np.where(np.isfinite(ha), 0.5 * (la + ha), 2.0 * xa + 1.0)
            xn = np.where(outside, mid, xn)
        # Only a genuine Newton step may declare convergence: bisection also takes ever smaller
        # steps when it slides onto an end of the bracket because there is no root at all.
        small = np.abs(xn - xa) <= _STEP_TOL * np.maximum(1.0, np.abs(xa))
        done = (small & ~outside) | (f == 0)
        x[idx] = xn
        ok[idx[done]] = True
        idx = idx[~done]
    x[~ok] = np.nan
    return x, ok


def newton_2d(fun, tx: np.ndarray, ty: np.ndarray, x0: np.ndarray, y0: np.ndarray):
    """Solve ``F(x, y) = (tx, ty)`` for a smooth map ``F`` of the plane, point by point.

    Newton's method with the 2x2 Jacobian inverted in closed form and a per-point step length
    that halves whenever a step fails to reduce the residual (backtracking), so the iteration
    descends on ``|F - t|`` instead of jumping across a fold. Runs in cache-sized blocks.

    Parameters
    ----------
    fun : callable
        ``fun(x, y) -> (Fx, Fy, dFx/dx, dFx/dy, dFy/dx, dFy/dy)`` on arrays.
    tx, ty : (n,) arrays
        Targets.
    x0, y0 : (n,) arrays
        Starting points.

    Returns
    -------
    x, y : (n,) arrays
        Solutions, NaN where not converged.
    ok : (n,) bool array
        True where the iteration converged to a point with ``det dF > 0`` (an orientation-
        preserving, locally invertible solution); False at folds and failures.
    """
    n = tx.shape[0]
    x = np.full(n, np.nan)
    y = np.full(n, np.nan)
    ok = np.zeros(n, dtype=bool)
    for s in range(0, n, _BLOCK):
        sl = slice(s, min(s + _BLOCK, n))
        _newton_2d_block(fun, tx[sl], ty[sl], x0[sl], y0[sl], x[sl], y[sl], ok[sl])
    return x, y, ok


_BLOCK = 1 << 13


def _newton_2d_block(fun, tx, ty, x0, y0, x_out, y_out, ok_out):
    """:func:`newton_2d` on one block, writing results into the ``*_out`` views."""
    idx = np.flatnonzero(np.isfinite(tx) & np.isfinite(ty) & np.isfinite(x0) & np.isfinite(y0))
    if idx.size == tx.size:
        idx = None
        xa, ya, txa, tya = x0.astype(np.float64), y0.astype(np.float64), tx, ty
    else:
        xa, ya, txa, tya = x0[idx], y0[idx], tx[idx], ty[idx]
    lam = None  # all ones until a step is rejected
    Fx, Fy, a, b, c, d = fun(xa, ya)
    rx, ry = Fx - txa, Fy - tya
    res = rx * rx + ry * ry
    # (the map's own evaluations included: a point where it divides by zero or leaves its
    # domain comes back NaN and is flagged, not warned about)
    with np.errstate(divide="ignore", invalid="ignore"):
        for _ in range(_MAX_ITER):
            if xa.size == 0:
                break
            det = a * d - b * c
            inv = 1.0 / det
            dx = (d * rx - b * ry) * inv
            dy = (a * ry - c * rx) * inv
            step = np.abs(dx) + np.abs(dy)
            small = step <= _STEP_TOL * (1.0 + np.abs(xa) + np.abs(ya))
            done = (small | (res == 0)) & (det > 0)
            # Converged onto an orientation-reversing solution (beyond a fold): give up.
            bad = ~np.isfinite(step) | (small & (det <= 0))
            if lam is not None:
                # 20 halvings without progress: a local minimum of |F - t| (a fold), not
                # a root.
                bad |= lam < 1e-6
                dx *= lam
                dy *= lam
            finished = done | bad
            if finished.any():
                # A converged point's final step only removes rounding (the error left
                # after a Newton step of relative size 1e-12 is of order 1e-24): it is
                # taken and recorded without evaluating the map there, and the points
                # that finished leave the batch before the next evaluation (at the end of
                # a solve: none is left).
                where = np.flatnonzero(done) if idx is None else idx[done]
                x_out[where] = xa[done] - dx[done]
                y_out[where] = ya[done] - dy[done]
                ok_out[where] = True
                keep = ~finished
                idx = np.flatnonzero(keep) if idx is None else idx[keep]
                xa, ya, txa, tya = xa[keep], ya[keep], txa[keep], tya[keep]
                a, b, c, d = a[keep], b[keep], c[keep], d[keep]
                rx, ry, res = rx[keep], ry[keep], res[keep]
                dx, dy = dx[keep], dy[keep]
                if lam is not None:
                    lam = lam[keep]
                if xa.size == 0:
                    break
            xn = xa - dx
            yn = ya - dy
            Fx_n, Fy_n, a_n, b_n, c_n, d_n = fun(xn, yn)
            rx_n, ry_n = Fx_n - txa, Fy_n - tya
            res_n = rx_n * rx_n + ry_n * ry_n
            accept = res_n <= res
            if accept.all():
                xa, ya, a, b, c, d, rx, ry, res = xn, yn, a_n, b_n, c_n, d_n, rx_n, ry_n, res_n
                if lam is not None:
                    lam = np.minimum(1.0, 2.0 * lam)
            else:
                # Backtrack the rejected points: stay put, halve their step next time.
                xa = np.where(accept, xn, xa)
                ya = np.where(accept, yn, ya)
                a = np.where(accept, a_n, a)
                b = np.where(accept, b_n, b)
                c = np.where(accept, c_n, c)
                d = np.where(accept, d_n, d)
                rx = np.where(accept, rx_n, rx)
                ry = np.where(accept, ry_n, ry)
                res = np.where(accept, res_n, res)
                lam = np.ones(xa.size) if lam is None else lam
                lam = np.where(accept, np.minimum(1.0, 2.0 * lam), 0.5 * lam)
