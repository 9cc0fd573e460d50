"""The records a rig file reads into and writes from (:class:`RigFile`,
:class:`RigRectification`) and what every rig format shares: the error for a rig a format
cannot hold, the pose a stereo rectification implies, checked matrices and poses."""

from __future__ import annotations

from dataclasses import field
from pathlib import Path

import numpy as np

from camcal._dataclass import dataclass
from camcal.errors import FormatError, InputError
from camcal.geometry.pose import Pose
from camcal.io._common import as_float
from camcal.rig import Rig

__all__ = [
    "POSE_SIGMA_NAMES",
    "RigFile",
    "RigNotHeld",
    "RigRectification",
    "as_rectification",
    "make_rig",
    "not_held",
    "per_camera_paths",
    "pose_from_rectification",
    "pose_or_error",
    "rows",
    "why_not",
]

#: Names of the one-sigma values of a camera's pose relative to the first camera: rotation
#: vector components in degrees, translation in the target's unit.
POSE_SIGMA_NAMES: tuple[str, ...] = ("rx", "ry", "rz", "tx", "ty", "tz")


@dataclass(frozen=True, eq=False)
class RigRectification:
    """A stereo rectification as a file holds it (the attributes of ``cv2.stereoRectify``).

    Attributes
    ----------
    names : (str, str)
        The first and second camera.
    R1, R2 : (3, 3) arrays
        Rotations from each camera's frame to its rectified frame.
    P1, P2 : (3, 4) arrays
        Projections of the rectified views in the first rectified frame.
    Q : (4, 4) array or None
        Disparity-to-depth matrix (ROS files do not hold it).
    """

    names: tuple[str, str]
    R1: np.ndarray
    R2: np.ndarray
    P1: np.ndarray
    P2: np.ndarray
    Q: np.ndarray | None = None

    def __eq__(self, other) -> bool:
        if not isinstance(other, RigRectification) or tuple(self.names) != tuple(other.names):
            return False
        pairs = [(self.R1, other.R1), (self.R2, other.R2), (self.P1, other.P1),
                 (self.P2, other.P2)]
        if (self.Q is None) != (other.Q is None):
            return False
        if self.Q is not None:
            pairs.append((self.Q, other.Q))
        return all(np.array_equal(a, b) for a, b in pairs)

    __hash__ = None


@dataclass(frozen=True, eq=False)
class RigFile:
    """A rig and what a file says about its calibration.

    Attributes
    ----------
    rig : Rig
    format : str
        Key of :data:`RIG_FORMATS`.
    std : dict name -> dict, optional
        One-sigma values per camera: intrinsics by parameter name, the pose relative to the
        first camera by :data:`POSE_SIGMA_NAMES` (degrees, target's unit).
    rms : float, optional
        RMS reprojection error over all cameras, pixels.
    per_camera_rms : dict name -> float, optional
    n_frames : int, optional
    target : str, optional
    rectification : RigRectification, optional
    overlaps : dict name -> tuple of names, optional
        Cameras whose fields of view overlap (Kalibr's ``cam_overlaps``).
    camcal_version, date : str, optional
    calibration : dict, optional
        What the calibration found beyond the rig (native files only), as plain lists and
        numbers: ``frames`` (each frame's ``rig_from_board`` and the image each camera saw
        it in), ``corners`` (each camera's corners file), ``outliers``, ``fixed``,
        ``noise_sigma``, ``dof``, ``covariance``, ``warnings``; see :mod:`camcal.io.native`.
    source : tuple of Path
        The file(s) it was read from.
    """

    rig: Rig
    format: str = "native"
    std: dict[str, dict[str, float]] | None = None
    rms: float | None = None
    per_camera_rms: dict[str, float] | None = None
    n_frames: int | None = None
    target: str | None = None
    rectification: RigRectification | None = None
    overlaps: dict[str, tuple[str, ...]] | None = None
    camcal_version: str | None = None
    date: str | None = None
    calibration: dict | None = None
    source: tuple[Path, ...] = field(default=())

    def __eq__(self, other) -> bool:
        keys = ("rig", "format", "std", "rms", "per_camera_rms", "n_frames", "target",
                "rectification", "overlaps", "calibration")
        return isinstance(other, RigFile) and all(
            getattr(self, k) == getattr(other, k) for k in keys
        )

    __hash__ = None


class RigNotHeld(FormatError):
    """The format cannot hold the rig; :func:`camcal.io.rig.save_rig` adds the formats that can."""

    def __init__(self, fmt: str, why: str):
        super().__init__(f"cannot write this rig as {fmt}: {why}")


def not_held(fmt: str, why: str) -> RigNotHeld:
    """The error for a rig ``fmt`` cannot hold, saying ``why``."""
    return RigNotHeld(fmt, why)


def why_not(exc: FormatError) -> str:
    return getattr(exc, "why", None) or str(exc)


def as_rectification(rig: Rig, rect) -> RigRectification:
    """A :class:`RigRectification` from anything with ``R1, R2, P1, P2`` (and ``Q``,
    ``names``), e.g. ``camcal.stereo_rectify``'s result or ``cv2.stereoRectify``'s arrays."""
    if isinstance(rect, RigRectification):
        return rect
    try:
        names = tuple(getattr(rect, "names", rig.names[:2]))
        arrays = [np.array(getattr(rect, k), dtype=np.float64) for k in ("R1", "R2", "P1", "P2")]
        Q = getattr(rect, "Q", None)
        Q = None if Q is None else np.array(Q, dtype=np.float64)
    except (AttributeError, TypeError, ValueError):
        raise InputError(
            "rectification must have R1, R2, P1, P2 (and Q) as camcal.stereo_rectify returns"
        ) from None
    shapes = [(3, 3), (3, 3), (3, 4), (3, 4)]
    if len(names) != 2 or any(a.shape != s for a, s in zip(arrays, shapes, strict=True)) or (
            Q is not None and Q.shape != (4, 4)):
        raise InputError("rectification must hold R1, R2 (3x3), P1, P2 (3x4) and Q (4x4) of "
                         "two cameras")
    for n in names:
        rig.camera(n)  # names the rig's cameras when it is not one of them
    return RigRectification(names, *arrays, Q)


def pose_from_rectification(rect: RigRectification) -> Pose:
    """``second_from_first`` implied by a rectification: with ``X_rect_i = R_i X_cam_i`` and
    rectified frames offset by ``c_i = K_i'^-1 P_i[:, 3]``, ``R = R2^T R1`` and
    ``t = R2^T (c2 - c1)``."""
    c1 = np.linalg.solve(rect.P1[:, :3], rect.P1[:, 3])
    c2 = np.linalg.solve(rect.P2[:, :3], rect.P2[:, 3])
    R = rect.R2.T @ rect.R1
    # the rotation of a file holds ~1e-16 of non-orthogonality: project it back
    U, _, Vt = np.linalg.svd(R)
    return Pose(U @ Vt, rect.R2.T @ (c2 - c1))


def per_camera_paths(names, dest: Path, suffix: str, what: str,
                     file_suffixes: tuple[str, ...] | None = None) -> dict[str, Path]:
    """Where a format that keeps one file per camera writes each: ``dest`` with ``{camera}``
    replaced by the name, else ``<name><suffix>`` in the folder ``dest``.

    Raises
    ------
    InputError
        ``dest`` names one file (ends in one of ``file_suffixes``, by default ``suffix``;
        ``what`` says why that cannot do), or a camera name is no file name.
    """
    text = str(dest)
    if "{camera}" in text:
        out = {n: Path(text.replace("{camera}", n)) for n in names}
    elif dest.suffix.lower() in (file_suffixes or (suffix,)):
        raise InputError(
            f"{what}; give a folder (writes "
            f"{', '.join(n + suffix for n in names)}) or a path with {{camera}} (e.g. "
            f"{dest.with_name(dest.stem + '_{camera}' + dest.suffix)}), not {dest.name}"
        )
    else:
        out = {n: dest / f"{n}{suffix}" for n in names}
    for n in names:
        if "/" in n or n in (".", ".."):
            raise InputError(f"camera name {n!r} cannot be a file name; rename the camera")
    return out


def rows(a, rows: int, cols: int, name: str, src: str) -> np.ndarray:
    return as_float(a, name, src, rows * cols).reshape(rows, cols)


def pose_or_error(R, t, name: str, src: str) -> Pose:
    try:
        return Pose(R, t)
    except InputError as exc:
        raise FormatError(f"{src}: {name}: {exc}") from None


def make_rig(cameras: dict, poses: dict, src: str) -> Rig:
    try:
        return Rig(cameras, poses)
    except InputError as exc:
        raise FormatError(f"{src}: {exc}") from None
