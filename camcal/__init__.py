"""camcal: geometric camera calibration.

The public names below are loaded on first use (PEP 562), so that ``import camcal`` (and the
command line's start, ``camcal --help``) does not pay for SciPy, OpenCV, rich or matplotlib until
a function that needs them is called. This module only lists names and where they live.
"""

from __future__ import annotations

import importlib
from typing import TYPE_CHECKING

from camcal._version import __version__  # noqa: F401  (listed in __all__)

#: Public name -> the module that defines it (loaded on first access).
_LAZY: dict[str, str] = {
    "CalibrationOptions": "camcal.calibration.options",
    "CalibrationResult": "camcal.calibration.result",
    "RigResult": "camcal.calibration.result",
    "calibrate": "camcal.calibration.driver",
    "calibrate_rig": "camcal.calibration.driver",
    "Camera": "camcal.camera",
    "compare": "camcal.comparison",
    "convert_model": "camcal.convert",
    "guide": "camcal.capture.guidance",
    "Detection": "camcal.detection",
    "batch": "camcal.fleet",
    "check_board_size": "camcal.detection",
    "detect": "camcal.detection",
    "load_corners": "camcal.detection",
    "save_corners": "camcal.detection",
    "Pose": "camcal.geometry",
    "load_camera": "camcal.io",
    "save_camera": "camcal.io",
    "load_rig": "camcal.io",
    "save_rig": "camcal.io",
    "compose_projection": "camcal.linear",
    "decompose_projection": "camcal.linear",
    "dlt": "camcal.linear",
    "homography": "camcal.linear",
    "pose_from_homography": "camcal.linear",
    "tsai": "camcal.linear",
    "zhang_distortion": "camcal.linear",
    "zhang_intrinsics": "camcal.linear",
    "Rig": "camcal.rig",
    "select_views": "camcal.capture.selection",
    "rectify_images": "camcal.stereo",
    "stereo_rectify": "camcal.stereo",
    "undistort_image": "camcal.undistort",
    "undistort_maps": "camcal.undistort",
    "undistort_points": "camcal.undistort",
}
#: Public submodules (``so3`` lives in camcal.geometry).
_SUBMODULES = {"errors": "camcal.errors", "models": "camcal.models",
               "so3": "camcal.geometry.so3"}

__all__ = sorted([*_LAZY, *_SUBMODULES, "__version__"])


def __getattr__(name: str):
    if name in _LAZY:
        value = getattr(importlib.import_module(_LAZY[name]), name)
    elif name in _SUBMODULES:
        value = importlib.import_module(_SUBMODULES[name])
    else:
        raise AttributeError(f"module 'camcal' has no attribute {name!r}")
    globals()[name] = value  # later accesses are plain attribute lookups
    return value


def __dir__():
    return __all__


if TYPE_CHECKING:  # pragma: no cover - for type checkers and IDEs only
    from camcal import errors, models  # noqa: F401
    from camcal.calibration.driver import calibrate, calibrate_rig  # noqa: F401
    from camcal.calibration.options import CalibrationOptions  # noqa: F401
    from camcal.calibration.result import CalibrationResult, RigResult  # noqa: F401
    from camcal.camera import Camera  # noqa: F401
    from camcal.capture.guidance import guide  # noqa: F401
    from camcal.capture.selection import select_views  # noqa: F401
    from camcal.comparison import compare  # noqa: F401
    from camcal.convert import convert_model  # noqa: F401
    from camcal.detection import (  # noqa: F401
        Detection,
        check_board_size,
        detect,
        load_corners,
        save_corners,
    )
    from camcal.fleet import batch  # noqa: F401
    from camcal.geometry import Pose, so3  # noqa: F401
    from camcal.io import load_camera, load_rig, save_camera, save_rig  # noqa: F401
    from camcal.linear import (  # noqa: F401
        compose_projection,
        decompose_projection,
        dlt,
        homography,
        pose_from_homography,
        tsai,
        zhang_distortion,
        zhang_intrinsics,
    )
    from camcal.rig import Rig  # noqa: F401
    from camcal.stereo import rectify_images, stereo_rectify  # noqa: F401
    from camcal.undistort import undistort_image, undistort_maps, undistort_points  # noqa: F401
