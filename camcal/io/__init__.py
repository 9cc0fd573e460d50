"""Camera files: camcal's native YAML/JSON, OpenCV FileStorage, ROS camera_info (ROS 1 and
ROS 2 write the same keys), Kalibr camchain, COLMAP cameras.txt, OCamCalib's calib_results.txt,
mrcal's .cameramodel, Basalt's calibration.json and MATLAB's cameraParameters struct as JSON.

``load_camera(path)`` recognises the format from the content; ``save_camera(cam, path)`` picks
it from the file name (``*.json`` native JSON - Basalt or MATLAB with ``basalt`` or ``matlab`` in
the name -, ``*.cameramodel`` mrcal, ``cameras.txt`` COLMAP, ``calib_results*.txt`` or
``*ocam*.txt`` OCamCalib, names with ``camchain`` Kalibr, ``camera_info`` or ``ros`` ROS,
``opencv`` OpenCV, other ``*.yaml`` native; a name that does not tell is an error listing the
formats) or from ``format=``. One table
(:data:`MODEL_TABLE`) maps model names between the formats; a format that cannot hold a camera
raises :class:`~camcal.errors.FormatError` naming the formats that can. Every file goes through
one writer (:func:`atomic_write_bytes`: atomic, through symlinks, never replacing a device;
``"-"`` is standard output), at full precision. Readers parse YAML with ``yaml.safe_load`` only
and turn any malformed content into a FormatError naming the file and the field. Rigs (several
cameras) are in :mod:`camcal.io.rig`.
"""

from __future__ import annotations

import os
import re
from pathlib import Path

from camcal.camera import Camera
from camcal.errors import CalibrationError, FormatError, InputError
from camcal.io import basalt, colmap, kalibr, matlab, mrcal, native, ocam, opencv, ros
from camcal.io._common import CameraFile, load_json, load_yaml, read_text
from camcal.io._table import (
    FORMATS,
    MODEL_TABLE,
    NATIVE_FORMATS,
    FormatModel,
    formats_holding,
)
from camcal.io.atomic import STDOUT, atomic_write_bytes, atomic_write_text, is_stdout
from camcal.io.rig import (
    RIG_FORMATS,
    RigFile,
    is_rig_file,
    load_rig,
    load_rig_file,
    rig_formats_holding,
    save_rig,
)

__all__ = [
    "FORMATS",
    "MODEL_TABLE",
    "NATIVE_FORMATS",
    "CameraFile",
    "FormatModel",
    "atomic_write_bytes",
    "atomic_write_text",
    "NAME_HINTS",
    "STDOUT",
    "dumps_camera",
    "format_from_path",
    "format_notes",
    "formats_holding",
    "is_stdout",
    "load_camera",
    "load_camera_file",
    "native_beside",
    "save_camera",
    "save_camera_or_native",
    "RIG_FORMATS",
    "RigFile",
    "is_rig_file",
    "load_rig",
    "load_rig_file",
    "rig_formats_holding",
    "save_rig",
]


def _check_format(fmt: str) -> str:
    f = str(fmt).lower()
    if f not in FORMATS:
        raise InputError(
            f"unknown camera file format {fmt!r}; valid formats are: {', '.join(FORMATS)}"
        )
    return f


#: How :func:`format_from_path` recognises each format from a file name (for messages).
NAME_HINTS: dict[str, str] = {
    "native": "*.yaml / *.yml",
    "json": "*.json",
    "opencv": "*opencv*.yaml",
    "ros": "*camera_info*.yaml, *ros*.yaml",
    "kalibr": "*camchain*.yaml, *kalibr*.yaml",
    "colmap": "cameras.txt, *colmap*.txt",
    "ocam": "calib_results*.txt, *ocam*.txt",
    "mrcal": "*.cameramodel",
    "basalt": "*basalt*.json",
    "matlab": "*matlab*.json",
}


def _formats_list() -> str:
    return "; ".join(f"{f} ({NAME_HINTS[f]})" for f in FORMATS)


def format_from_path(path: str | os.PathLike) -> str:
    """The format :func:`save_camera` uses for ``path`` when none is given.

    ``*.json`` is native JSON; ``*.yaml``/``*.yml`` is Kalibr when the name has ``camchain``
    or ``kalibr``, ROS with ``camera_info`` or ``ros``, OpenCV with ``opencv``, else native;
    ``*.txt`` is COLMAP only when named ``cameras.txt`` or with ``colmap``, OCamCalib when named
    ``calib_results*.txt`` or with ``ocam``; ``*.cameramodel`` is mrcal; a ``*.json`` with
    ``basalt`` or ``matlab`` in the name is Basalt's or MATLAB's; ``"-"`` (standard output) is
    native.

    Raises
    ------
    InputError
        The name does not tell (``camera.xml``, ``out.txt``, no extension) or names two formats
        (``ros_opencv.yaml``); the message lists the formats and how to choose one.
    """
    if is_stdout(path):
        return "native"
    p = Path(path)
    name = p.name.lower()
    suffix = p.suffix.lower()
    tokens = set(re.split(r"[^a-z0-9]+", p.stem.lower()))
    if suffix == mrcal.SUFFIX:
        return "mrcal"
    if suffix == ".json":
        hits = [fmt for fmt in ("basalt", "matlab") if fmt in tokens]
        if len(hits) > 1:
            raise InputError(
                f"the name {p.name!r} fits several camera file formats ({', '.join(hits)}); "
                f"pass the format explicitly (format= / --format); formats: {_formats_list()}"
            )
        return hits[0] if hits else "json"
    if suffix == ".txt":
        hits = [
            fmt
            for fmt, hit in (
                ("ocam", "calib_results" in name or "ocam" in tokens),
                ("colmap", name == "cameras.txt" or "cameras" in tokens or "colmap" in tokens),
            )
            if hit
        ]
        if len(hits) == 1:
            return hits[0]
        raise InputError(
            f"cannot tell the camera file format from the name {p.name!r}: a .txt camera file "
            "is COLMAP's cameras.txt or OCamCalib's calib_results.txt - name it so or pass the "
            f"format explicitly (format= / --format); formats: {_formats_list()}"
        )
    if suffix in (".yaml", ".yml"):
        hits = [
            fmt
            for fmt, hit in (
                ("kalibr", "camchain" in name or "kalibr" in tokens),
                ("ros", "camera_info" in name or "ros" in tokens),
                ("opencv", "opencv" in tokens),
            )
            if hit
        ]
        if len(hits) > 1:
            raise InputError(
                f"the name {p.name!r} fits several camera file formats ({', '.join(hits)}); "
                f"pass the format explicitly (format= / --format); formats: {_formats_list()}"
            )
        return hits[0] if hits else "native"
    what = f"extension {p.suffix!r}" if p.suffix else "no extension"
    raise InputError(
        f"cannot tell the camera file format from the name {p.name!r} ({what}); use a name "
        f"the formats are known by or pass the format explicitly (format= / --format); "
        f"formats: {_formats_list()}"
    )


def _as_camera_file(camera, std, rms, n_views, target) -> CameraFile:
    if isinstance(camera, CameraFile):
        cf = camera
        return CameraFile(
            camera=cf.camera,
            format=cf.format,
            std=std if std is not None else cf.std,
            rms=rms if rms is not None else cf.rms,
            n_views=n_views if n_views is not None else cf.n_views,
            target=target if target is not None else cf.target,
            valid_region=cf.valid_region,
        )
    if not isinstance(camera, Camera):
        # a calibration result: take what it knows
        res = camera
        cam = getattr(res, "camera", None)
        if not isinstance(cam, Camera):
            raise InputError(
                "save_camera needs a camcal.Camera or a calibration result, "
                f"got {type(res).__name__}"
            )
        if std is None:
            std = native.std_from_result(cam.param_names, getattr(res, "std", None))
        if rms is None and getattr(res, "rms", None) is not None:
            rms = float(res.rms)
        if n_views is None and getattr(res, "per_view_rms", None) is not None:
            n_views = len(res.per_view_rms)
        return CameraFile(camera=cam, std=std, rms=rms, n_views=n_views, target=target,
                          calibration=native.calibration_from_result(res),
                          valid_region=_region_of(res))
    elif std is not None:
        std = native.std_from_result(camera.param_names, std)
    return CameraFile(camera=camera, std=std, rms=rms, n_views=n_views, target=target)


def _region_of(res) -> tuple[tuple[float, float], ...] | None:
    """The outline of a result's valid region when it does not cover the image (what mrcal's
    ``valid_intrinsics_region`` holds), else None."""
    v = getattr(res, "validity", None)
    if not isinstance(v, dict) or v.get("covers_image", True) or not v.get("polygon"):
        return None
    return tuple((float(u), float(w)) for u, w in v["polygon"])


def dumps_camera(
    camera, format: str = "native", *, std=None, rms=None, n_views=None, target=None
) -> str:
    """The text :func:`save_camera` would write, without writing it."""
    fmt = _check_format(format)
    cf = _as_camera_file(camera, std, rms, n_views, target)
    if fmt in ("native", "json"):
        return native.dumps(cf, as_json=fmt == "json")
    return {
        "opencv": opencv.dumps,
        "ros": ros.dumps,
        "kalibr": kalibr.dumps,
        "colmap": colmap.dumps,
        "ocam": ocam.dumps,
        "mrcal": mrcal.dumps,
        "basalt": basalt.dumps,
        "matlab": matlab.dumps,
    }[fmt](cf)


def save_camera(
    camera,
    path: str | os.PathLike,
    format: str | None = None,
    *,
    std=None,
    rms=None,
    n_views=None,
    target=None,
) -> Path:
    """Write a camera file atomically.

    Parameters
    ----------
    camera : Camera, CameraFile or calibration result
        A result (anything with ``.camera``) also gives ``std``, ``rms`` and the view count.
    path : path
    format : str, optional
        One of :data:`FORMATS`; from the file name when omitted (see module docstring).
    std : dict or (P,) array, optional
        One-sigma values by parameter name, or aligned with ``camera.params``.
    rms : float, optional
        RMS reprojection error, pixels.
    n_views : int, optional
    target : str, optional
        Target spec such as ``"chessboard:9x6:0.025"``.

    Returns
    -------
    Path
        The file written.

    Raises
    ------
    FormatError
        The format cannot hold the camera (the message names the formats that can).
    InputError
        Unknown format, or the path is not writable. Nothing is written in either case.
    """
    fmt = _check_format(format) if format is not None else format_from_path(path)
    text = dumps_camera(camera, fmt, std=std, rms=rms, n_views=n_views, target=target)
    return atomic_write_text(path, text)


def load_camera_file(path: str | os.PathLike, format: str | None = None) -> CameraFile:
    """Read a camera file with its metadata (one-sigma values, RMS, ...) where it has them.

    Raises
    ------
    InputError
        The file does not exist or cannot be read.
    FormatError
        The file is malformed or in no known format; the message names the file and the field.
    """
    path = Path(path)
    fmt = _check_format(format) if format is not None else None
    text = read_text(path)
    src = str(path)
    cf = parse_guarded(lambda: _parse_camera(text, src, fmt), src)
    return CameraFile(**{**cf.__dict__, "source": path})


def parse_guarded(parse, src: str):
    """Run a file parser; an exception that is not a camcal error (a case the parser's checks
    missed) still becomes a FormatError naming the file, never a traceback."""
    try:
        return parse()
    except CalibrationError:
        raise
    except (TypeError, ValueError, KeyError, IndexError, AttributeError, OverflowError,
            RecursionError, ZeroDivisionError) as exc:
        raise FormatError(
            f"{src}: malformed content ({type(exc).__name__}: {exc}); not a camera file camcal "
            "can read"
        ) from None


def _parse_camera(text: str, src: str, fmt: str | None) -> CameraFile:
    stripped = text.lstrip()
    if fmt == "mrcal" or (fmt is None and mrcal.sniff(text)):
        return mrcal.loads(text, src)
    if fmt == "ocam" or (fmt is None and ocam.sniff(text)):
        return ocam.loads(text, src)
    if fmt == "colmap" or (fmt is None and not stripped.startswith("{") and colmap.sniff(text)):
        return colmap.loads(text, src)
    if fmt == "basalt":
        return basalt.loads(text, src)
    if fmt == "matlab":
        return matlab.loads(text, src)
    if fmt in ("native", "json") or (fmt is None and stripped.startswith("{")):
        if fmt is None:
            d = load_json(text, src)
            for module in (basalt, matlab):
                if module.sniff(d):
                    return module.from_mapping(d, src)
            return native.from_mapping(d, src, "json")
        return native.loads(text, src)
    d = load_yaml(text, src)
    if fmt is None:
        for name, test in (
            ("native", native.sniff(d)),
            ("opencv", opencv.sniff(text, d)),
            ("kalibr", kalibr.sniff(d)),
            ("ros", ros.sniff(d)),
        ):
            if test:
                fmt = name
                break
        else:
            raise FormatError(
                f"{src}: not a camera file in any known format ({', '.join(FORMATS)}); "
                "expected e.g. format_version + parameters (native), camera_matrix "
                "(OpenCV/ROS) or cam0 (Kalibr)"
            )
    if fmt == "kalibr":
        return kalibr.from_mapping(d, src, text)
    return {
        "native": native.from_mapping,
        "opencv": opencv.from_mapping,
        "ros": ros.from_mapping,
    }[fmt](d, src)


def load_camera(path: str | os.PathLike, format: str | None = None) -> Camera:
    """Read a camera file in any supported format (recognised from its content).

    Raises
    ------
    InputError, FormatError
        See :func:`load_camera_file`.
    """
    return load_camera_file(path, format).camera


# --- what a conversion did, and keeping a result a format cannot hold ----------------------


def format_notes(camera, fmt: str, source_format: str | None = None) -> list[str]:
    """What writing ``camera`` as ``fmt`` changes that a user should be told (the command line
    prints these): COLMAP's half-pixel shift of the principal point (when writing COLMAP, or
    when the camera was read from COLMAP, ``source_format="colmap"``), MATLAB's one-pixel
    shift (its pixels are 1-based) likewise, and a model written
    under another name (an ``opencv5`` camera with ``k3 = 0`` is COLMAP's ``OPENCV``).

    Parameters
    ----------
    camera : Camera or CameraFile
    fmt : str
        The format written.
    source_format : str, optional
        The format the camera was read in (``CameraFile.format`` by default).

    Returns
    -------
    list of str
        Empty when nothing needs saying.
    """
    from camcal.io._table import fit_to_format

    if isinstance(camera, CameraFile):
        source_format = source_format or camera.format
        camera = camera.camera
    fmt = _check_format(fmt)
    notes = []
    cx, cy = float(camera.params[2]), float(camera.params[3])
    if source_format == "colmap" and fmt != "colmap":
        # the camera holds camcal's principal point; the file held it 0.5 px further
        ox, oy = colmap.colmap_from_camcal_pp(cx, cy)
        notes.append(colmap.shift_note(ox, oy, inverse=True))
    if fmt == "colmap" and source_format != "colmap":
        notes.append(colmap.shift_note(cx, cy))
    if source_format == "matlab" and fmt != "matlab":
        ox, oy = matlab.matlab_from_camcal_pp(cx, cy)
        notes.append(matlab.shift_note(ox, oy, inverse=True))
    if fmt == "matlab" and source_format != "matlab":
        notes.append(matlab.shift_note(cx, cy))
    if fmt not in ("native", "json"):
        try:
            row, _ = fit_to_format(camera, fmt)
        except FormatError:
            return notes
        if row.model != camera.model:
            lens = camera.lens
            extra = [n for n in lens.dist_names[row.n_dist :]]
            why = (
                f"its {', '.join(extra)} {'is' if len(extra) == 1 else 'are'} zero"
                if extra
                else f"{row.name} has the extra coefficients, written as zero"
            )
            notes.append(
                f"the {camera.model} camera is written as {fmt}'s {row.name} (camcal "
                f"{row.model}): {why}"
            )
    return notes


def native_beside(path: str | os.PathLike) -> Path:
    """Where :func:`save_camera_or_native` keeps a camera the requested format cannot hold:
    ``<name>.native.yaml`` beside ``path``."""
    p = Path(path)
    return p.with_name(f"{p.stem}.native.yaml")


def save_camera_or_native(
    camera,
    path: str | os.PathLike,
    format: str | None = None,
    *,
    std=None,
    rms=None,
    n_views=None,
    target=None,
) -> tuple[Path, str, str | None]:
    """Write a camera as :func:`save_camera` does; when the format cannot hold it (say Kalibr
    and a non-zero ``k3``), write the native file beside instead, so a finished calibration is
    never thrown away, and say why and how to convert.

    Returns
    -------
    path : Path
        The file written (:func:`native_beside` of ``path`` when the format could not hold it).
    format : str
        The format written.
    message : str or None
        None when ``path`` was written as asked; else what happened, which formats hold the
        camera, and the ``camcal convert`` command (or the ``--fix`` that makes the format
        fit).

    Raises
    ------
    InputError
        Unknown format or an unwritable path (nothing is written).
    FormatError
        The format cannot hold the camera and ``path`` is standard output (no place beside it).
    """
    fmt = _check_format(format) if format is not None else format_from_path(path)
    try:
        return save_camera(camera, path, fmt, std=std, rms=rms, n_views=n_views,
                           target=target), fmt, None
    except FormatError as exc:
        if fmt in ("native", "json") or is_stdout(path):
            raise
        why = str(exc)
    cf = _as_camera_file(camera, std, rms, n_views, target)
    beside = native_beside(path)
    save_camera(cf, beside, "native")
    cam = cf.camera
    holds = [f for f in formats_holding(cam.model) if f not in ("native", "json")]
    convert = (
        f"convert it with: camcal convert {beside} --to {holds[0]} -o FILE"
        + (f" (formats that hold it: {', '.join(holds)})" if len(holds) > 1 else "")
        if holds
        else "only camcal's native formats hold this model"
    )
    fix = _fix_hint(cam, fmt)
    return beside, "native", (
        f"{fmt} cannot hold the calibrated camera ({why.split(': ', 1)[-1]}); the result is "
        f"kept in {beside} (camcal native YAML), not {path}; {convert}"
        + (f"; or calibrate again with {fix} to write {fmt}" if fix else "")
    )


def _fix_hint(cam: Camera, fmt: str) -> str | None:
    """The ``--fix`` that makes ``fmt`` hold a camera of this model, if one does."""
    from camcal.io._table import _family, _rows

    fam, _ = _family(cam.model)
    rows = [r for r in _rows(fmt) if r.family == fam]
    if not rows:
        return None
    keep = max(r.n_dist for r in rows)
    extra = [n for n, v in zip(cam.lens.dist_names[keep:], cam.dist[keep:], strict=True)
             if v != 0.0]
    parts = []
    if extra:
        parts.append(f"--fix {','.join(extra)}")
    if cam.params[4] != 0.0 and fmt not in ("opencv", "ros"):
        parts.append("skew held at 0 (no --estimate-skew)")
    return " and ".join(parts) or None
