"""The ``camcal`` command line: a thin layer over the library.

Commands: ``demo``, ``detect``, ``calibrate``, ``undistort``, ``convert``, ``show``. Exit codes:
0 success, 2 bad input (the message names the file, view or option and the fix), 1 calibration
failed (with the reason). Every output file is written to a temporary name and renamed, so a
failed command leaves no partial file. Errors are one line on stderr, never a traceback (set
``CAMCAL_DEBUG=1`` to see one).
"""

from __future__ import annotations

import argparse
import glob
import json
import os
import sys
import time
import warnings
from collections.abc import Sequence
from pathlib import Path

import numpy as np

from camcal import io, models
from camcal.camera import Camera
from camcal.errors import CalibrationError, DetectionError, FormatError, InputError

__all__ = ["main", "build_parser"]

EXIT_OK, EXIT_FAILED, EXIT_BAD_INPUT = 0, 1, 2

_TARGET_HELP = (
    "target spec, e.g. chessboard:9x6:0.025 (inner corners, square size in metres); "
    "also charuco:, circles:, aprilgrid: (see the grammar below)"
)
_IMAGE_EXT = {".png", ".jpg", ".jpeg", ".bmp", ".tif", ".tiff", ".pgm", ".ppm", ".webp"}


class _Parser(argparse.ArgumentParser):
    """argparse, with usage errors as one line and exit code 2."""

    def error(self, message: str):
        raise _UsageError(f"{self.prog}: {message} (see {self.prog} --help)")


class _UsageError(Exception):
    pass


# --- small helpers ---------------------------------------------------------------------------
def _console(stderr: bool = False):
    from rich.console import Console

    return Console(stderr=stderr, highlight=False, soft_wrap=True)


def _expand_images(patterns: Sequence[str]) -> list[Path]:
    """Paths from the command line; patterns the shell did not expand are globbed here."""
    out: list[Path] = []
    for p in patterns:
        if not Path(p).exists() and any(c in p for c in "*?["):
            hits = sorted(glob.glob(p))
            if not hits:
                raise InputError(f"no file matches {p!r}; check the pattern")
            out.extend(Path(h) for h in hits)
        else:
            out.append(Path(p))
    for p in out:
        if not p.exists():
            raise InputError(f"image {p} does not exist; check the path")
        if p.is_dir():
            raise InputError(f"{p} is a folder; give image files (e.g. {p}/*.png)")
    if not out:
        raise InputError("no images given")
    return out


def _check_output(path: str | None, what: str = "output") -> Path | None:
    """Fail before any work when the output cannot be written."""
    if path is None:
        return None
    p = Path(path)
    if p.is_dir():
        raise InputError(f"{what} {p} is a folder; give a file name")
    folder = p.parent if str(p.parent) else Path(".")
    if not folder.is_dir():
        raise InputError(f"cannot write {p}: folder {folder} does not exist; create it first")
    if not os.access(folder, os.W_OK):
        raise InputError(f"cannot write {p}: folder {folder} is not writable")
    return p


def _check_format_holds(model: str, fmt: str) -> None:
    """Fail early when ``fmt`` can never hold ``model`` (whatever values it ends up with)."""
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


def _progress(console, label: str):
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


def _detect(images, spec: str, console, quiet: bool = False, workers: int | None = None):
    """Run camcal.detect with a progress bar (on stderr)."""
    from camcal.detect import detect

    total = len(images)
    if quiet or not console.is_terminal:
        return detect(images, spec, workers=workers)
    with _progress(console, "detecting") as prog:
        task = prog.add_task("detect", total=total)

        def cb(done, n, d):
            prog.update(task, completed=done)

        return detect(images, spec, workers=workers, progress=cb)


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
    ok = [d for d in dets if d.ok]
    if not ok:
        reasons = {d.reason for d in dets if d.reason}
        raise DetectionError(
            f"no target found in any of the {len(dets)} image(s)"
            + (f" ({'; '.join(sorted(reasons))[:200]})" if reasons else "")
            + "; check the --target spec (inner corners for a chessboard) and the images"
        )
    sizes = {tuple(d.image_size) for d in ok}
    if len(sizes) > 1:
        raise InputError(
            f"images have different sizes {sorted(sizes)}; calibrate one camera's images at a time"
        )
    return ok, sizes.pop()


# --- show ------------------------------------------------------------------------------------
def _param_table(cam: Camera, std: dict | None, truth: Camera | None = None, title: str = ""):
    from rich.table import Table

    t = Table(title=title or None, show_edge=False, header_style="bold")
    t.add_column("parameter")
    if truth is not None:
        t.add_column("truth", justify="right")
    t.add_column("value", justify="right")
    t.add_column("+- 1 sigma", justify="right")
    if truth is not None:
        t.add_column("error / sigma", justify="right")
    for name, v in zip(cam.param_names, cam.params, strict=True):
        s = (std or {}).get(name)
        sig = f"{s:.3g}" if s is not None else ("fixed" if std else "")
        row = [name]
        if truth is not None:
            row.append(f"{truth[name]:.6g}")
        row += [f"{v:.6g}", sig]
        if truth is not None:
            row.append(f"{(v - truth[name]) / s:+.2f}" if s else "")
        t.add_row(*row)
    return t


def cmd_show(args) -> int:
    cf = io.load_camera_file(args.camera)
    if args.json:
        d = io.native.to_mapping(cf)
        d["format"] = cf.format
        print(json.dumps(d, indent=2))
        return EXIT_OK
    con = _console()
    cam = cf.camera
    size = "unknown" if cam.image_size is None else f"{cam.image_size[0]} x {cam.image_size[1]}"
    con.print(f"[bold]{args.camera}[/]  ({io.FORMATS[cf.format]})")
    con.print(f"model {cam.model}: {cam.lens.description}")
    con.print(f"image size {size} px")
    extra = []
    if cf.rms is not None:
        extra.append(f"rms {cf.rms:.4f} px")
    if cf.n_views is not None:
        extra.append(f"{cf.n_views} views")
    if cf.target:
        extra.append(f"target {cf.target}")
    if cf.date:
        extra.append(f"written {cf.date} by camcal {cf.camcal_version}")
    if extra:
        con.print(", ".join(extra))
    con.print(_param_table(cam, cf.std))
    return EXIT_OK


# --- convert ---------------------------------------------------------------------------------
def cmd_convert(args) -> int:
    cf = io.load_camera_file(args.camera)
    out = _check_output(args.output)
    fmt = args.to
    if fmt is None:
        fmt = io.format_from_path(out)
    io.save_camera(cf, out, fmt)
    print(f"wrote {out} ({io.FORMATS[fmt].split(' (')[0]}, model {cf.camera.model})")
    return EXIT_OK


# --- undistort -------------------------------------------------------------------------------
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


def cmd_undistort(args) -> int:
    from camcal.undistort import undistort_image, undistort_maps

    cam = io.load_camera(args.camera)
    images = _expand_images(args.images)
    out_dir = Path(args.output)
    if out_dir.exists() and not out_dir.is_dir():
        raise InputError(f"output {out_dir} is a file; -o takes a folder")
    if not (0.0 <= args.alpha <= 1.0):
        raise InputError(
            f"--alpha must be in [0, 1] (0: only valid pixels, 1: all), got {args.alpha}"
        )
    outs = [out_dir / p.name for p in images]
    for src, dst in zip(images, outs, strict=True):
        if dst.exists() and dst.resolve() == src.resolve():
            raise InputError(f"-o {out_dir} would overwrite the input {src}; choose another folder")
    if len({o.name for o in outs}) != len(outs):
        raise InputError("two input images have the same file name; undistort them separately")
    if cam.image_size is None:
        raise InputError(f"{args.camera} has no image size; it is needed to undistort")
    maps = undistort_maps(cam, alpha=args.alpha, fov=args.fov)
    if not out_dir.exists():
        try:
            out_dir.mkdir(parents=True)
        except OSError as exc:
            raise InputError(f"cannot create {out_dir}: {exc.strerror or exc}") from None
    con = _console(stderr=True)
    failed = []
    with _progress(con, "undistorting") as prog:
        task = prog.add_task("undistort", total=len(images))
        for src, dst in zip(images, outs, strict=True):
            try:
                img = _read_image(src)
                res, _ = undistort_image(img, cam, maps=maps)
                io.atomic_write_bytes(dst, _encode_image(dst, res))
            except InputError as exc:
                failed.append(str(exc))
            prog.advance(task)
    new = maps.camera
    print(
        f"wrote {len(images) - len(failed)} image(s) to {out_dir}; pinhole camera of the "
        f"undistorted images: fx={new['fx']:.6g} fy={new['fy']:.6g} cx={new['cx']:.6g} "
        f"cy={new['cy']:.6g}"
    )
    if args.camera_out:
        io.save_camera(new, args.camera_out)
        print(f"wrote {args.camera_out}")
    if failed:
        for f in failed:
            print(f"camcal undistort: {f}", file=sys.stderr)
        return EXIT_BAD_INPUT
    return EXIT_OK


# --- detect ----------------------------------------------------------------------------------
def _save_corners(dets, path: Path) -> None:
    from camcal.detect import save_corners

    try:
        save_corners(dets, path)
    except OSError as exc:
        raise InputError(
            f"cannot write {path}: {exc.strerror or exc}; choose a writable path"
        ) from None


def _load_corners(path: str):
    from camcal.detect import load_corners

    p = Path(path)
    if not p.exists():
        raise InputError(f"corners file {p} does not exist; check the path")
    return load_corners(p)


def cmd_detect(args) -> int:
    _parse_target(args.target)
    images = _expand_images(args.images)
    out = _check_output(args.output)
    con = _console(stderr=True)
    dets = _detect([str(p) for p in images], args.target, con, workers=args.workers)
    n_ok = sum(d.ok for d in dets)
    if n_ok == 0:
        _views(dets)  # raises with the reasons
    _save_corners(dets, out)
    _print_failures(con, _failures(dets))
    print(f"found the target in {n_ok} of {len(dets)} image(s); wrote {out}")
    return EXIT_OK


# --- calibrate -------------------------------------------------------------------------------
def _parse_fix(values: Sequence[str] | None, estimate_skew: bool = False) -> tuple[str, ...]:
    """Names held fixed: skew (unless ``estimate_skew``) plus every ``--fix`` value."""
    out: list[str] = [] if estimate_skew else ["skew"]
    for v in values or ():
        out.extend(s.strip() for s in v.split(",") if s.strip() and s.strip() not in out)
    return tuple(out)


def _run_calibration(ok, image_size, model, fix, robust):
    from camcal.calibrate import calibrate

    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        res = calibrate(
            [d.object_points for d in ok],
            [d.pixels for d in ok],
            image_size,
            model=model,
            fix=fix,
            robust=robust,
        )
    notes = [str(w.message) for w in caught]
    for w in getattr(res, "warnings", []) or []:
        if w not in notes:
            notes.append(w)
    return res, notes


def _worst(res, ok, n_views: int = 3, n_corners: int = 5):
    order = np.argsort(-np.nan_to_num(np.asarray(res.per_view_rms, dtype=float), nan=-1.0))
    views = [
        (_source_name(ok[i].source), float(res.per_view_rms[i]))
        for i in order[:n_views]
        if np.isfinite(res.per_view_rms[i])
    ]
    corners = []
    for i, r in enumerate(res.residuals):
        norms = np.linalg.norm(np.asarray(r, dtype=float), axis=1)
        for j in np.flatnonzero(np.isfinite(norms)):
            corners.append((float(norms[j]), _source_name(ok[i].source), int(ok[i].ids[j])))
    corners.sort(reverse=True)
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


def _print_result(con, res, ok, notes, fails) -> None:
    from rich.table import Table

    n_used = sum(p is not None for p in res.cam_from_board)
    con.print(
        f"[bold]model {res.camera.model}[/], {n_used} of {len(ok)} views, "
        f"rms {res.rms:.4f} px, noise sigma {res.sigma:.4f} px; {res.message}"
    )
    con.print(_param_table(res.camera, res.std))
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


def cmd_calibrate(args) -> int:
    if not args.images and not args.corners:
        raise InputError("give IMAGES... or --corners FILE (see camcal calibrate --help)")
    if args.images and args.corners:
        raise InputError("give either IMAGES... or --corners FILE, not both")
    lens = models.get(args.model)
    fix = _parse_fix(args.fix, args.estimate_skew)
    out = _check_output(args.output)
    fmt = None
    if out is not None:
        fmt = args.format or io.format_from_path(out)
        _check_format_holds(lens.name, fmt)
    robust = None if args.robust in (None, "none") else args.robust
    err_con = _console(stderr=True)
    if args.corners:
        dets = _load_corners(args.corners)
        target = args.target or next((d.target for d in dets if d.target), None)
    else:
        if not args.target:
            raise InputError(
                "--target SPEC is needed with images, e.g. --target chessboard:9x6:0.025"
            )
        _parse_target(args.target)
        images = _expand_images(args.images)
        dets = _detect(
            [str(p) for p in images], args.target, err_con, quiet=args.json, workers=args.workers
        )
        target = args.target
    ok, size = _views(dets)
    fails = _failures(dets)
    res, notes = _run_calibration(ok, size, lens.name, fix, robust)
    if not res.success:
        raise CalibrationError(f"the solver did not converge ({res.status}: {res.message})")
    if out is not None:
        io.save_camera(res, out, fmt, target=target)
    if args.json:
        print(json.dumps(_result_json(res, ok, notes, out, fmt, target), indent=2))
    else:
        con = _console()
        _print_result(con, res, ok, notes, fails)
        if out is not None:
            con.print(f"wrote {out} ({fmt})")
    return EXIT_OK


# --- demo ------------------------------------------------------------------------------------
DEMO_TARGET = "chessboard:9x6:0.025"
DEMO_VIEWS = 25


def demo_camera() -> Camera:
    """The known camera ``camcal demo`` renders through: a 640x480 lens with clear barrel."""
    return Camera(
        "opencv5",
        K=[[620.0, 0.0, 322.0], [0.0, 618.0, 241.0], [0.0, 0.0, 1.0]],
        dist=[-0.28, 0.09, 0.0012, -0.0008, -0.01],
        image_size=(640, 480),
    )


def _render_views(truth: Camera, n: int, seed: int, con):
    from camcal.synth import random_poses, render
    from camcal.targets import parse

    target = parse(DEMO_TARGET)
    poses = random_poses(truth, target, n, seed=seed)
    images = []
    with _progress(con, "rendering") as prog:
        task = prog.add_task("render", total=n)
        for i, pose in enumerate(poses):
            images.append(render(truth, target, pose, blur_px=0.7, noise=2.0, seed=seed + i).image)
            prog.advance(task)
    return images


def cmd_demo(args) -> int:
    out_dir = Path(args.out)
    if out_dir.exists() and not out_dir.is_dir():
        raise InputError(f"--out {out_dir} is a file; give a folder")
    t0 = time.perf_counter()
    truth = demo_camera()
    err_con = _console(stderr=True)
    images = _render_views(truth, DEMO_VIEWS, args.seed, err_con)
    # One process: the renders above started OpenCV's thread pool, and forking worker
    # processes after that can deadlock them; 25 small images detect in well under a second.
    dets = _detect(images, DEMO_TARGET, err_con, quiet=args.json, workers=1)
    ok, size = _views(dets)
    res, notes = _run_calibration(ok, size, truth.model, ("skew",), None)
    if not res.success:
        raise CalibrationError(f"the solver did not converge ({res.status}: {res.message})")
    try:
        out_dir.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        raise InputError(f"cannot create {out_dir}: {exc.strerror or exc}") from None
    cam_path = io.save_camera(res, out_dir / "camera.yaml", target=DEMO_TARGET)
    corners_path = out_dir / "corners.json"
    _save_corners(dets, corners_path)
    z = {n: (res.camera[n] - truth[n]) / res.std[n] for n in res.std}
    seconds = time.perf_counter() - t0
    if args.json:
        d = _result_json(res, ok, notes, cam_path, "native", DEMO_TARGET)
        d["truth"] = {n: float(v) for n, v in zip(truth.param_names, truth.params, strict=True)}
        d["error_over_sigma"] = z
        d["corners_file"] = str(corners_path)
        d["seconds"] = seconds
        print(json.dumps(d, indent=2))
        return EXIT_OK
    con = _console()
    con.print(
        f"[bold]camcal demo[/]: {DEMO_VIEWS} rendered views of a {DEMO_TARGET} board "
        f"through a known {truth.model} camera, {len(ok)} detected"
    )
    con.print(
        _param_table(
            res.camera,
            res.std,
            truth=truth,
            title="estimate vs truth (one-sigma from the covariance)",
        )
    )
    worst = max(abs(v) for v in z.values())
    con.print(
        f"rms {res.rms:.4f} px; largest |error| / sigma = {worst:.2f}"
        + (" (all within 3 sigma)" if worst <= 3 else " [red](beyond 3 sigma)[/]")
    )
    for n in notes:
        con.print(f"[yellow]warning:[/] {n}")
    con.print(f"wrote {cam_path} and {corners_path} in {seconds:.1f} s")
    con.print(
        f"next: camcal show {cam_path}   |   camcal convert {cam_path} --to opencv "
        f"-o {out_dir / 'camera_opencv.yaml'}"
    )
    return EXIT_OK


# --- parser ----------------------------------------------------------------------------------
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


def _workers_option(p: argparse.ArgumentParser) -> None:
    p.add_argument(
        "--workers",
        type=_positive_int,
        default=None,
        help="detection processes (default: one per core)",
    )


def build_parser() -> argparse.ArgumentParser:
    fmt_names = ", ".join(io.FORMATS)
    raw = argparse.RawDescriptionHelpFormatter
    p = _Parser(
        prog="camcal",
        formatter_class=raw,
        description="Geometric camera calibration: detect a target, calibrate, write the camera "
        "in OpenCV / ROS / Kalibr / COLMAP formats, undistort images.",
        epilog="examples:\n"
        "  camcal demo\n"
        "  camcal calibrate left*.jpg --target chessboard:9x6:0.03 --fix k3 -o left.yaml\n"
        "  camcal convert left.yaml --to ros -o left_camera_info.yaml\n"
        "  camcal undistort left.yaml left*.jpg -o undistorted/\n"
        "exit codes: 0 success, 2 bad input, 1 calibration failed",
    )
    p.add_argument("--version", action="version", version=f"camcal {_version()}")
    sub = p.add_subparsers(dest="command", metavar="COMMAND", parser_class=_Parser)

    d = sub.add_parser(
        "demo",
        formatter_class=raw,
        help="render, detect and calibrate a known camera",
        description="Render 25 views of a chessboard through a known distorted camera, detect "
        "the corners, calibrate, and print the estimate beside the truth with one-sigma bounds. "
        "Writes camera.yaml and corners.json to --out.",
        epilog="examples:\n  camcal demo\n  camcal demo --out /tmp/demo --json",
    )
    d.add_argument("--out", default="camcal-demo", help="output folder (default: ./camcal-demo)")
    d.add_argument("--seed", type=int, default=0, help="seed of the rendered poses and noise")
    d.add_argument("--json", action="store_true", help="print a machine-readable result")
    d.set_defaults(func=cmd_demo)

    d = sub.add_parser(
        "detect",
        formatter_class=raw,
        help="find a target in images, write a corners file",
        description="Find a calibration target in each image (in parallel) and write the "
        "corners file that `camcal calibrate --corners` reads.",
        epilog="examples:\n  camcal detect images/*.png --target chessboard:9x6:0.025 "
        "-o corners.json\n\n" + _grammar(),
    )
    d.add_argument("images", nargs="+", metavar="IMAGE")
    d.add_argument("--target", required=True, help=_TARGET_HELP)
    d.add_argument("-o", "--output", required=True, help="corners file to write")
    _workers_option(d)
    d.set_defaults(func=cmd_detect)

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
        "  camcal calibrate imgs/*.png --target charuco:11x8:0.015:0.011:DICT_5X5_100 "
        "--robust huber --json\n\n"
        f"models: {', '.join(models.names())}\nformats: {fmt_names}\n\n" + _grammar(),
    )
    d.add_argument("images", nargs="*", metavar="IMAGE")
    d.add_argument("--corners", help="corners file from `camcal detect` instead of images")
    d.add_argument("--target", help=_TARGET_HELP)
    d.add_argument(
        "--model",
        default="opencv5",
        help="lens model (default opencv5): " + ", ".join(models.names()),
    )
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
    d.add_argument("-o", "--output", help="camera file to write")
    d.add_argument(
        "--format",
        choices=list(io.FORMATS),
        default=None,
        help="file format (default: from the file name; .yaml is native)",
    )
    d.add_argument("--json", action="store_true", help="print a machine-readable result")
    _workers_option(d)
    d.set_defaults(func=cmd_calibrate)

    d = sub.add_parser(
        "undistort",
        formatter_class=raw,
        help="undistort images with a camera file",
        description="Remap images to a distortion-free pinhole view (maps from camcal's lens "
        "model, resampling by cv2.remap). Fisheye cameras go to a pinhole view of --fov.",
        epilog="examples:\n  camcal undistort left.yaml left*.jpg -o undistorted/\n"
        "  camcal undistort fisheye.yaml img.png -o out/ --fov 100",
    )
    d.add_argument("camera", help="camera file (any supported format)")
    d.add_argument("images", nargs="+", metavar="IMAGE")
    d.add_argument("-o", "--output", required=True, help="output folder (created if needed)")
    d.add_argument(
        "--alpha",
        type=float,
        default=0.0,
        help="0: only valid pixels (default), 1: keep every source pixel",
    )
    d.add_argument(
        "--fov",
        type=float,
        default=None,
        help="horizontal field of view of the output pinhole view, degrees",
    )
    d.add_argument("--camera-out", help="also write the pinhole camera of the output images")
    d.set_defaults(func=cmd_undistort)

    d = sub.add_parser(
        "convert",
        formatter_class=raw,
        help="convert a camera file to another format",
        description=f"Read a camera file in any format and write it in another ({fmt_names}).",
        epilog="examples:\n  camcal convert cam.yaml --to opencv -o cam_opencv.yaml\n"
        "  camcal convert cam.yaml --to colmap -o cameras.txt",
    )
    d.add_argument("camera", help="camera file (any supported format)")
    d.add_argument(
        "--to",
        choices=list(io.FORMATS),
        default=None,
        help="output format (default: from the output file name)",
    )
    d.add_argument("-o", "--output", required=True, help="file to write")
    d.set_defaults(func=cmd_convert)

    d = sub.add_parser(
        "show",
        formatter_class=raw,
        help="print a camera file",
        description="Print the model, image size, parameters +- one sigma and RMS of a camera "
        "file in any supported format.",
        epilog="examples:\n  camcal show cam.yaml\n  camcal show cameras.txt --json",
    )
    d.add_argument("camera", help="camera file (any supported format)")
    d.add_argument("--json", action="store_true", help="print the native mapping as JSON")
    d.set_defaults(func=cmd_show)
    return p


def _version() -> str:
    import camcal

    return camcal.__version__


def _one_line(exc: BaseException) -> str:
    lines = [s.strip() for s in str(exc).strip().splitlines() if s.strip()]
    if not lines:
        return type(exc).__name__
    return lines[0] + (" (see --help)" if len(lines) > 1 else "")


def main(argv: Sequence[str] | None = None) -> int:
    """Run the command line; returns the exit code (0 ok, 2 bad input, 1 calibration failed)."""
    debug = bool(os.environ.get("CAMCAL_DEBUG"))
    name = "camcal"
    try:
        args = build_parser().parse_args(argv)
        if getattr(args, "func", None) is None:
            build_parser().print_help()
            return EXIT_BAD_INPUT
        name = f"camcal {args.command}"
        return int(args.func(args))
    except _UsageError as exc:
        print(str(exc), file=sys.stderr)
        return EXIT_BAD_INPUT
    except (InputError, FormatError, DetectionError) as exc:
        if debug:
            raise
        print(f"{name}: error: {_one_line(exc)}", file=sys.stderr)
        return EXIT_BAD_INPUT
    except CalibrationError as exc:
        if debug:
            raise
        print(f"{name}: calibration failed: {_one_line(exc)}", file=sys.stderr)
        return EXIT_FAILED
    except KeyboardInterrupt:
        print("camcal: interrupted", file=sys.stderr)
        return 130
    except Exception as exc:  # a bug: still one line, never a traceback unless asked
        if debug:
            raise
        print(
            f"{name}: internal error: {type(exc).__name__}: {_one_line(exc)} "
            "(rerun with CAMCAL_DEBUG=1 for the traceback and please report it)",
            file=sys.stderr,
        )
        return EXIT_FAILED


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
