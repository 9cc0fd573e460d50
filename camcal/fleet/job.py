"""One job of a batch, as a worker runs it: ``camcal calibrate`` into ``RESULTS/NAME/``.

:func:`run_job` runs :func:`camcal.workflow.run` (the command's own code, so the camera file is
the one ``camcal calibrate`` writes from the same inputs) into a temporary folder, checks the
job's limits, writes the JSON record of ``camcal calibrate --json`` (``result.json``) and the
job's record (``job.json``: status, reason, exit status, each camera's parameters and sigmas,
the hashes that let a rerun skip it), then renames the folder into place
(:mod:`camcal.fleet.resume`).

A job that fails on its input or its calibration (bad images, a failed calibration, a limit not
met) returns a record with ``status: failed``, the reason and the exit status ``camcal
calibrate`` gives (2 bad input, 1 calibration failed or a limit not met); only what is no fault
of the job (a lost worker, memory exhausted) leaves as an exception, which the batch retries.
"""

from __future__ import annotations

import json
import math
import os
import socket
import time
from dataclasses import replace
from pathlib import Path

from camcal._dataclass import dataclass
from camcal.errors import CalibrationError, DetectionError, FormatError, InputError
from camcal.fleet import resume
from camcal.fleet.manifest import Job

__all__ = ["Task", "run_job"]

#: Exit status of a job, as ``camcal calibrate`` gives it.
EXIT_OK, EXIT_FAILED, EXIT_BAD_INPUT = 0, 1, 2


@dataclass(frozen=True)
class Task:
    """What a worker needs to run one job.

    Attributes
    ----------
    job : Job
    root : str
        The results folder (``RESULTS``), on a file system the workers share.
    spec : str
        The job's options hash (:func:`camcal.fleet.resume.spec_hash`).
    threads : int or None
        Detection threads (None: one per core).
    force : bool
        Run even when the record says the inputs are unchanged.
    chunks : tuple of (camera, tuple of chunk files) or None
        The job's frames, detected in chunks elsewhere (:mod:`camcal.fleet.chunks`).
    """

    job: Job
    root: str
    spec: str
    threads: int | None = None
    force: bool = False
    chunks: tuple | None = None


def run_job(task: Task, attempt: int = 0) -> dict:
    """Run ``task``'s job; returns its record (also written as ``RESULTS/NAME/job.json``).

    ``attempt`` counts the tries (a retry after a lost worker is a new call).
    """
    del attempt  # it makes each retry a new call for executors that cache results (Dask)
    root, job = Path(task.root), task.job
    mark = resume.running_mark(root, job.name)
    t0 = time.perf_counter()
    try:
        inputs, error = _inputs(job)
        old = resume.read_record(root / job.name)
        if not task.force and error is None and old is not None and old.get(
                "spec") == task.spec and [r[3] for r in old.get("inputs") or []] == [
                r[3] for r in inputs]:
            return _refreshed(root / job.name, old, inputs)
        record = _run(task, inputs, error, t0)
        from camcal.fleet.chunks import discard

        discard(root, job.name)
        return record
    finally:
        resume.unmark(mark)


def _inputs(job: Job):
    """``[path, size, time ns, SHA-256]`` of each input file, or the error that stops the
    job."""
    try:
        files = resume.input_files(job)
        stats = resume.input_stats(files)
        digests = resume.input_digests(files)
    except (InputError, OSError) as exc:
        return [], exc
    return [s + [d] for s, d in zip(stats, digests, strict=True)], None


def _refreshed(folder: Path, old: dict, inputs: list) -> dict:
    """An unchanged job whose files were touched: its record with their new times."""
    if [r[:3] for r in old["inputs"]] != [r[:3] for r in inputs]:
        from camcal.io.atomic import atomic_write_text

        old = dict(old, inputs=inputs)
        atomic_write_text(folder / resume.RECORD, json.dumps(old, indent=2) + "\n")
    return old


def _names(job: Job) -> dict:
    report = "report.html" if job.report else None
    return ({"camera": "rig.yaml", "report": report, "corners": None} if job.request.is_rig
            else {"camera": "camera.yaml", "report": report, "corners": "corners.json"})


def _run(task: Task, inputs: list, error, t0: float) -> dict:
    from camcal.workflow import Outputs, run, to_json
    from camcal.workflow.records import write_json

    root, job = Path(task.root), task.job
    dest = root / job.name
    tmp = resume.new_tmp(root, job.name)
    names = _names(job)
    req = job.request
    command = req.command(output=names["camera"], report=names["report"], json=True)
    out = Outputs(camera=names["camera"], report=names["report"], corners=names["corners"],
                  command=command, folder=tmp, final=dest)
    record = {"format": resume.FORMAT, "format_version": resume.FORMAT_VERSION,
              "name": job.name, "kind": job.kind, "spec": task.spec, "inputs": inputs,
              "command": command}
    try:
        if error is not None:
            raise error
        detected = _detected(task)
        oc = run(replace(req, workers=task.threads), out, detected=detected)
        write_json(tmp / "result.json", to_json(oc))
        record.update(_summary(oc))
        failed = limits_failed(job.limits, record["cameras"])
        record.update(status="failed" if failed else "ok", reason=failed,
                      exit_status=EXIT_FAILED if failed else EXIT_OK)
    except (InputError, FormatError, DetectionError, OSError) as exc:
        record.update(status="failed", reason=_line(exc), exit_status=EXIT_BAD_INPUT)
    except CalibrationError as exc:
        record.update(status="failed", reason=f"calibration failed: {_line(exc)}",
                      exit_status=EXIT_FAILED)
    except MemoryError:
        raise  # no fault of the job: the batch retries it
    except Exception as exc:  # noqa: BLE001 - a bug in one job must not cost the others
        record.update(status="failed", exit_status=EXIT_FAILED,
                      reason=f"internal error: {type(exc).__name__}: {_line(exc)}")
    record.update(files=sorted(p.name for p in tmp.iterdir()) + [resume.RECORD],
                  seconds=time.perf_counter() - t0, host=socket.gethostname(),
                  pid=os.getpid(), peak_rss_mb=_peak_rss_mb())
    record.setdefault("cameras", {})
    write_json(tmp / resume.RECORD, record)
    resume.replace_folder(tmp, dest)
    return record


def _peak_rss_mb() -> float | None:
    """The worker process's peak resident memory so far, MiB (None where unknown)."""
    try:
        import resource
    except ImportError:  # not on Windows
        return None
    import sys

    peak = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss  # KiB; bytes on macOS
    return round(peak / (1024.0**2 if sys.platform == "darwin" else 1024.0), 1)


def _detected(task: Task):
    """The detections of the task's chunks of frames, per camera (a rig) or as one list."""
    if not task.chunks:
        return None
    from camcal.fleet.chunks import load

    per = {cam: load(files) for cam, files in task.chunks}
    return per if task.job.request.is_rig else next(iter(per.values()))


def _line(exc: BaseException) -> str:
    lines = [s.strip() for s in str(exc).strip().splitlines() if s.strip()]
    return lines[0] if lines else type(exc).__name__


def _summary(oc) -> dict:
    """Each camera's parameters, sigmas, RMS, views and coverage, and the warnings."""
    rr = getattr(oc.result, "rig_result", oc.result)
    cams = {}
    for name, cr in rr.camera_results.items():
        cam = cr.camera
        used = [p for p, v in zip(_observed(cr), cr.per_view_rms, strict=True)
                if p is not None and math.isfinite(v)]
        cams[name] = {
            "model": cam.model,
            "image_size": list(cam.image_size),
            "params": dict(zip(cam.param_names, map(float, cam.params), strict=True)),
            "std": {k: float(v) for k, v in {**cr.std, **cr.extrinsics_std}.items()},
            "rms": float(cr.rms),
            "n_views": len(used),
            "coverage": coverage(used, cam.image_size),
        }
        if name != rr.rig.names[0]:
            pose = rr.rig.pose(rr.rig.names[0], name)
            cams[name]["params"].update(_pose_params(pose))
    # the result's own warnings, in the order its stages found them: the same in any worker
    # (warnings caught in one thread of several are not)
    return {"cameras": cams, "rms": float(rr.rms), "warnings": list(rr.warnings)}


def _pose_params(pose) -> dict:
    """A rig camera's pose relative to the first: rotation vector in degrees, translation."""
    import numpy as np

    r = np.degrees(pose.rvec)
    return {k: float(v) for k, v in zip(("rx", "ry", "rz", "tx", "ty", "tz"),
                                        [*r, *pose.t], strict=True)}


def _observed(cr) -> list:
    views = cr.views
    if views is None:
        return [None] * len(cr.per_view_rms)
    return list(views.image_points)


def coverage(pixels: list, image_size) -> float:
    """Fraction of the image's cells (the report's 20 x 14) that the corners reach."""
    import numpy as np

    from camcal.report.metrics import coverage as cells

    if not pixels:
        return 0.0
    return float(cells(np.concatenate([np.asarray(p, float).reshape(-1, 2) for p in pixels]),
                       image_size).covered)


def limits_failed(limits, cameras: dict) -> str:
    """Why a result misses the job's limits ('' when it meets them)."""
    several = len(cameras) > 1
    out = []
    for name, c in cameras.items():
        who = f"camera {name}: " if several else ""
        if limits.max_rms is not None and not c["rms"] <= limits.max_rms:
            out.append(f"{who}rms {c['rms']:.4g} px above max_rms {limits.max_rms:g} px")
        for p, top in limits.max_std:
            if p not in c["params"]:
                out.append(f"{who}max_std names {p!r}, which {c['model']} has not (its "
                           f"parameters: {', '.join(c['params'])})")
            elif p in c["std"] and not c["std"][p] <= top:
                out.append(f"{who}sigma of {p} {c['std'][p]:.4g} above max_std {top:g}")
        if limits.min_coverage is not None and not c["coverage"] >= limits.min_coverage:
            out.append(f"{who}coverage {c['coverage']:.2f} below min_coverage "
                       f"{limits.min_coverage:g} (the corners reach too little of the image)")
    return ("limit not met: " + "; ".join(out)) if out else ""
