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
    _has_video,
    _parse_target,
    _pixels,
    _positive_int,
    _print_failures,
    _save_corners,
    _triage,
    _views,
    _workers_option,
)
from camcal.errors import DetectionError


def run(args) -> int:
    _parse_target(args.target)
    images = _expand_images(args.images)
    out = _check_output(args.output)
    con = _console(stderr=True)
    if _has_video(images) and not args.all_frames:
        return _run_triage(args, images, out, con)
    dets = _detect([str(p) for p in images], args.target, con, workers=args.workers,
                   every=args.every, max_frames=args.max_frames)
    n_ok = sum(d.ok for d in dets)
    if n_ok == 0:
        _views(dets)  # raises with the reasons
    _save_corners(dets, out)
    if _has_video(images):
        _print_counts(con, dets)
    else:
        _print_failures(con, _failures(dets))
    _print_warnings(con, dets, args.workers)
    what = "frame(s)" if _has_video(images) else "image(s)"
    print(f"found the target in {n_ok} of {len(dets)} {what}; wrote {out}")
    return EXIT_OK


def _run_triage(args, images, out, con) -> int:
    """Videos: every frame judged (no board, blurred, same pose as a kept frame), the kept
    ones detected in full and written."""
    from camcal.capture import TriageOptions

    opt = TriageOptions(max_blur=args.max_blur, min_move=args.min_move)
    res = _triage(images, args.target, con, opt, workers=args.workers, every=args.every,
                  max_frames=args.max_frames)
    s = res.stats
    why = ", ".join(f"{n} {k}" for k, n in sorted(s.rejected.items(), key=lambda kv: -kv[1]))
    if not res.detections:
        raise DetectionError(
            f"no frame to keep in {len(images)} input(s): {s.frames} frames judged, {why}; "
            "check the --target spec (inner corners for a chessboard), or --max-blur"
        )
    _save_corners(res.detections, out)
    con.print(f"judged {s.frames} frame(s) in {s.seconds:.1f} s ({s.fps:.0f} frames/s): "
              f"{s.boards} with the board, {s.kept} kept" + (f"; rejected: {why}" if why else ""))
    _print_warnings(con, res.detections, args.workers)
    print(f"kept {s.kept} of {s.frames} frame(s); wrote {out}")
    return EXIT_OK


def _print_counts(con, dets) -> None:
    fails = [d for d in dets if not d.ok]
    if fails:
        con.print(f"[yellow]{len(fails)} frame(s) without a target[/] (first: "
                  f"{fails[0].source}: {fails[0].reason})")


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
        "corners file that `camcal calibrate --corners` reads. A video (any container FFmpeg "
        "reads: mp4, avi, mkv, mov) is triaged: every frame is judged, frames without the "
        "board, motion-blurred ones and near repeats of a kept pose are rejected, and the "
        "kept frames are written as capture.mp4#N (frame N, from 0).",
        epilog="examples:\n  camcal detect images/*.png --target chessboard:9x6:0.025 "
        "-o corners.json\n  camcal detect capture.mp4 --target chessboard:9x6:0.025 "
        "-o corners.json\n  camcal detect frames/ --target chessboard:9x6:0.025 "
        "-o corners.json --every 5\n\n" + _grammar(),
    )
    d.add_argument("images", nargs="+", metavar="INPUT",
                   help="images, videos, folders or patterns (frames/*.png)")
    d.add_argument("--target", required=True, help=_TARGET_HELP)
    d.add_argument("-o", "--output", required=True, help="corners file to write")
    d.add_argument("--every", type=_positive_int, default=1, metavar="N",
                   help="look at every N-th image or frame only (default: all)")
    d.add_argument("--max-frames", type=_positive_int, default=None, metavar="N",
                   help="look at the first N images or frames (after --every)")
    d.add_argument("--all-frames", action="store_true",
                   help="videos: detect in every frame and write them all, without triage")
    d.add_argument("--max-blur", type=_pixels, default=3.0, metavar="PX",
                   help="videos: largest motion blur of a kept frame, pixels (default 3)")
    d.add_argument("--min-move", type=_pixels, default=None, metavar="PX",
                   help="videos: how far the corners must move from every kept frame for a "
                   "new one to be kept, pixels (default 5%% of the image diagonal)")
    _workers_option(d)
    d.set_defaults(func=run)
