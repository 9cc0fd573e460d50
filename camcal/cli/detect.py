"""``camcal detect``."""

from __future__ import annotations

from camcal.cli._common import (
    _TARGET_HELP,
    EXIT_OK,
    RAW,
    _check_output,
    _console,
    _detect,
    _expand_images,
    _failures,
    _grammar,
    _parse_target,
    _print_failures,
    _save_corners,
    _views,
    _workers_option,
)


def run(args) -> int:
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
    _print_warnings(con, dets, args.workers)
    print(f"found the target in {n_ok} of {len(dets)} image(s); wrote {out}")
    return EXIT_OK


def _print_warnings(con, dets, workers) -> None:
    """The detector's warnings per image (first ten), and whether the board is larger than
    the spec (the corners file keeps both; ``camcal calibrate`` stops on the latter)."""
    from camcal.cli._common import _source_name
    from camcal.detection import check_board_size

    shown = [(d.source, w) for d in dets for w in d.warnings]
    for src, w in shown[:10]:
        con.print(f"[yellow]warning:[/] {_source_name(src)}: {w}")
    if len(shown) > 10:
        con.print(f"  ... and {len(shown) - 10} more warning(s) in the corners file")
    check = check_board_size(dets, workers=workers)
    if check.larger:
        con.print(f"[yellow]warning:[/] {check.message}")


def add_parser(sub) -> None:
    """Declare the ``detect`` command."""
    raw = RAW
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
    d.set_defaults(func=run)
