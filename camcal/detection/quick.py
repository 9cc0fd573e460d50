"""A chessboard's coarse corners, fast: what triage judges every frame by and what a live
picture draws. OpenCV's presence test (``cv2.checkChessboard``, what ``CALIB_CB_FAST_CHECK``
runs) on a copy of at most ``presence_side`` pixels, then, where it passes, the classic quad
search (``cv2.findChessboardCorners``, no flags) on a copy of at most ``quick_side`` pixels,
the first rung of the detection ladder. The corners are not refined to sub-pixel: a frame
worth keeping is detected in full later (:func:`camcal.detection.detect_one`)."""

from __future__ import annotations

import cv2
import numpy as np

from camcal.detection.finders import _to_full, reduce
from camcal.targets import Chessboard

__all__ = ["quick_chessboard"]


def quick_chessboard(grey: np.ndarray, target: Chessboard, quick_side: int = 640,
                     presence_side: int | None = 320) -> tuple[np.ndarray | None, str]:
    """The chessboard's coarse corners in a grey uint8 frame.

    Parameters
    ----------
    grey : (h, w) uint8 array
    target : Chessboard
    quick_side : int
        Longest side of the copy searched, pixels.
    presence_side : int or None
        Longest side of the copy the presence test runs on (None: no presence test).

    Returns
    -------
    corners : (rows * cols, 2) array or None
        In the frame's pixels (OpenCV convention), in the board's point order; None when no
        board was found.
    reason : str
        Why not ("" when found).

    Raises
    ------
    cv2.error
        An image OpenCV's detector rejects.
    """
    size = (target.cols, target.rows)
    if presence_side:
        tiny, _, _ = reduce(grey, presence_side)
        if not cv2.checkChessboard(tiny, size):
            return None, (f"no {size[0]}x{size[1]} chessboard (presence test on a "
                          f"{tiny.shape[1]}x{tiny.shape[0]} copy)")
    small, sx, sy = reduce(grey, quick_side)
    found, corners = cv2.findChessboardCorners(small, size, flags=0)
    if not found:
        return None, (f"no {size[0]}x{size[1]} chessboard found (quick search on a "
                      f"{small.shape[1]}x{small.shape[0]} copy)")
    return _to_full(np.asarray(corners, dtype=np.float64).reshape(-1, 2), sx, sy), ""
