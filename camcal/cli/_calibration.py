"""What ``camcal calibrate`` does alike for one camera and for a rig (``--camera``): the
options, read into the library's :class:`camcal.workflow.Request` and :class:`camcal.workflow.
Outputs`, and the detection with its progress bar. The work itself (detections, calibration,
checks, files, JSON) is :mod:`camcal.workflow`'s, which a batch's jobs run too.

:mod:`camcal.cli.calibrate` (the command, one camera) and :mod:`camcal.cli.rig` (``--camera``)
both use it; neither imports the other's internals (``calibrate`` hands a rig to
:func:`camcal.cli.rig.run_rig`).
"""

from __future__ import annotations

from pathlib import Path

from camcal._dataclass import dataclass
from camcal.cli._common import _check_output, _console, _detect, _parse_fix, _triage
from camcal.workflow import Outputs, Request, calibrate_quietly, check_result

__all__ = ["Plan", "calibrate_quietly", "check_result", "command_line", "hooks", "outputs",
           "plan", "request"]


@dataclass(frozen=True)
class Plan:
    """The calibration the command line asks for, checked before any image is read.

    Attributes
    ----------
    options : dict
        Keyword options of :func:`camcal.calibrate` and :func:`camcal.calibrate_rig` alike:
        ``fix``, ``robust``, ``reject``, ``cross_validate``, ``profile``, ``board_warp``.
    report : Path or None
        The HTML report to write.
    """

    options: dict
    report: Path | None

    @property
    def command(self) -> str:
        """The command line, as the report and the JSON record it."""
        return command_line()


def command_line() -> str:
    import shlex
    import sys

    return "camcal " + " ".join(shlex.quote(a) for a in sys.argv[1:])


def plan(args) -> Plan:
    """The options of ``args`` (one camera or a rig: the same)."""
    options = {
        "fix": _parse_fix(args.fix, args.estimate_skew),
        "robust": None if args.robust in (None, "none") else args.robust,
        "reject": not args.no_reject,
        "cross_validate": args.cross_validate,
        "profile": args.profile,
        "board_warp": args.board_warp,
    }
    return Plan(options, _check_output(args.report, "report"))


def request(args, p: Plan, **sources) -> Request:
    """The library's request for ``args``: ``sources`` are ``images=``, ``corners=`` or
    ``cameras=``."""
    return Request(**sources, target=args.target, model=args.model, **p.options,
                   allow_unpaired=args.allow_unpaired, every=args.every,
                   max_frames=args.max_frames, all_frames=args.all_frames,
                   max_views=args.max_views,
                   max_blur=args.max_blur, min_move=args.min_move,
                   max_offset=args.max_offset, workers=args.workers)


def outputs(p: Plan, camera, fmt) -> Outputs:
    """The files ``args`` asks for: ``camera`` (``-o``, checked) in format ``fmt``, the
    report, and the command line they record."""
    return Outputs(camera=None if camera is None else str(camera), format=fmt,
                   report=None if p.report is None else str(p.report), command=p.command)


def hooks(args, console=None) -> dict:
    """The detection and triage of the workflow with the command line's progress bar (on
    standard error; none with ``--json``)."""

    def detect(images, target, **kw):
        return _detect(images, target, console, quiet=args.json, **kw)

    def triage(images, target, options=None, **kw):
        return _triage(images, target, None if args.json else _console(stderr=True), options,
                       **kw)

    return {"detect": detect, "triage": triage}


def _print_triage(con, res) -> None:
    """What triage of a video judged: frames, boards, kept, and why the others went."""
    s = res.stats
    why = ", ".join(f"{n} {k}" for k, n in sorted(s.rejected.items(), key=lambda kv: -kv[1]))
    con.print(f"judged {s.frames} frame(s) in {s.seconds:.1f} s: {s.boards} with the board, "
              f"{s.kept} kept" + (f"; rejected: {why}" if why else ""))


def _print_selection(con, oc) -> None:
    """A video's view selection: what was kept and why (or why there was none)."""
    if oc.selection is not None:
        for line in oc.selection.lines():
            con.print(f"selection: {line}")
    elif oc.selection_note:
        con.print(f"[yellow]note:[/] {oc.selection_note}")
