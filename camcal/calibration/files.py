"""A calibration result from files: what ``camcal report`` reads.

:func:`read_result` turns the files a calibration left behind into the one result type,
:class:`~camcal.calibration.result.RigResult` (a single camera is the rig of one), with the
detections that give the image names and thumbnails; :func:`load_result` hands it to the report
(:func:`camcal.report.from_result`), which only reads results. What is read:

- the JSON of ``camcal calibrate --json`` (one camera or ``--camera ...``): its ``result``
  (``RigResult.to_dict``) is read back exactly; an older JSON that has only ``details`` (one
  camera) or ``rig_file`` (a rig) is rebuilt from them;
- a native rig file and each camera's corners file: every corner re-projected through the saved
  rig and the frame poses it records, ``cam_from_rig[c] @ rig_from_board[f]``;
- a camera file and the corners file of the calibration: re-projected through the view poses a
  native file records (``calibration.board_poses``); a file without them (older, or a foreign
  format) has each view's pose estimated with every intrinsic held at the file's value.

Re-projecting through saved poses gives the calibration's own residuals with nothing solved
again; only a camera file without poses needs the pose-only refinement (:func:`camcal.calibrate`
with ``fix`` = every intrinsic), and the page says so.
"""

from __future__ import annotations

import os
import warnings
from collections.abc import Mapping
from dataclasses import field, replace
from pathlib import Path

import numpy as np

from camcal._dataclass import dataclass
from camcal.calibration.result import CameraResult, RigResult
from camcal.calibration.views import Outlier, Views
from camcal.camera import Camera
from camcal.detection import Detection, load_corners
from camcal.errors import FormatError, InputError
from camcal.geometry.pose import Pose
from camcal.rig import Rig

__all__ = ["ReadResult", "load_result", "read_result"]

_NAN = float("nan")
_POSE = ("rx", "ry", "rz", "tx", "ty", "tz")
_NO_CORNERS = "no corners file was found (pass --corners FILE, the corners file of the calibration)"


@dataclass
class ReadResult:
    """What :func:`read_result` found.

    Attributes
    ----------
    result : RigResult
    corners : dict name -> list of Detection or None, one per frame
        The detections behind each camera's views, where known.
    folders : dict name -> Path
        Where that camera's image paths are looked for when they do not exist as written.
    missing : dict name -> str
        Why a camera has no residual sections.
    notes : list of str
        What the report leaves out and why.
    inputs : list of str
        The files read.
    command, target, camcal_version : str or None
        As the files record them.
    selection : dict or None
        A video's view selection as the JSON records it (the report's "kept frames").
    """

    result: RigResult
    corners: dict = field(default_factory=dict)
    folders: dict = field(default_factory=dict)
    missing: dict = field(default_factory=dict)
    notes: list = field(default_factory=list)
    inputs: list = field(default_factory=list)
    command: str | None = None
    target: str | None = None
    camcal_version: str | None = None
    selection: dict | None = None


def load_result(path, corners=None, images=None, command: str | None = None):
    """The report's records (:class:`camcal.report.ReportData`) from files.

    Parameters
    ----------
    path : path
        The JSON ``camcal calibrate --json`` prints (saved to a file), a camera file (native, or
        any format :func:`camcal.load_camera` reads) or a native rig file.
    corners : path, optional
        The corners file of the calibration. Default: the one the JSON names
        (``corners_file``), else ``corners.json`` beside ``path`` when its target and image size
        match. For a rig: a mapping camera name -> corners file, or ``"NAME=FILE"`` strings;
        default: the corners files the rig file names (``camcal calibrate --camera ...``
        records them).
    images : list of paths (for a rig a dict name -> list), optional
    command : str, optional

    Returns
    -------
    ReportData
        Its ``notes`` say what is missing and why.

    Raises
    ------
    InputError, FormatError
        A missing or unreadable file, corners that do not match.
    """
    from camcal.report.data import from_result, image_paths

    rd = read_result(path, corners)
    data = from_result(rd.result, corners=rd.corners or None, images=images,
                       command=command or rd.command)
    given = images if isinstance(images, Mapping) else {} if images is None else None
    for cd in data.cameras:
        if given is not None and cd.name not in given and cd.name in rd.folders:
            cd.images = image_paths(cd.sources, rd.folders[cd.name])
        if cd.name in rd.missing:
            cd.missing_why = rd.missing[cd.name]
    data.notes = rd.notes + data.notes
    data.inputs = rd.inputs
    data.target = data.target or rd.target
    data.result_version = rd.camcal_version
    data.selection = data.selection or rd.selection
    return data


def read_result(path, corners=None) -> ReadResult:
    """The result files hold (see the module and :func:`load_result`).

    Raises
    ------
    InputError
        A missing file, corners that do not match the calibration.
    FormatError
        An unreadable or malformed file (the message names it and the field).
    """
    path = Path(path)
    d = _read_mapping(path)
    rd = _read(path, d, corners)
    if isinstance(d.get("selection"), dict):  # a video's, in camcal calibrate --json
        rd.selection = d["selection"]
    return rd


def _read(path: Path, d: dict, corners) -> ReadResult:
    if isinstance(d.get("result"), dict):
        return _from_json(path, d, corners)
    if isinstance(d.get("camera"), dict) and "views" in d:
        return _from_old_json(path, d, corners)
    if "cameras" in d and "rig_file" in d:
        from camcal.io import native

        rf = native.rig_from_mapping(d["rig_file"], f"{path}: rig_file", "json")
        return _from_rig_file(path, replace(rf, source=(path,)), corners, d)
    if "cameras" in d and "frames" in d and "cam_from_rig" not in d:
        raise FormatError(f"{path}: this rig JSON (camcal calibrate --camera ... --json) holds "
                          "no result (an older camcal wrote it); report on the rig file "
                          "(-o rig.yaml) instead")
    if "cameras" in d and "parameters" not in d:
        from camcal.io.rig import load_rig_file

        return _from_rig_file(path, load_rig_file(path), corners, d)
    from camcal.io import load_camera_file

    return _from_camera_file(path, load_camera_file(path), corners)


def _read_mapping(path: Path) -> dict:
    """The file's top-level mapping (JSON or YAML); empty for a text format that is not one
    (COLMAP, OCamCalib: the camera readers know them)."""
    from camcal.io.fields import load_json, load_yaml

    if not path.exists():
        raise InputError(f"result file {path} does not exist; check the path")
    if path.is_dir():
        raise InputError(f"{path} is a folder; give a camera file or the JSON of "
                         "camcal calibrate --json")
    try:
        text = path.read_text(encoding="utf-8")
    except (UnicodeDecodeError, OSError) as exc:
        raise FormatError(f"{path}: cannot read it as text ({exc})") from None
    if text.lstrip().startswith("{"):
        return load_json(text, str(path))
    try:
        return load_yaml(text, str(path))
    except FormatError:
        return {}


# --- building results -----------------------------------------------------------------------
def _camera_part(name: str, camera: Camera, per_view: dict, stats: dict) -> CameraResult:
    """A camera's result from what the files give: ``per_view`` (residuals, per_view_rms,
    outliers, views) and ``stats`` (std, covariance, ... as :class:`CameraResult` names
    them); what they do not give is empty."""
    empty = np.zeros((0, 0))
    fields = {"rms": _NAN, "per_view_rms": np.zeros(0), "residuals": [], "outliers": [],
              "covariance": empty, "covariance_names": (), "std": {}, "covariance_views": empty,
              "std_views": {}, "fixed": ()}
    return CameraResult(name=name, camera=camera, **{**fields, **per_view, **stats})


def _rig_result(rig: Rig, rig_from_board: list, parts: dict, top: dict) -> RigResult:
    """The rig's result around its cameras' parts; ``top`` as :class:`RigResult` names it."""
    F = len(rig_from_board)
    pfr = np.full((F, len(parts)), np.nan)
    for c, cr in enumerate(parts.values()):
        if cr.per_view_rms.size == F:
            pfr[:, c] = cr.per_view_rms
    empty = np.zeros((0, 0))
    fields = {"rms": _NAN, "per_frame_rms": pfr, "covariance": empty, "covariance_names": (),
              "covariance_views": empty, "sigma": _NAN, "dof": 0, "status": "", "message": "",
              "iterations": 0, "cost": _NAN}
    return RigResult(rig=rig, rig_from_board=list(rig_from_board), camera_results=parts,
                     **{**fields, **top})


def _reprojected(camera: Camera, poses: list, dets: list, outliers: list) -> dict:
    """Per frame, each corner projected through ``poses[f]`` (``cam_from_board``; None: the
    frame was not used) minus the observed pixel (None where ``dets[f]`` is None: not seen;
    NaN in a dropped view), and the RMS over the corners the calibration kept."""
    whole = {o.view for o in outliers if o.index is None}
    rejected: dict = {}
    for o in outliers:
        if o.index is not None:
            rejected.setdefault(o.view, []).append(o.index)
    residuals, rms, obj, img = [], np.full(len(dets), np.nan), [], []
    for f, (p, d) in enumerate(zip(poses, dets, strict=True)):
        X = None if d is None else np.asarray(d.object_points, float).reshape(-1, 3)
        u = None if d is None else np.asarray(d.pixels, float).reshape(-1, 2)
        obj.append(X)
        img.append(u)
        if d is None:
            residuals.append(None)
        elif p is None or f in whole:
            residuals.append(np.full(u.shape, np.nan))
        else:
            r = camera.project(X, p) - u
            residuals.append(r)
            keep = np.ones(r.shape[0], bool)
            keep[[i for i in rejected.get(f, ()) if i < r.shape[0]]] = False
            k = r[keep & np.all(np.isfinite(r), axis=1)]
            if k.size:
                rms[f] = float(np.sqrt(np.mean(np.sum(k**2, axis=1))))
    return {"residuals": residuals, "per_view_rms": rms, "outliers": list(outliers),
            "views": Views(obj, img, camera.image_size)}


def _outliers(entries) -> list[Outlier]:
    return [Outlier(v, i, why) for v, i, why in entries]


def _sigmas(d, names) -> dict:
    return {k: float(v) for k, v in (d or {}).items() if k in names and v is not None}


def _covariance(cov, prefix: str = "", names=None) -> dict:
    """``covariance`` and ``covariance_names`` of a file's ``{names, matrix}``: the rows named
    ``prefix + name`` with ``name`` in ``names`` (all rows when ``names`` is None)."""
    if not isinstance(cov, Mapping) or not cov.get("names") or cov.get("matrix") is None:
        return {}
    rows = [str(n) for n in cov["names"]]
    m = np.asarray(cov["matrix"], dtype=float)
    if m.shape != (len(rows), len(rows)):
        return {}
    keep = [i for i, n in enumerate(rows) if n.startswith(prefix)
            and (names is None or n[len(prefix):] in names)]
    return {"covariance": m[np.ix_(keep, keep)],
            "covariance_names": tuple(rows[i][len(prefix):] for i in keep)}


# --- the JSON of camcal calibrate --json ----------------------------------------------------
def _from_json(path: Path, d: dict, corners) -> ReadResult:
    """``camcal calibrate --json``: the result it holds, read back exactly."""
    res = RigResult.from_dict(d["result"])
    names = list(res.rig.names)
    rd = ReadResult(res, inputs=[str(path)], command=_str(d.get("command")),
                    camcal_version=_str(d["result"].get("camcal_version")))
    rig_file = d.get("rig_file") if isinstance(d.get("rig_file"), dict) else None
    rd.target = _str((rig_file or d.get("camera") or {}).get("target"))

    sources = _json_sources(d, rig_file, names, len(res.rig_from_board))
    files = _corner_paths(corners, names, path)
    named = d.get("corners_file")
    if not files and len(names) == 1 and named and _near(path, named) is not None:
        files = {names[0]: _near(path, named)}
    if not files and rig_file is not None:
        files = {n: Path(c) for n, c in ((rig_file.get("calibration") or {}).get("corners")
                                         or {}).items() if n in names and Path(c).is_file()}
    for n in names:
        cr = res.camera_results[n]
        if n in files:  # a single camera's views are its found detections, in order
            rd.corners[n] = _aligned_file(files[n], sources.get(n) if len(names) > 1 else None,
                                          len(res.rig_from_board), n)
            rd.folders[n] = files[n].parent
            rd.inputs.append(str(files[n]))
        else:
            rd.corners[n] = _detections_of(cr, sources.get(n), _json_ids(d, n, names), rd.target)
            rd.folders[n] = path.parent
    return rd


def _str(x) -> str | None:
    return None if x is None else str(x)


def _num(x) -> float:
    return _NAN if x is None else float(x)


def _near(path: Path, name) -> Path | None:
    """A file a result names: as written (relative to the working folder), else beside it."""
    c = Path(str(name))
    for p in (c, path.parent / c):
        if p.is_file():
            return p
    return None


def _json_sources(d: dict, rig_file: dict | None, names: list, n_frames: int) -> dict:
    """Camera name -> the image of each frame, as the JSON names them."""
    if rig_file is not None:
        frames = (rig_file.get("calibration") or {}).get("frames") or []
        if len(frames) == n_frames:
            return {n: [(f.get("sources") or {}).get(n) for f in frames] for n in names}
        return {}
    views = d.get("views") or []
    if len(names) == 1 and len(views) == n_frames:
        return {names[0]: [v.get("source") for v in views]}
    return {}


def _json_ids(d: dict, name: str, names: list) -> list | None:
    """The target point ids of each view the JSON's ``details`` hold (one camera)."""
    det = d.get("details") or {}
    if len(names) > 1:
        det = (det.get("cameras") or {}).get(name) or {}
    vd = det.get("view_details") or []
    return [v.get("ids") for v in vd] if vd else None


def _detections_of(cr: CameraResult, sources, ids, target) -> list | None:
    """The result's own views as detections (its pixels and board points, the images and ids
    the JSON names), one per frame."""
    views = cr.views
    if views is None:
        return None
    out = []
    for f, (X, u) in enumerate(zip(views.object_points, views.image_points, strict=True)):
        if u is None:
            out.append(None)
            continue
        src = sources[f] if sources is not None and f < len(sources) and sources[f] else f
        i = ids[f] if ids is not None and f < len(ids) and ids[f] is not None else None
        i = np.arange(len(u)) if i is None or len(i) != len(u) else np.asarray(i, int)
        out.append(Detection(src, cr.camera.image_size, ids=i, pixels=u, object_points=X,
                             ok=True, target=target or ""))
    return out


# --- older JSON: one camera's details -------------------------------------------------------
def _from_old_json(path: Path, d: dict, corners) -> ReadResult:
    """``camcal calibrate --json`` of an older camcal: the camera and its ``details``."""
    from camcal.io import native

    cf = native.from_mapping(d["camera"], str(path))
    details = d.get("details") or (d if "view_details" in d else None)
    if details is None:
        return _from_camera_file(path, cf, corners, d)
    cam = _with_size(cf.camera, path)
    vd = details.get("view_details") or []
    poses = [_pose_of(v.get("cam_from_board")) for v in vd]
    outliers = []
    for i, v in enumerate(vd):
        outliers += [Outlier(i, int(rj["index"]), str(rj.get("reason", "")))
                     for rj in v.get("rejected") or ()]
        if v.get("dropped"):
            outliers.append(Outlier(i, None, str(v["dropped"])))
    dets = [_detection_of(v, i, cam, cf.target) for i, v in enumerate(vd)]
    per_view = {"outliers": outliers,
                "per_view_rms": np.array([_NAN if v.get("rms") is None else v["rms"]
                                          for v in vd], float)}
    if all(x is not None for x in dets):
        per_view["residuals"] = [_nan_rows(v.get("residuals"), x.pixels.shape)
                                 for v, x in zip(vd, dets, strict=True)]
    cov = details.get("covariance") or {}
    stats = {"std": dict(details.get("std") or cf.std or {}),
             "std_views": dict(details.get("std_views") or {}),
             "fixed": tuple(details.get("fixed") or d.get("fixed") or ()),
             "rms": _num(d.get("rms")),
             **_covariance(cov)}
    covv = _covariance(details.get("covariance_views"))
    if covv:
        stats["covariance_views"] = covv["covariance"]
    noise = details.get("noise") or {}
    top = {"sigma": _num(noise.get("sigma")),
           "dof": int(noise.get("dof") or 0), "status": str(d.get("status") or ""),
           "warnings": [str(w) for w in d.get("warnings") or ()], "rms": stats["rms"]}
    part = _camera_part("camera", cam, per_view, stats)
    res = _rig_result(Rig({"camera": cam}), poses, {"camera": part}, top)
    rd = ReadResult(res, inputs=[str(path)], command=_str(d.get("command")),
                    target=cf.target, camcal_version=cf.camcal_version)
    rd.folders["camera"] = path.parent
    rd.corners["camera"] = dets if per_view.get("residuals") else None
    return rd


def _with_size(cam: Camera, path: Path) -> Camera:
    if cam.image_size is None:
        raise FormatError(f"{path}: the camera has no image_size; a report needs it")
    return cam


def _pose_of(d) -> Pose | None:
    if not d:
        return None
    return Pose.from_rvec(np.asarray(d["rvec"], float), np.asarray(d["t"], float))


def _detection_of(v: dict, i: int, cam: Camera, target) -> Detection | None:
    """A view of older details as a detection (pixels and ids; no board points)."""
    if v.get("pixels") is None:
        return None
    px = np.asarray(v["pixels"], float).reshape(-1, 2)
    ids = np.asarray(v.get("ids") or range(px.shape[0]), int)
    return Detection(v.get("source") or i, cam.image_size, ids=ids, pixels=px, ok=True,
                     target=target or "")


def _nan_rows(rows, shape) -> np.ndarray:
    if rows is None:
        return np.full(shape, np.nan)
    return np.asarray([[np.nan if c is None else c for c in row] for row in rows],
                      float).reshape(shape)


# --- camera files ---------------------------------------------------------------------------
def _camera_corners(path: Path, cf, corners, d: dict | None, rd: ReadResult) -> list | None:
    """The found detections of the camera's corners file: the one given, the one the JSON
    names, else ``corners.json`` beside the file when it matches the camera."""
    cam = cf.camera
    if corners is not None and not isinstance(corners, str | os.PathLike):
        raise InputError(f"{path.name} holds one camera: give one corners file (--corners FILE)")
    if corners is not None:
        cpath = Path(corners)
        if not cpath.exists():
            raise InputError(f"corners file {cpath} does not exist; check the path")
    elif d is not None and d.get("corners_file"):
        cpath = _near(path, d["corners_file"])
        if cpath is None:
            rd.notes.append(f"the corners file {d['corners_file']} named in {path.name} is gone")
    else:
        cpath = path.parent / "corners.json"
        cpath = cpath if cpath.exists() else None
    if cpath is None:
        return None
    try:
        dets = load_corners(cpath)
    except FormatError as exc:
        if corners is not None:
            raise
        rd.notes.append(f"{cpath.name} beside the result is not usable: {exc}")
        return None
    found = [x for x in dets if x.ok]
    if corners is None and not (
            (cf.target is None or not found or found[0].target == cf.target)
            and all(tuple(x.image_size) == tuple(cam.image_size) for x in found)):
        rd.notes.append(f"{cpath} does not match the camera (target or image size); not used "
                        "- pass --corners")
        return None
    if not found:
        raise InputError(f"{cpath}: no detection with a target; nothing to report on")
    rd.inputs.append(str(cpath))
    rd.folders["camera"] = cpath.parent
    return found


def _camera_stats(cf) -> tuple[dict, dict]:
    """What a camera file says of the calibration: ``(camera stats, rig-level fields)``."""
    cal = cf.calibration or {}
    names = cf.camera.param_names
    stats = {"std": dict(cf.std or {}), "std_views": _sigmas(cal.get("sigma_view_robust"), names),
             "fixed": tuple(str(n) for n in cal.get("fixed") or ()),
             "rms": _NAN if cf.rms is None else float(cf.rms),
             "rms_all": _num(cal.get("rms_all")),
             "model_error": [str(w) for w in cal.get("model_error") or ()],
             **_covariance(cal.get("covariance"))}
    top = {"sigma": _num(cal.get("noise_sigma")), "dof": int(cal.get("dof") or 0),
           "rms": stats["rms"],
           "warnings": [str(w) for w in cal.get("warnings") or ()],
           "model_error": list(stats["model_error"])}
    return stats, top


def _from_camera_file(path: Path, cf, corners, d: dict | None = None) -> ReadResult:
    """A camera file (and its corners): re-projected through the poses it records, else
    through poses estimated with the intrinsics held."""
    from camcal.io import native

    cam = _with_size(cf.camera, path)
    rd = ReadResult(None, inputs=[str(path)], target=cf.target,
                    camcal_version=cf.camcal_version,
                    command=None if d is None else _str(d.get("command")))
    stats, top = _camera_stats(cf)
    if d is not None:
        top["warnings"] = [str(w) for w in d.get("warnings") or ()]
        top["status"] = str(d.get("status") or "")
    found = _camera_corners(path, cf, corners, d, rd)
    poses = native.board_poses(cf) if cf.format in ("native", "json") else None
    if found is None:
        rd.missing["camera"] = _NO_CORNERS
        rd.notes.append(f"no residual, per-view, coverage or pose sections: {_NO_CORNERS}")
        rd.result = _rig_result(Rig({"camera": cam}), [], {"camera": _camera_part(
            "camera", cam, {}, stats)}, top)
        return rd
    if poses is not None and len(poses) != len(found):
        rd.notes.append(f"{path.name} records {len(poses)} view poses but the corners have "
                        f"{len(found)} views with a target; the poses were estimated again")
        poses = None
    if poses is not None:
        outl = _outliers(native.calibration_outliers(
            (cf.calibration or {}).get("outliers"), str(path), "calibration.outliers", "view"))
        per_view = _reprojected(cam, poses, found, outl)
    else:
        per_view, poses, sigma = _estimated(cam, found)
        top["sigma"] = top["sigma"] if np.isfinite(top["sigma"]) else sigma
        rd.notes.append(f"per-view poses and residuals recomputed from the corners with the "
                        f"intrinsics held at the file's values ({path.name} does not store the "
                        "poses)")
    rd.result = _rig_result(Rig({"camera": cam}), poses,
                            {"camera": _camera_part("camera", cam, per_view, stats)}, top)
    rd.corners["camera"] = found
    return rd


def _estimated(camera: Camera, found: list) -> tuple[dict, list, float]:
    """Each view's pose with every intrinsic held at ``camera``'s (the closed-form pose, then
    the solver over the poses alone, with the calibration's outlier stage): its residuals,
    poses and noise estimate."""
    from camcal.calibration.driver import calibrate

    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        res = calibrate([x.object_points for x in found], [x.pixels for x in found],
                        camera.image_size, model=camera.model, fix=camera.param_names,
                        initial_camera=camera, stages=False)
    per_view = {"residuals": list(res.residuals), "per_view_rms": res.per_view_rms,
                "outliers": list(res.outliers), "views": res.views}
    return per_view, list(res.cam_from_board), float(res.sigma)


# --- rig files ------------------------------------------------------------------------------
def _corner_paths(corners, names: list, path: Path) -> dict:
    """``--corners``: one camera's file, a mapping name -> path, or ``NAME=FILE`` strings."""
    if corners is None:
        return {}
    if isinstance(corners, Mapping):
        items = [(str(k), str(v)) for k, v in corners.items()]
    else:
        given = [corners] if isinstance(corners, str | os.PathLike) else list(corners)
        items = []
        for c in given:
            name, sep, file = str(c).partition("=")
            if not sep:
                if len(names) == 1 and len(given) == 1:
                    items.append((names[0], str(c)))
                    continue
                raise InputError(f"corners {c!r}: for a rig give each camera's corners file as "
                                 f"NAME=FILE (cameras: {', '.join(names)})")
            items.append((name.strip(), file.strip()))
    out = {}
    for name, file in items:
        if name not in names:
            raise InputError(f"corners names camera {name!r}; the cameras of {path.name} are "
                             f"{', '.join(names)}")
        p = Path(file)
        if not p.exists():
            raise InputError(f"corners file {p} of camera {name} does not exist; check the path")
        out[name] = p
    return out


def _aligned_file(cpath: Path, sources, n_frames: int, name: str) -> list:
    """Camera ``name``'s detections of ``cpath`` one per frame; InputError where they cannot
    be matched."""
    al, why = _align(load_corners(cpath), sources, n_frames, cpath)
    if al is None:
        raise InputError(f"camera {name}: {why}")
    return al


def _align(dets, sources, n_frames: int, cpath: Path) -> tuple[list | None, str]:
    """Detections aligned with the frames: by the image each frame names (``sources``), else
    by position when the file has exactly one entry per frame, else its found ones in order
    (a single camera calibrated from them). Returns ``(list per frame or None, why not)``."""
    from camcal.io.native import source_text

    if sources is not None and any(s is not None for s in sources):
        table: dict = {}
        for x in dets:
            if x.ok:
                table.setdefault(source_text(x), x)
        missing = [s for s in sources if s is not None and s not in table]
        if missing:
            return None, (f"{cpath.name} does not hold {len(missing)} of the images the "
                          f"calibration was made from (e.g. {missing[0]}); give the corners "
                          "file of the calibration")
        return [None if s is None else table[s] for s in sources], ""
    if len(dets) == n_frames:
        return [x if x.ok else None for x in dets], ""
    found = [x for x in dets if x.ok]
    if len(found) == n_frames:
        return found, ""
    return None, (f"{cpath.name} has {len(dets)} detections and the calibration names no images "
                  f"for its {n_frames} frames, so they cannot be matched")


def _rig_corner_files(path: Path, rf, corners, rd: ReadResult) -> dict:
    """Each camera's corners file: given, else the one the rig file names; why not in
    ``rd.missing``."""
    names = list(rf.rig.names)
    given = _corner_paths(corners, names, path)
    named = (rf.calibration or {}).get("corners") or {}
    if not isinstance(named, Mapping):
        raise FormatError(f"{path}: calibration.corners must map camera names to files")
    out = {}
    for n in names:
        if n in given:
            out[n] = given[n]
        elif named.get(n):
            c = Path(str(named[n]))
            c = c if c.is_absolute() else path.parent / c
            if c.exists():
                out[n] = c
            else:
                rd.missing[n] = f"its corners file {named[n]} (named in {path.name}) is gone"
        else:
            rd.missing[n] = (f"{path.name} names no corners file for it (pass --corners "
                             f"{n}=FILE, the corners file it was calibrated from)")
    return out


def _rig_stats(rf, name: str, cal: dict) -> dict:
    cam = rf.rig.camera(name)
    std = (rf.std or {}).get(name) or {}
    sv = (cal.get("sigma_view_robust") or {}).get(name) or {}
    return {"std": _sigmas(std, cam.param_names), "std_views": _sigmas(sv, cam.param_names),
            "extrinsics_std": _sigmas(std, _POSE), "extrinsics_std_views": _sigmas(sv, _POSE),
            "fixed": tuple((cal.get("fixed") or {}).get(name) or ()),
            "rms": _num((rf.per_camera_rms or {}).get(name)),
            **_covariance(cal.get("covariance"), name + ".", cam.param_names)}


def _from_rig_file(path: Path, rf, corners, d: dict) -> ReadResult:
    """A rig file: the cameras and extrinsics it holds; with the frame poses it records and
    each camera's corners file, every corner re-projected through the saved rig."""
    from camcal.io import native

    rig, names = rf.rig, list(rf.rig.names)
    cal = rf.calibration or {}
    rd = ReadResult(None, inputs=[str(path)], target=rf.target,
                    camcal_version=rf.camcal_version, command=_str(d.get("command")))
    poses, sources = native.rig_frames(rf)
    files = _rig_corner_files(path, rf, corners, rd) if poses else {}
    if not poses:
        rd.missing = dict.fromkeys(names, (
            f"{path.name} does not store the frame poses (it was written by an older camcal, "
            "from a bare rig, or converted from another format); calibrate again with this "
            "camcal to get a rig file the report can rebuild"))
    raw = cal.get("outliers") or {}
    if not isinstance(raw, Mapping):
        raise FormatError(f"{path}: calibration.outliers must map camera names to lists")
    parts = {}
    for n in names:
        outl = _outliers(native.calibration_outliers(
            raw.get(n), str(path), f"calibration.outliers.{n}", "frame"))
        per_view = {}
        if n in files:
            al, why = _align(load_corners(files[n]), None if sources is None else
                             [s.get(n) for s in sources], len(poses), files[n])
            if al is None:
                rd.missing[n] = why
            else:
                cam_poses = [None if p is None else rig.cam_from_rig[n] @ p for p in poses]
                per_view = _reprojected(rig.camera(n), cam_poses, al, outl)
                rd.corners[n], rd.folders[n] = al, files[n].parent
                rd.inputs.append(str(files[n]))
        parts[n] = _camera_part(n, rig.camera(n), per_view, _rig_stats(rf, n, cal))
    if rd.missing:
        rd.notes.append("no residual, per-view, coverage or pose sections for "
                        + "; ".join(f"{n}: {w}" for n, w in rd.missing.items()))
    top = {"rms": _num(rf.rms),
           "sigma": _num(cal.get("noise_sigma")), "dof": int(cal.get("dof") or 0),
           "status": str(d.get("status") or ""),
           "warnings": [str(w) for w in cal.get("warnings") or ()],
           **_covariance(cal.get("covariance"))}
    rd.result = _rig_result(rig, poses, parts, top)
    return rd

