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
    calibration:                  # (optional) what the calibration found
      fixed: [skew, k3]
      sigma_view_robust: {fx: 0.7, ...}
      profile_interval: {fx: [999.1, 1001.2], k4: [-0.34, null], ...}  # with profile=True;
      profile_interval_views: {...}  # +-2 sigma, null: the data do not bound that side
      covariance: {names: [fx, ...], matrix: [[...], ...]}
      noise_sigma: 0.14
      dof: 1234                   # degrees of freedom of noise_sigma
      rms_all: 0.22
      warnings: [...]
      model_error: [...]
      validity: {fraction: 1.0, ...}
      board_warp: [0.0001, -0.0002]  # with board_warp=True: warp_x, warp_y (target units),
      board_warp_sigma: {warp_x: 1e-5, warp_y: 1e-5}  # and board_warp_sigma_view_robust
      regularization_share: 0.0025   # a regularised (splined) model: the terms' share of cost
      board_poses:                # one per view the calibration was given, in its order:
        - [r00, r01, r02, r10, r11, r12, r20, r21, r22, tx, ty, tz]  # cam_from_board, R by rows
        - null                    # a dropped view
      outliers:                   # [view, corner index (null: the whole view), reason]
        - [3, 17, 'residual 5.04 px, ...']

With ``board_poses`` and the corners file of the calibration, a report re-projects every corner
through the saved camera and pose: the calibration's own residuals, nothing solved again
(``board_poses`` and ``outliers`` were added within version 1: a reader that does not know
them ignores them).

Numbers are written with Python's shortest round-tripping ``repr``, so reading gives back the
exact same floats.

The rig file (``format: camcal-rig``, ``format_version: 1``; see :mod:`camcal.io.rig`) has an
optional ``calibration`` block too, added within version 1 (a reader that does not know it
ignores it; a file without it reads as before)::

    calibration:
      fixed: {left: [skew, k3], right: [skew, k3]}
      noise_sigma: 0.2                # px per coordinate
      dof: 1834
      sigma_view_robust: {left: {fx: 0.7, ...}, right: {...}}
      covariance: {names: [left.fx, ..., right.rx, ...], matrix: [[...], ...]}
      warnings: [...]
      corners: {left: left.corners.json, right: right.corners.json}  # relative to this file
      frames:                         # one per frame the calibration was given, in its order
        - rig_from_board: {R: [[...], [...], [...]], t: [...]}   # null: frame not used
          sources: {left: left01.png, right: right01.png}        # null: camera did not see it
      outliers: {left: [{frame: 3, index: 17, reason: ...}, {frame: 5, index: null, ...}]}

With ``frames`` and the corners files a report re-projects every corner through the saved rig
and frame poses (``cam_from_rig[c] @ rig_from_board[f]``), which gives the calibration's own
residuals without solving anything again.
"""

from __future__ import annotations

import datetime as _dt

import numpy as np

from camcal import models
from camcal.errors import FormatError, InputError
from camcal.io._common import (
    CameraFile,
    FlowList,
    as_float,
    as_int,
    as_size,
    as_str,
    dump_yaml,
    load_json,
    load_yaml,
    need,
)
from camcal.io._rigfile import (
    POSE_SIGMA_NAMES,
    RigFile,
    RigRectification,
    make_rig,
    pose_or_error,
    rows,
)
from camcal.io._table import make_camera
from camcal.rig import Rig

__all__ = ["FORMAT_VERSION", "to_mapping", "from_mapping", "dumps", "loads", "sniff",
           "board_poses", "calibration_outliers", "rig_calibration_from_result", "rig_frames",
           "source_text"]

FORMAT_VERSION = 1


def _version() -> str:
    from camcal._version import __version__

    return __version__


def header(fmt_version: int, camcal_version: str | None, date: str | None) -> dict:
    """The first keys of every native file: version, writer and date (UTC)."""
    return {
        "format_version": fmt_version,
        "camcal_version": camcal_version or _version(),
        "date": date or _dt.datetime.now(_dt.UTC).strftime("%Y-%m-%dT%H:%M:%SZ"),
    }


def camera_to_mapping(cam, std: dict | None = None) -> dict:
    """``model``, ``image_size``, ``parameters`` (and ``sigma``) of one camera."""
    out: dict = {
        "model": cam.model,
        "image_size": None if cam.image_size is None else [int(s) for s in cam.image_size],
        "parameters": {n: float(v) for n, v in zip(cam.param_names, cam.params, strict=True)},
    }
    if std:
        sigma = {n: float(std[n]) for n in cam.param_names if n in std}
        out["sigma"] = {n: v for n, v in sigma.items() if np.isfinite(v)}
    return out


def to_mapping(cf: CameraFile) -> dict:
    """The native file content of ``cf`` as plain Python types."""
    out = header(FORMAT_VERSION, cf.camcal_version, cf.date)
    out.update(camera_to_mapping(cf.camera, cf.std))
    if cf.rms is not None:
        out["rms"] = float(cf.rms)
    if cf.n_views is not None:
        out["n_views"] = int(cf.n_views)
    if cf.target is not None:
        out["target"] = str(cf.target)
    if cf.calibration:
        out["calibration"] = cf.calibration
    return out


def calibration_from_result(res) -> dict | None:
    """The ``calibration`` block of a native file from a calibration result (None for a bare
    camera): plain lists and floats, finite values only."""
    if not hasattr(res, "camera") or not hasattr(res, "covariance"):
        return None

    def finite(v):
        return float(v) if np.isfinite(v) else None

    out: dict = {"fixed": [str(n) for n in getattr(res, "fixed", ())]}
    sv = getattr(res, "std_views", None)
    if sv:
        out["sigma_view_robust"] = {n: finite(v) for n, v in sv.items()}
    for key in ("profile_interval", "profile_interval_views"):
        pi = getattr(res, key, None)
        if pi:
            out[key] = {n: FlowList(finite(x) for x in lh) for n, lh in pi.items()}
    cov = np.asarray(res.covariance, dtype=np.float64)
    names = [str(n) for n in getattr(res, "covariance_names", ())]
    if cov.size and len(names) == cov.shape[0] and np.all(np.isfinite(cov)):
        out["covariance"] = {"names": FlowList(names),
                             "matrix": [FlowList(float(x) for x in row) for row in cov]}
    for key, attr in (("noise_sigma", "sigma"), ("rms_all", "rms_all")):
        v = getattr(res, attr, None)
        if v is not None and np.isfinite(v):
            out[key] = float(v)
    dof = getattr(res, "dof", None)
    if dof is not None:
        out["dof"] = int(dof)
    for key in ("warnings", "model_error"):
        v = getattr(res, key, None)
        if v:
            out[key] = [str(x) for x in v]
    validity = getattr(res, "validity", None)
    if validity:
        out["validity"] = {k: v for k, v in validity.items() if k in (
            "fraction", "radius_px", "covers_image", "image_size")}
    out.update(_rich_fields(res))
    poses = getattr(res, "cam_from_board", None)
    if poses is not None:
        # flat lists, not mappings in a list: the YAML text stays camcal's own writer's
        # (camcal.io._yaml_text), which PyYAML is not imported for
        out["board_poses"] = [None if p is None else FlowList(
            float(v) for v in np.concatenate([np.asarray(p.R).reshape(-1), p.t]))
            for p in poses]
        out["outliers"] = [FlowList([int(o.view), None if o.index is None else int(o.index),
                                     str(o.reason)]) for o in getattr(res, "outliers", ())]
    return out


def _rich_fields(res) -> dict:
    """The board's flex (``board_warp``: ``[warp_x, warp_y]`` in the target's unit, its sigma
    ``board_warp_sigma`` and ``board_warp_sigma_view_robust``) and a regularised model's
    ``regularization_share``, where the result has them."""
    out: dict = {}
    warp = getattr(res, "board_warp", None)
    if warp is not None:
        out["board_warp"] = FlowList(float(v) for v in warp)
        for key, attr in (("board_warp_sigma", "board_warp_std"),
                          ("board_warp_sigma_view_robust", "board_warp_std_views")):
            std = getattr(res, attr, None) or {}
            if std:
                out[key] = {n: float(v) for n, v in std.items() if np.isfinite(v)}
    share = getattr(res, "regularization_share", None)
    if share is not None and np.isfinite(share):
        out["regularization_share"] = float(share)
    return out


def _outlier_mapping(o, key: str) -> dict:
    return {key: int(o.view), "index": None if o.index is None else int(o.index),
            "reason": str(o.reason)}


def _pose_back(p, src: str, where: str):
    """A pose ``{R, t}`` of a file (None for null); FormatError naming the entry."""
    if p is None:
        return None
    if not isinstance(p, dict):
        raise FormatError(f"{src}: {where} must be a mapping with R, t")
    R = rows(need(p, "R", src, f"{where}."), 3, 3, f"{where}.R", src)
    t = as_float(need(p, "t", src, f"{where}."), f"{where}.t", src, 3)
    return pose_or_error(R, t, where, src)


def board_poses(cf: CameraFile) -> list | None:
    """The view poses ``cam_from_board`` a native camera file records
    (``calibration.board_poses``: per view ``R`` by rows then ``t``, 12 numbers), one per view
    (None: dropped); None when it has none.

    Raises
    ------
    FormatError
        A malformed entry (the message names it).
    """
    cal = cf.calibration or {}
    src = str(cf.source) if cf.source else "camera file"
    poses = cal.get("board_poses")
    if poses is None:
        return None
    if not isinstance(poses, list):
        raise FormatError(f"{src}: calibration.board_poses must be a list, one pose per view")
    out = []
    for k, p in enumerate(poses):
        where = f"calibration.board_poses[{k}]"
        if p is None:
            out.append(None)
            continue
        v = as_float(p, where, src, 12)
        out.append(pose_or_error(v[:9].reshape(3, 3), v[9:], where, src))
    return out


def calibration_outliers(outliers, src: str, where: str, key: str) -> list[tuple]:
    """``(view, index or None, reason)`` of each entry of a ``calibration.outliers`` list: a
    triple ``[view, index, reason]`` (camera files) or a mapping (rig files, whose ``key``
    names the frame: ``"frame"``).

    Raises
    ------
    FormatError
        Not a list of such entries (the message names the entry).
    """
    if outliers is None:
        return []
    if not isinstance(outliers, list):
        raise FormatError(f"{src}: {where} must be a list")
    out = []
    for k, o in enumerate(outliers):
        try:
            v, idx, why = (o if isinstance(o, list) and len(o) == 3 else
                           (o[key], o.get("index"), o.get("reason", "")))
            if isinstance(v, bool) or isinstance(idx, bool):
                raise TypeError
            out.append((int(v), None if idx is None else int(idx), str(why)))
        except (AttributeError, KeyError, TypeError, ValueError):
            raise FormatError(f"{src}: {where}[{k}] must be [{key}, index (or null), reason]"
                              f" or have {key}, index and reason") from None
    return out


def _version_check(d: dict, source: str, current: int) -> int:
    version = need(d, "format_version", source)
    if isinstance(version, bool) or not isinstance(version, int) or version < 1:
        raise FormatError(f"{source}: format_version must be a positive integer, got {version!r}")
    if version > current:
        raise FormatError(
            f"{source}: format_version {version} is newer than this camcal reads "
            f"({current}); upgrade camcal"
        )
    return version


def camera_from_mapping(c: dict, source: str, where: str = "") -> tuple:
    """``(Camera, sigma dict or None)`` from the native mapping of one camera (``model``,
    ``image_size``, ``parameters``, ``sigma``); ``where`` prefixes field names in messages
    (``"cameras.left."``)."""
    if not isinstance(c, dict):
        raise FormatError(f"{source}: {where.rstrip('.') or 'camera'} must be a mapping")
    name = need(c, "model", source, where)
    if not isinstance(name, str):
        raise FormatError(f"{source}: {where}model must be a model name, got {name!r}")
    try:
        lens = models.get(name)
    except InputError as exc:
        raise FormatError(f"{source}: {where}model: {exc}") from None
    params = need(c, "parameters", source, where)
    if not isinstance(params, dict):
        raise FormatError(f"{source}: {where}parameters must be a mapping name: value")
    missing = [n for n in lens.param_names if n not in params]
    extra = [str(n) for n in params if n not in lens.param_names]
    if missing or extra:
        raise FormatError(
            f"{source}: {where}parameters of model {lens.name!r} are "
            f"{', '.join(lens.param_names)}; "
            + (f"missing {', '.join(missing)}" if missing else "")
            + ("; " if missing and extra else "")
            + (f"unexpected {', '.join(extra)}" if extra else "")
        )
    p = np.concatenate(
        [as_float(params[n], f"{where}parameters.{n}", source, 1) for n in lens.param_names]
    )
    size = c.get("image_size")
    if size is not None:
        if not isinstance(size, list | tuple) or len(size) != 2:
            raise FormatError(f"{source}: {where}image_size must be [width, height], got {size!r}")
        size = as_size(size[0], size[1], source, f"{where}image_size")
    cam = make_camera(lens.name, *p[:5], p[5:], size, source)
    return cam, sigma_from_mapping(c.get("sigma"), lens.param_names, source, f"{where}sigma")


def sigma_from_mapping(sigma, names, source: str, where: str) -> dict[str, float] | None:
    """One-sigma values by name (each a non-negative number named in ``names``)."""
    if sigma is None:
        return None
    if not isinstance(sigma, dict) or any(k not in names for k in sigma):
        bad = [str(k) for k in sigma if k not in names] if isinstance(sigma, dict) else []
        raise FormatError(
            f"{source}: {where} must map names of {', '.join(names)} to values"
            + (f"; unexpected {', '.join(bad)}" if bad else "")
        )
    out = {}
    for k, v in sigma.items():
        x = float(as_float(v, f"{where}.{k}", source, 1)[0])
        if x < 0:
            raise FormatError(f"{source}: {where}.{k} is negative ({x}); a sigma is >= 0")
        out[str(k)] = x
    return out


def optional_float(d: dict, key: str, source: str) -> float | None:
    v = d.get(key)
    return None if v is None else float(as_float(v, key, source, 1)[0])


def optional_str(d: dict, key: str, source: str) -> str | None:
    v = d.get(key)
    return None if v is None else as_str(v, key, source)


def from_mapping(d: dict, source: str, fmt: str = "native") -> CameraFile:
    """Parse the native mapping; FormatError naming ``source`` and the field on any problem."""
    if d.get("format") == "camcal-corners":
        raise FormatError(
            f"{source}: this is a corners file, not a camera file; "
            "calibrate from it with camcal calibrate --corners"
        )
    if d.get("format") == "camcal-rig":
        raise FormatError(
            f"{source}: this is a rig file (several cameras), not a camera file; read it with "
            "camcal.load_rig"
        )
    _version_check(d, source, FORMAT_VERSION)
    cam, std = camera_from_mapping(d, source)
    n_views = d.get("n_views")
    calibration = d.get("calibration")
    if calibration is not None and not isinstance(calibration, dict):
        raise FormatError(f"{source}: calibration must be a mapping, got "
                          f"{type(calibration).__name__}")
    return CameraFile(
        camera=cam,
        format=fmt,
        std=std,
        rms=optional_float(d, "rms", source),
        n_views=None if n_views is None else as_int(n_views, "n_views", source),
        target=optional_str(d, "target", source),
        camcal_version=optional_str(d, "camcal_version", source),
        date=optional_str(d, "date", source),
        calibration=calibration,
    )


def dumps(cf: CameraFile, as_json: bool = False) -> str:
    """Native file text (YAML, or JSON when ``as_json``)."""
    return dumps_mapping(to_mapping(cf), as_json, "# camcal camera file\n")


def dumps_mapping(d: dict, as_json: bool, header: str) -> str:
    """YAML (with ``header``) or JSON text of a native mapping; FormatError on NaN or inf."""
    if as_json:
        try:
            import json  # on first use, as in camcal.io._common

            return json.dumps(d, indent=2, allow_nan=False) + "\n"
        except ValueError:
            raise FormatError("cannot write a non-finite value (NaN or inf) to a camera file") \
                from None
    return header + dump_yaml(d)


def loads(text: str, source: str) -> CameraFile:
    """Parse native YAML or JSON text."""
    if text.lstrip().startswith("{"):
        return from_mapping(load_json(text, source), source, "json")
    return from_mapping(load_yaml(text, source), source, "native")


def sniff(d: dict) -> bool:
    """Whether a parsed mapping is a native camcal file (or names itself one)."""
    return "format_version" in d or str(d.get("format", "")).startswith("camcal-")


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


# --- rigs ---------------------------------------------------------------------------------

RIG_FORMAT = "camcal-rig"
RIG_FORMAT_VERSION = 1


def rig_to_mapping(rf: RigFile) -> dict:
    """The native rig file content of ``rf`` (``format: camcal-rig``) as plain Python types."""
    rig = rf.rig
    out = {"format": RIG_FORMAT}
    out.update(header(RIG_FORMAT_VERSION, rf.camcal_version, rf.date))
    out["cameras"] = {n: camera_to_mapping(rig.camera(n)) for n in rig.names}
    out["cam_from_rig"] = {
        n: {"R": [FlowList(float(v) for v in row) for row in p.R],
            "t": FlowList(float(v) for v in p.t)}
        for n, p in rig.cam_from_rig.items()
    }
    if rf.std:
        out["sigma"] = {n: dict(rf.std[n]) for n in rig.names if n in rf.std}
    if rf.rms is not None:
        out["rms"] = float(rf.rms)
    if rf.per_camera_rms:
        out["per_camera_rms"] = {n: float(v) for n, v in rf.per_camera_rms.items()}
    if rf.n_frames is not None:
        out["n_frames"] = int(rf.n_frames)
    if rf.target is not None:
        out["target"] = str(rf.target)
    if rf.rectification is not None:
        r = rf.rectification
        out["rectification"] = {"cameras": FlowList(r.names)}
        for k in ("R1", "R2", "P1", "P2", "Q"):
            a = getattr(r, k)
            if a is not None:
                out["rectification"][k] = [FlowList(float(v) for v in row) for row in a]
    if rf.overlaps is not None:
        out["overlaps"] = {n: FlowList(v) for n, v in rf.overlaps.items()}
    if rf.calibration:
        out["calibration"] = rf.calibration
    return out


def _pose_mapping(p) -> dict | None:
    if p is None:
        return None
    return {"R": [FlowList(float(v) for v in row) for row in p.R],
            "t": FlowList(float(v) for v in p.t)}


def source_text(d) -> str | None:
    """How a rig file names the image of detection ``d`` (``#N`` for an array input; None for
    a missing or failed one)."""
    src = getattr(d, "source", None) if d is not None and getattr(d, "ok", True) else None
    return None if src is None else (str(src) if not isinstance(src, int | np.integer)
                                     else f"#{int(src)}")


def rig_calibration_from_result(res, views=None, corners=None) -> dict | None:
    """The ``calibration`` block of a native rig file from a rig calibration result (None for a
    bare rig).

    Parameters
    ----------
    res : RigResult (anything with ``rig`` and ``rig_from_board``)
    views : dict name -> list of Detection or None, optional
        What the calibration was given, one entry per frame: gives each frame's image per
        camera (``frames[f].sources``), by which a report finds the frame in a corners file.
    corners : dict name -> str, optional
        Each camera's corners file, as it should be written (relative to the rig file).

    Returns
    -------
    dict or None
        Plain lists and floats, finite values only.
    """
    rig = getattr(res, "rig", None)
    rfb = getattr(res, "rig_from_board", None)
    if rig is None or rfb is None:
        return None
    names = list(rig.names)

    def finite(v):
        return None if v is None or not np.isfinite(v) else float(v)

    out: dict = {}
    fixed = getattr(res, "fixed", None)
    if isinstance(fixed, dict):
        out["fixed"] = {n: [str(p) for p in fixed.get(n, ())] for n in names}
    for key, attr in (("noise_sigma", "sigma"), ("dof", "dof")):
        v = getattr(res, attr, None)
        if v is not None and np.isfinite(v):
            out[key] = int(v) if key == "dof" else float(v)
    sv = getattr(res, "std_views", None)
    if isinstance(sv, dict) and sv:
        out["sigma_view_robust"] = {n: {k: finite(x) for k, x in (sv.get(n) or {}).items()}
                                    for n in names if sv.get(n)}
    cov = getattr(res, "covariance", None)
    cov_names = [str(n) for n in getattr(res, "covariance_names", ()) or ()]
    if cov is not None:
        cov = np.asarray(cov, dtype=np.float64)
        if cov.ndim == 2 and len(cov_names) == cov.shape[0] and np.all(np.isfinite(cov)):
            out["covariance"] = {"names": FlowList(cov_names),
                                 "matrix": [FlowList(float(x) for x in row) for row in cov]}
    out.update(_rich_fields(res))
    w = getattr(res, "warnings", None)
    if w:
        out["warnings"] = [str(x) for x in w]
    if corners:
        out["corners"] = {str(n): str(p) for n, p in corners.items() if p is not None}
    frames = []
    for f, p in enumerate(rfb):
        e: dict = {"rig_from_board": _pose_mapping(p)}
        if views is not None:
            e["sources"] = {n: source_text(views[n][f] if f < len(views[n]) else None)
                            for n in names if n in views}
        frames.append(e)
    out["frames"] = frames
    outl = getattr(res, "outliers", None)
    if isinstance(outl, dict):
        out["outliers"] = {n: [_outlier_mapping(o, "frame") for o in outl.get(n) or ()]
                           for n in names}
    return out


def rig_frames(rf: RigFile) -> tuple[list, list | None]:
    """The frames of a native rig file's ``calibration`` block.

    Returns
    -------
    rig_from_board : list of Pose or None, one per frame (empty when the file has none)
    sources : list of dict name -> str or None, or None when the file does not name them

    Raises
    ------
    FormatError
        A malformed ``calibration.frames`` (the message names the entry and the field).
    """
    cal = rf.calibration or {}
    src = str(rf.source[0]) if rf.source else "rig file"
    frames = cal.get("frames")
    if frames is None:
        return [], None
    if not isinstance(frames, list):
        raise FormatError(f"{src}: calibration.frames must be a list, one entry per frame")
    poses, sources = [], []
    for f, e in enumerate(frames):
        where = f"calibration.frames[{f}]"
        if not isinstance(e, dict):
            raise FormatError(f"{src}: {where} must be a mapping (rig_from_board, sources)")
        poses.append(_pose_back(e.get("rig_from_board"), src, f"{where}.rig_from_board"))
        s = e.get("sources")
        if s is not None and (not isinstance(s, dict) or any(
                k not in rf.rig.names or not (v is None or isinstance(v, str))
                for k, v in s.items())):
            raise FormatError(f"{src}: {where}.sources must map the rig's camera names to "
                              "image names (or null)")
        sources.append(s)
    have = [s is not None for s in sources]
    return poses, (sources if all(have) and have else None)


def rig_from_mapping(d: dict, src: str, fmt: str = "native") -> RigFile:
    """Parse a native rig mapping; FormatError naming ``src`` and the field on any problem."""
    _version_check(d, src, RIG_FORMAT_VERSION)
    cams_d = need(d, "cameras", src)
    if not isinstance(cams_d, dict) or not cams_d:
        raise FormatError(f"{src}: cameras must be a non-empty mapping name -> camera")
    cameras, poses, std = {}, {}, {}
    poses_d = need(d, "cam_from_rig", src)
    sig_d = d.get("sigma") or {}
    if not isinstance(poses_d, dict):
        raise FormatError(f"{src}: cam_from_rig must be a mapping name -> {{R, t}}")
    if not isinstance(sig_d, dict):
        raise FormatError(f"{src}: sigma must be a mapping name -> {{parameter: sigma}}")
    for name, c in cams_d.items():
        if not isinstance(name, str) or not name:
            raise FormatError(f"{src}: camera names must be non-empty strings, got {name!r}")
        cam, _ = camera_from_mapping(c, src, f"cameras.{name}.")
        cameras[name] = cam
        p = need(poses_d, name, src, "cam_from_rig.")
        if not isinstance(p, dict):
            raise FormatError(f"{src}: cam_from_rig.{name} must be a mapping with R and t")
        R = rows(need(p, "R", src, f"cam_from_rig.{name}."), 3, 3, f"cam_from_rig.{name}.R", src)
        t = as_float(need(p, "t", src, f"cam_from_rig.{name}."), f"cam_from_rig.{name}.t", src, 3)
        poses[name] = pose_or_error(R, t, f"cam_from_rig.{name}", src)
        if name in sig_d:
            s = sigma_from_mapping(sig_d[name], cam.param_names + POSE_SIGMA_NAMES, src,
                                          f"sigma.{name}")
            std[name] = s
    extra = [str(n) for n in list(poses_d) + list(sig_d) if n not in cameras]
    if extra:
        raise FormatError(f"{src}: cam_from_rig/sigma name cameras not in cameras: "
                          f"{', '.join(sorted(set(extra)))}")
    rig = make_rig(cameras, poses, src)
    per = d.get("per_camera_rms")
    if per is not None:
        if not isinstance(per, dict) or any(k not in cameras for k in per):
            raise FormatError(f"{src}: per_camera_rms must map camera names to values")
        per = {k: float(as_float(v, f"per_camera_rms.{k}", src, 1)[0]) for k, v in per.items()}
    n_frames = d.get("n_frames")
    return RigFile(
        rig=rig,
        format=fmt,
        std=std or None,
        rms=optional_float(d, "rms", src),
        per_camera_rms=per,
        n_frames=None if n_frames is None else as_int(n_frames, "n_frames", src),
        target=optional_str(d, "target", src),
        rectification=_native_rectification(d.get("rectification"), rig, src),
        overlaps=_native_overlaps(d.get("overlaps"), rig, src),
        camcal_version=optional_str(d, "camcal_version", src),
        date=optional_str(d, "date", src),
        calibration=_native_calibration(d.get("calibration"), src),
    )


def _native_calibration(c, src: str) -> dict | None:
    if c is None:
        return None
    if not isinstance(c, dict):
        raise FormatError(f"{src}: calibration must be a mapping, got {type(c).__name__}")
    return c


def _native_rectification(r, rig: Rig, src: str) -> RigRectification | None:
    if r is None:
        return None
    if not isinstance(r, dict):
        raise FormatError(f"{src}: rectification must be a mapping (cameras, R1, R2, P1, P2, Q)")
    names = need(r, "cameras", src, "rectification.")
    if not (isinstance(names, list) and len(names) == 2 and all(n in rig.names for n in names)):
        raise FormatError(f"{src}: rectification.cameras must be two of the rig's cameras")
    shapes = {"R1": (3, 3), "R2": (3, 3), "P1": (3, 4), "P2": (3, 4), "Q": (4, 4)}
    arr = {}
    for k, (m, n) in shapes.items():
        if k == "Q" and "Q" not in r:
            arr[k] = None
            continue
        arr[k] = rows(need(r, k, src, "rectification."), m, n, f"rectification.{k}", src)
    return RigRectification(tuple(names), **arr)


def _native_overlaps(o, rig: Rig, src: str):
    if o is None:
        return None
    if not isinstance(o, dict) or any(k not in rig.names for k in o):
        raise FormatError(f"{src}: overlaps must map camera names to lists of camera names")
    out = {}
    for k, v in o.items():
        if not isinstance(v, list) or any(not isinstance(m, str) or m not in rig.names
                                          for m in v):
            raise FormatError(f"{src}: overlaps.{k} must be a list of the rig's camera names")
        out[k] = tuple(v)
    return out
