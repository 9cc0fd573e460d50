"""``camcal calibrate``: one camera from images or a corners file; a rig with ``--camera``
(:mod:`camcal.cli.rig`). What both do alike (options, warnings, checks, report, JSON) is
:mod:`camcal.cli._calibration`.
"""

from __future__ import annotations

import numpy as np

from camcal import io, models
from camcal.cli._calibration import (
    Plan,
    calibrate_quietly,
    check_result,
    plan,
    result_json,
    write_report,
)
from camcal.cli._common import (
    _TARGET_HELP,
    EXIT_OK,
    RAW,
    _check_format_holds,
    _check_output,
    _detect,
    _expand_images,
    _failures,
    _grammar,
    _info_console,
    _load_corners,
    _param_table,
    _parse_target,
    _print_failures,
    _source_name,
    _views,
    _workers_option,
)
from camcal.errors import InputError


def _run_calibration(ok, image_size, model, fix, robust, **options):
    """``camcal.calibrate`` on the found detections ``ok``, its warnings caught
    (:func:`~camcal.cli._calibration.calibrate_quietly`): ``(result, warnings)``."""
    from camcal.calibration import calibrate

    return calibrate_quietly(calibrate, [d.object_points for d in ok], [d.pixels for d in ok],
                             image_size, model=model, fix=fix, robust=robust, **options)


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
    """RMS over every detected corner of the views used, rejected corners included."""
    r = np.concatenate([np.asarray(x, dtype=float).reshape(-1, 2) for x in res.residuals])
    r = r[np.all(np.isfinite(r), axis=1)]
    return float(np.sqrt(np.mean(np.sum(r**2, axis=1)))) if r.size else float("nan")


def _result_json(res, ok, notes, out, fmt, target) -> dict:
    cf = io.CameraFile(
        camera=res.camera,
        std=dict(res.std),
        rms=float(res.rms),
        n_views=int(sum(p is not None for p in res.cam_from_board)),
        target=target,
    )
    d = {
        "camera": io.native.to_mapping(cf),
        "rms": float(res.rms),
        "rms_all_corners": _rms_all(res),
        "status": res.status,
        "std": {k: float(v) for k, v in res.std.items()},
        "std_views": {k: float(v) for k, v in res.std_views.items()},
        "noise_sigma": float(res.sigma),
        "model_error": list(res.model_error),
        "rejected_regions": res.rejected_regions,
        "validity": res.validity,
        "cross_validation": res.cross_validation,
        "profile_interval": _intervals(res.profile_interval),
        "profile_interval_views": _intervals(res.profile_interval_views),
        "model_ranking": res.model_ranking,
        "views": [
            {
                "source": str(ok[i].source),
                "rms": None if not np.isfinite(v) else float(v),
                "corners": int(ok[i].n),
            }
            for i, v in enumerate(np.asarray(res.per_view_rms, dtype=float))
        ],
        "outliers": [
            {"source": str(ok[o.view].source), "index": o.index, "reason": o.reason}
            for o in res.outliers
        ],
        "warnings": notes,
        "output": None if out is None else {"path": str(out), "format": fmt},
    }
    return d


def _intervals(d: dict) -> dict | None:
    """``name -> [low, high]`` with None for an unbounded side; None when not computed."""
    if not d:
        return None
    return {n: [float(x) if np.isfinite(x) else None for x in lh] for n, lh in d.items()}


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
    auto = args.model.lower() == "auto"
    lens = None if auto else models.get(args.model)
    out = _check_output(args.output)
    fmt = None
    if out is not None:
        fmt = args.format or io.format_from_path(out)
        if lens is not None:
            _check_format_holds(lens.name, fmt)
    dets, target = _sources(args)
    ok, size = _views(dets)
    _stop_if_board_larger(dets, args.workers)
    res, notes = _run_calibration(ok, size, "auto" if auto else lens.name, **p.options)
    check_result(res)
    notes_out = []
    if out is not None:
        # a format that cannot hold the result gets the native file beside it, not nothing
        out, fmt, why = io.save_camera_or_native(res, out, fmt, target=target)
        if why:
            notes_out.append(why)
        notes_out += io.format_notes(res.camera, fmt)
    write_report(res, p, ok)
    if args.json:
        _print_json(res, ok, notes, (out, fmt, target, notes_out), args, p, dets)
    else:
        _print_text(res, ok, notes, (out, fmt, notes_out), p, dets)
    return EXIT_OK


def _sources(args) -> tuple[list, str | None]:
    """The detections of IMAGES (detected here) or of --corners, and the target."""
    if args.corners:
        dets = _load_corners(args.corners, args.target)
        return dets, args.target or next((d.target for d in dets if d.target), None)
    if not args.target:
        raise InputError("--target SPEC is needed with images, e.g. --target chessboard:9x6:0.025")
    _parse_target(args.target)
    images = _expand_images(args.images)
    dets = _detect([str(p) for p in images], args.target, None, quiet=args.json,
                   workers=args.workers)
    return dets, args.target


def _print_json(res, ok, notes, written, args, p: Plan, dets) -> None:
    import json

    out, fmt, target, notes_out = written
    d = _result_json(res, ok, notes, out, fmt, target)
    from camcal.report import json_details

    d["details"] = json_details(res, ok)
    d["corners_file"] = args.corners
    d["output_notes"] = notes_out
    d["detection_warnings"] = _detection_warnings(dets)
    d.update(result_json(res, p))
    print(json.dumps(d, indent=2))


def _print_text(res, ok, notes, written, p: Plan, dets) -> None:
    out, fmt, notes_out = written
    con = _info_console(out)
    _print_result(con, res, ok, notes, _failures(dets))
    for w in _detection_warnings(dets)[:10]:
        for text in w["warnings"]:
            con.print(f"[yellow]warning:[/] {_source_name(w['source'])}: {text}")
    for n in notes_out:
        con.print(f"[yellow]note:[/] {n}")
    if out is not None:
        con.print(f"wrote {out} ({fmt})")
    else:
        con.print("no camera file written (give -o FILE to write one)")
    if p.report is not None:
        con.print(f"wrote the report {p.report}")


def _stop_if_board_larger(dets, workers) -> None:
    """Exit 2 (bad input) when most images show a chessboard larger than --target."""
    from camcal.detection import check_board_size

    check = check_board_size(dets, workers=workers)
    if check.larger:
        raise InputError(check.message)


def _detection_warnings(dets) -> list[dict]:
    """Per image, what the detector warned about (dropped corners, a board larger than the
    spec)."""
    return [{"source": d.source if isinstance(d.source, int) else str(d.source),
             "warnings": list(d.warnings)} for d in dets if d.warnings]


def add_parser(sub) -> None:
    """Declare the ``calibrate`` command."""
    raw = RAW
    fmt_names = ", ".join(io.FORMATS)
    d = sub.add_parser(
        "calibrate",
        formatter_class=raw,
        help="calibrate a camera from images or a corners file",
        description="Detect the target (or read a corners file), calibrate, print parameters "
        "+- one sigma, RMS and the worst views and corners, and write the camera file.",
        epilog="examples:\n"
        "  camcal calibrate left*.jpg --target chessboard:9x6:0.03 --model opencv5 --fix k3 "
        "-o left.yaml\n"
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
        "shell expands left*.jpg, or a quoted pattern 'left*.jpg') or its corners file (.json); "
        "repeat for each camera, the first defines the rig frame; frames are matched by the "
        "number in the file names",
    )
    d.add_argument(
        "--allow-unpaired",
        action="store_true",
        help="with --camera: skip frames that not every camera has instead of failing",
    )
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
