"""``camcal calibrate``: one camera from images, a video or a corners file; a rig with
``--camera`` (:mod:`camcal.cli.rig`). The work (detections, calibration, checks, files, the
JSON) is :func:`camcal.workflow.run`'s, which each job of ``camcal batch`` runs too; this module
reads the options and prints. What one camera and a rig share is :mod:`camcal.cli._calibration`.
"""

from __future__ import annotations

import numpy as np

from camcal import io, models
from camcal.cli._calibration import _print_selection, _print_triage, hooks, outputs, plan, request
from camcal.cli._common import (
    _TARGET_HELP,
    EXIT_OK,
    RAW,
    _check_format_holds,
    _check_output,
    _failures,
    _grammar,
    _info_console,
    _param_table,
    _pixels,
    _positive_int,
    _print_failures,
    _seconds,
    _source_name,
    _warp_line,
    _workers_option,
)
from camcal.errors import InputError


def _run_calibration(ok, image_size, model, fix, robust, **options):
    """``camcal.calibrate`` on the found detections ``ok``, its warnings caught
    (:func:`camcal.workflow.run.calibrate_views`): ``(result, warnings)``."""
    from camcal.workflow.run import calibrate_views

    return calibrate_views(ok, image_size, model, fix=fix, robust=robust, **options)


def _worst(res, ok, n_views: int = 3, n_corners: int = 5):
    order = np.argsort(-np.nan_to_num(np.asarray(res.per_view_rms, dtype=float), nan=-1.0))
    views = [
        (_source_name(ok[i].source), float(res.per_view_rms[i]))
        for i in order[:n_views]
        if np.isfinite(res.per_view_rms[i])
    ]
    # the worst corners over every view at once: one norm per corner, one sort
    norms = [np.linalg.norm(np.asarray(r, dtype=float).reshape(-1, 2), axis=1)
             for r in res.residuals]
    flat = np.nan_to_num(np.concatenate(norms) if norms else np.zeros(0), nan=-1.0)
    view_of = np.repeat(np.arange(len(norms)), [len(n) for n in norms])
    index_of = np.concatenate([np.arange(len(n)) for n in norms]) if norms else view_of
    top = np.argsort(-flat, kind="stable")[:n_corners]
    corners = [(float(flat[k]), _source_name(ok[view_of[k]].source),
                int(ok[view_of[k]].ids[index_of[k]])) for k in top if flat[k] >= 0]
    return views, corners[:n_corners]


def _rms_all(res) -> float:
    from camcal.workflow.records import rms_all

    return rms_all(res)


def _result_json(res, ok, notes, out, fmt, target) -> dict:
    """The part of one camera's JSON that ``camcal demo --json`` shares
    (:func:`camcal.workflow.records.result_record`)."""
    from camcal.workflow.records import result_record

    return result_record(res, ok, notes, out, fmt, target)


def _print_result(con, res, ok, notes, fails) -> None:
    from camcal.cli._text import Table

    n_used = sum(p is not None for p in res.cam_from_board)
    con.print(
        f"[bold]model {res.camera.model}[/], {n_used} of {len(ok)} views, "
        f"rms {res.rms:.4f} px over the corners used ({_rms_all(res):.4f} px over all), "
        f"noise sigma {res.sigma:.4f} px; {res.message}"
    )
    con.print(_param_table(res.camera, res.std, std_views=res.std_views or None,
                           intervals=res.profile_interval or None))
    warp = _warp_line(res)
    if warp:
        con.print(warp)
    if res.model_ranking:
        con.print("model chosen by held-out reprojection error: " + ", ".join(
            f"{m['model']} {m['held_out_rms']:.4f} px" for m in res.model_ranking
            if m["held_out_rms"] is not None))
    if res.cross_validation:
        cv = res.cross_validation
        con.print(f"cross-validation: the two halves differ by {cv['ratio']:.2f} x their "
                  f"predicted uncertainty ({cv['difference_rms_px']:.3g} px RMS)")
    views, corners = _worst(res, ok)
    t = Table(title="worst views", show_edge=False, header_style="bold")
    t.add_column("image")
    t.add_column("rms px", justify="right")
    for name, v in views:
        t.add_row(name, f"{v:.4f}")
    con.print(t)
    t = Table(title="worst corners", show_edge=False, header_style="bold")
    t.add_column("image")
    t.add_column("corner id", justify="right")
    t.add_column("residual px", justify="right")
    for r, name, cid in corners:
        t.add_row(name, str(cid), f"{r:.4f}")
    con.print(t)
    if res.outliers:
        con.print(f"{len(res.outliers)} outlier(s) rejected:")
        for o in res.outliers[:10]:
            what = "whole view" if o.index is None else f"corner id {ok[o.view].ids[o.index]}"
            con.print(f"  {_source_name(ok[o.view].source)} {what}: {o.reason}")
        if len(res.outliers) > 10:
            con.print(f"  ... and {len(res.outliers) - 10} more")
    for n in notes:
        con.print(f"[yellow]warning:[/] {n}")
    _print_failures(con, fails)


def run(args) -> int:
    p = plan(args)
    if args.camera:
        from camcal.cli.rig import run_rig

        return run_rig(args, p)
    if not args.images and not args.corners:
        raise InputError("give IMAGES... or --corners FILE (see camcal calibrate --help)")
    if args.images and args.corners:
        raise InputError("give either IMAGES... or --corners FILE, not both")
    if args.max_offset is not None:
        raise InputError("--max-offset pairs the videos of a rig by time; give the cameras "
                         "with --camera NAME VIDEO")
    auto = args.model.lower() == "auto"
    lens = None if auto else models.get(args.model)
    out = _check_output(args.output)
    fmt = None
    if out is not None:
        fmt = args.format or io.format_from_path(out)
        if lens is not None:
            _check_format_holds(lens.name, fmt)
    from camcal import workflow

    req = request(args, p, images=args.images, corners=args.corners)
    oc = workflow.run(req, outputs(p, out, fmt), **hooks(args))
    if args.json:
        import json

        print(json.dumps(workflow.to_json(oc), indent=2))
    else:
        _print_text(oc)
    return EXIT_OK


def _print_text(oc) -> None:
    from camcal.workflow.records import detection_warnings

    out, dets = oc.output, oc.gathered.detections
    con = _info_console(oc.outputs.path(oc.outputs.camera))
    if oc.gathered.triage is not None:
        _print_triage(con, oc.gathered.triage)
    _print_selection(con, oc)
    _print_result(con, oc.result, oc.views, oc.notes, _failures(dets))
    for w in detection_warnings(dets)[:10]:
        for text in w["warnings"]:
            con.print(f"[yellow]warning:[/] {_source_name(w['source'])}: {text}")
    for n in oc.output_notes:
        con.print(f"[yellow]note:[/] {n}")
    if out is not None:
        con.print(f"wrote {out} ({oc.format})")
    else:
        con.print("no camera file written (give -o FILE to write one)")
    if oc.outputs.report is not None:
        con.print(f"wrote the report {oc.outputs.report}")


def add_parser(sub) -> None:
    """Declare the ``calibrate`` command."""
    raw = RAW
    fmt_names = ", ".join(io.FORMATS)
    d = sub.add_parser(
        "calibrate",
        formatter_class=raw,
        help="calibrate a camera from images or a corners file",
        description="Detect the target (or read a corners file), calibrate, print parameters "
        "+- one sigma, RMS and the worst views and corners, and write the camera file. A video "
        "is triaged as by camcal detect (frames without the board, blurred ones and near "
        "repeats of a kept pose are rejected) and calibrated from the kept frames that add most "
        "to the calibration (camcal.select_views: by the worst-case projection uncertainty; "
        "--max-views caps them, --all-frames detects and calibrates from every frame); a "
        "rig's videos are paired frame by frame, or by timestamp with --max-offset, and their "
        "moments triaged and selected alike (a camera's blurred view is left out of its "
        "moment).",
        epilog="examples:\n"
        "  camcal calibrate left*.jpg --target chessboard:9x6:0.03 --model opencv5 --fix k3 "
        "-o left.yaml\n"
        "  camcal calibrate capture.mp4 --target chessboard:9x6:0.03 -o cam.yaml\n"
        "  camcal calibrate --camera left left.mp4 --camera right right.mp4 "
        "--target chessboard:9x6:0.03 --max-offset 0.005 -o rig.yaml\n"
        "  camcal calibrate --corners corners.json --model fisheye -o cam.yaml --format kalibr\n"
        "  camcal calibrate --camera left left*.jpg --camera right right*.jpg "
        "--target chessboard:9x6:0.03 --fix k3 -o rig.yaml\n"
        "  camcal calibrate imgs/*.png --target charuco:11x8:0.015:0.011:DICT_5X5_100 "
        "--robust huber --json\n\n"
        f"models: {', '.join(models.names())}\nformats: {fmt_names}\n\n" + _grammar(),
    )
    d.add_argument("images", nargs="*", metavar="IMAGE")
    d.add_argument("--corners", help="corners file from `camcal detect` instead of images")
    d.add_argument(
        "--camera",
        nargs="+",
        action="append",
        metavar=("NAME", "SOURCE"),
        help="a camera of a rig: its name, then its images (the files that follow, as the "
        "shell expands left*.jpg, or a quoted pattern 'left*.jpg'), its video, or its corners "
        "file (.json); "
        "repeat for each camera, the first defines the rig frame; images are matched by the "
        "number in the file names, videos by frame index (or timestamp, --max-offset)",
    )
    d.add_argument(
        "--allow-unpaired",
        action="store_true",
        help="with --camera: skip frames that not every camera has instead of failing",
    )
    _add_frame_options(d)
    d.add_argument("--target", help=_TARGET_HELP)
    d.add_argument(
        "--model",
        default="opencv5",
        help="lens model (default opencv5), or auto (chosen by held-out reprojection error; "
        "a rig takes NAME=MODEL,...): " + ", ".join(models.names()),
    )
    _add_calibration_options(d)
    d.add_argument("-o", "--output", help="camera file to write")
    d.add_argument(
        "--format",
        choices=list(io.FORMATS),
        default=None,
        help="file format (default: from the file name; .yaml is native)",
    )
    d.add_argument("--json", action="store_true", help="print a machine-readable result")
    _workers_option(d)
    d.set_defaults(func=run)




def _add_calibration_options(d) -> None:
    """The options of the calibration itself (one camera or a rig alike)."""
    d.add_argument(
        "--cross-validate",
        action="store_true",
        help="also calibrate two halves of the views and compare them against their predicted "
        "uncertainty (a warning when the model is too lean)",
    )
    d.add_argument(
        "--profile",
        action="store_true",
        help="also compute the profile-likelihood +-2 sigma interval of every intrinsic (honest "
        "where the linearised sigma is not, as for the rational model's coefficients; "
        "about 5-12x the time of the calibration: 0.1-1.3 s at 25 views)",
    )
    d.add_argument(
        "--board-warp",
        action="store_true",
        help="also fit the board's flex (mrcal's two-parameter warp: the board's centre "
        "standing out of the plane of its edges along x and y, in the target's unit, with "
        "its sigma); for a printed board on a plate that is not quite flat",
    )
    d.add_argument(
        "--no-reject",
        action="store_true",
        help="keep every corner (no outlier stage)",
    )
    d.add_argument("--report", metavar="HTML", help="also write the HTML calibration report")
    d.add_argument(
        "--fix",
        action="append",
        metavar="NAMES",
        help="parameters or groups held fixed besides skew, comma separated or "
        "repeated, e.g. --fix k3 or --fix k3,tangential or --fix principal_point",
    )
    d.add_argument(
        "--estimate-skew",
        action="store_true",
        help="estimate the skew too (held at 0 by default)",
    )
    d.add_argument(
        "--robust",
        choices=["none", "huber", "cauchy"],
        default=None,
        help="robust loss (default none)",
    )


def _add_frame_options(d) -> None:
    """The options that thin the images or frames and tune a video's triage and selection."""
    d.add_argument("--every", type=_positive_int, default=1, metavar="N",
                   help="look at every N-th image or frame only (default: all)")
    d.add_argument("--max-frames", type=_positive_int, default=None, metavar="N",
                   help="look at the first N images or frames (after --every)")
    d.add_argument("--all-frames", action="store_true",
                   help="videos: detect in every frame and calibrate from every detection, "
                   "without triage or view selection")
    d.add_argument("--max-views", type=_positive_int, default=None, metavar="N",
                   help="videos: calibrate from at most N selected views (default: until a "
                   "view adds less than 1%% to the worst-case projection uncertainty)")
    d.add_argument("--max-blur", type=_pixels, default=None, metavar="PX",
                   help="videos: largest motion blur of a kept frame, pixels (default 3)")
    d.add_argument("--min-move", type=_pixels, default=None, metavar="PX",
                   help="videos: how far the corners must move from every kept frame for a "
                   "new one to be kept, pixels (default 5%% of the image diagonal)")
    d.add_argument("--max-offset", type=_seconds, default=None, metavar="SECONDS",
                   help="with --camera and videos: pair frames by timestamp, at most SECONDS "
                   "apart (free-running cameras; default: by frame index)")
