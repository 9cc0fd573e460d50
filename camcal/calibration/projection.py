"""Projection uncertainty: where the point seen at a pixel would project after recalibrating.

What is uncertain is not a parameter but a *projection*: a calibration is used to map rays to
pixels, and many parameter combinations give the same map. camcal follows mrcal's reasoning
(``doc/uncertainty.org``): the camera frame itself is only defined through the target poses, so
a point at a pixel is tied to the *boards*, not to the camera. Take the point ``p`` seen at pixel
``u`` at distance ``d`` (``None``: at infinity, a direction), express it in every frame's board
coordinates with the fitted poses, move the poses and intrinsics by a perturbation ``dtheta`` of
the calibration, bring the point back to the camera with the perturbed poses, averaging over the
frames (the mean of the board frames is the reference), and project it with the perturbed
intrinsics:

    p'(dtheta) = T_c' ( (1/F) sum_f T_f' T_f^-1 ) T_c^-1 p,     u' = pi(intrinsics', p').

(For a single camera ``T_c`` is the identity; for a rig, ``T_c = cam_from_rig`` and the frames
are ``rig_from_board``.) Why this reference and not a fixed camera frame: in a fixed camera frame
the intrinsics would absorb the poses' uncertainty in the opposite sense and the projection
would look far more uncertain than it is; with a single frame instead of the mean, the result
would depend on which frame was picked. The mean of the frames is what the data pin down.

The linearisation ``du'/dtheta = [J_z, A_1, ..., A_F]`` meets the covariance of all parameters,
which the Schur structure gives without forming it: with ``S^-1`` the reduced inverse and
``Q = sum_f A_f V_f^-1 W_f^T``,

    cov(u') = (J_z - Q) C (J_z - Q)^T + sigma^2 sum_f A_f V_f^-1 A_f^T,

where ``C = sigma^2 S^-1`` (classical) or the view-robust ``S^-1 (sum_f s_f s_f^T) S^-1 G/(G-1)``
(:mod:`camcal.calibration.uncertainty`). The last term is the frames' own pose noise given the
intrinsics; the view-robust sandwich has no pose scores (they vanish at the optimum), so that term
stays classical in both.
"""

from __future__ import annotations

import numpy as np

from camcal._checks import as_points
from camcal._dataclass import dataclass
from camcal.camera import Camera
from camcal.errors import InputError
from camcal.geometry import so3

__all__ = ["ProjectionModel", "projection_model"]

# Pixels per batch (bounds the (chunk, F, 2, 6) work arrays).
_CHUNK = 512


@dataclass(eq=False)  # arrays: no field-wise ==
class ProjectionModel:
    """What the projection uncertainty of one camera needs (see the module docstring)."""

    camera: Camera
    cam_R: np.ndarray  # (3, 3) cam_from_rig
    cam_t: np.ndarray  # (3,)
    n_frames: int  # F
    intr_cols: np.ndarray  # columns of z holding this camera's intrinsics
    basis: np.ndarray  # (P, S_c) intrinsics basis
    ext_cols: np.ndarray | None  # columns of z of this camera's extrinsics (None: camera 0)
    ext_w: np.ndarray | None  # their rotation coordinates at the solution (for J_l)
    n_shared: int
    C_classical: np.ndarray  # (S, S) sigma^2 S^-1
    C_views: np.ndarray  # (S, S)
    sigma: float
    #: "inf" and "finite" -> (B (9, S), Z (9, 9)): the sums over the frames (frame_sums); all
    #: the frames' poses contribute, so nothing per frame is kept
    sums: dict

    def covariance(self, pixels, distance=None, which: str = "classical") -> np.ndarray:
        """``(..., 2, 2)`` covariance of the recalibrated projection of the point seen at each
        pixel (``distance`` in the target's unit along the ray; None: at infinity); NaN where
        the pixel cannot be unprojected."""
        if which not in ("classical", "views"):
            raise InputError(f"which must be 'classical' or 'views', got {which!r}")
        uv = as_points(pixels, 2, "pixels")
        shape = uv.shape[:-1]
        flat = uv.reshape(-1, 2)
        if distance is not None and not (np.isfinite(distance) and distance > 0):
            raise InputError(f"distance must be a positive number or None, got {distance!r}")
        C = self.C_classical if which == "classical" else self.C_views
        out = np.full((flat.shape[0], 2, 2), np.nan)
        for a in range(0, flat.shape[0], _CHUNK):
            out[a:a + _CHUNK] = self._chunk(flat[a:a + _CHUNK], distance, C)
        return out.reshape(shape + (2, 2))

    def joint_covariance(self, pixels, distance=None, which: str = "classical") -> np.ndarray:
        """``(N, 2, N, 2)`` covariance between the recalibrated projections of ``N`` pixels
        ``(N, 2)`` (the cross-pixel terms :meth:`covariance` leaves out); NaN rows where a pixel
        cannot be unprojected."""
        C = self.C_classical if which == "classical" else self.C_views
        uv = as_points(pixels, 2, "pixels").reshape(-1, 2)
        G, L, Z, ok = self._linearise(uv, distance)
        N = uv.shape[0]
        Gf = G.reshape(2 * N, -1)
        Lf = L.reshape(2 * N, -1)
        cov = Gf @ C @ Gf.T + self.sigma**2 * (Lf @ Z @ Lf.T)
        cov = cov.reshape(N, 2, N, 2)
        cov[~ok] = np.nan
        cov[:, :, ~ok] = np.nan
        return cov

    def joint_factor(self, pixels, distance=None, which: str = "classical") -> np.ndarray:
        """``(N, 2, K)`` factor ``A`` of :meth:`joint_covariance`: ``cov = A A^T`` over the
        ``2 N`` coordinates, with ``K`` the number of shared parameters plus 9 (the frames'
        term), so that sums and projections of joint covariances stay low-rank; NaN rows
        where a pixel cannot be unprojected."""
        if which not in ("classical", "views"):
            raise InputError(f"which must be 'classical' or 'views', got {which!r}")
        C = self.C_classical if which == "classical" else self.C_views
        uv = as_points(pixels, 2, "pixels").reshape(-1, 2)
        G, L, Z, ok = self._linearise(uv, distance)
        A = np.concatenate([G @ _psd_root(C), self.sigma * (L @ _psd_root(Z))], axis=2)
        A[~ok] = np.nan
        return A

    def _chunk(self, uv, distance, C):
        G, L, Z, ok = self._linearise(uv, distance)
        T1 = np.matmul(np.matmul(L, Z), L.transpose(0, 2, 1))
        cov = np.matmul(np.matmul(G, C), G.transpose(0, 2, 1)) + self.sigma**2 * T1
        cov[~ok] = np.nan
        return cov

    def _linearise(self, uv, distance):
        """``(G = J_z - Q (N, 2, S), L (N, 2, 9), Z (9, 9), ok (N,))``: the pose term of the
        module docstring is ``L Z L^T``."""
        cam = self.camera
        rays, ok = cam.unproject(uv, return_ok=True)
        rays = np.where(ok[:, None], rays, [0.0, 0.0, 1.0])
        at_inf = distance is None
        p = rays if at_inf else rays * float(distance)
        jac = cam.project_jacobians(p)
        Jp = np.ascontiguousarray(jac.d_points)  # (N, 2, 3)
        N = p.shape[0]
        S = self.n_shared
        Jz = np.zeros((N, 2, S))
        Jz[:, :, self.intr_cols] = np.ascontiguousarray(jac.d_params) @ self.basis
        Rc, tc = self.cam_R, self.cam_t
        if self.ext_cols is not None:
            # p' = exp(w_c) R_c y + t_c + v_c  =>  dp'/dw_c = -[p - t_c]_x J_l(w_c), dp'/dv_c = I
            q = rays if at_inf else p - tc
            Jw = -np.einsum("nij,njk->nik", Jp, so3.hat(q)) @ so3.left_jacobian(self.ext_w)
            Jz[:, :, self.ext_cols[:3]] += Jw
            if not at_inf:
                Jz[:, :, self.ext_cols[3:]] += Jp
        # frames: T_f' T_f^-1 y = y + w_f x (y - t_f) + v_f in the rig frame, y = T_c^-1 p, so
        # with E0 = [-[y]_x, I] / F and D_f = [[t_f]_x, 0] / F the derivative is
        # A_f = (du/dy) (E0 + D_f) = L [E0; I] - stacked - and every sum over the frames
        # collapses into the per-calibration matrices of _frame_sums: no work per frame and pixel
        JpR = Jp @ Rc  # d u / d y
        F = self.n_frames
        y = rays @ Rc if at_inf else (p - tc) @ Rc
        E = np.zeros((N, 3, 9))
        E[:, :, :3] = -so3.hat(y) / F
        if not at_inf:
            E[:, :, 3:6] = np.eye(3) / F
        E[:, :, 6:] = np.eye(3)
        L = np.matmul(JpR, E)  # (N, 2, 9)
        Bfull, Z = self.sums["inf" if at_inf else "finite"]
        return Jz - L @ Bfull, L, Z, ok

    def sigma_of(self, pixels, distance=None, which: str = "classical") -> np.ndarray:
        """``(..., 2)``: the 1-sigma in the worst direction and the RMS over both axes, px."""
        cov = self.covariance(pixels, distance, which)
        lam = np.linalg.eigvalsh(np.nan_to_num(cov))
        worst = np.sqrt(np.maximum(lam[..., -1], 0.0))
        rms = np.sqrt(np.maximum(0.5 * np.trace(cov, axis1=-2, axis2=-1), 0.0))
        out = np.stack([worst, rms], axis=-1)
        out[~np.all(np.isfinite(cov), axis=(-2, -1))] = np.nan
        return out


def frame_sums(Vinv: np.ndarray, W: np.ndarray, frame_t: np.ndarray, at_inf: bool,
               VW: np.ndarray | None = None):
    """``(B (9, S), Z (9, 9))``: ``B = [sum_f V_f^-1 W_f^T; sum_f D'_f V_f^-1 W_f^T]`` and
    ``Z = [[sum V_f^-1, (sum D'_f V_f^-1)^T], [sum D'_f V_f^-1, sum D'_f V_f^-1 D'_f^T]]``
    with ``D'_f = [[t_f]_x, 0] / F`` the frame-dependent part (zero at infinity).

    Parameters
    ----------
    Vinv : (F, 6, 6) inverse pose blocks, W : (F, S, 6) shared-pose blocks
    frame_t : (F, 3) translations of rig_from_board
    VW : (F, 6, S) array, optional
        ``V_f^-1 W_f^T``, when the caller has it (both sums of a projection model share it).
    """
    F = frame_t.shape[0]
    if VW is None:
        VW = np.matmul(Vinv, W.transpose(0, 2, 1))  # (F, 6, S)
    S = VW.shape[2]
    B = np.zeros((9, S))
    Z = np.zeros((9, 9))
    B[:6] = VW.sum(axis=0)
    Z[:6, :6] = Vinv.sum(axis=0)
    if not at_inf:
        D = np.zeros((F, 3, 6))
        D[:, :, :3] = so3.hat(frame_t) / F
        DV = np.matmul(D, Vinv)  # (F, 3, 6)
        B[6:] = np.einsum("fij,fjs->is", D, VW)
        Z[6:, :6] = DV.sum(axis=0)
        Z[:6, 6:] = Z[6:, :6].T
        Z[6:, 6:] = np.einsum("fij,fkj->ik", DV, D)
    # rows 0-5 of [E0; I] carry 1/F already; B and Z are in those units
    return B, Z


def _psd_root(M: np.ndarray) -> np.ndarray:
    """``R`` with ``R R^T = M`` for a symmetric positive semi-definite ``M`` (negative rounding
    in its eigenvalues clipped to zero)."""
    if M.shape[0] == 0:
        return M.copy()
    lam, V = np.linalg.eigh(0.5 * (M + M.T))
    return V * np.sqrt(np.maximum(lam, 0.0))


def projection_model(summ, c: int, vinv: np.ndarray | None = None) -> ProjectionModel:
    """The :class:`ProjectionModel` of camera ``c`` of a fitted :class:`~camcal.calibration.
    summary.Summary` (``vinv``: the inverse pose blocks, when the caller has them: they are the
    same for every camera of a rig)."""
    sol = summ.sol
    prob = sol.problem
    res = sol.result
    ne = res.normal_equations
    cb = sol.cameras[c]
    unc = summ.unc
    if vinv is None:
        vinv = np.linalg.inv(ne.V)
    VW = np.matmul(vinv, ne.W.transpose(0, 2, 1))
    sums = {"inf": frame_sums(vinv, ne.W, sol.t, True, VW),
            "finite": frame_sums(vinv, ne.W, sol.t, False, VW)}
    intr = np.arange(prob.intr_offsets[c], prob.intr_offsets[c + 1])
    e = prob.ext_offsets[c]
    ext = None if e is None else np.arange(e, e + 6)
    return ProjectionModel(
        camera=Camera(cb.lens, params=cb.params, image_size=cb.image_size),
        cam_R=sol.cam_R[c], cam_t=sol.cam_t[c], n_frames=int(sol.t.shape[0]), intr_cols=intr,
        basis=prob.subs[c].basis, ext_cols=ext,
        ext_w=None if e is None else np.zeros(3),  # coordinates re-based at the solution
        n_shared=prob.n_shared, C_classical=unc.classical, C_views=unc.views, sigma=unc.sigma,
        sums=sums,
    )
