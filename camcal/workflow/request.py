"""What one calibration is asked to do (:class:`Request`) and where it writes (:class:`Outputs`).

A :class:`Request` holds the inputs and options of one ``camcal calibrate`` (one camera, or a
rig with ``--camera``); :meth:`Request.command` is that command line, which the report and the
JSON record so a result says how to make it again. :class:`Outputs` names the files; written
into ``folder`` (a batch's temporary folder) while the records name them as given.
"""

from __future__ import annotations

import math
import shlex
from collections.abc import Mapping
from pathlib import Path

from camcal._dataclass import dataclass
from camcal.errors import InputError

__all__ = ["Outputs", "Request"]


@dataclass(frozen=True)
class Request:
    """The inputs and options of one calibration, as ``camcal calibrate`` takes them.

    Attributes
    ----------
    images : tuple of str
        One camera's images, videos, folders or glob patterns.
    corners : str or None
        One camera's corners file (instead of ``images``).
    cameras : tuple of (name, tuple of str)
        A rig: each camera's name and sources (images and patterns, one video, or one corners
        file), in order; the first defines the rig frame.
    target : str or None
        Target spec (needed with images and videos).
    model : str or mapping
        Lens model name or ``"auto"``; a rig: one for every camera, ``"left=opencv5,right=
        fisheye"``, or a mapping camera -> model.
    fix : tuple of str
        Parameters or groups held fixed (skew included unless it is estimated).
    robust : str or None
        ``"huber"``, ``"cauchy"`` or None.
    reject, cross_validate, profile, board_warp : bool
        As :func:`camcal.calibrate`'s (``board_warp``: fit the board's flex).
    allow_unpaired : bool
        A rig of images: skip frames not every camera has.
    every, max_frames : int, int or None
        Look at every N-th image or frame, at most ``max_frames`` of them.
    all_frames : bool
        A video: detect in every frame and calibrate from every detection, without triage or
        view selection.
    max_views : int or None
        A video: calibrate from at most this many views of the informative view selection
        (:func:`camcal.select_views`; default: until a view adds less than 1 %).
    max_blur, min_move : float or None
        A video's triage (:class:`camcal.capture.TriageOptions`): the largest motion blur of
        a kept frame, and how far the corners must move from every kept frame for a new one
        to be kept, pixels (None: triage's defaults).
    max_offset : float or None
        A rig of videos: pair frames by timestamp, at most this many seconds apart (else by
        index).
    workers : int or None
        Detection threads (default one per core); the result does not depend on it.
    """

    images: tuple = ()
    corners: str | None = None
    cameras: tuple = ()
    target: str | None = None
    model: object = "opencv5"
    fix: tuple = ("skew",)
    robust: str | None = None
    reject: bool = True
    cross_validate: bool = False
    profile: bool = False
    board_warp: bool = False
    allow_unpaired: bool = False
    every: int = 1
    max_frames: int | None = None
    all_frames: bool = False
    max_views: int | None = None
    max_blur: float | None = None
    min_move: float | None = None
    max_offset: float | None = None
    workers: int | None = None

    def __post_init__(self):
        object.__setattr__(self, "images", tuple(str(p) for p in self.images))
        object.__setattr__(self, "fix", tuple(self.fix))
        object.__setattr__(self, "cameras", tuple(
            (str(n), tuple(str(s) for s in srcs)) for n, srcs in self.cameras))
        if self.cameras and (self.images or self.corners):
            raise InputError("a rig takes each camera's sources (cameras), not images or "
                             "corners")
        if not self.cameras and self.images and self.corners:
            raise InputError("give either images or a corners file, not both")
        if not self.cameras and not self.images and not self.corners:
            raise InputError("give images, a corners file, or a rig's cameras")
        names = [n for n, _ in self.cameras]
        if len(set(names)) != len(names):
            raise InputError(f"camera names must differ, got {names}")
        for n, srcs in self.cameras:
            if not srcs:
                raise InputError(f"camera {n} has no sources: give its images, video or "
                                 "corners file")
        if self.robust not in (None, "huber", "cauchy"):
            raise InputError(f"robust must be huber, cauchy or None, got {self.robust!r}")
        if self.max_views is not None and (isinstance(self.max_views, bool) or not isinstance(
                self.max_views, int) or self.max_views < 2):
            raise InputError(f"max_views must be an integer of at least 2, got "
                             f"{self.max_views!r}")
        if self.max_offset is not None and not (
                isinstance(self.max_offset, int | float) and not isinstance(self.max_offset, bool)
                and math.isfinite(self.max_offset) and self.max_offset >= 0):
            raise InputError(f"max_offset must be a non-negative number of seconds, got "
                             f"{self.max_offset!r}")

    @property
    def is_rig(self) -> bool:
        """A rig (``cameras``) rather than one camera."""
        return bool(self.cameras)

    @property
    def options(self) -> dict:
        """The options of :func:`camcal.calibrate` and :func:`camcal.calibrate_rig` alike."""
        return {"fix": self.fix, "robust": self.robust, "reject": self.reject,
                "cross_validate": self.cross_validate, "profile": self.profile,
                "board_warp": self.board_warp}

    def command(self, output: str | None = None, report: str | None = None,
                json: bool = False) -> str:
        """The ``camcal calibrate`` command line that makes this calibration."""
        words = ["camcal", "calibrate"]
        if self.is_rig:
            for name, srcs in self.cameras:
                words += ["--camera", name, *srcs]
        elif self.corners:
            words += ["--corners", self.corners]
        else:
            words += list(self.images)
        if self.target:
            words += ["--target", self.target]
        model = self.model
        if isinstance(model, Mapping):
            model = ",".join(f"{n}={m}" for n, m in model.items())
        if model != "opencv5":
            words += ["--model", str(model)]
        fix = [f for f in self.fix if f != "skew"]
        if fix:
            words += ["--fix", ",".join(fix)]
        if "skew" not in self.fix:
            words.append("--estimate-skew")
        if self.robust:
            words += ["--robust", self.robust]
        flags = (("--no-reject", not self.reject), ("--cross-validate", self.cross_validate),
                 ("--profile", self.profile), ("--allow-unpaired", self.allow_unpaired),
                 ("--all-frames", self.all_frames), ("--board-warp", self.board_warp))
        words += [f for f, on in flags if on]
        if self.every != 1:
            words += ["--every", str(self.every)]
        if self.max_frames is not None:
            words += ["--max-frames", str(self.max_frames)]
        if self.max_views is not None:
            words += ["--max-views", str(self.max_views)]
        for option, v in (("--max-blur", self.max_blur), ("--min-move", self.min_move)):
            if v is not None:
                words += [option, repr(float(v))]
        if self.max_offset is not None:
            words += ["--max-offset", repr(float(self.max_offset))]
        if output:
            words += ["-o", output]
        if report:
            words += ["--report", report]
        if json:
            words.append("--json")
        return " ".join(shlex.quote(w) for w in words)


@dataclass(frozen=True)
class Outputs:
    """The files a calibration writes (None: not written).

    Attributes
    ----------
    camera : str or None
        The camera file (one camera) or rig file (``-o``); a rig may give a folder.
    format : str or None
        Its format (default: from the name).
    report : str or None
        The HTML report.
    corners : str or None
        One camera: its detections as a corners file (a rig writes one per camera beside
        its rig file).
    command : str or None
        The command line the report and the JSON record.
    folder : Path or None
        Where the files are written when not where they are named: the names are relative to
        it (a batch writes into a temporary folder, renamed when every file is complete).
    final : Path or None
        Where ``folder`` will be once complete (the absolute paths the JSON records); default
        ``folder``.
    """

    camera: str | None = None
    format: str | None = None
    report: str | None = None
    corners: str | None = None
    command: str | None = None
    folder: Path | None = None
    final: Path | None = None

    def path(self, name) -> Path | None:
        """Where the file ``name`` is written."""
        if name is None:
            return None
        return Path(name) if self.folder is None else Path(self.folder) / name

    def recorded(self, path) -> str:
        """A written path as the records name it: relative to ``folder`` when there is one."""
        p = Path(path)
        if self.folder is not None:
            try:
                return str(p.relative_to(self.folder))
            except ValueError:
                return str(p)
        return str(path)

    def absolute(self, path) -> Path:
        """A written path where it will be: in ``final`` for a file of ``folder``."""
        p = Path(path)
        if self.folder is not None and self.final is not None:
            try:
                return (Path(self.final) / p.relative_to(self.folder)).resolve()
            except ValueError:
                pass
        return p.resolve()
