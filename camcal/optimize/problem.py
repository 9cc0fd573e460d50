"""What :func:`camcal.optimize.solve` asks of a problem: :class:`LeastSquaresProblem`.

The solver is written against this interface and nothing else, so every problem states each
hook, even where it has nothing special to say (``block_normal_equations = None``: the generic
per-view assembly; ``feasible`` always True for a model without bounds). Two problems implement
it: one camera's :class:`~camcal.optimize.reprojection.ReprojectionProblem` and a rig's
:class:`~camcal.calibration.problem.RigProblem`.

Ownership: the Jacobian a problem returns with ``reuse=True`` lives in the problem's own storage
until the next such call. :meth:`LeastSquaresProblem.release` hands that storage over: the
problem forgets it (and allocates anew if linearised again), so a solver result that keeps the
array shares it with no one.
"""

from __future__ import annotations

from typing import Protocol, runtime_checkable

import numpy as np

__all__ = ["LeastSquaresProblem"]


@runtime_checkable
class LeastSquaresProblem(Protocol):
    """Residuals of ``M`` observations, each of one view, over shared parameters ``z (S,)`` and
    one pose ``(R (3, 3), t (3,))`` per view (left perturbation ``R <- exp(dw) R``).

    Attributes
    ----------
    n_views, n_shared : int
    view, slot : (M,) int arrays
        Each observation's view and its place in the view's block (in the problem's order).
    n_max : int
        Largest block; ``uniform`` is True when every view has ``n_max`` observations.
    block_normal_equations : callable or None
        ``(r, J, w) -> NormalEquations`` for a problem that knows more sparsity than the
        per-view blocks (a rig's cameras); None for the generic assembly.
    """

    n_views: int
    view: np.ndarray
    slot: np.ndarray
    n_max: int
    uniform: bool
    block_normal_equations: object

    @property
    def n_shared(self) -> int: ...

    def pad(self, a: np.ndarray) -> np.ndarray:
        """Per-observation ``(M, ...)`` to the per-view layout ``(V, n_max, ...)``."""

    def residuals(self, z, R, t) -> tuple[np.ndarray, np.ndarray]:
        """``(r (M, 2), valid (M,))``; NaN rows where invalid."""

    def linearize_local(self, z, R, t, reuse: bool = False):
        """``(r (M, 2), valid (M,), J (M, 2, S + 6))``: shared columns first, then the pose."""

    def feasible(self, z) -> bool:
        """False rejects a step (parameters outside a model's bounds)."""

    def relative_step(self, z, t, dz, dv) -> float:
        """The step's size, tested against ``xtol``."""

    def prior(self, z) -> tuple[np.ndarray, np.ndarray] | None:
        """Residuals ``(R,)`` not tied to any view and their Jacobian ``(R, S)`` in ``z``
        (a splined model's regularisation), added to the cost and the normal equations; None
        where there are none."""

    def view_parts(self) -> list | None:
        """``[(views slice, rows slice, part problem)]`` for a problem the solver linearises
        part by part (never holding the whole Jacobian), each part a problem of those views
        alone with the same ``z``; None: linearised whole."""

    def release(self, J: np.ndarray) -> np.ndarray:
        """``J``, no longer referenced by the problem (see the module docstring)."""
