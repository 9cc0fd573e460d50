"""Input validation shared by the public entry points (shapes, finiteness)."""

from __future__ import annotations

import numpy as np

from camcal.errors import InputError


def as_points(a, dim: int, name: str, allow_nan: bool = False) -> np.ndarray:
    """Return ``a`` as a float64 array of shape ``(..., dim)``.

    Raises
    ------
    InputError
        If ``a`` is not numeric, its last axis is not ``dim`` long, or it holds NaN/inf
        (unless ``allow_nan``).
    """
    try:
        arr = np.asarray(a, dtype=np.float64)
    except (TypeError, ValueError) as exc:
        raise InputError(f"{name} must be a numeric array of shape (..., {dim}): {exc}") from None
    if arr.ndim == 0 or arr.shape[-1] != dim:
        raise InputError(
            f"{name} must have shape (..., {dim}) (one {dim}-vector per row), got shape {arr.shape}"
        )
    # A finite sum proves every entry finite (NaN and inf propagate) at a fraction of the cost
    # of isfinite(); only a non-finite sum (or an overflowing one) needs the exact check.
    if not allow_nan and not np.isfinite(np.sum(arr)):
        bad = int(np.count_nonzero(~np.isfinite(arr).all(axis=-1)))
        if bad:
            raise InputError(
                f"{name} holds NaN or inf in {bad} point(s); remove or fix them first"
            )
    return arr


def as_vector(a, n: int | None, name: str) -> np.ndarray:
    """Return ``a`` as a finite float64 vector, of length ``n`` when given."""
    try:
        arr = np.asarray(a, dtype=np.float64).reshape(-1)
    except (TypeError, ValueError) as exc:
        raise InputError(f"{name} must be a numeric vector: {exc}") from None
    if n is not None and arr.size != n:
        raise InputError(f"{name} must have {n} elements, got {arr.size}")
    if not np.all(np.isfinite(arr)):
        raise InputError(f"{name} holds NaN or inf: {arr}")
    return arr


def as_matrix(a, shape: tuple[int, int], name: str) -> np.ndarray:
    """Return ``a`` as a finite float64 matrix of the given shape."""
    try:
        arr = np.asarray(a, dtype=np.float64)
    except (TypeError, ValueError) as exc:
        raise InputError(f"{name} must be a numeric {shape[0]}x{shape[1]} matrix: {exc}") from None
    if arr.shape != shape:
        raise InputError(f"{name} must have shape {shape}, got {arr.shape}")
    if not np.all(np.isfinite(arr)):
        raise InputError(f"{name} holds NaN or inf")
    return arr


def as_view(object_points, image_points, i: int) -> tuple[np.ndarray, np.ndarray]:
    """Validate view ``i`` of a calibration: board points ``(n, 3)`` (or ``(n, 2)`` on the plane
    z = 0) and their pixels ``(n, 2)``; returns them as ``(n, 3)`` and ``(n, 2)`` float arrays.

    Raises
    ------
    InputError
        Wrong shapes, NaN/inf, or different point counts (the message names the view).
    """
    X = np.asarray(object_points, dtype=np.float64)
    if X.ndim >= 2 and X.shape[-1] == 2:
        X = np.concatenate([X, np.zeros(X.shape[:-1] + (1,))], axis=-1)
    X = as_points(X, 3, f"object_points[{i}]").reshape(-1, 3)
    uv = as_points(image_points, 2, f"image_points[{i}]").reshape(-1, 2)
    if X.shape[0] != uv.shape[0]:
        raise InputError(
            f"image_points[{i}] has {uv.shape[0]} points but object_points[{i}] has {X.shape[0]}"
        )
    return X, uv
