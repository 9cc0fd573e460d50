"""Is the target spec the board in the images? A check over a set of detections.

A chessboard spec with fewer inner corners than the printed board is still "found" (OpenCV's
detectors return a sub-grid), and calibrates, usually badly and always with the wrong
geometry. Each chessboard :class:`~camcal.detection.Detection` records the sides beyond which the
pattern goes on (``Detection.continues``); :func:`check_board_size` decides from them whether
the images show a larger board and which size fits them, by detecting again with the larger
sizes on a few of the images.
"""

from __future__ import annotations

import os
from typing import NamedTuple

from camcal.detection.detection import Detection
from camcal.errors import InputError
from camcal.targets import Chessboard, parse

__all__ = ["BoardSizeCheck", "check_board_size"]


class BoardSizeCheck(NamedTuple):
    """The verdict of :func:`check_board_size`.

    Attributes
    ----------
    n_found : int
        Detections that found the target.
    n_larger : int
        Of those, the ones where the pattern continues beyond the detected corners.
    n_ambiguous : int
        Of those, the ones flagged ambiguous (a board that looks the same after a half turn).
    larger : bool
        Most found detections show a board larger than the spec: calibrating with this spec
        would be wrong.
    fits : str or None
        Spec string of the board size that fits the images (found again in most of the images
        tried, and no larger there), None if none could be confirmed.
    message : str
        What to tell the user (empty when the spec is fine).
    """

    n_found: int
    n_larger: int
    n_ambiguous: int
    larger: bool
    fits: str | None
    message: str


def _candidates(t: Chessboard, dets) -> list[tuple[int, int]]:
    """Larger sizes to try, smallest first, growing only along the axes seen to continue."""
    grow_x = any(s in d.continues for d in dets for s in ("-x", "+x"))
    grow_y = any(s in d.continues for d in dets for s in ("-y", "+y"))
    xs = range(0, 4) if grow_x else (0,)
    ys = range(0, 4) if grow_y else (0,)
    out = [(t.cols + a, t.rows + b) for a in xs for b in ys if a or b]
    return sorted(out, key=lambda s: (s[0] * s[1], s))


def check_board_size(detections, images=None, workers: int | None = None,
                     max_images: int = 5) -> BoardSizeCheck:
    """Whether most detections show a chessboard larger than the spec, and which size fits.

    Parameters
    ----------
    detections : sequence of Detection
        All of the same target (as from :func:`camcal.detect`).
    images : sequence, optional
        The images the detections came from (paths or arrays, in the same order); by default
        the detections' sources are read again where they are paths.
    workers : int, optional
        For the re-detection (see :func:`camcal.detect`).
    max_images : int
        Images re-detected per candidate size (the flagged ones first).

    Returns
    -------
    BoardSizeCheck

    Raises
    ------
    InputError
        Not a list of Detections of one target, or ``images`` of another length.
    """
    from camcal.detection.pipeline import detect

    dets = list(detections)
    if not all(isinstance(d, Detection) for d in dets):
        raise InputError("check_board_size needs a list of Detection objects (from camcal.detect)")
    specs = {d.target for d in dets}
    if len(specs) > 1:
        raise InputError(f"detections of several targets ({sorted(specs)}) cannot be checked "
                         "together")
    if images is not None:
        images = list(images)
        if len(images) != len(dets):
            raise InputError(f"images has {len(images)} entries but there are {len(dets)} "
                             "detections; pass the images in the order they were detected")
    found = [k for k, d in enumerate(dets) if d.ok]
    larger = [k for k in found if dets[k].continues]
    n_amb = sum(dets[k].ambiguous for k in found)
    if not dets or not specs:
        return BoardSizeCheck(0, 0, 0, False, None, "")
    t = parse(specs.pop())
    is_larger = bool(found) and 2 * len(larger) > len(found)
    if not isinstance(t, Chessboard) or not is_larger:
        return BoardSizeCheck(len(found), len(larger), n_amb, False, None, "")
    # Re-detect with larger sizes on a few of the flagged images.
    pick = larger[:max_images]
    srcs = []
    for k in pick:
        if images is not None:
            srcs.append(images[k])
        elif isinstance(dets[k].source, str) and os.path.isfile(dets[k].source):
            srcs.append(dets[k].source)
    fits = None
    if srcs:
        for cols, rows in _candidates(t, [dets[k] for k in larger]):
            cand = parse(f"chessboard:{cols}x{rows}:{t.square!r}")
            again = detect(srcs, cand, workers=workers)
            good = [d for d in again if d.ok and not d.continues]
            if 2 * len(good) > len(again):
                fits = cand.spec
                break
    sides = sorted({s for k in larger for s in dets[k].continues})
    msg = (f"the board in the images is larger than {t.spec}: in {len(larger)} of {len(found)} "
           f"images where it was found the chessboard pattern continues beyond the "
           f"{t.cols}x{t.rows} inner corners (sides {', '.join(sides)} of the board frame)")
    if fits is not None:
        fc = parse(fits)
        msg += (f"; the images show a {fc.cols}x{fc.rows} board: use --target {fits} "
                f"(inner corners, not squares)")
    else:
        msg += "; count the board's inner corners (not its squares) and fix the target spec"
    return BoardSizeCheck(len(found), len(larger), n_amb, True, fits, msg)
