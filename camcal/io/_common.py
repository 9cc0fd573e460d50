"""What every camera-file module shares: the :class:`CameraFile` record and emitting YAML
through PyYAML; reading text, parsing YAML and JSON and the checked conversions of file values
live in :mod:`camcal.io.fields` (public, as other packages read camcal files too) and are
re-exported here under their old names.
"""

from __future__ import annotations

import functools
import math
from dataclasses import field
from pathlib import Path

import numpy as np

from camcal._dataclass import dataclass
from camcal.camera import Camera
from camcal.errors import FormatError, InputError
from camcal.io.fields import (
    MAX_FILE_BYTES,
    as_float,
    as_int,
    as_size,
    as_str,
    load_json,
    load_yaml,
    need,
    read_text,
    top_mapping,
)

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


# --- checked values: camcal.io.fields --------------------------------------------------


def guard_input_error(fn, source: str):
    """Run ``fn()``, turning an InputError from a constructor into a FormatError naming
    ``source`` (values a file holds are the file's problem, not the caller's)."""
    try:
        return fn()
    except InputError as exc:
        raise FormatError(f"{source}: {exc}") from None
