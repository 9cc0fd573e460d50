"""COLMAP ``cameras.txt``: one line per camera, ``CAMERA_ID MODEL WIDTH HEIGHT PARAMS...``.

COLMAP puts the pixel origin at the top-left *corner* of the image, so the centre of the
top-left pixel is (0.5, 0.5) where OpenCV and camcal have (0, 0). :func:`colmap_from_camcal_pp`
is the one place that shift is applied (Schoenberger, COLMAP ``src/colmap/sensor/models.h``
and its documentation, "Cameras"). The distortion models ``OPENCV``, ``FULL_OPENCV`` and
``OPENCV_FISHEYE`` are OpenCV's formulas, coefficient for coefficient.
"""

from __future__ import annotations

import numpy as np

from camcal.errors import FormatError
from camcal.io._common import CameraFile, as_float, as_size, yaml_float
from camcal.io._table import camcal_model_for, fit_to_format, make_camera

__all__ = ["PIXEL_CENTER_OFFSET", "colmap_from_camcal_pp", "dumps", "loads", "sniff"]

#: COLMAP pixel coordinate of the point camcal calls (0, 0): the centre of the top-left pixel.
PIXEL_CENTER_OFFSET = 0.5

# Parameter count of each model COLMAP writes with fx, fy, cx, cy first.
_N_PARAMS = {"PINHOLE": 4, "OPENCV": 8, "FULL_OPENCV": 12, "OPENCV_FISHEYE": 8}
# Models COLMAP has with one focal length; read (not written), as camcal models with fx = fy.
# name -> (parameter count, camcal model, number of leading radial coefficients)
_SINGLE_FOCAL = {
    "SIMPLE_PINHOLE": (3, "pinhole", 0),
    "SIMPLE_RADIAL": (4, "opencv4", 1),
    "RADIAL": (5, "opencv4", 2),
}


def colmap_from_camcal_pp(cx: float, cy: float, inverse: bool = False) -> tuple[float, float]:
    """Principal point in COLMAP's pixel convention from camcal's (or back, if ``inverse``)."""
    s = -PIXEL_CENTER_OFFSET if inverse else PIXEL_CENTER_OFFSET
    return cx + s, cy + s


def dumps(cf: CameraFile, camera_id: int = 1) -> str:
    """COLMAP cameras.txt text for ``cf`` (one camera)."""
    cam = cf.camera
    row, dist = fit_to_format(cam, "colmap")
    fx, fy, cx, cy = cam.params[:4]
    cx, cy = colmap_from_camcal_pp(cx, cy)
    w, h = cam.image_size
    vals = " ".join(yaml_float(v) for v in np.concatenate([[fx, fy, cx, cy], dist]))
    return (
        "# Camera list with one line of data per camera:\n"
        "#   CAMERA_ID, MODEL, WIDTH, HEIGHT, PARAMS[]\n"
        "# Number of cameras: 1\n"
        f"{camera_id} {row.name} {w} {h} {vals}\n"
    )


def loads(text: str, source: str) -> CameraFile:
    """Parse the first camera of a COLMAP cameras.txt."""
    lines = [ln.strip() for ln in text.splitlines()]
    lines = [ln for ln in lines if ln and not ln.startswith("#")]
    if not lines:
        raise FormatError(f"{source}: no camera line (CAMERA_ID MODEL WIDTH HEIGHT PARAMS...)")
    fields = lines[0].split()
    if len(fields) < 5:
        raise FormatError(f"{source}: camera line must be CAMERA_ID MODEL WIDTH HEIGHT PARAMS...")
    name = fields[1]
    try:
        w, h = int(fields[2]), int(fields[3])
    except ValueError:
        raise FormatError(
            f"{source}: WIDTH and HEIGHT must be integers, got {fields[2:4]}"
        ) from None
    size = as_size(w, h, source)
    p = as_float(fields[4:], f"{name} parameters", source)
    if name in _SINGLE_FOCAL:
        n, model, n_radial = _SINGLE_FOCAL[name]
        if p.size != n:
            raise FormatError(f"{source}: {name} takes {n} parameters, got {p.size}")
        f, cx, cy = p[:3]
        dist = np.zeros(0 if model == "pinhole" else 4)
        dist[:n_radial] = p[3:]
        fx = fy = f
    else:
        model = camcal_model_for("colmap", name, source)
        if p.size != _N_PARAMS[name]:
            raise FormatError(f"{source}: {name} takes {_N_PARAMS[name]} parameters, got {p.size}")
        fx, fy, cx, cy = p[:4]
        dist = p[4:]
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
