"""The board's flex: mrcal's two-parameter ``calobject_warp``.

A printed board glued to a plate is never quite flat. mrcal models the deviation as two
parabolas over the board (``mrcal.c``, the calibration object's points):

    z += warp_x * 4 xr (1 - xr) + warp_y * 4 yr (1 - yr),

with ``xr``, ``yr`` the point's position along the board from 0 to 1 and ``z`` along the
board's normal, in the target's unit: ``warp_x`` is how far the middle of the board stands out
of the plane of its ends along x. camcal applies it in the board's own frame, to the object
points a calibration is given, with the board's extent taken over every view's points (a
detection of part of a board still places its corners on the whole board's parabolas).
"""

from __future__ import annotations

import numpy as np

from camcal._dataclass import dataclass
from camcal.errors import InputError

__all__ = ["BoardWarp", "WARP_NAMES"]

#: The names of the two warp parameters (in ``std``, files and reports).
WARP_NAMES = ("warp_x", "warp_y")


@dataclass(eq=False)  # arrays: no field-wise ==
class BoardWarp:
    """The board's flex in a calibration.

    Attributes
    ----------
    extent : (4,) array
        ``xmin, xmax, ymin, ymax`` of the board in its own frame (target units).
    values : (2,) array
        ``warp_x, warp_y`` (target units).
    free : bool
        Estimated in the current stage (else held at ``values``).
    """

    extent: np.ndarray
    values: np.ndarray
    free: bool = True

    @classmethod
    def of_points(cls, object_points) -> BoardWarp:
        """A flat board (zero warp, free) spanning ``object_points`` (a sequence of ``(n_i, 3)``
        arrays, or None entries).

        Raises
        ------
        InputError
            The target is not a plane ``Z = 0`` (the warp is defined for a flat board).
        """
        X = np.concatenate([p for p in object_points if p is not None])
        if np.ptp(X[:, 2]) > 1e-9 * max(1.0, float(np.ptp(X[:, :2]))) or np.any(X[:, 2] != 0):
            raise InputError("board_warp=True needs a planar target with Z = 0 in its own "
                             "frame (a chessboard, ChArUco, circle grid or AprilGrid); these "
                             "object points are not on Z = 0")
        lo, hi = X[:, :2].min(axis=0), X[:, :2].max(axis=0)
        if np.any(hi - lo <= 0):
            raise InputError("board_warp=True needs a board that spans both of its axes")
        return cls(np.array([lo[0], hi[0], lo[1], hi[1]]), np.zeros(2), True)

    def shape(self, X: np.ndarray) -> np.ndarray:
        """``(M, 2)``: the two parabolas ``4 xr (1 - xr)``, ``4 yr (1 - yr)`` at points ``X``."""
        xmin, xmax, ymin, ymax = self.extent
        xr = (X[:, 0] - xmin) / (xmax - xmin)
        yr = (X[:, 1] - ymin) / (ymax - ymin)
        return np.stack([4.0 * xr * (1.0 - xr), 4.0 * yr * (1.0 - yr)], axis=1)

    def apply(self, X: np.ndarray, values: np.ndarray | None = None) -> np.ndarray:
        """The points ``X`` ``(M, 3)`` on the warped board."""
        w = self.values if values is None else values
        if not np.any(w):
            return X
        out = X.copy()
        out[:, 2] += self.shape(X) @ w
        return out

    def held(self) -> BoardWarp:
        return BoardWarp(self.extent, self.values, False)

    def freed(self) -> BoardWarp:
        return BoardWarp(self.extent, self.values, True)

    def at(self, values: np.ndarray) -> BoardWarp:
        return BoardWarp(self.extent, np.asarray(values, dtype=np.float64), self.free)
