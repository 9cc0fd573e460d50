"""Stage 5a of calibration: how uncertain the estimate is, two ways.

*Classical*: ``sigma^2 (J^T W J)^-1`` (Hartley & Zisserman, 2nd ed., result 5.10), marginal over
the frame poses by the Schur complement (:mod:`camcal.optimize.covariance`). It assumes every
pixel's error independent, which real residuals are not: a lens model that is too lean, a board
that is not flat or a detector bias make them correlated within a view.

*View-robust*: the cluster-robust sandwich with one cluster per frame (per view for a single
camera),

    cov = S^-1 (sum_f s_f s_f^T) S^-1,   s_f = Jt_f^T (I - H_ff)^-1 r_f,

with ``S`` the Schur-reduced normal matrix, ``Jt_f = J_{z,f} - J_{p,f} V_f^-1 W_f^T`` frame
``f``'s Jacobian with its pose eliminated, and ``H_ff = Jt_f S^-1 Jt_f^T + J_{p,f} V_f^-1
J_{p,f}^T`` the frame's leverage: the "CR3" small-sample form of Bell & McCaffrey (2002) /
Cameron & Miller (2015, section VI.B), which is the delete-one-cluster jackknife to first order.
Without the leverage correction (the plain sandwich) the residuals of a frame understate its
errors, because the frame's own pose and its pull on the intrinsics have already absorbed part
of them; with 10-30 views that understatement is 20-40 %. (The poses are eliminated exactly:
each pose's own score vanishes at the optimum.) With IRLS weights (Huber, Cauchy) the rows are
weighted by their square roots, the M-estimator's sandwich with the IRLS bread. It stays honest
when residuals are correlated within a view, and agrees with the classical one when they are
not.
"""

from __future__ import annotations

from dataclasses import field

import numpy as np

from camcal._dataclass import dataclass
from camcal.errors import DegenerateError
from camcal.optimize import LMResult, marginal_covariance
from camcal.optimize.linalg import EXACT, scaled_inverse
from camcal.optimize.sparse import KnotJacobian

__all__ = ["Uncertainty", "covariances"]


@dataclass(eq=False)  # arrays: no field-wise ==
class Uncertainty:
    """Covariances of the shared parameters ``z`` of a :class:`~camcal.calibration.problem.
    RigProblem`.

    Attributes
    ----------
    classical : (S, S) array
    views : (S, S) array
        View-robust (cluster sandwich over frames).
    information : (S, S) array
        The Schur-reduced normal matrix.
    sigma : float
        Noise per pixel coordinate (residual sum of squares over the degrees of freedom).
    dof : int
    fallbacks : list of str
        Where a computation fell back to a weaker one (recorded in the result and warned).
    pose_inverse : (F, 6, 6) array or None
        The inverses of the solver's undamped pose blocks at the solution
        (:class:`camcal.optimize.MarginalCovariance`), for the projection uncertainty.
    """

    classical: np.ndarray
    views: np.ndarray
    information: np.ndarray
    sigma: float
    dof: int
    fallbacks: list = field(default_factory=list)
    pose_inverse: np.ndarray | None = field(default=None, repr=False)


def _frame_scores(problem, result: LMResult, S_info: np.ndarray, Vinv=None) -> np.ndarray:
    """Leverage-corrected scores ``s_f = Jt_f^T (I - H_ff)^-1 r_f`` per frame ``(F, S)``.

    ``H_ff = Jt S^-1 Jt^T + J_p V_f^-1 J_p^T``; its second term is the projector onto the
    frame's own pose directions, which are orthogonal to ``Jt`` and to ``r`` (the pose's score
    vanishes at the optimum), so on what matters ``(I - H)^-1 = (I - Jt S^-1 Jt^T)^-1`` and by
    the Woodbury identity ``s_f = S (S - Gt_f)^-1 Jt_f^T r_f`` with ``Gt_f = Jt_f^T Jt_f``: only
    the frame's Gram matrix of ``[J_z, J_p]`` and its gradient are needed - the same per-frame
    products as the normal equations, batched over the frames.
    """
    S = problem.n_shared
    J = result.jacobian
    parts = problem.view_parts() if J is None else None
    if parts is not None:
        # solved in parts: each part linearised again and its frames' blocks formed from it
        F = problem.n_views
        U, gz = np.empty((F, S, S)), np.empty((F, S))
        for views, rows, part in parts:
            r, valid, Jk = part.linearize_local(result.z, result.R[views], result.t[views])
            U[views], gz[views] = _frame_grams(part, S, r, Jk, result.used[rows] & valid,
                                               result.weights[rows])
    else:
        r = result.residuals
        used = result.used
        if J is None or r is None:
            r, valid, J = problem.linearize_local(result.z, result.R, result.t, reuse=True)
            used = used & valid
        U, gz = _frame_grams(problem, S, r, J, used, result.weights)
    ne = result.normal_equations
    # Eliminating the frame's pose, [Jt, J_p] = [J_z, J_p] [[I, 0], [-B_f, I]] with
    # B_f = V_f^-1 W_f^T: Jt^T Jt = U_f - W_f B_f (as V_f B_f = W_f^T) and
    # Jt^T r = J_z^T r - B_f^T J_p^T r, where J_p^T r = -g_pose.
    # (F, 6, S); by the inverses the marginal covariance formed, where it has them
    Wt = ne.W.transpose(0, 2, 1)
    B = np.linalg.solve(ne.V, Wt) if Vinv is None else np.matmul(Vinv, Wt)
    Gt = U - np.matmul(ne.W, B)
    bt = gz + np.einsum("fjs,fj->fs", B, ne.g_pose)
    Sfull = S_info
    try:
        y = np.linalg.solve(Sfull[None] - Gt, bt[..., None])[..., 0]
    except np.linalg.LinAlgError:
        # a frame whose leverage is total (its data alone fix a direction): no small-sample
        # correction is possible; the plain scores, and the caller says so
        return bt, False
    return y @ Sfull.T, True



def _frame_grams(problem, S: int, r, J, used, weights):
    """Per frame ``U_f = J_z,f^T J_z,f`` ``(F, S, S)`` and ``J_z,f^T r_f`` ``(F, S)`` of the
    weighted used rows (the rest are zero).

    Only these are new: ``W_f``, ``V_f`` and ``J_p,f^T r_f`` are the solver's normal equations
    at this point, built from the same weighted rows."""
    if isinstance(J, KnotJacobian):
        J = J.to_dense()  # once, for the per-frame Gram matrices
    if np.all(used) and np.all(weights == 1.0):
        rw, Jw = r, J  # least squares on every corner: nothing to mask or weight (no copies)
    else:
        sw = np.sqrt(np.where(used, weights, 0.0))
        rw = sw[:, None] * np.where(used[:, None], np.nan_to_num(r), 0.0)
        Jw = sw[:, None, None] * np.nan_to_num(J)
    F = problem.n_views
    U = np.zeros((F, S, S))
    gz = np.zeros((F, S))
    JT = Jw.transpose(2, 1, 0)  # (K, 2, M): the solver's component-major storage
    for c in range(2):
        if problem.uniform and JT[:, c, :].strides[-1] == JT.itemsize:
            # each Jacobian row's pixels are contiguous: the frames' (S, n_max) blocks are views
            A = JT[:S, c, :].reshape(S, F, -1).transpose(1, 0, 2)  # (F, S, n_max)
        else:
            A = problem.pad(np.ascontiguousarray(Jw[:, c, :S])).transpose(0, 2, 1)
        rc = problem.pad(np.ascontiguousarray(rw[:, c]))  # (F, n_max)
        U += np.matmul(A, A.transpose(0, 2, 1))
        gz += np.matmul(A, rc[..., None])[..., 0]
    return U, gz


def covariances(problem, result: LMResult) -> Uncertainty:
    """Classical and view-robust covariances of the free shared parameters at a solution.

    Raises
    ------
    DegenerateError
        A frame's pose block is singular (the frame's corners do not determine its pose).
    """
    try:
        mc = marginal_covariance(problem, result)
    except np.linalg.LinAlgError:
        raise DegenerateError(_singular_frame_message(problem, result)) from None
    S = mc.information
    G = problem.n_views
    fallbacks = []
    Sinv, how = scaled_inverse(S, singular="pinv") if S.shape[0] else (S, EXACT)
    if how != EXACT:
        fallbacks.append("the reduced normal matrix is singular or nearly so (a combination "
                         "the data do not determine): the covariances use its pseudo-inverse, "
                         "in which that combination has no uncertainty at all")
    classical = mc.covariance
    if S.shape[0] and not np.all(np.isfinite(classical)):
        classical = mc.sigma**2 * Sinv
    if S.shape[0] and G > 1:
        s, corrected = _frame_scores(problem, result, S, mc.pose_inverse)
        if not corrected:
            fallbacks.append("the view-robust covariance has no small-sample (leverage) "
                             "correction: a view alone determines part of the intrinsics; "
                             "std_views then understates the uncertainty - add views")
        meat = s.T @ s
        views = Sinv @ meat @ Sinv
    else:
        views = np.full_like(S, np.nan)
    if result.lstsq_steps:
        fallbacks.append(f"{result.lstsq_steps} solver iteration(s) met a singular damped "
                         "system and took its least-squares step")
    return Uncertainty(classical, 0.5 * (views + views.T), S, mc.sigma, mc.dof, fallbacks,
                       mc.pose_inverse)


def _singular_frame_message(problem, result) -> str:
    ne = result.normal_equations
    if ne is None:
        return "a frame's pose is not determined by its corners; drop that view"
    bad = [f for f in range(ne.V.shape[0]) if np.linalg.matrix_rank(ne.V[f]) < 6]
    frames = [problem.obs.frames[f] for f in bad] if hasattr(problem, "obs") else bad
    return (f"the pose of view(s) {frames} is not determined by their corners (too few or "
            "collinear points); drop those views")
