"""Kalibr camchain YAML (``camchain.yaml``): ``cam0: {camera_model, intrinsics,
distortion_model, distortion_coeffs, resolution, rostopic}``, then ``cam1`` ... with
``T_cn_cnm1`` (each camera's pose relative to the previous one) and ``cam_overlaps``; emitted
through PyYAML.

Nothing here knows a camcal model by name: a model declares its Kalibr name in
``Model.formats["kalibr"]`` as Kalibr's command line spells it, ``<camera_model>-<distortion>``
(``pinhole-radtan``, ``pinhole-equi``, ``omni-none``, ``eucm-none``, ``ds-none``), and the values
Kalibr lists for it - ``intrinsics`` followed by ``distortion_coeffs`` (four for ``radtan`` and
``equidistant``, one for ``fov``, none for ``none``) - through ``Model.to_format("kalibr",
params)`` / ``Model.from_format("kalibr", values)``: ``fu, fv, pu, pv`` and the coefficients by
default, an order the model declares in ``format_layouts["kalibr"]`` (``ds``: ``xi, alpha``
first), or a conversion (Kalibr's ``omni`` ``[xi, fu, fv, pu, pv]`` for ``ucm``).
``intrinsics`` are in OpenCV's pixel convention, without skew.
"""

from __future__ import annotations

import re

import numpy as np

from camcal import models
from camcal.errors import FormatError, InputError
from camcal.geometry.pose import Pose
from camcal.io._common import (
    CameraFile,
    FlowList,
    as_float,
    as_size,
    as_str,
    dump_yaml,
    need,
)
from camcal.io._rigfile import (
    RigFile,
    make_rig,
    not_held,
    pose_or_error,
    rows,
    why_not,
)
from camcal.io._table import (
    camcal_model_for,
    file_values,
    fit_to_format,
    formats_holding,
    make_camera,
    model_with_hint,
)

__all__ = [
    "camera_from_mapping",
    "camera_to_mapping",
    "dumps",
    "from_mapping",
    "hint_header",
    "model_hints",
    "sniff",
]

# Kalibr's spelling of its distortion models in a camchain, and their coefficient counts.
_DIST_IN_FILE = {"equi": "equidistant"}
_DIST_ALIASES = {"equidistant": "equi"}
_N_DIST = {"radtan": 4, "equi": 4, "fov": 1, "none": 0}


def _split(name: str) -> tuple[str, str]:
    """``pinhole-equi`` -> (``pinhole``, ``equi``)."""
    cm, _, dm = name.partition("-")
    return cm, dm or "none"


def _kalibr_vector(cam, row, dist: np.ndarray) -> np.ndarray:
    """``intrinsics + distortion_coeffs`` of ``cam`` as the format's model ``row``."""
    try:
        return file_values(cam, row, dist)
    except InputError as exc:
        others = ", ".join(f for f in formats_holding(cam.model) if f != "kalibr")
        err = FormatError(f"cannot write this {cam.model!r} camera as kalibr: {exc}; formats "
                          f"that hold {cam.model!r}: {others}")
        err.why = str(exc)
        raise err from None


def camera_to_mapping(cam, topic: str) -> dict:
    """One camera of a camchain (without ``T_cn_cnm1`` and ``cam_overlaps``)."""
    row, dist = fit_to_format(cam, "kalibr")
    cm, dm = _split(row.name)
    vec = _kalibr_vector(cam, row, dist)
    n = _N_DIST.get(dm, 0)
    w, h = cam.image_size
    return {
        "camera_model": cm,
        "distortion_coeffs": FlowList(float(v) for v in vec[vec.size - n :]),
        "distortion_model": _DIST_IN_FILE.get(dm, dm),
        "intrinsics": FlowList(float(v) for v in vec[: vec.size - n]),
        "resolution": FlowList([int(w), int(h)]),
        "rostopic": str(topic),
    }


def hint_header(models_by_key: dict[str, str]) -> str:
    """Comment lines naming each camera's camcal model (Kalibr ignores comments): a reader
    takes that model when it holds the values, so an ``opencv5`` camera with ``k3 = 0``
    (written as ``pinhole-radtan``) reads back as ``opencv5``."""
    return "".join(f"# camcal model of {k}: {m}\n" for k, m in models_by_key.items())


_HINT = re.compile(r"^#\s*camcal model of (cam\d+):\s*(\S+)\s*$", re.MULTILINE)


def model_hints(text: str) -> dict[str, str]:
    """``{"cam0": "opencv5", ...}`` from the comment lines :func:`hint_header` writes."""
    return {m.group(1): m.group(2) for m in _HINT.finditer(text)}


def dumps(cf: CameraFile, topic: str = "/cam0/image_raw") -> str:
    """Kalibr camchain YAML text for ``cf`` (a chain of one camera, ``cam0``)."""
    c = camera_to_mapping(cf.camera, topic)
    return hint_header({"cam0": cf.camera.model}) + dump_yaml(
        {"cam0": {"cam_overlaps": FlowList(), **c}})


def camera_from_mapping(c, source: str, key: str = "cam0", hint: str | None = None):
    """The :class:`Camera` of one camchain entry ``c`` (``key`` names it in messages; ``hint``
    is the camcal model a :func:`hint_header` comment names for it)."""
    if not isinstance(c, dict):
        raise FormatError(f"{source}: {key} must be a mapping")
    w = key + "."
    cm = as_str(need(c, "camera_model", source, w), w + "camera_model", source)
    dm = as_str(need(c, "distortion_model", source, w), w + "distortion_model", source)
    dm = _DIST_ALIASES.get(dm, dm)
    model = camcal_model_for("kalibr", f"{cm}-{dm}", source,
                             f"{w}camera_model + {w}distortion_model")
    layout = models.get(model).format_layout("kalibr")
    k = len(layout) - _N_DIST.get(dm, 0)
    intr = as_float(need(c, "intrinsics", source, w), w + "intrinsics", source)
    if intr.size != k:
        raise FormatError(f"{source}: {w}intrinsics must have {k} values "
                          f"({', '.join(layout[:k])}), got {intr.size}")
    dist = as_float(need(c, "distortion_coeffs", source, w), w + "distortion_coeffs", source,
                    _N_DIST.get(dm, 0))
    res = need(c, "resolution", source, w)
    if not isinstance(res, list) or len(res) != 2:
        raise FormatError(f"{source}: {w}resolution must be [width, height], got {res!r}")
    size = as_size(res[0], res[1], source, w + "resolution")
    try:
        p = np.asarray(models.get(model).from_format("kalibr", np.concatenate([intr, dist])),
                       dtype=np.float64)
    except (InputError, ValueError) as exc:
        raise FormatError(f"{source}: {w}intrinsics: {exc}") from None
    coeffs = p[5:]
    model, coeffs = model_with_hint(hint, model, coeffs) or (model, coeffs)
    return make_camera(model, *p[:5], coeffs, size, source)


def from_mapping(d: dict, source: str, text: str = "") -> CameraFile:
    """Parse the ``cam0`` entry of a Kalibr camchain mapping (``text``: the file, for the
    model comments)."""
    cam = camera_from_mapping(need(d, "cam0", source), source, "cam0",
                              model_hints(text).get("cam0"))
    return CameraFile(camera=cam, format="kalibr")


def sniff(d: dict) -> bool:
    """Whether a parsed mapping is a Kalibr camchain."""
    return isinstance(d.get("cam0"), dict) and "intrinsics" in d["cam0"]


# --- rigs: a chain of cameras --------------------------------------------------------------

_ROS_NAME = re.compile(r"^[A-Za-z][A-Za-z0-9_]*$")


def chain_mapping(rf: RigFile) -> dict:
    """The camchain of a rig: ``cam0`` .. ``camN`` with ``T_cn_cnm1`` and ``cam_overlaps``
    (every other camera unless the file knows them); names in ``rostopic``."""
    rig = rf.rig
    names = rig.names
    topics_ok = all(_ROS_NAME.match(n) for n in names)
    out = {}
    for i, n in enumerate(names):
        topic = f"/{n}/image_raw" if topics_ok else f"/cam{i}/image_raw"
        try:
            c = camera_to_mapping(rig.camera(n), topic)
        except FormatError as exc:
            raise not_held("kalibr", f"camera {n!r}: {why_not(exc)}") from None
        entry: dict = {}
        if i > 0:
            T = rig.pose(names[i - 1], n).matrix
            entry["T_cn_cnm1"] = [FlowList(float(v) for v in row) for row in T]
        if rf.overlaps is not None:
            ov = rf.overlaps.get(n, ())
        else:
            ov = tuple(m for m in names if m != n)
        entry["cam_overlaps"] = FlowList(names.index(m) for m in ov if m in names)
        entry.update(c)
        out[f"cam{i}"] = entry
    return out


def chain_from_mapping(d: dict, src: str, hints: dict | None = None) -> RigFile:
    """The rig of a camchain (``hints``: :func:`model_hints` of the file)."""
    keys = [k for k in d if isinstance(k, str) and re.fullmatch(r"cam\d+", k)]
    n = len(keys)
    if n == 0 or set(keys) != {f"cam{i}" for i in range(n)}:
        raise FormatError(f"{src}: a camchain holds cam0, cam1, ... numbered without gaps; got "
                          f"{', '.join(map(str, keys)) or 'none'}")
    names, cams, poses = [], {}, {}
    prev = Pose.identity()
    for i in range(n):
        key = f"cam{i}"
        c = d[key]
        cam = camera_from_mapping(c, src, key, (hints or {}).get(key))
        topic = c.get("rostopic")
        parts = [s for s in str(topic).split("/") if s] if isinstance(topic, str) else []
        names.append(parts[0] if parts else key)
        cams[key] = cam
        if i == 0:
            poses[key] = Pose.identity()
            continue
        T = rows(need(c, "T_cn_cnm1", src, key + "."), 4, 4, f"{key}.T_cn_cnm1", src)
        if not np.array_equal(T[3], [0.0, 0.0, 0.0, 1.0]):
            raise FormatError(f"{src}: {key}.T_cn_cnm1 must end in the row [0, 0, 0, 1]")
        prev = pose_or_error(T[:3, :3], T[:3, 3], f"{key}.T_cn_cnm1", src) @ prev
        poses[key] = prev
    if len(set(names)) != n:
        names = [f"cam{i}" for i in range(n)]
    rename = dict(zip([f"cam{i}" for i in range(n)], names, strict=True))
    overlaps = {}
    for i in range(n):
        ov = d[f"cam{i}"].get("cam_overlaps")
        if ov is None:
            continue
        if not isinstance(ov, list) or any(isinstance(j, bool) or not isinstance(j, int)
                                           or not 0 <= j < n or j == i for j in ov):
            raise FormatError(f"{src}: cam{i}.cam_overlaps must list other cameras' indices")
        overlaps[names[i]] = tuple(names[j] for j in ov)
    rig = make_rig({rename[k]: v for k, v in cams.items()},
                    {rename[k]: v for k, v in poses.items()}, src)
    return RigFile(rig=rig, format="kalibr", overlaps=overlaps or None)
