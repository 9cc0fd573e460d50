"""OpenCV ``FileStorage`` YAML, the layout of OpenCV's calibration sample.

Keys: ``image_width``, ``image_height``, ``camera_matrix`` (3x3 ``!!opencv-matrix``),
``distortion_coefficients`` (1xN, OpenCV order), plus ``avg_reprojection_error`` and
``nr_of_frames`` when known. camcal adds ``distortion_model`` (the camcal model name) so a fisheye
camera is not mistaken for ``opencv4``; a file without it holds ``cv::calibrateCamera``'s
``distCoeffs``, which OpenCV's calib3d defines by its elements (4, 5, 8, 12 or 14; 0 is a
pinhole): it is read as the model of the calib3d API (``Model.opencv_api``) with those
coefficients, and a file with ``fisheye_model`` set as the model of OpenCV's fisheye API.
``cv2.FileStorage(path, cv2.FILE_STORAGE_READ)`` reads what this writes.
"""

from __future__ import annotations

import numpy as np

from camcal import models
from camcal.camera import Camera
from camcal.errors import FormatError, InputError
from camcal.geometry import so3
from camcal.geometry.pose import Pose
from camcal.io._common import (
    CameraFile,
    FlowList,
    OpenCVMatrix,
    as_float,
    as_int,
    as_size,
    as_str,
    dump_opencv_yaml,
    need,
)
from camcal.io._rigfile import (
    RigFile,
    RigRectification,
    make_rig,
    not_held,
    pose_or_error,
)
from camcal.io._table import camcal_model_for, fit_to_format, make_camera
from camcal.rig import Rig

__all__ = ["dumps", "from_mapping", "read_matrix", "sniff"]


def _api_models(api: str) -> list[str]:
    """Registered models whose coefficients OpenCV's ``api`` takes (``Model.opencv_api``),
    fewest coefficients first."""
    out = [m for m in models.names() if models.get(m).opencv_api == api]
    return sorted(out, key=lambda m: models.get(m).n_dist)


def _calib3d_vectors() -> dict[int, str]:
    """OpenCV calib3d's own definition of a ``distCoeffs`` vector without a model name: its
    elements are the coefficients of the calib3d model that has exactly those (4, 5, 8, 12,
    14; none is a pinhole)."""
    return {models.get(m).n_dist: m for m in _api_models("calib3d")}


def dumps(cf: CameraFile) -> str:
    """OpenCV FileStorage YAML text for ``cf``."""
    cam = cf.camera
    row, dist = fit_to_format(cam, "opencv")
    if dist.size == 0:
        # cv2 reads an empty matrix awkwardly; five zeros mean the same to every OpenCV function.
        dist = np.zeros(5)
    w, h = cam.image_size
    d: dict = {
        "image_width": int(w),
        "image_height": int(h),
        "camera_matrix": OpenCVMatrix(cam.K),
        "distortion_model": row.name,
        "distortion_coefficients": OpenCVMatrix(dist.reshape(1, -1)),
    }
    if cf.rms is not None:
        d["avg_reprojection_error"] = float(cf.rms)
    if cf.n_views is not None:
        d["nr_of_frames"] = int(cf.n_views)
    return dump_opencv_yaml(d)


def read_matrix(d: dict, key: str, source: str, shape: tuple[int, int] | None = None):
    """An ``!!opencv-matrix`` (``rows``, ``cols``, ``data``) of ``d[key]`` as an array.

    Raises
    ------
    FormatError
        Missing, not a matrix mapping, sizes that disagree with the data, or not ``shape``;
        the message names the file and the key.
    """
    m = need(d, key, source)
    if not isinstance(m, dict):
        raise FormatError(f"{source}: {key} must be an !!opencv-matrix with rows, cols, data")
    rows = as_int(need(m, "rows", source, key + "."), f"{key}.rows", source, 0, 1 << 20)
    cols = as_int(need(m, "cols", source, key + "."), f"{key}.cols", source, 0, 1 << 20)
    data = as_float(need(m, "data", source, key + "."), f"{key}.data", source)
    if rows * cols != data.size:
        raise FormatError(f"{source}: {key} says {rows}x{cols} but holds {data.size} values")
    a = data.reshape(rows, cols)
    if shape is not None and a.shape != shape:
        raise FormatError(
            f"{source}: {key} must be {shape[0]}x{shape[1]}, got {a.shape[0]}x{a.shape[1]}"
        )
    return a


def check_k(K: np.ndarray, key: str, source: str) -> None:
    """``K`` must be ``[[fx, s, cx], [0, fy, cy], [0, 0, 1]]``."""
    if not (K[1, 0] == 0 and K[2, 0] == 0 and K[2, 1] == 0 and K[2, 2] == 1):
        raise FormatError(f"{source}: {key} must be [[fx, s, cx], [0, fy, cy], [0, 0, 1]]")


def model_for(name, dist: np.ndarray, source: str, key: str) -> str:
    """The camcal model of a distortion vector: by the file's model name, else by its length
    (OpenCV's convention)."""
    if name is None:
        vectors = _calib3d_vectors()
        if dist.size not in vectors:
            fisheye = ", ".join(models.get(m).formats["opencv"] for m in _api_models("fisheye"))
            raise FormatError(
                f"{source}: {key} has {dist.size} coefficients; OpenCV uses "
                f"{', '.join(str(n) for n in sorted(vectors) if n)} "
                f"(add distortion_model: {fisheye} for a fisheye camera)"
            )
        return vectors[dist.size]
    field = "distortion_model" + key[1:] if key.startswith("D") else "distortion_model"
    return camcal_model_for("opencv", as_str(name, field, source), source, field)


def from_mapping(d: dict, source: str) -> CameraFile:
    """Parse an OpenCV FileStorage mapping (already loaded from YAML)."""
    K = read_matrix(d, "camera_matrix", source, (3, 3))
    dist = read_matrix(d, "distortion_coefficients", source).reshape(-1)
    name = d.get("distortion_model")
    if name is None and d.get("fisheye_model"):
        # some tools mark cv::fisheye's D with a flag instead of a model name
        name = next(models.get(m).formats["opencv"] for m in _api_models("fisheye"))
    model = model_for(name, dist, source, "distortion_coefficients")
    check_k(K, "camera_matrix", source)
    size = as_size(need(d, "image_width", source), need(d, "image_height", source), source)
    cam = make_camera(model, K[0, 0], K[1, 1], K[0, 2], K[1, 2], K[0, 1], dist, size, source)
    rms = d.get("avg_reprojection_error")
    nv = d.get("nr_of_frames")
    return CameraFile(
        camera=cam,
        format="opencv",
        rms=None if rms is None else float(as_float(rms, "avg_reprojection_error", source, 1)[0]),
        n_views=None if nv is None else as_int(nv, "nr_of_frames", source),
    )


def sniff(text: str, d: dict) -> bool:
    """Whether a parsed mapping is an OpenCV FileStorage camera."""
    cm = d.get("camera_matrix")
    return text.startswith("%YAML:") or (isinstance(cm, dict) and "dt" in cm)


# --- OpenCV's stereo sample (rigs of two cameras) ----------------------------------------


def standard_models() -> set[str]:
    """OpenCV's standard model (its calib3d API), which its stereo functions and file assume
    (``D1``, ``D2`` as calib3d defines a ``distCoeffs`` vector)."""
    return set(_api_models("calib3d"))


def essential_fundamental(rig: Rig, a: str, b: str):
    """``E = [t]x R`` and ``F = K_b^-T E K_a^-1`` of ``b_from_a = (R, t)``, ``F`` scaled to
    ``F[2, 2] = 1`` as ``cv2.stereoCalibrate`` returns it (Hartley & Zisserman eq. 9.12)."""
    pose = rig.pose(a, b)
    E = so3.hat(pose.t) @ pose.R
    F = np.linalg.inv(rig.camera(b).K).T @ E @ np.linalg.inv(rig.camera(a).K)
    return E, (F / F[2, 2] if abs(F[2, 2]) > 1e-300 else F)


def stereo_parts(rf: RigFile, rect: RigRectification | None) -> tuple[dict, dict]:
    """The two mappings of OpenCV's stereo sample: intrinsics (``M1 D1 M2 D2``, and camcal's
    ``image_size``, ``distortion_model``, ``camera_name`` of each) and extrinsics (``R T E F``
    and, with ``rect``, ``R1 R2 P1 P2 Q``); RigNotHeld for a rig the file cannot hold."""
    rig = rf.rig
    if len(rig) != 2:
        raise not_held("opencv", f"OpenCV's stereo file holds two cameras, the rig has "
                      f"{len(rig)}")
    intr: dict = {}
    for i, n in enumerate(rig.names, start=1):
        cam = rig.camera(n)
        if cam.model not in standard_models():
            raise not_held("opencv", f"camera {n!r} is {cam.model}, and OpenCV's stereo "
                          "file (read by D's length) holds only OpenCV's standard model")
        dist = cam.dist if cam.dist.size else np.zeros(5)
        intr[f"M{i}"] = OpenCVMatrix(cam.K)
        intr[f"D{i}"] = OpenCVMatrix(dist.reshape(1, -1))
    for i, n in enumerate(rig.names, start=1):
        cam = rig.camera(n)
        if cam.image_size is not None:
            intr[f"image_size{i}"] = FlowList(int(s) for s in cam.image_size)
        intr[f"distortion_model{i}"] = cam.model
        intr[f"camera_name{i}"] = n
    a, b = rig.names
    pose = rig.pose(a, b)
    E, F = essential_fundamental(rig, a, b)
    ext: dict = {"R": OpenCVMatrix(pose.R), "T": OpenCVMatrix(pose.t.reshape(3, 1)),
                 "E": OpenCVMatrix(E), "F": OpenCVMatrix(F)}
    if rect is not None:
        if tuple(rect.names) != (a, b):
            raise InputError(f"the rectification is of {rect.names}, the rig's pair is {(a, b)}")
        for k in ("R1", "R2", "P1", "P2", "Q"):
            if getattr(rect, k) is not None:
                ext[k] = OpenCVMatrix(getattr(rect, k))
    return intr, ext


def _stereo_camera(d: dict, i: int, src: str, name: str) -> Camera:
    K = read_matrix(d, f"M{i}", src, (3, 3))
    check_k(K, f"M{i}", src)
    D = read_matrix(d, f"D{i}", src).reshape(-1)
    model = model_for(d.get(f"distortion_model{i}"), D, src, f"D{i}")
    if model not in standard_models():
        raise FormatError(f"{src}: distortion_model{i} {model} is not OpenCV's standard model")
    size = d.get(f"image_size{i}")
    if size is not None:
        if not isinstance(size, list) or len(size) != 2:
            raise FormatError(f"{src}: image_size{i} must be [width, height], got {size!r}")
        size = as_size(size[0], size[1], src, f"image_size{i}")
    return make_camera(model, K[0, 0], K[1, 1], K[0, 2], K[1, 2], K[0, 1], D, size, src)


def stereo_from_mapping(d: dict, src: str) -> RigFile:
    """Parse OpenCV's stereo sample (both files merged into ``d``)."""
    names = []
    for i in (1, 2):
        n = d.get(f"camera_name{i}")
        names.append(as_str(n, f"camera_name{i}", src) if n is not None else
                     ("left", "right")[i - 1])
    if names[0] == names[1]:
        raise FormatError(f"{src}: camera_name1 and camera_name2 are both {names[0]!r}")
    cams = {names[i - 1]: _stereo_camera(d, i, src, names[i - 1]) for i in (1, 2)}
    R = read_matrix(d, "R", src, (3, 3))
    T = read_matrix(d, "T", src).reshape(-1)
    if T.size != 3:
        raise FormatError(f"{src}: T must hold 3 values, got {T.size}")
    poses = {names[0]: Pose.identity(), names[1]: pose_or_error(R, T, "R, T", src)}
    rig = make_rig(cams, poses, src)
    rect = None
    if all(k in d for k in ("R1", "R2", "P1", "P2")):
        rect = RigRectification(
            (names[0], names[1]),
            read_matrix(d, "R1", src, (3, 3)), read_matrix(d, "R2", src, (3, 3)),
            read_matrix(d, "P1", src, (3, 4)), read_matrix(d, "P2", src, (3, 4)),
            read_matrix(d, "Q", src, (4, 4)) if "Q" in d else None,
        )
    return RigFile(rig=rig, format="opencv", rectification=rect)
