"""Robust losses for iteratively reweighted least squares (IRLS).

A loss ``rho(s)`` acts on the squared residual norm ``s = |r|^2`` of one observation (a corner's
2-vector in pixels). IRLS minimises ``sum rho(s_i)`` by solving a weighted least-squares problem
with weights ``w_i = rho'(s_i)`` at each iteration (Triggs et al., "Bundle adjustment - a modern
synthesis", 2000, section 3.3; Zhang, "Parameter estimation techniques", 1997, section 8).

The scale ``k`` (pixels) is where the loss departs from the quadratic: residual norms well below
``k`` count as in least squares, those above are down-weighted.
"""

from __future__ import annotations

import numpy as np

from camcal._dataclass import dataclass
from camcal.errors import InputError

__all__ = ["Loss", "Huber", "Cauchy", "get_loss"]


@dataclass(frozen=True)
class Loss:
    """Base class: the quadratic loss ``rho(s) = s`` (ordinary least squares).

    Parameters
    ----------
    scale : float
        The loss scale ``k`` in the residual's units (pixels).
    """

    scale: float = 1.0
    name = "linear"

    def rho(self, s: np.ndarray) -> np.ndarray:
        """Loss of squared norms ``s`` ``(M,)``; equals ``s`` for small ``s``."""
        return np.asarray(s, dtype=np.float64)

    def weight(self, s: np.ndarray) -> np.ndarray:
        """IRLS weights ``rho'(s)`` ``(M,)``, in ``(0, 1]``."""
        return np.ones_like(np.asarray(s, dtype=np.float64))


@dataclass(frozen=True)
class Huber(Loss):
    """Huber's loss: quadratic up to ``|r| = k``, linear beyond.

    ``rho(s) = s`` for ``s <= k^2``, ``2 k sqrt(s) - k^2`` otherwise; ``w = min(1, k / |r|)``
    (Huber, "Robust estimation of a location parameter", 1964).
    """

    name = "huber"

    def rho(self, s):
        s = np.asarray(s, dtype=np.float64)
        k = self.scale
        r = np.sqrt(s)
        return np.where(s <= k * k, s, 2.0 * k * r - k * k)

    def weight(self, s):
        s = np.asarray(s, dtype=np.float64)
        k = self.scale
        with np.errstate(divide="ignore"):
            return np.where(s <= k * k, 1.0, k / np.sqrt(s))


@dataclass(frozen=True)
class Cauchy(Loss):
    """The Cauchy (Lorentzian) loss ``rho(s) = k^2 log(1 + s / k^2)``, ``w = 1 / (1 + s / k^2)``.

    Redescending more strongly than Huber: a gross outlier's influence tends to zero.
    """

    name = "cauchy"

    def rho(self, s):
        k2 = self.scale**2
        return k2 * np.log1p(np.asarray(s, dtype=np.float64) / k2)

    def weight(self, s):
        k2 = self.scale**2
        return 1.0 / (1.0 + np.asarray(s, dtype=np.float64) / k2)


_LOSSES = {"linear": Loss, "huber": Huber, "cauchy": Cauchy}


def get_loss(spec, scale: float | None = None) -> Loss:
    """A loss from a name (``"huber"``, ``"cauchy"``, ``"linear"``), a ``(name, scale)`` pair or a
    :class:`Loss` instance (passes through).

    Raises
    ------
    InputError
        Unknown name or a non-positive scale; the message lists the valid names.
    """
    if isinstance(spec, Loss):
        return spec
    if spec is None:
        return Loss()
    if isinstance(spec, tuple | list) and len(spec) == 2:
        spec, scale = spec
    name = str(spec).lower()
    if name not in _LOSSES:
        raise InputError(
            f"unknown robust loss {spec!r}; valid losses are: {', '.join(_LOSSES)} "
            "(or a (name, scale_px) pair)"
        )
    k = 1.0 if scale is None else float(scale)
    if not (np.isfinite(k) and k > 0):
        raise InputError(f"the robust loss scale must be a positive number of pixels, got {scale}")
    return _LOSSES[name](k)
