"""What the report reads of a calibration result, as :class:`typing.Protocol` classes.

The report sits below the calibration: it never imports :mod:`camcal.calibration`, it reads a
result by these attributes (duck typing). :class:`camcal.calibration.result.RigResult` and its
:class:`~camcal.calibration.result.CameraResult` have them; a
:class:`~camcal.calibration.result.CalibrationResult` (one camera) is read through its
``rig_result``. A single camera is the rig of one: the report has one path for both.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from typing import Protocol

import numpy as np

from camcal.camera import Camera
from camcal.rig import Rig

__all__ = ["CameraPart", "Observed", "OutlierLike", "Projection", "Result"]


class OutlierLike(Protocol):
    """A rejected corner (``index``) or a dropped view (``index`` None) of frame ``view``."""

    view: int
    index: int | None
    reason: str


class Observed(Protocol):
    """The validated input of one camera, one entry per frame (None where it did not see the
    board)."""

    object_points: Sequence[np.ndarray | None]
    image_points: Sequence[np.ndarray | None]


class Projection(Protocol):
    """What the projection-uncertainty maps propagate."""

    def sigma_of(self, pixels, distance=None, which: str = "classical") -> np.ndarray: ...


class CameraPart(Protocol):
    """One camera's part of a result (``RigResult.camera_results[name]``); every per-view
    attribute has one entry per frame of the rig."""

    name: str
    camera: Camera
    rms: float
    per_view_rms: np.ndarray
    residuals: Sequence[np.ndarray | None]
    outliers: Sequence[OutlierLike]
    covariance: np.ndarray
    covariance_names: tuple
    covariance_views: np.ndarray
    std: Mapping[str, float]
    std_views: Mapping[str, float]
    fixed: tuple
    rms_all: float
    rejected_regions: str
    views: Observed | None
    projection: Projection | None
    extrinsics_std: Mapping[str, float]
    profile_interval: Mapping[str, tuple]


class Result(Protocol):
    """A calibration of any number of cameras (``RigResult``)."""

    rig: Rig
    rig_from_board: Sequence
    camera_results: Mapping[str, CameraPart]
    sigma: float
    dof: int
    status: str
    message: str
    warnings: Sequence[str]
    model_error: Sequence[str]
