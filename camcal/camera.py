"""A camera: a lens model, its parameters and the image size.

Pixels follow OpenCV: ``(0, 0)`` is the centre of the top-left pixel, u to the right, v down.
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np

from camcal import models
from camcal._checks import as_matrix, as_points, as_vector
from camcal.errors import InputError
from camcal.geometry import so3
from camcal.geometry.pose import Pose
from camcal.models.base import Model

__all__ = ["Camera", "ProjectionJacobians", "project_camera_frame", "apply_intrinsics"]


def apply_intrinsics(core: np.ndarray, m: np.ndarray) -> np.ndarray:
    """Distorted normalised coordinates ``(..., 2)`` to pixels ``(..., 2)``.

    ``u = fx mx + skew my + cx``, ``v = fy my + cy`` with ``core = (fx, fy, cx, cy, skew)``.
    Integer input gives float pixels (never truncated).
    """
    fx, fy, cx, cy, skew = core[:5]
    uv = np.empty(np.shape(m), dtype=np.result_type(m, core, np.float64))
    uv[..., 0] = fx * m[..., 0] + skew * m[..., 1] + cx
    uv[..., 1] = fy * m[..., 1] + cy
    return uv


def remove_intrinsics(core: np.ndarray, uv: np.ndarray) -> np.ndarray:
    """Pixels ``(..., 2)`` to distorted normalised coordinates ``(..., 2)`` (inverse of K);
    integer pixels give float coordinates."""
    fx, fy, cx, cy, skew = core[:5]
    m = np.empty(np.shape(uv), dtype=np.result_type(uv, core, np.float64))
    m[..., 1] = (uv[..., 1] - cy) / fy
    m[..., 0] = (uv[..., 0] - cx - skew * m[..., 1]) / fx
    return m


# Points are processed in blocks of this many so that the kernels' temporaries stay in cache
# (a loop per block, never per point); 8192 doubles = 64 KiB also stays below glibc's mmap
# threshold, so temporaries do not cost fresh page faults.
_BLOCK = 1 << 13


def _check_params(lens: Model, params) -> np.ndarray:
    params = np.asarray(params, dtype=np.float64).reshape(-1)
    if params.size != lens.n_params:
        raise InputError(
            f"model {lens.name!r} takes {lens.n_params} parameters "
            f"({', '.join(lens.param_names)}), got {params.size}"
        )
    lens.check_dist(params[5:])
    return params


def _trailing(a: np.ndarray, shape: tuple[int, ...]) -> np.ndarray:
    """View component-major storage ``(r, c, n)`` as ``shape + (r, c)`` (no copy)."""
    return np.moveaxis(a.reshape(a.shape[:2] + shape), (0, 1), (-2, -1))


def _intrinsic_rows(out, params: np.ndarray, d_params: np.ndarray, b: np.ndarray) -> None:
    """Write one block's ``d uv / d params`` ``(2, P, m)`` and ``d uv / d p_cam`` into ``b``
    ``(2, 3, m)`` from the lens kernel's output ``out`` (``d uv / d m = [[fx, skew], [0,
    fy]]``)."""
    fx, fy, skew = float(params[0]), float(params[1]), float(params[4])
    mx, my, a, Jd = out[0], out[1], out[4], out[5]  # a: d m / d p_cam; Jd: (2, D, m)
    d_params[0, 0] = mx
    d_params[0, 4] = my
    d_params[1, 1] = my
    if params.size > 5:
        np.multiply(Jd[0], fx, out=d_params[0, 5:])
        if skew != 0.0:
            d_params[0, 5:] += skew * Jd[1]
        np.multiply(Jd[1], fy, out=d_params[1, 5:])
    for k in range(3):
        b0 = b[0, k]
        np.multiply(a[k], fx, out=b0)
        if skew != 0.0:
            b0 += skew * a[3 + k]
        np.multiply(a[3 + k], fy, out=b[1, k])


def _project_flat(lens: Model, params: np.ndarray, P: np.ndarray, pose, jacobian: bool):
    """Kernel shared by every entry point: ``P`` is ``(n, 3)``, ``pose`` None or ``(R, t)``.

    Returns ``uv (n, 2), valid (n,)`` and with ``jacobian`` also the component-major
    derivatives ``d_points (2, 3, n)``, ``d_params (2, P, n)`` and ``d_pose (2, 6, n)`` (None
    without a pose). Component-major storage makes every write a contiguous row; callers hand
    out ``(..., 2, k)`` views of it.
    """
    n = P.shape[0]
    fx, fy, cx, cy, skew = (float(v) for v in params[:5])
    dist = params[5:]
    n_par = params.size
    uv = np.empty((n, 2))
    valid = np.empty(n, dtype=bool)
    d_pose = None
    if jacobian:
        d_points = np.empty((2, 3, n))
        # np.zeros of a large array costs no more than np.empty (the OS hands out zeroed
        # pages), so only the non-zero constants of d uv / d (fx, fy, cx, cy, skew) are written.
        d_params = np.zeros((2, n_par, n))
        d_params[0, 2] = 1.0
        d_params[1, 3] = 1.0
        if pose is not None:
            d_pose = np.empty((2, 6, n))
    if pose is not None:
        R, t = pose
        t_col = np.asarray(t, dtype=np.float64).reshape(3, 1)
        RT = np.ascontiguousarray(R.T)
        if jacobian:
            JlT = np.ascontiguousarray(so3.left_jacobian(so3.matrix_to_rotvec(R)).T)
    for s in range(0, n, _BLOCK):
        sl = slice(s, min(s + _BLOCK, n))
        if pose is None:
            X, Y, Z = P[sl, 0], P[sl, 1], P[sl, 2]
        else:
            # w = R X as one (3, 3) x (3, m) BLAS product; kept for the rotation derivative
            W = np.matmul(R, P[sl].T)
            w0, w1, w2 = W
            X, Y, Z = W + t_col
        out = lens._project_xyz(X, Y, Z, dist, jacobian)
        mx, my = out[0], out[1]
        valid[sl] = out[2]
        u = fx * mx
        if skew != 0.0:
            u += skew * my
        u += cx
        uv[sl, 0] = u
        uv[sl, 1] = fy * my + cy
        if not jacobian:
            continue
        # b = d uv / d p_cam, written straight into its final home
        dest = d_points if pose is None else d_pose
        _intrinsic_rows(out, params, d_params[:, :, sl], dest[:, (0 if pose is None else 3):, sl])
        if pose is None:
            continue
        b = d_pose[:, 3:, sl]  # (2, 3, m): d uv / d p_cam
        # d / d X_world = (d / d p_cam) R: one 3x3 times (3, m) product per row (BLAS)
        np.matmul(RT, b, out=d_points[:, :, sl])
        # d (R X) / d r = -[w]_x J_l, so each row is (w x b)^T J_l
        c = np.empty((2, 3, sl.stop - sl.start))
        np.multiply(w1, b[:, 2], out=c[:, 0])
        c[:, 0] -= w2 * b[:, 1]
        np.multiply(w2, b[:, 0], out=c[:, 1])
        c[:, 1] -= w0 * b[:, 2]
        np.multiply(w0, b[:, 1], out=c[:, 2])
        c[:, 2] -= w1 * b[:, 0]
        np.matmul(JlT, c, out=d_pose[:, :3, sl])
    if not valid.all():
        bad = ~valid
        uv[bad] = np.nan
        if jacobian:
            d_points[:, :, bad] = np.nan
            d_params[:, :, bad] = np.nan
            if d_pose is not None:
                d_pose[:, :, bad] = np.nan
    if not jacobian:
        return uv, valid
    return uv, valid, d_points, d_params, d_pose


def project_camera_frame(
    lens: Model, params: np.ndarray, p_cam: np.ndarray, jacobian: bool = False
):
    """Project camera-frame points to pixels: the kernel that ``Camera`` and the optimiser share.

    Parameters
    ----------
    lens : Model
    params : (P,) array
        Core ``(fx, fy, cx, cy, skew)`` followed by the distortion coefficients.
    p_cam : (..., 3) array
        Points in the camera frame.
    jacobian : bool

    Returns
    -------
    uv : (..., 2) array
        Pixels, NaN outside the model's domain.
    valid : (...,) bool array
    J_p : (..., 2, 3) array, only when ``jacobian``: ``d uv / d p_cam``.
    J_params : (..., 2, P) array, only when ``jacobian``: ``d uv / d params``.

    The Jacobians are views on component-major storage (each ``[..., i, j]`` slice is
    contiguous); use ``np.ascontiguousarray`` where C order matters.

    Raises
    ------
    InputError
        ``params`` of the wrong length for ``lens`` (the message lists the names).
    """
    params = _check_params(lens, params)
    p = np.asarray(p_cam, dtype=np.float64)
    shape = p.shape[:-1]
    out = _project_flat(lens, params, p.reshape(-1, 3), None, jacobian)
    uv, valid = out[0].reshape(shape + (2,)), out[1].reshape(shape)
    if not jacobian:
        return uv, valid
    return uv, valid, _trailing(out[2], shape), _trailing(out[3], shape)


def _check_pose(pose, name: str = "cam_from_world") -> Pose | None:
    if pose is None or isinstance(pose, Pose):
        return pose
    raise InputError(
        f"{name} must be a camcal.Pose, got {type(pose).__name__}; build one with "
        "Pose.from_rvec(rvec, t), Pose.from_matrix(T) or Pose(R, t)"
    )


def _image_size(image_size) -> tuple[int, int]:
    """``(width, height)`` as two positive integers; a non-integral size is an error, never
    silently truncated (a size of 640.7 px is a mistake somewhere upstream)."""
    msg = f"image_size must be (width, height) in whole pixels, got {image_size!r}"
    try:
        vals = list(image_size)
    except TypeError:
        raise InputError(msg) from None
    if len(vals) != 2:
        raise InputError(msg)
    out = []
    for v in vals:
        if isinstance(v, bool | np.bool_) or not isinstance(
            v, int | float | np.integer | np.floating
        ):
            raise InputError(msg)
        if not np.isfinite(v) or float(v) != int(v):
            raise InputError(msg + "; image sizes are whole numbers of pixels")
        out.append(int(v))
    if out[0] <= 0 or out[1] <= 0:
        raise InputError(f"image_size must be positive (width, height), got {image_size!r}")
    return out[0], out[1]


class ProjectionJacobians(NamedTuple):
    """Pixels and their derivatives from :meth:`Camera.project_jacobians`.

    Attributes
    ----------
    uv : (..., 2) pixels
    valid : (...,) bool, False outside the model's domain (those rows are NaN)
    d_points : (..., 2, 3) derivative with respect to the input points (world frame)
    d_params : (..., 2, P) derivative with respect to ``Camera.params``
    d_pose : (..., 2, 6) derivative with respect to the pose ``(rvec, t)``, rotation first;
        zeros when no pose was given

    The derivative arrays are views on component-major storage: ``d_params[..., 0, k]`` is
    contiguous, which suits vectorised consumers; ``np.ascontiguousarray`` gives C order.
    """

    uv: np.ndarray
    valid: np.ndarray
    d_points: np.ndarray
    d_params: np.ndarray
    d_pose: np.ndarray


class Camera:
    """A calibrated (or to-be-calibrated) camera.

    Parameters
    ----------
    model : str or Model
        A name from ``camcal.models.names()``.
    K : (3, 3) array, optional
        ``[[fx, skew, cx], [0, fy, cy], [0, 0, 1]]``. Give either ``K`` (with ``dist``) or
        ``params``.
    dist : (D,) array, optional
        Distortion coefficients in the model's order (OpenCV's for the OpenCV models); zeros
        when omitted.
    params : (P,) array, optional
        ``(fx, fy, cx, cy, skew, *dist)``.
    image_size : (width, height), optional
        Pixels.

    Raises
    ------
    InputError
        Unknown model, wrong parameter count, K not upper-triangular with K[2, 2] = 1,
        non-positive focal length, bad image size.
    """

    def __init__(self, model, K=None, dist=None, params=None, image_size=None):
        self.lens: Model = models.get(model)
        self.model: str = self.lens.name
        if params is not None:
            if K is not None or dist is not None:
                raise InputError("give either params or K (and dist), not both")
            # a copy: the camera must not change when the caller's array does
            p = np.array(as_vector(params, None, "params"), dtype=np.float64, copy=True)
            if p.size != self.lens.n_params:
                raise InputError(
                    f"model {self.model!r} takes {self.lens.n_params} parameters "
                    f"({', '.join(self.lens.param_names)}), got {p.size}"
                )
        else:
            if K is None:
                raise InputError("Camera needs K (3x3) or params")
            K = as_matrix(K, (3, 3), "K")
            lower_ok = np.allclose(K[1, 0], 0) and np.allclose(K[2, :2], 0)
            if not (lower_ok and np.isclose(K[2, 2], 1)):
                raise InputError(
                    "K must be [[fx, skew, cx], [0, fy, cy], [0, 0, 1]]; "
                    "divide by K[2, 2] and check it is upper triangular"
                )
            d = self.lens.default_dist() if dist is None else as_vector(dist, None, "dist")
            if d.size != self.lens.n_dist:
                raise InputError(
                    f"model {self.model!r} takes {self.lens.n_dist} distortion coefficients "
                    f"({', '.join(self.lens.dist_names) or 'none'}), got {d.size}"
                )
            p = np.concatenate([[K[0, 0], K[1, 1], K[0, 2], K[1, 2], K[0, 1]], d])
        if p[0] <= 0 or p[1] <= 0:
            raise InputError(f"focal lengths must be positive, got fx={p[0]}, fy={p[1]}")
        self.params: np.ndarray = p
        self.params.setflags(write=False)
        self.image_size: tuple[int, int] | None = (
            None if image_size is None else _image_size(image_size)
        )

    # --- parameters -------------------------------------------------------------------
    @property
    def param_names(self) -> tuple[str, ...]:
        return self.lens.param_names

    @property
    def K(self) -> np.ndarray:
        """(3, 3) intrinsic matrix ``[[fx, skew, cx], [0, fy, cy], [0, 0, 1]]``."""
        fx, fy, cx, cy, skew = self.params[:5]
        return np.array([[fx, skew, cx], [0.0, fy, cy], [0.0, 0.0, 1.0]])

    @property
    def dist(self) -> np.ndarray:
        """(D,) distortion coefficients in the model's order."""
        return self.params[5:].copy()

    def __getitem__(self, name: str) -> float:
        """A parameter by name: ``cam["k1"]``."""
        try:
            return float(self.params[self.param_names.index(name)])
        except ValueError:
            raise KeyError(
                f"{name!r} is not a parameter of {self.model!r}; "
                f"parameters: {', '.join(self.param_names)}"
            ) from None

    def with_params(self, params) -> Camera:
        """A copy with a new parameter vector."""
        return Camera(self.lens, params=params, image_size=self.image_size)

    def projection_matrix(self, cam_from_world: Pose | None = None) -> np.ndarray:
        """The pinhole part as the lecture's 3x4 ``M = K [R | t]`` (distortion ignored)."""
        pose = Pose.identity() if _check_pose(cam_from_world) is None else cam_from_world
        return self.K @ np.hstack([pose.R, pose.t[:, None]])

    # --- projection -------------------------------------------------------------------
    def project(self, points, cam_from_world: Pose | None = None) -> np.ndarray:
        """Project points to pixels.

        Parameters
        ----------
        points : (..., 3) array
            World points (camera frame when ``cam_from_world`` is None).
        cam_from_world : Pose, optional

        Returns
        -------
        (..., 2) array
            Pixels; NaN for points outside the model's domain (e.g. behind the camera).

        Raises
        ------
        InputError
            Wrong shape or NaN/inf in ``points``.
        """
        X = as_points(points, 3, "points")
        pose = _check_pose(cam_from_world)
        Rt = None if pose is None else (pose.R, pose.t)
        uv, _ = _project_flat(self.lens, self.params, X.reshape(-1, 3), Rt, False)
        return uv.reshape(X.shape[:-1] + (2,))

    def project_jacobians(self, points, cam_from_world: Pose | None = None) -> ProjectionJacobians:
        """Project points and return analytic Jacobians (see :class:`ProjectionJacobians`).

        The pose derivative uses ``d (R(r) X) / d r = -[R X]_x J_l(r)`` with ``J_l`` the left
        Jacobian of SO(3) (Barfoot, *State Estimation for Robotics*, eq. 7.77a), so no per-point
        3x3x3 tensor is formed.

        Parameters
        ----------
        points : (..., 3) array
            World points (camera frame when ``cam_from_world`` is None).
        cam_from_world : Pose, optional

        Raises
        ------
        InputError
            Wrong shape or NaN/inf in ``points``.
        """
        X = as_points(points, 3, "points")
        shape = X.shape[:-1]
        pose = _check_pose(cam_from_world)
        Rt = None if pose is None else (pose.R, pose.t)
        uv, valid, d_points, J_params, d_pose = _project_flat(
            self.lens, self.params, X.reshape(-1, 3), Rt, True
        )
        uv = uv.reshape(shape + (2,))
        valid = valid.reshape(shape)
        d_points = _trailing(d_points, shape)
        J_params = _trailing(J_params, shape)
        d_pose = np.zeros(shape + (2, 6)) if d_pose is None else _trailing(d_pose, shape)
        return ProjectionJacobians(uv, valid, d_points, J_params, d_pose)

    def unproject(self, pixels, return_ok: bool = False):
        """Pixels to unit rays in the camera frame.

        Parameters
        ----------
        pixels : (..., 2) array
        return_ok : bool
            Also return the per-point convergence flag.

        Returns
        -------
        rays : (..., 3) array
            Unit vectors; NaN where the model cannot be inverted at that pixel.
        ok : (...,) bool array, only when ``return_ok``
        """
        uv = as_points(pixels, 2, "pixels")
        m = remove_intrinsics(self.params, uv)
        rays, ok = self.lens.unproject(m, self.params[5:])
        return (rays, ok) if return_ok else rays

    def __repr__(self) -> str:
        vals = ", ".join(f"{n}={v:.6g}" for n, v in zip(self.param_names, self.params, strict=True))
        return f"Camera({self.model!r}, {vals}, image_size={self.image_size})"

    def __eq__(self, other) -> bool:
        return (
            isinstance(other, Camera)
            and other.model == self.model
            and other.image_size == self.image_size
            and np.array_equal(other.params, self.params)
        )

    __hash__ = None  # mutable-looking value object: compare, don't hash

