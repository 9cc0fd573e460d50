"""What every camera-file module shares: the :class:`CameraFile` record and YAML helpers."""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
import yaml

from camcal.camera import Camera
from camcal.errors import FormatError

__all__ = ["CameraFile", "load_yaml", "yaml_float", "need", "as_float", "as_size"]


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
    source: Path | None = field(default=None, compare=False)


class _Loader(yaml.SafeLoader):
    """SafeLoader that also understands OpenCV's ``!!opencv-matrix`` mappings."""


def _opencv_matrix(loader: yaml.Loader, node: yaml.Node) -> dict:
    return loader.construct_mapping(node, deep=True)


_Loader.add_constructor("tag:yaml.org,2002:opencv-matrix", _opencv_matrix)


def load_yaml(text: str, source: str) -> dict:
    """Parse a YAML document, accepting OpenCV's ``%YAML:1.0`` header.

    Raises
    ------
    FormatError
        Not YAML, or the top level is not a mapping; the message names ``source``.
    """
    if text.startswith("%YAML:"):
        # OpenCV writes a YAML 1.0 directive PyYAML rejects; the body is plain YAML 1.1.
        text = text.split("\n", 1)[1] if "\n" in text else ""
    try:
        data = yaml.load(text, Loader=_Loader)  # noqa: S506 - SafeLoader subclass
    except yaml.YAMLError as exc:
        where = getattr(exc, "problem_mark", None)
        line = f" at line {where.line + 1}" if where is not None else ""
        raise FormatError(
            f"{source}: not valid YAML{line}: {getattr(exc, 'problem', exc)}"
        ) from None
    if not isinstance(data, dict):
        raise FormatError(
            f"{source}: expected a YAML mapping at the top level, got {type(data).__name__}"
        )
    return data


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


def need(d: dict, key: str, source: str, where: str = ""):
    """``d[key]``, or a FormatError naming the file and the missing key."""
    if not isinstance(d, dict) or key not in d:
        raise FormatError(f"{source}: missing key {where + key!r}")
    return d[key]


def as_float(v, name: str, source: str, n: int | None = None) -> np.ndarray:
    """A finite float vector from file data, or a FormatError naming the file and field."""
    try:
        arr = np.asarray(v, dtype=np.float64).reshape(-1)
    except (TypeError, ValueError):
        raise FormatError(f"{source}: {name} must be numbers, got {v!r}") from None
    if n is not None and arr.size != n:
        raise FormatError(f"{source}: {name} must have {n} values, got {arr.size}")
    if not np.all(np.isfinite(arr)):
        raise FormatError(f"{source}: {name} holds NaN or inf")
    return arr


def as_size(w, h, source: str) -> tuple[int, int]:
    """Image size from file data, or a FormatError."""
    try:
        wi, hi = int(w), int(h)
    except (TypeError, ValueError):
        raise FormatError(f"{source}: image size must be two integers, got {w!r} x {h!r}") from None
    if wi <= 0 or hi <= 0 or wi != w or hi != h:
        raise FormatError(f"{source}: image size must be positive integers, got {w!r} x {h!r}")
    return wi, hi
