"""The ``camcal`` command line: a thin layer over the library, one module per command.

Commands: ``demo``, ``detect``, ``calibrate``, ``rectify``, ``undistort``, ``convert``,
``show``, ``report``, ``diff``, ``batch``. Exit codes: 0 success, 2 bad input (the message
names the file, view or option and the fix), 1 calibration failed (with the reason), 141
standard output was closed by its reader (``camcal ... | head``: the command ends quietly, as a
Unix tool killed by SIGPIPE does). Every output file goes through one atomic writer (temporary
name, then renamed onto the file or a symlink's target; a device or FIFO is written directly;
``-o -`` is standard output), so a failed command leaves no partial file. Errors are one line
on stderr, never a traceback (set ``CAMCAL_DEBUG=1`` to see one). Start-up imports only what
parsing needs: SciPy, OpenCV, rich and matplotlib load when a command uses them.
"""

from __future__ import annotations

import argparse
import importlib
import os
import sys
from collections.abc import Sequence

# A command line process is camcal's own: its linear algebra is on matrices of tens of
# parameters, where a BLAS thread pool only costs start-up and competes with the detection
# threads (measured: small LAPACK calls many times slower on a loaded machine). Set before
# NumPy loads; a value the user set wins.
for _var in ("OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS"):
    os.environ.setdefault(_var, "1")

from camcal.cli._common import (  # noqa: E402 - after the thread settings, as NumPy may load
    EXIT_BAD_INPUT,
    EXIT_CLOSED_PIPE,
    EXIT_FAILED,
    _Parser,
    _UsageError,
)
from camcal.errors import CalibrationError, DetectionError, FormatError, InputError  # noqa: E402

__all__ = ["main", "build_parser"]

#: The commands, in the order ``camcal --help`` lists them, with the one line it shows; each is
#: the module ``camcal.cli.<name>`` with ``add_parser(sub)`` (which declares the same line:
#: tests/test_hardening.py checks they agree). A command's module - and whatever it imports -
#: is loaded only when that command runs or its help is asked for, so ``camcal --help`` starts
#: without NumPy.
COMMANDS: dict[str, str] = {
    "demo": "render, detect and calibrate a known camera",
    "detect": "find a target in images, write a corners file",
    "calibrate": "calibrate a camera from images or a corners file",
    "rectify": "rectify stereo image pairs with a rig file",
    "undistort": "undistort images with a camera file",
    "convert": "convert a camera (or rig) file to another format",
    "show": "print a camera or rig file",
    "report": "write the calibration report: one self-contained HTML page",
    "diff": "compare two camera files: projection difference after the fitted rotation",
    "guide": "where to hold the board next: the most informative next poses",
    "live": "calibrate live in the browser: picture, coverage, where to hold the board next",
    "batch": "calibrate every camera and rig of a manifest, resumably",
}


def __getattr__(name: str):
    """``camcal.cli.demo`` and the other command modules, imported on first use."""
    if name in COMMANDS or name == "_common":
        return importlib.import_module(f"camcal.cli.{name}")
    raise AttributeError(f"module 'camcal.cli' has no attribute {name!r}")


def build_parser(command: str | None = "*") -> argparse.ArgumentParser:
    """The ``camcal`` parser.

    Parameters
    ----------
    command : str or None
        The command whose module declares its full parser; the others are listed by name and
        help line only. ``"*"`` (the default) declares every command; None declares none (all
        ``camcal --help`` needs).
    """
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
        "exit codes: 0 success, 2 bad input, 1 calibration failed, 141 output pipe closed",
    )
    p.add_argument("--version", action="version", version=f"camcal {_version()}")
    sub = p.add_subparsers(dest="command", metavar="COMMAND", parser_class=_Parser)
    for name, line in COMMANDS.items():
        if command == "*" or command == name:
            importlib.import_module(f"camcal.cli.{name}").add_parser(sub)
        else:
            sub.add_parser(name, help=line)
    return p


def _command_in(argv: Sequence[str]) -> str | None:
    """The command named on the command line (the first argument that is one), if any."""
    for a in argv:
        if a in COMMANDS:
            return a
        if not a.startswith("-"):
            return None
    return None


def _version() -> str:
    import camcal

    return camcal.__version__


def _one_line(exc: BaseException) -> str:
    lines = [s.strip() for s in str(exc).strip().splitlines() if s.strip()]
    if not lines:
        return type(exc).__name__
    return lines[0] + (" (see --help)" if len(lines) > 1 else "")


def _silence_stdout() -> None:
    """The reader of standard output went away: send what is still buffered to /dev/null, so
    that neither this process nor the interpreter's exit reports the closed pipe."""
    try:
        devnull = os.open(os.devnull, os.O_WRONLY)
        os.dup2(devnull, sys.stdout.fileno())
        os.close(devnull)
    except (OSError, ValueError, AttributeError):  # no real file behind stdout (captured)
        pass


def entry() -> None:
    """The ``camcal`` command: :func:`main`, then leave without the interpreter's teardown.

    When a command has finished, its files are written and closed and nothing camcal starts
    is still running (no threads, no exit handlers); what remains is the interpreter tearing
    down NumPy, OpenCV, PyYAML and rich module by module, about 30 ms of a calibration from 13
    images. So the buffered output is flushed and the process ends with the exit code at once.
    (:func:`main` itself returns, for callers inside Python.)
    """
    code = main()
    try:
        sys.stdout.flush()
    except BrokenPipeError:  # the reader left after main's own flush: end as main does then
        _silence_stdout()
        code = code or EXIT_CLOSED_PIPE
    except (OSError, ValueError):
        pass
    try:
        sys.stderr.flush()
    except (OSError, ValueError):
        pass
    os._exit(code)


def main(argv: Sequence[str] | None = None) -> int:
    """Run the command line; returns the exit code (0 ok, 2 bad input, 1 calibration failed)."""
    debug = bool(os.environ.get("CAMCAL_DEBUG"))
    name = "camcal"
    argv = sys.argv[1:] if argv is None else [str(a) for a in argv]
    try:
        args = build_parser(_command_in(argv)).parse_args(argv)
        if getattr(args, "func", None) is None:
            build_parser(None).print_help()
            return EXIT_BAD_INPUT
        name = f"camcal {args.command}"
        code = int(args.func(args))
        sys.stdout.flush()  # a closed pipe shows here, inside the handlers, not at exit
        return code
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
    except BrokenPipeError:
        _silence_stdout()
        return EXIT_CLOSED_PIPE
    except Exception as exc:  # a bug: still one line, never a traceback unless asked
        if debug:
            raise
        print(
            f"{name}: internal error: {type(exc).__name__}: {_one_line(exc)} "
            "(rerun with CAMCAL_DEBUG=1 for the traceback and please report it)",
            file=sys.stderr,
        )
        return EXIT_FAILED

