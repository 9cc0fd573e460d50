"""``camcal calibrate --camera NAME SOURCE... ...``: a stereo pair or rig from the command line.

Each ``--camera`` takes the camera's name, then its images (the files that follow it, as the
shell expands ``left*.jpg``, or a quoted pattern that is globbed here), its video, or its
corners file. Images are matched across cameras by the number in the file name (``left07.jpg``
with ``right07.jpg``; the last run of digits in the name, without its extension,
:func:`camcal.workflow.sources.match_frames`); videos by frame index, or by timestamp within
``--max-offset`` seconds. The work is :func:`camcal.workflow.run`'s; the options are those of
one camera (:mod:`camcal.cli._calibration`).
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from camcal.cli._calibration import Plan, hooks, outputs, request
from camcal.cli._common import EXIT_OK, _check_output, _console, _param_table, _warp_line
from camcal.errors import InputError
from camcal.workflow.sources import frame_number, match_frames

__all__ = ["frame_number", "match_frames", "run_rig"]


def _camera_args(args) -> list[tuple[str, list[str]]]:
    """``(name, sources)`` of each ``--camera NAME SOURCE...``."""
    cams = []
    for given in args.camera:
        if len(given) < 2:
            raise InputError(f"--camera {given[0]} names no images: give --camera NAME "
                             "IMAGE... (or a quoted pattern, or its corners file)")
        cams.append((given[0], list(given[1:])))
    names = [n for n, _ in cams]
    if len(set(names)) != len(names):
        raise InputError(f"camera names must differ, got {names}")
    return cams


def run_rig(args, p: Plan) -> int:
    """``camcal calibrate --camera ...`` with the options ``p`` (:func:`~camcal.cli.
    _calibration.plan` of ``args``)."""
    from camcal import workflow

    if args.images or args.corners:
        raise InputError("with --camera give each camera's images (or corners file) as "
                         "--camera NAME SOURCE..., not as IMAGES or --corners")
    # a rig format may write a folder (OpenCV's two files, one ROS file per camera)
    if args.output and (args.output.endswith("/") or Path(args.output).is_dir()):
        out = Path(args.output)
    else:
        out = _check_output(args.output)
    req = request(args, p, cameras=_camera_args(args))
    oc = workflow.run(req, outputs(p, out, args.format),
                      **hooks(args, _console(stderr=True)))
    if args.json:
        import json

        print(json.dumps(workflow.to_json(oc), indent=2))
        return EXIT_OK
    con = _console()
    if oc.gathered.triage is not None or oc.selection is not None or oc.selection_note:
        from camcal.cli._calibration import _print_selection, _print_triage

        if oc.gathered.triage is not None:
            _print_triage(con, oc.gathered.triage)
        _print_selection(con, oc)
    _print_rig(con, oc.result, oc.gathered.numbers, oc.notes)
    for f, what in oc.written:
        if what == "corners file":
            con.print(f"wrote {f} (the detections, for camcal report and recalibration)")
    if oc.output is not None:
        con.print(f"wrote {oc.output}")
    if p.report is not None:
        con.print(f"wrote the report {p.report}")
    return EXIT_OK


def _print_rig(con, res, numbers, notes) -> None:
    from camcal.cli._text import Table

    names = list(res.rig.names)
    con.print(f"[bold]rig of {len(names)} cameras[/], {len(numbers)} frames, rms {res.rms:.4f} px; "
              f"{res.message}")
    for n in names:
        std = res.std.get(n) or {}
        con.print(_param_table(res.cameras[n], std, title=f"camera {n} "
                               f"(rms {res.per_camera_rms[n]:.4f} px)"))
    warp = _warp_line(res)
    if warp:
        con.print(warp)
    t = Table(title=f"camera poses relative to {names[0]}", show_edge=False,
              header_style="bold")
    for col in ("camera", "baseline", "rotation deg (rx, ry, rz) +- 1 sigma",
                "translation (tx, ty, tz) +- 1 sigma"):
        t.add_column(col)
    for n in names[1:]:
        s = res.std.get(n, {})
        pose = res.rig.pose(names[0], n)
        rot = ", ".join(f"{v:.4f} +- {s.get(k, float('nan')):.2g}"
                        for v, k in zip(np.degrees(pose.rvec), ("rx", "ry", "rz"), strict=True))
        tr = ", ".join(f"{v:.5g} +- {s.get(k, float('nan')):.2g}"
                       for v, k in zip(pose.t, ("tx", "ty", "tz"), strict=True))
        t.add_row(n, f"{res.rig.baseline(names[0], n):.6g}", rot, tr)
    con.print(t)
    worst = np.argsort(-np.nan_to_num(np.nanmax(res.per_frame_rms, axis=1), nan=-1.0))[:3]
    t = Table(title="worst frames", show_edge=False, header_style="bold")
    t.add_column("frame")
    for n in names:
        t.add_column(f"{n} rms px", justify="right")
    for k in worst:
        t.add_row(str(numbers[k]), *(("-" if not np.isfinite(v) else f"{v:.4f}")
                                      for v in res.per_frame_rms[k]))
    con.print(t)
    for n in notes:
        con.print(f"[yellow]warning:[/] {n}")
