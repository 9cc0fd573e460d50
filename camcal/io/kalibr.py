"""Kalibr camchain YAML (``camchain.yaml``): ``cam0: {camera_model, intrinsics,
distortion_model, distortion_coeffs, resolution}``.

Kalibr's ``pinhole-radtan`` is OpenCV's four-coefficient model and ``pinhole-equi`` is OpenCV's
fisheye (Kannala-Brandt with four coefficients); ``intrinsics`` are ``[fu, fv, pu, pv]`` in
OpenCV's pixel convention, without skew. Only ``cam0`` is read from a multi-camera chain.
"""

from __future__ import annotations

from camcal.errors import FormatError
from camcal.io._common import CameraFile, as_float, as_size, need, yaml_float
from camcal.io._table import camcal_model_for, fit_to_format, make_camera

__all__ = ["dumps", "from_mapping", "sniff"]

# Kalibr spells the table's model as camera_model + distortion_model.
_SPLIT = {"pinhole-radtan": ("pinhole", "radtan"), "pinhole-equi": ("pinhole", "equidistant")}
_DIST_ALIASES = {"equi": "equidistant"}


def dumps(cf: CameraFile, topic: str = "/cam0/image_raw") -> str:
    """Kalibr camchain YAML text for ``cf`` (a chain of one camera, ``cam0``)."""
    cam = cf.camera
    row, dist = fit_to_format(cam, "kalibr")
    cm, dm = _SPLIT[row.name]
    fx, fy, cx, cy = cam.params[:4]
    w, h = cam.image_size
    return "".join(
        [
            "cam0:\n",
            "  cam_overlaps: []\n",
            f"  camera_model: {cm}\n",
            f"  distortion_coeffs: [{', '.join(yaml_float(v) for v in dist)}]\n",
            f"  distortion_model: {dm}\n",
            f"  intrinsics: [{', '.join(yaml_float(v) for v in (fx, fy, cx, cy))}]\n",
            f"  resolution: [{w}, {h}]\n",
            f"  rostopic: {topic}\n",
        ]
    )


def from_mapping(d: dict, source: str) -> CameraFile:
    """Parse the ``cam0`` entry of a Kalibr camchain mapping."""
    c = need(d, "cam0", source)
    if not isinstance(c, dict):
        raise FormatError(f"{source}: cam0 must be a mapping")
    cm = str(need(c, "camera_model", source, "cam0."))
    dm = str(need(c, "distortion_model", source, "cam0."))
    dm = _DIST_ALIASES.get(dm, dm)
    joined = {v: k for k, v in _SPLIT.items()}.get((cm, dm), f"{cm}-{dm}")
    model = camcal_model_for("kalibr", joined, source)
    intr = as_float(need(c, "intrinsics", source, "cam0."), "cam0.intrinsics", source, 4)
    dist = as_float(
        need(c, "distortion_coeffs", source, "cam0."), "cam0.distortion_coeffs", source, 4
    )
    res = need(c, "resolution", source, "cam0.")
    if not isinstance(res, list) or len(res) != 2:
        raise FormatError(f"{source}: cam0.resolution must be [width, height], got {res!r}")
    size = as_size(res[0], res[1], source)
    cam = make_camera(model, intr[0], intr[1], intr[2], intr[3], 0.0, dist, size, source)
    return CameraFile(camera=cam, format="kalibr")


def sniff(d: dict) -> bool:
    """Whether a parsed mapping is a Kalibr camchain."""
    return isinstance(d.get("cam0"), dict) and "intrinsics" in d["cam0"]
