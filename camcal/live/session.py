"""A live calibration session: frames in, views kept, guidance and calibration out.

A :class:`Session` runs its threads over one :class:`~camcal.live.sources.LiveSource`, or a
rig's (a dict camera name -> source); none of them is the web server's event loop, which
only reads what they publish:

* **capture** reads the frames as the source gives them (a rig's sources in turn, one frame
  of each per moment: a rig's replays are paired by frame number, as
  :func:`camcal.capture.pair_sources` pairs them), keeps the latest for the picture and hands
  each to triage through a queue of :data:`TRIAGE_QUEUE` frames. A paced source (a
  camera, a replay in real time) never waits for triage: when the queue is full its oldest
  frame is dropped and counted (``triage_skipped``), so neither memory nor the delay grows
  when triage falls behind. A replay ``--as-fast-as-possible`` waits instead, so every frame
  is judged.
* **triage** is :func:`camcal.capture.triage_stream` over that queue (one per camera) - the
  offline pipeline's triage, its verdicts and its kept detections, unchanged. For a rig, a
  moment any camera's triage kept is a view of the rig: the other cameras' detections at that
  moment are the ones their triage kept, or else a full detection of their frame (still among
  the :data:`RECENT` frames kept), so that the frame carries the cameras' common view of the
  board that fixes the extrinsics.
* **preview** (one per camera) takes the latest frame only, finds the board's corners for
  the picture (:mod:`camcal.live.preview`), measures how near the board is to the next
  suggested pose and encodes the JPEG once for every page watching. A slow search lowers
  the picture's rate, never its delay; nothing is done while no page watches.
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
from collections.abc import Callable, Mapping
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
    camera : str
        The rig's camera it comes from (the one camera's name otherwise).
    """

    seq: int
    number: int
    t: float
    jpeg: bytes
    corners: np.ndarray | None
    near: dict | None
    ready: float = 0.0
    camera: str = "camera"

    def header(self) -> dict:
        corners = None if self.corners is None else np.round(self.corners, 1).tolist()
        return {"seq": self.seq, "camera": self.camera, "number": self.number,
                "corners": corners, "near": self.near}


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
            self._wait_put(item)  # a session that stops meanwhile does not need it
        else:
            self._put_dropping(item)

    def end(self) -> None:
        # a blocking feed judges every frame: the end marker waits behind the last one; a paced
        # source (or a session stopping) never waits: the marker takes the place of the oldest
        # frame if it must, so that triage always sees the end
        if not (self.block and self._wait_put(_END)):
            self._put_dropping(_END)

    def _wait_put(self, item) -> bool:
        """Put ``item`` as soon as there is room; False when the session stops first."""
        while not self.stop.is_set():
            try:
                self.q.put(item, timeout=0.1)
                return True
            except queue.Full:
                continue
        return False

    def _put_dropping(self, item) -> None:
        """Put ``item`` now, dropping the oldest frame (counted) when the queue is full."""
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

    def __iter__(self):
        while True:
            item = self.q.get()
            if item is _END:
                return
            yield item


class _Camera:
    """One camera of a session: its source, its triage's queue and counts, its pictures."""

    def __init__(self, name: str, source: LiveSource, stop: threading.Event):
        self.name, self.source = name, source
        self.image_size = tuple(source.image_size)
        self.feed = _Feed(TRIAGE_QUEUE, block=not source.paced, stop=stop)
        self.tstats = TriageStats()
        self.latest: Captured | None = None
        self.recent: collections.deque = collections.deque(maxlen=RECENT)
        self.shown: Shown | None = None
        self.judged = -1  # the last frame number its triage judged (inf once it ended)
        self.kept: dict = {}  # a rig's: frame number -> triage's detection, until assembled


class Session:
    """A live calibration session over one camera or a rig.

    Parameters
    ----------
    source : LiveSource or dict name -> LiveSource
        See :func:`camcal.live.open_camera`, :func:`camcal.live.open_replay`; a dict is a rig
        (the first camera defines the rig's frame), calibrated by :func:`camcal.calibrate_rig`.
    target : Target or spec str
    model : str
        Lens model of the calibration (as :func:`camcal.calibrate` takes it; every camera of a
        rig).
    output : path, optional
        Camera file (a rig file for a rig) the "Calibrate" button writes.
    report : path, optional
        HTML report it writes.
    save_corners : path, optional
        Corners file kept up to date with the kept detections (a rig: one per camera, the
        camera's name before the suffix).
    triage_options : TriageOptions, optional
    workers : int, optional
        Each triage's threads (default one per core).
    analysis_interval : float
        Seconds at least between the end of an analysis (selection, calibration, guidance)
        and the start of the next.
    jpeg_quality : int
    command : str, optional
        Recorded in the report.

    Raises
    ------
    InputError
        A bad target, model or option.
    """

    def __init__(self, source, target, model: str = "opencv5", *, output=None,
                 report=None, save_corners=None, triage_options: TriageOptions | None = None,
                 workers: int | None = None, analysis_interval: float = 1.0,
                 jpeg_quality: int = 80, command: str | None = None):
        from camcal import models

        models.get(model)  # an unknown name: InputError naming the known ones
        self.rig = isinstance(source, Mapping)
        sources = dict(source) if self.rig else {"camera": source}
        if not sources or not all(isinstance(v, LiveSource) for v in sources.values()):
            raise InputError("source must be a LiveSource or a dict camera name -> LiveSource")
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
        self.watchers = 0
        self._stop = threading.Event()
        self._lock = threading.Lock()
        self._assembling = threading.Lock()
        self._wake_preview = threading.Condition()
        self._wake_analysis = threading.Event()
        self._calibrating = threading.Lock()
        self.cameras = {str(n): _Camera(str(n), s, self._stop) for n, s in sources.items()}
        self.names = list(self.cameras)
        first = self.cameras[self.names[0]]
        self.source = first.source
        self.image_size = first.image_size
        self._captured = 0
        self._shown_count = 0
        self._views: list[dict] = []  # per view: camera name -> Detection or None
        self._hulls: list = []  # per view and camera that saw it: [camera, (k, 2) hull]
        self._pending: set[int] = set()  # a rig's frames kept by a camera, not yet assembled
        self._manual: list[int] = []
        self._progress: analysis.Progress | None = None
        self._analysed = 0  # len(self._views) at the last analysis
        self._summary: analysis.Summary | None = None
        self._calibration_error = ""
        self._ended = ""  # why the stream ended
        self._errors: list[str] = []
        self._saved = 0  # len(self._views) in the corners file
        self._saved_at = -math.inf
        self._listeners: list[Callable[[str], None]] = []
        self._threads: list[threading.Thread] = []
        self.started = time.monotonic()

    # --- life cycle ---------------------------------------------------------------------------
    def start(self) -> Session:
        """Start the threads (returns at once)."""
        jobs = [("capture", self._capture_loop)]
        jobs += [(f"triage-{n}", lambda c=c: self._triage_loop(c)) for n, c in
                 self.cameras.items()]
        jobs += [(f"preview-{n}", lambda c=c: self._preview_loop(c)) for n, c in
                 self.cameras.items()]
        jobs.append(("analysis", self._analysis_loop))
        for name, fn in jobs:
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
        for c in self.cameras.values():
            c.source.close()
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
        its = {n: iter(c.source) for n, c in self.cameras.items()}
        try:
            while not self._stop.is_set():
                group = {}
                for n, it in its.items():
                    c = next(it, None)
                    if c is None:
                        break
                    group[n] = c
                if len(group) < len(its):
                    gone = next(n for n in its if n not in group)
                    who = f"camera {gone}'s stream" if self.rig else "the stream"
                    self._ended = f"{who} ended after {self._captured} frames"
                    break
                with self._wake_preview:
                    for n, c in group.items():
                        cam = self.cameras[n]
                        cam.latest = c
                        cam.recent.append(c)
                    self._captured += 1
                    self._wake_preview.notify_all()
                for n, c in group.items():
                    self.cameras[n].feed.put(c.frame)
        except InputError as exc:
            self._ended = f"the stream ended after {self._captured} frames: " \
                          f"{analysis._first_line(exc)}"
        finally:
            for c in self.cameras.values():
                c.feed.end()
            self._notify("state")

    # --- triage -------------------------------------------------------------------------------
    def _triage_loop(self, cam: _Camera) -> None:
        try:
            for v in triage_stream(cam.feed, self.target, self.triage_options,
                                   workers=self.workers, stats=cam.tstats):
                if not self.rig:
                    if v.detection is not None:
                        self._add({cam.name: v.detection})
                else:
                    with self._lock:
                        cam.judged = v.number
                        if v.detection is not None:
                            cam.kept[v.number] = v.detection
                            self._pending.add(v.number)
                    self._assemble()
                if cam.tstats.frames % 5 == 0:
                    self._notify("state")
        finally:
            with self._lock:
                cam.judged = math.inf
            if self.rig:
                self._assemble()
            self._notify("state")

    def _assemble(self) -> None:
        """A rig's views: each frame some camera kept, once every camera's triage is past it
        (the frame's detection in each camera: its triage's, or a full one of the frame)."""
        with self._assembling:
            while True:
                with self._lock:
                    ready = sorted(n for n in self._pending
                                   if all(c.judged >= n for c in self.cameras.values()))
                    if not ready:
                        return
                    n = ready[0]
                    self._pending.discard(n)
                    view = {name: c.kept.pop(n, None) for name, c in self.cameras.items()}
                for name, d in view.items():
                    if d is None:
                        view[name] = self._detect_at(self.cameras[name], n)
                self._add(view)

    def _detect_at(self, cam: _Camera, number: int):
        from camcal.detection import detect_one

        with self._wake_preview:
            c = next((r for r in cam.recent if r.frame.number == number), None)
        if c is None:
            return None
        d = detect_one(c.frame.image, self.target, c.frame.source)
        d.frame = c.frame.frame
        return d if d.ok else None

    def _add(self, view: dict, manual: bool = False) -> int:
        hulls = []
        for name, d in view.items():
            if d is not None:
                h = cv2.convexHull(np.asarray(d.pixels, dtype=np.float32)).reshape(-1, 2)
                hulls.append([name, np.round(h.astype(np.float64), 1).tolist()])
        with self._lock:
            self._views.append(view)
            k = len(self._views) - 1
            self._hulls.append(hulls)
            if manual:
                self._manual.append(k)
        self._wake_analysis.set()
        self._notify("state")
        return k

    # --- preview ------------------------------------------------------------------------------
    def _preview_loop(self, cam: _Camera) -> None:
        done = None
        while not self._stop.is_set():
            with self._wake_preview:
                while not self._stop.is_set() and (
                        self.watchers <= 0 or cam.latest is None or cam.latest is done):
                    self._wake_preview.wait(0.25)
                c = cam.latest
            if self._stop.is_set():
                return
            done = c
            self._show(cam, c)

    def _show(self, cam: _Camera, c: Captured) -> None:
        corners = preview.corners(c.frame.image, self.target)
        prog = self._progress
        sugg = (prog.suggestions[0]["corners"].get(cam.name)
                if prog and prog.suggestions else None)
        near = preview.nearness(corners, sugg, cam.image_size)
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
            cam.shown = Shown(self._shown_count, c.frame.number, c.t, buf.tobytes(), corners,
                              near, time.monotonic(), cam.name)
        self._notify("frame")

    def shown(self, camera: str | None = None) -> Shown | None:
        """The latest frame ready for the page (of the first camera, or of ``camera``)."""
        return self.cameras[camera or self.names[0]].shown

    # --- analysis -----------------------------------------------------------------------------
    def _analysis_loop(self) -> None:
        last = -math.inf  # when the next analysis may start
        while not self._stop.is_set():
            self._wake_analysis.wait(0.5)
            if self._stop.is_set():
                return
            self._write_corners()
            with self._lock:
                n = len(self._views)
            if n == self._analysed:
                self._wake_analysis.clear()
                continue
            wait = last - time.monotonic()
            if wait > 0:
                self._stop.wait(wait)
                continue
            self._wake_analysis.clear()
            dets, manual = self._snapshot()
            t0 = time.monotonic()
            prog = analysis.progress(dets, self.target, manual, self.model)
            if n >= self._analysed:  # the button's calibration may be newer
                self._progress, self._analysed = prog, analysis.n_views(dets)
            # idle at least as long as it worked: at most half a core, whatever the views
            end = time.monotonic()
            last = end + max(self.analysis_interval, end - t0)
            self._notify("state")

    def _snapshot(self):
        """The views so far as the calibration takes them, and those kept by hand."""
        with self._lock:
            views, manual = list(self._views), list(self._manual)
        if not self.rig:
            return [v[self.names[0]] for v in views], manual
        return {n: [v[n] for v in views] for n in self.names}, manual

    def _write_corners(self, force: bool = False) -> None:
        if self.save_corners is None:
            return
        now = time.monotonic()
        if not force and now - self._saved_at < SAVE_EVERY:
            return
        dets, _ = self._snapshot()
        n = analysis.n_views(dets)
        if not n or n == self._saved:
            return
        from camcal.detection import save_corners

        files = {self.save_corners: dets} if not self.rig else {
            self.corners_file(name): [d for d in ds if d is not None]
            for name, ds in dets.items()}
        try:
            for path, ds in files.items():
                if ds:
                    save_corners(ds, path)
        except InputError as exc:
            with self._lock:
                msg = f"corners file not written: {analysis._first_line(exc)}"
                if msg not in self._errors:
                    self._errors.append(msg)
            return
        self._saved, self._saved_at = n, now

    def corners_file(self, camera: str | None = None) -> Path | None:
        """Where the kept detections are written (a rig: ``corners.left.json`` for camera
        ``left`` of ``corners.json``)."""
        p = self.save_corners
        if p is None or not self.rig or camera is None:
            return p
        return p.with_name(f"{p.stem}.{camera}{p.suffix}")

    # --- what the page asks for ---------------------------------------------------------------
    def detections(self):
        """The kept detections so far (triage's and the ones kept by hand), in arrival order:
        a list, or for a rig a dict camera name -> list per view (None where a camera did not
        see the board)."""
        return self._snapshot()[0]

    def keep(self, number: int | None = None) -> str:
        """Keep a recent frame by hand (detected in full); returns what happened, in words.

        Parameters
        ----------
        number : int, optional
            The frame number the page showed (default: the latest frame).
        """
        from camcal.detection import detect_one

        with self._wake_preview:
            recent = {n: list(c.recent) for n, c in self.cameras.items()}
        first = recent[self.names[0]]
        if not first:
            return "no frame yet"
        c0 = next((r for r in reversed(first) if r.frame.number == number), first[-1])
        k = c0.frame.number
        with self._lock:
            if any(d is not None and d.frame == c0.frame.frame and d.source == c0.frame.source
                   for v in self._views for d in v.values()):
                return f"frame {k} is kept already"
        view, why = {}, ""
        for name, frames in recent.items():
            c = next((r for r in frames if r.frame.number == k), None)
            if c is None:
                view[name] = None
                continue
            d = detect_one(c.frame.image, self.target, c.frame.source)
            d.frame = c.frame.frame
            view[name] = d if d.ok else None
            why = why or ("" if d.ok else d.reason)
        if all(d is None for d in view.values()):
            return f"frame {k} not kept: {why or 'no board found'}"
        self._add(view, manual=True)
        return f"kept frame {k} by hand"

    def calibrate(self) -> analysis.Summary:
        """Calibrate from the views kept so far; write the camera (or rig) file and the
        report.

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
            dets, manual = self._snapshot()
            try:
                s = analysis.summary(dets, self.target, manual, self.model, self.output,
                                     self.report, self.command)
            except Exception as exc:
                self._calibration_error = analysis._first_line(exc)
                raise
            self._summary = s
            self._guide_from(s, analysis.n_views(dets))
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
        """Per view from ``start`` on, ``[camera, (k, 2) hull]`` of each camera that saw it
        (the coverage map's new polygons)."""
        with self._lock:
            return list(self._hulls[start:])

    def state(self) -> dict:
        """Counts, guidance and calibration, as the page shows them (JSON types)."""
        cams = list(self.cameras.values())
        prog = self._progress
        with self._lock:
            n_views, n_manual, errors = len(self._views), len(self._manual), list(self._errors)
        rejected: dict = {}
        for c in cams:
            for k, v in c.tstats.rejected.items():
                rejected[k] = rejected.get(k, 0) + v
        return {
            "source": ", ".join(c.source.name for c in cams), "target": self.target.spec,
            "model": self.model, "rig": self.rig,
            "cameras": [{"name": c.name, "image_size": list(c.image_size),
                         "boards": c.tstats.boards, "judged": c.tstats.frames}
                        for c in cams],
            "image_size": list(self.image_size),
            "seconds": round(time.monotonic() - self.started, 2),
            "frames": self._captured, "judged": min(c.tstats.frames for c in cams),
            "boards": sum(c.tstats.boards for c in cams),
            "candidates": n_views, "manual": n_manual,
            "views": len(prog.chosen) if prog else n_views,
            "triage_skipped": sum(c.feed.dropped for c in cams), "shown": self._shown_count,
            "rejected": rejected,
            "ended": self._ended, "errors": errors,
            "progress": None if prog is None else prog.to_dict(),
            "calibrating": self.calibrating,
            "calibration_error": self._calibration_error,
            "summary": None if self._summary is None else self._summary.to_dict(),
            "output": None if self.output is None else str(self.output),
            "save_corners": None if self.save_corners is None else str(self.save_corners),
        }
