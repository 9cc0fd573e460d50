"""``camcal guide``: where to hold the board next, for a camera and the views taken so far."""

from __future__ import annotations

import json

from camcal import io
from camcal.cli._common import (
    _TARGET_HELP,
    EXIT_OK,
    RAW,
    _check_output,
    _detect,
    _expand_images,
    _info_console,
    _load_corners,
    _parse_fix,
    _parse_target,
    _positive_int,
    _read_image,
    _views,
    _workers_option,
)
from camcal.errors import InputError


def run(args) -> int:
    from camcal.capture.guidance import guide

    if not args.images and not args.corners:
        raise InputError("give the views so far: IMAGES... or --corners FILE (see camcal guide "
                         "--help)")
    if args.images and args.corners:
        raise InputError("give either IMAGES... or --corners FILE, not both")
    picture = None if args.no_picture else _check_output(args.picture, "picture")
    camera = io.load_camera(args.camera)
    if camera.image_size is None:
        raise InputError(f"{args.camera} has no image size; guide needs it to place the board "
                         "in the image")
    if args.corners:
        dets = _load_corners(args.corners, args.target)
        target = args.target or next((d.target for d in dets if d.target), None)
        if not target:
            raise InputError(f"the corners file {args.corners} names no target; give --target")
    else:
        if not args.target:
            raise InputError("--target SPEC is needed with images, e.g. --target "
                             "chessboard:9x6:0.025")
        _parse_target(args.target)
        dets = _detect([str(p) for p in _expand_images(args.images)], args.target, None,
                       quiet=True, workers=args.workers)
        target = args.target
    ok, size = _views(dets)
    if tuple(size) != tuple(camera.image_size):
        raise InputError(f"the views are {size[0]}x{size[1]} but {args.camera} is "
                         f"{camera.image_size[0]}x{camera.image_size[1]}; give the camera's own "
                         "views")
    g = guide(ok, target, n=args.n, camera=camera, criterion=args.criterion,
              fix=_parse_fix(args.fix, args.estimate_skew), sigma=args.sigma)
    background = None if args.image is None else _read_image(args.image)
    if picture is not None:
        g.picture(picture, image=background)
    if args.json:
        d = g.section()
        d["camera"] = str(args.camera)
        d["picture"] = None if picture is None else str(picture)
        print(json.dumps(d, indent=2))
        return EXIT_OK
    con = _info_console(picture)
    for line in g.lines():
        con.print(line, highlight=False)
    if picture is not None:
        con.print(f"wrote the outlines to {picture}")
    return EXIT_OK


def add_parser(sub) -> None:
    """Declare the ``guide`` command."""
    d = sub.add_parser(
        "guide",
        formatter_class=RAW,
        help="where to hold the board next: the most informative next poses",
        description="For a camera and the views taken so far, list the next board poses to "
        "capture, best first (each lowers the worst-case projection uncertainty over the image "
        "most, given the ones before it), and draw their outlines on the image. Says so when "
        "the views are already enough.",
        epilog="examples:\n  camcal guide camera.yaml --corners corners.json\n"
        "  camcal guide camera.yaml shots/*.png --target chessboard:9x6:0.03 -n 3 "
        "--picture next.png --image shots/001.png",
    )
    d.add_argument("camera", help="camera file (any supported format) with its image size")
    d.add_argument("images", nargs="*", metavar="IMAGE",
                   help="the views so far (images or a video) instead of --corners")
    d.add_argument("--corners", help="corners file from `camcal detect` (the views so far)")
    d.add_argument("--target", help=_TARGET_HELP)
    d.add_argument("-n", type=_positive_int, default=5, help="how many poses (default 5)")
    d.add_argument("--criterion", choices=["projection", "d-optimal"], default="projection",
                   help="what a pose is judged by (default: the worst-case projection "
                   "uncertainty)")
    d.add_argument("--fix", action="append", metavar="NAMES",
                   help="parameters the calibration holds besides skew, as for calibrate")
    d.add_argument("--estimate-skew", action="store_true", help="the calibration estimates "
                   "the skew too")
    d.add_argument("--sigma", type=float, default=None, metavar="PX",
                   help="the corners' noise, pixels (default: from the views' fit)")
    d.add_argument("--picture", default="guide.png", metavar="PNG",
                   help="where to draw the outlines (default guide.png)")
    d.add_argument("--no-picture", action="store_true", help="draw no picture")
    d.add_argument("--image", default=None, metavar="IMAGE",
                   help="a frame of the camera to draw the outlines on (default: white)")
    d.add_argument("--json", action="store_true", help="print the guidance as JSON")
    _workers_option(d)
    d.set_defaults(func=run)
