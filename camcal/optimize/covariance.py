"""The marginal covariance of the shared (intrinsic) parameters and a check of what the data fix.

At the least-squares optimum the covariance of all parameters is ``sigma^2 (J^T J)^-1``
(Hartley & Zisserman, 2nd ed., section 5.2.3, result 5.10). Its block for the shared
parameters is the inverse of the Schur complement of the pose blocks,
``(U - W V^-1 W^T)^-1`` (the marginal over the poses, H&Z appendix A6.4), so the intrinsic
covariance never needs the full ``(S + 6V)`` inverse. ``sigma^2`` is estimated as the residual
sum of squares over the degrees of freedom, ``2 M - S - 6 V`` (the per-coordinate variance).

A direction the data do not determine shows as a near-zero eigenvalue of the reduced matrix
scaled to unit diagonal (a correlation-type matrix, invariant to the parameters' units);
:func:`undetermined_combinations` reports such directions by name.
"""

from __future__ import annotations

import numpy as np

from camcal._dataclass import dataclass
from camcal.errors import DegenerateError
from camcal.optimize.linalg import scaled_inverse
from camcal.optimize.lm import LMResult
from camcal.optimize.normal import normal_equations_local, schur_reduce
from camcal.optimize.problem import LeastSquaresProblem

__all__ = ["MarginalCovariance", "marginal_covariance", "undetermined_combinations"]


@dataclass(eq=False)  # arrays: no field-wise ==
class MarginalCovariance:
    """Covariance of the shared parameters.

    Attributes
    ----------
    covariance : (S, S) array
        ``sigma^2 S^-1`` in the free-parameter coordinates ``z`` (NaN where ``S`` is singular).
    information : (S, S) array
        The Schur-reduced normal matrix ``S`` (without ``sigma^2``).
    sigma : float
        Estimated residual standard deviation per coordinate, pixels.
    dof : int
        Degrees of freedom ``2 M - S - 6 V``.
    inverse : str
        How ``S`` was inverted (:mod:`camcal.optimize.linalg`: ``"exact"``, or ``"nan"`` where
        it is singular).
    pose_inverse : (V, 6, 6) array or None
        The inverses of the undamped pose blocks ``V_v`` of the result's own normal equations,
        which the reduction eliminated: what the view-robust covariance and the projection
        uncertainty need again, so they are inverted once (None where the result has no normal
        equations and they were formed here).
    """

    covariance: np.ndarray
    information: np.ndarray
    sigma: float
    dof: int
    inverse: str = "exact"
    pose_inverse: np.ndarray | None = None


def marginal_covariance(problem: LeastSquaresProblem, result: LMResult) -> MarginalCovariance:
    """Covariance of the free shared parameters at a solution of :func:`camcal.optimize.solve`.

    The final IRLS weights are used (all ones for least squares), so for a robust loss this is
    the usual sandwich-free IRLS approximation.

    Parameters
    ----------
    problem : LeastSquaresProblem
    result : LMResult

    Returns
    -------
    MarginalCovariance

    Raises
    ------
    DegenerateError
        A view's pose block is singular (its observations do not fix its pose); the message
        names the view.
    """
    used = result.used
    w = result.weights
    ne = result.normal_equations
    if ne is None:
        r, valid, J = problem.linearize_local(result.z, result.R, result.t, reuse=True)
        used = used & valid
        w = np.where(used, w if w.any() else 1.0, 0.0)
        r = np.where(used[:, None], r, 0.0)
        J = np.where(used[:, None, None], J, 0.0)
        ne = normal_equations_local(problem, r, J, w)
    try:
        S, _, Vinv = schur_reduce(ne)
    except np.linalg.LinAlgError:
        raise _singular_pose(problem, ne, used, w) from None
    n_free = problem.n_shared + 6 * problem.n_views
    dof = int(2 * np.count_nonzero(used) - n_free)
    if np.all(w[used] == 1.0):
        # least squares: the cost is half the residual sum of squares (and of the prior terms,
        # which are not measurements)
        prior = problem.prior(result.z)
        rss = 2.0 * result.cost - (0.0 if prior is None else float(prior[0] @ prior[0]))
    else:
        r = result.residuals
        if r is None:
            r, _ = problem.residuals(result.z, result.R, result.t)
        rss = float(np.sum(w[:, None] * np.where(used[:, None], r, 0.0) ** 2))
    sigma = float(np.sqrt(rss / dof)) if dof > 0 else float("nan")
    # NaN where S is singular: the caller decides what an undetermined direction gets
    cov, how = scaled_inverse(S, singular="nan", check_condition=False, factor=sigma**2)
    # the pose-block inverses are the result's own only where ne is its own
    return MarginalCovariance(cov, S, sigma, dof, how,
                              Vinv if ne is result.normal_equations else None)


def _singular_pose(problem, ne, used, w) -> DegenerateError:
    """The error for a pose block the observations do not determine, naming the view from the
    problem's layout: ``problem.view_names[v]`` where the problem names its views, the input
    view number ``problem.obs.frames[v]`` where it keeps a subset of them (the calibration's
    problem), else the index ``v``."""
    s = np.linalg.svd(ne.V, compute_uv=False)  # (V, 6), batched
    bad = np.flatnonzero(~(s[:, -1] > 1e-12 * np.maximum(s[:, 0], 1e-300)))
    counts = np.bincount(problem.view[used & (w > 0)], minlength=problem.n_views)
    names = getattr(problem, "view_names", None)
    frames = getattr(getattr(problem, "obs", None), "frames", None)

    def label(v: int) -> str:
        if names is not None:
            return f"view {names[v]}"
        return f"view {frames[v] if frames is not None else v}"

    if bad.size == 0:  # inv failed on a block the SVD calls regular: name the worst one
        bad = np.array([int(np.argmin(s[:, -1] / np.maximum(s[:, 0], 1e-300)))])
    views = ", ".join(f"{label(int(v))} ({counts[v]} weighted point(s))" for v in bad[:5])
    more = f" and {bad.size - 5} more" if bad.size > 5 else ""
    return DegenerateError(
        f"the pose of {views}{more} is not determined by its observations (its 6x6 block of "
        "the normal equations is singular: too few points, all of them rejected or "
        "down-weighted to zero, or all on one line), so no covariance can be computed; drop "
        "that view or check its corners"
    )


def undetermined_combinations(information: np.ndarray, names, rcond: float = 1e-8):
    """Parameter combinations the data do not determine.

    Parameters
    ----------
    information : (S, S) array
        A (Schur-reduced) normal matrix.
    names : sequence of S str
        Names of its parameters.
    rcond : float
        An eigenvalue of the unit-diagonal matrix below ``rcond`` (its largest is at least 1)
        marks an undetermined direction: the parameters' variance along it is inflated by more
        than ``1 / rcond``.

    Returns
    -------
    list of (str, float)
        Each undetermined direction as a readable combination (``"0.71 fx - 0.70 fy"``, the
        components above 0.1 of the unit eigenvector) and its eigenvalue.
    """
    S = np.asarray(information, dtype=np.float64)
    if S.shape[0] == 0:
        return []
    diag = np.diag(S)
    if not np.all(np.isfinite(diag) & (diag > 0)):
        # zero: nothing observes the parameter; negative or not finite: the reduced normal
        # equations of a nearly singular problem lost their definiteness to rounding
        return [(f"{n} (no observation depends on it)" if dg == 0 else
                 f"{n} (not determined: its reduced normal equations are not positive)", 0.0)
                for n, dg in zip(names, diag, strict=True) if not (dg > 0)]
    d = np.sqrt(diag)
    C = S / np.outer(d, d)
    lam, vec = np.linalg.eigh(C)
    out = []
    for k in np.nonzero(lam < rcond)[0]:
        v = vec[:, k]
        v = v if v[np.argmax(np.abs(v))] > 0 else -v
        terms = [(c, n) for c, n in zip(v, names, strict=True) if abs(c) >= 0.1]
        text = " ".join(f"{'-' if c < 0 else '+'} {abs(c):.2f} {n}" for c, n in terms)
        out.append((text.lstrip("+ "), float(lam[k])))
    return out
