"""The lens-model interface and registry.

A lens model maps a point in the camera frame to *distorted normalised image coordinates*
``m = (mx, my)``; the intrinsic core then gives the pixel ``u = fx mx + skew my + cx``,
``v = fy my + cy``. Each model is declared once, as a subclass of :class:`Model` decorated with
:func:`register`; the registry, file formats, CLI choices and the contract test all work from it.

Parameter vectors are laid out as the intrinsic core ``(fx, fy, cx, cy, skew)`` followed by the
model's distortion coefficients ``dist_names`` in OpenCV order (see ``docs/conventions.md``).
"""

from __future__ import annotations

from typing import ClassVar

import numpy as np

from camcal.errors import InputError

__all__ = ["CORE_NAMES", "Model", "PerspectiveModel", "register", "get", "names"]

CORE_NAMES: tuple[str, ...] = ("fx", "fy", "cx", "cy", "skew")

_REGISTRY: dict[str, Model] = {}


class Model:
    """A lens model, declared once.

    Subclasses set ``name``, ``dist_names`` (distortion coefficient names, in order) and
    ``groups`` (named subsets usable in ``fix=``), and implement :meth:`project` and
    :meth:`unproject`. Models are stateless: coefficients are passed in.

    Domain rule, the same for every model: a point outside the model's domain (at or behind the
    camera for a perspective model, beyond the model's maximum angle for a fisheye) projects to
    NaN, its ``valid`` flag is False, and its Jacobian rows are NaN.
    """

    name: ClassVar[str] = ""
    dist_names: ClassVar[tuple[str, ...]] = ()
    groups: ClassVar[dict[str, tuple[str, ...]]] = {}
    description: ClassVar[str] = ""

    @property
    def param_names(self) -> tuple[str, ...]:
        """All parameter names: the intrinsic core followed by ``dist_names``."""
        return CORE_NAMES + self.dist_names

    @property
    def n_params(self) -> int:
        return len(CORE_NAMES) + len(self.dist_names)

    @property
    def n_dist(self) -> int:
        return len(self.dist_names)

    def default_dist(self) -> np.ndarray:
        """Distortion coefficients of the undistorted lens (all zero)."""
        return np.zeros(self.n_dist)

    def project(self, p_cam: np.ndarray, dist: np.ndarray, jacobian: bool = False):
        """Camera-frame points to distorted normalised coordinates.

        Parameters
        ----------
        p_cam : (..., 3) array
            Points in the camera frame (x right, y down, z forward).
        dist : (D,) array
            Distortion coefficients, ``D = len(dist_names)``.
        jacobian : bool
            Also return derivatives.

        Returns
        -------
        m : (..., 2) array
            Distorted normalised coordinates; NaN outside the domain.
        valid : (...,) bool array
        J_p : (..., 2, 3) array, only when ``jacobian``
            ``d m / d p_cam``.
        J_d : (..., 2, D) array, only when ``jacobian``
            ``d m / d dist``.
        """
        raise NotImplementedError

    def unproject(self, m: np.ndarray, dist: np.ndarray):
        """Distorted normalised coordinates to unit rays in the camera frame.

        Parameters
        ----------
        m : (..., 2) array
        dist : (D,) array

        Returns
        -------
        rays : (..., 3) array
            Unit direction vectors; NaN where the inversion failed.
        ok : (...,) bool array
            False where the model is not invertible at ``m`` or the solver did not converge.
        """
        raise NotImplementedError

    def __repr__(self) -> str:
        return f"<lens model {self.name!r}: {', '.join(self.param_names)}>"


class PerspectiveModel(Model):
    """A model that distorts the pinhole-normalised point ``(x/z, y/z)``.

    Subclasses implement :meth:`distort` and :meth:`undistort`; projection and unprojection
    follow. The domain is ``z > 0``.
    """

    def distort(self, xy: np.ndarray, dist: np.ndarray, jacobian: bool = False):
        """Ideal normalised coordinates to distorted ones.

        Parameters
        ----------
        xy : (..., 2) array
        dist : (D,) array
        jacobian : bool

        Returns
        -------
        m : (..., 2) array
        J_xy : (..., 2, 2) array, only when ``jacobian``
        J_d : (..., 2, D) array, only when ``jacobian``
        """
        raise NotImplementedError

    def undistort(self, m: np.ndarray, dist: np.ndarray):
        """Distorted normalised coordinates to ideal ones.

        Returns
        -------
        xy : (..., 2) array
            NaN where not converged.
        ok : (...,) bool array
            Per-point convergence flag.
        """
        raise NotImplementedError

    def project(self, p_cam, dist, jacobian=False):
        p = np.asarray(p_cam, dtype=np.float64)
        z = p[..., 2]
        valid = z > 0
        # Points off the domain are computed at z = 1 and then overwritten with NaN, so that
        # no division warning escapes and the rule is applied in one place.
        zs = np.where(valid, z, 1.0)
        inv_z = 1.0 / zs
        xy = p[..., :2] * inv_z[..., None]
        if not jacobian:
            m = self.distort(xy, dist)
            m[~valid] = np.nan
            return m, valid
        m, J_xy, J_d = self.distort(xy, dist, jacobian=True)
        J_p = np.empty(p.shape[:-1] + (2, 3))
        J_p[..., :, 0] = J_xy[..., :, 0] * inv_z[..., None]
        J_p[..., :, 1] = J_xy[..., :, 1] * inv_z[..., None]
        J_p[..., :, 2] = -(J_xy[..., :, 0] * xy[..., 0, None] + J_xy[..., :, 1] * xy[..., 1, None])
        J_p[..., :, 2] *= inv_z[..., None]
        if not np.all(valid):
            m[~valid] = np.nan
            J_p[~valid] = np.nan
            J_d[~valid] = np.nan
        return m, valid, J_p, J_d

    def unproject(self, m, dist):
        xy, ok = self.undistort(m, dist)
        rays = np.concatenate([xy, np.ones(xy.shape[:-1] + (1,))], axis=-1)
        rays /= np.linalg.norm(rays, axis=-1, keepdims=True)
        rays[~ok] = np.nan
        return rays, ok


def register(cls: type[Model]) -> type[Model]:
    """Class decorator: add a model to the registry under ``cls.name``."""
    if not cls.name or cls.name in _REGISTRY:
        raise RuntimeError(f"lens model name {cls.name!r} is empty or already registered")
    _REGISTRY[cls.name] = cls()
    return cls


def names() -> tuple[str, ...]:
    """Names of all registered lens models, in registration order."""
    return tuple(_REGISTRY)


def get(name: str | Model) -> Model:
    """Return the registered model called ``name`` (a model instance passes through).

    Raises
    ------
    InputError
        If no model has that name; the message lists the valid names.
    """
    if isinstance(name, Model):
        return name
    try:
        return _REGISTRY[str(name).lower()]
    except KeyError:
        raise InputError(
            f"unknown lens model {name!r}; valid models are: {', '.join(_REGISTRY)}"
        ) from None
