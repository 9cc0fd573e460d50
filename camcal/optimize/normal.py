"""The block normal equations of a problem with per-view poses, and their Schur complement.

The unknowns of a calibration split into a small *shared* block (the free intrinsics, tens of
numbers) and one 6-DoF pose per view. A view's residuals depend on the shared block and on that
view's pose only, so the normal matrix is

    [ U    W ]        U  (S, S)       shared-shared
    [ W^T  V ]        W  (S, 6V)      shared-pose, one (S, 6) block per view
                      V  (6V, 6V)     block diagonal, one (6, 6) block per view

Eliminating the poses (Schur complement, Triggs et al., "Bundle adjustment - a modern synthesis",
2000, section 6.1; Hartley & Zisserman, 2nd ed., appendix A6.3) gives the reduced system
``(U - W V^-1 W^T) dz = g_z - W V^-1 g_v`` of size S, after which each pose step follows from its
own 6x6 block, so an iteration costs O(views): batched ``(V, 6, 6)`` inverses and matrix products.
"""

from __future__ import annotations

import numpy as np

from camcal._dataclass import dataclass

__all__ = ["NormalEquations", "normal_equations", "normal_equations_local",
           "per_view_normal_equations", "schur_reduce"]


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


def normal_equations(problem, r, J_shared, J_pose, w) -> NormalEquations:
    """Assemble the block normal equations from per-observation Jacobians.

    Parameters
    ----------
    problem : LeastSquaresProblem
    r : (M, 2) residuals (zeros where excluded)
    J_shared : (M, 2, S), J_pose : (M, 2, 6)
        Jacobians (zeros where excluded).
    w : (M,) per-observation weights, or None for unit weights.
    """
    return normal_equations_local(problem, r, np.concatenate([J_shared, J_pose], axis=2), w)


def normal_equations_local(problem, r, J, w) -> NormalEquations:
    """As :func:`normal_equations` from the ``(M, 2, S + 6)`` layout of
    :meth:`LeastSquaresProblem.linearize_local`.

    Each view's ``(S + 6)`` Gram matrix gives its ``U_v``, ``W_v`` and ``V_v`` at once: per
    pixel coordinate one batched product over the per-view ``(V, S + 6, n_max)`` blocks of the
    component-major Jacobian; ``U`` is the sum of the ``U_v``.
    """
    own = problem.block_normal_equations
    if own is not None:
        # a problem that knows more sparsity than the per-view blocks (a rig's cameras, a
        # splined model's knots)
        return own(r, J, w)
    return per_view_normal_equations(problem, r, J, w)


def per_view_normal_equations(problem, r, J, w) -> NormalEquations:
    """:func:`normal_equations_local`'s per-view assembly for a dense ``(M, 2, S + 6)``
    Jacobian, whatever sparsity the problem declares (``problem`` gives the layout)."""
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
