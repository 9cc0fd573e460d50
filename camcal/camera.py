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
    """
    fx, fy, cx, cy, skew = core[:5]
    uv = np.empty_like(m)
    uv[..., 0] = fx * m[..., 0] + skew * m[..., 1] + cx
    uv[..., 1] = fy * m[..., 1] + cy
    return uv


def remove_intrinsics(core: np.ndarray, uv: np.ndarray) -> np.ndarray:
    """Pixels ``(..., 2)`` to distorted normalised coordinates ``(..., 2)`` (inverse of K)."""
    fx, fy, cx, cy, skew = core[:5]
    m = np.empty_like(uv)
    m[..., 1] = (uv[..., 1] - cy) / fy
    m[..., 0] = (uv[..., 0] - cx - skew * m[..., 1]) / fx
    return m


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

    Raises
    ------
    InputError
        ``params`` of the wrong length for ``lens`` (the message lists the names).
    """
    params = np.asarray(params, dtype=np.float64).reshape(-1)
    if params.size != lens.n_params:
        raise InputError(
            f"model {lens.name!r} takes {lens.n_params} parameters "
            f"({', '.join(lens.param_names)}), got {params.size}"
        )
    p = np.asarray(p_cam, dtype=np.float64)
    shape = p.shape[:-1]
    fx, fy, cx, cy, skew = (float(v) for v in params[:5])
    dist = lens.check_dist(params[5:])
    # Separate component arrays: every elementwise operation then runs on contiguous memory.
    X, Y, Z = (p[..., i].reshape(-1) for i in range(3))
    out = lens._project_xyz(X, Y, Z, dist, jacobian)
    mx, my, valid, all_valid = out[:4]
    uv = np.empty(shape + (2,))
    flat = uv.reshape(-1, 2)
    u = fx * mx
    if skew != 0.0:
        u += skew * my
    u += cx
    flat[:, 0] = u
    flat[:, 1] = fy * my + cy
    bad = None if all_valid else ~valid
    if bad is not None:
        flat[bad] = np.nan
    valid = valid.reshape(shape)
    if not jacobian:
        return uv, valid
    a00, a01, a02, a10, a11, a12 = out[4]
    Jd = out[5]
    n = X.size
    J_params = np.zeros(shape + (2, params.size))
    Jq = J_params.reshape(n, 2, params.size)
    Jq[:, 0, 0] = mx
    Jq[:, 0, 2] = 1.0
    Jq[:, 0, 4] = my
    Jq[:, 1, 1] = my
    Jq[:, 1, 3] = 1.0
    # d uv / d m = [[fx, skew], [0, fy]]
    if params.size > 5:
        Jq[:, 0, 5:] = Jd[:, 0, :] * fx
        if skew != 0.0:
            Jq[:, 0, 5:] += Jd[:, 1, :] * skew
        Jq[:, 1, 5:] = Jd[:, 1, :] * fy
    J_p = np.empty(shape + (2, 3))
    Jr = J_p.reshape(n, 2, 3)
    if skew != 0.0:
        Jr[:, 0, 0] = fx * a00 + skew * a10
        Jr[:, 0, 1] = fx * a01 + skew * a11
        Jr[:, 0, 2] = fx * a02 + skew * a12
    else:
        Jr[:, 0, 0] = fx * a00
        Jr[:, 0, 1] = fx * a01
        Jr[:, 0, 2] = fx * a02
    Jr[:, 1, 0] = fy * a10
    Jr[:, 1, 1] = fy * a11
    Jr[:, 1, 2] = fy * a12
    if bad is not None:
        Jq[bad] = np.nan
        Jr[bad] = np.nan
    return uv, valid, J_p, J_params


def _check_pose(pose, name: str = "cam_from_world") -> Pose | None:
    if pose is None or isinstance(pose, Pose):
        return pose
    raise InputError(
        f"{name} must be a camcal.Pose, got {type(pose).__name__}; build one with "
        "Pose.from_rvec(rvec, t), Pose.from_matrix(T) or Pose(R, t)"
    )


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
            p = as_vector(params, None, "params")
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
        if image_size is not None:
            try:
                w, h = (int(s) for s in image_size)
            except (TypeError, ValueError):
                raise InputError(
                    f"image_size must be (width, height), got {image_size!r}"
                ) from None
            if w <= 0 or h <= 0:
                raise InputError(f"image_size must be positive (width, height), got {image_size!r}")
            image_size = (w, h)
        self.image_size: tuple[int, int] | None = image_size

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
        if _check_pose(cam_from_world) is not None:
            X = X @ cam_from_world.R.T + cam_from_world.t
        uv, _ = project_camera_frame(self.lens, self.params, X)
        return uv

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
        if _check_pose(cam_from_world) is None:
            uv, valid, J_p, J_params = project_camera_frame(self.lens, self.params, X, True)
            return ProjectionJacobians(uv, valid, J_p, J_params, np.zeros(shape + (2, 6)))
        R, t = cam_from_world.R, cam_from_world.t
        w = X.reshape(-1, 3) @ R.T  # R X, the rotated point before translation
        Xc = (w + t).reshape(shape + (3,))
        uv, valid, J_p, J_params = project_camera_frame(self.lens, self.params, Xc, True)
        Jf = J_p.reshape(-1, 2, 3)
        d_points = (Jf.reshape(-1, 3) @ R).reshape(shape + (2, 3))
        d_pose = np.empty(shape + (2, 6))
        Df = d_pose.reshape(-1, 2, 6)
        Df[:, :, 3:] = Jf
        Jl = so3.left_jacobian(cam_from_world.rvec)
        w0, w1, w2 = w[:, 0], w[:, 1], w[:, 2]
        for row in (0, 1):
            j0, j1, j2 = Jf[:, row, 0], Jf[:, row, 1], Jf[:, row, 2]
            # a^T (-[w]_x) = (w x a)^T, then times J_l
            c = np.empty((w.shape[0], 3))
            c[:, 0] = w1 * j2 - w2 * j1
            c[:, 1] = w2 * j0 - w0 * j2
            c[:, 2] = w0 * j1 - w1 * j0
            Df[:, row, :3] = c @ Jl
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

