"""A camera rig: named cameras rigidly mounted together.

Each camera ``c`` has its intrinsics (a :class:`camcal.Camera`) and its pose ``cam_from_rig[c]``
(``X_cam = R X_rig + t``). The first camera defines the rig frame: its ``cam_from_rig`` is the
identity. Poses between cameras follow by composition,
``b_from_a = cam_from_rig[b] @ cam_from_rig[a].inverse()``.
"""

from __future__ import annotations

from collections.abc import Mapping

import numpy as np

from camcal.camera import Camera
from camcal.errors import InputError
from camcal.geometry.pose import Pose

__all__ = ["Rig"]

_EYE = np.eye(3)
_RIG_FRAME_TOL = 1e-9 + 1e-5 * _EYE


class Rig:
    """Cameras by name plus each camera's pose in the rig frame.

    Parameters
    ----------
    cameras : mapping name -> Camera
        In order; the first camera defines the rig frame.
    cam_from_rig : mapping name -> Pose, optional
        One pose per camera (the first must be the identity; it is checked to 1e-9). Missing:
        every camera at the rig origin (identity), which is only useful for a single camera.

    Raises
    ------
    InputError
        No cameras, a name that is not a non-empty string, a value that is not a Camera or Pose,
        names that differ between the two mappings, or a first camera that is not at the origin.
    """

    def __init__(self, cameras: Mapping[str, Camera],
                 cam_from_rig: Mapping[str, Pose] | None = None):
        if not isinstance(cameras, Mapping) or not cameras:
            raise InputError("a Rig needs a mapping of camera name -> Camera with at least one "
                             "camera")
        names = list(cameras)
        for n in names:
            if not isinstance(n, str) or not n:
                raise InputError(f"camera names must be non-empty strings, got {n!r}")
            if not isinstance(cameras[n], Camera):
                raise InputError(f"cameras[{n!r}] is a {type(cameras[n]).__name__}, not a Camera")
        if cam_from_rig is None:
            cam_from_rig = {n: Pose.identity() for n in names}
        if not isinstance(cam_from_rig, Mapping) or set(cam_from_rig) != set(names):
            got = list(cam_from_rig) if isinstance(cam_from_rig, Mapping) else cam_from_rig
            raise InputError(f"cam_from_rig must have one Pose per camera {names}, got {got}")
        for n in names:
            if not isinstance(cam_from_rig[n], Pose):
                raise InputError(f"cam_from_rig[{n!r}] is a {type(cam_from_rig[n]).__name__}, "
                                 "not a Pose")
        first = cam_from_rig[names[0]]
        # np.allclose's test (atol 1e-9, rtol 1e-5 of the identity's entries), without its
        # argument handling (a calibration builds its rig once per call)
        if not (np.all(np.abs(first.R - _EYE) <= _RIG_FRAME_TOL) and (
                np.abs(first.t).max() <= 1e-9)):
            raise InputError(
                f"the first camera ({names[0]!r}) defines the rig frame, so its cam_from_rig must "
                "be the identity; express the other poses relative to it (b_from_a = "
                "cam_from_rig[b] @ cam_from_rig[a].inverse())"
            )
        self._cameras = {n: cameras[n] for n in names}
        self._cam_from_rig = {n: cam_from_rig[n] for n in names}

    @property
    def names(self) -> tuple[str, ...]:
        """Camera names in order (the first defines the rig frame)."""
        return tuple(self._cameras)

    @property
    def cameras(self) -> dict[str, Camera]:
        return dict(self._cameras)

    @property
    def cam_from_rig(self) -> dict[str, Pose]:
        return dict(self._cam_from_rig)

    def _name(self, name: str) -> str:
        if name not in self._cameras:
            raise InputError(f"the rig has no camera {name!r}; its cameras are: "
                             f"{', '.join(self._cameras)}")
        return name

    def camera(self, name: str) -> Camera:
        """The intrinsics of camera ``name``."""
        return self._cameras[self._name(name)]

    def pose(self, a: str, b: str) -> Pose:
        """``b_from_a``: maps points in camera ``a``'s frame to camera ``b``'s frame."""
        return self._cam_from_rig[self._name(b)] @ self._cam_from_rig[self._name(a)].inverse()

    def baseline(self, a: str, b: str) -> float:
        """Distance between the optical centres of cameras ``a`` and ``b`` (the target's unit)."""
        return float(np.linalg.norm(self.pose(a, b).t))

    def __len__(self) -> int:
        return len(self._cameras)

    def __iter__(self):
        return iter(self._cameras)

    def __eq__(self, other) -> bool:
        return (isinstance(other, Rig) and self.names == other.names
                and all(self._cameras[n] == other._cameras[n] for n in self.names)
                and all(np.array_equal(self._cam_from_rig[n].matrix, other._cam_from_rig[n].matrix)
                        for n in self.names))

    def __repr__(self) -> str:
        parts = []
        for n in self.names[1:]:
            parts.append(f"{n}: baseline {self.baseline(self.names[0], n):.6g}")
        extra = f"; {', '.join(parts)}" if parts else ""
        return f"<Rig {', '.join(f'{n} ({c.model})' for n, c in self._cameras.items())}{extra}>"
