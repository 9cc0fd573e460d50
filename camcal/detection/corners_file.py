"""The corners file: detections saved as versioned JSON, so calibration reruns without images.

Format (``format_version`` 1), UTF-8 JSON::

    {
      "format": "camcal-corners",
      "format_version": 1,
      "target": "chessboard:9x6:0.025",          # spec string, see camcal.targets
      "detections": [
        {
          "source": "left01.jpg",                 # path as given, the image index, or
                                                  # a video's frame: "capture.mp4#123"
          "frame": 123,                           # optional; the frame number in a video
          "image_size": [640, 480],               # width, height; null if unreadable
          "ok": true,
          "reason": "",                           # why ok is false
          "sharpness": 0.31,                      # null when unknown
          "ambiguous": false,
          "warnings": ["corner 17 dropped: ..."], # optional; what the user should know
          "continues": ["+x"],                    # optional; sides beyond which the
                                                  # chessboard goes on (board too large)
          "ids": [0, 1, 2],                       # point ids on the target
          "pixels": [[u, v], ...]                 # OpenCV pixel convention, full precision
        }
      ]
    }

Object points are not stored: they follow from ``target`` and ``ids``. ``warnings`` and
``continues`` were added within version 1, and so was ``frame`` (a reader that does not know
them ignores them; a file without them reads as none, and a source ``"capture.mp4#123"``
without ``frame`` reads as frame 123). Floats are written with
``repr`` precision (they read back bit-identical). The file is written to a temporary file in
the same folder and moved into place, so a crash never leaves half a file.
"""

from __future__ import annotations

import io
import math
import os

import numpy as np

from camcal.detection.detection import Detection
from camcal.errors import FormatError, InputError
from camcal.io.atomic import atomic_write_text
from camcal.targets import parse

__all__ = ["save_corners", "load_corners", "FORMAT_VERSION"]

FORMAT_VERSION = 1
_FORMAT = "camcal-corners"


def _num(x):
    x = float(x)
    return None if not math.isfinite(x) else x


def save_corners(detections, path) -> None:
    """Write detections to a corners file (atomically).

    Parameters
    ----------
    detections : sequence of Detection
        All for the same target.
    path : str or PathLike

    Raises
    ------
    InputError
        Empty list, not Detections, or detections of different targets; the path is not
        writable (see :func:`camcal.io.atomic_write_bytes`).
    """
    dets = list(detections)
    if not dets or not all(isinstance(d, Detection) for d in dets):
        raise InputError("save_corners needs a non-empty list of Detection objects")
    specs = {d.target for d in dets}
    if len(specs) != 1:
        raise InputError(f"detections of several targets ({sorted(specs)}) cannot share one file")
    spec = parse(specs.pop()).spec
    doc = {
        "format": _FORMAT,
        "format_version": FORMAT_VERSION,
        "target": spec,
        "detections": [
            {
                "source": d.source if isinstance(d.source, int) else str(d.source),
                "image_size": None if d.image_size is None else [int(v) for v in d.image_size],
                "ok": bool(d.ok),
                "reason": d.reason,
                "sharpness": _num(d.sharpness),
                "ambiguous": bool(d.ambiguous),
                "warnings": [str(w) for w in d.warnings],
                "continues": [str(c) for c in d.continues],
                "ids": [int(i) for i in d.ids],
                "pixels": [[float(u), float(v)] for u, v in np.asarray(d.pixels).reshape(-1, 2)],
                **({} if d.frame is None else {"frame": int(d.frame)}),
            }
            for d in dets
        ],
    }
    # camcal's one atomic writer: InputError naming the path, umask-honouring modes, symlinks
    # followed, devices written in place, "-" is standard output
    import json  # on first use: detection alone writes no corners file

    buf = io.StringIO()
    json.dump(doc, buf, indent=1, allow_nan=False)
    buf.write("\n")
    atomic_write_text(path, buf.getvalue())


def load_corners(path) -> list[Detection]:
    """Read a corners file written by :func:`save_corners`.

    Returns
    -------
    list of Detection
        With ``object_points`` rebuilt from the target spec.

    Raises
    ------
    FormatError
        Not a corners file, unknown ``format_version``, or inconsistent content (the message
        names the detection and the field).
    """
    import json

    path = os.fspath(path)
    try:
        with open(path, encoding="utf-8") as f:
            doc = json.load(f)
    except FileNotFoundError:
        raise FormatError(f"corners file not found: {path}") from None
    except (json.JSONDecodeError, UnicodeDecodeError) as exc:
        raise FormatError(f"{path} is not a camcal corners file (invalid JSON: {exc})") from None
    except (RecursionError, ValueError) as exc:  # nested too deeply; an absurdly long integer
        raise FormatError(f"{path} is not a camcal corners file ({exc})") from None
    if not isinstance(doc, dict) or doc.get("format") != _FORMAT:
        raise FormatError(f"{path} is not a camcal corners file (no \"format\": \"{_FORMAT}\")")
    version = doc.get("format_version")
    if type(version) is not int or version != FORMAT_VERSION:
        raise FormatError(
            f"{path} has format_version {version!r}; this camcal reads version {FORMAT_VERSION}"
        )
    try:
        target = parse(_text(doc, "target", path))
    except InputError as exc:
        raise FormatError(f"{path}: bad or missing target: {exc}") from None
    dets = doc.get("detections", [])
    if not isinstance(dets, list):
        raise FormatError(f"{path}: detections must be a list, got {type(dets).__name__}")
    return [_detection(e, k, target, path) for k, e in enumerate(dets)]


def _text(d: dict, key: str, path: str) -> str:
    if not isinstance(d.get(key), str):
        raise FormatError(f"{path}: {key} must be a string, got {d.get(key)!r:.40}")
    return d[key]


def _detection(e, k: int, target, path: str) -> Detection:
    """Detection ``k`` of a corners file; every field checked, errors name it."""
    from camcal.io.fields import as_float, as_int, need

    where = f"{path}: detection {k} (detections[{k}])"
    if not isinstance(e, dict):
        raise FormatError(f"{where} must be a mapping, got {type(e).__name__}")
    src = f"{path}"
    w = f"detections[{k}]."
    ids = as_float(need(e, "ids", src, w), w + "ids", src)
    if np.any(ids != np.round(ids)) or np.any(np.abs(ids) > 2**31):
        raise FormatError(f"{where}: ids must be integers")
    ids = ids.astype(np.int64)
    px = as_float(need(e, "pixels", src, w), w + "pixels", src)
    if px.size != 2 * ids.size:
        raise FormatError(f"{where}: {ids.size} ids but {px.size / 2:g} pixels ([u, v] each)")
    source = need(e, "source", src, w)
    if isinstance(source, bool) or not isinstance(source, str | int):
        raise FormatError(f"{where}: source must be a path or an image index, got {source!r:.40}")
    size = need(e, "image_size", src, w)
    if size is not None:
        if not isinstance(size, list) or len(size) != 2:
            raise FormatError(f"{where}: image_size must be [width, height] or null")
        size = (as_int(size[0], w + "image_size", src, 1), as_int(size[1], w + "image_size",
                                                                     src, 1))
    flags = {}
    for key, default in (("ok", None), ("ambiguous", False)):
        v = e.get(key, default) if default is not None else need(e, key, src, w)
        if not isinstance(v, bool):
            raise FormatError(f"{where}: {key} must be true or false, got {v!r:.40}")
        flags[key] = v
    reason = e.get("reason", "")
    if not isinstance(reason, str):
        raise FormatError(f"{where}: reason must be a string, got {reason!r:.40}")
    lists = {}
    for key in ("warnings", "continues"):
        v = e.get(key, [])
        if not isinstance(v, list) or not all(isinstance(x, str) for x in v):
            raise FormatError(f"{where}: {key} must be a list of strings, got {v!r:.40}")
        lists[key] = tuple(v)
    frame = e.get("frame")
    if frame is None and isinstance(source, str):
        from camcal.frames.address import parse_address

        frame = parse_address(source)[1]
    elif frame is not None:
        if isinstance(frame, bool) or not isinstance(frame, int) or frame < 0:
            raise FormatError(f"{where}: frame must be a non-negative integer, got {frame!r:.40}")
    sharp = e.get("sharpness")
    sharp = float("nan") if sharp is None else float(as_float(sharp, w + "sharpness", src, 1)[0])
    try:
        return Detection(
            source, size, ids=ids, pixels=px.reshape(-1, 2), object_points=target.points(ids),
            ok=flags["ok"], reason=reason, target=target.spec, sharpness=sharp,
            ambiguous=flags["ambiguous"], warnings=lists["warnings"], continues=lists["continues"],
            frame=frame,
        )
    except (InputError, ValueError) as exc:
        raise FormatError(f"{where} is malformed: {exc}") from None
