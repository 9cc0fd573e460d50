"""What the live picture draws: the board's corners in the frame shown, and how near the board
is to the next suggested pose.

The picture is detected on its own, apart from triage (which judges every frame and keeps
what it keeps whatever the page shows): only the frame about to be shown, the latest one, is
searched, so a slow search lowers the picture's frame rate and never its delay. For a
chessboard the search is triage's first stage - OpenCV's presence test
(``cv2.checkChessboard``) on a copy of at most 320 pixels, then the quick quad search
(``cv2.findChessboardCorners``, no flags) on a copy of at most 640 - about 5-20 ms for a
640x480 frame; the corners are coarse (no sub-pixel refinement), which a picture does not
need. Other targets are detected in full (:func:`camcal.detection.detect_one`: their
detectors already run on bounded copies).

*Near the suggestion.* The suggested pose's corners are the current calibration's projection
of the board at that pose; the board shown is near it when the two sets of corners are: the
distance is the root mean square, over both sets, of each corner's distance to the nearest
corner of the other set, plus the distance between their centroids (the nearest-corner term
alone forgives a board moved by a whole square). It needs no correspondence, so a board
held upside down or seen in part counts as well. :data:`NEAR` (6 % of the image diagonal,
38 px at 640x480) is near enough to say so: at that distance the view adds most of what the
suggestion's view would (its information changes smoothly with the pose).
"""

from __future__ import annotations

import math

import numpy as np

from camcal.detection import detect_one
from camcal.detection.quick import quick_chessboard
from camcal.targets import Chessboard, Target

__all__ = ["NEAR", "corners", "distance_to", "nearness"]

#: A board is near the suggested pose below this fraction of the image diagonal.
NEAR = 0.06
PRESENCE_SIDE = 320
QUICK_SIDE = 640


def corners(grey: np.ndarray, target: Target) -> np.ndarray | None:
    """The board's corners in a grey frame, ``(n, 2)`` pixels (OpenCV convention), or None.

    Parameters
    ----------
    grey : (h, w) uint8 array
    target : Target
    """
    if isinstance(target, Chessboard):
        return _chessboard(grey, target)
    d = detect_one(grey, target)
    return d.pixels if d.ok else None


def _chessboard(grey: np.ndarray, t: Chessboard) -> np.ndarray | None:
    return quick_chessboard(grey, t, QUICK_SIDE, PRESENCE_SIDE)[0]


def distance_to(live: np.ndarray, suggested: np.ndarray) -> float:
    """Distance between the board shown and a suggested pose's corners, pixels.

    Parameters
    ----------
    live : (n, 2) array
        Corners found in the frame.
    suggested : (m, 2) array
        The board's corners at the suggested pose (the calibration's projection).

    Returns
    -------
    float
        RMS nearest-corner distance (both ways) plus the centroids' distance (see the module
        docstring); inf when either set is empty.
    """
    a = np.asarray(live, dtype=np.float64).reshape(-1, 2)
    b = np.asarray(suggested, dtype=np.float64).reshape(-1, 2)
    a, b = a[np.isfinite(a).all(-1)], b[np.isfinite(b).all(-1)]
    if len(a) == 0 or len(b) == 0:
        return math.inf
    d2 = ((a[:, None, :] - b[None, :, :]) ** 2).sum(-1)  # (n, m)
    chamfer = math.sqrt(0.5 * (d2.min(axis=1).mean() + d2.min(axis=0).mean()))
    return chamfer + float(np.hypot(*(a.mean(0) - b.mean(0))))


def nearness(live: np.ndarray | None, suggested: np.ndarray | None,
             image_size: tuple[int, int]) -> dict | None:
    """How near the board shown is to the suggestion, for the page.

    Returns
    -------
    dict or None
        ``{"px": distance, "near": bool, "score": 0..1}`` (score 1 at the pose, 0 at a quarter
        of the image diagonal or farther); None without a board or a suggestion.
    """
    if live is None or suggested is None:
        return None
    d = distance_to(live, suggested)
    if not math.isfinite(d):
        return None
    diag = math.hypot(*image_size)
    return {"px": round(d, 1), "near": bool(d < NEAR * diag),
            "score": round(max(0.0, 1.0 - d / (0.25 * diag)), 3)}
