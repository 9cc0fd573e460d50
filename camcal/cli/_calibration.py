"""What ``camcal calibrate`` does alike for one camera and for a rig (``--camera``): the
options, the calibration with its warnings, the checks of the result, the report, the JSON.

:mod:`camcal.cli.calibrate` (the command, one camera) and :mod:`camcal.cli.rig` (``--camera``)
both use it; neither imports the other's internals (``calibrate`` hands a rig to
:func:`camcal.cli.rig.run_rig`).
"""

from __future__ import annotations

import warnings
from pathlib import Path

from camcal._dataclass import dataclass
from camcal.cli._common import _check_output, _parse_fix
from camcal.errors import CalibrationError

__all__ = ["Plan", "calibrate_quietly", "check_result", "command_line", "plan", "result_json",
           "write_report"]


@dataclass(frozen=True)
class Plan:
    """The calibration the command line asks for, checked before any image is read.

    Attributes
    ----------
    options : dict
        Keyword options of :func:`camcal.calibrate` and :func:`camcal.calibrate_rig` alike:
        ``fix``, ``robust``, ``reject``, ``cross_validate``, ``profile``.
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
    }
    return Plan(options, _check_output(args.report, "report"))


def calibrate_quietly(fn, *args, **kwargs):
    """``fn(*args, **kwargs)`` (``camcal.calibrate`` or ``camcal.calibrate_rig``) with its
    warnings caught: ``(result, every warning's text once)``."""
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        res = fn(*args, **kwargs)
    notes = [str(w.message) for w in caught]
    for w in getattr(res, "warnings", None) or ():
        if w not in notes:
            notes.append(w)
    return res, notes


def check_result(res) -> None:
    """Exit 1 (CalibrationError) when the solver did not converge, or when a camera's result
    cannot be right (:func:`camcal.calibration.summary.implausible`): nothing is written then,
    as a camera file that cannot be right is worse than none."""
    from camcal.calibration.summary import implausible

    rr = getattr(res, "rig_result", res)
    if not rr.success:
        raise CalibrationError(f"the solver did not converge ({rr.status}: {rr.message})")
    several = len(rr.camera_results) > 1
    problems = [(f"camera {n}: " if several else "") + p
                for n, cr in rr.camera_results.items() for p in implausible(cr)]
    if problems:
        raise CalibrationError("the result is implausible: " + "; ".join(problems))


def write_report(res, p: Plan, corners) -> None:
    """The HTML report, when asked for (``--report``)."""
    if p.report is not None:
        from camcal.report import write_report as write

        write(res, p.report, corners=corners, command=p.command)


def result_json(res, p: Plan) -> dict:
    """The keys the JSON of one camera and of a rig share: the whole result
    (``RigResult.to_dict``, which ``camcal report result.json`` reads back) and the command."""
    return {"result": res.to_dict(), "command": p.command}
