"""camcal's own camera file: versioned YAML (or the same mapping as JSON).

Layout (``format_version: 1``)::

    format_version: 1
    camcal_version: 0.1.0
    date: '2026-01-01T12:00:00Z'
    model: opencv5
    image_size: [640, 480]        # width, height in pixels (null when unknown)
    parameters: {fx: 800.0, fy: 800.0, cx: 320.0, cy: 240.0, skew: 0.0, k1: -0.2, ...}
    sigma: {fx: 0.4, ...}         # one-sigma, estimated parameters only (optional)
    rms: 0.21                     # px (optional)
    n_views: 25                   # (optional)
    target: chessboard:9x6:0.025  # (optional)

Numbers are written with Python's shortest round-tripping ``repr``, so reading gives back the
exact same floats.
"""

from __future__ import annotations

import datetime as _dt
import json

import numpy as np
import yaml

from camcal import models
from camcal.errors import FormatError, InputError
from camcal.io._common import CameraFile, as_float, as_size, load_yaml, need
from camcal.io._table import make_camera

__all__ = ["FORMAT_VERSION", "to_mapping", "from_mapping", "dumps", "loads", "sniff"]

FORMAT_VERSION = 1


def _version() -> str:
    import camcal

    return str(getattr(camcal, "__version__", "unknown"))


def to_mapping(cf: CameraFile) -> dict:
    """The native file content of ``cf`` as plain Python types."""
    cam = cf.camera
    out: dict = {
        "format_version": FORMAT_VERSION,
        "camcal_version": cf.camcal_version or _version(),
        "date": cf.date or _dt.datetime.now(_dt.UTC).strftime("%Y-%m-%dT%H:%M:%SZ"),
        "model": cam.model,
        "image_size": None if cam.image_size is None else [int(s) for s in cam.image_size],
        "parameters": {n: float(v) for n, v in zip(cam.param_names, cam.params, strict=True)},
    }
    if cf.std:
        out["sigma"] = {n: float(cf.std[n]) for n in cam.param_names if n in cf.std}
    if cf.rms is not None:
        out["rms"] = float(cf.rms)
    if cf.n_views is not None:
        out["n_views"] = int(cf.n_views)
    if cf.target is not None:
        out["target"] = str(cf.target)
    return out


def from_mapping(d: dict, source: str, fmt: str = "native") -> CameraFile:
    """Parse the native mapping; FormatError naming ``source`` on any problem."""
    if d.get("format") == "camcal-corners":
        raise FormatError(
            f"{source}: this is a corners file, not a camera file; "
            "calibrate from it with camcal calibrate --corners"
        )
    version = need(d, "format_version", source)
    if not isinstance(version, int) or version < 1:
        raise FormatError(f"{source}: format_version must be a positive integer, got {version!r}")
    if version > FORMAT_VERSION:
        raise FormatError(
            f"{source}: format_version {version} is newer than this camcal reads "
            f"({FORMAT_VERSION}); upgrade camcal"
        )
    name = need(d, "model", source)
    try:
        lens = models.get(name)
    except InputError as exc:
        raise FormatError(f"{source}: {exc}") from None
    params = need(d, "parameters", source)
    if not isinstance(params, dict):
        raise FormatError(f"{source}: parameters must be a mapping name: value")
    missing = [n for n in lens.param_names if n not in params]
    extra = [n for n in params if n not in lens.param_names]
    if missing or extra:
        raise FormatError(
            f"{source}: parameters of model {lens.name!r} are {', '.join(lens.param_names)}; "
            + (f"missing {', '.join(missing)}" if missing else "")
            + ("; " if missing and extra else "")
            + (f"unexpected {', '.join(map(str, extra))}" if extra else "")
        )
    p = as_float([params[n] for n in lens.param_names], "parameters", source)
    size = d.get("image_size")
    if size is not None:
        if not isinstance(size, list | tuple) or len(size) != 2:
            raise FormatError(f"{source}: image_size must be [width, height], got {size!r}")
        size = as_size(size[0], size[1], source)
    cam = make_camera(lens.name, *p[:5], p[5:], size, source)
    sigma = d.get("sigma")
    std = None
    if sigma is not None:
        if not isinstance(sigma, dict) or any(k not in lens.param_names for k in sigma):
            raise FormatError(
                f"{source}: sigma must map parameter names of {lens.name!r} to values"
            )
        std = {k: float(as_float(v, f"sigma.{k}", source, 1)[0]) for k, v in sigma.items()}
    rms = d.get("rms")
    n_views = d.get("n_views")
    return CameraFile(
        camera=cam,
        format=fmt,
        std=std,
        rms=None if rms is None else float(as_float(rms, "rms", source, 1)[0]),
        n_views=None if n_views is None else int(as_float(n_views, "n_views", source, 1)[0]),
        target=None if d.get("target") is None else str(d["target"]),
        camcal_version=None if d.get("camcal_version") is None else str(d["camcal_version"]),
        date=None if d.get("date") is None else str(d["date"]),
    )


class _Dumper(yaml.SafeDumper):
    pass


def _flow_list(dumper, data):
    return dumper.represent_sequence("tag:yaml.org,2002:seq", data, flow_style=True)


_Dumper.add_representer(list, _flow_list)


def dumps(cf: CameraFile, as_json: bool = False) -> str:
    """Native file text (YAML, or JSON when ``as_json``)."""
    d = to_mapping(cf)
    if as_json:
        return json.dumps(d, indent=2) + "\n"
    return "# camcal camera file\n" + yaml.dump(d, Dumper=_Dumper, sort_keys=False)


def loads(text: str, source: str) -> CameraFile:
    """Parse native YAML or JSON text."""
    if text.lstrip().startswith("{"):
        try:
            d = json.loads(text)
        except json.JSONDecodeError as exc:
            raise FormatError(f"{source}: not valid JSON: {exc}") from None
        if not isinstance(d, dict):
            raise FormatError(f"{source}: expected a JSON object at the top level")
        return from_mapping(d, source, "json")
    return from_mapping(load_yaml(text, source), source, "native")


def sniff(d: dict) -> bool:
    """Whether a parsed mapping is a native camcal file."""
    return "format_version" in d and "parameters" in d


def std_from_result(names, std) -> dict[str, float] | None:
    """One-sigma values by name from a dict or a vector aligned with ``names`` (NaN dropped)."""
    if std is None:
        return None
    if isinstance(std, dict):
        items = std.items()
    else:
        arr = np.asarray(std, dtype=np.float64).reshape(-1)
        if arr.size != len(names):
            return None
        items = zip(names, arr, strict=True)
    return {str(k): float(v) for k, v in items if v is not None and np.isfinite(v)}
