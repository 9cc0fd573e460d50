"""The reprojection problem of a camera rig, stated once; a single camera is the case C = 1.

Cameras ``c`` (each with its own lens model and intrinsics, any mix of models) observe a target
in frames ``f``. Each frame has one pose ``rig_from_board[f]``; each camera one pose
``cam_from_rig[c]`` (camera 0 defines the rig frame and has no parameters). An observation
``(c, f, X, uv)`` has the residual

    pi_c(params_c, R_c (R_f X + t_f) + t_c) - uv.

The unknowns split as :mod:`camcal.optimize.lm` expects: the *shared* block ``z`` holds every
camera's free intrinsics, then 6 extrinsic coordinates per camera ``c > 0``; the frame poses are
the per-view blocks eliminated by the Schur complement. :class:`RigProblem` implements the
solver's problem protocol (:class:`camcal.optimize.problem.LeastSquaresProblem`), so
:func:`camcal.optimize.solve` runs on it unchanged.

Each camera's rows come from that camera's own :class:`~camcal.optimize.ReprojectionProblem`
evaluated at the composed poses ``cam_from_board = cam_from_rig[c] @ rig_from_board[f]``; its
pose Jacobian (left perturbation ``R' <- exp(w') R'``, ``t' <- t' + v'``) maps onto the frame
pose by ``w' = R_c w``, ``v' = R_c v`` and onto the camera's extrinsics by ``w' = w_c``,
``v' = v_c - [R_c t_f]_x w_c``. With one camera there is nothing to map: the camera's problem
*is* the rig problem, at the same speed.

Extrinsic coordinates are exponential coordinates around a base pose,
``cam_from_rig[c] = (exp(w_c) R_c0, t_c0 + v_c)``; their Jacobian columns carry the left
Jacobian ``J_l(w_c)`` so that they stay exact away from the base.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

from camcal._dataclass import dataclass
from camcal._rows import norms
from camcal._stats import median, unique_indices
from camcal.calibration.warp import BoardWarp
from camcal.geometry import so3
from camcal.models.base import Model
from camcal.optimize import ReprojectionProblem
from camcal.optimize.normal import NormalEquations, normal_equations_local

__all__ = ["CameraBlock", "Observations", "RigProblem", "parameter_basis"]

_ASPECT_LABEL = "fy (fx/fy fixed)"


def parameter_basis(lens: Model, free: Sequence[str], aspect: bool, p: np.ndarray):
    """Columns mapping a camera's free-parameter vector into its full parameter vector.

    A fixed parameter has no column (it is removed from the tangent space, as Ceres'
    ``SubsetManifold``); with ``aspect`` ``fx`` has none of its own and moves with ``fy`` at the
    ratio it starts with.

    Returns
    -------
    B : (P, S) array
    labels : list of S str
    """
    names = lens.param_names
    cols, labels = [], []
    for n in free:
        if aspect and n == "fx":
            continue
        c = np.zeros(len(names))
        c[names.index(n)] = 1.0
        if aspect and n == "fy":
            c[0] = p[0] / p[1]  # d fx = (fx / fy) d fy: the ratio stays where it started
            labels.append(_ASPECT_LABEL)
        else:
            labels.append(n)
        cols.append(c)
    B = np.array(cols).T if cols else np.zeros((len(names), 0))
    return B, labels


@dataclass(eq=False)  # arrays: no field-wise ==
class CameraBlock:
    """One camera of the problem: its model, parameters and which of them are free."""

    name: str
    lens: Model
    params: np.ndarray  # (P,) full parameter vector (the fixed ones keep these values)
    free: tuple[str, ...]
    aspect: bool
    image_size: tuple[int, int]


@dataclass(eq=False)  # arrays: no field-wise ==
class Observations:
    """Every used corner as flat arrays ``(M, ...)``.

    ``frame`` indexes the kept frames (``0 .. F-1``); ``frames`` maps that index to the input
    frame (view) number; ``corner`` is the corner's index within its input view of its camera.
    """

    X: np.ndarray  # (M, 3) target points
    uv: np.ndarray  # (M, 2) pixels
    cam: np.ndarray  # (M,) camera index
    frame: np.ndarray  # (M,) kept-frame index
    corner: np.ndarray  # (M,) corner index within its view
    frames: list[int]  # kept-frame index -> input frame number

    @property
    def n_frames(self) -> int:
        return len(self.frames)

    def select(self, keep: np.ndarray, frames_kept: Sequence[int] | None = None) -> Observations:
        """The observations where ``keep`` ``(M,)`` is True, re-indexed over ``frames_kept``
        (kept-frame indices, default: the frames that still have observations)."""
        frame = self.frame[keep]
        if frames_kept is None:
            frames_kept = unique_indices(frame)
        frames_kept = np.asarray(frames_kept, dtype=np.intp)
        remap = np.full(self.n_frames, -1, dtype=np.intp)
        remap[frames_kept] = np.arange(frames_kept.size)
        return Observations(self.X[keep], self.uv[keep], self.cam[keep], remap[frame],
                            self.corner[keep], [self.frames[k] for k in frames_kept])


class RigProblem:
    """The reprojection problem of :mod:`camcal.calibration.problem` for the LM solver.

    Parameters
    ----------
    cameras : sequence of CameraBlock
        Camera 0 defines the rig frame.
    cam_from_rig : (C, 3, 3) array and (C, 3) array
        Base extrinsics (camera 0's must be the identity).
    obs : Observations

    Notes
    -----
    ``z`` is laid out as ``[z_0, ..., z_{C-1}, e_1, ..., e_{C-1}]`` with ``z_c`` camera ``c``'s
    free intrinsics (``len(labels_c)``) and ``e_c = (w_c, v_c)`` its extrinsic coordinates.
    """

    def __init__(self, cameras: Sequence[CameraBlock], cam_R: np.ndarray, cam_t: np.ndarray,
                 obs: Observations, warp: BoardWarp | None = None):
        self.cameras = list(cameras)
        C = len(self.cameras)
        self.cam_R0 = np.asarray(cam_R, dtype=np.float64).reshape(C, 3, 3)
        self.cam_t0 = np.asarray(cam_t, dtype=np.float64).reshape(C, 3)
        self.obs = obs
        self.n_views = obs.n_frames
        bases, labels = [], []
        for cb in self.cameras:
            B, lab = parameter_basis(cb.lens, cb.free, cb.aspect, cb.params)
            bases.append(B)
            labels.append(lab)
        self.labels = labels
        sizes = [B.shape[1] for B in bases]
        self.intr_offsets = np.concatenate([[0], np.cumsum(sizes)]).astype(int)
        n_intr = int(self.intr_offsets[-1])
        self.ext_offsets = [None] + [n_intr + 6 * (c - 1) for c in range(1, C)]
        self._n_shared = n_intr + 6 * (C - 1)
        # the board's flex: held (the points moved once) or free (two coordinates after the
        # extrinsics, shared by every camera)
        self.warp = warp if warp is not None and warp.free else None
        self.warp_offset = self._n_shared if self.warp is not None else None
        if self.warp is not None:
            self._n_shared += 2
        X_all = obs.X if warp is None or warp.free else warp.apply(obs.X)
        # Observations sorted by frame (then camera): per-frame blocks contiguous, as the solver's
        # normal equations want them.
        order = np.lexsort((obs.cam, obs.frame))
        self.order = order
        # in that order already (one camera's observations come by frame): no copies
        ordered = bool(np.array_equal(order, np.arange(order.size)))
        self.ordered = ordered
        gcam = obs.cam if ordered else obs.cam[order]
        gframe = obs.frame if ordered else obs.frame[order]
        X_sorted = X_all if ordered else X_all[order]
        uv_sorted = obs.uv if ordered else obs.uv[order]
        self.subs: list[ReprojectionProblem] = []
        self.pos: list[np.ndarray] = []  # global (sorted) rows of each camera's rows
        self.sub_frames: list[np.ndarray] = []  # kept-frame index of each of its views
        for c, cb in enumerate(self.cameras):
            rows = np.nonzero(gcam == c)[0]
            every = rows.size == gcam.size
            fr = gframe if every else gframe[rows]
            frames_c = unique_indices(fr)
            local = np.searchsorted(frames_c, fr)
            X_c = X_sorted if every else X_sorted[rows]
            sub = ReprojectionProblem(cb.lens, cb.params, bases[c], X_c,
                                      uv_sorted if every else uv_sorted[rows], local,
                                      int(frames_c.size),
                                      None if self.warp is None else
                                      (self.warp.shape(X_c), self.warp.values))
            if C > 1:
                sub.use_dense()  # the rig assembles its cameras' dense blocks
            self.subs.append(sub)
            self.pos.append(rows)
            self.sub_frames.append(frames_c)
        self._layout(gframe)
        self._JT = None
        self._JT_nan = False  # the reused Jacobian storage holds NaN rows
        self._blocks = None  # (J, per-camera blocks) of the last linearize_local
        # cameras whose cam_from_rig is exactly the identity and not a parameter (camera 0)
        self._is_rig_frame = [self.ext_offsets[c] is None and np.array_equal(
            self.cam_R0[c], np.eye(3)) and not np.any(self.cam_t0[c]) for c in range(C)]
        self._block_columns(C)
        self.block_normal_equations = (self.subs[0].block_normal_equations if C == 1
                                       else self._normal_equations)
        self._priors = self._regularization()

    def _block_columns(self, C: int) -> None:
        """``cols``: the columns of ``z`` each camera's rows depend on (its intrinsics, the
        warp, its extrinsics: the order of its block in linearize_local), and ``_scatter``:
        where each camera's blocks go in ``U`` and ``W`` (fixed by the layout; a single
        camera's normal equations are its own problem's, with nothing to scatter)."""
        self.cols = []
        for c in range(C):
            cols = list(range(self.intr_offsets[c], self.intr_offsets[c + 1]))
            if self.warp is not None:
                cols += [self.warp_offset, self.warp_offset + 1]
            if self.ext_offsets[c] is not None:
                cols += list(range(self.ext_offsets[c], self.ext_offsets[c] + 6))
            self.cols.append(np.array(cols, dtype=np.intp))
        self._scatter = [] if C == 1 else [
            (np.ix_(cols, cols), (fr[:, None], cols[None, :]))
            for cols, fr in zip(self.cols, self.sub_frames, strict=True)]

    def _layout(self, gframe: np.ndarray) -> None:
        """The per-frame layout of the sorted observations (``view``, ``slot``, ``n_max``,
        ``uniform``, ``counts``) and, where it exists, the regular grid of each camera's rows."""
        C = len(self.cameras)
        if C == 1:
            # The camera's problem is the whole problem: share its layout.
            s = self.subs[0]
            self.view, self.slot, self.n_max, self.uniform = s.view, s.slot, s.n_max, s.uniform
            self.counts = s.counts
        else:
            self.view = gframe
            counts = np.bincount(gframe, minlength=self.n_views)
            starts = np.concatenate([[0], np.cumsum(counts)[:-1]])
            self.slot = np.arange(gframe.size) - starts[gframe]
            self.n_max = int(counts.max())
            self.uniform = bool(np.all(counts == self.n_max))
            self.counts = counts
        # Every camera seeing every frame with the same rows at the same place in each frame's
        # block (full boards, the usual stereo capture): a camera's rows are then a regular
        # (frame, row) grid of the sorted order, scattered by strided slices, not by an index.
        self._grid = None
        if C > 1 and self.uniform:
            grid = []
            for c in range(C):
                rows = self.pos[c]
                n_c, rem = divmod(rows.size, self.n_views)
                if rem or n_c == 0:
                    break
                local = rows.reshape(self.n_views, n_c) - (
                    np.arange(self.n_views)[:, None] * self.n_max)
                if not np.all(local == local[0]) or np.any(np.diff(local[0]) != 1):
                    break
                grid.append((int(local[0, 0]), n_c))
            else:
                self._grid = grid

    # --- the solver's protocol ---------------------------------------------------------------
    @property
    def n_obs(self) -> int:
        return int(self.obs.X.shape[0])

    @property
    def n_shared(self) -> int:
        return self._n_shared

    @property
    def n_cameras(self) -> int:
        return len(self.cameras)

    def camera_z(self, z: np.ndarray, c: int) -> np.ndarray:
        """Camera ``c``'s own problem's ``z``: its intrinsics (and the free warp)."""
        zc = z[self.intr_offsets[c]:self.intr_offsets[c + 1]]
        if self.warp is None:
            return zc
        return np.concatenate([zc, z[self.warp_offset:self.warp_offset + 2]])

    def warp_values(self, z: np.ndarray) -> np.ndarray | None:
        """The board warp ``(2,)`` at ``z`` (None: not free in this problem)."""
        if self.warp is None:
            return None
        return self.warp.values + z[self.warp_offset:self.warp_offset + 2]

    def camera_params(self, z: np.ndarray, c: int) -> np.ndarray:
        """Full parameter vector ``(P_c,)`` of camera ``c`` at ``z``."""
        return self.subs[c].params(self.camera_z(z, c))

    def extrinsics(self, z: np.ndarray, c: int):
        """``cam_from_rig`` of camera ``c`` at ``z``: ``(R (3, 3), t (3,))``."""
        if c == 0 or self.ext_offsets[c] is None:
            return self.cam_R0[c], self.cam_t0[c]
        e = z[self.ext_offsets[c]:self.ext_offsets[c] + 6]
        return so3.exp(e[:3]) @ self.cam_R0[c], self.cam_t0[c] + e[3:]

    def params(self, z: np.ndarray) -> np.ndarray:
        """Every camera's full parameters, then the extrinsic coordinates (for step sizes)."""
        parts = [self.camera_params(z, c) for c in range(self.n_cameras)]
        parts.append(z[self.intr_offsets[-1]:])
        return np.concatenate(parts)

    def _regularization(self) -> list:
        """Per camera whose lens asks for regularisation (a splined model: mrcal's terms,
        :meth:`camcal.models.splined.Splined.regularization`): ``(columns of z, residuals at
        z = 0, Jacobian in z)``; the terms are linear in the parameters."""
        out = []
        n_meas = 2 * self.n_obs
        for c, cb in enumerate(self.cameras):
            free = set(cb.free)
            reg = cb.lens.regularization(
                cb.params, cb.image_size, n_meas, free_core=bool(free & {"cx", "cy"}),
                free_knots=bool(free & set(cb.lens.dist_names)), n_cameras=self.n_cameras)
            if reg is None or reg.residuals.size == 0:
                continue
            Jz = reg.jacobian(cb.lens.n_params) @ self.subs[c].basis
            cols = np.arange(self.intr_offsets[c], self.intr_offsets[c + 1])
            out.append((cols, reg.residuals, Jz))
        return out

    def prior(self, z: np.ndarray):
        """The cameras' regularisation residuals ``(R,)`` and their Jacobian ``(R, S)`` at
        ``z`` (None: no camera has any)."""
        if not self._priors:
            return None
        r = [r0 + Jz @ z[cols] for cols, r0, Jz in self._priors]
        J = np.zeros((sum(x.size for x in r), self.n_shared))
        row = 0
        for (cols, _, Jz), rc in zip(self._priors, r, strict=True):
            J[row:row + rc.size, cols] = Jz
            row += rc.size
        return np.concatenate(r), J

    def prior_cost(self, z: np.ndarray) -> float:
        """``0.5 |prior residuals|^2`` at ``z`` (the regularisation's part of the cost)."""
        p = self.prior(z)
        return 0.0 if p is None else 0.5 * float(p[0] @ p[0])

    def view_parts(self):
        """One camera's problem in parts (:meth:`camcal.optimize.ReprojectionProblem.
        view_parts`; with one camera its ``z`` is the rig's); None for a rig of several
        cameras, which is linearised whole."""
        return self.subs[0].view_parts() if self.n_cameras == 1 else None

    def release(self, J: np.ndarray) -> np.ndarray:
        """``J``, with the problem's reusable storage given up if ``J`` lives in it (the
        solver keeps it in its result: see :mod:`camcal.optimize.problem`)."""
        if self.n_cameras == 1:
            return self.subs[0].release(J)
        if self._JT is not None and np.may_share_memory(J, self._JT):
            self._JT = None
            self._JT_nan = False
        self._blocks = None
        return J

    def feasible(self, z: np.ndarray) -> bool:
        """Whether every camera's parameters lie inside its model's ``bounds``."""
        return all(cb.lens.in_bounds(self.camera_params(z, c)) if cb.lens.bounds else True
                   for c, cb in enumerate(self.cameras))

    def relative_step(self, z, t, dz, dv) -> float:
        """Largest relative step: intrinsics relative to their size, rotations in radians,
        translations (frames and cameras) relative to the frame distances."""
        steps = []
        for c in range(self.n_cameras):
            sub = self.subs[c]
            p = sub.params(self.camera_z(z, c))
            dp = sub.basis @ self.camera_z(dz, c)[:sub.n_intr]
            steps.append((np.abs(dp) / (np.abs(p) + 1e-6)).max(initial=0.0))
        if self.warp is not None:
            dw = dz[self.warp_offset:self.warp_offset + 2]
            steps.append((np.abs(dw) / (np.abs(self.warp_values(z)) + 1e-6)).max())
        scale = norms(t)
        for c in range(1, self.n_cameras):
            e = dz[self.ext_offsets[c]:self.ext_offsets[c] + 6]
            steps.append(np.abs(e[:3]).max())
            steps.append(np.linalg.norm(e[3:]) / (median(scale) + 1e-12))
        steps.append(np.abs(dv[:, :3]).max(initial=0.0))
        steps.append((norms(dv[:, 3:]) / (scale + 1e-12)).max(initial=0.0))
        return float(max(steps))

    def composed_poses(self, z, R, t, c: int, extrinsics=None):
        """``cam_from_board`` of camera ``c`` for each frame it sees: ``(V_c, 3, 3), (V_c, 3)``
        (``extrinsics``: camera ``c``'s at ``z``, when the caller has them)."""
        fr = self.sub_frames[c]
        if self._is_rig_frame[c]:
            # the rig frame itself (camera 0): the frame poses as they are
            return (R, t) if fr.size == R.shape[0] else (R[fr], t[fr])
        Rc, tc = self.extrinsics(z, c) if extrinsics is None else extrinsics
        return Rc @ R[fr], t[fr] @ Rc.T + tc

    def residuals(self, z, R, t):
        """Residuals ``(M, 2)`` in the problem's order (NaN where invalid) and valid flags."""
        if self.n_cameras == 1:
            return self.subs[0].residuals(self.camera_z(z, 0), R, t)
        r = np.empty((self.n_obs, 2))
        valid = np.empty(self.n_obs, bool)
        for c, sub in enumerate(self.subs):
            Rc, tc = self.composed_poses(z, R, t, c)
            rc, vc = sub.residuals(self.camera_z(z, c), Rc, tc)
            r[self.pos[c]] = rc
            valid[self.pos[c]] = vc
        return r, valid

    def linearize_local(self, z, R, t, reuse: bool = False):
        """Residuals, valid flags and the ``(M, 2, S + 6)`` Jacobian (shared columns first, then
        the frame pose), as :meth:`camcal.optimize.ReprojectionProblem.linearize_local`."""
        if self.n_cameras == 1:
            return self.subs[0].linearize_local(self.camera_z(z, 0), R, t, reuse)
        S, M = self.n_shared, self.n_obs
        if reuse and self._JT is not None:
            JT = self._JT
            # every call writes the same entries (each camera's columns at its own rows, the
            # pose at all): the zeros elsewhere stand unless invalid rows were filled with NaN
            if self._JT_nan:
                JT[:S] = 0.0
                self._JT_nan = False
        else:
            JT = np.zeros((S + 6, 2, M))
            if reuse:
                self._JT = JT
        r = np.empty((M, 2))
        valid = np.empty(M, bool)
        blocks = []
        for c, sub in enumerate(self.subs):
            Rc, tc = self.extrinsics(z, c)
            Rcf, tcf = self.composed_poses(z, R, t, c, (Rc, tc))
            rc, vc, Jc = sub.linearize_local(self.camera_z(z, c), Rcf, tcf, reuse)
            pos = self.pos[c]
            r[pos] = rc
            valid[pos] = vc
            JTc = Jc.transpose(2, 1, 0)  # (S_c + 6, 2, M_c) component-major storage
            Sc = sub.n_shared
            e = self.ext_offsets[c]
            # camera c's own block, component-major: its intrinsics, its extrinsics, the frame
            # pose (the columns of self.cols[c], then the pose), kept for _normal_equations
            n_c = Sc + (0 if e is None else 6)
            blk = np.empty((n_c + 6, 2, JTc.shape[2]))
            blk[:Sc] = JTc[:Sc]
            Jw, Jv = JTc[Sc:Sc + 3], JTc[Sc + 3:Sc + 6]
            # frame pose: w' = R_c w, v' = R_c v  =>  columns J_w' R_c and J_v' R_c
            if self._is_rig_frame[c]:
                blk[n_c:n_c + 3] = Jw
                blk[n_c + 3:] = Jv
            else:
                blk[n_c:n_c + 3] = np.einsum("jcm,jk->kcm", Jw, Rc)
                blk[n_c + 3:] = np.einsum("jcm,jk->kcm", Jv, Rc)
            if e is not None:
                a = (t[self.sub_frames[c]] @ Rc.T)[sub.view].T  # (3, M_c), rows in sub order
                _extrinsic_rows(blk[Sc:Sc + 6], Jw, Jv, a, z[e:e + 3])
            bad_c = ~vc
            if bad_c.any():
                blk[:, :, bad_c] = np.nan
            o = self.intr_offsets[c]
            if self._grid is not None:
                off, n = self._grid[c]
                # strided views: camera c's rows of every frame block, and the block by frame
                dst = JT.reshape(S + 6, 2, self.n_views, self.n_max)[..., off:off + n]
                src = blk.reshape(n_c + 6, 2, self.n_views, n)
                cols = (slice(None),)
            else:
                dst, src, cols = JT, blk, (slice(None), pos)
            Si = sub.n_intr
            if Si:
                dst[(slice(o, o + Si),) + cols] = src[:Si]
            if Sc > Si:  # the warp's two columns, shared by the cameras
                wo = self.warp_offset
                dst[(slice(wo, wo + 2),) + cols] = src[Si:Sc]
            if e is not None:
                dst[(slice(e, e + 6),) + cols] = src[Sc:n_c]
            dst[(slice(S, None),) + cols] = src[n_c:]
            blocks.append(blk)
        bad = ~valid
        any_bad = bool(bad.any())
        if JT is self._JT:
            self._JT_nan = any_bad
        if any_bad:
            r[bad] = np.nan
            JT[:, :, bad] = np.nan
        J = JT.transpose(2, 1, 0)
        self._blocks = (J, blocks)
        return r, valid, J

    def _normal_equations(self, r, J, w) -> NormalEquations:
        """The block normal equations, camera by camera: a camera's rows depend only on its own
        intrinsics and extrinsics (and the frame pose), so each camera's block is formed from
        its rows alone (``sum_c (S_c + 12)^2 M_c`` instead of ``(S + 6)^2 M`` operations) and
        added into the shared, shared-pose and pose blocks."""
        S, F = self.n_shared, self.n_views
        JT = J.transpose(2, 1, 0)  # (S + 6, 2, M)
        U = np.zeros((S, S))
        W = np.zeros((F, S, 6))
        V = np.zeros((F, 6, 6))
        g_s = np.zeros(S)
        g_p = np.zeros((F, 6))
        # the cameras' own blocks when J is the one linearize_local just returned (the solver
        # passes it on unchanged when every observation is used), else cut from J
        cached = self._blocks[1] if self._blocks is not None and self._blocks[0] is J else None
        for c, sub in enumerate(self.subs):
            cols = self.cols[c]
            pos = self.pos[c]
            if cached is not None:
                Jc = cached[c].transpose(2, 1, 0)  # (M_c, 2, n_c + 6)
            else:
                rows = np.concatenate([cols, np.arange(S, S + 6)])
                Jc = JT[rows][:, :, pos].transpose(2, 1, 0)
            ne = normal_equations_local(sub, r[pos], Jc, None if w is None else w[pos])
            fr = self.sub_frames[c]
            at_U, at_W = self._scatter[c]
            U[at_U] += ne.U
            g_s[cols] += ne.g_shared
            W[at_W] += ne.W
            V[fr] += ne.V
            g_p[fr] += ne.g_pose
        return NormalEquations(U, W, V, g_s, g_p)

    def pad(self, a: np.ndarray) -> np.ndarray:
        """Per-observation ``(M, ...)`` to the per-frame layout ``(F, n_max, ...)``."""
        if self.n_cameras == 1:
            return self.subs[0].pad(a)
        if self.uniform:
            return a.reshape((self.n_views, self.n_max) + a.shape[1:])
        out = np.zeros((self.n_views, self.n_max) + a.shape[1:])
        out[self.view, self.slot] = a
        return out


def _extrinsic_rows(out: np.ndarray, Jw: np.ndarray, Jv: np.ndarray, a: np.ndarray,
                    w: np.ndarray) -> None:
    """Write a camera's extrinsic Jacobian rows ``(6, 2, M_c)`` from its pose Jacobian
    ``Jw, Jv`` ``(3, 2, M_c)``: ``w' = w_c``, ``v' = v_c - [a]_x w_c`` with ``a = R_c t_f``
    ``(3, M_c)`` (the row ``j^T (-[a]_x)`` of each pixel row ``j`` of ``J_v'`` is
    ``(a x j)^T``), and the left Jacobian of the coordinates ``w`` away from the base."""
    a0, a1, a2 = a[0], a[1], a[2]
    j0, j1, j2 = Jv[0], Jv[1], Jv[2]
    rot = out[:3]
    rot[0] = Jw[0] + a1 * j2 - a2 * j1
    rot[1] = Jw[1] + a2 * j0 - a0 * j2
    rot[2] = Jw[2] + a0 * j1 - a1 * j0
    if w.any():
        rot[:] = np.einsum("jcm,jk->kcm", rot, so3.left_jacobian(w))
    out[3:6] = Jv
