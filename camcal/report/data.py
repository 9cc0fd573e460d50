"""What a report is made of: a calibration result as plain arrays, one record per camera.

A report is written from a calibration result: ``camcal.calibrate_rig``'s ``RigResult``, or
``camcal.calibrate``'s ``CalibrationResult``, which is the single-camera view of one and is read
through its ``rig_result``. A single camera is the rig of one: :func:`from_result` has one path
over the result's ``camera_results``, which makes one :class:`CameraData` per camera and one
:class:`ReportData`, so that metrics, plots and the page never care how many cameras there are
(the page adds the sections of several cameras where there are several). The result is read by
the attributes :mod:`camcal.report.protocol` describes; this package never imports the
calibration, and never calibrates. A result saved to files is read back into a result by
:mod:`camcal.calibration.files` (``camcal report``).

:func:`json_details` is the machine-readable content the report's appendix and ``camcal
calibrate --json`` share (per-view poses, per-corner residuals, covariance, noise estimate).
"""

from __future__ import annotations

import os
from collections.abc import Mapping
from dataclasses import field
from pathlib import Path

import numpy as np

from camcal._dataclass import dataclass
from camcal._version import __version__
from camcal.camera import Camera
from camcal.errors import InputError
from camcal.report.metrics import NOT_SEEN

__all__ = [
    "CameraData",
    "ReportData",
    "from_result",
    "image_paths",
    "json_details",
    "DETAILS_VERSION",
]

#: Version of the layout :func:`json_details` writes (key ``details_version``).
DETAILS_VERSION = 1

#: The drop reason of a view the result gives none for.
NO_REASON = "dropped by the calibration (no reason recorded)"


@dataclass
class CameraData:
    """One camera's calibration, flattened for the report.

    Attributes
    ----------
    name : str
        The camera's name in the result (``"camera"`` for ``camcal.calibrate``'s).
    camera : Camera
    std, std_views : dict name -> one sigma of the free intrinsics (``std_views`` None when
        the result has none)
    profile_interval : dict name -> (low, high) or None
        The profile-likelihood +-2 sigma intervals (``profile=True``); NaN: a side the data do
        not bound; None when not computed.
    covariance, covariance_views : (K, K) arrays or None, over ``covariance_names``
    fixed : tuple of str
    sigma : float or None
        Noise per pixel coordinate estimated by the calibration, pixels.
    dof : int or None
    rms : float or None
        Over the corners the calibration kept, pixels.
    sources : list of str or None, one per view
    per_view_rms : (V,) array, NaN for dropped and unseen views
    poses : list of Pose or None, one per view (``cam_from_board``; None: dropped or unseen)
    drop_reasons : dict view -> reason (``metrics.NOT_SEEN`` for a frame the camera did not see)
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
    projection_uncertainty : callable ``(pixels, distance=None) -> (..., 2)`` or None
    valid_region : ValidRegion or None
    extrinsic_std : dict
        Cameras after the first: one sigma of ``rx, ry, rz`` (degrees) and ``tx, ty, tz``.
    """

    name: str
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
        return self.name


@dataclass
class ReportData:
    """Everything the page shows.

    Attributes
    ----------
    cameras : list of CameraData
        One per camera of the result, in the rig's order.
    rig : camcal.Rig or None
    rig_from_board : list of Pose or None, one per frame
    observations : (C, F) int array or None
        Corners seen by camera ``c`` in frame ``f``.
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
    board_warp: tuple | None = None
    board_warp_std: dict = field(default_factory=dict)
    board_warp_std_views: dict = field(default_factory=dict)
    regularization_share: float | None = None
    #: The kept frames' selection (``camcal.select_views(...).to_dict()``) and the capture
    #: guidance (``camcal.guide(...).section()`` plus ``"png"``: the outlines' picture), where
    #: the caller computed them (the report itself never calibrates).
    selection: dict | None = None
    guidance: dict | None = None
    title: str = "camcal calibration report"
    inputs: list = field(default_factory=list)
    target: str | None = None

    @property
    def is_rig(self) -> bool:
        """More than one camera: the page adds the rig's sections (the one place that asks)."""
        return len(self.cameras) > 1


# --- from a result --------------------------------------------------------------------------
def _finite(x) -> float | None:
    try:
        v = float(x)
    except (TypeError, ValueError):
        return None
    return v if np.isfinite(v) else None


def _matrix(a) -> np.ndarray | None:
    """A non-empty square matrix, else None (a result without that covariance)."""
    if a is None:
        return None
    m = np.asarray(a, dtype=float)
    return m if m.ndim == 2 and m.shape[0] == m.shape[1] and m.size else None


def _sigmas(d) -> dict:
    return {str(k): float(v) for k, v in (d or {}).items() if _finite(v) is not None}


def _source(d) -> str | None:
    src = getattr(d, "source", None)
    if src is None or isinstance(src, int | np.integer):
        return None if src is None else f"image {int(src)}"
    return str(src)


def _found(d) -> bool:
    return d is not None and bool(getattr(d, "ok", True))


def _load_dets(corners):
    if corners is None:
        return None
    if isinstance(corners, str | os.PathLike):
        from camcal.detection import load_corners

        return load_corners(corners)
    return list(corners)


def _per_camera(value, names: list[str], what: str) -> dict:
    """``corners=`` / ``images=`` by camera: a mapping by name, or (one camera) the value."""
    if value is None:
        return {}
    if isinstance(value, Mapping):
        unknown = [str(k) for k in value if k not in names]
        if unknown:
            raise InputError(f"{what} names camera(s) {', '.join(unknown)}; the result's cameras "
                             f"are {', '.join(names)}")
        return dict(value)
    if len(names) > 1:
        raise InputError(f"{what} of a rig must be a dict camera name -> list per frame "
                         f"(cameras: {', '.join(names)})")
    return {names[0]: value}


def _aligned(dets, n_frames: int, name: str) -> tuple[list, list[str]]:
    """Detections one per frame (None where not found): the list itself, or its found ones
    (the command line calibrates only the images where the target was found); and the
    images without a target that were left out."""
    if len(dets) == n_frames:
        return [d if _found(d) else None for d in dets], []
    found = [d for d in dets if _found(d)]
    if len(found) == n_frames:
        missed = [f"{_source(d) or '?'}: {getattr(d, 'reason', '') or 'target not found'}"
                  for d in dets if d is not None and not _found(d)]
        return found, missed
    raise InputError(
        f"the corners of camera {name!r} have {len(dets)} detections ({len(found)} found) but "
        f"the result has {n_frames} views; give the corners the calibration was made from")


def _observed(cr, dets: list | None, n_frames: int) -> tuple:
    """Per frame: observed pixels, ids and board points (None where unknown), and sources.

    From the detections where given, else from what the result keeps (``views``)."""
    if dets is not None:
        pix = [None if d is None else np.asarray(d.pixels, float).reshape(-1, 2) for d in dets]
        ids = [None if d is None else np.asarray(d.ids, int).reshape(-1) for d in dets]
        obj = [None if d is None else np.asarray(d.object_points, float).reshape(-1, 3)
               for d in dets]
        return pix, ids, obj, [None if d is None else _source(d) for d in dets]
    views = getattr(cr, "views", None)
    img = getattr(views, "image_points", None)
    objp = getattr(views, "object_points", None)
    pix = list(img) if img is not None and len(img) == n_frames else None
    obj = list(objp) if objp is not None and len(objp) == n_frames else None
    return pix, None, obj, [None] * n_frames


def _corner_table(res: list, pix: list, ids: list | None, used: np.ndarray,
                  rejected: list) -> dict:
    """Flat per-corner arrays from per-view lists (one concatenation, no per-corner loop)."""
    counts = np.array([r.shape[0] for r in res], dtype=int)
    V = len(res)
    view = np.repeat(np.arange(V), counts)
    starts = np.concatenate([[0], np.cumsum(counts)[:-1]]).astype(int)
    corner = np.arange(view.size) - np.repeat(starts, counts)
    r = np.concatenate(res) if V else np.zeros((0, 2))
    uv = np.concatenate(pix) if V else np.zeros((0, 2))
    idv = corner.copy()
    if ids is not None and V:
        idv = np.concatenate([corner[starts[f]:starts[f] + counts[f]] if i is None else i
                              for f, i in enumerate(ids)])
    kept = used[view] & np.all(np.isfinite(r), axis=1) if V else np.zeros(0, bool)
    if rejected:
        rej = np.array([(v, i) for v, i, _ in rejected], dtype=int).reshape(-1, 2)
        rej = rej[rej[:, 1] < counts[rej[:, 0]]]
        kept[starts[rej[:, 0]] + rej[:, 1]] = False
    return {"view": view, "corner": corner, "r": r, "uv": uv, "ids": idv, "kept": kept}


def _views_of(cd: CameraData, cr, cam_from_rig, rig_from_board) -> list:
    """Each frame's pose ``cam_from_board`` (None where the camera did not see the board, or
    the view or the whole frame was dropped), and ``cd.drop_reasons`` / ``cd.rejected``; the
    result's residuals per frame."""
    residuals = list(getattr(cr, "residuals", None) or ())
    if not any(r is not None for r in residuals):
        return []  # no per-view data for this camera (a result read from files without them)
    whole = {}
    for o in cr.outliers or ():
        if o.index is None:
            whole[int(o.view)] = str(o.reason)
        else:
            cd.rejected.append((int(o.view), int(o.index), str(o.reason)))
    rigid = _is_identity(cam_from_rig)
    poses = []
    for f, p in enumerate(rig_from_board):
        seen = f < len(residuals) and residuals[f] is not None
        if not seen:
            cd.drop_reasons[f] = NOT_SEEN
        elif p is None or f in whole:
            cd.drop_reasons[f] = whole.get(f, NO_REASON)
        poses.append(None if f in cd.drop_reasons else p if rigid else cam_from_rig @ p)
    cd.poses = poses
    return residuals


def _is_identity(pose) -> bool:
    return bool(np.array_equal(pose.R, np.eye(3)) and not np.any(pose.t))


def _fill_corners(cd: CameraData, residuals: list, observed: tuple) -> None:
    """The per-corner arrays of ``cd`` from the result's residuals and the observed pixels."""
    pix, ids, obj, sources = observed
    cd.sources = sources
    cd.object_points = None if obj is None else [np.zeros((0, 3)) if x is None else x
                                                 for x in obj]
    if pix is None:
        cd.missing_why = ("the corners (observed pixels) are not known: pass corners= (the "
                          "detections or corners file the calibration was made from)")
        return
    res, px = [], []
    for f, r in enumerate(residuals):
        if r is None:  # not seen: no corners
            res.append(np.zeros((0, 2)))
            px.append(np.zeros((0, 2)))
            continue
        r = np.asarray(r, float).reshape(-1, 2)
        p = pix[f]
        if p is None or p.shape != r.shape:
            n = "no" if p is None else p.shape[0]
            raise InputError(f"the corners of view {f} of camera {cd.name!r} ({n} points) do "
                             f"not match the result's residuals ({r.shape[0]}); give the "
                             "corners the calibration was made from")
        res.append(r)
        px.append(p)
    t = _corner_table(res, px, ids, cd.used, cd.rejected)
    cd.view, cd.corner, cd.r, cd.uv, cd.ids, cd.kept = (
        t["view"], t["corner"], t["r"], t["uv"], t["ids"], t["kept"])
    cd.has_residuals = True


def _fill_uncertainty(cd: CameraData, cr, rr) -> None:
    """Sigmas, covariances, noise and the projection uncertainty of one camera."""
    cd.std = _sigmas(cr.std)
    cd.std_views = _sigmas(cr.std_views) or None  # empty: not computed
    pi = getattr(cr, "profile_interval", None)
    if pi:
        cd.profile_interval = {str(n): tuple(np.nan if x is None else float(x) for x in lh)
                               for n, lh in pi.items()}
    cd.covariance = _matrix(cr.covariance)
    cd.covariance_views = _matrix(cr.covariance_views)
    cd.covariance_names = tuple(cr.covariance_names) if cd.covariance is not None else ()
    cd.fixed = tuple(cr.fixed or ())
    cd.sigma = _finite(rr.sigma)
    cd.dof = int(rr.dof) if rr.dof else None
    cd.rms = _finite(cr.rms)
    cd.rms_all = _finite(getattr(cr, "rms_all", None))
    rr_ = getattr(cr, "rejected_regions", None)
    cd.rejected_regions = None if rr_ in (None, "", "none") else str(rr_)
    cd.extrinsic_std = _sigmas(getattr(cr, "extrinsics_std", None))
    proj = getattr(cr, "projection", None)
    if proj is not None:
        cd.projection_uncertainty = (
            lambda pixels, distance=None: proj.sigma_of(pixels, distance, "classical"))
    cd.valid_region = _valid_region_of(cd)


def _valid_region_of(cd: CameraData):
    """``camcal.validity.valid_region`` of the camera; None (and why) where it fails."""
    from camcal.validity import valid_region

    try:
        return valid_region(cd.camera)
    except Exception as exc:  # noqa: BLE001 - the map still draws, the page says why
        cd.valid_region_error = f"{type(exc).__name__}: {exc}"
        return None


def _camera_data(rr, name: str, corners, images) -> tuple[CameraData, list[str], str | None]:
    """One camera's records, the images without a target that were left out, and the
    detections' target."""
    cr = rr.camera_results[name]
    rfb = list(rr.rig_from_board)
    cd = CameraData(name=name, camera=cr.camera)
    residuals = _views_of(cd, cr, rr.rig.cam_from_rig[name], rfb)
    base = Path(corners).parent if isinstance(corners, str | os.PathLike) else None
    dets, missed = None, []
    if not cd.poses:
        cd.missing_why = "the result has no per-view data for this camera"
    else:
        raw = _load_dets(corners)
        if raw is not None:
            dets, missed = _aligned(raw, len(rfb), name)
        cd.per_view_rms = np.asarray(cr.per_view_rms, float).reshape(-1)
        _fill_corners(cd, residuals, _observed(cr, dets, len(rfb)))
    cd.images = list(images) if images is not None else image_paths(cd.sources, base)
    _fill_uncertainty(cd, cr, rr)
    target = next((getattr(d, "target", None) for d in dets or () if getattr(d, "target", None)),
                  None)
    return cd, missed, target


def _outlier_warnings(cd: CameraData, have: list[str], prefix: str) -> list[str]:
    """The outlier stage's findings not already among the warnings: one line per dropped view
    and a count of rejected corners."""
    out = []
    for i, why in sorted(cd.drop_reasons.items()):
        if why == NOT_SEEN:
            continue
        line = f"{prefix}view {i} dropped: {why}"
        if not any(line in h or f"view {i} dropped" in h for h in have):
            out.append(line)
    if cd.rejected:
        views = sorted({v for v, _, _ in cd.rejected})
        out.append(f"{prefix}{len(cd.rejected)} corner(s) rejected as outliers in "
                   f"{len(views)} view(s) ({', '.join(map(str, views[:12]))}"
                   + (", ..." if len(views) > 12 else "") + ")")
    return out


def _warnings(rr, cameras: list[CameraData]) -> list[str]:
    out: list[str] = []
    for w in list(rr.warnings or ()) + list(getattr(rr, "model_error", None) or ()):
        if str(w) not in out:
            out.append(str(w))
    several = len(cameras) > 1
    for cd in cameras:
        out += _outlier_warnings(cd, out, f"{cd.name}: " if several else "")
    return out


def from_result(result, corners=None, images=None, command: str | None = None) -> ReportData:
    """The report's records from a calibration result.

    Parameters
    ----------
    result : RigResult or CalibrationResult
        Read by the attributes of :mod:`camcal.report.protocol` (a ``CalibrationResult``
        through its ``rig_result``).
    corners : list of Detection or path of a corners file; for a rig a dict name -> either
        The detections the calibration was made from, one per view (a list that also holds
        images where the target was not found is aligned by its found ones; None where a
        rig's camera did not see the frame). They give the image names, the target point ids
        and the thumbnails' images. Without them the observed pixels come from the result
        itself (``views``).
    images : list of paths or arrays, one per view (for a rig a dict name -> list), optional
        Default: the detections' ``source`` paths that exist.
    command : str, optional
        The command line that produced the calibration.

    Raises
    ------
    InputError
        Corners that do not match the result's views, or name cameras it does not have.
    """
    rr = getattr(result, "rig_result", result)
    names = list(rr.rig.names)
    corners_by = _per_camera(corners, names, "corners")
    images_by = _per_camera(images, names, "images")
    data = ReportData(cameras=[], rig=rr.rig, rig_from_board=list(rr.rig_from_board),
                      command=command, version=__version__,
                      status=(rr.message or rr.status) or None)
    for n in names:
        cd, missed, target = _camera_data(rr, n, corners_by.get(n), images_by.get(n))
        data.cameras.append(cd)
        data.target = data.target or target
        if missed:
            data.notes.append(f"{len(missed)} image(s) without a target were not used: "
                              + "; ".join(missed[:20]) + (" ..." if len(missed) > 20 else ""))
    data.warnings = _warnings(rr, data.cameras)
    data.board_warp = getattr(rr, "board_warp", None)
    data.board_warp_std = dict(getattr(rr, "board_warp_std", None) or {})
    data.board_warp_std_views = dict(getattr(rr, "board_warp_std_views", None) or {})
    data.regularization_share = getattr(rr, "regularization_share", None)
    F = len(data.rig_from_board)
    if any(cd.has_residuals for cd in data.cameras):
        data.observations = np.array([np.bincount(cd.view, minlength=F) if cd.has_residuals
                                      else np.zeros(F, int) for cd in data.cameras], dtype=int)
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


def _view_details(cd: CameraData, i: int, starts) -> dict:
    p = cd.poses[i]
    v = {
        "source": cd.sources[i] if i < len(cd.sources) else None,
        "used": p is not None,
        "rms": _finite(cd.per_view_rms[i]) if i < cd.per_view_rms.size else None,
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
    return v


def _camera_details(cd: CameraData) -> dict:
    starts = np.searchsorted(cd.view, np.arange(cd.n_views + 1)) if cd.has_residuals else None
    out = {
        "model": cd.camera.model,
        "noise": {"sigma": cd.sigma, "dof": cd.dof},
        "fixed": list(cd.fixed),
        "std": dict(cd.std),
        "covariance": None if cd.covariance is None else {
            "names": list(cd.covariance_names), "matrix": cd.covariance.tolist()},
        "view_details": [_view_details(cd, i, starts) for i in range(cd.n_views)],
    }
    if cd.std_views is not None:
        out["std_views"] = dict(cd.std_views)
    if cd.extrinsic_std:  # a rig's camera after the first: its pose relative to the first
        out["extrinsics_std"] = dict(cd.extrinsic_std)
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
    out["cam_from_rig"] = {n: {"rvec": p.rvec.tolist(), "t": p.t.tolist()}
                           for n, p in data.rig.cam_from_rig.items()}
    out["rig_from_board"] = [None if p is None else {"rvec": p.rvec.tolist(), "t": p.t.tolist()}
                             for p in data.rig_from_board or ()]
    return out


def json_details(result, corners=None) -> dict:
    """Machine-readable details of a calibration for ``camcal calibrate --json`` and the report.

    Parameters
    ----------
    result : CalibrationResult or RigResult
    corners : list of Detection or path, optional
        As for :func:`from_result`.

    Returns
    -------
    dict
        JSON-serialisable (NaN written as null), ``details_version`` 1. For one camera::

            {"details_version": 1, "model": "opencv5",
             "noise": {"sigma": 0.13, "dof": 1314},      # px per coordinate
             "fixed": ["skew", "k3"], "std": {"fx": 0.39, ...},
             "covariance": {"names": ["fx", ...], "matrix": [[...], ...]},
             "std_views": {...}, "covariance_views": {...},
             "view_details": [{"source": "left01.jpg", "used": true, "rms": 0.15,
                               "cam_from_board": {"rvec": [...], "t": [...]},
                               "ids": [...], "pixels": [[u, v], ...],
                               "residuals": [[du, dv], ...],    # projected - observed, px
                               "rejected": [{"index": 3, "reason": "..."}]}, ...]}

        For a rig: ``cameras`` (name -> the above), ``cam_from_rig`` and ``rig_from_board``.
    """
    return details_from_data(from_result(result, corners=corners))
