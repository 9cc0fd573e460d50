"""``camcal diff``: how far apart two calibrations of one camera project."""

from __future__ import annotations

import json

import numpy as np

from camcal import io
from camcal.cli._common import EXIT_OK, RAW, _console
from camcal.comparison import compare


def _distance(text: str) -> float | None:
    """``--distance`` values: a positive number, or ``inf`` for infinity."""
    import argparse

    if text.lower() in ("inf", "infinity", "none"):
        return None
    try:
        value = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"{text!r} is not a number (or inf)") from None
    if not value > 0 or not np.isfinite(value):
        raise argparse.ArgumentTypeError(f"a distance must be positive, got {text}")
    return value


def _fmt_distance(d: float | None) -> str:
    return "infinity" if d is None else f"{d:g}"


def run(args) -> int:
    cam_a = io.load_camera(args.a)
    cam_b = io.load_camera(args.b)
    distance = args.distance if args.distance else None
    c = compare(
        cam_a,
        cam_b,
        distance=distance,
        central=args.central,
        transform="identity" if args.intrinsics_only else "fit",
        rescale=args.rescale,
    )
    if args.json:
        d = c.to_dict()
        d["a"], d["b"] = str(args.a), str(args.b)
        d["central_fraction"] = args.central
        print(json.dumps(d, indent=2))
        return EXIT_OK
    con = _console()
    size = cam_a.image_size or cam_b.image_size
    con.print(f"[bold]{args.a}[/] ({cam_a.model})  vs  [bold]{args.b}[/] ({cam_b.model})")
    con.print(
        f"{c.pixels.shape[1]} x {c.pixels.shape[0]} grid over the {size[0]} x {size[1]} image, "
        f"points at distance {_fmt_distance(c.distance)}"
        + (
            f" (transform fitted at {', '.join(_fmt_distance(x) for x in c.fit_distances)})"
            if len(c.fit_distances) > 1
            else ""
        )
    )
    if c.transform == "fit":
        axis = ", ".join(f"{v:+.4f}" for v in c.rotation_axis)
        con.print(
            f"fitted rotation b_from_a: {np.degrees(c.rotation_angle):.4f} deg "
            f"about ({axis})"
        )
        if any(x is not None for x in c.fit_distances):
            t = ", ".join(f"{v:+.6g}" for v in c.b_from_a.t)
            con.print(f"fitted translation b_from_a: ({t}) (the distance's unit)")
    else:
        con.print("no transform fitted (--intrinsics-only)")
    pct = f"{100 * args.central:.0f} %"
    con.print(f"difference, central {pct}: rms {c.rms:.4f} px, max {c.max:.4f} px")
    con.print(f"difference, whole image: rms {c.rms_all:.4f} px, max {c.max_all:.4f} px")
    n_bad = c.valid.size - c.n_valid
    if n_bad:
        con.print(f"{n_bad} of {c.valid.size} grid pixels have no ray in one of the cameras")
    return EXIT_OK


def _fraction(text: str) -> float:
    import argparse

    try:
        value = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"{text!r} is not a number") from None
    if not 0.0 < value <= 1.0:
        raise argparse.ArgumentTypeError(f"the central fraction must lie in (0, 1], got {text}")
    return value


def add_parser(sub) -> None:
    """Declare the ``diff`` command."""
    d = sub.add_parser(
        "diff",
        formatter_class=RAW,
        help="compare two camera files: projection difference after the fitted rotation",
        description="Compare two calibrations of the same camera (any formats, any models): "
        "each pixel of A is unprojected, moved by the rotation (and at a finite distance the "
        "translation) that best maps A's rays onto B's, projected by B, and the difference is "
        "reported, RMS and maximum over the central region and the whole image.",
        epilog="examples:\n  camcal diff monday.yaml tuesday.yaml\n"
        "  camcal diff left_opencv5.yaml left_opencv8.yaml --distance 2 --json",
    )
    d.add_argument("a", help="camera file A (any supported format)")
    d.add_argument("b", help="camera file B")
    d.add_argument(
        "--distance",
        type=_distance,
        nargs="+",
        default=None,
        metavar="D",
        help="distance of the points along A's rays, in the calibration target's unit "
        "(default: infinity, rotation only); several values fit the transform at all of them "
        "and report the first",
    )
    d.add_argument(
        "--central",
        type=_fraction,
        default=0.8,
        help="centred fraction of the image's width and height for the fit and the "
        "statistics (default 0.8)",
    )
    d.add_argument(
        "--intrinsics-only",
        action="store_true",
        help="compare without fitting a transform (the two camera frames taken as one)",
    )
    d.add_argument(
        "--rescale",
        action="store_true",
        help="if the image sizes differ by a scale, scale B to A's resolution",
    )
    d.add_argument("--json", action="store_true", help="print the figures as JSON")
    d.set_defaults(func=run)
