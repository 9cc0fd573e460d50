"""The reprojection error of one camera observing a target in several views: the problem
:func:`camcal.optimize.solve` was first written for, and each camera's block of a rig's problem
(:mod:`camcal.calibration.problem`).
"""

from __future__ import annotations

import numpy as np

from camcal._rows import norms
from camcal.camera import project_camera_frame
from camcal.errors import InputError
from camcal.models.base import Model

__all__ = ["ReprojectionProblem"]

# Rows above which a problem is linearised in parts (ReprojectionProblem.view_parts): the
# solver then holds one part's Jacobian at a time, not the whole (S + 6) x 2 x M array (54 MB
# at 3,200 views of 70 corners).
_PART_ROWS = 8192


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
        Rows already in view order are kept as they are, not copied (``object_points``,
        ``pixels`` and ``view`` must then not change while the problem is in use).
    n_views : int
    warp : ((M, 2) array, (2,) array), optional
        A free board warp (:mod:`camcal.calibration.warp`): each point's two shape values and
        the warp at ``z = 0``. Its two coordinates follow the intrinsics' in ``z``; a point
        moves along the board's normal (its Z) by ``shape @ (w0 + z_w)``.

    Raises
    ------
    InputError
        Inconsistent shapes or a view without observations.
    """

    def __init__(self, lens: Model, p0, basis, object_points, pixels, view, n_views: int,
                 warp=None):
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
        # (V, n_max) lets every per-view reduction be one batched matrix product. Rows already
        # in that order (a rig's frames, a part of a problem) are used as they are, not copied.
        if view.size < 2 or bool(np.all(view[1:] >= view[:-1])):
            order = None
            self.order = np.arange(view.size)
            self.X, self.uv, self.view = X, uv, view
        else:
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
        self.n_intr = int(self.basis.shape[1])
        self.warp = None
        if warp is not None:
            shape, w0 = warp
            shape = np.asarray(shape, dtype=np.float64)
            self.warp_shape_pad = self.pad(shape if order is None else shape[order])
            self.warp = np.asarray(w0, dtype=np.float64)
        self._buffers = None
        # When every basis column picks one parameter (the usual case: fixed parameters simply
        # removed), the shared Jacobian columns are written directly, without the basis product.
        B = self.basis
        unit = (np.count_nonzero(B, axis=0) == 1) & np.all((B == 0) | (B == 1), axis=0)
        self._select = [int(np.argmax(B[:, c])) for c in range(B.shape[1])] if unit.all() else None
        self._core_columns, self._coefficient_runs = _column_runs(self._select)
        self._knots = None
        if lens.knot_sparse and self._select is not None:
            self._knots = self._knot_layout()
        self._parts = None  # built on first use (view_parts)
        # a part's Jacobian storage, shared with the other parts of its problem (see _split)
        self._storage = None

    #: The generic per-view assembly of the normal equations is the whole sparsity here (a
    #: knot-sparse lens sets its own, :func:`camcal.optimize.sparse.knot_normal_equations`).
    block_normal_equations = None

    def _knot_layout(self):
        """``(dense z columns, z column of each knot's x and y value (-1: fixed))`` for a
        knot-sparse lens: the core (and the warp) stay dense."""
        P = self.p0.size
        full_to_z = np.full(P, -1, dtype=np.intp)
        full_to_z[self._select] = np.arange(len(self._select))
        dense = [c for c, k in enumerate(self._select) if k < 5]
        if self.warp is not None:
            dense += [self.n_intr, self.n_intr + 1]
        self.block_normal_equations = self._knot_normal_equations
        nk = (P - 5) // 2
        return (np.array(dense, dtype=np.intp), full_to_z[5 + 2 * np.arange(nk)],
                full_to_z[6 + 2 * np.arange(nk)])

    def _knot_normal_equations(self, r, J, w):
        from camcal.optimize.sparse import knot_normal_equations

        return knot_normal_equations(self, r, J, w)

    def view_parts(self):
        """The problem in parts, for a solver that never holds its whole Jacobian: ``[(views,
        rows, part)]`` with ``views`` and ``rows`` slices of the problem's views and (sorted)
        rows and ``part`` the problem of those views alone (the same ``z``); None when the
        problem is small enough to be linearised whole (at most ``_PART_ROWS`` rows) or its
        Jacobian is knot-sparse.

        Parts hold whole views, at most ``_PART_ROWS`` rows each (a larger view is a part of
        its own). Every row's residual and Jacobian are the same in a part as in the whole,
        bit for bit; the sums over views (``U``, the shared gradient) are added part by part,
        and sums within views run over a part's own padding: the same to rounding.
        """
        if self._knots is not None or self.n_obs <= _PART_ROWS:
            return None
        if self._parts is None:
            self._parts = self._split(_PART_ROWS)
        return self._parts

    def _split(self, max_rows: int) -> list:
        ends = np.cumsum(self.counts)
        shape = None if self.warp is None else self.unpad(self.warp_shape_pad)
        # one Jacobian storage for every part (a solver uses one part's at a time), allocated
        # once: fresh megabyte arrays per part and call cost a page fault per 4 kB
        rows_max = max(int(self.counts.max()), max_rows)
        storage = (np.empty((self.n_shared + 6) * 2 * rows_max),
                   np.empty(2 * self.p0.size * rows_max) if self._select is None else None)
        parts, v0, row0 = [], 0, 0
        while v0 < self.n_views:
            # as many whole views from v0 as fit in max_rows rows (at least one)
            v1 = max(v0 + 1, int(np.searchsorted(ends, row0 + max_rows, side="right")))
            row1 = int(ends[v1 - 1])
            rows = slice(row0, row1)
            warp = None if shape is None else (shape[rows], self.warp)
            part = ReprojectionProblem(self.lens, self.p0, self.basis, self.X[rows],
                                       self.uv[rows], self.view[rows] - v0, v1 - v0, warp)
            part._storage = storage
            parts.append((slice(v0, v1), rows, part))
            v0, row0 = v1, row1
        return parts

    def use_dense(self) -> None:
        """Give the Jacobian dense, whatever the lens (a rig's camera: the rig assembles its
        cameras' dense blocks)."""
        self._knots = None
        self.block_normal_equations = None

    def feasible(self, z: np.ndarray) -> bool:
        """Whether the parameters lie inside the model's ``bounds``."""
        return self.lens.in_bounds(self.params(z)) if self.lens.bounds else True

    def relative_step(self, z, t, dz, dv) -> float:
        """Largest relative step: intrinsics and translations relative to their size,
        rotations in radians."""
        p_full = self.params(z)
        k = self.n_intr
        steps = [
            np.max(np.abs(self.basis @ dz[:k]) / (np.abs(p_full) + 1e-6), initial=0.0),
            np.max(np.abs(dv[:, :3]), initial=0.0),
            np.max(norms(dv[:, 3:]) / (norms(t) + 1e-12)),
        ]
        if self.warp is not None:
            w = self.warp_values(z)
            steps.append(np.max(np.abs(dz[k:k + 2]) / (np.abs(w) + 1e-6)))
        return max(steps)

    def prior(self, z) -> None:
        """No prior terms: a problem of one camera's views holds only its reprojections (the
        regularisation of a rich model is its rig problem's, which knows every camera)."""
        return None

    def release(self, J: np.ndarray) -> np.ndarray:
        """``J``, with the problem's reusable storage given up if ``J`` lives in it."""
        if self._knots is not None:
            return J  # the knot path allocates afresh at every call
        if self._buffers is not None and np.may_share_memory(J, self._buffers[1]):
            self._buffers = None
        return J

    @property
    def n_obs(self) -> int:
        return int(self.view.size)

    @property
    def n_shared(self) -> int:
        return self.n_intr + (0 if self.warp is None else 2)

    def params(self, z: np.ndarray) -> np.ndarray:
        """Full parameter vector ``(P,)`` of the free-parameter vector ``z`` ``(S,)``."""
        return self.p0 + self.basis @ (z if self.warp is None else z[:self.n_intr])

    def warp_values(self, z: np.ndarray) -> np.ndarray | None:
        """The board warp ``(2,)`` at ``z`` (None: no free warp)."""
        return None if self.warp is None else self.warp + z[self.n_intr:self.n_intr + 2]

    def _points(self, z) -> np.ndarray:
        """The padded board points ``(V, n_max, 3)`` at ``z`` (warped when the warp is free)."""
        if self.warp is None:
            return self.X_pad
        X = self.X_pad.copy()
        X[..., 2] += self.warp_shape_pad @ self.warp_values(z)
        return X

    def _camera_points(self, R, t, X_pad):
        # One batched (n_max, 3) @ (3, 3) product per view instead of a gather of M rotations.
        RX = np.matmul(X_pad, R.transpose(0, 2, 1))
        return self.unpad(RX), self.unpad(RX + t[:, None, :])

    def residuals(self, z, R, t):
        """Residuals ``(M, 2)`` (pixels, NaN where invalid) and the valid flags ``(M,)``
        (part by part for a large problem: the same rows, fewer temporaries)."""
        parts = self.view_parts()
        if parts is not None:
            r = np.empty((self.n_obs, 2))
            valid = np.empty(self.n_obs, bool)
            for views, rows, part in parts:
                r[rows], valid[rows] = part.residuals(z, R[views], t[views])
            return r, valid
        _, Xc = self._camera_points(R, t, self._points(z))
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

    def _camera_points_t(self, R, t, X_pad):
        """``R X`` and ``R X + t`` as component rows ``(3, M)`` (each row contiguous)."""
        RX = np.matmul(R, X_pad.transpose(0, 2, 1))  # (V, 3, n_max)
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
        if self._knots is not None:
            return self._linearize_knots(z, R, t)
        RXt, Xct = self._camera_points_t(R, t, self._points(z))
        params = self.params(z)
        lens = self.lens
        dist = lens.check_dist(params[5:])
        # The lens model's component kernel (flat (M,) arrays in, component rows out), as in
        # camcal.camera: no (M, 2, k) stacking on the hot path.
        mx, my, valid, all_valid, a, Jd = lens._project_xyz(Xct[0], Xct[1], Xct[2], dist, True)
        fx, fy, cx, cy, skew = params[:5].tolist()
        M, P, S = mx.shape[0], params.size, self.n_shared
        r = np.empty((M, 2))
        u = fx * mx
        if skew != 0.0:
            u += skew * my
        r[:, 0] = u + cx - self.uv[:, 0]
        r[:, 1] = fy * my + cy - self.uv[:, 1]
        if not all_valid:
            r[~valid] = np.nan
        if self._storage is not None:
            # a part: the storage all parts share, its constant entries written anew (the
            # previous part wrote its own rows over them)
            Jpar, JT = self._new_buffers(M, P, S, self._storage)
        elif reuse:
            if self._buffers is None:
                self._buffers = self._new_buffers(M, P, S)
            Jpar, JT = self._buffers
        else:
            Jpar, JT = self._new_buffers(M, P, S)
        self._intrinsic_columns(JT, Jpar, mx, my, Jd, params)
        _pose_rows(JT, S, a, params, RXt)
        if self.warp is not None:
            self._warp_columns(JT, R, S, self.n_intr)
        if not all_valid:
            JT[:, :, ~valid] = np.nan
            if reuse:
                # the NaN rows overwrote the constant entries a reused buffer keeps from its
                # creation (the 1s of cx, cy): the next call starts from fresh storage
                self._buffers = None
        return r, valid, JT.transpose(2, 1, 0)

    def _linearize_knots(self, z, R, t):
        """:meth:`linearize_local` for a knot-sparse lens: the Jacobian as a
        :class:`~camcal.optimize.sparse.KnotJacobian` (fresh arrays each call)."""
        from camcal.optimize.sparse import KnotJacobian

        RXt, Xct = self._camera_points_t(R, t, self._points(z))
        params = self.params(z)
        dist = self.lens.check_dist(params[5:])
        mx, my, valid, _, a, knots, weights = self.lens._project_sparse_xyz(
            Xct[0], Xct[1], Xct[2], dist)
        fx, fy, cx, cy, skew = (float(v) for v in params[:5])
        M = mx.shape[0]
        r = np.empty((M, 2))
        r[:, 0] = fx * mx + skew * my + cx - self.uv[:, 0]
        r[:, 1] = fy * my + cy - self.uv[:, 1]
        dense_cols, zx, zy = self._knots
        D = dense_cols.size
        JT = np.zeros((D + 6, 2, M))
        for i, c in enumerate(dense_cols):
            k = self._select[c] if c < self.n_intr else -1
            if k == 0:
                JT[i, 0] = mx
            elif k == 1:
                JT[i, 1] = my
            elif k in (2, 3):
                JT[i, k - 2] = 1.0
            elif k == 4:
                JT[i, 0] = my
        _pose_rows(JT, D, a, params, RXt)
        if self.warp is not None:
            self._warp_columns(JT, R, D, D - 2)
        kn = np.ascontiguousarray(knots.T)  # (M, K)
        wt = np.ascontiguousarray(weights.T)
        if not np.all(valid):
            bad = ~valid
            r[bad] = np.nan
            JT[:, :, bad] = np.nan
            wt[bad] = np.nan
            kn[bad] = 0
        C = np.array([[fx, skew], [0.0, fy]])
        return r, valid, KnotJacobian(JT.transpose(2, 1, 0), dense_cols, kn, wt, C, zx, zy,
                                      self.n_shared)

    def _intrinsic_columns(self, JT, Jpar, mx, my, Jd, params) -> None:
        """Write the intrinsics' Jacobian rows ``JT[:n_intr]`` from the lens kernel's output.

        d uv / d params: u row (mx, 0, 1, 0, my, fx Jd_x + skew Jd_y), v row (0, my, 0, 1, 0,
        fy Jd_y); constant entries were written with the buffers."""
        fx, fy, skew = float(params[0]), float(params[1]), float(params[4])
        P = params.size
        if self._select is not None:
            for c, k in self._core_columns:
                if k == 0:
                    JT[c, 0] = mx
                elif k == 1:
                    JT[c, 1] = my
                elif k == 4:
                    JT[c, 0] = my
            # each run of consecutive coefficients in consecutive columns, in one product
            for c0, c1, k0 in self._coefficient_runs:
                cols, rows = JT[c0:c1], Jd[:, k0 - 5:k0 - 5 + c1 - c0]
                np.multiply(rows[0], fx, out=cols[:, 0])
                if skew != 0.0:
                    cols[:, 0] += skew * rows[1]
                np.multiply(rows[1], fy, out=cols[:, 1])
            return
        Jpar[0, 0] = mx
        Jpar[0, 4] = my
        Jpar[1, 1] = my
        if P > 5:
            np.multiply(Jd[0], fx, out=Jpar[0, 5:])
            if skew != 0.0:
                Jpar[0, 5:] += skew * Jd[1]
            np.multiply(Jd[1], fy, out=Jpar[1, 5:])
        for c in range(2):
            np.matmul(self.basis.T, Jpar[c], out=JT[:self.n_intr, c])

    def _warp_columns(self, JT, R, S: int, k0: int) -> None:
        """The warp's two Jacobian rows ``JT[k0:k0 + 2]`` (the pose's at ``JT[S:]``): a point
        moves along its board's normal, ``d Xc / d w_k = R[:, 2] shape_k``, so each row is
        ``(d uv / d Xc) R[:, 2]`` times the shape value."""
        normal = self.unpad(np.broadcast_to(R[:, None, :, 2], (self.n_views, self.n_max, 3)))
        shape = self.unpad(self.warp_shape_pad)  # (M, 2)
        for c in range(2):
            g = (JT[S + 3, c] * normal[:, 0] + JT[S + 4, c] * normal[:, 1]
                 + JT[S + 5, c] * normal[:, 2])
            np.multiply(g, shape[:, 0], out=JT[k0, c])
            np.multiply(g, shape[:, 1], out=JT[k0 + 1, c])

    def _new_buffers(self, M: int, P: int, S: int, storage=None):
        """``(Jpar, JT)`` with their constant entries; in the flat arrays ``storage`` (a part's
        shared storage) or new."""
        if storage is None:
            JT = np.empty((S + 6, 2, M))
        else:
            JT = storage[0][:(S + 6) * 2 * M].reshape(S + 6, 2, M)
        if self._select is None:
            if storage is None:
                Jpar = np.zeros((2, P, M))
            else:
                Jpar = storage[1][:2 * P * M].reshape(2, P, M)
                Jpar[:] = 0.0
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


def _column_runs(select) -> tuple[list, list]:
    """``(core, runs)`` of the parameter each ``z`` column picks (``select``, None: a general
    basis): the ``(column, parameter)`` pairs of the intrinsic core, and the runs ``(c0, c1,
    k0)`` of columns ``c0 .. c1 - 1`` that pick the consecutive coefficients ``k0 ..``."""
    if select is None:
        return [], []
    core = [(c, k) for c, k in enumerate(select) if k < 5]
    runs: list = []
    for c, k in enumerate(select):
        if k < 5:
            continue
        if runs and runs[-1][1] == c and runs[-1][2] + (c - runs[-1][0]) == k:
            runs[-1] = (runs[-1][0], c + 1, runs[-1][2])
        else:
            runs.append((c, c + 1, k))
    return core, runs


def _pose_rows(JT: np.ndarray, S: int, a, params: np.ndarray, RXt) -> None:
    """Write the pose's six Jacobian rows ``JT[S:S + 6]`` from ``a = d m / d Xc`` (six rows):
    ``d uv / d Xc = [[fx, skew], [0, fy]] d m / d Xc``, one contiguous row per entry, and the
    rotation's ``j^T (-[w]_x) = (w x j)^T`` for each pixel row ``j``, ``w = R X``."""
    fx, fy, skew = float(params[0]), float(params[1]), float(params[4])
    a00, a01, a02, a10, a11, a12 = a
    bu = JT[S + 3:, 0]
    bv = JT[S + 3:, 1]
    for j, (au, av) in enumerate(((a00, a10), (a01, a11), (a02, a12))):
        np.multiply(au, fx, out=bu[j])
        if skew != 0.0:
            bu[j] += skew * av
        np.multiply(av, fy, out=bv[j])
    # both pixel rows at once: each b (2, M), each w (M,) broadcast over them
    w0, w1, w2 = RXt
    b0, b1, b2 = JT[S + 3], JT[S + 4], JT[S + 5]
    np.subtract(w1 * b2, w2 * b1, out=JT[S])
    np.subtract(w2 * b0, w0 * b2, out=JT[S + 1])
    np.subtract(w0 * b1, w1 * b0, out=JT[S + 2])
