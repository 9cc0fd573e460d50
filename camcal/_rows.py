"""Row-wise reductions of point arrays ``(..., d)`` with a short last axis (``d`` = 2 or 3).

NumPy reduces a short trailing axis one row at a time (``np.sum(r**2, axis=1)``,
``np.linalg.norm(r, axis=1)``, ``np.all(np.isfinite(r), axis=1)`` on ``(M, 2)`` residuals):
at tens of thousands of points that is 15-20 times slower than the same arithmetic on the
component columns, and it sat on the calibration's hot path several times per solve. These
give the same values bit for bit: the components are added left to right, as NumPy adds so
few elements.

Also :func:`select_rows`, which skips the copy of a boolean selection that keeps every row.
"""

from __future__ import annotations

import numpy as np

__all__ = ["sq_norms", "norms", "finite_rows", "select_rows"]


def sq_norms(a: np.ndarray) -> np.ndarray:
    """``sum(a**2, axis=-1)`` of an ``(..., d)`` array (shape ``(...)``)."""
    a = np.asarray(a, dtype=np.float64)
    d = a.shape[-1]
    if d == 0:
        return np.zeros(a.shape[:-1])
    out = a[..., 0] * a[..., 0]
    for k in range(1, d):
        out += a[..., k] * a[..., k]
    return out


def norms(a: np.ndarray) -> np.ndarray:
    """Euclidean norm of each row of an ``(..., d)`` array (``np.linalg.norm(a, axis=-1)``)."""
    return np.sqrt(sq_norms(a))


def finite_rows(a: np.ndarray) -> np.ndarray:
    """``np.all(np.isfinite(a), axis=-1)`` of an ``(..., d)`` array."""
    a = np.asarray(a)
    d = a.shape[-1]
    if d == 0:
        return np.ones(a.shape[:-1], dtype=bool)
    out = np.isfinite(a[..., 0])
    for k in range(1, d):
        out &= np.isfinite(a[..., k])
    return out


def select_rows(a: np.ndarray, keep: np.ndarray) -> np.ndarray:
    """``a[keep]`` for a boolean ``keep``; ``a`` itself (no copy) when every row is kept."""
    return a if keep.all() else a[keep]
