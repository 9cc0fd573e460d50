"""From sources to written results: what ``camcal calibrate`` does, as a library.

A :class:`Request` (the inputs and options of one ``camcal calibrate``: one camera's images,
video or corners file, or a rig's cameras) goes through :func:`run`: the detections
(:mod:`camcal.workflow.sources`), the calibration and its checks, the files
(:class:`Outputs`: camera or rig file, corners files, report); :func:`to_json` is the record
``camcal calibrate --json`` prints. The command line (:mod:`camcal.cli.calibrate`) and each job
of a batch (:mod:`camcal.fleet`) call the same :func:`run`, so a batch writes the camera file
``camcal calibrate`` writes from the same inputs.

It sits above the calibration, detection, capture, io and the report, and below the command
line and the batch; it imports neither.
"""

from camcal.workflow.request import Outputs, Request
from camcal.workflow.run import Outcome, calibrate_quietly, check_result, run
from camcal.workflow.sources import Gathered, views_to_calibrate


def to_json(oc) -> dict:
    """The record ``camcal calibrate --json`` prints for an :class:`Outcome`
    (:mod:`camcal.workflow.records`)."""
    from camcal.workflow.records import to_json as record

    return record(oc)


__all__ = ["Gathered", "Outcome", "Outputs", "Request", "calibrate_quietly", "check_result",
           "run", "to_json", "views_to_calibrate"]
