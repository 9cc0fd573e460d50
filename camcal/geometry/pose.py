"""Rigid transforms named destination-from-source (``cam_from_world``).

A :class:`Pose` ``b_from_a`` maps points expressed in frame ``a`` into frame ``b``:
``X_b = R X_a + t``. Composition reads right to left like the names:
``cam_from_world = cam_from_rig @ rig_from_world``.
"""

from __future__ import annotations

import numpy as np

from camcal._checks import as_matrix, as_points, as_vector
from camcal._dataclass import dataclass
from camcal.errors import InputError
from camcal.geometry import so3

__all__ = ["Pose"]


def _frozen(a) -> np.ndarray:
    out = np.array(a, dtype=np.float64, copy=True)
    out.setflags(write=False)
    return out


@dataclass(frozen=True, eq=False)
class Pose:
    """A rigid transform ``X_dst = R X_src + t``.

    Attributes
    ----------
    R : (3, 3) array
        Rotation matrix (orthonormal, det +1).
    t : (3,) array
        Translation, in the units of the points it acts on.
    """

    R: np.ndarray
    t: np.ndarray

    # Make numpy defer to Pose: ``pose @ array`` is then a clean TypeError (use pose.apply)
    # instead of a numpy broadcasting traceback.
    __array_ufunc__ = None

    def __post_init__(self):
        R = as_matrix(self.R, (3, 3), "Pose.R")
        t = as_vector(self.t, 3, "Pose.t")
        with np.errstate(over="ignore", invalid="ignore"):  # huge entries: not a rotation
            bad = abs(np.linalg.det(R) - 1.0) > 1e-6 or not np.allclose(R @ R.T, np.eye(3),
                                                                         atol=1e-6)
        if bad:
            raise InputError(
                "Pose.R is not a rotation matrix (R R^T = I, det R = +1); "
                "orthonormalise it or build the pose with Pose.from_rvec"
            )
        # copies, then frozen: the pose must not change when the caller's arrays do, and a
        # pose handed out must not be changed behind its owner's back
        object.__setattr__(self, "R", _frozen(R))
        object.__setattr__(self, "t", _frozen(t))

    # --- constructors -------------------------------------------------------------------
    @classmethod
    def _trusted(cls, R: np.ndarray, t: np.ndarray) -> Pose:
        """A pose from a rotation known to be orthonormal (e.g. a product of exact exponentials
        inside the optimiser), skipping the validation that costs more than the optimiser's
        whole per-view step. Internal: public constructors always validate."""
        pose = object.__new__(cls)
        object.__setattr__(pose, "R", _frozen(R))
        object.__setattr__(pose, "t", _frozen(np.reshape(t, 3)))
        return pose

    @classmethod
    def _trusted_many(cls, R: np.ndarray, t: np.ndarray) -> list[Pose]:
        """:meth:`_trusted` for a stack ``R (n, 3, 3)``, ``t (n, 3)``: one read-only copy of
        each stack, and each pose holds views of it (read-only as well)."""
        R_all, t_all = _frozen(R), _frozen(np.reshape(t, (-1, 3)))
        out = []
        for Rk, tk in zip(R_all, t_all, strict=True):
            pose = object.__new__(cls)
            object.__setattr__(pose, "R", Rk)
            object.__setattr__(pose, "t", tk)
            out.append(pose)
        return out

    @classmethod
    def identity(cls) -> Pose:
        """The identity transform."""
        return cls._trusted(np.eye(3), np.zeros(3))

    @classmethod
    def from_rvec(cls, rvec, t) -> Pose:
        """Pose from a rotation vector (``cv2.Rodrigues`` convention) and a translation."""
        return cls(so3.rotvec_to_matrix(as_vector(rvec, 3, "rvec")), t)

    @classmethod
    def from_matrix(cls, T) -> Pose:
        """Pose from a 4x4 homogeneous matrix ``[[R, t], [0, 0, 0, 1]]`` or a 3x4 ``[R | t]``."""
        T = np.asarray(T, dtype=np.float64)
        if T.shape not in ((4, 4), (3, 4)):
            raise InputError(f"a pose matrix must be 4x4 or 3x4, got shape {T.shape}")
        return cls(T[:3, :3], T[:3, 3])

    @classmethod
    def from_params(cls, p) -> Pose:
        """Pose from the 6-vector ``(rvec, t)``, rotation first (the optimiser's layout)."""
        p = as_vector(p, 6, "pose parameters")
        return cls.from_rvec(p[:3], p[3:])

    @classmethod
    def from_quaternion(cls, q, t) -> Pose:
        """Pose from a quaternion ``(w, x, y, z)`` (normalised first) and a translation.

        Raises
        ------
        InputError
            A zero (or non-finite) quaternion: it is no rotation.
        """
        return cls(so3.quaternion_to_matrix(as_vector(q, 4, "quaternion")), t)

    # --- views ------------------------------------------------------------------------
    @property
    def rvec(self) -> np.ndarray:
        """(3,) rotation vector, ``cv2.Rodrigues`` convention."""
        return so3.matrix_to_rotvec(self.R)

    @property
    def quaternion(self) -> np.ndarray:
        """(4,) unit quaternion ``(w, x, y, z)``, ``w >= 0``."""
        return so3.matrix_to_quaternion(self.R)

    @property
    def matrix(self) -> np.ndarray:
        """(4, 4) homogeneous matrix."""
        T = np.eye(4)
        T[:3, :3] = self.R
        T[:3, 3] = self.t
        return T

    @property
    def params(self) -> np.ndarray:
        """(6,) vector ``(rvec, t)``, rotation first."""
        return np.concatenate([self.rvec, self.t])

    # --- algebra ----------------------------------------------------------------------
    def __matmul__(self, other: Pose) -> Pose:
        """Composition ``(a_from_b @ b_from_c) = a_from_c``; points go through :meth:`apply`."""
        if not isinstance(other, Pose):
            return NotImplemented
        return Pose(self.R @ other.R, self.R @ other.t + self.t)

    def inverse(self) -> Pose:
        """The inverse transform (``a_from_b`` of ``b_from_a``)."""
        return Pose(self.R.T, -self.R.T @ self.t)

    def apply(self, points) -> np.ndarray:
        """Transform points: ``(..., 3) -> (..., 3)``, ``R X + t``."""
        X = as_points(points, 3, "points")
        return X @ self.R.T + self.t

    def __repr__(self) -> str:
        r = np.array2string(self.rvec, precision=6, separator=", ")
        t = np.array2string(self.t, precision=6, separator=", ")
        return f"Pose(rvec={r}, t={t})"
