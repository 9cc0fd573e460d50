"""``camcal live``: calibrate in the browser - the camera's picture, the coverage and where to
hold the board next, on a local page; "Calibrate" writes the camera file and the report. A rig:
``--device left=0 --device right=1`` (or ``--source left=l.mp4 ...``), a rig file."""

from __future__ import annotations

import ipaddress
import re
import sys
import warnings

from camcal.cli._common import (
    _TARGET_HELP,
    EXIT_OK,
    RAW,
    _check_output,
    _grammar,
    _parse_target,
    _workers_option,
)
from camcal.errors import InputError

_NO_EXTRA = ("camcal live needs its web server, the 'live' extra: pip install 'camcal[live]' "
             "(it installs aiohttp)")


def _is_loopback(host: str) -> bool:
    if host.lower() == "localhost":
        return True
    try:
        return ipaddress.ip_address(host.strip("[]")).is_loopback
    except ValueError:
        return False


_NAME = re.compile(r"^([A-Za-z_][A-Za-z0-9_-]*)=(.+)$")


def _cameras(values, what: str) -> dict[str, str] | None:
    """``--device``/``--source`` values -> {name: spec}: one camera (named ``camera`` unless
    ``NAME=`` names it), or a rig's, each named (``left=0``)."""
    if not values:
        return None
    named = {}
    for v in values:
        m = _NAME.match(v)
        if m and "://" not in m.group(1):
            named[m.group(1)] = m.group(2)
        elif len(values) > 1:
            raise InputError(f"a rig's cameras need names: {what} left=... {what} right=... "
                             f"(got {what} {v})")
        else:
            named["camera"] = v
    if len(named) < len(values):
        raise InputError(f"two cameras of the rig have the same name; give each {what} its "
                         "own NAME=")
    return named


def _command_line() -> str:
    import shlex

    return "camcal " + " ".join(shlex.quote(a) for a in sys.argv[1:])


def run(args) -> int:
    try:
        import aiohttp  # noqa: F401 - only to say how to install it
    except ImportError:
        raise InputError(_NO_EXTRA) from None
    from camcal.live import open_camera, open_replay
    from camcal.live.server import serve
    from camcal.live.session import Session

    device, source = _cameras(args.device, "--device"), _cameras(args.source, "--source")
    if (device is None) == (source is None):
        raise InputError("give the camera: --device 0 (a number, a /dev/video path or a stream "
                         "URL), or --source VIDEO to replay a capture (a rig: --device left=0 "
                         "--device right=1)")
    if args.as_fast_as_possible and source is None:
        raise InputError("--as-fast-as-possible replays a video: it goes with --source")
    _parse_target(args.target)
    out = _check_output(args.output, "camera file")
    report = _check_output(args.report or str(out.with_suffix(".html")), "report")
    corners = _check_output(args.save_corners or str(out.with_suffix(".corners.json")),
                            "corners file")
    if not _is_loopback(args.host):
        print(f"camcal live: warning: serving on {args.host}, not a loopback address: anyone "
              "who can reach this machine sees the camera and can calibrate; prefer the "
              "default 127.0.0.1 and an SSH tunnel (ssh -L 8765:127.0.0.1:8765 host)",
              file=sys.stderr)
    # The session's threads calibrate again and again: their warnings go to the page (each
    # result carries its own), never between the command's lines.
    warnings.simplefilter("ignore")
    srcs = {}
    try:
        for name, spec in (source or device).items():
            srcs[name] = open_replay(spec, realtime=not args.as_fast_as_possible) \
                if source is not None else open_camera(spec)
        one = len(srcs) == 1
        session = Session(next(iter(srcs.values())) if one else srcs, args.target, args.model,
                          output=out, report=report, save_corners=corners,
                          workers=args.workers, command=_command_line())

        def ready(url: str) -> None:
            what = ", ".join(f"{s.name} ({s.image_size[0]}x{s.image_size[1]})"
                             for s in srcs.values())
            print(f"camcal live: {what} on {url} - open it in a browser; Ctrl-C to stop",
                  flush=True)

        serve(session, args.host, args.port, ready=ready)
    finally:
        for s in srcs.values():
            s.close()
    _goodbye(session)
    return EXIT_OK


def _goodbye(session) -> None:
    st = session.state()
    line = (f"camcal live: stopped after {st['frames']} frames; {st['candidates']} views kept")
    if st["candidates"]:
        files = [session.corners_file(n) for n in session.names] if session.rig else \
            [session.corners_file()]
        line += f", in {', '.join(map(str, files))}"
        if not session.rig:
            line += f" (camcal calibrate --corners {files[0]} calibrates from them)"
    if st["summary"]:
        line += f"; {'rig' if session.rig else 'camera'} file {st['summary']['camera_file']}"
    print(line, flush=True)


def _port(text: str) -> int:
    import argparse

    try:
        n = int(text)
    except ValueError:
        n = -1
    if not 0 <= n <= 65535:
        raise argparse.ArgumentTypeError(f"expected a port number 0-65535, got {text!r}")
    return n


def add_parser(sub) -> None:
    """Declare the ``live`` command."""
    d = sub.add_parser(
        "live",
        formatter_class=RAW,
        help="calibrate live in the browser: picture, coverage, where to hold the board next",
        description="Open a camera (or a rig's) and serve a page on 127.0.0.1: the live picture\n"
        "with the corners found, the coverage of the views kept, the worst-case projection\n"
        "uncertainty and the next board pose to hold, drawn as an outline. Its Calibrate button\n"
        "calibrates from the views kept (triage and view selection, as for a video) and writes\n"
        "-o and the report; space keeps the frame shown. The kept detections are written to\n"
        "the corners file as they come, so Ctrl-C loses nothing. Needs the 'live' extra:\n"
        "pip install 'camcal[live]'.",
        epilog="examples:\n  camcal live --device 0 --target chessboard:9x6:0.025 -o camera.yaml\n"
        "  camcal live --device rtsp://robot.local/cam --target chessboard:9x6:0.025 -o cam.yaml\n"
        "  camcal live --source capture.mp4 --target chessboard:9x6:0.025 -o camera.yaml\n"
        "  camcal live --device left=0 --device right=1 --target chessboard:9x6:0.025 -o rig.yaml\n"
        "over SSH: ssh -L 8765:127.0.0.1:8765 robot, then open http://127.0.0.1:8765/ here\n\n"
        + _grammar(),
    )
    d.add_argument("--device", action="append", metavar="DEV",
                   help="the camera: a device number (0), a V4L2 path (/dev/video2) or a stream "
                   "URL (rtsp://..., http://...), as OpenCV's VideoCapture opens them; a rig: "
                   "--device left=0 --device right=1 (read in turn, one frame each a moment)")
    d.add_argument("--source", action="append", metavar="VIDEO",
                   help="replay a video as if it were the camera (at its own frame rate); a "
                   "rig: --source left=l.mp4 --source right=r.mp4 (paired by frame number)")
    d.add_argument("--as-fast-as-possible", action="store_true",
                   help="with --source: replay as fast as triage takes the frames (every frame "
                   "judged, as camcal calibrate judges the file)")
    d.add_argument("--target", required=True, help=_TARGET_HELP)
    d.add_argument("--model", default="opencv5", help="lens model (default opencv5; see camcal "
                   "calibrate --help)")
    d.add_argument("-o", "--output", required=True, metavar="FILE",
                   help="camera file the Calibrate button writes (.yaml, .json); a rig file "
                   "for a rig")
    d.add_argument("--report", metavar="HTML", help="the report it writes (default: -o with "
                   ".html)")
    d.add_argument("--save-corners", metavar="FILE", help="corners file kept up to date with the "
                   "kept detections (default: -o with .corners.json; a rig: one per camera, "
                   "its name before .json)")
    d.add_argument("--host", default="127.0.0.1", help="address to serve on (default 127.0.0.1; "
                   "another one is reachable from other machines)")
    d.add_argument("--port", type=_port, default=8765, help="port (default 8765; 0: any free "
                   "one)")
    _workers_option(d)
    d.set_defaults(func=run)
