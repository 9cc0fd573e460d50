"""Helpers shared by the command modules of :mod:`camcal.cli`."""

from __future__ import annotations

import argparse
import functools
import math
import os
from collections.abc import Sequence
from pathlib import Path
from typing import TYPE_CHECKING

from camcal.errors import InputError

if TYPE_CHECKING:  # the helpers import NumPy, camcal.io and rich when they run: the command
    from camcal.camera import Camera  # line's start needs none of them

#: ``-o -``: standard output (as :data:`camcal.io.STDOUT`).
STDOUT = "-"

EXIT_OK, EXIT_FAILED, EXIT_BAD_INPUT = 0, 1, 2
#: Standard output was closed by its reader (``camcal ... | head``): the status a Unix tool
#: killed by SIGPIPE reports, 128 + 13.
EXIT_CLOSED_PIPE = 141

_TARGET_HELP = (
    "target spec, e.g. chessboard:9x6:0.025 (inner corners, square size in metres); "
    "also charuco:, circles:, aprilgrid: (see the grammar below)"
)
_IMAGE_EXT = {".png", ".jpg", ".jpeg", ".bmp", ".tif", ".tiff", ".pgm", ".ppm", ".webp"}
RAW = argparse.RawDescriptionHelpFormatter


class _Parser(argparse.ArgumentParser):
    """argparse, with usage errors as one line and exit code 2."""

    def __init__(self, *args, formatter_class=argparse.HelpFormatter, **kwargs):
        super().__init__(*args, formatter_class=_sized(formatter_class), **kwargs)

    def error(self, message: str):
        raise _UsageError(f"{self.prog}: {message} (see {self.prog} --help)")


class _UsageError(Exception):
    pass


@functools.cache
def _sized(formatter: type) -> type:
    """``formatter`` told the terminal's width: argparse asks :mod:`shutil` for it otherwise,
    whose import (with bz2 and lzma) cost every command about 2.5 ms, as each parser and each
    argument makes a formatter."""

    class Sized(formatter):
        def __init__(self, prog, indent_increment=2, max_help_position=24, width=None,
                     **kwargs):
            if width is None:  # as argparse: the terminal's columns less a margin of 2
                width = _terminal_columns() - 2
            super().__init__(prog, indent_increment, max_help_position, width, **kwargs)

    Sized.__name__ = Sized.__qualname__ = formatter.__name__
    return Sized


def _terminal_columns() -> int:
    """The terminal's width as :func:`shutil.get_terminal_size` gives it: ``COLUMNS``, else
    the width of the terminal behind standard output, else 80."""
    import sys

    try:
        columns = int(os.environ["COLUMNS"])
    except (KeyError, ValueError):
        columns = 0
    if columns <= 0:
        try:
            columns = os.get_terminal_size(sys.__stdout__.fileno()).columns
        except (AttributeError, ValueError, OSError):
            columns = 0
    return columns if columns > 0 else 80


def _console(stderr: bool = False):
    """rich's console on a terminal; plain text elsewhere (:mod:`camcal.cli._text`)."""
    import sys

    from camcal.cli._text import console

    def rich_console():
        from rich.console import Console

        con = Console(stderr=stderr, highlight=False, soft_wrap=True)
        # rich answers a closed pipe with SystemExit(1); camcal.cli.main ends quietly with 141
        con.on_broken_pipe = _raise_broken_pipe
        return con

    return console(sys.stderr if stderr else sys.stdout, rich_console)


def _raise_broken_pipe() -> None:
    raise BrokenPipeError("standard output was closed by its reader")


def _expand_images(patterns: Sequence[str]) -> list[Path]:
    """Paths from the command line (:func:`camcal.workflow.sources.expand_images`)."""
    from camcal.workflow.sources import expand_images

    return expand_images(patterns)


def _has_video(images) -> bool:
    from camcal.workflow.sources import has_video

    return has_video(images)


def _check_output(path: str | None, what: str = "output") -> Path | None:
    """Fail before any work when the output cannot be written.

    ``-`` is standard output (returned as ``Path("-")``; :func:`camcal.io.atomic_write_bytes`
    writes it there). A symlink is checked at its target, a device or FIFO as itself (both
    are written through, never replaced).
    """
    if path is None:
        return None
    if str(path) == STDOUT:
        return Path(STDOUT)
    p = Path(path)
    if p.is_dir():
        raise InputError(f"{what} {p} is a folder; give a file name")
    if p.exists() and not p.is_file():  # a device or FIFO: written in place
        if not os.access(p, os.W_OK):
            raise InputError(f"cannot write {p}: not writable")
        return p
    target = Path(os.path.realpath(p))
    folder = target.parent
    if not folder.is_dir():
        shown = f"{folder} (where the link {p} points)" if p.is_symlink() else folder
        raise InputError(f"cannot write {p}: folder {shown} does not exist; create it first")
    if target.exists() and not os.access(target, os.W_OK):
        raise InputError(f"cannot write {p}: {target} is read-only")
    if not os.access(folder, os.W_OK):
        raise InputError(f"cannot write {p}: folder {folder} is not writable")
    return p


def _info_console(out: Path | None):
    """Where a command's messages go: standard error when its output file is standard
    output (``-o -``), so the file stays clean; standard output otherwise."""
    return _console(stderr=out is not None and str(out) == STDOUT)


def _check_format_holds(model: str, fmt: str) -> None:
    """Fail early when ``fmt`` can never hold ``model`` (whatever values it ends up with)."""
    import numpy as np

    from camcal import io, models
    from camcal.camera import Camera

    if fmt in io.NATIVE_FORMATS:  # the probe would only import PyYAML before detection
        return
    lens = models.get(model)
    probe = Camera(
        lens,
        params=np.concatenate([[1.0, 1.0, 0.0, 0.0, 0.0], np.zeros(lens.n_dist)]),
        image_size=(2, 2),
    )
    io.dumps_camera(probe, fmt)


def _parse_target(spec: str):
    from camcal.targets import parse

    return parse(spec)


class _NoProgress:
    """The progress bar where there is no terminal to draw it on: nothing."""

    def __enter__(self):
        return self

    def __exit__(self, *exc) -> None:
        return None

    def add_task(self, *args, **kwargs) -> int:
        return 0

    def update(self, *args, **kwargs) -> None:
        return None

    def advance(self, *args, **kwargs) -> None:
        return None


def _progress(console, label: str):
    if not console.is_terminal:
        return _NoProgress()
    from rich.progress import BarColumn, MofNCompleteColumn, Progress, TextColumn, TimeElapsedColumn

    prog = Progress(
        TextColumn(label),
        BarColumn(),
        MofNCompleteColumn(),
        TimeElapsedColumn(),
        console=console,
        transient=True,
    )
    return prog


def _detect(images, spec: str, console, quiet: bool = False, workers: int | None = None,
            every: int = 1, max_frames: int | None = None):
    """Run camcal.detect with a progress bar (on stderr when ``console`` is None). Videos in
    ``images`` give one detection per frame; the bar then counts frames."""
    import sys

    from camcal.detection import detect

    total = len(images)
    kw = {"workers": workers, "every": every, "max_frames": max_frames}
    # no bar when stderr is no terminal: decided before rich is imported, which a script or a
    # pipe then never pays for
    if quiet or (console is None and not sys.stderr.isatty()):
        return detect(images, spec, **kw)
    if console is None:
        console = _console(stderr=True)
    if not console.is_terminal:
        return detect(images, spec, **kw)
    with _progress(console, "detecting") as prog:
        task = prog.add_task("detect", total=total)

        def cb(done, n, d):
            prog.update(task, completed=done, total=n)

        return detect(images, spec, progress=cb, **kw)


def _triage(images, spec: str, console, options=None, workers: int | None = None,
            every: int = 1, max_frames: int | None = None):
    """Run camcal.capture.triage with a progress line on a terminal: frames, frames/s, boards
    found, kept."""
    from camcal.capture import triage

    kw = {"options": options, "workers": workers, "every": every, "max_frames": max_frames}
    if console is None or not console.is_terminal:
        return triage([str(p) for p in images], spec, **kw)
    from rich.progress import BarColumn, MofNCompleteColumn, Progress, TextColumn

    columns = (TextColumn("triage"), BarColumn(), MofNCompleteColumn(),
               TextColumn("{task.fields[line]}"))
    with Progress(*columns, console=console, transient=True) as prog:
        task = prog.add_task("triage", total=None, line="")
        state = {"shown": 0.0}

        def cb(stats):
            if stats.seconds - state["shown"] >= 0.1 or stats.frames == stats.total:
                state["shown"] = stats.seconds
                prog.update(task, completed=stats.frames, total=stats.total or None,
                            line=f"{stats.fps:.0f} frames/s, {stats.boards} boards, "
                            f"{stats.kept} kept")

        return triage([str(p) for p in images], spec, progress=cb, **kw)


def _each_image_job(jobs, label: str, work, describe) -> list[str]:
    """Run ``work(job)`` for each job under a progress bar on stderr; a job whose image cannot
    be read or written (:class:`InputError`) is listed as ``"{describe(job)}: {reason}"`` and
    the others still run. Returns those lines."""
    failed = []
    with _progress(_console(stderr=True), label) as prog:
        task = prog.add_task(label, total=len(jobs))
        for job in jobs:
            try:
                work(job)
            except InputError as exc:
                failed.append(f"{describe(job)}: {exc}")
            prog.advance(task)
    return failed


def _exit_after(command: str, failed: Sequence[str]) -> int:
    """Exit code of a command that wrote what it could: 2 (bad input) when some inputs failed,
    each named on stderr."""
    import sys

    for f in failed:
        print(f"camcal {command}: {f}", file=sys.stderr)
    return EXIT_BAD_INPUT if failed else EXIT_OK


def _source_name(src) -> str:
    return Path(src).name if isinstance(src, str | os.PathLike) else f"image {src}"


def _failures(dets) -> list[tuple[str, str]]:
    return [(str(d.source), d.reason or "not found") for d in dets if not d.ok]


def _print_failures(console, fails) -> None:
    if fails:
        console.print(f"[yellow]{len(fails)} image(s) without a target:[/]")
        for src, why in fails:
            console.print(f"  {src}: {why}")


def _views(dets):
    """The found detections and their image size
    (:func:`camcal.workflow.sources.found_views`)."""
    from camcal.workflow.sources import found_views

    return found_views(dets)


def _interval_text(lh) -> str:
    import math

    lo, hi = (f"{x:.4g}" if x is not None and math.isfinite(x) else "unbounded" for x in lh)
    # "[unbounded, ...]" is a tag to rich's markup (a bracket then a lowercase letter) and
    # would vanish: escaped, as rich.markup.escape does (a bracket before a digit or a minus
    # sign is no tag, and an escape there would show)
    return ("\\" if lo[0].islower() else "") + f"[{lo}, {hi}]"


def _param_table(cam: Camera, std: dict | None, truth: Camera | None = None, title: str = "",
                 std_views: dict | None = None, intervals: dict | None = None):
    """Parameters with their classical one sigma and, when given, the view-robust one (the
    honest figure on real images, where residuals are correlated within views) and the
    profile-likelihood +-2 sigma interval (``name -> (low, high)``)."""
    from camcal.cli._text import Table

    t = Table(title=title or None, show_edge=False, header_style="bold")
    t.add_column("parameter")
    if truth is not None:
        t.add_column("truth", justify="right")
    t.add_column("value", justify="right")
    t.add_column("+- 1 sigma" if not std_views else "+- sigma classical", justify="right")
    if std_views:
        t.add_column("+- sigma view-robust", justify="right")
    if intervals:
        t.add_column("profile +-2 sigma", justify="right")
    if truth is not None:
        t.add_column("error / sigma", justify="right")
    fixed = "fixed" if std is not None else ""
    for name, v in zip(cam.param_names, cam.params, strict=True):
        s = (std or {}).get(name)
        sig = f"{s:.3g}" if s is not None else fixed
        row = [name]
        if truth is not None:
            row.append(f"{truth[name]:.6g}")
        row += [f"{v:.6g}", sig]
        if std_views:
            sv = std_views.get(name)
            row.append(f"{sv:.3g}" if sv is not None else fixed)
        if intervals:
            lh = intervals.get(name)
            row.append(_interval_text(lh) if lh is not None else fixed)
        if truth is not None:
            row.append(f"{(v - truth[name]) / s:+.2f}" if s else "")
        t.add_row(*row)
    return t


def _save_corners(dets, path: Path) -> None:
    from camcal.detection import save_corners

    try:
        save_corners(dets, path)
    except OSError as exc:
        raise InputError(
            f"cannot write {path}: {exc.strerror or exc}; choose a writable path"
        ) from None


def _load_corners(path: str, target: str | None = None):
    """The detections of a corners file, checked against ``--target``
    (:func:`camcal.workflow.sources.load_corners`)."""
    from camcal.workflow.sources import load_corners

    return load_corners(path, target)


def _parse_fix(values: Sequence[str] | None, estimate_skew: bool = False) -> tuple[str, ...]:
    """Names held fixed: skew (unless ``estimate_skew``) plus every ``--fix`` value."""
    out: list[str] = [] if estimate_skew else ["skew"]
    for v in values or ():
        out.extend(s.strip() for s in v.split(",") if s.strip() and s.strip() not in out)
    return tuple(out)


def _grammar() -> str:
    try:
        from camcal.targets import GRAMMAR

        return GRAMMAR
    except ImportError:  # pragma: no cover - targets always ships with camcal
        return ""


def _positive_int(text: str) -> int:
    try:
        n = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected a positive integer, got {text!r}") from None
    if n < 1:
        raise argparse.ArgumentTypeError(f"expected a positive integer, got {text!r}")
    return n


def _non_negative(unit: str):
    """An argparse type: a finite number >= 0 of ``unit`` ("pixels", "seconds")."""

    def parse(text: str) -> float:
        try:
            v = float(text)
        except ValueError:
            raise argparse.ArgumentTypeError(f"expected a number of {unit}, got {text!r}") \
                from None
        if not (math.isfinite(v) and v >= 0):
            raise argparse.ArgumentTypeError(f"expected a non-negative number of {unit}, got "
                                             f"{text!r}")
        return v

    parse.__name__ = unit  # what argparse names in "invalid <type> value"
    return parse


_pixels = _non_negative("pixels")
_seconds = _non_negative("seconds")


def _workers_option(p: argparse.ArgumentParser) -> None:
    p.add_argument(
        "--workers",
        type=_positive_int,
        default=None,
        help="detection threads (default: one per core)",
    )


def _read_image(path: Path):
    import cv2  # image I/O

    img = cv2.imread(str(path), cv2.IMREAD_UNCHANGED)
    if img is None:
        raise InputError(f"cannot read image {path} (not an image or unsupported format)")
    return img


def _encode_image(path: Path, img) -> bytes:
    import cv2  # image I/O

    ext = path.suffix.lower() if path.suffix.lower() in _IMAGE_EXT else ".png"
    ok, buf = cv2.imencode(ext, img)
    if not ok:
        raise InputError(f"cannot encode {path.name} as {ext}")
    return buf.tobytes()



def frame_number(path) -> int | None:
    """The frame number in an image's name (:func:`camcal.workflow.sources.frame_number`)."""
    from camcal.workflow.sources import frame_number as number

    return number(path)


def _make_folder(folder: Path) -> None:
    """Create an output folder (and its parents) or fail with the reason."""
    if not folder.exists():
        try:
            folder.mkdir(parents=True)
        except OSError as exc:
            raise InputError(f"cannot create {folder}: {exc.strerror or exc}") from None


def _warp_line(res) -> str | None:
    """The board's flex of a result fitted with ``board_warp`` (None without): each
    component +- one sigma, in the target's unit."""
    warp = getattr(res, "board_warp", None)
    if warp is None:
        return None
    std = dict(getattr(res, "board_warp_std", None) or {})
    parts = [f"{n} {v:.4g} +- {std.get(n, float('nan')):.2g}"
             for n, v in zip(("warp_x", "warp_y"), warp, strict=True)]
    return ("board flex (the centre out of the plane of the edges, target units): "
            + ", ".join(parts))
