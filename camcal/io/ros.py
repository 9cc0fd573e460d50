"""ROS ``camera_info`` YAML, as written by ``camera_calibration`` and read by
``camera_calibration_parsers`` (``image_width``, ``camera_matrix``, ``distortion_model``,
``distortion_coefficients``, ``rectification_matrix``, ``projection_matrix``), emitted through
PyYAML so that any camera name is written safely.

ROS pixels follow OpenCV's (the centre of the top-left pixel is (0, 0)), so no shift. For a
monocular camera the rectification is the identity and the projection matrix is ``[K | 0]``;
each camera of a stereo pair has its rectifying rotation ``R`` and its rectified projection
``P`` (see :mod:`camcal.io.rig`).
"""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path

import numpy as np

from camcal import models
from camcal.errors import FormatError, InputError
from camcal.geometry import so3
from camcal.geometry.pose import Pose
from camcal.io._common import (
    CameraFile,
    FlowList,
    as_float,
    as_int,
    as_size,
    as_str,
    dump_yaml,
    need,
)
from camcal.io._rigfile import (
    RigFile,
    RigRectification,
    make_rig,
    not_held,
    per_camera_paths,
    pose_from_rectification,
    why_not,
)
from camcal.io._table import camcal_model_for, family_members, fit_to_format, make_camera

__all__ = ["dumps", "from_mapping", "read_matrix", "sniff", "to_mapping"]


def _matrix(a: np.ndarray) -> dict:
    a = np.asarray(a, dtype=np.float64)
    a = a.reshape(1, -1) if a.ndim == 1 else a
    return {"rows": int(a.shape[0]), "cols": int(a.shape[1]),
            "data": FlowList(float(v) for v in a.ravel())}


def to_mapping(cf: CameraFile, camera_name: str = "camera", R=None, P=None) -> dict:
    """The camera_info mapping of ``cf``; ``R`` (3x3) and ``P`` (3x4) default to a monocular
    camera's identity and ``[K | 0]``."""
    cam = cf.camera
    row, dist = fit_to_format(cam, "ros")
    w, h = cam.image_size
    K = cam.K
    return {
        "image_width": int(w),
        "image_height": int(h),
        "camera_name": str(camera_name),
        "camera_matrix": _matrix(K),
        "distortion_model": row.name,
        "distortion_coefficients": _matrix(dist.reshape(1, -1)),
        "rectification_matrix": _matrix(np.eye(3) if R is None else R),
        "projection_matrix": _matrix(np.hstack([K, np.zeros((3, 1))]) if P is None else P),
    }


def dumps(cf: CameraFile, camera_name: str = "camera", R=None, P=None) -> str:
    """ROS camera_info YAML text for ``cf``."""
    return dump_yaml(to_mapping(cf, camera_name, R, P))


def read_matrix(d: dict, key: str, source: str, size: int | None = None) -> np.ndarray:
    """A camera_info matrix (``rows``, ``cols``, ``data``, or a flat list) as a flat array."""
    m = need(d, key, source)
    if isinstance(m, dict):
        data = as_float(need(m, "data", source, key + "."), f"{key}.data", source)
        rows = as_int(m.get("rows", 1), f"{key}.rows", source, 0, 1 << 20)
        cols = as_int(m.get("cols", data.size), f"{key}.cols", source, 0, 1 << 20)
        if rows * cols != data.size:
            raise FormatError(f"{source}: {key} says {rows}x{cols} but holds {data.size} values")
    else:
        # camera_info messages dumped with ``rostopic echo`` hold flat lists (K, D)
        data = as_float(m, key, source)
    if size is not None and data.size != size:
        raise FormatError(f"{source}: {key} must hold {size} values, got {data.size}")
    return data


def from_mapping(d: dict, source: str) -> CameraFile:
    """Parse a ROS camera_info mapping."""
    K = read_matrix(d, "camera_matrix", source, 9).reshape(3, 3)
    # camera_calibration_parsers reads a file without distortion_model as plumb_bob
    name = as_str(d.get("distortion_model", "plumb_bob"), "distortion_model", source)
    model = camcal_model_for("ros", name, source, "distortion_model")
    lens = models.get(model)
    dist = read_matrix(d, "distortion_coefficients", source)
    if dist.size < lens.n_dist:
        # Shorter vectors of the model's family exist in the wild (plumb_bob with 4 or 0
        # coefficients): the missing trailing coefficients are zero, exactly as OpenCV reads a
        # shorter distCoeffs.
        lengths = {models.get(m).n_dist for m in family_members(lens.family or lens.name)}
        if dist.size not in lengths:
            raise FormatError(
                f"{source}: {name} needs {lens.n_dist} coefficients, distortion_coefficients "
                f"has {dist.size}"
            )
        dist = np.concatenate([dist, np.zeros(lens.n_dist - dist.size)])
    if not (K[1, 0] == 0 and K[2, 0] == 0 and K[2, 1] == 0 and K[2, 2] == 1):
        raise FormatError(f"{source}: camera_matrix must be [[fx, s, cx], [0, fy, cy], [0, 0, 1]]")
    size = as_size(need(d, "image_width", source), need(d, "image_height", source), source)
    cam = make_camera(model, K[0, 0], K[1, 1], K[0, 2], K[1, 2], K[0, 1], dist, size, source)
    return CameraFile(camera=cam, format="ros")


def sniff(d: dict) -> bool:
    """Whether a parsed mapping is a ROS camera_info file."""
    cm = d.get("camera_matrix")
    return "image_width" in d and isinstance(cm, dict) and "data" in cm and "dt" not in cm


# --- a stereo pair: one file per camera ----------------------------------------------------


def pair_files(rf: RigFile, rectify, dest: Path) -> dict[Path, str]:
    """File path -> camera_info text of each camera of a one- or two-camera rig; ``rectify()``
    gives the pair's rectification (R, P of each camera)."""
    rig = rf.rig
    if len(rig) > 2:
        raise not_held("ros", f"ROS camera_info holds one camera or a stereo pair, the rig "
                      f"has {len(rig)} cameras")
    paths = _ros_paths(rig.names, dest)
    for n in rig.names:
        try:
            to_mapping(CameraFile(rig.camera(n)), n)
        except FormatError as exc:
            raise not_held("ros", f"camera {n!r}: {why_not(exc)}") from None
    if len(rig) == 1:
        n = rig.names[0]
        return {paths[n]: dumps(CameraFile(rig.camera(n)), n)}
    rect = rectify()
    a, b = rig.names
    if tuple(rect.names) != (a, b):
        raise InputError(f"the rectification is of {rect.names}, the rig's pair is {(a, b)}")
    if abs(rect.P1[0, 3]) > 0 or abs(rect.P1[1, 3]) > 0:
        raise InputError("the rectification's P1 must be [K' | 0] (the first rectified camera "
                         "at the origin), as cv2.stereoRectify gives it")
    implied = pose_from_rectification(rect)
    pose = rig.pose(a, b)
    scale = max(np.linalg.norm(pose.t), 1e-300)
    if (np.linalg.norm(so3.log(implied.R @ pose.R.T)) > 1e-9
            or np.linalg.norm(implied.t - pose.t) > 1e-9 * scale):
        raise InputError(
            "the rectification does not belong to this rig (its R and P imply another pose "
            "between the cameras); compute it from this rig with camcal.stereo_rectify"
        )
    out = {}
    for n, R, P in ((a, rect.R1, rect.P1), (b, rect.R2, rect.P2)):
        out[paths[n]] = dumps(CameraFile(rig.camera(n)), n, R, P)
    return out


def _ros_paths(names: Sequence[str], dest: Path) -> dict[str, Path]:
    return per_camera_paths(names, dest, ".yaml", "ROS keeps one camera_info file per camera",
                            (".yaml", ".yml"))


def pair_from_mappings(maps: list[tuple[dict, str, Path]]) -> RigFile:
    """The rig of a ROS stereo pair: ``(mapping, source, path)`` of each camera_info file; the
    pose between the cameras from their R and P."""
    src = " + ".join(s for _, s, _ in maps)
    if len(maps) != 2:
        raise FormatError(f"{src}: a ROS stereo pair is two camera_info files, got {len(maps)}")
    entries = []
    for d, s, p in maps:
        cam = from_mapping(d, s).camera
        name = d.get("camera_name")
        name = as_str(name, "camera_name", s) if name is not None else p.stem
        R = read_matrix(d, "rectification_matrix", s, 9).reshape(3, 3)
        P = read_matrix(d, "projection_matrix", s, 12).reshape(3, 4)
        entries.append((name, cam, R, P, s))
    firsts = [e for e in entries if e[3][0, 3] == 0 and e[3][1, 3] == 0]
    if len(firsts) != 1:
        raise FormatError(
            f"{src}: in a ROS stereo pair the first camera's projection_matrix has zero "
            "translation (P[0, 3] = P[1, 3] = 0) and the second's holds the baseline; "
            f"{'both' if len(firsts) == 2 else 'neither'} do"
        )
    first = firsts[0]
    second = entries[1] if entries[0] is first else entries[0]
    if first[0] == second[0]:
        names = (Path(first[4]).stem, Path(second[4]).stem)
    else:
        names = (first[0], second[0])
    rect = RigRectification(names, first[2], second[2], first[3], second[3], None)
    try:
        pose = pose_from_rectification(rect)
    except (np.linalg.LinAlgError, InputError):
        raise FormatError(f"{src}: the projection matrices' left 3x3 blocks must be "
                          "invertible intrinsics with rotations as rectification_matrix") from None
    rig = make_rig({names[0]: first[1], names[1]: second[1]},
                    {names[0]: Pose.identity(), names[1]: pose}, src)
    return RigFile(rig=rig, format="ros", rectification=rect)
