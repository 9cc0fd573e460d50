"""MATLAB's ``cameraParameters`` as a struct written to JSON: ``jsonencode(toStruct(params))``
and ``cameraParameters(jsondecode(text))`` back (Computer Vision Toolbox; its camera model is
Bouguet's Camera Calibration Toolbox's, Heikkila & Silven 1997 - OpenCV's ``k1 k2 p1 p2 k3``).

Fields read and written::

    K                      3x3, [[fx, s, cx], [0, fy, cy], [0, 0, 1]]  (R2022b on; earlier
                           releases wrote IntrinsicMatrix = K', which is read too)
    RadialDistortion       [k1, k2] or [k1, k2, k3]
    TangentialDistortion   [p1, p2]
    ImageSize              [rows, columns] = [height, width]
    NumRadialDistortionCoefficients, EstimateSkew, EstimateTangentialDistortion

MATLAB's pixels are 1-based: the centre of the top-left pixel is (1, 1) where camcal and OpenCV
have (0, 0), so the principal point in the file is camcal's plus one pixel in both axes
(:func:`matlab_from_camcal_pp`, the one place that shift is applied; :func:`shift_note` says
it). MATLAB's models are the OpenCV family's members with two or three radial coefficients
(``Model.formats["matlab"]``: ``opencv4``, ``opencv5``; a ``pinhole`` camera is written as
``opencv4`` with zeros), named here by their ``NumRadialDistortionCoefficients``, which a
reader takes from that field or, as MATLAB defines it, from ``RadialDistortion``'s elements.
MATLAB has skew (``K(1, 2)``, camcal's ``skew``). A camera's other fields in the struct
(``WorldPoints``, ``RotationVectors``, ``ReprojectionErrors``, ...) are not read.
"""

from __future__ import annotations

import numpy as np

from camcal import models
from camcal.errors import FormatError
from camcal.io._common import CameraFile, as_float, as_int, as_size, dump_json, load_json, need
from camcal.io._table import camcal_model_for, fit_to_format, make_camera

__all__ = ["PIXEL_ORIGIN_OFFSET", "dumps", "from_mapping", "loads", "matlab_from_camcal_pp",
           "shift_note", "sniff"]

#: MATLAB pixel coordinate of the point camcal calls (0, 0): the centre of the top-left pixel.
PIXEL_ORIGIN_OFFSET = 1.0
_RADIAL = ("k1", "k2", "k3")
_TANGENTIAL = ("p1", "p2")
_FIELDS = ("RadialDistortion", "TangentialDistortion", "IntrinsicMatrix",
           "NumRadialDistortionCoefficients")


def matlab_from_camcal_pp(cx: float, cy: float, inverse: bool = False) -> tuple[float, float]:
    """Principal point in MATLAB's 1-based pixels from camcal's (or back, if ``inverse``)."""
    s = -PIXEL_ORIGIN_OFFSET if inverse else PIXEL_ORIGIN_OFFSET
    return cx + s, cy + s


def shift_note(cx: float, cy: float, inverse: bool = False) -> str:
    """What the conversion did to the principal point, in words (for the command line)."""
    nx, ny = matlab_from_camcal_pp(cx, cy, inverse)
    if inverse:
        return (f"principal point shifted by -{PIXEL_ORIGIN_OFFSET:g} px from MATLAB's 1-based "
                f"pixels to camcal's/OpenCV's: ({cx:.6g}, {cy:.6g}) -> ({nx:.6g}, {ny:.6g})")
    return (f"principal point shifted by +{PIXEL_ORIGIN_OFFSET:g} px to MATLAB's 1-based pixels "
            f"(the top-left pixel's centre is (1, 1)): ({cx:.6g}, {cy:.6g}) -> "
            f"({nx:.6g}, {ny:.6g})")


def sniff(d: dict) -> bool:
    """Whether a parsed JSON object is a MATLAB cameraParameters struct (has one of its
    fields)."""
    return "format_version" not in d and any(k in d for k in _FIELDS)


def _name(n_radial: int) -> str:
    return f"NumRadialDistortionCoefficients={n_radial}"


def dumps(cf: CameraFile) -> str:
    """MATLAB cameraParameters struct (JSON) text for ``cf``."""
    cam = cf.camera
    row, dist = fit_to_format(cam, "matlab")
    lens = models.get(row.model)
    coeff = dict(zip(lens.dist_names, dist, strict=True))
    radial = [coeff[k] for k in _RADIAL if k in coeff]
    K = cam.K
    K[0, 2], K[1, 2] = matlab_from_camcal_pp(K[0, 2], K[1, 2])
    w, h = cam.image_size
    d = {
        "K": K.tolist(),
        "RadialDistortion": [float(v) for v in radial],
        "TangentialDistortion": [float(coeff[k]) for k in _TANGENTIAL],
        "ImageSize": [int(h), int(w)],
        "NumRadialDistortionCoefficients": len(radial),
        "EstimateSkew": bool(cam.params[4] != 0.0),
        "EstimateTangentialDistortion": True,
    }
    return dump_json(d) + "\n"


def _matrix3(d: dict, src: str) -> np.ndarray:
    if "K" in d:
        K = as_float(d["K"], "K", src, 9).reshape(3, 3)
        if "IntrinsicMatrix" in d:
            other = as_float(d["IntrinsicMatrix"], "IntrinsicMatrix", src, 9).reshape(3, 3).T
            if not np.allclose(other, K, rtol=1e-12, atol=1e-9):
                raise FormatError(f"{src}: K and IntrinsicMatrix (= K') are both given and "
                                  "differ")
    else:
        K = as_float(need(d, "IntrinsicMatrix", src), "IntrinsicMatrix", src, 9).reshape(3, 3).T
    if not (K[1, 0] == 0 and K[2, 0] == 0 and K[2, 1] == 0 and K[2, 2] == 1):
        raise FormatError(f"{src}: K must be [[fx, s, cx], [0, fy, cy], [0, 0, 1]] "
                          "(IntrinsicMatrix its transpose)")
    return K


def from_mapping(d: dict, src: str) -> CameraFile:
    """Parse a MATLAB cameraParameters struct (already loaded from JSON)."""
    K = _matrix3(d, src)
    radial = as_float(need(d, "RadialDistortion", src), "RadialDistortion", src)
    n = radial.size
    if "NumRadialDistortionCoefficients" in d:
        n = as_int(d["NumRadialDistortionCoefficients"], "NumRadialDistortionCoefficients", src,
                   0, 16)
        if n != radial.size:
            raise FormatError(f"{src}: NumRadialDistortionCoefficients is {n} but "
                              f"RadialDistortion has {radial.size}")
    model = camcal_model_for("matlab", _name(n), src, "RadialDistortion")
    lens = models.get(model)
    tangential = np.zeros(2)
    if d.get("TangentialDistortion") is not None:
        tangential = as_float(d["TangentialDistortion"], "TangentialDistortion", src, 2)
    coeff = dict(zip(_RADIAL, radial, strict=False)) | dict(zip(_TANGENTIAL, tangential,
                                                                 strict=True))
    dist = [coeff.get(k, 0.0) for k in lens.dist_names]
    size = None
    if d.get("ImageSize") is not None:
        rc = as_float(d["ImageSize"], "ImageSize", src, 2)
        size = as_size(rc[1], rc[0], src, "ImageSize [rows, columns]")
    cx, cy = matlab_from_camcal_pp(K[0, 2], K[1, 2], inverse=True)
    cam = make_camera(model, K[0, 0], K[1, 1], cx, cy, K[0, 1], dist, size, src)
    return CameraFile(camera=cam, format="matlab")


def loads(text: str, src: str) -> CameraFile:
    return from_mapping(load_json(text, src), src)
