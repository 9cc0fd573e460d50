"""COLMAP ``cameras.txt``: one line per camera, ``CAMERA_ID MODEL WIDTH HEIGHT PARAMS...``.

COLMAP puts the pixel origin at the top-left *corner* of the image, so the centre of the
top-left pixel is (0.5, 0.5) where OpenCV and camcal have (0, 0). :func:`colmap_from_camcal_pp`
is the one place that shift is applied (Schoenberger, COLMAP ``src/colmap/sensor/models.h``
and its documentation, "Cameras"); :func:`shift_note` says what it did, for the command line.
The distortion models ``OPENCV``, ``FULL_OPENCV`` and ``OPENCV_FISHEYE`` are OpenCV's formulas,
coefficient for coefficient.

The model is kept: a camera is written as the smallest COLMAP model that holds its values
(``OPENCV`` for an ``opencv5`` camera whose ``k3`` is zero), a comment line names the camcal
model (``# camcal model of camera 1: opencv5``; COLMAP ignores comments), and a reader takes
that model when it holds the values, else the smallest camcal model that does (a
``FULL_OPENCV`` camera with ``k4 = k5 = k6 = 0`` is ``opencv5``).

COLMAP's names and parameter lists are the models' declarations: ``Model.formats["colmap"]``
with ``fx, fy, cx, cy`` and the coefficients (``Model.format_layout("colmap")``), and the
single-focal models read as ``fx = fy`` (``SIMPLE_PINHOLE``, ``SIMPLE_RADIAL``, ``RADIAL``:
``Model.format_aliases["colmap"]``).
"""

from __future__ import annotations

import math
import re

import numpy as np

from camcal import models
from camcal.errors import FormatError
from camcal.io._common import CameraFile, as_size, yaml_float
from camcal.io._table import (
    alias_for,
    camcal_model_for,
    file_values,
    fit_to_format,
    make_camera,
    model_with_hint,
    params_from_alias,
    smallest_model,
)

__all__ = [
    "PIXEL_CENTER_OFFSET",
    "colmap_from_camcal_pp",
    "dumps",
    "loads",
    "shift_note",
    "sniff",
]

#: COLMAP pixel coordinate of the point camcal calls (0, 0): the centre of the top-left pixel.
PIXEL_CENTER_OFFSET = 0.5

_HINT = re.compile(r"^#\s*camcal model of camera (\d+):\s*(\S+)\s*$")


def colmap_from_camcal_pp(cx: float, cy: float, inverse: bool = False) -> tuple[float, float]:
    """Principal point in COLMAP's pixel convention from camcal's (or back, if ``inverse``)."""
    s = -PIXEL_CENTER_OFFSET if inverse else PIXEL_CENTER_OFFSET
    return cx + s, cy + s


def shift_note(cx: float, cy: float, inverse: bool = False) -> str:
    """What the conversion did to the principal point, in words (for the command line).

    Parameters
    ----------
    cx, cy : float
        The principal point before the conversion: camcal's (OpenCV's) when writing COLMAP,
        COLMAP's when ``inverse`` (reading it).
    """
    nx, ny = colmap_from_camcal_pp(cx, cy, inverse)
    if inverse:
        return (
            f"principal point shifted by -{PIXEL_CENTER_OFFSET:g} px from COLMAP's pixel "
            f"convention (pixel centres at +0.5) to camcal's/OpenCV's: ({cx:.6g}, {cy:.6g}) -> "
            f"({nx:.6g}, {ny:.6g})"
        )
    return (
        f"principal point shifted by +{PIXEL_CENTER_OFFSET:g} px to COLMAP's pixel convention "
        f"(pixel centres at +0.5): ({cx:.6g}, {cy:.6g}) -> ({nx:.6g}, {ny:.6g})"
    )


def dumps(cf: CameraFile, camera_id: int = 1) -> str:
    """COLMAP cameras.txt text for ``cf`` (one camera)."""
    cam = cf.camera
    row, dist = fit_to_format(cam, "colmap")
    values = file_values(cam, row, dist)
    layout = models.get(row.model).format_layout("colmap")
    i, j = layout.index("cx"), layout.index("cy")
    values[i], values[j] = colmap_from_camcal_pp(values[i], values[j])
    w, h = cam.image_size
    vals = " ".join(yaml_float(v) for v in values)
    return (
        "# Camera list with one line of data per camera:\n"
        "#   CAMERA_ID, MODEL, WIDTH, HEIGHT, PARAMS[]\n"
        "# Number of cameras: 1\n"
        f"# camcal model of camera {camera_id}: {cam.model}\n"
        f"{camera_id} {row.name} {w} {h} {vals}\n"
    )


def _numbers(tokens: list[str], what: str, source: str) -> np.ndarray:
    try:
        vals = [float(t) for t in tokens]
    except ValueError:
        raise FormatError(f"{source}: {what} must be numbers, got {' '.join(tokens)[:60]!r}") \
            from None
    if not all(math.isfinite(v) for v in vals):
        raise FormatError(f"{source}: {what} hold NaN, inf or a number too large")
    return np.array(vals)


def _integer(token: str, what: str, source: str) -> int:
    if not token.isdigit() or len(token) > 10:
        raise FormatError(f"{source}: {what} must be a positive integer, got {token[:20]!r}")
    return int(token)


def loads(text: str, source: str) -> CameraFile:
    """Parse the first camera of a COLMAP cameras.txt."""
    lines = [ln.strip() for ln in text.splitlines()]
    hints = {m.group(1): m.group(2) for m in map(_HINT.match, lines) if m}
    lines = [ln for ln in lines if ln and not ln.startswith("#")]
    if not lines:
        raise FormatError(f"{source}: no camera line (CAMERA_ID MODEL WIDTH HEIGHT PARAMS...)")
    fields = lines[0].split()
    if len(fields) < 5:
        raise FormatError(f"{source}: camera line must be CAMERA_ID MODEL WIDTH HEIGHT PARAMS...")
    name = fields[1]
    _integer(fields[0], "CAMERA_ID", source)
    size = as_size(
        _integer(fields[2], "WIDTH", source), _integer(fields[3], "HEIGHT", source), source
    )
    p = _numbers(fields[4:], f"{name} parameters", source)
    alias = alias_for("colmap", name)
    if alias is not None:
        n = len(alias.alias.layout)
        if p.size != n:
            raise FormatError(f"{source}: {name} takes {n} parameters, got {p.size}")
        full = params_from_alias(alias, p)
        model = alias.model
        fx, fy, cx, cy = full[:4]
        dist = full[5:]
    else:
        row_model = camcal_model_for("colmap", name, source, "MODEL")
        lens = models.get(row_model)
        n = len(lens.format_layout("colmap"))
        if p.size != n:
            raise FormatError(f"{source}: {name} takes {n} parameters, got {p.size}")
        full = lens.from_format("colmap", p)
        fx, fy, cx, cy = full[:4]
        hinted = model_with_hint(hints.get(fields[0]), row_model, full[5:])
        model, dist = hinted or smallest_model("colmap", row_model, full[5:])
    cx, cy = colmap_from_camcal_pp(cx, cy, inverse=True)
    return CameraFile(
        camera=make_camera(model, fx, fy, cx, cy, 0.0, dist, size, source), format="colmap"
    )


def sniff(text: str) -> bool:
    """Whether text looks like a COLMAP cameras.txt."""
    for ln in text.splitlines():
        ln = ln.strip()
        if ln and not ln.startswith("#"):
            f = ln.split()
            return len(f) >= 5 and f[0].isdigit() and f[1].isupper()
    return "CAMERA_ID" in text
