"""Basalt's ``calibration.json``: the cereal JSON of ``basalt::Calibration`` (Usenko, Demmel,
Schubert, Stueckler & Cremers, "Visual-Inertial Mapping with Non-Linear Factor Recovery", RA-L
2020; basalt-headers ``serialization/headers_serialization.h``)::

    {"value0": {
        "T_imu_cam": [{"px": .., "py": .., "pz": .., "qx": .., "qy": .., "qz": .., "qw": ..}],
        "intrinsics": [{"camera_type": "ds",
                        "intrinsics": {"fx": .., "fy": .., "cx": .., "cy": .., "xi": ..,
                                       "alpha": ..}}],
        "resolution": [[width, height]],
        "calib_accel_bias": [9 values], "calib_gyro_bias": [12 values],
        "imu_update_rate": .., "accel_noise_std": [3], "gyro_noise_std": [3],
        "accel_bias_std": [3], "gyro_bias_std": [3], "cam_time_offset_ns": 0, "vignette": []
    }}

One entry per camera in each list. ``T_imu_cam`` is each camera's pose in the IMU frame
(``imu_from_cam``: ``X_imu = R X_cam + p``), the rotation a unit quaternion with the scalar
last (Eigen's coefficient order). ``camera_type`` is the model's Basalt name
(``Model.formats["basalt"]``: ``pinhole``, ``kb4`` = camcal ``fisheye``, ``ds``, ``eucm``,
``ucm``) and the ``intrinsics`` keys are the model's parameters as Basalt names them, which are
camcal's (``Model.format_layout("basalt")``; Basalt's ``ucm`` is camcal's ``alpha`` form, not
Mei's ``xi``). Basalt's pixels are OpenCV's (no shift); it has no skew.

camcal calibrates cameras, not the IMU: a file camcal writes puts the IMU frame at the first
camera (its ``T_imu_cam`` the identity, the others its ``cam_from_rig`` inverted), and the IMU
values Basalt's reader requires are written as zeros (biases and noise) and 200 Hz - replace
them with the IMU's own calibration before running Basalt's visual-inertial odometry. Reading
keeps the cameras and their poses relative to the first camera (camcal's rig frame); the IMU
values are not kept. Basalt names no cameras: they are ``cam0``, ``cam1``, ...
"""

from __future__ import annotations

import numpy as np

from camcal import models
from camcal.errors import FormatError, InputError
from camcal.geometry import so3
from camcal.geometry.pose import Pose
from camcal.io._common import (
    CameraFile,
    as_float,
    as_size,
    as_str,
    dump_json,
    load_json,
    need,
)
from camcal.io._rigfile import RigFile, make_rig, not_held, pose_or_error, why_not
from camcal.io._table import camcal_model_for, file_values, fit_to_format, make_camera
from camcal.rig import Rig

__all__ = ["dumps", "from_mapping", "loads", "rig_dumps", "rig_from_mapping", "sniff"]

_POSE_KEYS = ("px", "py", "pz", "qx", "qy", "qz", "qw")
#: The IMU part of ``basalt::Calibration``, which Basalt's reader requires: written so.
_IMU_PLACEHOLDER = {
    "calib_accel_bias": [0.0] * 9,
    "calib_gyro_bias": [0.0] * 12,
    "imu_update_rate": 200.0,
    "accel_noise_std": [0.0] * 3,
    "gyro_noise_std": [0.0] * 3,
    "accel_bias_std": [0.0] * 3,
    "gyro_bias_std": [0.0] * 3,
    "cam_time_offset_ns": 0,
    "vignette": [],
}


def sniff(d: dict) -> bool:
    """Whether a parsed JSON object is a Basalt calibration (cereal's ``value0`` wrapper)."""
    return "value0" in d and "format_version" not in d


def _pose_mapping(pose: Pose) -> dict:
    w, x, y, z = so3.matrix_to_quaternion(pose.R)
    return dict(zip(_POSE_KEYS, (float(v) for v in (*pose.t, x, y, z, w)), strict=True))


def _camera_mapping(cam) -> tuple[dict, list[int]]:
    row, dist = fit_to_format(cam, "basalt")
    lens = models.get(row.model)
    values = file_values(cam, row, dist)
    intr = {k: float(v) for k, v in zip(lens.format_layout("basalt"), values, strict=True)}
    return {"camera_type": row.name, "intrinsics": intr}, [int(s) for s in cam.image_size]


def _document(cams: list, poses: list[Pose]) -> str:
    entries = [_camera_mapping(c) for c in cams]
    value0 = {
        "T_imu_cam": [_pose_mapping(p) for p in poses],
        "intrinsics": [e for e, _ in entries],
        "resolution": [r for _, r in entries],
        **_IMU_PLACEHOLDER,
    }
    return dump_json({"value0": value0}) + "\n"


def dumps(cf: CameraFile) -> str:
    """Basalt calibration text of one camera (``T_imu_cam`` the identity)."""
    return _document([cf.camera], [Pose.identity()])


def rig_dumps(rf: RigFile) -> str:
    """Basalt calibration text of a rig: the IMU frame at the first camera."""
    rig: Rig = rf.rig
    cams = []
    for n in rig.names:
        try:
            fit_to_format(rig.camera(n), "basalt")
        except FormatError as exc:
            raise not_held("basalt", f"camera {n!r}: {why_not(exc)}") from None
        cams.append(rig.camera(n))
    return _document(cams, [rig.cam_from_rig[n].inverse() for n in rig.names])


def _list(v0: dict, key: str, src: str) -> list:
    v = need(v0, key, src, "value0.")
    if not isinstance(v, list) or not v:
        raise FormatError(f"{src}: value0.{key} must be a list with one entry per camera")
    return v


def _camera(entry, size_v, i: int, src: str):
    where = f"value0.intrinsics[{i}]"
    if not isinstance(entry, dict):
        raise FormatError(f"{src}: {where} must be a mapping with camera_type and intrinsics")
    name = as_str(need(entry, "camera_type", src, where + "."), where + ".camera_type", src)
    model = camcal_model_for("basalt", name, src, where + ".camera_type")
    lens = models.get(model)
    intr = need(entry, "intrinsics", src, where + ".")
    if not isinstance(intr, dict):
        raise FormatError(f"{src}: {where}.intrinsics must be a mapping "
                          f"({', '.join(lens.format_layout('basalt'))})")
    values = [as_float(need(intr, k, src, where + ".intrinsics."), f"{where}.intrinsics.{k}",
                       src, 1)[0] for k in lens.format_layout("basalt")]
    if not isinstance(size_v, list) or len(size_v) != 2:
        raise FormatError(f"{src}: value0.resolution[{i}] must be [width, height], got "
                          f"{size_v!r}")
    size = as_size(size_v[0], size_v[1], src, f"value0.resolution[{i}]")
    try:
        p = lens.from_format("basalt", values)
    except InputError as exc:
        raise FormatError(f"{src}: {where}.intrinsics: {exc}") from None
    return make_camera(model, *p[:5], p[5:], size, src)


def _imu_from_cam(m, i: int, src: str) -> Pose:
    where = f"value0.T_imu_cam[{i}]"
    if not isinstance(m, dict):
        raise FormatError(f"{src}: {where} must be a mapping of {', '.join(_POSE_KEYS)}")
    px, py, pz, qx, qy, qz, qw = (
        as_float(need(m, k, src, where + "."), f"{where}.{k}", src, 1)[0] for k in _POSE_KEYS)
    q = np.array([qw, qx, qy, qz])
    norm = np.linalg.norm(q) if np.max(np.abs(q)) <= 2.0 else np.inf  # no overflow warning
    if abs(norm - 1.0) > 1e-6:
        shown = f"{norm:.6g}" if np.isfinite(norm) else "far from 1"
        raise FormatError(f"{src}: {where}: qx, qy, qz, qw must be a unit quaternion, its norm "
                          f"is {shown}")
    return pose_or_error(so3.quaternion_to_matrix(q), [px, py, pz], where, src)


def rig_from_mapping(d: dict, src: str) -> RigFile:
    """The cameras of a Basalt calibration (``cam0``, ``cam1``, ...) with their poses relative
    to the first."""
    v0 = need(d, "value0", src)
    if not isinstance(v0, dict):
        raise FormatError(f"{src}: value0 must be a mapping (Basalt's calibration)")
    intr = _list(v0, "intrinsics", src)
    res = _list(v0, "resolution", src)
    T = v0.get("T_imu_cam", [{"px": 0, "py": 0, "pz": 0, "qx": 0, "qy": 0, "qz": 0, "qw": 1}])
    if not isinstance(T, list) or len({len(intr), len(res), len(T)}) != 1:
        raise FormatError(
            f"{src}: value0.intrinsics, value0.resolution and value0.T_imu_cam must have one "
            f"entry per camera (got {len(intr)}, {len(res)} and "
            f"{len(T) if isinstance(T, list) else T!r})"
        )
    names = [f"cam{i}" for i in range(len(intr))]
    cams = {n: _camera(e, r, i, src) for i, (n, e, r) in enumerate(zip(names, intr, res,
                                                                       strict=True))}
    imu_from = [_imu_from_cam(m, i, src) for i, m in enumerate(T)]
    poses = {n: p.inverse() @ imu_from[0] for n, p in zip(names, imu_from, strict=True)}
    poses[names[0]] = Pose.identity()
    return RigFile(rig=make_rig(cams, poses, src), format="basalt")


def from_mapping(d: dict, src: str) -> CameraFile:
    """The first camera of a Basalt calibration."""
    rf = rig_from_mapping(d, src)
    return CameraFile(camera=rf.rig.camera(rf.rig.names[0]), format="basalt")


def loads(text: str, src: str) -> CameraFile:
    return from_mapping(load_json(text, src), src)
