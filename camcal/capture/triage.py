"""Triage of a capture at video speed: every frame judged, the useful few detected in full.

Each frame goes through cheap stages first, and only a frame that could be kept pays for the
full detection (the ladder of :mod:`camcal.detection.finders` and its sub-pixel refinement):

1. **No board** (in parallel, ``workers`` threads): for a chessboard, OpenCV's presence test
   (``cv2.checkChessboard``, what ``CALIB_CB_FAST_CHECK`` runs) on a copy of at most
   ``presence_side`` (320) pixels, then, where it passes, the classic quad search on a copy
   of at most ``quick_side`` (640) pixels, the first rung of the detection ladder; a frame
   where either finds nothing is rejected. The full ladder spends about 0.2 s on an empty
   640x480 frame in its slower searches; the presence test alone took half the time of the
   quick search on cluttered frames without a board (and passed every sharp board of the
   bench's renders, 450 of 450, where the quick search on the 320 px copy found 444). Other
   targets (ChArUco, AprilGrid, circle grids) are detected in full here: their detectors
   already run on bounded copies.
2. **Blurred** (in parallel): the edge width of the board found, measured across its edges
   from the coarse corners at full resolution (:mod:`camcal.capture.blur`); a frame whose
   motion blur beyond the sharpest board of the capture exceeds ``max_blur`` pixels is
   rejected.
3. **Duplicate** (in frame order): a board whose corners lie within ``min_move`` pixels
   (root mean square over the corners, for the best of the grid's symmetric orderings) of a
   frame already kept is nearly the same pose, as in the long stretches where a hand holds
   the board still; rejected, naming the kept frame.
4. **Kept**: detected in full (:func:`camcal.detection.detect_one`, so the detection is exactly
   the one ``camcal.detect`` gives for that frame as an array).

Every rejection carries its reason. Stages 3-4 depend on the frames kept before, so they run
in frame order in the calling thread while the workers go on with the next frames; the
result is the same for any number of workers. A frame is dropped once it is judged.
"""

from __future__ import annotations

import math
import os
import time
from collections.abc import Callable, Iterator
from dataclasses import field
from typing import NamedTuple

import cv2
import numpy as np

from camcal._dataclass import dataclass
from camcal.capture.blur import (
    BASE_PX,
    MAX_BLUR_PX,
    blur_beyond,
    board_edge_width,
    directional_widths,
    grid_edges,
    object_edges,
)
from camcal.detection.detection import Detection
from camcal.detection.finders import FinderOptions
from camcal.detection.images import as_detection_image
from camcal.detection.quick import quick_chessboard
from camcal.detection.single import detect_one
from camcal.errors import InputError
from camcal.frames._stream import ordered_map
from camcal.frames.sources import Frame, FrameSource, open_source
from camcal.targets import Charuco, Chessboard, parse

__all__ = [
    "KEPT",
    "NO_BOARD",
    "BLURRED",
    "DUPLICATE",
    "UNREADABLE",
    "RigTriageResult",
    "TriageOptions",
    "TriageResult",
    "TriageStats",
    "Verdict",
    "triage",
    "triage_rig",
    "triage_stream",
]

KEPT, NO_BOARD, BLURRED, DUPLICATE, UNREADABLE = (
    "kept", "no board", "blurred", "duplicate", "unreadable")


class TriageOptions:
    """What triage keeps.

    Attributes
    ----------
    max_blur : float
        Largest motion blur of a kept frame, pixels (default
        :data:`camcal.capture.blur.MAX_BLUR_PX`, 3 px).
    min_move : float or None
        Smallest root-mean-square corner displacement from every kept frame for a frame to be
        kept, pixels; default 5 % of the image diagonal (40 px at 640x480, 110 px at
        1920x1080).
    quick_side : int
        Long side of the copy the quick chessboard search runs on, pixels (default 640, the
        first rung of the detection ladder).
    presence_side : int or None
        Long side of the copy OpenCV's chessboard presence test (``cv2.checkChessboard``,
        what ``CALIB_CB_FAST_CHECK`` runs) sees before the quick search, pixels (default 320;
        None: no presence test).
    finder : FinderOptions, optional
        Options of the full detection of kept frames.
    """

    def __init__(self, max_blur: float = MAX_BLUR_PX, min_move: float | None = None,
                 quick_side: int = 640, presence_side: int | None = 320,
                 finder: FinderOptions | None = None):
        for name, v in (("max_blur", max_blur), ("min_move", min_move)):
            if v is not None and not (isinstance(v, int | float) and math.isfinite(v)
                                      and v >= 0):
                raise InputError(f"{name} must be a non-negative number of pixels, got {v!r}")
        if isinstance(quick_side, bool) or not isinstance(quick_side, int) or quick_side < 64:
            raise InputError(f"quick_side must be an integer of at least 64 pixels, got "
                             f"{quick_side!r}")
        self.max_blur = float(max_blur)
        self.min_move = None if min_move is None else float(min_move)
        if presence_side is not None and (isinstance(presence_side, bool) or not isinstance(
                presence_side, int) or presence_side < 64):
            raise InputError(f"presence_side must be None or an integer of at least 64 "
                             f"pixels, got {presence_side!r}")
        self.quick_side = quick_side
        self.presence_side = presence_side
        self.finder = finder


class Verdict(NamedTuple):
    """What triage decided about one frame.

    Attributes
    ----------
    number : int
        Frame number (the index of an image in its list).
    source : str or int
        The frame's address (``"capture.mp4#12"``), image path, or array index.
    status : str
        ``"kept"``, ``"no board"``, ``"blurred"``, ``"duplicate"`` or ``"unreadable"``.
    reason : str
        Why it was rejected (empty when kept).
    edge_width : float
        Edge width of the board, pixels (NaN without a board).
    blur : float
        Motion blur beyond the sharpest board so far, pixels (NaN without a board).
    duplicate_of : str or int or None
        The kept frame a duplicate repeats.
    detection : Detection or None
        The full detection of a kept frame (None otherwise).
    timestamp : float or None
        Presentation time, seconds (None for images).
    """

    number: int
    source: str | int
    status: str
    reason: str = ""
    edge_width: float = float("nan")
    blur: float = float("nan")
    duplicate_of: str | int | None = None
    detection: Detection | None = None
    timestamp: float | None = None

    @property
    def kept(self) -> bool:
        return self.status == KEPT


@dataclass(eq=False)
class TriageStats:
    """Counts and speed so far (what the progress line shows).

    Attributes
    ----------
    frames : int
        Frames judged.
    boards : int
        Frames where a board was found (kept, blurred or duplicate).
    kept : int
    rejected : dict
        Status -> count of rejected frames.
    seconds : float
        Wall-clock time since the start.
    total : int
        Frames the source announces (0 when unknown).
    """

    frames: int = 0
    boards: int = 0
    kept: int = 0
    rejected: dict = field(default_factory=dict)
    seconds: float = 0.0
    total: int = 0

    @property
    def fps(self) -> float:
        """Frames judged per second of wall-clock time."""
        return self.frames / self.seconds if self.seconds > 0 else 0.0

    def line(self) -> str:
        """One line for a terminal: ``"1200 frames, 143 fps; 310 boards, 24 kept"``."""
        return (f"{self.frames} frames, {self.fps:.0f} fps; {self.boards} boards, "
                f"{self.kept} kept")


class TriageResult(NamedTuple):
    """Everything :func:`triage` found.

    Attributes
    ----------
    detections : list of Detection
        The kept frames' detections, in frame order (what ``camcal.calibrate`` takes).
    verdicts : list of Verdict
        One per frame judged, in frame order (kept ones carry their detection).
    stats : TriageStats
    image_size : (width, height) or None
        Of the kept frames (None when none was kept).
    """

    detections: list
    verdicts: list
    stats: TriageStats
    image_size: tuple[int, int] | None


class _Quick(NamedTuple):
    """A frame after the parallel stages (1-2): the frame itself is kept only when the board
    could be kept (it is needed for the full detection)."""

    frame: Frame
    status: str
    reason: str = ""
    corners: np.ndarray | None = None  # (n, 2) coarse corners, or refined points
    ids: np.ndarray | None = None  # point ids of ``corners`` (None: the whole grid, in order)
    width: float = float("nan")
    detection: Detection | None = None  # when stage 1 detected in full (not chessboards)


def _quick(frame: Frame, t, opt: TriageOptions, bit_depth) -> _Quick:
    if frame.image is None:
        return _Quick(frame, UNREADABLE, frame.reason or "unreadable")
    img, reason = as_detection_image(frame.image, bit_depth)
    if img is None:
        return _Quick(frame, UNREADABLE, reason)
    try:
        if isinstance(t, Chessboard):
            return _quick_chessboard(frame, img, t, opt)
        return _quick_other(frame, img, t, opt, bit_depth)
    except cv2.error as exc:
        return _Quick(frame, NO_BOARD, "OpenCV error while detecting: "
                      + str(exc).strip().splitlines()[-1])


def _quick_chessboard(frame, img, t: Chessboard, opt: TriageOptions) -> _Quick:
    coarse, reason = quick_chessboard(img.u8, t, opt.quick_side, opt.presence_side)
    if coarse is None:
        return _Quick(frame, NO_BOARD, reason)
    width, _ = board_edge_width(img.u8, coarse, grid_edges(t.rows, t.cols))
    return _Quick(frame, KEPT, corners=coarse, width=width)


def _quick_other(frame, img, t, opt: TriageOptions, bit_depth) -> _Quick:
    d = detect_one(frame.image, t, frame.source, opt.finder, bit_depth=bit_depth)
    d.frame = frame.frame
    if not d.ok:
        return _Quick(frame, NO_BOARD, d.reason)
    if isinstance(t, Charuco):
        width, _ = board_edge_width(img.u8, d.pixels, object_edges(d.object_points, t.square))
    else:
        width = directional_widths(img.u8, d.pixels)
    return _Quick(frame, KEPT, corners=d.pixels, ids=d.ids, width=width, detection=d)


class _Judge:
    """Stages 3-4 (module docstring), in frame order."""

    def __init__(self, t, opt: TriageOptions, bit_depth, stats: TriageStats):
        self.t, self.opt, self.bit_depth, self.stats = t, opt, bit_depth, stats
        self.base = BASE_PX
        self.kept_corners: list[np.ndarray] = []  # (n, 2) each
        self.kept_ids: list[np.ndarray | None] = []
        self.kept_sources: list = []
        self.orders = _orderings(t) if isinstance(t, Chessboard) else None

    def __call__(self, q: _Quick) -> Verdict:
        f = q.frame
        out = self._judge(q)
        s = self.stats
        s.frames += 1
        if out.status in (KEPT, BLURRED, DUPLICATE):
            s.boards += 1
        if out.status == KEPT:
            s.kept += 1
        else:
            s.rejected[out.status] = s.rejected.get(out.status, 0) + 1
        return out._replace(timestamp=f.timestamp)

    def _judge(self, q: _Quick) -> Verdict:
        f = q.frame
        if q.status != KEPT:
            return Verdict(f.number, f.source, q.status, q.reason)
        rejected, blur = self.blurred(q)
        if rejected is not None:
            return rejected
        rejected = self.repeated(q, blur)
        if rejected is not None:
            return rejected
        d = q.detection
        if d is None:
            d = detect_one(f.image, self.t, f.source, self.opt.finder, bit_depth=self.bit_depth)
            d.frame = f.frame
        if not d.ok:
            return Verdict(f.number, f.source, NO_BOARD, d.reason, q.width, blur)
        self.remember(q)
        return Verdict(f.number, f.source, KEPT, "", q.width, blur, None, d)

    def blurred(self, q: _Quick) -> tuple[Verdict | None, float]:
        """The board's motion blur beyond the sharpest board so far (which ``q`` may become),
        and the verdict that rejects it when it exceeds ``max_blur`` (else None)."""
        f, w = q.frame, q.width
        if not math.isfinite(w):
            return None, float("nan")
        self.base = min(self.base, w)
        blur = blur_beyond(w, self.base)
        if blur <= self.opt.max_blur:
            return None, blur
        return Verdict(f.number, f.source, BLURRED,
                       f"motion blur {blur:.1f} px (edges {w:.1f} px wide, the sharpest board "
                       f"{self.base:.1f} px; the limit is {self.opt.max_blur:g} px)", w,
                       blur), blur

    def repeated(self, q: _Quick, blur: float) -> Verdict | None:
        """The verdict that rejects ``q`` as nearly the pose of a kept frame, or None."""
        f = q.frame
        min_move = self.opt.min_move
        if min_move is None:
            min_move = 0.05 * math.hypot(f.image.shape[1], f.image.shape[0])
        near, dist = self._nearest(q)
        if near is None or dist >= min_move:
            return None
        kept = self.kept_sources[near]
        return Verdict(f.number, f.source, DUPLICATE,
                       f"nearly the pose of kept frame {_name(kept)} (corners {dist:.1f} px "
                       f"away; a new view moves them {min_move:.0f} px)", q.width, blur, kept)

    def remember(self, q: _Quick) -> None:
        """``q``'s board is kept: later frames are judged against it."""
        self.kept_corners.append(q.corners)
        self.kept_ids.append(q.ids)
        self.kept_sources.append(q.frame.source)

    def _nearest(self, q: _Quick) -> tuple[int | None, float]:
        if not self.kept_corners:
            return None, math.inf
        if self.orders is not None:  # whole grids in OpenCV's order, up to its symmetries
            K = np.stack(self.kept_corners)  # (k, n, 2)
            best = math.inf, None
            for order in self.orders:
                d = np.sqrt(((K - q.corners[order][None]) ** 2).sum(axis=-1).mean(axis=-1))
                j = int(np.argmin(d))
                if d[j] < best[0]:
                    best = float(d[j]), j
            return best[1], best[0]
        best = math.inf, None
        for j, (c, ids) in enumerate(zip(self.kept_corners, self.kept_ids, strict=True)):
            common, ia, ib = np.intersect1d(ids, q.ids, return_indices=True)
            if common.size < 4:
                continue
            d = float(np.sqrt(((c[ia] - q.corners[ib]) ** 2).sum(axis=-1).mean()))
            if d < best[0]:
                best = d, j
        return best[1], best[0]


def _orderings(t: Chessboard) -> list[np.ndarray]:
    """Index orders of a ``rows x cols`` grid under which OpenCV may return the same board:
    either direction of the rows and of the columns (and the transposes of a square grid)."""
    idx = np.arange(t.rows * t.cols).reshape(t.rows, t.cols)
    out = [idx, idx[::-1], idx[:, ::-1], idx[::-1, ::-1]]
    if t.rows == t.cols:
        out += [o.T for o in out]
    return [o.ravel() for o in out]


def _name(src) -> str:
    return os.path.basename(src) if isinstance(src, str) else f"image {src}"


def triage_stream(source, target, options: TriageOptions | None = None, *,
                  workers: int | None = None, bit_depth: int | None = None,
                  every: int = 1, max_frames: int | None = None,
                  stats: TriageStats | None = None) -> Iterator[Verdict]:
    """Judge every frame of a capture; yield one :class:`Verdict` per frame, in frame order.

    Parameters
    ----------
    source : FrameSource, video path, folder, glob, or list of paths / arrays
        See :func:`camcal.capture.open_source`.
    target : Target or spec string
    options : TriageOptions, optional
    workers : int, optional
        Threads for the parallel stages; default one per core.
    bit_depth : int, optional
        As in :func:`camcal.detect`.
    every, max_frames : int
        Judge only every ``every``-th frame, at most ``max_frames`` of them.
    stats : TriageStats, optional
        Updated as frames are judged (``stats.seconds`` included).

    Yields
    ------
    Verdict

    Raises
    ------
    InputError
        A bad source (missing, unreadable, truncated: raised when the stream reaches the
        frame), bad options.
    """
    t = parse(target)
    opt = options or TriageOptions()
    if not isinstance(opt, TriageOptions):
        raise InputError("options must be a camcal.capture.TriageOptions")
    src = source if isinstance(source, FrameSource) and every == 1 and max_frames is None \
        else open_source(source, every=every, max_frames=max_frames)
    stats = stats if stats is not None else TriageStats()
    stats.total = len(src)
    if workers is None:
        workers = os.cpu_count() or 1
    if isinstance(workers, bool) or int(workers) != workers or workers < 1:
        raise InputError(f"workers must be a positive integer, got {workers!r}")
    judge = _Judge(t, opt, bit_depth, stats)
    t0 = time.perf_counter()
    for q in ordered_map(lambda f: _quick(f, t, opt, bit_depth), src, int(workers)):
        v = judge(q)
        stats.seconds = time.perf_counter() - t0
        yield v


def triage(source, target, options: TriageOptions | None = None, *,
           workers: int | None = None, bit_depth: int | None = None, every: int = 1,
           max_frames: int | None = None,
           progress: Callable[[TriageStats], None] | None = None) -> TriageResult:
    """Judge every frame of a capture and detect the target in full in the frames kept.

    The frames are read one at a time and dropped once judged; what is returned holds the
    verdicts and the kept frames' detections, never an image. See the module docstring for
    the stages and :func:`triage_stream` for the parameters.

    Parameters
    ----------
    progress : callable, optional
        ``progress(stats)`` after each frame (in the calling thread), with the
        :class:`TriageStats` so far.

    Returns
    -------
    TriageResult

    Raises
    ------
    InputError
        See :func:`triage_stream`; also when the kept frames differ in size.
    """
    stats = TriageStats()
    verdicts = []
    for v in triage_stream(source, target, options, workers=workers, bit_depth=bit_depth,
                           every=every, max_frames=max_frames, stats=stats):
        verdicts.append(v)
        if progress is not None:
            progress(stats)
    dets = [v.detection for v in verdicts if v.detection is not None]
    sizes = {d.image_size for d in dets}
    if len(sizes) > 1:
        raise InputError(f"the kept frames have {len(sizes)} different sizes "
                         f"({', '.join(f'{w}x{h}' for w, h in sorted(sizes))}); one camera's "
                         "frames have one size - triage each camera's capture on its own")
    return TriageResult(dets, verdicts, stats, sizes.pop() if sizes else None)


# --- a rig's captures --------------------------------------------------------------------------
class RigTriageResult(NamedTuple):
    """What :func:`triage_rig` found.

    Attributes
    ----------
    views : dict name -> list of Detection
        One entry per kept moment, aligned across the cameras (what
        :func:`camcal.calibrate_rig` takes); a camera that did not see the board sharply at
        that moment has a Detection with ``ok=False`` and the reason.
    verdicts : list of dict name -> Verdict
        Per moment judged, each camera's verdict (a kept moment's cameras all say
        ``"kept"`` or why their view was left out).
    stats : TriageStats
        Over moments: a moment has a board when any camera found one.
    """

    views: dict
    verdicts: list
    stats: TriageStats


class _RigJudge:
    """Stages 2-4 of the module docstring for the moments of a rig, in frame order: each
    camera's board is judged for blur against that camera's sharpest board; a moment is a
    repeat when every camera that sees the board sharply sees it within ``min_move`` of a
    kept moment; a kept moment is detected in full in every camera."""

    def __init__(self, names, t, opt: TriageOptions, bit_depth, stats: TriageStats):
        self.t, self.opt, self.bit_depth, self.stats = t, opt, bit_depth, stats
        self.judges = {n: _Judge(t, opt, bit_depth, TriageStats()) for n in names}

    def __call__(self, quick: dict) -> dict:
        s = self.stats
        s.frames += 1
        sharp, out = self._sharp(quick)
        if sharp or any(v.status not in (NO_BOARD, UNREADABLE) for v in out.values()):
            s.boards += 1
        if not sharp:
            status = BLURRED if any(v.status == BLURRED for v in out.values()) else NO_BOARD
            s.rejected[status] = s.rejected.get(status, 0) + 1
            return out
        repeats = self._repeats(sharp)
        if repeats is not None:  # every sharp view repeats a kept one
            out.update(repeats)
            s.rejected[DUPLICATE] = s.rejected.get(DUPLICATE, 0) + 1
            return out
        out.update(self._keep(quick, sharp, out))
        s.kept += 1
        return out

    def _sharp(self, quick: dict) -> tuple[dict, dict]:
        """The cameras whose board is sharp (``name -> (quick, blur)``), and the verdicts of
        the others."""
        sharp, out = {}, {}
        for n, q in quick.items():
            f = q.frame
            if q.status != KEPT:
                out[n] = Verdict(f.number, f.source, q.status, q.reason, timestamp=f.timestamp)
                continue
            rejected, blur = self.judges[n].blurred(q)
            if rejected is not None:
                out[n] = rejected._replace(timestamp=f.timestamp)
            else:
                sharp[n] = (q, blur)
        return sharp, out

    def _repeats(self, sharp: dict) -> dict | None:
        """The duplicate verdicts when every sharp view repeats one of its camera's kept
        views; None when one of them is new."""
        out = {}
        for n, (q, blur) in sharp.items():
            v = self.judges[n].repeated(q, blur)
            if v is None:
                return None
            out[n] = v._replace(timestamp=q.frame.timestamp)
        return out

    def _keep(self, quick: dict, sharp: dict, out: dict) -> dict:
        """A kept moment: every sharp camera's full detection; a camera whose quick search
        found no board is searched once in full too (a part of the board, a steep view)."""
        from camcal.detection.video import _one

        kept = {}
        for n, q in quick.items():
            f = q.frame
            if n in sharp:
                blur = sharp[n][1]
                d = q.detection if q.detection is not None else _one(f, self.t, self.opt.finder,
                                                                     self.bit_depth)
                if d.ok:
                    self.judges[n].remember(q)
                kept[n] = Verdict(f.number, f.source, KEPT if d.ok else NO_BOARD,
                                  "" if d.ok else d.reason, q.width, blur, None, d,
                                  timestamp=f.timestamp)
            elif out[n].status == NO_BOARD and f.image is not None:
                d = _one(f, self.t, self.opt.finder, self.bit_depth)
                if d.ok:
                    kept[n] = Verdict(f.number, f.source, KEPT, "", detection=d,
                                      timestamp=f.timestamp)
        return kept


def triage_rig(sources: dict, target, options: TriageOptions | None = None,
               max_offset: float | None = None, *, workers: int | None = None,
               bit_depth: int | None = None) -> RigTriageResult:
    """Triage the paired frames of a rig's captures, as :func:`triage` does one camera's.

    Each moment (frames paired by number, or by timestamp within ``max_offset`` seconds:
    :func:`camcal.capture.pair_sources`) passes the quick stages in every camera. A camera
    whose board is motion-blurred beyond ``options.max_blur`` is left out of that moment; a
    moment whose sharp views all repeat kept ones (within ``min_move``) is a duplicate; a
    moment kept is detected in full in every camera (the detections of
    :func:`camcal.capture.detect_rig` for those frames). Frames are dropped once judged.

    Returns
    -------
    RigTriageResult

    Raises
    ------
    InputError
        As :func:`camcal.capture.pair_sources` and :func:`triage_stream`.
    """
    from camcal.capture.pairing import pair_sources

    t = parse(target)
    opt = options or TriageOptions()
    if not isinstance(opt, TriageOptions):
        raise InputError("options must be a camcal.capture.TriageOptions")
    if workers is None:
        workers = os.cpu_count() or 1
    if isinstance(workers, bool) or int(workers) != workers or workers < 1:
        raise InputError(f"workers must be a positive integer, got {workers!r}")
    names = [str(n) for n in sources]
    stats = TriageStats()
    judge = _RigJudge(names, t, opt, bit_depth, stats)
    views: dict = {n: [] for n in names}
    verdicts = []
    t0 = time.perf_counter()

    def quick(group: dict) -> dict:
        return {str(n): _quick(f, t, opt, bit_depth) for n, f in group.items()}

    for q in ordered_map(quick, pair_sources(sources, max_offset), int(workers)):
        v = judge(q)
        stats.seconds = time.perf_counter() - t0
        verdicts.append(v)
        if all(x.status != KEPT for x in v.values()):
            continue
        for n in names:
            x = v[n]
            views[n].append(x.detection if x.detection is not None else Detection(
                x.source, None, ok=False, reason=x.reason or x.status, target=t.spec,
                frame=q[n].frame.frame))
    return RigTriageResult(views, verdicts, stats)
