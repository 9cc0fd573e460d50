"""A live calibration session: frames in, views kept, guidance and calibration out.

A :class:`Session` runs four threads over one :class:`~camcal.live.sources.LiveSource`; none
of them is the web server's event loop, which only reads what they publish:

* **capture** reads the frames as the source gives them, keeps the latest for the picture and
  hands each to triage through a queue of :data:`TRIAGE_QUEUE` frames. A paced source (a
  camera, a replay in real time) never waits for triage: when the queue is full its oldest
  frame is dropped and counted (``triage_skipped``), so neither memory nor the delay grows
  when triage falls behind. A replay ``--as-fast-as-possible`` waits instead, so every frame
  is judged.
* **triage** is :func:`camcal.capture.triage_stream` over that queue - the offline pipeline's
  triage, its verdicts and its kept detections, unchanged.
* **preview** takes the latest frame only, finds the board's corners for the picture
  (:mod:`camcal.live.preview`), measures how near the board is to the next suggested pose and
  encodes the JPEG once for every page watching. A slow search lowers the picture's rate,
  never its delay; nothing is done while no page watches.
* **analysis** reruns the selection, a calibration on the chosen views and the guidance
  (:func:`camcal.live.analysis.progress`) when views were added, and then rests at least
  ``analysis_interval`` seconds and at least as long as it worked, so it takes at most half
  a core whatever the number of views: 1-7 s for 15-50 views on a loaded two-core machine
  (``bench/live.py``), while the picture goes on.

"Calibrate" (:meth:`Session.calibrate`) and a frame kept by hand (:meth:`Session.keep`) run
in the caller's thread (the server's executor); one calibration at a time. The kept
detections are written to the corners file (``save_corners``) whenever they change, at most
every two seconds, and once more when the session stops, so stopping loses nothing.
"""

from __future__ import annotations

import collections
import math
import queue
import threading
import time
from collections.abc import Callable
from pathlib import Path

import cv2
import numpy as np

from camcal._dataclass import dataclass
from camcal.capture import FrameSource, TriageOptions, TriageStats, triage_stream
from camcal.errors import InputError
from camcal.live import analysis, preview
from camcal.live.sources import Captured, LiveSource
from camcal.targets import parse

__all__ = ["Busy", "Session", "Shown", "TRIAGE_QUEUE"]

#: Frames waiting for triage at most (about a quarter of a second of a 30 frames/s camera).
TRIAGE_QUEUE = 8
#: Recent frames kept for the space bar (the frame the page showed is one of them).
RECENT = 32
#: Long side of the picture sent to the page, pixels (larger frames are reduced).
PICTURE_SIDE = 1280
#: Seconds between two writes of the corners file.
SAVE_EVERY = 2.0


class Busy(Exception):
    """A calibration is already running (the page says so)."""


@dataclass(eq=False)
class Shown:
    """A frame ready for the page.

    Attributes
    ----------
    seq : int
        Increases with every frame published.
    number : int
        Frame number in the source.
    t : float
        ``time.monotonic()`` when the frame was read, seconds.
    jpeg : bytes
        The picture (reduced to :data:`PICTURE_SIDE` when larger).
    corners : (n, 2) array or None
        The board's corners, full-resolution pixels.
    near : dict or None
        :func:`camcal.live.preview.nearness` to the first suggestion.
    ready : float
        ``time.monotonic()`` when it was ready for the page (detected and encoded), seconds.
    """

    seq: int
    number: int
    t: float
    jpeg: bytes
    corners: np.ndarray | None
    near: dict | None
    ready: float = 0.0

    def header(self) -> dict:
        corners = None if self.corners is None else np.round(self.corners, 1).tolist()
        return {"seq": self.seq, "number": self.number, "corners": corners, "near": self.near}


_END = object()


class _Feed(FrameSource):
    """The frames handed to triage: a bounded queue read as a frame source."""

    name = "live frames"

    def __init__(self, maxsize: int, block: bool, stop: threading.Event):
        self.q: queue.Queue = queue.Queue(maxsize)
        self.block, self.stop = block, stop
        self.dropped = 0

    def put(self, item) -> None:
        if self.block:
            while not self.stop.is_set():
                try:
                    self.q.put(item, timeout=0.1)
                    return
                except queue.Full:
                    continue
            return
        while True:
            try:
                self.q.put_nowait(item)
                return
            except queue.Full:
                try:
                    self.q.get_nowait()  # always a frame: the end marker is put once, last
                    self.dropped += 1
                except queue.Empty:
                    pass

    def end(self) -> None:
        block, self.block = self.block, False  # the end marker never waits
        self.put(_END)
        self.block = block

    def __iter__(self):
        while True:
            item = self.q.get()
            if item is _END:
                return
            yield item


class Session:
    """A live calibration session over one source.

    Parameters
    ----------
    source : LiveSource
        See :func:`camcal.live.open_camera`, :func:`camcal.live.open_replay`.
    target : Target or spec str
    model : str
        Lens model of the calibration (as :func:`camcal.calibrate` takes it).
    output : path, optional
        Camera file the "Calibrate" button writes.
    report : path, optional
        HTML report it writes.
    save_corners : path, optional
        Corners file kept up to date with the kept detections.
    triage_options : TriageOptions, optional
    workers : int, optional
        Triage's threads (default one per core).
    analysis_interval : float
        Seconds at least between the end of an analysis (selection, calibration, guidance)
        and the start of the next.
    jpeg_quality : int
    command : str, optional
        Recorded in the report.

    Raises
    ------
    InputError
        A bad target or option.
    """

    def __init__(self, source: LiveSource, target, model: str = "opencv5", *, output=None,
                 report=None, save_corners=None, triage_options: TriageOptions | None = None,
                 workers: int | None = None, analysis_interval: float = 1.0,
                 jpeg_quality: int = 80, command: str | None = None):
        from camcal import models

        models.get(model)  # an unknown name: InputError naming the known ones
        self.source = source
        self.target = parse(target) if isinstance(target, str) else target
        self.model = model
        self.output = None if output is None else Path(output)
        self.report = None if report is None else Path(report)
        self.save_corners = None if save_corners is None else Path(save_corners)
        self.triage_options = triage_options
        self.workers = workers
        self.analysis_interval = float(analysis_interval)
        self.jpeg_quality = int(jpeg_quality)
        self.command = command
        self.image_size = tuple(source.image_size)
        self.watchers = 0
        self._stop = threading.Event()
        self._lock = threading.Lock()
        self._wake_preview = threading.Condition()
        self._wake_analysis = threading.Event()
        self._calibrating = threading.Lock()
        self._feed = _Feed(TRIAGE_QUEUE, block=not source.paced, stop=self._stop)
        self._tstats = TriageStats()
        self._latest: Captured | None = None
        self._captured = 0
        self._recent: collections.deque = collections.deque(maxlen=RECENT)
        self._shown: Shown | None = None
        self._shown_count = 0
        self._dets: list = []  # kept detections: triage's, then by hand, in arrival order
        self._hulls: list = []  # per kept detection, its convex hull (k, 2), for the map
        self._manual: list[int] = []
        self._progress: analysis.Progress | None = None
        self._analysed = 0  # len(self._dets) at the last analysis
        self._summary: analysis.Summary | None = None
        self._calibration_error = ""
        self._ended = ""  # why the stream ended
        self._errors: list[str] = []
        self._saved = 0  # len(self._dets) in the corners file
        self._saved_at = -math.inf
        self._listeners: list[Callable[[str], None]] = []
        self._threads: list[threading.Thread] = []
        self.started = time.monotonic()

    # --- life cycle ---------------------------------------------------------------------------
    def start(self) -> Session:
        """Start the threads (returns at once)."""
        for name, fn in (("capture", self._capture_loop), ("triage", self._triage_loop),
                         ("preview", self._preview_loop), ("analysis", self._analysis_loop)):
            th = threading.Thread(target=self._guard(fn, name), name=f"camcal-live-{name}",
                                  daemon=True)
            th.start()
            self._threads.append(th)
        return self

    def stop(self, timeout: float = 10.0) -> None:
        """Stop reading, let the threads end, write the corners file a last time."""
        self._stop.set()
        self._wake_analysis.set()
        with self._wake_preview:
            self._wake_preview.notify_all()
        deadline = time.monotonic() + timeout
        for th in self._threads:
            th.join(max(0.0, deadline - time.monotonic()))
        self.source.close()
        self._write_corners(force=True)

    @property
    def ended(self) -> str:
        """Why the stream ended ("" while it runs)."""
        return self._ended

    def add_listener(self, fn: Callable[[str], None]) -> None:
        """``fn("frame")`` when a new frame is shown, ``fn("state")`` when the counts, the
        guidance or the calibration change; called from the session's threads."""
        self._listeners.append(fn)

    def _notify(self, what: str) -> None:
        for fn in list(self._listeners):
            fn(what)

    def _guard(self, fn, name):
        def run():
            try:
                fn()
            except Exception as exc:  # noqa: BLE001 - shown on the page, the session goes on
                msg = f"{name} stopped: {type(exc).__name__}: {analysis._first_line(exc)}"
                with self._lock:
                    self._errors.append(msg)
                self._notify("state")
        return run

    # --- capture ------------------------------------------------------------------------------
    def _capture_loop(self) -> None:
        try:
            for c in self.source:
                if self._stop.is_set():
                    break
                with self._wake_preview:
                    self._latest = c
                    self._captured += 1
                    self._recent.append(c)
                    self._wake_preview.notify_all()
                self._feed.put(c.frame)
            else:
                self._ended = f"the stream ended after {self._captured} frames"
        except InputError as exc:
            self._ended = f"the stream ended after {self._captured} frames: " \
                          f"{analysis._first_line(exc)}"
        finally:
            self._feed.end()
            self._notify("state")

    # --- triage -------------------------------------------------------------------------------
    def _triage_loop(self) -> None:
        for v in triage_stream(self._feed, self.target, self.triage_options,
                               workers=self.workers, stats=self._tstats):
            if v.detection is not None:
                self._add(v.detection)
            if self._tstats.frames % 5 == 0:
                self._notify("state")
        self._notify("state")

    def _add(self, d, manual: bool = False) -> int:
        hull = cv2.convexHull(np.asarray(d.pixels, dtype=np.float32)).reshape(-1, 2)
        with self._lock:
            self._dets.append(d)
            self._hulls.append(np.round(hull.astype(np.float64), 1).tolist())
            k = len(self._dets) - 1
            if manual:
                self._manual.append(k)
        self._wake_analysis.set()
        self._notify("state")
        return k

    # --- preview ------------------------------------------------------------------------------
    def _preview_loop(self) -> None:
        done = None
        while not self._stop.is_set():
            with self._wake_preview:
                while not self._stop.is_set() and (
                        self.watchers <= 0 or self._latest is None or self._latest is done):
                    self._wake_preview.wait(0.25)
                c = self._latest
            if self._stop.is_set():
                return
            done = c
            self._show(c)

    def _show(self, c: Captured) -> None:
        corners = preview.corners(c.frame.image, self.target)
        prog = self._progress
        sugg = prog.suggestions[0]["corners"] if prog and prog.suggestions else None
        near = preview.nearness(corners, sugg, self.image_size)
        pic = c.picture
        h, w = pic.shape[:2]
        if max(w, h) > PICTURE_SIDE:
            k = math.ceil(max(w, h) / PICTURE_SIDE)
            pic = cv2.resize(pic, (w // k, h // k), interpolation=cv2.INTER_AREA)
        ok, buf = cv2.imencode(".jpg", pic, [cv2.IMWRITE_JPEG_QUALITY, self.jpeg_quality])
        if not ok:  # pragma: no cover - OpenCV encodes any 8-bit image
            return
        with self._lock:
            self._shown_count += 1
            self._shown = Shown(self._shown_count, c.frame.number, c.t, buf.tobytes(), corners,
                                near, time.monotonic())
        self._notify("frame")

    def shown(self) -> Shown | None:
        """The latest frame ready for the page."""
        return self._shown

    # --- analysis -----------------------------------------------------------------------------
    def _analysis_loop(self) -> None:
        last = -math.inf  # when the next analysis may start
        while not self._stop.is_set():
            self._wake_analysis.wait(0.5)
            if self._stop.is_set():
                return
            self._write_corners()
            with self._lock:
                n = len(self._dets)
            if n == self._analysed:
                self._wake_analysis.clear()
                continue
            wait = last - time.monotonic()
            if wait > 0:
                self._stop.wait(wait)
                continue
            self._wake_analysis.clear()
            with self._lock:
                dets, manual = list(self._dets), list(self._manual)
            t0 = time.monotonic()
            prog = analysis.progress(dets, self.target, manual, self.model)
            if len(dets) >= self._analysed:  # the button's calibration may be newer
                self._progress, self._analysed = prog, len(dets)
            # idle at least as long as it worked: at most half a core, whatever the views
            end = time.monotonic()
            last = end + max(self.analysis_interval, end - t0)
            self._notify("state")

    def _write_corners(self, force: bool = False) -> None:
        if self.save_corners is None:
            return
        now = time.monotonic()
        if not force and now - self._saved_at < SAVE_EVERY:
            return
        with self._lock:
            dets = list(self._dets)
        if not dets or len(dets) == self._saved:
            return
        from camcal.detection import save_corners

        try:
            save_corners(dets, self.save_corners)
        except InputError as exc:
            with self._lock:
                msg = f"corners file not written: {analysis._first_line(exc)}"
                if msg not in self._errors:
                    self._errors.append(msg)
            return
        self._saved, self._saved_at = len(dets), now

    # --- what the page asks for ---------------------------------------------------------------
    def detections(self) -> list:
        """The kept detections so far (triage's and the ones kept by hand), in arrival order."""
        with self._lock:
            return list(self._dets)

    def keep(self, number: int | None = None) -> str:
        """Keep a recent frame by hand (detected in full); returns what happened, in words.

        Parameters
        ----------
        number : int, optional
            The frame number the page showed (default: the latest frame).
        """
        from camcal.detection import detect_one

        with self._wake_preview:
            recent = list(self._recent)
        if not recent:
            return "no frame yet"
        c = next((r for r in reversed(recent) if r.frame.number == number), recent[-1])
        f = c.frame
        with self._lock:
            if any(d.source == f.source for d in self._dets):
                return f"frame {f.number} is kept already"
        d = detect_one(f.image, self.target, f.source)
        d.frame = f.frame
        if not d.ok:
            return f"frame {f.number} not kept: {d.reason}"
        self._add(d, manual=True)
        return f"kept frame {f.number} by hand"

    def calibrate(self) -> analysis.Summary:
        """Calibrate from the views kept so far; write the camera file and the report.

        Raises
        ------
        Busy
            A calibration is already running.
        InputError, DegenerateError, CalibrationError
            Too few views, or the calibration fails.
        """
        if not self._calibrating.acquire(blocking=False):
            raise Busy("a calibration is already running; its result will show here")
        try:
            self._calibration_error = ""
            self._notify("state")
            with self._lock:
                dets, manual = list(self._dets), list(self._manual)
            try:
                s = analysis.summary(dets, self.target, manual, self.model, self.output,
                                     self.report, self.command)
            except Exception as exc:
                self._calibration_error = analysis._first_line(exc)
                raise
            self._summary = s
            self._guide_from(s, len(dets))
            return s
        finally:
            self._calibrating.release()
            self._notify("state")

    def _guide_from(self, s: analysis.Summary, n: int) -> None:
        """The guidance from the calibration just made (the views it was made from)."""
        try:
            prog = analysis.progress_of(s.result, n, s.chosen, self.target)
        except InputError:
            return
        if n >= self._analysed:  # not older than what the analysis thread has shown
            self._progress, self._analysed = prog, n

    @property
    def calibrating(self) -> bool:
        return self._calibrating.locked()

    def hulls(self, start: int = 0) -> list:
        """The kept views' convex hulls from ``start`` on (the coverage map's new polygons)."""
        with self._lock:
            return list(self._hulls[start:])

    def state(self) -> dict:
        """Counts, guidance and calibration, as the page shows them (JSON types)."""
        st = self._tstats
        prog = self._progress
        with self._lock:
            n_dets, n_manual, errors = len(self._dets), len(self._manual), list(self._errors)
        return {
            "source": self.source.name, "target": self.target.spec, "model": self.model,
            "image_size": list(self.image_size), "seconds": round(time.monotonic()
                                                                   - self.started, 2),
            "frames": self._captured, "judged": st.frames, "boards": st.boards,
            "candidates": n_dets, "manual": n_manual,
            "views": len(prog.chosen) if prog else n_dets,
            "triage_skipped": self._feed.dropped, "shown": self._shown_count,
            "rejected": dict(st.rejected),
            "ended": self._ended, "errors": errors,
            "progress": None if prog is None else prog.to_dict(),
            "calibrating": self.calibrating,
            "calibration_error": self._calibration_error,
            "summary": None if self._summary is None else self._summary.to_dict(),
            "output": None if self.output is None else str(self.output),
            "save_corners": None if self.save_corners is None else str(self.save_corners),
        }
