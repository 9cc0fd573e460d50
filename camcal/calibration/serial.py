"""A calibration result as JSON types and back (:meth:`RigResult.to_dict`,
:meth:`RigResult.from_dict`).

Every number is written at full precision (a float's ``repr`` reads back to the same bits) and
every non-finite one as None; poses as rotation matrices, so that nothing is lost to a rotation
vector's round trip. A result read back projects, reports and serialises exactly as the one
that was written.
"""

from __future__ import annotations

import numpy as np

from camcal.calibration.projection import ProjectionModel
from camcal.calibration.views import Outlier, Views
from camcal.camera import Camera
from camcal.errors import FormatError
from camcal.geometry.pose import Pose
from camcal.rig import Rig

__all__ = ["rig_result_to_dict", "rig_result_from_dict"]

_FORMAT = ("camcal-result", 1)


def _num(x):
    x = float(x)
    return x if np.isfinite(x) else None


def _arr(a):
    """Nested lists of floats (None for NaN/inf), or None."""
    if a is None:
        return None
    a = np.asarray(a, dtype=np.float64)
    bad = ~np.isfinite(a)
    if not bad.any():
        return a.tolist()
    o = a.astype(object)
    o[bad] = None
    return o.tolist()


def _clean(x):
    """``x`` with every NaN and inf (nested in lists) replaced by None."""
    if isinstance(x, float):
        return x if np.isfinite(x) else None
    if isinstance(x, list):
        return [_clean(v) for v in x]
    return x


def _back(a, shape_tail=None, dtype=np.float64):
    """An array from :func:`_arr`'s lists (None -> NaN)."""
    if a is None:
        return None
    out = np.array(_nan(a), dtype=dtype)
    if shape_tail is not None and out.size == 0:
        out = out.reshape((0,) + tuple(shape_tail))
    return out


def _nan(x):
    if x is None:
        return np.nan
    if isinstance(x, list):
        return [_nan(v) for v in x]
    return x


def _pose(p):
    return None if p is None else {"R": _arr(p.R), "t": _arr(p.t)}


def _pose_back(d):
    return None if d is None else Pose._trusted(_back(d["R"]), _back(d["t"]))


def _camera(cam: Camera) -> dict:
    return {"model": cam.model, "params": _arr(cam.params),
            "image_size": None if cam.image_size is None else list(cam.image_size)}


def _camera_back(d) -> Camera:
    size = d.get("image_size")
    return Camera(d["model"], params=_back(d["params"]),
                  image_size=None if size is None else tuple(size))


def _projection(p: ProjectionModel | None):
    if p is None:
        return None
    return {"cam_R": _arr(p.cam_R), "cam_t": _arr(p.cam_t), "n_frames": int(p.n_frames),
            "intr_cols": [int(i) for i in p.intr_cols], "basis": _arr(p.basis),
            "ext_cols": None if p.ext_cols is None else [int(i) for i in p.ext_cols],
            "ext_w": _arr(p.ext_w), "n_shared": int(p.n_shared),
            "C_classical": _arr(p.C_classical), "C_views": _arr(p.C_views),
            "sigma": _num(p.sigma),
            "sums": {k: [_arr(B), _arr(Z)] for k, (B, Z) in p.sums.items()}}


def _projection_back(d, camera: Camera):
    if d is None:
        return None
    S = int(d["n_shared"])
    ext = d.get("ext_cols")
    return ProjectionModel(
        camera=camera, cam_R=_back(d["cam_R"]), cam_t=_back(d["cam_t"]),
        n_frames=int(d["n_frames"]), intr_cols=np.array(d["intr_cols"], dtype=np.intp),
        basis=_back(d["basis"]).reshape(camera.lens.n_params, -1),
        ext_cols=None if ext is None else np.array(ext, dtype=np.intp),
        ext_w=_back(d.get("ext_w")), n_shared=S,
        C_classical=_back(d["C_classical"]).reshape(S, S),
        C_views=_back(d["C_views"]).reshape(S, S), sigma=_back_num(d["sigma"]),
        sums={k: (_back(B).reshape(9, S), _back(Z).reshape(9, 9))
              for k, (B, Z) in d["sums"].items()})


def _back_num(x) -> float:
    return float("nan") if x is None else float(x)


def _views(v: Views | None):
    if v is None:
        return None
    return {"object_points": [None if X is None else _arr(X) for X in v.object_points],
            "image_points": [None if u is None else _arr(u) for u in v.image_points],
            "image_size": list(v.image_size)}


def _views_back(d):
    if d is None:
        return None
    return Views([None if X is None else _back(X, (3,)) for X in d["object_points"]],
                 [None if u is None else _back(u, (2,)) for u in d["image_points"]],
                 tuple(d["image_size"]))


def _interval(d: dict) -> dict:
    return {n: [_num(lo), _num(hi)] for n, (lo, hi) in d.items()}


def _interval_back(d) -> dict:
    return {n: (_back_num(lo), _back_num(hi)) for n, (lo, hi) in (d or {}).items()}


def _std(d: dict) -> dict:
    return {n: _num(v) for n, v in d.items()}


def _std_back(d) -> dict:
    return {n: _back_num(v) for n, v in (d or {}).items()}


def _camera_result(cr) -> dict:
    return {
        "name": cr.name, "camera": _camera(cr.camera), "rms": _num(cr.rms),
        "per_view_rms": _arr(cr.per_view_rms),
        "residuals": [None if r is None else _arr(r) for r in cr.residuals],
        "outliers": [{"view": int(o.view), "index": None if o.index is None else int(o.index),
                      "reason": o.reason} for o in cr.outliers],
        "covariance": _arr(cr.covariance), "covariance_names": list(cr.covariance_names),
        "std": _std(cr.std), "covariance_views": _arr(cr.covariance_views),
        "std_views": _std(cr.std_views), "fixed": list(cr.fixed),
        "model_error": list(cr.model_error), "rms_all": _num(cr.rms_all),
        "rejected_regions": cr.rejected_regions, "validity": _clean(cr.validity),
        "initial_params": _arr(cr.initial_params), "projection": _projection(cr.projection),
        "views": _views(cr.views), "extrinsics_std": _std(cr.extrinsics_std),
        "extrinsics_std_views": _std(cr.extrinsics_std_views),
        "cross_validation": _clean(cr.cross_validation), "model_ranking": cr.model_ranking,
        "std_jackknife": _std(cr.std_jackknife),
        "profile_interval": _interval(cr.profile_interval),
        "profile_interval_views": _interval(cr.profile_interval_views),
    }


def _camera_result_back(d: dict, cls):
    cam = _camera_back(d["camera"])
    k = len(d["covariance_names"])
    return cls(
        name=d["name"], camera=cam, rms=_back_num(d["rms"]),
        per_view_rms=_back(d["per_view_rms"]),
        residuals=[None if r is None else _back(r, (2,)) for r in d["residuals"]],
        outliers=[Outlier(o["view"], o["index"], o["reason"]) for o in d["outliers"]],
        covariance=_back(d["covariance"]).reshape(k, k),
        covariance_names=tuple(d["covariance_names"]), std=_std_back(d["std"]),
        covariance_views=_back(d["covariance_views"]).reshape(k, k),
        std_views=_std_back(d["std_views"]), fixed=tuple(d["fixed"]),
        model_error=list(d["model_error"]), rms_all=_back_num(d["rms_all"]),
        rejected_regions=d["rejected_regions"], validity=d["validity"],
        initial_params=_back(d["initial_params"]),
        projection=_projection_back(d["projection"], cam), views=_views_back(d["views"]),
        extrinsics_std=_std_back(d["extrinsics_std"]),
        extrinsics_std_views=_std_back(d["extrinsics_std_views"]),
        cross_validation=d["cross_validation"], model_ranking=d["model_ranking"],
        std_jackknife=_std_back(d["std_jackknife"]),
        profile_interval=_interval_back(d["profile_interval"]),
        profile_interval_views=_interval_back(d["profile_interval_views"]),
    )


def rig_result_to_dict(res) -> dict:
    """JSON types of a :class:`~camcal.calibration.result.RigResult` (see the module)."""
    from camcal._version import __version__

    names = res.rig.names
    return {
        "format": _FORMAT[0], "format_version": _FORMAT[1], "camcal_version": __version__,
        "cameras": [_camera_result(res.camera_results[n]) for n in names],
        "cam_from_rig": [_pose(res.rig.cam_from_rig[n]) for n in names],
        "rig_from_board": [_pose(p) for p in res.rig_from_board], "rms": _num(res.rms),
        "per_frame_rms": _arr(res.per_frame_rms), "covariance": _arr(res.covariance),
        "covariance_names": list(res.covariance_names),
        "covariance_views": _arr(res.covariance_views), "sigma": _num(res.sigma),
        "dof": int(res.dof), "status": res.status, "message": res.message,
        "iterations": int(res.iterations), "cost": _num(res.cost),
        "stages": [{"name": s.name, "free": list(s.free), "status": s.status,
                    "iterations": int(s.iterations), "rms": _num(s.rms)} for s in res.stages],
        "warnings": list(res.warnings), "model_error": list(res.model_error),
        "fallbacks": list(res.fallbacks),
        "board_warp": None if res.board_warp is None else [float(v) for v in res.board_warp],
        "board_warp_std": _std(res.board_warp_std),
        "board_warp_std_views": _std(res.board_warp_std_views),
        "regularization_share": None if res.regularization_share is None
        else _num(res.regularization_share),
    }


def rig_result_from_dict(d: dict, cls, camera_cls, stage_cls):
    """The :class:`~camcal.calibration.result.RigResult` that :func:`rig_result_to_dict`
    wrote.

    Raises
    ------
    FormatError
        A newer format, or a missing or malformed field (named).
    """
    version = d.get("format_version")
    if not isinstance(version, int) or version > _FORMAT[1]:
        raise FormatError(f"camcal result format_version {version!r}: this camcal reads up to "
                          f"{_FORMAT[1]}; upgrade camcal")
    try:
        crs = [_camera_result_back(c, camera_cls) for c in d["cameras"]]
        names = [cr.name for cr in crs]
        poses = {n: _pose_back(p) for n, p in zip(names, d["cam_from_rig"], strict=True)}
        k = len(d["covariance_names"])
        return cls(
            rig=Rig({cr.name: cr.camera for cr in crs}, poses),
            rig_from_board=[_pose_back(p) for p in d["rig_from_board"]],
            rms=_back_num(d["rms"]), per_frame_rms=_back(d["per_frame_rms"]),
            covariance=_back(d["covariance"]).reshape(k, k),
            covariance_names=tuple(d["covariance_names"]),
            covariance_views=_back(d["covariance_views"]).reshape(k, k),
            sigma=_back_num(d["sigma"]), dof=int(d["dof"]), status=d["status"],
            message=d["message"], iterations=int(d["iterations"]), cost=_back_num(d["cost"]),
            camera_results={cr.name: cr for cr in crs},
            stages=[stage_cls(s["name"], tuple(s["free"]), s["status"], int(s["iterations"]),
                              _back_num(s["rms"])) for s in d["stages"]],
            warnings=list(d["warnings"]), model_error=list(d["model_error"]),
            fallbacks=list(d.get("fallbacks", [])),
            board_warp=None if d.get("board_warp") is None else tuple(d["board_warp"]),
            board_warp_std=_std_back(d.get("board_warp_std")),
            board_warp_std_views=_std_back(d.get("board_warp_std_views")),
            regularization_share=d.get("regularization_share"))
    except (KeyError, TypeError, ValueError, IndexError) as exc:
        raise FormatError(f"malformed camcal result: {type(exc).__name__}: {exc}") from None
