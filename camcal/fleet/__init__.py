"""Fleets: ``camcal.batch(jobs, executor=None)`` calibrates every camera and rig of a manifest on
any :class:`concurrent.futures.Executor` (Dask's ``client.get_executor()`` on a cluster),
resumably, and writes the fleet's statistics.

- :mod:`~camcal.fleet.manifest`: the manifest (YAML, CSV, JSON Lines), :class:`Job`;
- :mod:`~camcal.fleet.job`: one job on a worker, the same :func:`camcal.workflow.run` as
  ``camcal calibrate``, its results written whole into ``RESULTS/NAME/``;
- :mod:`~camcal.fleet.resume`: hashes and records, so a rerun skips what is done;
- :mod:`~camcal.fleet.chunks`: a long video's detection in chunks of frames;
- :mod:`~camcal.fleet.driver`: :func:`batch`, submitting, retrying, progress;
- :mod:`~camcal.fleet.summary`, :mod:`~camcal.fleet.outliers`, :mod:`~camcal.fleet.html`:
  ``summary.csv`` / ``.parquet``, the cameras outside the fleet's spread, ``fleet.html``;
- :mod:`~camcal.fleet.executors`: Dask's executors (an optional extra).

The package is ``fleet``, not ``batch``: ``camcal.batch`` is the function.
"""

from camcal.fleet.driver import Progress, batch
from camcal.fleet.manifest import Job, Limits, Manifest, read_manifest
from camcal.fleet.summary import Summary

__all__ = ["Job", "Limits", "Manifest", "Progress", "Summary", "batch", "read_manifest"]
