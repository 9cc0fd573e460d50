"""Helpers several test files share: the command line run in this process, and the small
camera of the synthetic videos."""

from __future__ import annotations

import contextlib
import io

import numpy as np

import camcal
from camcal import cli


def run(*args) -> tuple[int, str, str]:
    """``camcal ARGS...`` in this process: ``(exit status, stdout, stderr)``."""
    out, err = io.StringIO(), io.StringIO()
    with contextlib.redirect_stdout(out), contextlib.redirect_stderr(err):
        code = cli.main([str(a) for a in args])
    return code, out.getvalue(), err.getvalue()


def video_camera(w: int = 320, h: int = 240) -> camcal.Camera:
    """The synthetic videos' camera: f = 0.9 w, centred, a mild barrel (opencv5)."""
    f = 0.9 * w
    return camcal.Camera("opencv5", K=np.array([[f, 0, (w - 1) / 2], [0, f, (h - 1) / 2],
                                                [0, 0, 1.0]]),
                         dist=np.array([-0.1, 0.02, 0, 0, 0]), image_size=(w, h))
