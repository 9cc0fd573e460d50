"""Camera calibration from target observations: one pipeline for any number of cameras.

:func:`calibrate` (one camera) and :func:`calibrate_rig` (a rig) are conveniences over
:func:`camcal.calibration.driver.run`; a single camera is a rig of one on every path. The
stages live one per module (see :mod:`camcal.calibration.driver` for their order), options in
:class:`CalibrationOptions`, results in :mod:`camcal.calibration.result`.
"""

from camcal.calibration.driver import calibrate, calibrate_rig
from camcal.calibration.options import CalibrationOptions, CameraSpec
from camcal.calibration.result import CalibrationResult, CameraResult, RigResult, Stage

__all__ = ["CalibrationOptions", "CalibrationResult", "CameraResult", "CameraSpec", "RigResult",
           "Stage", "calibrate", "calibrate_rig"]
