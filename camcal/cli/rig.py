"""``camcal calibrate --camera NAME SOURCE... ...``: a stereo pair or rig from the command line.

Each ``--camera`` takes the camera's name, then its images (the files that follow it, as the
shell expands ``left*.jpg``, or a quoted pattern that is globbed here) or its corners file. Frames
are matched across cameras by the number in the file name (``left07.jpg`` with ``right07.jpg``;
the last run of digits in the name, without its extension). The options, the checks of the
result, the report and the JSON are those of one camera (:mod:`camcal.cli._calibration`).
"""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np

from camcal.cli._calibration import (
    Plan,
    calibrate_quietly,
    check_result,
    result_json,
    write_report,
)
from camcal.cli._common import (
    EXIT_OK,
    _check_output,
    _console,
    _detect,
    _expand_images,
    _load_corners,
    _param_table,
    _parse_target,
    frame_number,
)
from camcal.errors import InputError

__all__ = ["frame_number", "match_frames", "run_rig"]


def match_frames(per_camera: dict, allow_unpaired: bool = False):
    """Align each camera's detections by frame number.

    Parameters
    ----------
    per_camera : dict name -> list of Detection
    allow_unpaired : bool
        Skip frames that not every camera has instead of failing.

    Returns
    -------
    numbers : list of int
        The frame numbers, sorted.
    views : dict name -> list of Detection (or None where that camera has no such frame)

    Raises
    ------
    InputError
        A file without a number, two files with the same number, or (unless
        ``allow_unpaired``) frames that some camera lacks - listed in one message.
    """
    by_cam = {}
    for name, dets in per_camera.items():
        table = {}
        for d in dets:
            k = frame_number(d.source)
            if k is None:
                raise InputError(f"camera {name}: {d.source} has no frame number in its name; "
                                 "name the images like left07.jpg / right07.jpg")
            if k in table:
                raise InputError(f"camera {name}: {table[k].source} and {d.source} both have "
                                 f"frame number {k}; give each frame once")
            table[k] = d
        by_cam[name] = table
    every = sorted(set().union(*(set(t) for t in by_cam.values())))
    missing = {name: [k for k in every if k not in t] for name, t in by_cam.items()}
    unpaired = {}
    for name, t in by_cam.items():
        for k in every:
            if k in t and any(k not in o for o in by_cam.values()):
                unpaired.setdefault(name, []).append(str(t[k].source))
    if unpaired and not allow_unpaired:
        parts = "; ".join(f"{name}: {', '.join(files)}" for name, files in unpaired.items())
        raise InputError(
            f"{sum(len(v) for v in unpaired.values())} file(s) have no partner with the same "
            f"frame number in every camera ({parts}); add the missing images, or pass "
            "--allow-unpaired to skip them")
    numbers = [k for k in every if all(k in t for t in by_cam.values())]
    del missing
    return numbers, {name: [t[k] for k in numbers] for name, t in by_cam.items()}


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


def _sources(args, con):
    """Detections per camera from ``--camera NAME SOURCE...`` (images, patterns or one
    corners file), the target, and each camera's corners file (None where SOURCE was images)."""
    per, files = {}, {}
    target = args.target
    for name, sources in _camera_args(args):
        files[name] = None
        if len(sources) == 1 and sources[0].endswith(".json"):
            dets = _load_corners(sources[0])
            target = target or next((d.target for d in dets if d.target), None)
            files[name] = sources[0]
        else:
            if any(s.endswith(".json") for s in sources):
                raise InputError(f"--camera {name}: give its images or one corners file "
                                 "(.json), not both")
            if not args.target:
                raise InputError("--target SPEC is needed with images, e.g. "
                                 "--target chessboard:9x6:0.025")
            _parse_target(args.target)
            images = _expand_images(sources)
            dets = _detect([str(p) for p in images], args.target, con, quiet=args.json,
                           workers=args.workers)
        per[name] = dets
    return per, target, files


def _corners_files(out: Path, fmt, per: dict, files: dict) -> tuple[dict, list[Path]]:
    """Each camera's corners file for the native rig file, so that ``camcal report rig.yaml``
    can rebuild the residuals: the one given as SOURCE, else the detections written beside
    the rig file as ``<rig>.<camera>.corners.json``. Other formats hold no such reference:
    nothing is written for them."""
    from camcal.io.rig import rig_format_from_path

    try:
        f = fmt or rig_format_from_path(out)
    except InputError:  # a folder: the formats that write one hold no corners reference
        return {}, []
    if f not in ("native", "json") or str(out) == "-":
        return {}, []
    from camcal.detection import save_corners

    written = []
    out_files = dict(files)
    for name, dets in per.items():
        if files.get(name) is None:
            p = out.with_name(f"{out.stem}.{name}.corners.json")
            save_corners(dets, p)
            written.append(p)
            out_files[name] = str(p)
    return out_files, written


def _per_camera_option(value: str, names: list[str], option: str):
    """``opencv5`` (every camera) or ``left=opencv5,right=fisheye``."""
    if "=" not in value:
        return value
    out = {}
    for part in value.split(","):
        name, sep, v = part.partition("=")
        if not sep or name.strip() not in names:
            raise InputError(f"{option} {value!r}: give one value or NAME=VALUE for each camera "
                             f"of {names}")
        out[name.strip()] = v.strip()
    missing = [n for n in names if n not in out]
    if missing:
        raise InputError(f"{option} {value!r} names no value for camera(s) {missing}")
    return out


def _rig_json(res, numbers, out, fmt) -> dict:
    names = list(res.rig.names)
    cams = {}
    for n in names:
        cam = res.cameras[n]
        pose = res.rig.pose(names[0], n)
        cams[n] = {
            "model": cam.model,
            "image_size": list(cam.image_size),
            "params": dict(zip(cam.param_names, map(float, cam.params), strict=True)),
            "std": res.std.get(n, {}),
            "std_views": res.std_views.get(n, {}),
            "rms": float(res.per_camera_rms[n]),
            f"{n}_from_{names[0]}": {"rvec": pose.rvec.tolist(), "t": pose.t.tolist()},
            "baseline": res.rig.baseline(names[0], n),
        }
    frames = []
    for k, num in enumerate(numbers):
        row = {"frame": int(num)}
        for c, n in enumerate(names):
            v = res.per_frame_rms[k, c]
            row[n] = None if not np.isfinite(v) else float(v)
        frames.append(row)
    return {"cameras": cams, "rms": float(res.rms), "status": res.status, "frames": frames,
            "warnings": list(res.warnings),
            "output": None if out is None else {"path": str(out), "format": fmt}}


def run_rig(args, p: Plan) -> int:
    """``camcal calibrate --camera ...`` with the options ``p`` (:func:`~camcal.cli.
    _calibration.plan` of ``args``)."""
    from camcal.calibration import calibrate_rig

    if args.images or args.corners:
        raise InputError("with --camera give each camera's images (or corners file) as "
                         "--camera NAME SOURCE..., not as IMAGES or --corners")
    # a rig format may write a folder (OpenCV's two files, one ROS file per camera)
    if args.output and (args.output.endswith("/") or Path(args.output).is_dir()):
        out = Path(args.output)
    else:
        out = _check_output(args.output)
    per, target, files = _sources(args, _console(stderr=True))
    numbers, views = match_frames(per, args.allow_unpaired)
    if not numbers:
        raise InputError("no frame number is shared by every camera; name the images like "
                         "left07.jpg / right07.jpg")
    model = _per_camera_option(args.model, list(views), "--model")
    res, notes = calibrate_quietly(calibrate_rig, views, None, models=model, **p.options)
    check_result(res)
    written, corners = [], {}
    if out is not None:
        from camcal.io import save_rig

        corners, written = _corners_files(out, args.format, per, files)
        save_rig(res, out, args.format, target=target, views=views, corners=corners or None)
    write_report(res, p, views)
    if args.json:
        _print_json(res, numbers, (out, target, views, corners or files), args, p)
        return EXIT_OK
    _print_rig(_console(), res, numbers, notes)
    con = _console()
    for f in written:
        con.print(f"wrote {f} (the detections, for camcal report and recalibration)")
    if out is not None:
        con.print(f"wrote {out}")
    if p.report is not None:
        con.print(f"wrote the report {p.report}")
    return EXIT_OK


def _print_json(res, numbers, written, args, p: Plan) -> None:
    from camcal.io.rig import dumps_rig

    out, target, views, corners = written
    d = _rig_json(res, numbers, out, args.format)
    # the native rig file's content, with every frame's image and the corners files by
    # absolute path: `camcal report result.json` finds each frame's detections from it
    here = {n: str(Path(c).resolve()) for n, c in corners.items() if c}
    d["rig_file"] = json.loads(dumps_rig(res, "json", target=target, views=views,
                                         corners=here or None))
    d.update(result_json(res, p))
    print(json.dumps(d, indent=2))


def _print_rig(con, res, numbers, notes) -> None:
    from camcal.cli._text import Table

    names = list(res.rig.names)
    con.print(f"[bold]rig of {len(names)} cameras[/], {len(numbers)} frames, rms {res.rms:.4f} px; "
              f"{res.message}")
    for n in names:
        std = res.std.get(n) or {}
        con.print(_param_table(res.cameras[n], std, title=f"camera {n} "
                               f"(rms {res.per_camera_rms[n]:.4f} px)"))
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
