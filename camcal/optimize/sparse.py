"""A Jacobian sparse in a lens model's knots, and its block normal equations.

A splined lens model has hundreds of parameters (two per knot of its B-spline grid), but each
observation depends on the ``K = (order + 1)^2`` knots of its own patch only: 32 of ~400 columns
for a cubic spline. Storing the Jacobian dense wastes memory on zeros, and its Gram matrix costs
``(2 M) S^2`` operations; mrcal uses a sparse Cholesky for the same reason. Here the Jacobian is
kept in two parts (:class:`KnotJacobian`): the dense columns (the intrinsic core, the board's
flex) with the pose, as every problem has them, and per observation its knots and their B-spline
weights ``w``. A knot's two values move the distorted point ``m`` by ``w`` along x and y, so in
pixels its block is ``w C`` with the camera matrix's ``C = [[fx, skew], [0, fy]]``: the Gram
matrix of the knots is ``A (x) C^T C`` with ``A = sum_m w_m w_m^T`` accumulated on the knot grid
(``M K^2`` products), and every other block is as cheap. The Schur complement over the poses
then proceeds as for any problem, on the dense ``(S, S)`` reduced matrix.
"""

from __future__ import annotations

import numpy as np

from camcal._dataclass import dataclass
from camcal.optimize.normal import NormalEquations, per_view_normal_equations

__all__ = ["KnotJacobian", "knot_normal_equations"]


@dataclass(eq=False)  # arrays: no field-wise ==
class KnotJacobian:
    """The Jacobian of ``M`` observations in two parts.

    Attributes
    ----------
    dense : (M, 2, D + 6) array
        The dense shared columns (``z`` indices ``dense_cols``) then the view's pose.
    dense_cols : (D,) int array
    knots : (M, K) int array
        Each observation's knots (flat numbers on the grid).
    weights : (M, K) array
        Their weights (zero for a row that is not used).
    C : (2, 2) array
        ``d pixel / d m``: ``[[fx, skew], [0, fy]]``.
    zx, zy : (n_knots,) int arrays
        The ``z`` column of each knot's x and y value (-1: held fixed).
    n_shared : int
        ``S``, the length of ``z``.
    """

    dense: np.ndarray
    dense_cols: np.ndarray
    knots: np.ndarray
    weights: np.ndarray
    C: np.ndarray
    zx: np.ndarray
    zy: np.ndarray
    n_shared: int

    def _with(self, dense, weights) -> KnotJacobian:
        return KnotJacobian(dense, self.dense_cols, self.knots, weights, self.C, self.zx, self.zy,
                            self.n_shared)

    def masked(self, used: np.ndarray) -> KnotJacobian:
        """The Jacobian with the rows of unused observations zeroed."""
        return self._with(np.where(used[:, None, None], self.dense, 0.0),
                          np.where(used[:, None], self.weights, 0.0))

    def weighted(self, sw: np.ndarray) -> KnotJacobian:
        """Rows scaled by ``sw`` ``(M,)``."""
        return self._with(sw[:, None, None] * self.dense, sw[:, None] * self.weights)

    def to_dense(self) -> np.ndarray:
        """``(M, 2, S + 6)``: the same Jacobian, dense (for the one-off statistics)."""
        M, S = self.dense.shape[0], self.n_shared
        D = self.dense_cols.size
        J = np.zeros((M, 2, S + 6))
        J[:, :, self.dense_cols] = np.nan_to_num(self.dense[:, :, :D])
        J[:, :, S:] = np.nan_to_num(self.dense[:, :, D:])
        rows = np.broadcast_to(np.arange(M)[:, None], self.knots.shape)
        w = np.nan_to_num(self.weights)
        for q, zq in enumerate((self.zx, self.zy)):
            z = zq[self.knots]
            ok = z >= 0
            for c in range(2):
                if self.C[c, q] != 0.0:
                    np.add.at(J[:, c], (rows[ok], z[ok]), self.C[c, q] * w[ok])
        return J


def _scatter(U: np.ndarray, rows: np.ndarray, cols: np.ndarray, block: np.ndarray) -> None:
    """``U[rows[i], cols[j]] += block[i, j]`` for the rows and columns that exist (>= 0)."""
    a, b = rows >= 0, cols >= 0
    U[np.ix_(rows[a], cols[b])] += block[np.ix_(a, b)]


def knot_normal_equations(problem, r: np.ndarray, J: KnotJacobian, w) -> NormalEquations:
    """The block normal equations of a :class:`KnotJacobian` (``problem`` gives the per-view
    layout ``view``, ``n_views``): the dense part's per-view products where its columns belong,
    and the knots' blocks accumulated on the knot grid (see the module docstring)."""
    S, V = J.n_shared, problem.n_views
    if w is not None:
        sw = np.sqrt(w)
        J = J.weighted(sw)
        r = r * sw[:, None]
    D, dc = J.dense_cols.size, J.dense_cols
    dn = per_view_normal_equations(problem, r, J.dense, None)
    U = np.zeros((S, S))
    W = np.zeros((V, S, 6))
    g = np.zeros(S)
    U[np.ix_(dc, dc)] = dn.U
    W[:, dc, :] = dn.W
    g[dc] = dn.g_shared
    kn, wt, C = J.knots, J.weights, J.C
    nk = J.zx.size
    zq = (J.zx, J.zy)
    P = np.einsum("cq,mcj->mqj", C, J.dense[:, :, D:])  # (M, 2, 6): C^T d pixel / d pose
    G = r @ C  # (M, 2): C^T r per observation
    coef = np.einsum("mcd,cq->mdq", J.dense[:, :, :D], C) if D else None  # (M, D, 2)
    sums = _knot_sums(kn, wt, P, G, coef, problem.view, (nk, V))
    A, Wk, gk, dk = sums
    CtC = C.T @ C
    for a in range(2):
        for b in range(2):
            if CtC[a, b] != 0.0:
                _scatter(U, zq[a], zq[b], CtC[a, b] * A)
    for q in range(2):
        ok = zq[q] >= 0
        W[:, zq[q][ok], :] += Wk[:, q][:, ok, :]
        g[zq[q][ok]] -= gk[q][ok]
        if D:
            _scatter(U, dc, zq[q], dk[q])
            _scatter(U, zq[q], dc, dk[q].T)
    return NormalEquations(U, W, dn.V, g, dn.g_pose)


def _knot_sums(kn, wt, P, G, coef, view, sizes: tuple[int, int]):
    """On the knot grid: ``A = sum_m w_m w_m^T`` ``(nk, nk)``, the knot-pose blocks
    ``(V, 2, nk, 6)`` (``sum_m w_mk (C^T J_pose)_m`` per view), the gradients ``(2, nk)`` and the
    dense-knot blocks ``(2, D, nk)`` (``sizes``: the number of knots and of views).

    The weights are a sparse ``(M, nk)`` matrix ``B`` (16 entries a row), so every sum is a
    sparse product: ``A = B^T B``, the gradients ``B^T G``, the dense-knot blocks ``B^T coef``;
    and for the poses the same weights placed at ``view * nk + knot``."""
    from scipy import sparse

    nk, V = sizes
    M, K = kn.shape
    rows = np.repeat(np.arange(M), K)
    B = sparse.csr_matrix((wt.reshape(-1), (rows, kn.reshape(-1))), shape=(M, nk))
    Bt = B.T.tocsr()
    A = (Bt @ B).toarray()
    gk = np.asarray(Bt @ G).T  # (2, nk)
    dk = None
    if coef is not None:
        dk = np.stack([np.asarray(Bt @ coef[:, :, q]).T for q in range(2)])  # (2, D, nk)
    Bv = sparse.csr_matrix((wt.reshape(-1), (rows, (view[:, None] * nk + kn).reshape(-1))),
                           shape=(M, V * nk))
    Wk = np.asarray(Bv.T @ P.reshape(M, 12)).reshape(V, nk, 2, 6)
    return A, Wk.transpose(0, 2, 1, 3), gk, dk
