"""Levenberg-Marquardt on block-sparse normal equations, with a Schur complement over poses.

The unknowns of a calibration split into a small *shared* block (the free intrinsics, tens of
numbers) and one 6-DoF pose per view. The Jacobian of the stacked residuals is block-sparse: a
view's residuals depend on the shared block and on that view's pose only, so the normal matrix is

    [ U    W ]        U  (S, S)       shared-shared
    [ W^T  V ]        W  (S, 6V)      shared-pose, one (S, 6) block per view
                      V  (6V, 6V)     block diagonal, one (6, 6) block per view

Eliminating the poses (Schur complement, Triggs et al., "Bundle adjustment - a modern synthesis",
2000, section 6.1; Hartley & Zisserman, 2nd ed., appendix A6.3) gives the reduced system
``(U - W V^-1 W^T) dz = g_z - W V^-1 g_v`` of size S, after which each pose step follows from its
own 6x6 block, so an iteration costs O(views): batched ``(V, 6, 6)`` inverses and matrix products.

Poses are updated on the manifold by a left perturbation ``R <- exp(dw) R``, ``t <- t + dt``
(rotation first in the 6-vector), so no rotation-vector singularity can trap the solver. The
damping follows Marquardt (diagonal scaling, 1963) with Nielsen's update of the damping factor
(Madsen, Nielsen & Tingleff, "Methods for non-linear least squares problems", 2004, eq. 3.14).
Robust losses are handled by iteratively reweighted least squares: the weights ``rho'(|r|^2)``
are recomputed at each linearisation and the step is accepted on the robust cost.

The solver uses only the hooks of :class:`~camcal.optimize.problem.LeastSquaresProblem`
(one camera's :class:`~camcal.optimize.reprojection.ReprojectionProblem`, a rig's
:class:`~camcal.calibration.problem.RigProblem`), and returns arrays that it owns: the last
Jacobian is released by the problem before it is kept in the result.
"""

from __future__ import annotations

from dataclasses import field

import numpy as np

from camcal._dataclass import dataclass
from camcal._rows import finite_rows, sq_norms
from camcal.errors import InputError
from camcal.geometry import so3
from camcal.optimize.linalg import EXACT, scaled_solve
from camcal.optimize.normal import NormalEquations, normal_equations_local, schur_reduce
from camcal.optimize.problem import LeastSquaresProblem
from camcal.optimize.robust import Loss, get_loss
from camcal.optimize.sparse import KnotJacobian

__all__ = ["LMResult", "solve", "retract_poses"]


def retract_poses(R: np.ndarray, t: np.ndarray, d: np.ndarray):
    """Apply pose steps ``d`` ``(V, 6)``: ``R <- exp(dw) R``, ``t <- t + dt``."""
    return so3.exp_times(d[:, :3], R), t + d[:, 3:]


@dataclass(eq=False)  # arrays: no field-wise ==
class LMResult:
    """Outcome of :func:`solve`.

    Attributes
    ----------
    z : (S,) free shared parameters at the solution
    R : (V, 3, 3) rotations ``cam_from_board``
    t : (V, 3) translations
    cost : float
        Final ``0.5 * sum rho(|r_i|^2)`` over the used observations (pixels^2).
    initial_cost : float
    iterations : int
        Linearisations performed.
    n_evaluations : int
        Residual evaluations (including rejected steps).
    status : str
        ``"gradient"``, ``"cost"``, ``"step"`` (converged by that rule), ``"max_iterations"``,
        ``"stalled"`` (no step reduces the cost any more) or ``"invalid_start"``.
    message : str
    success : bool
    used : (M,) bool
        Observations in the cost (valid at the start, in the problem's sorted order).
    weights : (M,) float
        The final IRLS weights.
    normal_equations : NormalEquations or None
        Undamped, at the final point (for the covariance); when the solve ends by the cost
        rule on a last step evaluated by its residuals alone, at the point before that step
        (it changes the cost by at most ``ftol`` relative, the covariance far less than its
        own precision).
    residuals : (M, 2) array or None
        At the final point, in the problem's (view-sorted) order; zeros for unused rows.
    jacobian : (M, 2, S + 6) array or None
        Where ``normal_equations`` are (zeros for unused rows); the result's own (released by
        the problem); None when the last evaluation overwrote it or the problem was solved in
        parts (:meth:`~camcal.optimize.problem.LeastSquaresProblem.view_parts`).
    lstsq_steps : int
        Iterations whose damped reduced system was singular and was solved by least squares
        (:func:`camcal.optimize.linalg.scaled_solve`).
    """

    z: np.ndarray
    R: np.ndarray
    t: np.ndarray
    cost: float
    initial_cost: float
    iterations: int
    n_evaluations: int
    status: str
    message: str
    success: bool
    used: np.ndarray = field(repr=False)
    weights: np.ndarray = field(repr=False)
    normal_equations: NormalEquations | None = field(default=None, repr=False)
    residuals: np.ndarray | None = field(default=None, repr=False)
    jacobian: np.ndarray | None = field(default=None, repr=False)
    lstsq_steps: int = 0


_MESSAGES = {
    "gradient": "converged: the gradient is orthogonal to the residuals (gtol)",
    "cost": "converged: the relative cost reduction fell below ftol",
    "step": "converged: the relative parameter step fell below xtol",
    "max_iterations": "stopped: max_iterations reached before convergence",
    "stalled": "stopped: the damping grew without finding a step that reduces the cost",
    "invalid_start": "stopped: no observation is valid at the initial parameters",
}


# Relative cost reduction of an accepted step below which the solve counts as settled: the next
# step may then be judged by its predicted reduction alone (see solve).
_SETTLED = 1e-4
# |rho - 1| below which an accepted step's reduction counts as predicted (see _accept)
_PREDICTED = 0.1


def _trial_cost(r, valid, used, all_used: bool, loss: Loss) -> float:
    """Cost of a trial point's residuals; inf when a used observation became invalid or the
    cost is not finite (the step is then rejected)."""
    if not (valid.all() if all_used else np.all(valid[used])):
        return np.inf
    cost = _robust_cost(r, used, loss, all_used)
    return cost if np.isfinite(cost) else np.inf


def _robust_cost(r, used, loss: Loss, all_used: bool = False) -> float:
    if type(loss) is Loss:
        return 0.5 * float((r * r).sum() if all_used else (r[used] ** 2).sum())
    s = sq_norms(r)
    return 0.5 * float(np.sum(loss.rho(s if all_used else s[used])))



def _masked(J, used: np.ndarray):
    """``J`` with the rows of unused observations zeroed (dense or :class:`KnotJacobian`)."""
    if isinstance(J, KnotJacobian):
        return J.masked(used)
    return np.where(used[:, None, None], J, 0.0)


def _storage(J):
    """The array a Jacobian lives in (what a later linearisation may overwrite)."""
    return J.dense if isinstance(J, KnotJacobian) else J


def _weighted_system(problem, z, r, J, used, all_used: bool, plain: bool, loss):
    """Zero the unused residuals, weight the rest by the IRLS weights of ``loss``, form the
    block normal equations and add the problem's prior terms; returns ``(r, J, w, ne)``."""
    r, J, w = _weighted_rows(r, J, used, all_used, plain, loss)
    ne = normal_equations_local(problem, r, J, None if plain else w)
    _add_prior(problem, z, ne)
    return r, J, w, ne


def _weighted_rows(r, J, used, all_used: bool, plain: bool, loss):
    """``(r, J, w)``: the unused rows zeroed, and the IRLS weights of ``loss`` (least
    squares: unit weights, no reweighting pass over the Jacobian)."""
    if not all_used:
        r = np.where(used[:, None], r, 0.0)
        J = _masked(J, used)
    if plain:
        return r, J, used.astype(np.float64)
    return r, J, np.where(used, loss.weight(sq_norms(r)), 0.0)


def _add_prior(problem, z, ne: NormalEquations) -> None:
    prior = problem.prior(z)
    if prior is not None:
        rp, Jp = prior
        ne.U += Jp.T @ Jp
        ne.g_shared -= Jp.T @ rp


def _linearize_parts(problem, parts, z, R, t, used, plain: bool, loss):
    """A problem linearised part by part (:meth:`LeastSquaresProblem.view_parts`): each part's
    Jacobian goes into the normal equations at once and is dropped, so the whole is never held.

    ``used`` None: at the start (an observation is used where valid and finite). Returns
    ``(r, valid, (w, ne))``, ``r`` as linearised (NaN rows where invalid), ``w`` and ``ne``
    as :func:`_weighted_system` gives them (without the prior terms): every row's weight and
    every view's blocks the same, ``U`` and the shared gradient summed part by part.
    """
    M, S, V = problem.n_obs, problem.n_shared, problem.n_views
    r, valid, w = np.empty((M, 2)), np.empty(M, bool), np.empty(M)
    U, g_s = np.zeros((S, S)), np.zeros(S)
    W, Vb, g_p = np.empty((V, S, 6)), np.empty((V, 6, 6)), np.empty((V, 6))
    for views, rows, part in parts:
        rk, vk, Jk = part.linearize_local(z, R[views], t[views])
        r[rows], valid[rows] = rk, vk
        uk = vk & finite_rows(rk) if used is None else used[rows]
        rk, Jk, w[rows] = _weighted_rows(rk, Jk, uk, bool(uk.all()), plain, loss)
        ne = normal_equations_local(part, rk, Jk, None if plain else w[rows])
        U += ne.U
        g_s += ne.g_shared
        W[views], Vb[views], g_p[views] = ne.W, ne.V, ne.g_pose
    return r, valid, (w, NormalEquations(U, W, Vb, g_s, g_p))


def _prior_cost(problem, z) -> float:
    prior = problem.prior(z)
    return 0.0 if prior is None else 0.5 * float(prior[0] @ prior[0])

def solve(
    problem: LeastSquaresProblem,
    z0,
    R0,
    t0,
    loss=None,
    max_iterations: int = 100,
    ftol: float = 1e-10,
    xtol: float = 1e-12,
    gtol: float = 1e-12,
    mu0: float = 1e-6,
) -> LMResult:
    """Minimise the (robust) reprojection error by Levenberg-Marquardt with a Schur complement.

    Parameters
    ----------
    problem : LeastSquaresProblem
    z0 : (S,) array
        Initial free parameters.
    R0 : (V, 3, 3) array, t0 : (V, 3) array
        Initial poses.
    loss : Loss, str or None
        Robust loss (see :func:`camcal.optimize.robust.get_loss`); None is least squares.
    max_iterations : int
    ftol : float
        Stop when an accepted step reduces the cost by less than ``ftol`` relative, and the
        model predicted no more.
    xtol : float
        Stop when the step is below ``xtol`` relative to the parameters (intrinsics and
        translations relative to their size, rotations in radians).
    gtol : float
        Stop when every gradient component is below ``gtol`` times the product of its
        Jacobian column's norm and the residual norm (MINPACK's cosine test).
    mu0 : float
        Initial damping relative to the normal matrix diagonal.

    Returns
    -------
    LMResult
        Observations that are invalid at the start (e.g. behind the camera) are excluded from
        the cost; a step that makes an included one invalid is rejected.
    """
    loss = get_loss(loss)
    z = np.array(z0, dtype=np.float64).reshape(-1)
    R = np.array(R0, dtype=np.float64).reshape(-1, 3, 3)
    t = np.array(t0, dtype=np.float64).reshape(-1, 3)
    nv = problem.n_views
    if R.shape[0] != nv or t.shape[0] != nv or z.size != problem.n_shared:
        raise InputError(
            f"solve: expected {problem.n_shared} shared parameters and {nv} poses, got "
            f"{z.size}, {R.shape[0]} rotations and {t.shape[0]} translations"
        )
    st = _Solve(problem, loss, _Tolerances(ftol, xtol, gtol), z, R, t, mu0)
    if not np.any(st.used):
        return LMResult(z, R, t, np.inf, np.inf, 0, st.n_eval, "invalid_start",
                        _MESSAGES["invalid_start"], False, st.used, np.zeros(st.used.size))
    status = "max_iterations"
    while st.it < max_iterations:
        status = st.iterate()
        if status != "max_iterations":
            break
    return st.result(status)


@dataclass(frozen=True)
class _Tolerances:
    ftol: float
    xtol: float
    gtol: float


class _Solve:
    """The state of one :func:`solve`: the point, its residuals and Jacobian, the damping.

    Every trial point is evaluated with its Jacobian: an accepted step (the usual case with
    Marquardt damping) then needs no second pass over the data at the next iteration.
    """

    def __init__(self, problem, loss: Loss, tol: _Tolerances, z, R, t, mu0: float):
        self.problem, self.loss, self.tol = problem, loss, tol
        self.z, self.R, self.t = z, R, t
        self.plain = type(loss) is Loss
        # a large problem in parts: J is then the weights and normal equations at the point
        self.parts = problem.view_parts()
        self.r, valid, self.J = self._linearize(z, R, t, None)
        self.used = valid & finite_rows(self.r)
        self.n_eval = 1
        self.all_used = bool(np.all(self.used))
        self.cost = self.initial_cost = (
            _robust_cost(self.r, self.used, loss, self.all_used) + _prior_cost(problem, z)
            if np.any(self.used) else np.inf)
        self.mu, self.nu = mu0, 2.0
        self.stale = False  # J's storage was overwritten by a rejected trial's Jacobian
        self.settled = False  # the last accepted step changed the cost by little, as predicted
        self.it = 0
        self.ne = None
        self.w = None
        self.lstsq_steps = 0  # damped systems that were singular, solved by least squares

    def _linearize(self, z, R, t, used):
        """``(r, valid, J)`` at a point; for a problem in parts, ``(w, ne)`` in place of ``J``
        (:func:`_linearize_parts`)."""
        if self.parts is None:
            return self.problem.linearize_local(z, R, t, reuse=True)
        return _linearize_parts(self.problem, self.parts, z, R, t, used, self.plain, self.loss)

    def _system(self) -> None:
        if self.parts is None:
            self.r, self.J, self.w, self.ne = _weighted_system(
                self.problem, self.z, self.r, self.J, self.used, self.all_used, self.plain,
                self.loss)
            return
        # formed with the linearisation, part by part: only the residuals' masking is left
        self.w, self.ne = self.J
        if not self.all_used:
            self.r = np.where(self.used[:, None], self.r, 0.0)
        _add_prior(self.problem, self.z, self.ne)

    def _damping(self):
        """``(d_shared, d_pose)`` of the normal equations, or None when the gradient test
        (MINPACK's gtol: the cosine between the residual and each Jacobian column) is met."""
        ne, r, w = self.ne, self.r, self.w
        # (read-only views of the diagonals: every use below makes a new array)
        d_shared = np.diag(ne.U)
        d_pose = np.diagonal(ne.V, axis1=1, axis2=2)
        rr = float((r * r).sum() if self.plain else (w[:, None] * r * r).sum())
        # |g| <= gtol |J_col| |r| for every column, in squares (no square roots); a NaN fails it
        bound = self.tol.gtol * self.tol.gtol * rr
        gs, gp = ne.g_shared, ne.g_pose
        if bool((gs * gs <= bound * d_shared).all()) and bool((gp * gp <= bound * d_pose).all()):
            return None
        # Marquardt's scaling by the diagonal, floored so a weakly observed direction still
        # gets damped.
        floor = 1e-9 * max(d_shared.max(initial=0.0), d_pose.max(initial=0.0))
        return np.maximum(d_shared, floor), np.maximum(d_pose, floor)

    def _step(self, d_shared, d_pose):
        """The damped Schur step ``(dz, dv)`` and its predicted cost reduction."""
        ne, mu = self.ne, self.mu
        Sred, rhs, Vinv = schur_reduce(ne, mu * d_shared, mu * d_pose)
        dz, how = scaled_solve(Sred, rhs)
        if how != EXACT:
            self.lstsq_steps += 1
        # (matrix products, a third of einsum's cost on these small blocks)
        dv = np.matmul(Vinv, (ne.g_pose - np.matmul(dz, ne.W))[..., None])[..., 0]
        pred = 0.5 * (dz @ (ne.g_shared + mu * d_shared * dz)
                      + np.sum(dv * (ne.g_pose + mu * d_pose * dv)))
        return dz, dv, pred

    def _final_step(self, z, R, t):
        """``(cost, residuals)`` at ``(z, R, t)`` when the step there ends the solve by the
        cost rule (it reduces the cost, by at most ``ftol`` relative), decided from its
        residuals alone (no Jacobian); else None."""
        r, valid = self.problem.residuals(z, R, t)
        new_cost = _trial_cost(r, valid, self.used, self.all_used, self.loss)
        new_cost += _prior_cost(self.problem, z)
        return (new_cost, r) if 0.0 < self.cost - new_cost <= self.tol.ftol * new_cost else None

    def _evaluate(self, admissible: bool, z, R, t):
        """``(cost, r, J)`` of a trial point (inf where it is not admissible or a used
        observation became invalid)."""
        if not admissible:
            # a non-finite step, or outside a parameter's bounds: rejected like a step that
            # raises the cost, so the damping grows and the step shrinks back inside
            return np.inf, None, None
        # (the previous Jacobian buffer is free: everything needed is in ne)
        r_new, valid_new, J_new = self._linearize(z, R, t, self.used)
        self.stale = self.stale or (self.parts is None and np.may_share_memory(
            _storage(J_new), _storage(self.J)))
        self.n_eval += 1
        # NaN anywhere in the used residuals makes the cost NaN: rejected below
        cost = _trial_cost(r_new, valid_new, self.used, self.all_used, self.loss)
        return cost + _prior_cost(self.problem, z), r_new, J_new

    def iterate(self) -> str:
        """One linearisation and the trials until a step is accepted; the status after it
        (``"max_iterations"``: go on)."""
        self.it += 1
        self._system()
        damping = self._damping()
        if damping is None:
            return "gradient"
        ftol = self.tol.ftol
        first_trial = True
        while True:
            dz, dv, pred = self._step(*damping)
            z_new = self.z + dz
            R_new, t_new = retract_poses(self.R, self.t, dv)
            admissible = bool(np.isfinite(z_new).all() and np.isfinite(dv).all()) and (
                self.problem.feasible(z_new))
            last = (admissible and first_trial and self.settled
                    and 0.0 < pred <= ftol * self.cost and self._final_step(z_new, R_new, t_new))
            if last:
                # The last step of a converged solve: the step taken as always, but only its
                # residuals computed. The solve ends where it always did; the Jacobian and the
                # normal equations (for the covariance) are those of the point one step
                # before, which this step moves by a relative ftol in cost.
                self.z, self.R, self.t = z_new, R_new, t_new
                self.cost, self.r = last
                self.n_eval += 1
                return "cost"
            first_trial = False
            new_cost, r_new, J_new = self._evaluate(admissible, z_new, R_new, t_new)
            rho = (self.cost - new_cost) / pred if pred > 0 else -1.0
            if rho > 0:
                return self._accept(dz, dv, pred, rho,
                                    (z_new, R_new, t_new, new_cost, r_new, J_new))
            if pred <= 1e-3 * ftol * self.cost or self._small_step(dz, dv):
                # The model predicts essentially nothing: at the optimum to machine precision.
                return "step"
            self.mu *= self.nu
            self.nu *= 2.0
            if self.mu > 1e16:
                return "stalled"

    def _small_step(self, dz, dv) -> bool:
        """Whether the problem's relative step is at most ``xtol``. The poses' rotation steps
        (radians) are among the components it takes the largest of (``solve``'s xtol rule):
        while any of them is larger, the answer is no without the rest. (A problem whose
        relative step left them out could only be stopped later by this, never earlier.)"""
        if dv.size and float(np.abs(dv[:, :3]).max()) > self.tol.xtol:
            return False
        return self.problem.relative_step(self.z, self.t, dz, dv) <= self.tol.xtol

    def _accept(self, dz, dv, pred, rho, new) -> str:
        reduction = self.cost - new[3]
        small_step = self._small_step(dz, dv)
        self.z, self.R, self.t, self.cost, self.r, self.J = new
        self.stale = False
        self.ne = None  # the next normal equations are at the new point
        self.mu *= max(1.0 / 3.0, 1.0 - (2.0 * rho - 1.0) ** 3)
        self.nu = 2.0
        ftol = self.tol.ftol
        # the quadratic model is trusted for the next step's verdict when this step changed
        # the cost by little, or by what it predicted: a loose solve (a rig camera's own fit)
        # then ends with one linearisation fewer after a large but well-predicted step
        self.settled = rho > 0.5 and (reduction <= _SETTLED * self.cost
                                      or abs(rho - 1.0) < _PREDICTED)
        if reduction <= ftol * self.cost and pred <= ftol * self.cost:
            return "cost"
        return "step" if small_step else "max_iterations"

    def result(self, status: str) -> LMResult:
        if self.ne is None:
            # stopped right after an accepted step: the normal equations at the final point,
            # for the covariance, from the Jacobian already computed there
            self._system()
        # otherwise ne is already at the final point (a gradient stop, or a rejected trial)
        success = status in ("gradient", "cost", "step")
        r = np.where(self.used[:, None], self.r, 0.0) if not self.all_used else self.r
        J = None if self.stale or self.parts is not None else self.problem.release(self.J)
        return LMResult(self.z, self.R, self.t, self.cost, self.initial_cost, self.it,
                        self.n_eval, status, _MESSAGES[status], success, self.used, self.w,
                        self.ne, r, J, self.lstsq_steps)
