"""Symmetric solves and inverses in unit-diagonal scaling: the one place they are done.

A calibration's normal matrix mixes units (1/px^2 for the focal length, 1/coefficient^2 for a
distortion term, radians and metres for poses), so its raw condition number says little and a
direct solve loses digits to the scaling alone. Dividing by ``d d^T`` with ``d = sqrt(diag)``
(Jacobi scaling) gives a correlation-type matrix with unit diagonal, solved or inverted, then
scaled back (Golub & Van Loan, 4th ed., section 3.5.2). When that matrix is singular (a
combination the data do not determine) the fallback is named in the returned ``how``, so that
the statistics built on it can say so instead of falling back silently.
"""

from __future__ import annotations

import numpy as np

__all__ = ["scaled_inverse", "scaled_solve", "EXACT", "PINV", "LSTSQ", "NAN"]

#: ``how`` values: the plain inverse/solve, and the fallbacks.
EXACT, PINV, LSTSQ, NAN = "exact", "pseudo-inverse", "least squares", "nan"

# Beyond this condition number of the scaled matrix an inverse is treated as singular.
_COND = 1e14


def _scale(A: np.ndarray) -> np.ndarray:
    # A diagonal that is not positive - a parameter nothing observes (its row is zero), or a
    # Schur complement of a nearly singular problem that rounding left indefinite (seen on
    # the rational model's half-fits, diagonals of -1e12 beside +1e12) - gets the unit
    # scale: dividing by ~0 overflowed, and the solve is no better defined for it.
    d = np.diag(A)
    return np.sqrt(np.where(d > 0, d, 1.0))


def _outer(d: np.ndarray) -> np.ndarray:
    """``np.outer(d, d)``, the same products without its argument handling."""
    return d[:, None] * d[None, :]


def scaled_inverse(A: np.ndarray, singular: str = "pinv", check_condition: bool = True,
                   factor: float = 1.0) -> tuple[np.ndarray, str]:
    """``A^-1`` of a symmetric positive semi-definite ``(n, n)`` matrix, in unit-diagonal
    scaling.

    Parameters
    ----------
    A : (n, n) array
    singular : "pinv" or "nan"
        What a singular ``A`` gets: the pseudo-inverse (the undetermined directions drop out,
        relative cut-off 1e-12 of the scaled matrix) or NaN everywhere.
    check_condition : bool
        Also treat a scaled condition number above 1e14 as singular (its inverse has no
        correct digit along the weak direction).
    factor : float
        The inverse is returned times ``factor`` (a covariance: ``sigma^2 A^-1``).

    Returns
    -------
    inverse : (n, n) array
    how : str
        :data:`EXACT`, or the fallback taken (:data:`PINV`, :data:`NAN`).
    """
    if A.shape[0] == 0:
        return A.copy(), EXACT
    d = _scale(A)
    C = A / _outer(d)
    try:
        inv = np.linalg.inv(C)
        if np.all(np.isfinite(inv)) and (not check_condition or np.linalg.cond(C) < _COND):
            return (inv if factor == 1.0 else factor * inv) / _outer(d), EXACT
    except np.linalg.LinAlgError:
        pass
    if singular == "nan":
        return np.full_like(A, np.nan), NAN
    pinv = np.linalg.pinv(C, rcond=1e-12, hermitian=True)
    return (pinv if factor == 1.0 else factor * pinv) / _outer(d), PINV


def scaled_solve(A: np.ndarray, b: np.ndarray) -> tuple[np.ndarray, str]:
    """``x`` with ``A x = b`` for a symmetric positive (semi-)definite ``(n, n)`` matrix, in
    unit-diagonal scaling; a singular ``A`` gets the least-squares solution.

    Returns
    -------
    x : (n,) array
    how : str
        :data:`EXACT` or :data:`LSTSQ`.
    """
    if A.shape[0] == 0:
        return np.zeros(0), EXACT
    d = _scale(A)
    try:
        return np.linalg.solve(A / _outer(d), b / d) / d, EXACT
    except np.linalg.LinAlgError:
        return np.linalg.lstsq(A / _outer(d), b / d, rcond=None)[0] / d, LSTSQ
