"""Calibration targets: board geometry (object points and ids) from spec strings.

See :mod:`camcal.targets.boards` for the grammar and the board frames.
"""

from camcal.targets.boards import (
    ARUCO_DICTIONARIES,
    GRAMMAR,
    AprilGrid,
    Charuco,
    Chessboard,
    CircleGrid,
    Target,
    parse,
)

__all__ = [
    "ARUCO_DICTIONARIES",
    "GRAMMAR",
    "AprilGrid",
    "Charuco",
    "Chessboard",
    "CircleGrid",
    "Target",
    "parse",
]
