"""What each view of a target adds to a calibration, and the projection uncertainty a set of
views predicts: the engine of view selection (:mod:`camcal.capture.selection`) and capture
guidance (:mod:`camcal.capture.guidance`).

*Per-view information.* At a linearisation point (every camera's intrinsics and
``cam_from_rig``, every frame's ``rig_from_board``) the reprojection problem of
:mod:`camcal.calibration.problem` gives each frame ``f`` its block normal equations
``U_f, W_f, V_f`` (:mod:`camcal.optimize.normal`): the frame's rows touch only the shared block
``z`` (every camera's free intrinsics, then the extrinsics of the cameras after the first) and
the frame's own pose. Eliminating that pose, the frame contributes

    I_f = U_f - W_f V_f^-1 W_f^T                     (S, S), in z's coordinates

to the Schur-reduced normal matrix, and the information of a set of frames is the *sum* of its
frames' ``I_f`` (Triggs et al. 2000, section 6.1). A frame seen by two cameras carries the cross
terms between their intrinsics and the extrinsics in its ``I_f``: it counts for the baseline.

*Projection uncertainty of a set.* camcal's projection uncertainty
(:mod:`camcal.calibration.projection`, mrcal's method) is, at a pixel of camera ``c`` seen at
distance ``d`` (or at infinity),

    cov = G C G^T + sigma^2 / F^2 K0 Z0 K0^T,   G = J_z - (1/F) K0 B0,   C = sigma^2 (sum I_f)^-1,

where ``J_z`` (2, S) and ``K0`` (2, 9) depend only on the pixel, and ``B0 = sum_f b_f`` (9, S)
and ``Z0 = sum_f z_f`` (9, 9) are sums over the frames of per-frame terms built from
``V_f^-1 W_f^T``, ``V_f^-1`` and the frame's translation: ``b_f = [M_f V_f^-1 W_f^T]`` and
``z_f = M_f V_f^-1 M_f^T`` with ``M_f = [I_6; [t_f]_x, 0]`` (the module docstring of
:mod:`~camcal.calibration.projection` and its ``frame_sums``, with the ``1/F`` factored out).
So every quantity of a set of frames is a sum of per-frame terms, and adding a view is a rank-
limited update: a greedy selection evaluates every candidate's ``(sum + I_v)^-1`` at once
(batched ``S x S`` inverses) and the covariance on a coarse grid of pixels, without refitting.
On the views of a calibration, at its solution, these are exactly the calibration's own
classical covariance and projection uncertainty (tests/test_view_selection.py checks both).
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

from camcal._dataclass import dataclass
from camcal.calibration.problem import CameraBlock, Observations, RigProblem, parameter_basis
from camcal.camera import Camera
from camcal.errors import InputError
from camcal.geometry import so3
from camcal.geometry.pose import Pose

__all__ = ["CameraPart", "Linearisation", "Blocks", "Totals", "ProjectionGrid",
           "cell_centres", "worst_sigma", "log_det"]

#: Coarse grid of the projection criterion, per camera: the centres of (nx, ny) cells tiling
#: the image (the exact image corners, which no board's corners can reach, would make the
#: worst case a pure extrapolation).
GRID = (8, 6)
# Candidates evaluated per batch (bounds the (chunk, pixels, 2, S) work arrays).
_CHUNK = 256


@dataclass(eq=False)  # arrays: no field-wise ==
class CameraPart:
    """One camera of a linearisation: its intrinsics, free parameters and place in ``z``."""

    name: str
    camera: Camera
    free: tuple[str, ...]
    aspect: bool
    cam_from_rig: Pose
    basis: np.ndarray  # (P, S_c) free directions of the full parameter vector
    cols: np.ndarray  # (S_c,) columns of z holding the camera's free intrinsics
    ext_cols: np.ndarray | None  # (6,) columns of z of its extrinsics (None: the rig frame)


@dataclass(eq=False)  # arrays: no field-wise ==
class Blocks:
    """Per-frame terms of the sums of the module docstring, for ``F`` frames.

    Attributes
    ----------
    info : (F, S, S) ``I_f``
    b : (F, 9, S) ``b_f``
    z : (F, 9, 9) ``z_f``
    n_points : (F,) corners used per frame (all cameras)
    """

    info: np.ndarray
    b: np.ndarray
    z: np.ndarray
    n_points: np.ndarray

    @property
    def n(self) -> int:
        return int(self.info.shape[0])

    def take(self, idx) -> Blocks:
        idx = np.asarray(idx, dtype=np.intp)
        return Blocks(self.info[idx], self.b[idx], self.z[idx], self.n_points[idx])


@dataclass(eq=False)  # arrays: no field-wise ==
class Totals:
    """The sums over a set of frames: ``info`` (S, S), ``b`` (9, S), ``z`` (9, 9) and the
    number of frames ``n``; ``prior`` (S, S) is a weak diagonal information added to ``info``
    while the set is too small to determine every parameter (it is not in ``info``)."""

    info: np.ndarray
    b: np.ndarray
    z: np.ndarray
    n: int
    prior: np.ndarray

    @classmethod
    def empty(cls, blocks: Blocks, prior_weight: float = 1e-3) -> Totals:
        """No frames yet; the prior is ``prior_weight`` times the diagonal of the mean frame's
        information (scale-free: it only makes the first choices well posed)."""
        S = blocks.info.shape[1]
        d = np.mean(np.diagonal(blocks.info, axis1=1, axis2=2), axis=0) if blocks.n else (
            np.ones(S))
        d = np.where(d > 0, d, 1.0)
        return cls(np.zeros((S, S)), np.zeros((9, S)), np.zeros((9, 9)), 0,
                   np.diag(prior_weight * d))

    def add(self, blocks: Blocks, idx) -> Totals:
        idx = np.atleast_1d(np.asarray(idx, dtype=np.intp))
        return Totals(self.info + blocks.info[idx].sum(axis=0),
                      self.b + blocks.b[idx].sum(axis=0), self.z + blocks.z[idx].sum(axis=0),
                      self.n + int(idx.size), self.prior)

    def without_prior(self) -> Totals:
        return Totals(self.info, self.b, self.z, self.n, np.zeros_like(self.prior))


class Linearisation:
    """Cameras (intrinsics, free parameters, ``cam_from_rig``) at which views are judged.

    Parameters
    ----------
    cameras : sequence of (name, Camera, free, aspect, cam_from_rig)
        The first camera defines the rig frame (its ``cam_from_rig`` must be the identity).
        ``free`` are the parameter names estimated (the others held), ``aspect`` whether
        ``fx / fy`` is held at its ratio.
    sigma : float
        Noise per pixel coordinate, pixels.
    """

    def __init__(self, cameras: Sequence[tuple], sigma: float):
        parts = []
        offset = 0
        for name, cam, free, aspect, pose in cameras:
            B, _ = parameter_basis(cam.lens, free, aspect, cam.params)
            cols = np.arange(offset, offset + B.shape[1])
            offset += B.shape[1]
            parts.append(CameraPart(name, cam, tuple(free), bool(aspect), pose, B, cols, None))
        for k, part in enumerate(parts[1:]):
            part.ext_cols = np.arange(offset + 6 * k, offset + 6 * k + 6)
        self.parts = parts
        self.n_shared = offset + 6 * (len(parts) - 1)
        if not (np.isfinite(sigma) and sigma > 0):
            raise InputError(f"the noise sigma must be a positive number of pixels, got {sigma}")
        self.sigma = float(sigma)

    @property
    def names(self) -> list[str]:
        return [p.name for p in self.parts]

    def blocks(self, views: Sequence[Sequence], rig_from_board: Sequence[Pose],
               weights=None) -> Blocks:
        """The per-frame terms of frames seen by the cameras at the given board poses.

        Parameters
        ----------
        views : per camera, a sequence of F entries: ``(object_points (n, 3), pixels (n, 2))``
            or None where the camera does not see the frame.
        rig_from_board : sequence of F Pose
        weights : (F,) array, optional
            Per frame, ``(sigma / sigma_f)^2`` for a frame whose corners are noisier than
            ``sigma`` (default 1): its rows weigh that much less.

        Returns
        -------
        Blocks
            Frames whose pose the corners do not determine (a singular pose block) get zero
            information (they add nothing).
        """
        F = len(rig_from_board)
        C = len(self.parts)
        S = self.n_shared
        if F == 0:
            return Blocks(np.zeros((0, S, S)), np.zeros((0, 9, S)), np.zeros((0, 9, 9)),
                          np.zeros(0, int))
        R = np.stack([p.R for p in rig_from_board])
        t = np.stack([p.t for p in rig_from_board])
        problem, real = self._problem(views, R, t)
        _, valid, J = problem.linearize_local(np.zeros(S), R, t)
        order = problem.order if C > 1 else problem.order[problem.subs[0].order]
        use = valid & real[order]
        K = S + 6
        pad = np.zeros((F, problem.n_max, 2, K))
        pad[problem.view[use], problem.slot[use]] = J[use]
        A = pad.reshape(F, -1, K)
        G = np.matmul(A.transpose(0, 2, 1), A)
        if weights is not None:
            G *= np.asarray(weights, dtype=np.float64).reshape(F, 1, 1)
        n_points = np.bincount(problem.view[use], minlength=F)
        return self._reduce(G, t, n_points)

    def _problem(self, views, R, t):
        """The rig problem of the frames, and which of its observations are real: a camera
        that sees none of the frames gets one placeholder corner (its rows are not used), as
        the problem wants observations for every camera."""
        F = R.shape[0]
        Xs, us, cam, frame, corner, real = [], [], [], [], [], []
        for c in range(len(self.parts)):
            seen = [f for f in range(F) if views[c][f] is not None]
            if not seen:
                # the board origin, in front of the camera or not: the rows are dropped
                Xs.append(np.zeros((1, 3)))
                us.append(np.zeros((1, 2)))
                cam.append(np.full(1, c))
                frame.append(np.zeros(1, int))
                corner.append(np.zeros(1, int))
                real.append(np.zeros(1, bool))
                continue
            for f in seen:
                X, uv = views[c][f]
                X = np.asarray(X, dtype=np.float64).reshape(-1, 3)
                n = X.shape[0]
                Xs.append(X)
                us.append(np.asarray(uv, dtype=np.float64).reshape(n, 2))
                cam.append(np.full(n, c))
                frame.append(np.full(n, f))
                corner.append(np.arange(n))
                real.append(np.ones(n, bool))
        frame_all = np.concatenate(frame)
        # every frame needs a row for the problem's layout: a frame no camera sees gets a
        # placeholder of camera 0
        missing = np.setdiff1d(np.arange(F), frame_all)
        if missing.size:
            Xs.append(np.zeros((missing.size, 3)))
            us.append(np.zeros((missing.size, 2)))
            cam.append(np.zeros(missing.size, int))
            frame.append(missing)
            corner.append(np.zeros(missing.size, int))
            real.append(np.zeros(missing.size, bool))
        obs = Observations(np.concatenate(Xs), np.concatenate(us), np.concatenate(cam),
                           np.concatenate(frame), np.concatenate(corner), list(range(F)))
        blocks = [CameraBlock(p.name, p.camera.lens, p.camera.params.copy(), p.free, p.aspect,
                              p.camera.image_size) for p in self.parts]
        cam_R = np.stack([p.cam_from_rig.R for p in self.parts])
        cam_t = np.stack([p.cam_from_rig.t for p in self.parts])
        return RigProblem(blocks, cam_R, cam_t, obs), np.concatenate(real)

    def _reduce(self, G: np.ndarray, t: np.ndarray, n_points: np.ndarray) -> Blocks:
        """``I_f``, ``b_f``, ``z_f`` from the frames' Gram matrices ``(F, S + 6, S + 6)``."""
        S = self.n_shared
        U, W, V = G[:, :S, :S], G[:, :S, S:], G[:, S:, S:]
        F = G.shape[0]
        # a frame whose pose its corners do not fix adds nothing (its V is singular)
        ok = np.linalg.cond(V) < 1e12
        Vinv = np.zeros_like(V)
        Vinv[ok] = np.linalg.inv(V[ok])
        VW = np.matmul(Vinv, W.transpose(0, 2, 1))  # (F, 6, S)
        info = U - np.matmul(W, VW)
        info = 0.5 * (info + info.transpose(0, 2, 1))
        info[~ok] = 0.0
        M = np.zeros((F, 9, 6))
        M[:, :6, :6] = np.eye(6)
        M[:, 6:, :3] = so3.hat(t)
        b = np.matmul(M, VW)
        z = np.matmul(np.matmul(M, Vinv), M.transpose(0, 2, 1))
        return Blocks(info, b, z, n_points)


class ProjectionGrid:
    """The pixel-dependent factors ``J_z`` and ``K0`` at a coarse grid of every camera's
    pixels, at a finite distance and at infinity (the projection criterion's points).

    Parameters
    ----------
    lin : Linearisation
    distance : float
        The working distance (target units) of the finite-distance half of the points.
    grid : (nx, ny)
        Cells per camera (:func:`cell_centres`).
    """

    def __init__(self, lin: Linearisation, distance: float, grid=GRID):
        Jz, K0 = [], []
        for part in lin.parts:
            uv = cell_centres(part.camera.image_size, grid)
            rays, ok = part.camera.unproject(uv, return_ok=True)
            rays = rays[ok]
            for d in (float(distance), None):
                a, k = _factors(lin, part, rays, d)
                Jz.append(a)
                K0.append(k)
        self.Jz = np.concatenate(Jz)  # (N, 2, S)
        self.K0 = np.concatenate(K0)  # (N, 2, 9)
        self.distance = float(distance)
        self.sigma = lin.sigma


def cell_centres(image_size, grid=GRID) -> np.ndarray:
    """``(nx ny, 2)`` pixels: the centres of ``nx x ny`` equal cells tiling the image, row by
    row (pixel ``(0, 0)`` is the centre of the top-left pixel)."""
    w, h = image_size
    nx, ny = grid
    u = (np.arange(nx) + 0.5) * (w / nx) - 0.5
    v = (np.arange(ny) + 0.5) * (h / ny) - 0.5
    return np.stack(np.meshgrid(u, v), axis=-1).reshape(-1, 2)


def _factors(lin: Linearisation, part: CameraPart, rays: np.ndarray, distance):
    """``J_z`` (N, 2, S) and ``K0`` (N, 2, 9) of camera ``part`` at unit ``rays`` (N, 3) at
    ``distance`` (None: infinity), as :meth:`camcal.calibration.projection.ProjectionModel.
    _linearise` with the ``1/F`` factored out."""
    cam = part.camera
    at_inf = distance is None
    p = rays if at_inf else rays * distance
    jac = cam.project_jacobians(p)
    Jp = np.asarray(jac.d_points)
    N = p.shape[0]
    Jz = np.zeros((N, 2, lin.n_shared))
    Jz[:, :, part.cols] = np.asarray(jac.d_params) @ part.basis
    Rc, tc = part.cam_from_rig.R, part.cam_from_rig.t
    if part.ext_cols is not None:
        # p' = exp(w_c) R_c y + t_c + v_c: dp'/dw_c = -[p - t_c]_x, dp'/dv_c = I (at the base)
        q = rays if at_inf else p - tc
        Jz[:, :, part.ext_cols[:3]] += -np.einsum("nij,njk->nik", Jp, so3.hat(q))
        if not at_inf:
            Jz[:, :, part.ext_cols[3:]] += Jp
    JpR = Jp @ Rc
    y = rays @ Rc if at_inf else (p - tc) @ Rc
    E = np.zeros((N, 3, 9))
    E[:, :, :3] = -so3.hat(y)
    if not at_inf:
        E[:, :, 3:6] = np.eye(3)
        E[:, :, 6:] = np.eye(3)
    return Jz, np.matmul(JpR, E)


def worst_sigma(pg: ProjectionGrid, tot: Totals, blocks: Blocks | None = None,
                per_pixel: bool = False) -> np.ndarray:
    """Worst-case 1-sigma of the projection over the grid's points, pixels.

    Parameters
    ----------
    pg : ProjectionGrid
    tot : Totals
        The set so far.
    blocks : Blocks, optional
        Candidates: the value is that of the set with each candidate added (one value per
        candidate); without, the value of the set itself.
    per_pixel : bool
        Return the worst-direction sigma at every grid point instead of the maximum.

    Returns
    -------
    (m,) array, or a float array of shape () without ``blocks``; ``(m, N)`` / ``(N,)`` with
    ``per_pixel``. Infinite where the set's information is singular.
    """
    if blocks is None:
        one = Blocks(np.zeros((1,) + tot.info.shape), np.zeros((1,) + tot.b.shape),
                     np.zeros((1, 9, 9)), np.zeros(1, int))
        out = _worst_batch(pg, tot, one, 0, per_pixel)
        return out[0]
    out = [_worst_batch(pg, tot, blocks.take(np.arange(a, min(a + _CHUNK, blocks.n))), 1,
                        per_pixel) for a in range(0, blocks.n, _CHUNK)]
    if not out:
        return np.zeros((0,) + ((pg.Jz.shape[0],) if per_pixel else ()))
    return np.concatenate(out)


def _worst_batch(pg: ProjectionGrid, tot: Totals, cand: Blocks, added: int, per_pixel: bool):
    s2 = pg.sigma ** 2
    n = tot.n + added
    info = tot.info + tot.prior + cand.info  # (m, S, S)
    m = info.shape[0]
    if n == 0:
        return np.full((m,) + ((pg.Jz.shape[0],) if per_pixel else ()), np.inf)
    try:
        Cinv = np.linalg.inv(info)
        singular = np.zeros(m, bool)
    except np.linalg.LinAlgError:
        # a set whose information is singular (no prior, too few views): infinite there
        singular = np.linalg.eigvalsh(info)[:, 0] <= 1e-12 * np.abs(
            np.diagonal(info, axis1=1, axis2=2)).max(axis=1)
        Cinv = np.linalg.pinv(info)
    c = 1.0 / n
    N = pg.Jz.shape[0]
    S = pg.Jz.shape[2]
    Jz = pg.Jz.reshape(2 * N, S)
    K0 = pg.K0.reshape(2 * N, 9)
    # G = J_z - c K0 (B + b_v): the set's part once, each candidate's as one (2N, 9) x (9, S)
    # product; everything per candidate is a product of (2N, .) by small matrices
    G = (Jz - c * (K0 @ tot.b))[None] - c * np.matmul(K0, cand.b)  # (m, 2N, S)
    GC = np.matmul(G, Cinv)
    KZ = np.matmul(K0, tot.z + cand.z)  # (m, 2N, 9)
    e = (s2 * (GC * G).sum(axis=2) + (s2 * c * c) * (KZ * K0).sum(axis=2)).reshape(m, N, 2)
    G2 = G.reshape(m, N, 2, S)
    GC2 = GC.reshape(m, N, 2, S)
    K2 = K0.reshape(N, 2, 9)
    off = s2 * (GC2[:, :, 0] * G2[:, :, 1]).sum(axis=2) + (s2 * c * c) * (
        KZ.reshape(m, N, 2, 9)[:, :, 0] * K2[:, 1]).sum(axis=2)
    a_, c_ = e[..., 0], e[..., 1]
    lam = 0.5 * (a_ + c_) + np.sqrt(0.25 * (a_ - c_) ** 2 + off * off)
    w = np.sqrt(np.maximum(lam, 0.0))  # (m, N) worst-direction sigma
    w[singular] = np.inf
    return w if per_pixel else w.max(axis=1)


def log_det(tot: Totals, blocks: Blocks | None = None) -> np.ndarray:
    """``log det`` of the information (the D-optimal criterion; larger is better), of the set
    or of the set with each candidate added; ``-inf`` where singular."""
    info = tot.info + tot.prior
    info = info[None] if blocks is None else info + blocks.info
    sign, ld = np.linalg.slogdet(info)
    ld = np.where(sign > 0, ld, -np.inf)
    return ld[0] if blocks is None else ld
