"""What a report is made of: one camera's (or a rig's) calibration as plain arrays.

A report is written from a calibration result (``camcal.calibrate``'s ``CalibrationResult``,
``camcal.calibrate_rig``'s ``RigResult``) or from files (a camera file with its corners file, or
the JSON of ``camcal calibrate --json``). This module turns each of them into the same small
records, :class:`CameraData` per camera and one :class:`ReportData`, so that metrics, plots and
the page never care where the numbers came from. Results are read by duck typing: attributes a
result does not have yet (``std_views``, ``projection_uncertainty``, ``valid_region``, ...)
simply leave their section out, and the page says so.

:func:`json_details` is the inverse direction: the machine-readable content the report's
appendix and ``camcal calibrate --json`` share (per-view poses, per-corner residuals, covariance,
noise estimate). :func:`load_result` reads it back.
"""

from __future__ import annotations

import json
import os
from collections.abc import Mapping
from dataclasses import field
from pathlib import Path

import numpy as np

from camcal._dataclass import dataclass
from camcal.camera import Camera
from camcal.errors import FormatError, InputError
from camcal.geometry.pose import Pose
from camcal.report.metrics import NOT_SEEN

__all__ = [
    "CameraData",
    "ReportData",
    "from_result",
    "json_details",
    "load_result",
    "DETAILS_VERSION",
]

#: Version of the layout :func:`json_details` writes (key ``details_version``).
DETAILS_VERSION = 1


@dataclass
class CameraData:
    """One camera's calibration, flattened for the report.

    Attributes
    ----------
    name : str or None
        Camera name in a rig; None for a single camera.
    camera : Camera
    std, std_views : dict name -> one sigma (``std_views`` None until the result has it)
    profile_interval : dict name -> (low, high) or None
        The profile-likelihood +-2 sigma intervals (``calibrate(..., profile=True)``); NaN: a
        side the data do not bound; None when not computed.
    covariance, covariance_views : (F, F) arrays or None, over ``covariance_names``
    fixed : tuple of str
    sigma : float or None
        Noise per pixel coordinate estimated by the calibration, pixels.
    dof : int or None
    rms : float or None
        Over the corners the calibration kept, pixels.
    sources : list of str or None, one per view
    per_view_rms : (V,) array, NaN for dropped views
    poses : list of Pose or None, one per view (``cam_from_board``)
    drop_reasons : dict view -> reason
    rejected : list of (view, corner index, reason)
    has_residuals : bool
        Whether per-corner residuals and pixels are known (the residual sections need them).
    missing_why : str
        Why they are not (shown at the top of the page).
    view, corner : (M,) int arrays
        View and corner index (within the view) of every corner.
    ids : (M,) int array
        Target point id of every corner (the corner index when unknown).
    uv : (M, 2) array
        Observed pixels.
    r : (M, 2) array
        Residuals, projected minus observed, pixels (NaN in dropped views).
    kept : (M,) bool
        Used by the final fit (view kept and corner not rejected).
    object_points : list of (n_i, 3) arrays or None
    images : list (path, array or None), one per view
    """

    name: str | None
    camera: Camera
    std: dict = field(default_factory=dict)
    std_views: dict | None = None
    profile_interval: dict | None = None
    covariance: np.ndarray | None = None
    covariance_views: np.ndarray | None = None
    covariance_names: tuple = ()
    fixed: tuple = ()
    sigma: float | None = None
    dof: int | None = None
    rms: float | None = None
    sources: list = field(default_factory=list)
    per_view_rms: np.ndarray = field(default_factory=lambda: np.zeros(0))
    poses: list = field(default_factory=list)
    drop_reasons: dict = field(default_factory=dict)
    rejected: list = field(default_factory=list)
    has_residuals: bool = False
    missing_why: str = ""
    view: np.ndarray = field(default_factory=lambda: np.zeros(0, int))
    corner: np.ndarray = field(default_factory=lambda: np.zeros(0, int))
    ids: np.ndarray = field(default_factory=lambda: np.zeros(0, int))
    uv: np.ndarray = field(default_factory=lambda: np.zeros((0, 2)))
    r: np.ndarray = field(default_factory=lambda: np.zeros((0, 2)))
    kept: np.ndarray = field(default_factory=lambda: np.zeros(0, bool))
    object_points: list | None = None
    images: list = field(default_factory=list)
    projection_uncertainty: object = None
    valid_region: object = None
    valid_region_error: str = ""
    rms_all: float | None = None
    rejected_regions: str | None = None
    extrinsic_std: dict = field(default_factory=dict)

    @property
    def n_views(self) -> int:
        return len(self.poses)

    @property
    def used(self) -> np.ndarray:
        """(V,) bool: views the final fit used."""
        return np.array([p is not None for p in self.poses], dtype=bool)

    @property
    def label(self) -> str:
        return self.name or "camera"


@dataclass
class ReportData:
    """Everything the page shows.

    Attributes
    ----------
    cameras : list of CameraData
        One for a single camera; one per rig camera, in the rig's order.
    rig : camcal.Rig or None
    rig_from_board : list of Pose or None, one per frame (rigs)
    observations : (C, F) int array or None
        Corners seen by camera ``c`` in frame ``f`` (rigs).
    warnings : list of str
        Every warning of the calibration (and of reading its files).
    notes : list of str
        What the page leaves out and why (shown at the top).
    command : str or None
    version : str
        camcal version that wrote the report.
    result_version : str or None
        camcal version that made the calibration, where a file says.
    status : str or None
        How the optimiser ended.
    title : str
    inputs : list of str
        Files the report was made from.
    target : str or None
    """

    cameras: list
    rig: object = None
    rig_from_board: list | None = None
    observations: np.ndarray | None = None
    warnings: list = field(default_factory=list)
    notes: list = field(default_factory=list)
    command: str | None = None
    version: str = ""
    result_version: str | None = None
    status: str | None = None
    title: str = "camcal calibration report"
    inputs: list = field(default_factory=list)
    target: str | None = None

    @property
    def is_rig(self) -> bool:
        return self.rig is not None


def _version() -> str:
    import camcal

    return str(getattr(camcal, "__version__", "unknown"))


# --- from a result object -------------------------------------------------------------------
def _float_or_none(x) -> float | None:
    try:
        v = float(x)
    except (TypeError, ValueError):
        return None
    return v if np.isfinite(v) else None


def _std_dict(std, names) -> dict:
    if std is None:
        return {}
    if isinstance(std, Mapping):
        return {str(k): float(v) for k, v in std.items() if _float_or_none(v) is not None}
    arr = np.asarray(std, dtype=float).reshape(-1)
    if arr.size != len(names):
        return {}
    return {n: float(v) for n, v in zip(names, arr, strict=True) if np.isfinite(v)}


def _as_matrix(a) -> np.ndarray | None:
    if a is None:
        return None
    try:
        m = np.asarray(a, dtype=float)
    except (TypeError, ValueError):
        return None
    return m if m.ndim == 2 and m.shape[0] == m.shape[1] else None


def _source(d) -> str | None:
    src = getattr(d, "source", None)
    if src is None or isinstance(src, int | np.integer):
        return None if src is None else f"image {int(src)}"
    return str(src)


def _align_detections(dets, n_views: int, what: str) -> tuple[list | None, list[str]]:
    """Detections aligned with the result's views: the list itself, or its found ones (the
    CLI calibrates only the images where the target was found)."""
    if dets is None:
        return None, []
    dets = list(dets)
    if len(dets) == n_views:
        return dets, []
    found = [d for d in dets if getattr(d, "ok", True)]
    if len(found) == n_views:
        missed = [f"{_source(d) or '?'}: {getattr(d, 'reason', '') or 'target not found'}"
                  for d in dets if not getattr(d, "ok", True)]
        return found, missed
    raise InputError(
        f"{what} has {len(dets)} detections ({len(found)} found) but the result has "
        f"{n_views} views; give the corners the calibration was made from"
    )


def _corner_table(residuals: list, pixels: list | None, ids: list | None, poses: list,
                  rejected: set) -> dict:
    """Flat per-corner arrays from per-view lists (one concatenation, no per-corner loop)."""
    counts = np.array([np.asarray(r).reshape(-1, 2).shape[0] for r in residuals], dtype=int)
    V = len(residuals)
    view = np.repeat(np.arange(V), counts)
    starts = np.concatenate([[0], np.cumsum(counts)[:-1]]).astype(int)
    corner = np.arange(view.size) - np.repeat(starts, counts)
    r = (np.concatenate([np.asarray(x, float).reshape(-1, 2) for x in residuals])
         if V else np.zeros((0, 2)))
    uv = (np.concatenate([np.asarray(x, float).reshape(-1, 2) for x in pixels])
          if pixels is not None and V else np.full_like(r, np.nan))
    if ids is not None and V:
        idv = np.concatenate([np.asarray(x, int).reshape(-1) for x in ids])
    else:
        idv = corner.copy()
    used = np.array([p is not None for p in poses], dtype=bool)
    kept = used[view] & np.all(np.isfinite(r), axis=1) if V else np.zeros(0, bool)
    if rejected:
        rej = np.array(sorted(rejected), dtype=int).reshape(-1, 2)
        flat = starts[rej[:, 0]] + rej[:, 1]
        flat = flat[(rej[:, 1] < counts[rej[:, 0]])]
        kept[flat] = False
    return {"view": view, "corner": corner, "r": r, "uv": uv, "ids": idv, "kept": kept}


def _views_pixels(result, n_views: int):
    """Observed pixels and board points kept on the result, where it keeps them."""
    views = getattr(result, "views", None)
    img = getattr(views, "image_points", None) if views is not None else None
    obj = getattr(views, "object_points", None) if views is not None else None
    img = img if img is not None else getattr(result, "image_points", None)
    obj = obj if obj is not None else getattr(result, "object_points", None)
    if img is not None and len(img) != n_views:
        img = None
    if obj is not None and len(obj) != n_views:
        obj = None
    return img, obj


_NO_REASON = "dropped by the calibration (no reason recorded)"


def _camera_from_single(result, name, poses, residuals, per_view_rms, outliers, dets,
                        images, pixels=None, object_points=None, ids=None) -> tuple:
    cam = result.camera
    V = len(poses)
    sources: list = [None] * V
    notes: list[str] = []
    if dets is not None:
        sources = [_source(d) for d in dets]
        pixels = [np.asarray(d.pixels, float).reshape(-1, 2) for d in dets]
        ids = [np.asarray(d.ids, int).reshape(-1) for d in dets]
        object_points = [np.asarray(d.object_points, float).reshape(-1, 3) for d in dets]
    drop = {}
    rejected = []
    for o in outliers or ():
        v = getattr(o, "view", None)
        if v is None:
            continue
        idx = getattr(o, "index", None)
        reason = str(getattr(o, "reason", ""))
        if idx is None:
            drop[int(v)] = reason
        else:
            rejected.append((int(v), int(idx), reason))
    for i, p in enumerate(poses):
        if p is None and i not in drop:
            drop[i] = _NO_REASON
    cd = CameraData(name=name, camera=cam)
    cd.poses = list(poses)
    cd.sources = sources
    cd.per_view_rms = np.asarray(per_view_rms, float).reshape(-1) if per_view_rms is not None \
        else np.full(V, np.nan)
    cd.drop_reasons = drop
    cd.rejected = rejected
    cd.object_points = object_points
    cd.images = list(images) if images is not None else image_paths(sources)
    if residuals is not None and pixels is not None:
        pix = [np.asarray(p, float).reshape(-1, 2) for p in pixels]
        res = [np.asarray(r, float).reshape(-1, 2) if r is not None
               else np.full_like(p, np.nan) for r, p in zip(residuals, pix, strict=True)]
        bad = [i for i in range(V) if res[i].shape != pix[i].shape]
        if bad:
            raise InputError(
                f"the corners of view {bad[0]} ({pix[bad[0]].shape[0]} points) do not match the "
                f"result's residuals ({res[bad[0]].shape[0]}); give the corners the calibration "
                "was made from"
            )
        t = _corner_table(res, pix, ids, poses, {(v, i) for v, i, _ in rejected})
        cd.view, cd.corner, cd.r, cd.uv, cd.ids, cd.kept = (
            t["view"], t["corner"], t["r"], t["uv"], t["ids"], t["kept"])
        cd.has_residuals = True
    elif residuals is None:
        cd.missing_why = "the result has no per-corner residuals"
    else:
        cd.missing_why = ("the corners (observed pixels) are not known: pass corners= (the "
                          "detections or corners file the calibration was made from)")
    return cd, notes


def _fill_uncertainty(cd: CameraData, src, names) -> None:
    cd.std = _std_dict(getattr(src, "std", None), names)
    sv = getattr(src, "std_views", None)
    cd.std_views = _std_dict(sv, names) if sv else None  # {}: not computed
    pi = getattr(src, "profile_interval", None)
    if isinstance(pi, Mapping) and pi:
        cd.profile_interval = {str(n): tuple(np.nan if x is None else float(x) for x in lh)
                               for n, lh in pi.items()}
    cd.covariance = _as_matrix(getattr(src, "covariance", None))
    cd.covariance_views = _as_matrix(getattr(src, "covariance_views", None))
    cn = getattr(src, "covariance_names", None)
    if cn is None and cd.covariance is not None:
        free = [n for n in names if n in cd.std]
        cn = free if len(free) == cd.covariance.shape[0] else ()
    cd.covariance_names = tuple(cn or ())
    cd.fixed = tuple(getattr(src, "fixed", ()) or ())
    cd.sigma = _float_or_none(getattr(src, "sigma", None))
    dof = getattr(src, "dof", None)
    cd.dof = None if dof is None else int(dof)
    cd.rms = _float_or_none(getattr(src, "rms", None))
    pu = getattr(src, "projection_uncertainty", None)
    cd.projection_uncertainty = pu if callable(pu) else None
    vr = getattr(src, "valid_region", None)
    if callable(vr):  # a method of the result (camcal.validity.valid_region of its camera)
        try:
            vr = vr()
        except Exception as exc:  # noqa: BLE001 - the map still draws, the page says why
            cd.valid_region_error = f"{type(exc).__name__}: {exc}"
            vr = None
    elif vr is None:
        vr = _valid_region_of(cd)
    cd.valid_region = vr


def _valid_region_of(cd: CameraData):
    """``camcal.validity.valid_region`` of the camera, for results and files that do not carry
    one (rigs, camera files); None where this camcal has no such module."""
    try:
        from camcal.validity import valid_region
    except ImportError:
        return None
    try:
        return valid_region(cd.camera)
    except Exception as exc:  # noqa: BLE001 - the map still draws, the page says why
        cd.valid_region_error = f"{type(exc).__name__}: {exc}"
        return None


def data_warnings(result) -> list[str]:
    return [str(w) for w in getattr(result, "warnings", None) or ()]


def _outlier_warnings(cd: CameraData, have: list[str]) -> list[str]:
    """The outlier stage's findings, which ``calibrate`` issues as Python warnings but does not
    keep in ``result.warnings``: one line per dropped view and a count of rejected corners."""
    out = []
    pre = f"{cd.name}: " if cd.name else ""
    for i, why in sorted(cd.drop_reasons.items()):
        if why == NOT_SEEN:
            continue
        line = f"{pre}view {i} dropped: {why}"
        if not any(line in h or f"view {i} dropped" in h for h in have):
            out.append(line)
    if cd.rejected:
        views = sorted({v for v, _, _ in cd.rejected})
        out.append(f"{pre}{len(cd.rejected)} corner(s) rejected as outliers in "
                   f"{len(views)} view(s) ({', '.join(map(str, views[:12]))}"
                   + (", ..." if len(views) > 12 else "") + ")")
    return out


def _warnings_of(result) -> list[str]:
    out = []
    for w in list(getattr(result, "warnings", None) or ()) + list(
            getattr(result, "model_error", None) or ()):
        s = str(w)
        if s not in out:
            out.append(s)
    return out


def from_result(result, corners=None, images=None, command: str | None = None) -> ReportData:
    """The report's records from a calibration result.

    Parameters
    ----------
    result : CalibrationResult or RigResult (anything with their attributes)
    corners : list of Detection, path of a corners file, or (rigs) dict name -> either
        The detections the calibration was made from, aligned with the result's views (a list
        that also holds the images where the target was not found is aligned by its found
        ones). Without them the observed pixels come from the result itself where it keeps
        them (``result.views.image_points``); else the residual sections are left out.
    images : list of paths or arrays, optional
        One per view; by default the detections' ``source`` paths that exist.
    command : str, optional
        The command line that produced the calibration.

    Raises
    ------
    InputError
        Corners that do not match the result's views.
    """
    if _is_rig(result):
        return _from_rig(result, corners, images, command)
    poses = list(result.cam_from_board)
    V = len(poses)
    base = Path(corners).parent if isinstance(corners, str | os.PathLike) else None
    dets = _load_dets(corners)
    dets, missed = _align_detections(dets, V, "corners")
    pixels, obj = (None, None) if dets is not None else _views_pixels(result, V)
    cd, notes = _camera_from_single(
        result, None, poses, getattr(result, "residuals", None),
        getattr(result, "per_view_rms", None), getattr(result, "outliers", None), dets,
        images, pixels, obj, None if dets is not None else getattr(result, "ids_per_view", None))
    if base is not None and images is None:
        cd.images = image_paths(cd.sources, base)
    _fill_uncertainty(cd, result, result.camera.param_names)
    cd.rms_all = _float_or_none(getattr(result, "rms_all", None))
    rr = getattr(result, "rejected_regions", None)
    cd.rejected_regions = None if rr in (None, "", "none") else str(rr)
    data = ReportData(cameras=[cd], command=command, version=_version(),
                      status=getattr(result, "message", None) or getattr(result, "status", None))
    data.warnings = _warnings_of(result) + _outlier_warnings(cd, data_warnings(result))
    if missed:
        data.notes.append(f"{len(missed)} image(s) without a target were not used: "
                          + "; ".join(missed[:20]) + (" ..." if len(missed) > 20 else ""))
    if dets is not None:
        data.target = next((getattr(d, "target", None) for d in dets
                            if getattr(d, "target", None)), None)
    return data


def image_paths(sources, base: Path | None = None) -> list:
    """The image file of each source that exists: as given (relative to the working folder),
    else relative to ``base`` (the corners file's folder); None where neither exists."""
    out = []
    for s in sources:
        if s is None:
            out.append(None)
        elif os.path.isfile(s):
            out.append(s)
        elif base is not None and not os.path.isabs(s) and (Path(base) / s).is_file():
            out.append(str(Path(base) / s))
        else:
            out.append(None)
    return out


def _load_dets(corners):
    if corners is None:
        return None
    if isinstance(corners, str | os.PathLike):
        from camcal.detection import load_corners

        return load_corners(corners)
    return list(corners)


def _is_rig(result) -> bool:
    return hasattr(result, "rig_from_board") and hasattr(result, "cam_from_rig")


def _per_camera(value, name: str, k: int):
    """``value`` for camera ``name``: a mapping by name, or a sequence/array by camera index."""
    if value is None:
        return None
    if isinstance(value, Mapping):
        return value.get(name)
    return None if k >= len(value) else value[k]


def _from_rig(result, corners, images, command) -> ReportData:
    """Rig results: ``cameras``/``cam_from_rig`` by name, ``rig_from_board`` per frame,
    ``residuals`` by camera name (a list per frame, None where the camera did not see the
    board), ``per_frame_rms`` (F, C), ``std`` by camera name (a dict of that camera's
    parameters, or one flat dict with ``"name.param"`` keys), ``outliers`` with a ``camera``
    attribute."""
    rig = getattr(result, "rig", None)
    cams = dict(getattr(result, "cameras", None) or getattr(rig, "cameras", {}))
    names = list(getattr(rig, "names", None) or cams)
    cfr = dict(getattr(result, "cam_from_rig", None) or getattr(rig, "cam_from_rig", {}))
    rfb = list(result.rig_from_board)
    F = len(rfb)
    pfr = getattr(result, "per_frame_rms", None)
    pfr = None if pfr is None else np.asarray(pfr, float)
    all_res = getattr(result, "residuals", None)
    corners_by = corners if isinstance(corners, Mapping) else {}
    images_by = images if isinstance(images, Mapping) else {}
    raw_out = getattr(result, "outliers", None)
    outliers_by = raw_out if isinstance(raw_out, Mapping) else None
    outliers = [] if outliers_by is not None else list(raw_out or ())
    std_all = getattr(result, "std", None)
    data = ReportData(cameras=[], rig=rig, rig_from_board=rfb, command=command,
                      version=_version(),
                      status=getattr(result, "message", None) or getattr(result, "status", None))
    data.warnings = _warnings_of(result)
    obs = np.zeros((len(names), F), dtype=int)
    for k, n in enumerate(names):
        cam = cams[n]
        res_n = _per_camera(all_res, n, k)
        seen = [res_n is not None and k2 < len(res_n) and res_n[k2] is not None
                for k2 in range(F)]
        poses = [cfr[n] @ rfb[f] if (rfb[f] is not None and seen[f]) else None
                 for f in range(F)]
        dets = _load_dets(corners_by.get(n))
        if dets is not None and len(dets) != F:
            raise InputError(f"corners of camera {n!r} have {len(dets)} entries but the rig "
                             f"has {F} frames; give one entry per frame (None where unseen)")
        pix = ids = obj = None
        if dets is not None:
            pix = [np.zeros((0, 2)) if d is None or not getattr(d, "ok", True) else d.pixels
                   for d in dets]
            ids = [np.zeros(0, int) if d is None or not getattr(d, "ok", True) else d.ids
                   for d in dets]
            obj = [np.zeros((0, 3)) if d is None or not getattr(d, "ok", True)
                   else d.object_points for d in dets]
        resid = None
        if res_n is not None:
            resid = [np.zeros((0, 2)) if res_n[f] is None else np.asarray(res_n[f], float)
                     for f in range(F)]
            if pix is not None:
                resid = [r if r.shape[0] == np.asarray(p).reshape(-1, 2).shape[0]
                         else np.full((np.asarray(p).reshape(-1, 2).shape[0], 2), np.nan)
                         for r, p in zip(resid, pix, strict=True)]
            for f in range(F):
                obs[k, f] = resid[f].shape[0]
        rms_n = pfr[:, k] if pfr is not None and pfr.ndim == 2 and pfr.shape[1] > k else None
        own = (list(outliers_by.get(n) or ()) if outliers_by is not None else
               [o for o in outliers if getattr(o, "camera", n) == n])
        fake = _Single(cam)
        cd, _ = _camera_from_single(fake, n, poses, resid, rms_n, own,
                                    None, images_by.get(n), pix, obj, ids)
        if dets is not None:
            cd.sources = [None if d is None else _source(d) for d in dets]
            if n not in images_by:
                cd.images = image_paths(cd.sources)
        for f in range(F):
            if poses[f] is None:
                prior = cd.drop_reasons.get(f)
                if prior and prior != _NO_REASON:
                    continue  # the outlier stage's reason for dropping the view
                saw = seen[f] or (dets is not None and dets[f] is not None
                                  and getattr(dets[f], "ok", True))
                cd.drop_reasons[f] = "frame dropped" if saw else NOT_SEEN
        std_n = _per_camera(std_all, n, k) if isinstance(std_all, Mapping) and n in std_all \
            else {key.split(".", 1)[1]: v for key, v in (std_all or {}).items()
                  if isinstance(key, str) and key.startswith(n + ".")}
        cov_n, cov_names = _camera_block(result, n, k, cam.param_names)
        sub = _Sub(std_n, _per_camera(getattr(result, "std_views", None), n, k), cov_n,
                   _float_or_none(_per_camera(getattr(result, "per_camera_rms", None), n, k)),
                   getattr(result, "sigma", None), _rig_projection(result, n))
        _fill_uncertainty(cd, sub, cam.param_names)
        if cov_names:
            cd.covariance_names = cov_names
        fx = getattr(result, "fixed", None)
        cd.fixed = tuple(_per_camera(fx, n, k) or ()) if isinstance(fx, Mapping) else cd.fixed
        cd.extrinsic_std = {key: v for key, v in (std_n or {}).items()
                            if key in ("rx", "ry", "rz", "tx", "ty", "tz")}
        data.cameras.append(cd)
        data.warnings += _outlier_warnings(cd, data.warnings)
    data.observations = obs
    return data


def _camera_block(result, name: str, k: int, param_names) -> tuple:
    """Camera ``name``'s intrinsic block of a rig covariance: rows named ``"name.param"`` in
    ``covariance_names`` (or a per-camera mapping/sequence of matrices)."""
    cov = getattr(result, "covariance", None)
    names = tuple(getattr(result, "covariance_names", None) or ())
    if isinstance(cov, Mapping) or (isinstance(cov, list | tuple) and not names):
        return _per_camera(cov, name, k), ()
    m = _as_matrix(cov)
    if m is None or len(names) != m.shape[0]:
        return None, ()
    rows = [i for i, n in enumerate(names) if n.startswith(name + ".")
            and n.split(".", 1)[1] in param_names]
    if not rows:
        return None, ()
    return m[np.ix_(rows, rows)], tuple(names[i].split(".", 1)[1] for i in rows)


class _Single:
    def __init__(self, camera):
        self.camera = camera


class _Sub:
    """One rig camera's uncertainty, shaped like a single-camera result."""

    def __init__(self, std, std_views, covariance, rms, sigma, projection_uncertainty=None):
        self.std = std
        self.std_views = std_views
        self.covariance = covariance if _as_matrix(covariance) is not None else None
        self.rms = rms
        self.sigma = sigma
        self.projection_uncertainty = projection_uncertainty


def _rig_projection(result, name: str):
    """Camera ``name``'s ``projection_uncertainty(pixels, distance=None)`` of a rig result that
    has the frame covariances (a :class:`~camcal.calibration.result.RigResult`), else None (a rig
    file holds no frame covariances)."""
    pu = getattr(result, "projection_uncertainty", None)
    proj = getattr(result, "projection", None)
    if not callable(pu) or not isinstance(proj, Mapping) or name not in proj:
        return None
    return lambda pixels, distance=None: pu(pixels, distance, camera=name)


# --- the machine-readable details -----------------------------------------------------------
def _r6(a) -> list:
    """Rounded to 1e-6 (micro-pixels, micro-units): exact enough, and a third of the text."""
    a = np.round(np.asarray(a, dtype=float), 6)
    return np.where(np.isfinite(a), a, np.nan).tolist()


def _nan_to_none(x):
    if isinstance(x, list):
        return [_nan_to_none(v) for v in x]
    if isinstance(x, float) and not np.isfinite(x):
        return None
    return x


def _camera_details(cd: CameraData) -> dict:
    V = cd.n_views
    starts = np.searchsorted(cd.view, np.arange(V + 1)) if cd.has_residuals else None
    views = []
    for i in range(V):
        p = cd.poses[i]
        v = {
            "source": cd.sources[i] if i < len(cd.sources) else None,
            "used": p is not None,
            "rms": _float_or_none(cd.per_view_rms[i]) if i < cd.per_view_rms.size else None,
            "cam_from_board": None if p is None else {"rvec": p.rvec.tolist(), "t": p.t.tolist()},
        }
        if i in cd.drop_reasons:
            v["dropped"] = cd.drop_reasons[i]
        if starts is not None:
            s = slice(int(starts[i]), int(starts[i + 1]))
            v["ids"] = cd.ids[s].tolist()
            v["pixels"] = _r6(cd.uv[s])
            v["residuals"] = _nan_to_none(_r6(cd.r[s])) if p is not None else None
            v["rejected"] = [{"index": int(c), "reason": why} for vv, c, why in cd.rejected
                             if vv == i]
        views.append(v)
    out = {
        "model": cd.camera.model,
        "noise": {"sigma": cd.sigma, "dof": cd.dof},
        "fixed": list(cd.fixed),
        "std": dict(cd.std),
        "covariance": None if cd.covariance is None else {
            "names": list(cd.covariance_names), "matrix": cd.covariance.tolist()},
        "view_details": views,
    }
    if cd.std_views is not None:
        out["std_views"] = dict(cd.std_views)
    if cd.profile_interval:
        out["profile_interval"] = {n: [float(x) if np.isfinite(x) else None for x in lh]
                                   for n, lh in cd.profile_interval.items()}
    if cd.covariance_views is not None:
        out["covariance_views"] = {"names": list(cd.covariance_names),
                                   "matrix": cd.covariance_views.tolist()}
    return out


def details_from_data(data: ReportData) -> dict:
    """:func:`json_details` of records already built (the report's appendix)."""
    out: dict = {"details_version": DETAILS_VERSION}
    if not data.is_rig:
        out.update(_camera_details(data.cameras[0]))
        return out
    out["cameras"] = {cd.name: _camera_details(cd) for cd in data.cameras}
    rig = data.rig
    out["cam_from_rig"] = {n: {"rvec": p.rvec.tolist(), "t": p.t.tolist()}
                           for n, p in getattr(rig, "cam_from_rig", {}).items()}
    out["rig_from_board"] = [None if p is None else {"rvec": p.rvec.tolist(), "t": p.t.tolist()}
                             for p in data.rig_from_board or ()]
    return out


def json_details(result, corners=None) -> dict:
    """Machine-readable details of a calibration for ``camcal calibrate --json`` and the report.

    Parameters
    ----------
    result : CalibrationResult or RigResult
    corners : list of Detection or path, optional
        As for :func:`from_result`; without them (and without pixels kept on the result) the
        per-corner entries are left out.

    Returns
    -------
    dict
        JSON-serialisable (NaN written as null), ``details_version`` 1. For one camera::

            {"details_version": 1, "model": "opencv5",
             "noise": {"sigma": 0.13, "dof": 1314},      # px per coordinate
             "fixed": ["skew", "k3"], "std": {"fx": 0.39, ...},
             "covariance": {"names": ["fx", ...], "matrix": [[...], ...]},
             "std_views": {...}, "covariance_views": {...},     # once the result has them
             "view_details": [{"source": "left01.jpg", "used": true, "rms": 0.15,
                               "cam_from_board": {"rvec": [...], "t": [...]},
                               "ids": [...], "pixels": [[u, v], ...],
                               "residuals": [[du, dv], ...],    # projected - observed, px
                               "rejected": [{"index": 3, "reason": "..."}]}, ...]}

        For a rig: ``cameras`` (name -> the above), ``cam_from_rig`` and ``rig_from_board``.
    """
    return details_from_data(from_result(result, corners=corners))


# --- from files -----------------------------------------------------------------------------
def _read_json_or_yaml(path: Path) -> dict:
    from camcal.io._common import load_yaml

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
        try:
            d = json.loads(text)
        except json.JSONDecodeError as exc:
            raise FormatError(f"{path}: not valid JSON: {exc}") from None
    else:
        d = load_yaml(text, str(path))
    if not isinstance(d, dict):
        raise FormatError(f"{path}: expected a mapping at the top level")
    return d


class _FileResult:
    """A single-camera result rebuilt from files, shaped like ``CalibrationResult``."""

    def __init__(self, camera, **kw):
        self.camera = camera
        self.cam_from_board = []
        self.residuals = None
        self.per_view_rms = None
        self.outliers = []
        self.std = {}
        self.warnings = []
        self.__dict__.update(kw)


class _Outlier:
    def __init__(self, view, index, reason):
        self.view, self.index, self.reason = view, index, reason


def _pose(d) -> Pose | None:
    if not d:
        return None
    return Pose.from_rvec(np.asarray(d["rvec"], float), np.asarray(d["t"], float))


def _recompute(camera: Camera, dets) -> object:
    """Poses and residuals of the file's camera on the corners: each view's pose refined with
    the intrinsics held at the file's values (the same outlier stage as the calibration)."""
    import warnings

    from camcal import calibrate

    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        return calibrate(
            [d.object_points for d in dets], [d.pixels for d in dets], camera.image_size,
            model=camera.model, fix=camera.param_names, initial_camera=camera, stages=False)


def load_result(path, corners=None, images=None, command: str | None = None) -> ReportData:
    """The report's records from files.

    Parameters
    ----------
    path : path
        The JSON that ``camcal calibrate --json`` prints (saved to a file), or a camera file
        written by camcal (native YAML/JSON; any format :func:`camcal.load_camera` reads), or a
        native rig file (``camcal.save_rig``).
    corners : path, optional
        The corners file of the calibration. Default: the one the JSON names
        (``corners_file``), else ``corners.json`` beside ``path`` when its target and image size
        match. With corners but without per-corner details in the JSON, each view's pose is
        re-estimated with the file's intrinsics held fixed, which gives the residuals.
        For a rig file: a mapping camera name -> corners file, or ``"NAME=FILE"`` strings;
        default: the corners files the rig file names (``camcal calibrate --camera ...``
        records them). A rig file written by this camcal stores every frame's
        ``rig_from_board``, so each corner is re-projected through the saved rig and frame
        pose: the calibration's own residuals, with nothing solved again (a re-solve would
        give a different fit's residuals, and cost seconds per rig).
    images : list of paths, optional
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
    from camcal import io
    from camcal.detection import load_corners

    path = Path(path)
    d = _read_json_or_yaml(path)
    notes: list[str] = []
    inputs = [str(path)]
    if "camera" in d and isinstance(d["camera"], dict) and "views" in d:
        cf = io.native.from_mapping(d["camera"], str(path))
        kind = "json"
    elif "cameras" in d and "rig_file" in d:
        rf = _rig_in_json(path, d)
        return _load_rig_file(path, d, command, corners, images, rf)
    elif "cameras" in d and "frames" in d and "cam_from_rig" not in d:
        raise FormatError(f"{path}: this rig JSON (camcal calibrate --camera ... --json) holds "
                          "no rig_file (an older camcal wrote it); report on the rig file "
                          "(-o rig.yaml) instead")
    elif "cameras" in d and "parameters" not in d:
        return _load_rig_file(path, d, command, corners, images)
    else:
        cf = io.load_camera_file(path)
        kind = "camera"
    cam = cf.camera
    if cam.image_size is None:
        raise FormatError(f"{path}: the camera has no image_size; a report needs it")
    details = d.get("details") if kind == "json" else None
    if kind == "json" and details is None and "view_details" in d:
        details = d
    cpath = None
    if corners is not None:
        cpath = Path(corners)
        if not cpath.exists():
            raise InputError(f"corners file {cpath} does not exist; check the path")
    elif kind == "json" and d.get("corners_file"):
        c = Path(d["corners_file"])
        c = c if c.is_absolute() or c.exists() else path.parent / c
        cpath = c if c.exists() else None
        if cpath is None:
            notes.append(f"the corners file {d['corners_file']} named in {path.name} is gone")
    elif details is None:
        c = path.parent / "corners.json"
        if c.exists():
            cpath = c
    dets = None
    if cpath is not None:
        try:
            dets = load_corners(cpath)
        except FormatError as exc:
            if corners is not None:
                raise
            notes.append(f"{cpath.name} beside the result is not usable: {exc}")
            dets = None
        if dets is not None and corners is None:
            found = [x for x in dets if x.ok]
            target_ok = cf.target is None or not found or found[0].target == cf.target
            size_ok = all(tuple(x.image_size) == tuple(cam.image_size) for x in found)
            if not (target_ok and size_ok):
                notes.append(f"{cpath} does not match the camera (target or image size); "
                             "not used - pass --corners")
                dets = None
        if dets is not None:
            inputs.append(str(cpath))
    std = dict(cf.std or {})
    warn = [str(w) for w in d.get("warnings", [])] if kind == "json" else []
    fixed = tuple(d.get("fixed") or d.get("camera", {}).get("fixed") or ())
    if details is not None:
        res = _from_details(cam, details, std, warn, d, fixed)
        if dets is None and any(v.get("pixels") is not None
                                for v in details.get("view_details", [])):
            dets = None  # pixels are in the JSON itself
        data = from_result(res, corners=None, images=images, command=command)
        data.cameras[0].sources = res.sources
        if images is None:
            data.cameras[0].images = image_paths(res.sources, path.parent)
    elif dets is not None:
        found = [x for x in dets if x.ok]
        if not found:
            raise InputError(f"{cpath}: no detection with a target; nothing to report on")
        rec = _recompute(cam, found)
        res = _FileResult(cam, cam_from_board=rec.cam_from_board, residuals=rec.residuals,
                          per_view_rms=rec.per_view_rms, outliers=rec.outliers, std=std,
                          sigma=rec.sigma, dof=rec.dof, rms=cf.rms if cf.rms is not None
                          else rec.rms, warnings=warn, fixed=fixed)
        data = from_result(res, corners=dets, images=images, command=command)
        notes.append(f"per-view poses and residuals recomputed from {Path(cpath).name} with the "
                     "intrinsics held at the file's values (the file does not store them)")
    else:
        res = _FileResult(cam, std=std, rms=cf.rms, warnings=warn, fixed=fixed)
        data = from_result(res, command=command)
        why = ("no corners file was found (pass --corners FILE, the corners file of the "
               "calibration)")
        notes.append(f"no residual, per-view, coverage or pose sections: {why}")
        data.cameras[0].missing_why = why
    if images is None and cpath is not None:
        for cd in data.cameras:
            cd.images = image_paths(cd.sources, Path(cpath).parent)
    data.notes = notes + data.notes
    data.inputs = inputs
    data.target = data.target or cf.target
    data.result_version = cf.camcal_version
    if kind == "json":
        data.status = d.get("status", data.status)
        cmd = d.get("command")
        if command is None and cmd:
            data.command = str(cmd)
    return data


def _from_details(cam: Camera, details: dict, std: dict, warn: list, top: dict, fixed):
    vd = details.get("view_details") or []
    poses = [_pose(v.get("cam_from_board")) for v in vd]
    residuals, pixels, ids, outliers, sources = [], [], [], [], []
    have_pix = bool(vd) and all(v.get("pixels") is not None for v in vd)
    for i, v in enumerate(vd):
        sources.append(v.get("source"))
        if have_pix:
            px = np.asarray(v["pixels"], float).reshape(-1, 2)
            pixels.append(px)
            ids.append(np.asarray(v.get("ids") or range(px.shape[0]), int))
            rr = v.get("residuals")
            residuals.append(np.full_like(px, np.nan) if rr is None else
                             np.asarray([[np.nan if c is None else c for c in row] for row in rr],
                                        float).reshape(-1, 2))
        for rj in v.get("rejected") or ():
            outliers.append(_Outlier(i, int(rj["index"]), str(rj.get("reason", ""))))
        if v.get("dropped"):
            outliers.append(_Outlier(i, None, str(v["dropped"])))
    cov = details.get("covariance") or {}
    covv = details.get("covariance_views") or {}
    noise = details.get("noise") or {}
    res = _FileResult(
        cam, cam_from_board=poses, residuals=residuals if have_pix else None,
        per_view_rms=np.array([np.nan if v.get("rms") is None else v["rms"] for v in vd]),
        outliers=outliers, std=details.get("std") or std, warnings=warn,
        std_views=details.get("std_views"), covariance=cov.get("matrix"),
        covariance_names=tuple(cov.get("names") or ()),
        covariance_views=covv.get("matrix"), sigma=noise.get("sigma"), dof=noise.get("dof"),
        rms=top.get("rms"), fixed=tuple(details.get("fixed") or fixed),
        status=top.get("status"))
    res.sources = sources
    if have_pix:
        res.views = _ViewsLike(pixels, None)
        res.ids_per_view = ids
    return res


class _ViewsLike:
    def __init__(self, image_points, object_points):
        self.image_points = image_points
        self.object_points = object_points


def _rig_corner_paths(corners, names) -> dict:
    """``--corners`` for a rig: a mapping name -> path, or ``NAME=FILE`` strings."""
    if corners is None:
        return {}
    if isinstance(corners, Mapping):
        items = list(corners.items())
    else:
        items = []
        for c in [corners] if isinstance(corners, str | os.PathLike) else list(corners):
            name, sep, file = str(c).partition("=")
            if not sep:
                raise InputError(f"corners {c!r}: for a rig give each camera's corners file as "
                                 f"NAME=FILE (cameras: {', '.join(names)})")
            items.append((name.strip(), file.strip()))
    out = {}
    for name, file in items:
        if name not in names:
            raise InputError(f"corners names camera {name!r}; the rig's cameras are "
                             f"{', '.join(names)}")
        p = Path(file)
        if not p.exists():
            raise InputError(f"corners file {p} of camera {name} does not exist; check the path")
        out[name] = p
    return out


def _align_rig_corners(dets, sources, name: str, F: int, cpath: Path) -> tuple[list | None, str]:
    """Camera ``name``'s detections aligned with the rig's frames: by the image each frame
    names (``sources``), else by position when the file has exactly one entry per frame.
    Returns ``(list per frame of Detection or None, why not)``."""
    from camcal.io.native import _source_text

    if sources is not None:
        table = {}
        for d in dets:
            if d.ok:
                table.setdefault(_source_text(d), d)
        out, missing = [], []
        for s in sources:
            want = s.get(name)
            if want is None:
                out.append(None)
            elif want in table:
                out.append(table[want])
            else:
                out.append(None)
                missing.append(want)
        if missing:
            return None, (f"{cpath.name} does not hold {len(missing)} of the images the rig "
                          f"was calibrated from (e.g. {missing[0]}); give the corners file of "
                          "the calibration")
        return out, ""
    if len(dets) == F:
        return [d if d.ok else None for d in dets], ""
    return None, (f"{cpath.name} has {len(dets)} detections and the rig file names no images "
                  f"for its {F} frames, so they cannot be matched")


class _FileRig:
    """A rig result rebuilt from a native rig file, shaped like ``RigResult``."""

    def __init__(self, rig, **kw):
        self.rig = rig
        self.cameras = dict(rig.cameras)
        self.cam_from_rig = dict(rig.cam_from_rig)
        self.__dict__.update(kw)


def _rig_residuals(rig, poses, aligned: dict, outliers: dict) -> tuple[dict, np.ndarray]:
    """Each corner re-projected through the saved rig and frame pose,
    ``cam_from_rig[c] @ rig_from_board[f]``, minus the observed pixel; and the RMS per frame
    and camera over the corners the calibration kept. One projection per view (vectorised
    over its corners)."""
    names = list(rig.names)
    F = len(poses)
    rms = np.full((F, len(names)), np.nan)
    residuals = {}
    for c, n in enumerate(names):
        if n not in aligned:
            continue
        cam = rig.camera(n)
        whole = {o.view for o in outliers.get(n, ()) if o.index is None}
        rejected: dict = {}
        for o in outliers.get(n, ()):
            if o.index is not None:
                rejected.setdefault(o.view, []).append(o.index)
        res_n = []
        for f, d in enumerate(aligned[n]):
            if d is None or poses[f] is None or f in whole:
                res_n.append(None)
                continue
            uv = cam.project(np.asarray(d.object_points, float), rig.cam_from_rig[n] @ poses[f])
            r = uv - np.asarray(d.pixels, float).reshape(-1, 2)
            res_n.append(r)
            keep = np.ones(r.shape[0], bool)
            idx = [i for i in rejected.get(f, ()) if i < r.shape[0]]
            keep[idx] = False
            k = r[keep & np.all(np.isfinite(r), axis=1)]
            if k.size:
                rms[f, c] = float(np.sqrt(np.mean(np.sum(k**2, axis=1))))
        residuals[n] = res_n
    return residuals, rms


def _rig_outliers(cal: dict, names, src: str) -> dict:
    raw = cal.get("outliers") or {}
    if not isinstance(raw, Mapping):
        raise FormatError(f"{src}: calibration.outliers must map camera names to lists")
    out = {}
    for n in names:
        lst = []
        for k, o in enumerate(raw.get(n) or ()):
            try:
                idx = o.get("index")
                lst.append(_Outlier(int(o["frame"]), None if idx is None else int(idx),
                                    str(o.get("reason", ""))))
            except (AttributeError, KeyError, TypeError, ValueError):
                raise FormatError(f"{src}: calibration.outliers.{n}[{k}] must have frame, "
                                  "index (or null) and reason") from None
        out[n] = lst
    return out


def _load_rig_file(path: Path, d: dict, command, corners=None, images=None,
                   rf=None) -> ReportData:
    """A rig report from a native rig file: the cameras and extrinsics from the file; with
    the frame poses it stores (``calibration.frames``) and each camera's corners file (the one
    it names, or ``corners``), every corner is re-projected through the saved rig - the
    calibration's own residuals, with nothing solved again. A camera whose corners file is
    missing keeps its parameter and rig sections; the notes at the top say what is left out.
    """
    from camcal.detection import load_corners
    from camcal.io.native import rig_frames
    from camcal.io.rig import load_rig_file

    if rf is None:
        rf = load_rig_file(path)
    rig = rf.rig
    names = list(rig.names)
    cal = rf.calibration or {}
    src = str(path)
    poses, sources = rig_frames(rf)
    given = _rig_corner_paths(corners, names)
    named = cal.get("corners") or {}
    if not isinstance(named, Mapping):
        raise FormatError(f"{src}: calibration.corners must map camera names to files")
    inputs = [str(path)]
    why: dict = {}
    aligned: dict = {}
    cfolder: dict = {}
    for n in names:
        if n in given:
            cpath = given[n]
        elif named.get(n):
            c = Path(str(named[n]))
            cpath = c if c.is_absolute() else path.parent / c
            if not cpath.exists():
                why[n] = f"its corners file {named[n]} (named in {path.name}) is gone"
                continue
        else:
            why[n] = (f"{path.name} names no corners file for it (pass --corners "
                      f"{n}=FILE, the corners file it was calibrated from)")
            continue
        if not poses:
            continue
        dets = load_corners(cpath)
        al, w = _align_rig_corners(dets, sources, n, len(poses), cpath)
        if al is None:
            why[n] = w
            continue
        aligned[n] = al
        cfolder[n] = cpath.parent
        inputs.append(str(cpath))
    if not poses:
        common = (f"{path.name} does not store the frame poses (it was written by an older "
                  "camcal, from a bare rig, or converted from another format); calibrate "
                  "again with this camcal to get a rig file the report can rebuild")
        why = dict.fromkeys(names, common)
    outliers = _rig_outliers(cal, names, src)
    residuals, pfr = _rig_residuals(rig, poses, aligned, outliers) if poses else ({}, None)
    cov = cal.get("covariance") or {}
    res = _FileRig(
        rig, rig_from_board=list(poses), residuals=residuals, per_frame_rms=pfr,
        outliers=outliers, std=rf.std or {}, std_views=cal.get("sigma_view_robust"),
        covariance=cov.get("matrix"), covariance_names=tuple(cov.get("names") or ()),
        per_camera_rms=rf.per_camera_rms or {}, sigma=cal.get("noise_sigma"),
        dof=cal.get("dof"), fixed=cal.get("fixed") or {},
        warnings=[str(w) for w in cal.get("warnings") or ()])
    data = _from_rig(res, {n: aligned[n] for n in aligned},
                     images if isinstance(images, Mapping) else None, command)
    for cd in data.cameras:
        if cd.name in cfolder and not (isinstance(images, Mapping) and cd.name in images):
            cd.images = image_paths(cd.sources, cfolder[cd.name])
        if cd.name in why:
            # no corners: the parameters and the rig sections stay, the per-view ones go
            cd.poses, cd.per_view_rms, cd.drop_reasons, cd.rejected = [], np.zeros(0), {}, []
            cd.has_residuals = False
            cd.missing_why = why[cd.name]
    if why:
        data.notes.append("no residual, per-view, coverage or pose sections for "
                          + "; ".join(f"{n}: {w}" for n, w in why.items()))
    if poses and not aligned:
        data.observations = None
    data.inputs = inputs
    data.target = rf.target
    data.result_version = rf.camcal_version
    if d.get("command") and command is None:
        data.command = str(d["command"])
    if d.get("status"):
        data.status = str(d["status"])
    return data


def _rig_in_json(path: Path, d: dict):
    """The native rig mapping that ``camcal calibrate --camera ... --json`` carries
    (``rig_file``), as a RigFile; None when the JSON has none (an older camcal)."""
    from camcal.io import native

    m = d.get("rig_file")
    if not isinstance(m, dict):
        return None
    from dataclasses import replace

    return replace(native.rig_from_mapping(m, f"{path}: rig_file", "json"), source=(path,))
