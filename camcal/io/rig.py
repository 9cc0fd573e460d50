"""Rig files: several cameras, each camera's pose in the rig, and what the calibration knows.

Formats (``save_rig(rig, path, format)``; :func:`load_rig` recognises them from the content):

``native`` / ``json``
    camcal's own, versioned (``format: camcal-rig``, ``format_version: 1``): ``cameras`` in
    order (the first defines the rig frame; each ``model``, ``image_size``, ``parameters``),
    ``cam_from_rig`` (each ``R`` 3x3 and ``t``: ``X_cam = R X_rig + t``), ``sigma`` (per camera,
    its intrinsics by name and its pose relative to the first camera: ``rx ry rz`` in degrees,
    ``tx ty tz`` in the target's unit), ``rms``, ``per_camera_rms``, ``n_frames``, ``target``,
    the ``rectification`` of a pair when known and Kalibr's ``overlaps``. Bit-exact round trip.
``opencv``
    OpenCV FileStorage YAML as OpenCV's stereo sample (``samples/cpp/stereo_calib.cpp``)
    writes it: ``M1 D1 M2 D2`` (intrinsics) and ``R T E F R1 R2 P1 P2 Q`` (extrinsics: ``R, T``
    are the second camera's pose relative to the first, ``E, F`` the essential and fundamental
    matrices, ``R1 .. Q`` the rectification), in one file, or in two (``intrinsics.yml`` and
    ``extrinsics.yml``: give a folder, or a name containing ``intrinsics``). camcal adds
    ``image_size1/2``, ``distortion_model1/2`` and ``camera_name1/2``, which OpenCV ignores.
    Holds two cameras of OpenCV's standard model (``pinhole``, ``opencv4`` .. ``opencv14``).
``ros``
    One ROS ``camera_info`` file per camera of a stereo pair (a folder gets ``<name>.yaml``;
    or a path with ``{camera}`` in it), each with the pair's rectification: ``R`` (the
    rectifying rotation) and ``P`` (the rectified projection; the second camera's holds the
    baseline, ``P[0, 3] = -f B``). The pose between the cameras is recovered from them.
``kalibr``
    Kalibr camchain: ``cam0`` .. ``camN``, each with ``T_cn_cnm1`` (its pose relative to the
    previous camera, 4x4) and ``cam_overlaps``; camera names travel in ``rostopic``
    (``/left/image_raw``).
``mrcal``
    One mrcal ``.cameramodel`` per camera (a folder gets ``<name>.cameramodel``; or a path with
    ``{camera}`` in it), each ``rt_cam_ref`` the camera's ``cam_from_rig``; read from the files
    (or a folder of them), named by their stems, poses relative to the first.
``basalt``
    Basalt's ``calibration.json``: every camera's intrinsics, resolution and ``T_imu_cam``
    (the IMU frame put at the first camera; see :mod:`camcal.io.basalt`); cameras read back
    as ``cam0``, ``cam1``, ...

The rectification (``R1 R2 P1 P2 Q``) is the one given (``rectification=``, e.g. from
``camcal.stereo_rectify``) or, where a format needs or holds it, computed by
``camcal.stereo_rectify(rig, first, second)`` when camcal has it.
"""

from __future__ import annotations

import os
import re
from collections.abc import Mapping, Sequence
from pathlib import Path

import numpy as np

from camcal.errors import CalibrationError, FormatError, InputError
from camcal.io import basalt, kalibr, mrcal, native, opencv, ros
from camcal.io._common import dump_opencv_yaml, dump_yaml, load_json, load_yaml, read_text
from camcal.io._rigfile import (
    POSE_SIGMA_NAMES,
    RigFile,
    RigNotHeld,
    RigRectification,
    as_rectification,
)
from camcal.io.atomic import STDOUT, atomic_write_text, is_stdout
from camcal.rig import Rig

__all__ = [
    "POSE_SIGMA_NAMES",
    "RIG_FORMATS",
    "RigFile",
    "RigRectification",
    "as_rectification",
    "dumps_rig",
    "is_rig_file",
    "load_rig",
    "load_rig_file",
    "rig_format_from_path",
    "rig_formats_holding",
    "save_rig",
]

#: Rig file formats: name -> description.
RIG_FORMATS: dict[str, str] = {
    "native": "camcal native rig YAML (versioned; every model, cam_from_rig, sigmas, RMS)",
    "json": "camcal native rig JSON (same content as native)",
    "opencv": "OpenCV stereo FileStorage (M1 D1 M2 D2; R T E F R1 R2 P1 P2 Q), one file or "
    "intrinsics.yml + extrinsics.yml",
    "ros": "ROS camera_info per camera of a stereo pair (R, P of the rectification)",
    "kalibr": "Kalibr camchain (cam0..camN, T_cn_cnm1, cam_overlaps)",
    "mrcal": "mrcal .cameramodel per camera (rt_cam_ref = cam_from_rig)",
    "basalt": "Basalt calibration.json (intrinsics, resolution, T_imu_cam of every camera)",
}
_NAME_HINTS = {
    "native": "*.yaml",
    "json": "*.json",
    "opencv": "*opencv*.yml, *stereo*.yml, intrinsics.yml (+ extrinsics.yml), or a folder",
    "ros": "a folder, or a path with {camera}",
    "kalibr": "*camchain*.yaml",
    "mrcal": "a folder, or a path with {camera} and .cameramodel",
    "basalt": "*basalt*.json, calibration.json",
}


# --- what is being written -----------------------------------------------------------------

def _as_rig_file(rig, std=None, rectification=None, target=None, views=None,
                 corners=None) -> RigFile:
    """A :class:`RigFile` from a Rig, a RigFile or a result with ``.rig`` (and optionally
    ``.std``, ``.rms``, ``.per_camera_rms``, ``.rig_from_board``, ``.per_frame_rms``; a
    result also gives the ``calibration`` block, with ``views`` and ``corners`` as
    :func:`camcal.io.native.rig_calibration_from_result` takes them)."""
    if isinstance(rig, RigFile):
        rf = rig
    elif isinstance(rig, Rig):
        rf = RigFile(rig=rig)
    elif isinstance(getattr(rig, "rig", None), Rig):
        res = rig
        frames = getattr(res, "rig_from_board", None)
        rms = getattr(res, "rms", None)
        per_cam = getattr(res, "per_camera_rms", None)
        rf = RigFile(
            rig=res.rig,
            std=_std_of(res.rig, getattr(res, "std", None)),
            rms=None if rms is None or not np.isfinite(rms) else float(rms),
            per_camera_rms=None if not isinstance(per_cam, Mapping) else {
                str(k): float(v) for k, v in per_cam.items() if np.isfinite(v)},
            n_frames=None if frames is None else sum(p is not None for p in frames),
            overlaps=_overlaps_of(res.rig, getattr(res, "per_frame_rms", None)),
            calibration=native.rig_calibration_from_result(res, views, corners),
        )
    else:
        raise InputError(
            "save_rig needs a camcal.Rig or a rig calibration result (with .rig), got "
            f"{type(rig).__name__}"
        )
    changes = {}
    if std is not None:
        changes["std"] = _std_of(rf.rig, std)
    if rectification is not None:
        changes["rectification"] = as_rectification(rf.rig, rectification)
    if target is not None:
        changes["target"] = str(target)
    return _replace(rf, **changes) if changes else rf


def _replace(rf: RigFile, **kw) -> RigFile:
    return RigFile(**{**rf.__dict__, **kw})


def _std_of(rig: Rig, std) -> dict[str, dict[str, float]] | None:
    if std is None:
        return None
    if not isinstance(std, Mapping):
        raise InputError("std must be a dict camera name -> dict of one-sigma values")
    out = {}
    for name, d in std.items():
        if name not in rig.names:
            raise InputError(f"std names camera {name!r}; the rig's cameras are "
                             f"{', '.join(rig.names)}")
        if not isinstance(d, Mapping):
            raise InputError(f"std[{name!r}] must be a dict parameter name -> sigma")
        valid = set(rig.camera(name).param_names) | set(POSE_SIGMA_NAMES)
        bad = [k for k in d if k not in valid]
        if bad:
            raise InputError(f"std[{name!r}] names unknown parameters {bad}; valid: "
                             f"{', '.join(rig.camera(name).param_names + POSE_SIGMA_NAMES)}")
        out[str(name)] = {str(k): float(v) for k, v in d.items()
                          if v is not None and np.isfinite(v)}
    return out


def _overlaps_of(rig: Rig, per_frame_rms) -> dict[str, tuple[str, ...]] | None:
    """Cameras that saw the target in a common frame (finite entries of ``per_frame_rms``)."""
    if per_frame_rms is None:
        return None
    a = np.asarray(per_frame_rms, dtype=np.float64)
    if a.ndim != 2 or a.shape[1] != len(rig):
        return None
    seen = np.isfinite(a)
    names = rig.names
    return {
        n: tuple(m for j, m in enumerate(names) if j != i and np.any(seen[:, i] & seen[:, j]))
        for i, n in enumerate(names)
    }


def _rectification(rf: RigFile, required: bool) -> RigRectification | None:
    """The rectification of the first two cameras: the file's, else computed by
    ``camcal.stereo_rectify`` when camcal has it."""
    if rf.rectification is not None:
        return rf.rectification
    if len(rf.rig) != 2:
        return None
    try:
        from camcal.stereo import stereo_rectify
    except ImportError:
        if required:
            raise FormatError(
                "ROS camera_info holds the pose between the cameras only through the "
                "rectification (R, P); pass rectification= (R1, R2, P1, P2 as cv2.stereoRectify "
                "gives them) - this camcal has no camcal.stereo_rectify to compute it"
            ) from None
        return None
    a, b = rf.rig.names
    try:
        return as_rectification(rf.rig, stereo_rectify(rf.rig, a, b))
    except CalibrationError as exc:
        if required:
            raise FormatError(
                f"ROS camera_info needs the pair's rectification and camcal.stereo_rectify "
                f"could not compute it ({exc}); pass rectification=camcal.stereo_rectify(rig, "
                f"{a!r}, {b!r}, fov=...) for a wide-angle pair"
            ) from None
        return None


# --- writing -------------------------------------------------------------------------------


def rig_formats_holding(rig) -> list[str]:
    """Rig formats that can hold ``rig`` (a Rig, RigFile or rig result): ``native`` and
    ``json`` always; ``opencv`` for two cameras of OpenCV's standard model; ``ros`` for one or
    two cameras ROS holds (a pair needs its rectification); ``kalibr`` for cameras Kalibr holds."""
    rf = _as_rig_file(rig)
    out = []
    for fmt in RIG_FORMATS:
        try:
            _dumps_checked(rf, fmt, Path("rig"))
        except FormatError:
            continue
        out.append(fmt)
    return out


def _dumps(rf: RigFile, fmt: str, dest: Path) -> dict[Path, str]:
    """:func:`_dumps_checked`, with the formats that can hold the rig named when ``fmt``
    cannot."""
    try:
        return _dumps_checked(rf, fmt, dest)
    except RigNotHeld as exc:
        others = [f for f in rig_formats_holding(rf) if f != fmt]
        raise FormatError(f"{exc}; formats that hold it: {', '.join(others)}") from None


def _dumps_checked(rf: RigFile, fmt: str, dest: Path) -> dict[Path, str]:
    """File path -> text of ``rf`` written as ``fmt`` at ``dest``; raises RigNotHeld when the
    format cannot hold the rig."""
    if fmt in ("native", "json"):
        text = native.dumps_mapping(native.rig_to_mapping(rf), fmt == "json",
                                    "# camcal rig file\n")
        return {dest: text}
    if fmt == "opencv":
        intr, ext = opencv.stereo_parts(rf, _rectification(rf, required=False))
        if _two_files(dest):
            folder, name = (dest, None) if _is_folder(dest) else (dest.parent, dest.name)
            iname = name or "intrinsics.yml"
            ename = re.sub("intrinsics", "extrinsics", iname, flags=re.IGNORECASE)
            return {folder / iname: dump_opencv_yaml(intr), folder / ename: dump_opencv_yaml(ext)}
        return {dest: dump_opencv_yaml({**intr, **ext})}
    if fmt == "ros":
        return ros.pair_files(rf, lambda: _rectification(rf, required=True), dest)
    if fmt == "kalibr":
        models_by_key = {f"cam{i}": rf.rig.camera(n).model for i, n in enumerate(rf.rig.names)}
        return {dest: kalibr.hint_header(models_by_key) + dump_yaml(kalibr.chain_mapping(rf))}
    if fmt == "mrcal":
        return mrcal.rig_files(rf, dest)
    if fmt == "basalt":
        return {dest: basalt.rig_dumps(rf)}
    raise InputError(f"unknown rig file format {fmt!r}; valid formats are: "
                     f"{', '.join(RIG_FORMATS)}")


def _is_folder(p: Path) -> bool:
    """A folder: an existing one, a path ending in a separator, or a name without extension
    (created by :func:`save_rig`)."""
    return p.is_dir() or str(p).endswith(("/", os.sep)) or p.suffix == ""


def _two_files(dest: Path) -> bool:
    return _is_folder(dest) or "intrinsics" in dest.name.lower()


def rig_format_from_path(path: str | os.PathLike) -> str:
    """The format :func:`save_rig` uses for ``path`` when none is given.

    ``*.json`` native JSON (Basalt with ``basalt`` in the name or named ``calibration.json``);
    ``*.yaml``/``*.yml`` Kalibr with ``camchain`` or ``kalibr`` in the name, OpenCV with
    ``opencv``, ``stereo``, ``intrinsics``, ROS with ``{camera}``, ``ros`` or ``camera_info``,
    else native; ``*.cameramodel`` with ``{camera}`` mrcal; ``"-"`` native.

    Raises
    ------
    InputError
        A folder, an unknown extension or a name that fits several formats; the message lists
        the formats.
    """
    if is_stdout(path):
        return "native"
    p = Path(path)
    listing = "; ".join(f"{f} ({_NAME_HINTS[f]})" for f in RIG_FORMATS)
    if _is_folder(p):
        raise InputError(
            f"{p} is a folder: pass the format (opencv writes intrinsics.yml and extrinsics.yml "
            f"there, ros one <camera>.yaml per camera); formats: {listing}"
        )
    name = p.name.lower()
    tokens = set(re.split(r"[^a-z0-9]+", p.stem.lower()))
    if p.suffix.lower() == ".json":
        return "basalt" if "basalt" in tokens or name == "calibration.json" else "json"
    if p.suffix.lower() == mrcal.SUFFIX and "{camera}" in str(path):
        return "mrcal"
    if p.suffix.lower() in (".yaml", ".yml"):
        hits = [f for f, hit in (
            ("kalibr", "camchain" in name or "kalibr" in tokens),
            ("opencv", bool(tokens & {"opencv", "stereo", "intrinsics"})),
            ("ros", "{camera}" in str(path) or "ros" in tokens or "camera_info" in name),
        ) if hit]
        if len(hits) > 1:
            raise InputError(f"the name {p.name!r} fits several rig formats ({', '.join(hits)}); "
                             f"pass the format; formats: {listing}")
        return hits[0] if hits else "native"
    raise InputError(f"cannot tell the rig file format from the name {p.name!r}; pass the "
                     f"format; formats: {listing}")


def dumps_rig(rig, format: str = "native", *, std=None, rectification=None,
              target=None, views=None, corners=None) -> str:
    """The text :func:`save_rig` would write in a single-file format (``native``, ``json``,
    ``kalibr``, or ``opencv`` in one file); ``corners`` paths are written as given."""
    fmt = _check_format(format)
    if fmt in ("ros", "mrcal"):
        raise InputError(f"{fmt} writes one file per camera; use save_rig with a folder")
    rf = _as_rig_file(rig, std, rectification, target, views, corners)
    (text,) = _dumps(rf, fmt, Path("rig.yaml")).values()
    return text


def _check_format(fmt) -> str:
    f = str(fmt).lower()
    if f not in RIG_FORMATS:
        raise InputError(f"unknown rig file format {fmt!r}; valid formats are: "
                         f"{', '.join(RIG_FORMATS)}")
    return f


def save_rig(
    rig,
    path: str | os.PathLike,
    format: str | None = None,
    *,
    std=None,
    rectification=None,
    target: str | None = None,
    views=None,
    corners=None,
) -> list[Path]:
    """Write a rig file (each file atomically, through :func:`camcal.io.atomic_write_bytes`).

    Parameters
    ----------
    rig : Rig, RigFile or rig calibration result
        A result (anything with ``.rig``: ``camcal.calibrate_rig``'s) also gives ``std``
        (camera name -> one-sigma values: intrinsics by name, the pose as ``rx ry rz`` degrees
        and ``tx ty tz``), ``rms``, ``per_camera_rms``, the frame count and the overlaps.
    path : path
        A file; for ``opencv`` a folder (or a name with ``intrinsics``) gives the two files of
        OpenCV's sample; for ``ros`` a folder or a path with ``{camera}``. ``"-"`` is standard
        output (single-file formats).
    format : str, optional
        One of :data:`RIG_FORMATS`; from the name when omitted (:func:`rig_format_from_path`).
    std : dict, optional
        One-sigma values, as above (replaces the result's).
    rectification : optional
        A stereo rectification of the first two cameras (``camcal.stereo_rectify``'s, or
        anything with ``R1, R2, P1, P2, Q``); computed by ``camcal.stereo_rectify`` when a
        format holds it and none is given.
    target : str, optional
    views : dict name -> list of Detection or None, optional
        What a rig result was calibrated from (``calibrate_rig``'s ``views``): the native
        file then names each frame's image per camera, so that ``camcal report`` finds the
        frames in the corners files.
    corners : dict name -> path, optional
        Each camera's corners file (``camcal detect``'s); the native file records them
        relative to its own folder. With a result, the native file also holds every frame's
        ``rig_from_board`` and the outliers (the ``calibration`` block), from which ``camcal
        report`` rebuilds the residuals.

    Returns
    -------
    list of Path
        The files written.

    Raises
    ------
    FormatError
        The format cannot hold the rig (a fisheye camera in OpenCV's stereo file, more than two
        cameras in a stereo format, a model Kalibr lacks); the message names the formats that
        can. Nothing is written.
    InputError
        Unknown format, a path the format cannot use, an unwritable path.
    """
    fmt = _check_format(format) if format is not None else rig_format_from_path(path)
    dest = Path(path)
    if corners is not None:
        corners = {n: None if c is None else _relative_to(Path(c), dest, is_stdout(path))
                   for n, c in corners.items()}
    rf = _as_rig_file(rig, std, rectification, target, views, corners)
    files = _dumps(rf, fmt, dest)
    if fmt in ("opencv", "ros", "mrcal") and not is_stdout(path) and "{camera}" not in str(path) \
            and _is_folder(dest) and not dest.is_dir():
        _mkdir(dest)
    if is_stdout(path):
        if len(files) != 1:
            raise InputError(f"{fmt} writes {len(files)} files; give a folder, not '-'")
        atomic_write_text(STDOUT, next(iter(files.values())))
        return [Path(STDOUT)]
    for p, text in files.items():
        atomic_write_text(p, text)
    return list(files)


def _relative_to(corners: Path, dest: Path, stdout: bool) -> str:
    """``corners`` as the rig file at ``dest`` should name it: relative to its folder when
    both are on the same drive, else absolute (standard output: absolute)."""
    c = corners.resolve()
    if stdout:
        return str(c)
    try:
        return os.path.relpath(c, dest.resolve().parent)
    except ValueError:  # another drive (Windows)
        return str(c)


def _mkdir(p: Path) -> None:
    if not p.parent.is_dir():
        raise InputError(f"cannot create {p}: folder {p.parent} does not exist; create it first")
    try:
        p.mkdir(exist_ok=True)
    except OSError as exc:
        raise InputError(f"cannot create {p}: {exc.strerror or exc}") from None


# --- reading -------------------------------------------------------------------------------


def _parse_one(path: Path) -> tuple[str, dict, str, str]:
    """``(kind, mapping, source, text)`` of one file: kind in native, json, opencv-intrinsics,
    opencv-extrinsics, opencv, ros, kalibr."""
    text = read_text(path, "rig file")
    src = str(path)
    if mrcal.sniff(text):
        return "mrcal", mrcal.parse(text, src), src, text
    if text.lstrip().startswith("{"):
        d = load_json(text, src)
        if basalt.sniff(d):
            return "basalt", d, src, text
        kind = "json"
    else:
        d = load_yaml(text, src)
        kind = None
    if str(d.get("format", "")) == native.RIG_FORMAT or (kind is None and "cameras" in d
                                               and "cam_from_rig" in d):
        return kind or "native", d, src, text
    if kind == "json":
        raise FormatError(f"{src}: not a camcal rig file (no \"format\": \"{native.RIG_FORMAT}\")")
    has_m, has_rt = "M1" in d and "M2" in d, "R" in d and "T" in d
    if has_m and has_rt:
        return "opencv", d, src, text
    if has_m:
        return "opencv-intrinsics", d, src, text
    if has_rt:
        return "opencv-extrinsics", d, src, text
    if isinstance(d.get("cam0"), dict):
        return "kalibr", d, src, text
    if ros.sniff(d):
        return "ros", d, src, text
    if "format_version" in d:
        raise FormatError(f"{src}: a camcal camera file, not a rig file; read it with "
                          "camcal.load_camera")
    raise FormatError(
        f"{src}: not a rig file in any known format ({', '.join(RIG_FORMATS)}); expected "
        "format: camcal-rig (native), M1 D1 M2 D2 / R T (OpenCV's stereo sample), cam0 cam1 "
        "(Kalibr camchain) or camera_info files (ROS)"
    )


def _partner(path: Path, kind: str) -> list[Path]:
    """The other file(s) of a two-file layout, found beside ``path``."""
    folder = path.parent
    if kind in ("opencv-intrinsics", "opencv-extrinsics"):
        want, other = ("extrinsics", "intrinsics")[kind == "opencv-extrinsics"], \
            ("intrinsics", "extrinsics")[kind == "opencv-extrinsics"]
        guess = folder / re.sub(other, want, path.name, flags=re.IGNORECASE)
        if guess != path and guess.is_file():
            return [guess]
        for ext in (".yml", ".yaml", ".xml"):
            if (folder / f"{want}{ext}").is_file():
                return [folder / f"{want}{ext}"]
        raise FormatError(
            f"{path}: OpenCV's stereo sample writes {other} and {want} in two files; "
            f"{want}.yml was not found beside it (pass both: load_rig([{path.name!r}, "
            f"'{want}.yml']))"
        )
    if kind == "ros":
        others = []
        for p in sorted(folder.glob("*.y*ml")):
            if p == path:
                continue
            try:
                if _parse_one(p)[0] == "ros":
                    others.append(p)
            except CalibrationError:
                continue
        if len(others) != 1:
            raise FormatError(
                f"{path}: a ROS camera_info file holds one camera; its stereo partner must be "
                f"the only other camera_info file beside it (found {len(others)}); pass both "
                "files to load_rig"
            )
        return others
    return []


def load_rig_file(path) -> RigFile:
    """Read a rig file with what it knows (sigmas, RMS, rectification, overlaps).

    Parameters
    ----------
    path : path, folder or sequence of paths
        One file (the other file of a two-file layout is found beside it: ``extrinsics.yml``
        for ``intrinsics.yml``, the stereo partner of a ROS camera_info), a folder holding the
        files, or the files themselves.

    Raises
    ------
    InputError
        A file that does not exist or cannot be read.
    FormatError
        Malformed content or no known rig format; the message names the file and the field.
    """
    from camcal.io import parse_guarded

    paths = _input_paths(path)
    return parse_guarded(lambda: _load(paths), " + ".join(map(str, paths)))


def _input_paths(path) -> list[Path]:
    if isinstance(path, str | os.PathLike):
        p = Path(path)
        if p.is_dir():
            found = [q for q in sorted(p.iterdir()) if q.suffix.lower() in (
                ".yml", ".yaml", ".json", mrcal.SUFFIX)]
            if not found:
                raise InputError(f"folder {p} holds no rig files (.yaml, .yml, .json, "
                                 f"{mrcal.SUFFIX})")
            return found
        return [p]
    if isinstance(path, Sequence) and path and all(isinstance(q, str | os.PathLike)
                                                   for q in path):
        return [Path(q) for q in path]
    raise InputError(f"load_rig needs a path, a folder or a list of paths, got {path!r}")


def _load(paths: list[Path]) -> RigFile:
    parsed = [(*_parse_one(p), p) for p in paths]
    if len(parsed) == 1:
        kind, d, src, _, p = parsed[0]
        extra = _partner(p, kind)
        if extra:
            parsed += [(*_parse_one(q), q) for q in extra]
    kinds = sorted({k for k, *_ in parsed})
    sources = tuple(p for *_, p in parsed)
    if len(parsed) == 1:
        kind, d, src, text, _ = parsed[0]
        rf = {"native": lambda: native.rig_from_mapping(d, src, "native"),
              "json": lambda: native.rig_from_mapping(d, src, "json"),
              "opencv": lambda: opencv.stereo_from_mapping(d, src),
              "kalibr": lambda: kalibr.chain_from_mapping(d, src, kalibr.model_hints(text)),
              "basalt": lambda: basalt.rig_from_mapping(d, src),
              "mrcal": lambda: mrcal.rig_from_files([(text, src, parsed[0][4])])}[kind]()
    elif kinds == ["mrcal"]:
        rf = mrcal.rig_from_files([(text, src, p) for _, _, src, text, p in parsed])
    elif kinds == ["ros"]:
        rf = ros.pair_from_mappings([(d, src, p) for _, d, src, _, p in parsed])
    elif kinds == ["opencv-extrinsics", "opencv-intrinsics"] and len(parsed) == 2:
        merged = {}
        for _, d, _, _, _ in sorted(parsed, key=lambda e: e[0] != "opencv-intrinsics"):
            merged.update(d)
        rf = opencv.stereo_from_mapping(merged, " + ".join(str(p) for p in sources))
    else:
        listing = ", ".join(f"{p} ({k})" for k, _, _, _, p in parsed)
        raise FormatError(f"these files do not make one rig: {listing}; give one rig file, the "
                          "two files of OpenCV's stereo sample, a ROS stereo pair or mrcal "
                          ".cameramodel files")
    return _replace(rf, source=sources)


def load_rig(path) -> Rig:
    """Read a rig (cameras and ``cam_from_rig``) from any rig format; see
    :func:`load_rig_file`."""
    return load_rig_file(path).rig


def is_rig_file(path) -> bool:
    """Whether ``path`` (a file or folder) holds a rig rather than one camera (for the command
    line, which shows or converts either)."""
    try:
        paths = _input_paths(path)
        if len(paths) > 1:
            return True
        kind, d, _, _ = _parse_one(paths[0])
    except CalibrationError:
        return False
    if kind == "kalibr":
        return isinstance(d.get("cam1"), dict)
    if kind == "basalt":
        v = d.get("value0")
        return isinstance(v, dict) and isinstance(v.get("intrinsics"), list) and \
            len(v["intrinsics"]) > 1
    return kind not in ("ros", "mrcal")
