"""Medians without ``numpy.median``'s first-call cost.

``np.median`` imports ``numpy.ma`` the first time it runs (its NaN check asks whether the
result is a masked array), which costs a command-line run 10-15 ms, and it has a large
per-call overhead on the small arrays the calibration stages use. These are the same
statistics from ``np.partition`` / ``np.sort``.
"""

from __future__ import annotations

import numpy as np

__all__ = ["median", "nanmedian"]


def median(a, axis: int | None = None):
    """Median of ``a`` (over all values, or along ``axis``), NaN where a NaN is present, as
    ``np.median``; a float for ``axis=None``. An empty input gives NaN."""
    a = np.asarray(a, dtype=np.float64)
    if axis is None:
        a = a.reshape(-1)
        axis = 0
    axis = axis % a.ndim
    n = a.shape[axis]
    if n == 0:
        shape = a.shape[:axis] + a.shape[axis + 1:]
        out = np.full(shape, np.nan)
        return float(out) if out.ndim == 0 else out
    k = n // 2
    if n % 2:
        m = np.take(np.partition(a, k, axis=axis), k, axis=axis)
    else:
        part = np.partition(a, [k - 1, k], axis=axis)
        m = 0.5 * (np.take(part, k - 1, axis=axis) + np.take(part, k, axis=axis))
    m = np.where(np.isnan(a).any(axis=axis), np.nan, m)
    return float(m) if m.ndim == 0 else m


def nanmedian(a, axis: int = -1) -> np.ndarray:
    """Median along ``axis`` ignoring NaN (NaN where a slice is all NaN), as ``np.nanmedian``
    without its all-NaN warning."""
    a = np.sort(np.asarray(a, dtype=np.float64), axis=axis)  # NaN sort last
    n = np.sum(~np.isnan(a), axis=axis, keepdims=True)
    lo = np.take_along_axis(a, np.maximum((n - 1) // 2, 0), axis=axis)
    hi = np.take_along_axis(a, np.maximum(n // 2, 0) - (n == 0), axis=axis)
    m = np.where(n > 0, 0.5 * (lo + hi), np.nan)
    return np.squeeze(m, axis=axis)
