"""The machine-readable record of a calibration: what ``camcal calibrate --json`` prints and a
batch job writes as ``result.json`` (``camcal report result.json`` reads it back).

One camera: the camera file's content, RMS, sigmas, per-view RMS, outliers, warnings, the
report's details; a rig: each camera with its pose relative to the first, per-frame RMS, and
the native rig file's content. Both carry the whole result (``RigResult.to_dict``) and the
command line that made it.
"""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np

__all__ = ["camera_json", "detection_warnings", "intervals", "rig_json", "rms_all", "to_json"]


def to_json(oc) -> dict:
    """The record of an :class:`~camcal.workflow.run.Outcome` (one camera or a rig)."""
    return rig_json(oc) if oc.request.is_rig else camera_json(oc)


def rms_all(res) -> float:
    """RMS over every detected corner of the views used, rejected corners included."""
    r = np.concatenate([np.asarray(x, dtype=float).reshape(-1, 2) for x in res.residuals])
    r = r[np.all(np.isfinite(r), axis=1)]
    return float(np.sqrt(np.mean(np.sum(r**2, axis=1)))) if r.size else float("nan")


def intervals(d: dict) -> dict | None:
    """``name -> [low, high]`` with None for an unbounded side; None when not computed."""
    if not d:
        return None
    return {n: [float(x) if np.isfinite(x) else None for x in lh] for n, lh in d.items()}


def detection_warnings(dets) -> list[dict]:
    """Per image, what the detector warned about (dropped corners, a board larger than the
    spec)."""
    return [{"source": d.source if isinstance(d.source, int) else str(d.source),
             "warnings": list(d.warnings)} for d in dets if d.warnings]


def result_record(res, ok, notes, out, fmt, target) -> dict:
    """The part of one camera's record that ``camcal demo --json`` shares."""
    from camcal import io

    cf = io.CameraFile(
        camera=res.camera,
        std=dict(res.std),
        rms=float(res.rms),
        n_views=int(sum(p is not None for p in res.cam_from_board)),
        target=target,
    )
    return {
        "camera": io.native.to_mapping(cf),
        "rms": float(res.rms),
        "rms_all_corners": rms_all(res),
        "status": res.status,
        "std": {k: float(v) for k, v in res.std.items()},
        "std_views": {k: float(v) for k, v in res.std_views.items()},
        "noise_sigma": float(res.sigma),
        "model_error": list(res.model_error),
        "rejected_regions": res.rejected_regions,
        "validity": res.validity,
        "cross_validation": res.cross_validation,
        "profile_interval": intervals(res.profile_interval),
        "profile_interval_views": intervals(res.profile_interval_views),
        "model_ranking": res.model_ranking,
        "views": [
            {
                "source": str(ok[i].source),
                "rms": None if not np.isfinite(v) else float(v),
                "corners": int(ok[i].n),
            }
            for i, v in enumerate(np.asarray(res.per_view_rms, dtype=float))
        ],
        "outliers": [
            {"source": str(ok[o.view].source), "index": o.index, "reason": o.reason}
            for o in res.outliers
        ],
        "warnings": notes,
        "output": None if out is None else {"path": str(out), "format": fmt},
    }


def _common(oc) -> dict:
    """The keys one camera's record and a rig's share: the whole result, the command, and a
    video's view selection (None for images and corners files, and with all_frames)."""
    return {"result": oc.result.to_dict(), "command": oc.outputs.command,
            "selection": None if oc.selection is None else oc.selection.to_dict(),
            "selection_note": oc.selection_note}


def camera_json(oc) -> dict:
    """One camera's record."""
    from camcal.report import json_details

    res, out = oc.result, oc.outputs
    shown = None if oc.output is None else out.recorded(oc.output)
    d = result_record(res, oc.views, oc.notes, shown, oc.format, oc.gathered.target)
    d["details"] = json_details(res, oc.views)
    d["corners_file"] = oc.request.corners if oc.request.corners else out.corners
    d["output_notes"] = list(oc.output_notes)
    d["detection_warnings"] = detection_warnings(oc.gathered.detections)
    d.update(_common(oc))
    return d


def rig_json(oc) -> dict:
    """A rig's record; ``rig_file`` names each camera's corners file by absolute path, so
    that ``camcal report result.json`` finds each frame's detections from it."""
    from camcal.io.rig import dumps_rig

    res, out, g = oc.result, oc.outputs, oc.gathered
    shown = None if oc.output is None else out.recorded(oc.output)
    d = _rig_summary(res, g.numbers, shown, out.format)
    here = {n: str(out.absolute(c)) for n, c in oc.corners.items() if c}
    d["rig_file"] = json.loads(dumps_rig(res, "json", target=g.target, views=g.views,
                                         corners=here or None))
    d.update(_common(oc))
    return d


def _rig_summary(res, numbers, out, fmt) -> dict:
    names = list(res.rig.names)
    cams = {}
    for n in names:
        cam = res.cameras[n]
        pose = res.rig.pose(names[0], n)
        cams[n] = {
            "model": cam.model,
            "image_size": list(cam.image_size),
            "params": dict(zip(cam.param_names, map(float, cam.params), strict=True)),
            "std": res.std.get(n, {}),
            "std_views": res.std_views.get(n, {}),
            "rms": float(res.per_camera_rms[n]),
            f"{n}_from_{names[0]}": {"rvec": pose.rvec.tolist(), "t": pose.t.tolist()},
            "baseline": res.rig.baseline(names[0], n),
        }
    frames = []
    for k, num in enumerate(numbers):
        row = {"frame": int(num)}
        for c, n in enumerate(names):
            v = res.per_frame_rms[k, c]
            row[n] = None if not np.isfinite(v) else float(v)
        frames.append(row)
    return {"cameras": cams, "rms": float(res.rms), "status": res.status, "frames": frames,
            "warnings": list(res.warnings),
            "output": None if out is None else {"path": str(out), "format": fmt}}


def write_json(path: Path, record: dict) -> None:
    """``record`` as indented JSON at ``path``, atomically."""
    from camcal.io.atomic import atomic_write_text

    atomic_write_text(path, json.dumps(record, indent=2) + "\n")
