"""What every camera-file module shares: the :class:`CameraFile` record, reading text, parsing
YAML and JSON (``yaml.safe_load`` only), emitting YAML through PyYAML, and checked conversions
of file values that turn every malformed value into a :class:`~camcal.errors.FormatError`
naming the file and the field.
"""

from __future__ import annotations

import functools
import math
import re
from dataclasses import field
from pathlib import Path

import numpy as np

from camcal._dataclass import dataclass
from camcal.camera import Camera
from camcal.errors import FormatError, InputError

__all__ = [
    "CameraFile",
    "FlowList",
    "MAX_FILE_BYTES",
    "OpenCVMatrix",
    "as_float",
    "as_int",
    "as_size",
    "as_str",
    "dump_opencv_yaml",
    "guard_input_error",
    "dump_json",
    "dump_yaml",
    "load_json",
    "load_yaml",
    "need",
    "read_text",
    "top_mapping",
    "yaml_float",
]

#: Camera and rig files are a few kB; anything this large is not one (and is not parsed).
MAX_FILE_BYTES = 16 * 2**20
#: Nesting deeper than this is not a camera file (and would exhaust the parser's recursion).
_MAX_DEPTH = 32
#: Image sides above this are not images (OpenCV stores sizes as 32-bit ints).
_MAX_SIDE = 2**31 - 1


@dataclass(frozen=True)
class CameraFile:
    """A camera and what a file says about how it was obtained.

    Attributes
    ----------
    camera : Camera
    format : str
        Key of :data:`camcal.io.FORMATS` the file was read in (or is to be written in).
    std : dict of str to float, optional
        One-sigma uncertainty of each estimated parameter, by name (pixels for fx..skew).
    rms : float, optional
        Root-mean-square reprojection error of the calibration, pixels.
    n_views : int, optional
        Number of views the calibration used.
    target : str, optional
        Target spec, e.g. ``"chessboard:9x6:0.025"``.
    camcal_version, date : str, optional
        Who wrote the file and when (ISO 8601, UTC).
    calibration : dict, optional
        What the calibration found beyond the parameters (native files only): ``fixed``
        (parameter names held), ``sigma_view_robust``, ``covariance`` (``names`` and
        ``matrix`` of the free parameters), ``noise_sigma``, ``rms_all``, ``warnings``,
        ``model_error``, ``validity`` (where the distortion is invertible).
    valid_region : tuple of (u, v), optional
        The outline (pixels, camcal's convention) of the part of the image where the
        intrinsics are to be trusted, as mrcal's ``valid_intrinsics_region`` holds it; written
        to mrcal files, from a file or from a calibration whose valid region does not cover
        the image.
    source : Path, optional
        The file it was read from.
    """

    camera: Camera
    format: str = "native"
    std: dict[str, float] | None = None
    rms: float | None = None
    n_views: int | None = None
    target: str | None = None
    camcal_version: str | None = None
    date: str | None = None
    calibration: dict | None = None
    valid_region: tuple[tuple[float, float], ...] | None = None
    source: Path | None = field(default=None, compare=False)


# --- reading --------------------------------------------------------------------------------


def read_text(path: Path, what: str = "camera file") -> str:
    """The UTF-8 text of ``path``.

    Raises
    ------
    InputError
        Missing, a folder, unreadable.
    FormatError
        Not text, or far larger than a camera file.
    """
    if not path.exists():
        raise InputError(f"{what} {path} does not exist; check the path")
    if path.is_dir():
        raise InputError(f"{path} is a folder, not a {what}")
    try:
        size = path.stat().st_size
        if size > MAX_FILE_BYTES:
            raise FormatError(
                f"{path}: {size / 2**20:.0f} MB is not a {what} (those are a few kB)"
            )
        return path.read_text(encoding="utf-8")
    except UnicodeDecodeError:
        raise FormatError(f"{path}: not a text file; {what}s are YAML, JSON or text") from None
    except OSError as exc:
        raise InputError(f"cannot read {path}: {exc.strerror or exc}") from None


# OpenCV's FileStorage tags a matrix ``!!opencv-matrix``; yaml.safe_load knows no such tag, and
# the tag adds nothing to the mapping it marks (rows, cols, dt, data), so it is dropped first.
_OPENCV_TAG = re.compile(r"!!opencv-(?:nd-)?matrix\b")


def load_yaml(text: str, source: str) -> dict:
    """Parse a YAML document with ``yaml.safe_load``, accepting OpenCV's ``%YAML:1.0`` header
    and ``!!opencv-matrix`` tags.

    Raises
    ------
    FormatError
        Not YAML, nested too deeply, or the top level is not a mapping; the message names
        ``source``.
    """
    if text.startswith("%YAML:"):
        # OpenCV writes a YAML 1.0 directive PyYAML rejects; the body is plain YAML 1.1.
        text = text.split("\n", 1)[1] if "\n" in text else ""
    text = _OPENCV_TAG.sub("", text)
    import yaml

    try:
        data = yaml.safe_load(text)
    except yaml.YAMLError as exc:
        where = getattr(exc, "problem_mark", None)
        line = f" at line {where.line + 1}" if where is not None else ""
        raise FormatError(
            f"{source}: not valid YAML{line}: {getattr(exc, 'problem', None) or exc}"
        ) from None
    except RecursionError:
        raise FormatError(f"{source}: nested too deeply to be a camera file") from None
    except ValueError as exc:  # e.g. an integer of more digits than Python converts
        raise FormatError(f"{source}: not valid YAML: {exc}") from None
    return _top_mapping(data, source, "YAML mapping")


def load_json(text: str, source: str) -> dict:
    """Parse a JSON object (``NaN``/``Infinity`` are parsed, then refused by the checks).

    Raises
    ------
    FormatError
        Not JSON, nested too deeply, or not an object at the top level.
    """
    import json  # on first use: most commands read and write no JSON

    try:
        data = json.loads(text)
    except json.JSONDecodeError as exc:
        raise FormatError(f"{source}: not valid JSON: {exc}") from None
    except RecursionError:
        raise FormatError(f"{source}: nested too deeply to be a camera file") from None
    except ValueError as exc:
        raise FormatError(f"{source}: not valid JSON: {exc}") from None
    return _top_mapping(data, source, "JSON object")


def top_mapping(data, source: str, what: str) -> dict:
    """``data`` when it is a mapping nested no deeper than a camera file's, else a FormatError
    naming ``source`` (``what``: the expected kind, for the message)."""
    return _top_mapping(data, source, what)


def _top_mapping(data, source: str, what: str) -> dict:
    if not isinstance(data, dict):
        raise FormatError(
            f"{source}: expected a {what} at the top level, got {type(data).__name__}"
        )
    deep = _too_deep(data, ())
    if deep is not None:
        where = ".".join(map(str, deep))
        raise FormatError(f"{source}: {where} is nested too deeply to be a camera-file value")
    return data


def _too_deep(v, path: tuple):
    """The key path at which ``v`` nests deeper than :data:`_MAX_DEPTH`, or None."""
    if len(path) > _MAX_DEPTH:
        return path[: next((i for i, k in enumerate(path) if not isinstance(k, str)),
                           len(path))] or path[:1]
    items = v.items() if isinstance(v, dict) else enumerate(v) if isinstance(v, list) else ()
    for k, x in items:
        found = _too_deep(x, (*path, k))
        if found is not None:
            return found
    return None


# --- writing --------------------------------------------------------------------------------


def yaml_float(x: float) -> str:
    """Shortest round-tripping text of ``x`` that YAML 1.1 and OpenCV both read as a float."""
    x = float(x)
    if not math.isfinite(x):
        raise FormatError(f"cannot write a non-finite value ({x}) to a camera file")
    s = repr(x)
    if "e" in s and "." not in s:
        mant, exp = s.split("e")
        s = f"{mant}.0e{exp}"
    return s


class FlowList(list):
    """A list written in flow style (``[1.0, 2.0]``)."""


class OpenCVMatrix:
    """A matrix written as OpenCV's ``!!opencv-matrix`` (rows, cols, dt: d, data)."""

    def __init__(self, a):
        a = np.asarray(a, dtype=np.float64)
        self.a = a.reshape(1, -1) if a.ndim == 1 else a


def _float(dumper, x):
    return dumper.represent_scalar("tag:yaml.org,2002:float", yaml_float(x))


def _list(dumper, data):
    flow = all(not isinstance(v, dict | list) for v in data)
    return dumper.represent_sequence("tag:yaml.org,2002:seq", data, flow_style=flow)


def _opencv_matrix(dumper, m: OpenCVMatrix):
    rows, cols = m.a.shape
    node = {"rows": rows, "cols": cols, "dt": "d", "data": FlowList(float(v) for v in m.a.ravel())}
    return dumper.represent_mapping("tag:yaml.org,2002:opencv-matrix", node)


# PyYAML is imported on first use, not with camcal.io: it costs more than the rest of
# camcal.io, and a command that writes no YAML (a JSON output, a report) need not pay for it
@functools.cache
def _dumper():
    """Block mappings, flow lists of scalars, shortest round-tripping floats, no wrapping.

    LibYAML's emitter where PyYAML has it (the same text from the same events, 2-3x faster
    on a calibration file), else PyYAML's own."""
    import yaml

    class _Dumper(getattr(yaml, "CSafeDumper", yaml.SafeDumper)):
        pass

    _Dumper.add_representer(float, _float)
    _Dumper.add_representer(np.float64, _float)
    _Dumper.add_representer(list, _list)
    _Dumper.add_representer(FlowList, _list)
    _Dumper.add_representer(OpenCVMatrix, _opencv_matrix)
    return _Dumper


def dump_yaml(mapping: dict) -> str:
    """YAML text of ``mapping`` (any strings, quoted where YAML needs it; floats exactly).

    Raises
    ------
    FormatError
        A non-finite number.
    """
    from camcal.io._yaml_text import dump

    text = dump(mapping, yaml_float, (float, np.float64), (list, FlowList))
    if text is not None:  # the usual case: PyYAML not even imported (camcal.io._yaml_text)
        return text
    import yaml

    return yaml.dump(
        mapping, Dumper=_dumper(), sort_keys=False, width=1 << 30, allow_unicode=True,
        default_flow_style=False,
    )


def dump_json(value, indent: str = "") -> str:
    """JSON text of plain data with one mapping entry (or mapping in a list) per line and lists
    of numbers on one line; floats at full precision (``repr``).

    Raises
    ------
    FormatError
        A non-finite number.
    """
    import json

    def inline(v) -> bool:
        return not isinstance(v, dict) and not (isinstance(v, list) and any(
            isinstance(x, dict) for x in v))

    try:
        if inline(value):
            return json.dumps(value, allow_nan=False)
        inner = indent + "  "
        if isinstance(value, dict):
            if not value:
                return "{}"
            items = [f"{inner}{json.dumps(str(k))}: {dump_json(v, inner)}" for k, v in
                     value.items()]
            return "{\n" + ",\n".join(items) + "\n" + indent + "}"
        items = [inner + dump_json(v, inner) for v in value]
        return "[\n" + ",\n".join(items) + "\n" + indent + "]"
    except ValueError:
        raise FormatError("cannot write a non-finite value (NaN or inf) to a camera file") \
            from None


def dump_opencv_yaml(mapping: dict) -> str:
    """OpenCV FileStorage YAML text (``%YAML:1.0`` header; :class:`OpenCVMatrix` values become
    ``!!opencv-matrix``) that ``cv2.FileStorage`` reads."""
    return "%YAML:1.0\n---\n" + dump_yaml(mapping)


# --- checked values -------------------------------------------------------------------------


def need(d: dict, key: str, source: str, where: str = ""):
    """``d[key]``, or a FormatError naming the file and the missing key."""
    if not isinstance(d, dict):
        raise FormatError(f"{source}: {where.rstrip('.') or 'the file'} must be a mapping")
    if key not in d:
        raise FormatError(f"{source}: missing key {where + key!r}")
    return d[key]


def _flatten(v, out: list, depth: int) -> bool:
    if isinstance(v, bool):
        return False
    if isinstance(v, int | float | np.integer | np.floating):
        try:
            out.append(float(v))
        except OverflowError:
            out.append(math.inf)
        return True
    if isinstance(v, list | tuple | np.ndarray) and depth < 3:
        return all(_flatten(x, out, depth + 1) for x in v)
    return False


def as_float(v, name: str, source: str, n: int | None = None) -> np.ndarray:
    """A finite float vector from file data (a number or a list of numbers, nested at most
    three deep, never booleans or strings), or a FormatError naming the file and field."""
    out: list[float] = []
    if not _flatten(v, out, 0):
        shown = repr(v)
        shown = shown if len(shown) <= 60 else shown[:57] + "..."
        raise FormatError(f"{source}: {name} must be numbers, got {shown}")
    arr = np.array(out, dtype=np.float64)
    if n is not None and arr.size != n:
        raise FormatError(f"{source}: {name} must have {n} values, got {arr.size}")
    if not np.all(np.isfinite(arr)):
        raise FormatError(f"{source}: {name} holds NaN, inf or a number too large")
    return arr


def as_int(v, name: str, source: str, low: int = 0, high: int = _MAX_SIDE) -> int:
    """An integer in ``[low, high]`` from file data (``12`` or ``12.0``), or a FormatError."""
    ok = isinstance(v, int | float | np.integer | np.floating) and not isinstance(v, bool)
    if ok:
        try:
            ok = math.isfinite(float(v)) and float(v) == int(v)
        except OverflowError:
            ok = False
    if not ok or not low <= int(v) <= high:
        raise FormatError(f"{source}: {name} must be an integer in [{low}, {high}], got {v!r}")
    return int(v)


def as_str(v, name: str, source: str) -> str:
    """A string from file data (numbers are taken as their text), or a FormatError."""
    if isinstance(v, str):
        return v
    if isinstance(v, int | float) and not isinstance(v, bool):
        return str(v)
    raise FormatError(f"{source}: {name} must be a string, got {type(v).__name__}")


def as_size(w, h, source: str, name: str = "image size") -> tuple[int, int]:
    """Image size ``(width, height)`` from file data, or a FormatError naming the field."""
    try:
        return (as_int(w, "width", source, 1), as_int(h, "height", source, 1))
    except FormatError:
        raise FormatError(
            f"{source}: {name} must be two positive integers (width, height), got "
            f"{w!r} x {h!r}"
        ) from None


def guard_input_error(fn, source: str):
    """Run ``fn()``, turning an InputError from a constructor into a FormatError naming
    ``source`` (values a file holds are the file's problem, not the caller's)."""
    try:
        return fn()
    except InputError as exc:
        raise FormatError(f"{source}: {exc}") from None
