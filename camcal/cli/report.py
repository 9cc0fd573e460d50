"""``camcal report``."""

from __future__ import annotations

import time

from camcal.cli._common import EXIT_OK, RAW, _check_output, _console, _positive_int


def run(args) -> int:
    from camcal.calibration.files import load_result
    from camcal.report import write_report

    out = _check_output(args.output, "report")
    t0 = time.perf_counter()
    corners = args.corners
    if corners is not None and len(corners) == 1 and "=" not in corners[0]:
        corners = corners[0]  # one camera's corners file
    data = load_result(args.result, corners=corners)
    if args.title:
        data.title = args.title
    path = write_report(data, out, max_thumbnails=args.max_thumbnails)
    seconds = time.perf_counter() - t0
    con = _console()
    for n in data.notes:
        con.print(f"[yellow]note:[/] {n}")
    size = path.stat().st_size
    con.print(f"wrote {path} ({size / 1e6:.1f} MB, {seconds:.1f} s)")
    return EXIT_OK


def add_parser(sub) -> None:
    """Declare the ``report`` command."""
    d = sub.add_parser(
        "report",
        formatter_class=RAW,
        help="write the calibration report: one self-contained HTML page",
        description="Write one HTML page with the pictures that judge a calibration: summary and "
        "warnings, parameters +- sigma, per-view RMS and thumbnails, residual vector field, "
        "histogram, regional map, residual against radius, coverage, distortion, board poses, "
        "and a machine-readable appendix; for a rig also the cameras, baselines, observation "
        "graph and a rectified pair with epipolar lines. RESULT is the JSON of `camcal "
        "calibrate --json` (saved to a file), a camera file or a native rig file written by "
        "camcal; the residual sections need the corners file of the calibration (--corners; "
        "default: the one the JSON names, or corners.json beside RESULT; for a rig file the "
        "corners files it names, which `camcal calibrate --camera ...` records, or --corners "
        "NAME=FILE per camera). Images are shown when the paths in the corners file exist. The "
        "page loads nothing from the network.",
        epilog="examples:\n"
        "  camcal calibrate --corners corners.json --json > result.json\n"
        "  camcal report result.json -o report.html\n"
        "  camcal report camcal-demo/camera.yaml --corners camcal-demo/corners.json "
        "-o report.html\n"
        "  camcal calibrate --camera left 'left*.png' --camera right 'right*.png' "
        "--target chessboard:9x6:0.025 -o rig.yaml\n"
        "  camcal report rig.yaml -o rig.html",
    )
    d.add_argument("result", metavar="RESULT",
                   help="result JSON of camcal calibrate --json, a camera file or a rig file")
    d.add_argument("-o", "--output", required=True, help="HTML file to write")
    d.add_argument("--corners", action="append", metavar="FILE",
                   help="corners file of the calibration (camcal detect); for a rig NAME=FILE, "
                   "once per camera")
    d.add_argument("--title", help="page title")
    d.add_argument("--max-thumbnails", type=_positive_int, default=36, metavar="N",
                   help="per-view thumbnails at most (the worst views first; default 36)")
    d.set_defaults(func=run)
