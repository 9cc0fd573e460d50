"""Medians and set operations on indices without NumPy's first-call cost.

``np.median``, ``np.unique`` and ``np.isin`` import ``numpy.ma`` the first time they run
(they ask whether an array is masked), which costs a command-line run several milliseconds,
and ``np.median`` has a large per-call overhead on the small arrays the calibration stages
use. These give the same values from ``np.partition`` / ``np.sort`` / ``np.bincount``.
"""

from __future__ import annotations

import numpy as np

__all__ = ["median", "small_median", "nanmedian", "unique_indices", "isin_indices"]


def median(a, axis: int | None = None):
    """Median of ``a`` (over all values, or along ``axis``), NaN where a NaN is present, as
    ``np.median``; a float for ``axis=None``. An empty input gives NaN."""
    a = np.asarray(a)
    if not np.issubdtype(a.dtype, np.floating):
        a = a.astype(np.float64)  # floats keep their precision, as in np.median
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


def small_median(a) -> float:
    """:func:`median` of all values of ``a`` by one sort (NaN if any is NaN or none): for the
    few values of a detection's checks, where the partitions and the NaN test per element of
    :func:`median` cost more than sorting them."""
    a = np.asarray(a)
    if a.size == 0:
        return float("nan")
    s = np.sort(a.reshape(-1))  # NaN sort last
    if np.isnan(s[-1]):
        return float("nan")
    k = s.size // 2
    return float(s[k] if s.size % 2 else 0.5 * (s[k - 1] + s[k]))


def nanmedian(a, axis: int = -1) -> np.ndarray:
    """Median along ``axis`` ignoring NaN (NaN where a slice is all NaN), as ``np.nanmedian``
    without its all-NaN warning."""
    a = np.sort(np.asarray(a, dtype=np.float64), axis=axis)  # NaN sort last
    n = np.sum(~np.isnan(a), axis=axis, keepdims=True)
    lo = np.take_along_axis(a, np.maximum((n - 1) // 2, 0), axis=axis)
    hi = np.take_along_axis(a, np.maximum(n // 2, 0) - (n == 0), axis=axis)
    m = np.where(n > 0, 0.5 * (lo + hi), np.nan)
    return np.squeeze(m, axis=axis)


def unique_indices(a) -> np.ndarray:
    """The sorted distinct values of non-negative integers ``a``, as ``np.unique``."""
    a = np.asarray(a, dtype=np.intp).reshape(-1)
    return np.flatnonzero(np.bincount(a)) if a.size else np.zeros(0, dtype=np.intp)


def isin_indices(a, values) -> np.ndarray:
    """``np.isin(a, values)`` for non-negative integers ``a`` and ``values``."""
    a = np.asarray(a, dtype=np.intp)
    v = np.asarray(values, dtype=np.intp).reshape(-1)
    size = int(max(a.max(initial=-1), v.max(initial=-1))) + 1
    mark = np.zeros(size, dtype=bool)
    mark[v] = True
    return mark[a] if a.size else np.zeros(a.shape, dtype=bool)
