"""Calibration reports: one self-contained HTML page with the pictures a user needs.

- :func:`write_report` (``res.report(path)`` calls it): the page from a calibration result.
- :func:`from_result`: the page's records (:class:`ReportData`, one :class:`CameraData` per
  camera) from a result; a single camera is the rig of one.
- :func:`json_details`: the machine-readable details (per-view poses, per-corner residuals,
  covariance, noise) that the page's appendix and ``camcal calibrate --json`` share.

The report reads results (by the attributes :mod:`camcal.report.protocol` names) and never
calibrates; it sits below :mod:`camcal.calibration` and imports nothing of it. Reading a saved
result back from files (``camcal report``: the JSON of ``camcal calibrate --json``, a camera or
rig file with its corners files) is :func:`camcal.calibration.files.load_result`, which was
``camcal.report.load_result``.

:mod:`camcal.report.metrics` is pure numpy; :mod:`camcal.report.plots` is the only module of
camcal that imports matplotlib, lazily.
"""

from camcal.report.data import CameraData, ReportData, from_result, json_details
from camcal.report.html import render, write_report

__all__ = [
    "CameraData",
    "ReportData",
    "from_result",
    "json_details",
    "render",
    "write_report",
]


def __getattr__(name: str):
    if name == "load_result":
        raise AttributeError(
            "camcal.report.load_result moved to camcal.calibration.files.load_result (reading "
            "files into a result is the calibration's; the report only reads results)")
    raise AttributeError(f"module 'camcal.report' has no attribute {name!r}")
