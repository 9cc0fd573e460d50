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

The problem is data (:class:`ReprojectionProblem`: which observation belongs to which view,
the points, the pixels, the parameter basis) and :func:`solve` only uses this protocol of it,
so another block structure (a stereo rig: shared = both cameras' intrinsics and the rig
transform, per view = the rig pose) can reuse the solver unchanged:

- ``n_views``, ``n_shared``, ``basis`` (P, S) and ``params(z)``;
- ``linearize_local(z, R, t, reuse) -> (r (M, 2), valid (M,), J (M, 2, S + 6))``;
- the observation layout ``view``, ``slot``, ``n_max``, ``uniform`` and ``pad()``, from which
  :func:`normal_equations_local` builds the per-view blocks;
- optionally ``feasible(z)`` (False rejects a step: parameters outside a model's bounds) and
  ``relative_step(z, t, dz, dv)`` (the step size tested against ``xtol``).
"""

from __future__ import annotations

from dataclasses import field

import numpy as np

from camcal._dataclass import dataclass
from camcal._rows import finite_rows, norms, sq_norms
from camcal.camera import project_camera_frame
from camcal.errors import InputError
from camcal.geometry import so3
from camcal.models.base import Model
from camcal.optimize.robust import Loss, get_loss

__all__ = [
    "ReprojectionProblem",
    "NormalEquations",
    "LMResult",
    "solve",
    "normal_equations",
    "normal_equations_local",
    "schur_reduce",
]


class ReprojectionProblem:
    """Reprojection error of 3D target points observed by one camera in several views.

    The residual of observation ``i`` is ``pi(params, R_v X_i + t_v) - uv_i`` (pixels), with
    ``v = view[i]``. The shared parameters are the free intrinsics ``z``, mapped to the model's
    full parameter vector by ``params = p0 + basis @ z``: a fixed parameter has no column in
    ``basis`` (it is removed from the tangent space), a parameter tied to another shares one
    (``fx/fy`` held at its initial ratio).

    Parameters
    ----------
    lens : Model
    p0 : (P,) array
        Parameter vector at ``z = 0`` (the fixed parameters keep these values).
    basis : (P, S) array
        Columns of the free directions.
    object_points : (M, 3) array
        Target points, one row per observation.
    pixels : (M, 2) array
        Observed pixels.
    view : (M,) int array
        View index of each observation, in ``[0, n_views)``; every view needs observations.
    n_views : int

    Raises
    ------
    InputError
        Inconsistent shapes or a view without observations.
    """

    def __init__(self, lens: Model, p0, basis, object_points, pixels, view, n_views: int):
        self.lens = lens
        self.p0 = np.asarray(p0, dtype=np.float64).copy()
        self.basis = np.asarray(basis, dtype=np.float64)
        X = np.asarray(object_points, dtype=np.float64).reshape(-1, 3)
        uv = np.asarray(pixels, dtype=np.float64).reshape(-1, 2)
        view = np.asarray(view, dtype=np.intp).reshape(-1)
        if not (X.shape[0] == uv.shape[0] == view.shape[0]):
            raise InputError(
                f"object_points ({X.shape[0]}), pixels ({uv.shape[0]}) and view ({view.shape[0]}) "
                "must have one row per observation"
            )
        if self.basis.shape[0] != self.p0.size:
            raise InputError(f"basis must have {self.p0.size} rows, got {self.basis.shape}")
        counts = np.bincount(view, minlength=n_views)
        if counts.size != n_views or np.any(counts == 0):
            raise InputError(
                f"every view in [0, {n_views}) needs observations; counts per view: {counts}"
            )
        # Observations sorted by view so that per-view blocks are contiguous; the padded layout
        # (V, n_max) lets every per-view reduction be one batched matrix product.
        order = np.argsort(view, kind="stable")
        self.order = order
        self.X = X[order]
        self.uv = uv[order]
        self.view = view[order]
        self.n_views = int(n_views)
        self.counts = counts
        starts = np.concatenate([[0], np.cumsum(counts)[:-1]])
        self.slot = np.arange(self.view.size) - starts[self.view]
        self.n_max = int(counts.max())
        self.uniform = bool(np.all(counts == self.n_max))
        self.X_pad = self.pad(self.X)
        self._buffers = None
        # When every basis column picks one parameter (the usual case: fixed parameters simply
        # removed), the shared Jacobian columns are written directly, without the basis product.
        B = self.basis
        unit = (np.count_nonzero(B, axis=0) == 1) & np.all((B == 0) | (B == 1), axis=0)
        self._select = [int(np.argmax(B[:, c])) for c in range(B.shape[1])] if unit.all() else None

    @property
    def n_obs(self) -> int:
        return int(self.view.size)

    @property
    def n_shared(self) -> int:
        return int(self.basis.shape[1])

    def params(self, z: np.ndarray) -> np.ndarray:
        """Full parameter vector ``(P,)`` of the free-parameter vector ``z`` ``(S,)``."""
        return self.p0 + self.basis @ z

    def _camera_points(self, R, t):
        # One batched (n_max, 3) @ (3, 3) product per view instead of a gather of M rotations.
        RX = np.matmul(self.X_pad, R.transpose(0, 2, 1))
        return self.unpad(RX), self.unpad(RX + t[:, None, :])

    def residuals(self, z, R, t):
        """Residuals ``(M, 2)`` (pixels, NaN where invalid) and the valid flags ``(M,)``."""
        _, Xc = self._camera_points(R, t)
        uv, valid = project_camera_frame(self.lens, self.params(z), Xc)
        return uv - self.uv, valid

    def linearize(self, z, R, t):
        """Residuals and Jacobians at ``(z, R, t)``.

        Returns
        -------
        r : (M, 2) array
        valid : (M,) bool array
        J_shared : (M, 2, S) array
            Derivative with respect to ``z``.
        J_pose : (M, 2, 6) array
            Derivative with respect to the left perturbation ``(dw, dt)`` of the view's pose:
            ``d Xc / d dw = -[R X]_x``, ``d Xc / d dt = I``.
        """
        r, valid, J = self.linearize_local(z, R, t)
        S = self.n_shared
        return r, valid, J[..., :S], J[..., S:]

    def _camera_points_t(self, R, t):
        """``R X`` and ``R X + t`` as component rows ``(3, M)`` (each row contiguous)."""
        RX = np.matmul(R, self.X_pad.transpose(0, 2, 1))  # (V, 3, n_max)
        if self.uniform:
            RXt = RX.transpose(1, 0, 2).reshape(3, -1)
            return RXt, RXt + np.repeat(t.T, self.n_max, axis=1)
        RXt = RX.transpose(1, 0, 2)[:, self.view, self.slot]
        return RXt, RXt + t.T[:, self.view]

    def linearize_local(self, z, R, t, reuse: bool = False):
        """As :meth:`linearize`, with both Jacobians in one ``(M, 2, S + 6)`` array (shared
        columns first), the layout the normal equations are built from.

        The array is a transposed view of component-major ``(S + 6, 2, M)`` storage: each
        Jacobian column of each pixel coordinate is one contiguous row, written without
        strides by the lens model's component kernel, and each view's rows form BLAS-ready
        blocks for its Gram matrix. With ``reuse`` the storage belongs to the problem (valid
        until the next call with ``reuse``) and nothing large is allocated.
        """
        RXt, Xct = self._camera_points_t(R, t)
        params = self.params(z)
        lens = self.lens
        dist = lens.check_dist(params[5:])
        # The lens model's component kernel (flat (M,) arrays in, component rows out), as in
        # camcal.camera: no (M, 2, k) stacking on the hot path.
        mx, my, valid, _, a, Jd = lens._project_xyz(Xct[0], Xct[1], Xct[2], dist, True)
        fx, fy, cx, cy, skew = (float(v) for v in params[:5])
        M, P, S = mx.shape[0], params.size, self.n_shared
        r = np.empty((M, 2))
        u = fx * mx
        if skew != 0.0:
            u += skew * my
        r[:, 0] = u + cx - self.uv[:, 0]
        r[:, 1] = fy * my + cy - self.uv[:, 1]
        if not np.all(valid):
            r[~valid] = np.nan
        if reuse:
            if self._buffers is None:
                self._buffers = self._new_buffers(M, P, S)
            Jpar, JT = self._buffers
        else:
            Jpar, JT = self._new_buffers(M, P, S)
        # d uv / d params: u row (mx, 0, 1, 0, my, fx Jd_x + skew Jd_y), v row
        # (0, my, 0, 1, 0, fy Jd_y); constant entries were written with the buffers.
        if self._select is not None:
            for c, k in enumerate(self._select):
                if k == 0:
                    JT[c, 0] = mx
                elif k == 1:
                    JT[c, 1] = my
                elif k == 4:
                    JT[c, 0] = my
                elif k >= 5:
                    np.multiply(Jd[0, k - 5], fx, out=JT[c, 0])
                    if skew != 0.0:
                        JT[c, 0] += skew * Jd[1, k - 5]
                    np.multiply(Jd[1, k - 5], fy, out=JT[c, 1])
        else:
            Jpar[0, 0] = mx
            Jpar[0, 4] = my
            Jpar[1, 1] = my
            if P > 5:
                np.multiply(Jd[0], fx, out=Jpar[0, 5:])
                if skew != 0.0:
                    Jpar[0, 5:] += skew * Jd[1]
                np.multiply(Jd[1], fy, out=Jpar[1, 5:])
            for c in range(2):
                np.matmul(self.basis.T, Jpar[c], out=JT[:S, c])
        # d uv / d Xc = [[fx, skew], [0, fy]] d m / d Xc, one contiguous row per entry
        a00, a01, a02, a10, a11, a12 = a
        bu = JT[S + 3:, 0]
        bv = JT[S + 3:, 1]
        for j, (au, av) in enumerate(((a00, a10), (a01, a11), (a02, a12))):
            np.multiply(au, fx, out=bu[j])
            if skew != 0.0:
                bu[j] += skew * av
            np.multiply(av, fy, out=bv[j])
        # j^T (-[w]_x) = (w x j)^T for each pixel row j of d uv / d Xc, w = R X
        w0, w1, w2 = RXt
        for c in range(2):
            b0, b1, b2 = JT[S + 3, c], JT[S + 4, c], JT[S + 5, c]
            np.subtract(w1 * b2, w2 * b1, out=JT[S, c])
            np.subtract(w2 * b0, w0 * b2, out=JT[S + 1, c])
            np.subtract(w0 * b1, w1 * b0, out=JT[S + 2, c])
        if not np.all(valid):
            JT[:, :, ~valid] = np.nan
            if reuse:
                # the NaN rows overwrote the constant entries a reused buffer keeps from its
                # creation (the 1s of cx, cy): the next call starts from fresh storage
                self._buffers = None
        return r, valid, JT.transpose(2, 1, 0)

    def _new_buffers(self, M: int, P: int, S: int):
        JT = np.empty((S + 6, 2, M))
        if self._select is None:
            Jpar = np.zeros((2, P, M))
            Jpar[0, 2] = 1.0
            Jpar[1, 3] = 1.0
            return Jpar, JT
        for c, k in enumerate(self._select):
            if k < 5:  # core columns: the entries that do not change
                JT[c] = 0.0
                if k in (2, 3):
                    JT[c, k - 2] = 1.0
        return None, JT

    def pad(self, a: np.ndarray) -> np.ndarray:
        """Per-observation array ``(M, ...)`` to the per-view layout ``(V, n_max, ...)``
        (zeros in the padding)."""
        if self.uniform:
            return a.reshape((self.n_views, self.n_max) + a.shape[1:])
        out = np.zeros((self.n_views, self.n_max) + a.shape[1:])
        out[self.view, self.slot] = a
        return out

    def unpad(self, a: np.ndarray) -> np.ndarray:
        """Inverse of :meth:`pad`: ``(V, n_max, ...)`` to ``(M, ...)``."""
        if self.uniform:
            return a.reshape((self.n_obs,) + a.shape[2:])
        return a[self.view, self.slot]


@dataclass(eq=False)  # arrays: no field-wise ==
class NormalEquations:
    """The block normal equations ``J^T W J`` and gradient ``-J^T W r`` at one point.

    Attributes
    ----------
    U : (S, S) shared block
    W : (V, S, 6) shared-pose blocks
    V : (V, 6, 6) pose blocks
    g_shared : (S,) ``-J_shared^T W r``
    g_pose : (V, 6) ``-J_pose^T W r``
    """

    U: np.ndarray
    W: np.ndarray
    V: np.ndarray
    g_shared: np.ndarray
    g_pose: np.ndarray


def normal_equations(problem: ReprojectionProblem, r, J_shared, J_pose, w) -> NormalEquations:
    """Assemble the block normal equations from per-observation Jacobians.

    Parameters
    ----------
    problem : ReprojectionProblem
    r : (M, 2) residuals (zeros where excluded)
    J_shared : (M, 2, S), J_pose : (M, 2, 6)
        Jacobians (zeros where excluded).
    w : (M,) per-observation weights, or None for unit weights.
    """
    return normal_equations_local(problem, r, np.concatenate([J_shared, J_pose], axis=2), w)


def normal_equations_local(problem: ReprojectionProblem, r, J, w) -> NormalEquations:
    """As :func:`normal_equations` from the ``(M, 2, S + 6)`` layout of
    :meth:`ReprojectionProblem.linearize_local`.

    Each view's ``(S + 6)`` Gram matrix gives its ``U_v``, ``W_v`` and ``V_v`` at once: per
    pixel coordinate one batched product over the per-view ``(V, S + 6, n_max)`` blocks of the
    component-major Jacobian; ``U`` is the sum of the ``U_v``.
    """
    own = getattr(problem, "block_normal_equations", None)
    if own is not None:
        # a problem that knows more sparsity than the per-view blocks (a rig's cameras)
        return own(r, J, w)
    K = J.shape[2]
    S = K - 6
    V = problem.n_views
    JT = np.ascontiguousarray(J.transpose(2, 1, 0))  # (K, 2, M); no copy for linearize_local
    rT = np.ascontiguousarray(r.T)  # (2, M)
    if w is not None:
        sw = np.sqrt(w)
        JT = JT * sw
        rT = rT * sw
    if not problem.uniform:
        pad = np.zeros((K, 2, V, problem.n_max))
        pad[:, :, problem.view, problem.slot] = JT
        JT = pad
        rpad = np.zeros((2, V, problem.n_max))
        rpad[:, problem.view, problem.slot] = rT
        rT = rpad
    # U and its gradient from all rows at once (one GEMM); per view only the pose rows,
    # (V, 6, K) products that give W_v^T and V_v together.
    JS = JT[:S].reshape(S, JT[0].size)  # explicit width: S may be 0 (all intrinsics fixed)
    U = JS @ JS.T
    g_shared = -(JS @ rT.reshape(-1))
    Gp = np.zeros((V, 6, K))
    g_pose = np.zeros((V, 6))
    for c in range(2):
        A = JT[:, c].reshape(K, V, -1).transpose(1, 0, 2)  # (V, K, n_max) blocks
        Gp += np.matmul(A[:, S:], A.transpose(0, 2, 1))
        g_pose -= np.matmul(A[:, S:], rT[c].reshape(V, -1, 1))[..., 0]
    return NormalEquations(U, Gp[:, :, :S].transpose(0, 2, 1), Gp[:, :, S:], g_shared, g_pose)


def schur_reduce(ne: NormalEquations, damp_shared=None, damp_pose=None):
    """Eliminate the poses: the reduced matrix, right-hand side and the pieces to back-substitute.

    Parameters
    ----------
    ne : NormalEquations
    damp_shared : (S,) array, optional
        Added to the diagonal of ``U``.
    damp_pose : (V, 6) array, optional
        Added to the diagonals of the pose blocks.

    Returns
    -------
    S : (S, S) array
        ``U - sum_v W_v V_v^-1 W_v^T``.
    rhs : (S,) array
        ``g_z - sum_v W_v V_v^-1 g_v``.
    Vinv : (V, 6, 6) array
    """
    U = ne.U.copy()
    Vb = ne.V.copy()
    S = U.shape[0]
    if damp_shared is not None:
        U.flat[::S + 1] += damp_shared  # the diagonal, in place
    if damp_pose is not None:
        Vb.reshape(-1, 36)[:, ::7] += damp_pose  # each pose block's diagonal
    Vinv = np.linalg.inv(Vb)
    Y = np.matmul(ne.W, Vinv)  # (V, S, 6)
    # sum_v Y_v W_v^T as one (S, 6V) x (6V, S) product
    n = 6 * Vb.shape[0]  # explicit widths: S may be 0 (every intrinsic fixed)
    Yf = Y.transpose(1, 0, 2).reshape(S, n)
    Sred = U - Yf @ ne.W.transpose(1, 0, 2).reshape(S, n).T
    rhs = ne.g_shared - Yf @ ne.g_pose.reshape(n)
    return 0.5 * (Sred + Sred.T), rhs, Vinv


def _solve_spd(A: np.ndarray, b: np.ndarray) -> np.ndarray:
    if A.shape[0] == 0:
        return np.zeros(0)
    # Solve in unit-diagonal scaling (the intrinsics mix pixels and distortion coefficients).
    d = np.sqrt(np.maximum(np.diag(A), 1e-300))
    try:
        y = np.linalg.solve(A / np.outer(d, d), b / d)
    except np.linalg.LinAlgError:
        y = np.linalg.lstsq(A / np.outer(d, d), b / d, rcond=None)[0]
    return y / d


def retract_poses(R: np.ndarray, t: np.ndarray, d: np.ndarray):
    """Apply pose steps ``d`` ``(V, 6)``: ``R <- exp(dw) R``, ``t <- t + dt``."""
    return so3.exp(d[:, :3]) @ R, t + d[:, 3:]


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
        Where ``normal_equations`` are (zeros for unused rows); it may be the problem's
        reusable buffer, valid until the problem is linearised again.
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


_MESSAGES = {
    "gradient": "converged: the gradient is orthogonal to the residuals (gtol)",
    "cost": "converged: the relative cost reduction fell below ftol",
    "step": "converged: the relative parameter step fell below xtol",
    "max_iterations": "stopped: max_iterations reached before convergence",
    "stalled": "stopped: the damping grew without finding a step that reduces the cost",
    "invalid_start": "stopped: no observation is valid at the initial parameters",
}


def _step_rel(problem, z, t, dz, dv) -> float:
    """Largest relative step: intrinsics and translations relative to their size, rotations
    in radians (a problem may define its own ``relative_step``)."""
    own = getattr(problem, "relative_step", None)
    if own is not None:
        return own(z, t, dz, dv)
    p_full = problem.params(z)
    return max(
        np.max(np.abs(problem.basis @ dz) / (np.abs(p_full) + 1e-6), initial=0.0),
        np.max(np.abs(dv[:, :3]), initial=0.0),
        np.max(norms(dv[:, 3:]) / (norms(t) + 1e-12)),
    )


# Relative cost reduction of an accepted step below which the solve counts as settled: the next
# step may then be judged by its predicted reduction alone (see solve).
_SETTLED = 1e-4


def _trial_cost(r, valid, used, all_used: bool, loss: Loss) -> float:
    """Cost of a trial point's residuals; inf when a used observation became invalid or the
    cost is not finite (the step is then rejected)."""
    if not (valid.all() if all_used else np.all(valid[used])):
        return np.inf
    cost = _robust_cost(r, used, loss, all_used)
    return cost if np.isfinite(cost) else np.inf


def _final_step(problem, z, R, t, used, all_used, loss, cost, ftol):
    """``(cost, residuals)`` at ``(z, R, t)`` when the step there ends the solve by the cost
    rule (it reduces the cost, by at most ``ftol`` relative), decided from its residuals alone
    (no Jacobian); else None."""
    r, valid = problem.residuals(z, R, t)
    new_cost = _trial_cost(r, valid, used, all_used, loss)
    return (new_cost, r) if 0.0 < cost - new_cost <= ftol * new_cost else None


def _robust_cost(r, used, loss: Loss, all_used: bool = False) -> float:
    if type(loss) is Loss:
        return 0.5 * float(np.sum(r * r) if all_used else np.sum(r[used] ** 2))
    s = sq_norms(r)
    return 0.5 * float(np.sum(loss.rho(s if all_used else s[used])))



def _weighted_system(problem, r, J, used, all_used: bool, plain: bool, loss):
    """Zero the unused residuals, weight the rest by the IRLS weights of ``loss`` and form the
    block normal equations; returns ``(r, J, w, ne)``."""
    if not all_used:
        r = np.where(used[:, None], r, 0.0)
        J = np.where(used[:, None, None], J, 0.0)
    if plain:
        # least squares: unit weights, no reweighting pass over the Jacobian
        return r, J, used.astype(np.float64), normal_equations_local(problem, r, J, None)
    w = np.where(used, loss.weight(sq_norms(r)), 0.0)
    return r, J, w, normal_equations_local(problem, r, J, w)

def solve(
    problem: ReprojectionProblem,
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
    problem : ReprojectionProblem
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
    # Every trial point is evaluated with its Jacobian: an accepted step (the usual case with
    # Marquardt damping) then needs no second pass over the data at the next iteration.
    r, valid, J = problem.linearize_local(z, R, t, reuse=True)
    used = valid & finite_rows(r)
    n_eval = 1
    if not np.any(used):
        return LMResult(z, R, t, np.inf, np.inf, 0, n_eval, "invalid_start",
                        _MESSAGES["invalid_start"], False, used, np.zeros(used.size))
    all_used = bool(np.all(used))
    plain = type(loss) is Loss
    feasible = getattr(problem, "feasible", None)
    cost = _robust_cost(r, used, loss, all_used)
    initial_cost = cost
    mu, nu = mu0, 2.0
    stale = False  # J's storage was overwritten by a rejected trial's Jacobian
    settled = False  # the last accepted step changed the cost by little, as its model said
    status = "max_iterations"
    it = 0
    ne = None
    while it < max_iterations:
        it += 1
        r, J, w, ne = _weighted_system(problem, r, J, used, all_used, plain, loss)
        d_shared = np.diag(ne.U).copy()
        d_pose = np.diagonal(ne.V, axis1=1, axis2=2).copy()
        # MINPACK's gtol: the cosine between the residual and each Jacobian column
        rnorm = np.sqrt(np.sum(r * r) if plain else np.sum(w[:, None] * r * r))
        cos_s = np.abs(ne.g_shared) / np.maximum(np.sqrt(d_shared) * rnorm, 1e-300)
        cos_p = np.abs(ne.g_pose) / np.maximum(np.sqrt(d_pose) * rnorm, 1e-300)
        if max(cos_s.max(initial=0.0), cos_p.max(initial=0.0)) <= gtol:
            status = "gradient"
            break
        # Marquardt's scaling by the diagonal, floored so a weakly observed direction still
        # gets damped.
        floor = 1e-9 * max(d_shared.max(initial=0.0), d_pose.max(initial=0.0))
        d_shared = np.maximum(d_shared, floor)
        d_pose = np.maximum(d_pose, floor)
        accepted = False
        first_trial = True
        while not accepted:
            Sred, rhs, Vinv = schur_reduce(ne, mu * d_shared, mu * d_pose)
            dz = _solve_spd(Sred, rhs)
            dv = np.einsum("vij,vj->vi", Vinv, ne.g_pose - np.einsum("vsj,s->vj", ne.W, dz))
            pred = 0.5 * (dz @ (ne.g_shared + mu * d_shared * dz)
                          + np.sum(dv * (ne.g_pose + mu * d_pose * dv)))
            z_new = z + dz
            R_new, t_new = retract_poses(R, t, dv)
            admissible = bool(np.all(np.isfinite(z_new)) and np.all(np.isfinite(dv))) and (
                feasible is None or feasible(z_new))
            last = (admissible and first_trial and settled and 0.0 < pred <= ftol * cost
                    and _final_step(problem, z_new, R_new, t_new, used, all_used, loss, cost,
                                    ftol))
            if last:
                # The last step of a converged solve: the step taken as always, but only its
                # residuals computed. The solve ends where it always did; the Jacobian and the
                # normal equations (for the covariance) are those of the point one step
                # before, which this step moves by a relative ftol in cost.
                z, R, t = z_new, R_new, t_new
                cost, r = last
                n_eval += 1
                status = "cost"
                break
            first_trial = False
            if not admissible:
                # a non-finite step, or outside a parameter's bounds: rejected like a step that
                # raises the cost, so the damping grows and the step shrinks back inside
                new_cost = np.inf
                r_new = J_new = None
            else:
                # (the previous Jacobian buffer is free: everything needed is in ne)
                r_new, valid_new, J_new = problem.linearize_local(z_new, R_new, t_new,
                                                                  reuse=True)
                stale = stale or np.may_share_memory(J_new, J)
                n_eval += 1
                # NaN anywhere in the used residuals makes the cost NaN: rejected below
                new_cost = _trial_cost(r_new, valid_new, used, all_used, loss)
            rho = (cost - new_cost) / pred if pred > 0 else -1.0
            if rho > 0:
                accepted = True
                reduction = cost - new_cost
                small_step = _step_rel(problem, z, t, dz, dv) <= xtol
                z, R, t, cost = z_new, R_new, t_new, new_cost
                r, J = r_new, J_new
                stale = False
                ne = None  # the next normal equations are at the new point
                mu *= max(1.0 / 3.0, 1.0 - (2.0 * rho - 1.0) ** 3)
                nu = 2.0
                settled = reduction <= _SETTLED * cost and rho > 0.5
                if reduction <= ftol * cost and pred <= ftol * cost:
                    status = "cost"
                elif small_step:
                    status = "step"
            else:
                if pred <= 1e-3 * ftol * cost or _step_rel(problem, z, t, dz, dv) <= xtol:
                    # The model predicts essentially nothing: at the optimum to machine precision.
                    status = "step"
                    break
                mu *= nu
                nu *= 2.0
                if mu > 1e16:
                    status = "stalled"
                    break
        if status != "max_iterations":
            break
    if ne is None:
        # stopped right after an accepted step: the normal equations at the final point, for
        # the covariance, from the Jacobian already computed there
        r, J, w, ne = _weighted_system(problem, r, J, used, all_used, plain, loss)
    # otherwise ne is already at the final point (a gradient stop, or a rejected last trial)
    success = status in ("gradient", "cost", "step")
    r = np.where(used[:, None], r, 0.0) if not all_used else r
    return LMResult(z, R, t, cost, initial_cost, it, n_eval, status, _MESSAGES[status], success,
                    used, w, ne, r, None if stale else J)
