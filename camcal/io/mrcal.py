"""mrcal's ``.cameramodel``: one camera, as the text of a Python dict literal.

Keys (mrcal's ``mrcal.cameramodel`` reads and writes them; Kogan, mrcal documentation,
"Camera model representation")::

    {
        'lensmodel':  'LENSMODEL_OPENCV8',
        'intrinsics': [fx, fy, cx, cy, *coefficients],
        'rt_cam_ref': [rx, ry, rz, tx, ty, tz],   # cam_from_ref: X_cam = R(r) X_ref + t
        'extrinsics': [...],                      # the same, under mrcal < 2.5's name
        'imagersize': [width, height],
        'valid_intrinsics_region': [[u, v], ...], # optional: a closed outline, pixels
    }

A file may also hold ``optimization_inputs`` (mrcal's own solver state, base85 bytes) and
``icam_intrinsics``; camcal does not read them. Older files name the model ``distortion_model``
or ``lens_model`` and spell it ``DISTORTION_...``; both are read. mrcal's pixel convention is
OpenCV's (its ``LENSMODEL_OPENCV*`` project exactly as ``cv2.projectPoints`` with the same
``K``; pixel centres are at integers), so nothing shifts; mrcal has no skew.

The text is parsed with :func:`ast.literal_eval` only - literals, never code - and every value
is checked like any other camera file's. Models map by their declarations
(``Model.format_names()["mrcal"]``: ``LENSMODEL_PINHOLE``, ``LENSMODEL_OPENCV4/5/8/12``, the
splined model from its configuration; ``LENSMODEL_STEREOGRAPHIC`` is ``ucm`` with ``alpha =
1/2``, an alias); the intrinsics are ``Model.to_format("mrcal", params)``. A comment line
names the camcal model (``# camcal model: opencv14``), which a reader takes when it holds the
values (an ``opencv14`` camera without tilt is written as ``LENSMODEL_OPENCV12``).

A rig is one ``.cameramodel`` per camera (mrcal's own layout), each ``rt_cam_ref`` the
camera's ``cam_from_rig``; reading re-references them to the first camera, camcal's rig frame.
"""

from __future__ import annotations

import ast
import re
from pathlib import Path

import numpy as np

from camcal import models
from camcal.errors import FormatError, InputError
from camcal.geometry.pose import Pose
from camcal.io._common import (
    CameraFile,
    as_float,
    as_size,
    as_str,
    guard_input_error,
    need,
    top_mapping,
    yaml_float,
)
from camcal.io._rigfile import (
    RigFile,
    make_rig,
    not_held,
    per_camera_paths,
    pose_or_error,
    why_not,
)
from camcal.io._table import (
    alias_for,
    camcal_model_for,
    file_values,
    fit_to_format,
    make_camera,
    model_with_hint,
    params_from_alias,
)

__all__ = ["SUFFIX", "dumps", "from_mapping", "loads", "parse", "sniff"]

#: The file name extension mrcal gives camera models.
SUFFIX = ".cameramodel"

_HINT = re.compile(r"^#\s*camcal model:\s*(\S+)\s*$", re.MULTILINE)
# The first key of the dict, after comment lines: how a .cameramodel starts.
_START = re.compile(r"\A\s*(?:#[^\n]*\n\s*)*\{\s*(?:#[^\n]*\n\s*)*['\"](lensmodel|lens_model|"
                    r"distortion_model|intrinsics)['\"]\s*:")
_LEGACY_NAMES = ("lens_model", "distortion_model")


def sniff(text: str) -> bool:
    """Whether text looks like a ``.cameramodel`` (a dict literal whose first key is mrcal's)."""
    return _START.match(text) is not None


def parse(text: str, source: str) -> dict:
    """The dict of a ``.cameramodel`` text (:func:`ast.literal_eval`: literals only).

    Raises
    ------
    FormatError
        Not a Python literal, or not a dict with string keys; the message names ``source``.
    """
    try:
        d = ast.literal_eval(text)
    except (SyntaxError, ValueError, TypeError, MemoryError, RecursionError) as exc:
        why = getattr(exc, "msg", None) or str(exc) or type(exc).__name__
        line = getattr(exc, "lineno", None)
        where = f" at line {line}" if line else ""
        raise FormatError(
            f"{source}: not a valid mrcal .cameramodel (a Python dict literal){where}: "
            f"{str(why)[:80]}"
        ) from None
    if isinstance(d, dict) and not all(isinstance(k, str) for k in d):
        raise FormatError(f"{source}: the keys of a .cameramodel are strings ('lensmodel', ...)")
    return top_mapping(d, source, "dict (a .cameramodel)")


def _lensmodel(d: dict, source: str) -> tuple[str, str]:
    """``(the file's model name, the key it was under)``."""
    key = next((k for k in ("lensmodel", *_LEGACY_NAMES) if k in d), "lensmodel")
    name = as_str(need(d, key, source), key, source)
    return name.replace("DISTORTION_", "LENSMODEL_", 1), key


def _pose(d: dict, source: str) -> Pose:
    """``cam_from_ref`` of ``rt_cam_ref`` (or the legacy ``extrinsics``; identity if neither)."""
    rt = None
    for key in ("rt_cam_ref", "extrinsics"):
        if key in d:
            v = as_float(d[key], key, source, 6)
            if rt is not None and np.max(np.abs(v - rt)) > 1e-9:
                raise FormatError(f"{source}: rt_cam_ref and extrinsics are both given and differ")
            rt = v
    if rt is None:
        return Pose.identity()
    try:
        return Pose.from_rvec(rt[:3], rt[3:])
    except InputError as exc:
        raise FormatError(f"{source}: rt_cam_ref: {exc}") from None


def _region(d: dict, source: str) -> tuple[tuple[float, float], ...] | None:
    key = "valid_intrinsics_region"
    if d.get(key) is None:
        return None
    v = as_float(d[key], key, source)
    if v.size % 2 or (0 < v.size < 8):
        raise FormatError(f"{source}: {key} must be a list of at least 4 [u, v] pixels (a closed "
                          f"outline) or empty, got {v.size} numbers")
    return tuple((float(u), float(w)) for u, w in v.reshape(-1, 2)) or None


def from_mapping(d: dict, source: str, hint: str | None = None) -> tuple[CameraFile, Pose]:
    """The camera of a parsed ``.cameramodel`` and its ``cam_from_ref`` (``hint``: the camcal
    model a comment names)."""
    name, key = _lensmodel(d, source)
    alias = alias_for("mrcal", name)
    model = alias.model if alias is not None else camcal_model_for("mrcal", name, source, key)
    # a configured name (splined) is checked by its family's parser
    lens = guard_input_error(lambda: models.get(model), f"{source}: {key}")
    n = len(alias.alias.layout) if alias is not None else len(lens.format_layout("mrcal"))
    values = as_float(need(d, "intrinsics", source), "intrinsics", source)
    if values.size != n:
        raise FormatError(f"{source}: intrinsics must have {n} values for {name}, got "
                          f"{values.size}")
    size_v = need(d, "imagersize", source)
    if not isinstance(size_v, list | tuple) or len(size_v) != 2:
        raise FormatError(f"{source}: imagersize must be [width, height], got {size_v!r}")
    size = as_size(size_v[0], size_v[1], source, "imagersize")
    try:
        p = params_from_alias(alias, values) if alias is not None else \
            np.asarray(lens.from_format("mrcal", values), dtype=np.float64)
    except InputError as exc:
        raise FormatError(f"{source}: intrinsics: {exc}") from None
    coeffs = p[5:]
    model, coeffs = model_with_hint(hint, model, coeffs) or (model, coeffs)
    cam = make_camera(model, *p[:5], coeffs, size, source)
    return (CameraFile(camera=cam, format="mrcal", valid_region=_region(d, source)),
            _pose(d, source))


def loads(text: str, source: str) -> CameraFile:
    """Parse a ``.cameramodel`` text (the camera; its ``rt_cam_ref`` is for rigs)."""
    return from_mapping(parse(text, source), source, model_hint(text))[0]


def model_hint(text: str) -> str | None:
    """The camcal model a ``# camcal model: ...`` comment names, if any."""
    m = _HINT.search(text)
    return m.group(1) if m else None


def _floats(values) -> str:
    return "[ " + ", ".join(yaml_float(v) for v in values) + ",]"


def dumps(cf: CameraFile, cam_from_ref: Pose | None = None) -> str:
    """``.cameramodel`` text for ``cf`` (``rt_cam_ref`` from ``cam_from_ref``, identity by
    default)."""
    cam = cf.camera
    row, dist = fit_to_format(cam, "mrcal")
    values = file_values(cam, row, dist)
    pose = Pose.identity() if cam_from_ref is None else cam_from_ref
    rt = _floats(np.concatenate([pose.rvec, pose.t]))
    w, h = cam.image_size
    lines = [
        f"# camcal model: {cam.model}",
        "# intrinsics are fx, fy, cx, cy and the coefficients of the model (mrcal's order);",
        "# rt_cam_ref is cam_from_ref: rotation vector, then translation",
        "{",
        f"    'lensmodel':  {row.name!r},",
        f"    'intrinsics': {_floats(values)},",
        f"    'rt_cam_ref': {rt},",
        f"    'extrinsics': {rt}, # for mrcal < 2.5",
        f"    'imagersize': [ {int(w)}, {int(h)},],",
    ]
    if cf.valid_region:
        pts = list(cf.valid_region)
        if pts[0] != pts[-1]:
            pts.append(pts[0])  # mrcal's outlines are closed
        lines.append("    'valid_intrinsics_region': [ "
                     + ", ".join(f"[{yaml_float(u)}, {yaml_float(v)}]" for u, v in pts) + ",],")
    lines.append("}")
    return "\n".join(lines) + "\n"


# --- rigs: one file per camera --------------------------------------------------------------


def rig_files(rf: RigFile, dest: Path) -> dict[Path, str]:
    """File path -> ``.cameramodel`` text of each camera, ``rt_cam_ref`` its ``cam_from_rig``."""
    rig = rf.rig
    paths = per_camera_paths(rig.names, dest, SUFFIX,
                             "mrcal keeps one .cameramodel file per camera")
    out = {}
    for n in rig.names:
        try:
            out[paths[n]] = dumps(CameraFile(rig.camera(n)), rig.cam_from_rig[n])
        except FormatError as exc:
            raise not_held("mrcal", f"camera {n!r}: {why_not(exc)}") from None
    return out


def rig_from_files(files: list[tuple[str, str, Path]]) -> RigFile:
    """The rig of ``.cameramodel`` files ``(text, source, path)``, one camera each, named by
    the file's stem; poses re-referenced to the first camera."""
    src = " + ".join(s for _, s, _ in files)
    names = [p.stem for _, _, p in files]
    if len(set(names)) != len(names):
        names = [f"cam{i}" for i in range(len(files))]
    cams, refs = {}, {}
    for name, (text, s, _) in zip(names, files, strict=True):
        cf, cam_from_ref = from_mapping(parse(text, s), s, model_hint(text))
        cams[name] = cf.camera
        refs[name] = cam_from_ref
    ref_from_first = refs[names[0]].inverse()
    poses = {names[0]: Pose.identity()}
    for n in names[1:]:
        p = refs[n] @ ref_from_first
        poses[n] = pose_or_error(p.R, p.t, f"{n}: rt_cam_ref", src)
    return RigFile(rig=make_rig(cams, poses, src), format="mrcal")
