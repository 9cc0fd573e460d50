"""``camcal show``."""

from __future__ import annotations

import json

import numpy as np

from camcal import io
from camcal.cli._common import (
    EXIT_OK,
    RAW,
    _console,
    _param_table,
)


def run(args) -> int:
    from camcal.io import rig as rig_io

    if rig_io.is_rig_file(args.camera):
        return _show_rig(args, rig_io.load_rig_file(args.camera))
    cf = io.load_camera_file(args.camera)
    if args.json:
        d = io.native.to_mapping(cf)
        d["format"] = cf.format
        print(json.dumps(d, indent=2))
        return EXIT_OK
    con = _console()
    cam = cf.camera
    con.print(f"[bold]{args.camera}[/]  ({io.FORMATS[cf.format]})")
    con.print(f"model {cam.model}: {cam.lens.description}")
    con.print(f"image size {_size(cam)} px")
    extra = []
    if cf.rms is not None:
        extra.append(f"rms {cf.rms:.4f} px")
    if cf.n_views is not None:
        extra.append(f"{cf.n_views} views")
    if cf.target:
        extra.append(f"target {cf.target}")
    if cf.date:
        extra.append(f"written {cf.date} by camcal {cf.camcal_version}")
    if extra:
        con.print(", ".join(extra))
    extra = cf.calibration or {}
    con.print(_param_table(cam, cf.std, std_views=extra.get("sigma_view_robust"),
                           intervals=extra.get("profile_interval")))
    for w in extra.get("warnings", []):
        con.print(f"[yellow]warning (at calibration):[/] {w}")
    for note in io.format_notes(cf, "native") if cf.format == "colmap" else ():
        con.print(f"note: {note}")
    return EXIT_OK


def _size(cam) -> str:
    return "unknown" if cam.image_size is None else f"{cam.image_size[0]} x {cam.image_size[1]}"


def _show_rig(args, rf) -> int:
    from camcal.cli._text import Table
    from camcal.geometry import so3
    from camcal.io import rig as rig_io

    rig = rf.rig
    if args.json:
        d = io.native.rig_to_mapping(rf)
        d["source_format"] = rf.format
        print(json.dumps(d, indent=2))
        return EXIT_OK
    con = _console()
    first = rig.names[0]
    con.print(f"[bold]{args.camera}[/]  ({rig_io.RIG_FORMATS[rf.format]})")
    facts = [f"{len(rig)} cameras ({', '.join(rig.names)}); {first} defines the rig frame"]
    if rf.n_frames is not None:
        facts.append(f"{rf.n_frames} frames")
    if rf.rms is not None:
        facts.append(f"rms {rf.rms:.4f} px")
    if rf.per_camera_rms:
        facts.append("per camera " + ", ".join(f"{n} {v:.4f}" for n, v in
                                                rf.per_camera_rms.items()))
    if rf.target:
        facts.append(f"target {rf.target}")
    if rf.date:
        facts.append(f"written {rf.date} by camcal {rf.camcal_version}")
    con.print("; ".join(facts))
    std = rf.std or {}
    for n in rig.names:
        cam = rig.camera(n)
        con.print(f"\n[bold]camera {n}[/]: {cam.model}, image size {_size(cam)} px")
        con.print(_param_table(cam, std.get(n) if rf.std is not None else None))
    for n in rig.names[1:]:
        pose = rig.pose(first, n)
        rvec = pose.rvec
        angle = float(np.degrees(np.linalg.norm(rvec)))
        axis = rvec / np.linalg.norm(rvec) if angle > 0 else np.array([0.0, 0.0, 1.0])
        con.print(
            f"\n[bold]{n} relative to {first}[/] ({n}_from_{first}: X_{n} = R X_{first} + t): "
            f"baseline {rig.baseline(first, n):.6g} (the target's unit), rotation "
            f"{angle:.4f} deg about [{axis[0]:.3f}, {axis[1]:.3f}, {axis[2]:.3f}]"
        )
        t = Table(show_edge=False, header_style="bold")
        t.add_column("pose")
        t.add_column("value", justify="right")
        t.add_column("+- 1 sigma", justify="right")
        s = std.get(n, {})
        rdeg = np.degrees(so3.matrix_to_rotvec(pose.R))
        for k, v, unit in zip(("rx", "ry", "rz", "tx", "ty", "tz"), (*rdeg, *pose.t),
                              ("deg",) * 3 + ("",) * 3, strict=True):
            sig = f"{s[k]:.3g}" if k in s else ""
            t.add_row(f"{k} {unit}".strip(), f"{v:.6g}", sig)
        con.print(t)
    if rf.rectification is not None:
        r = rf.rectification
        con.print(f"\nrectification of {r.names[0]} and {r.names[1]}: f' = {r.P1[0, 0]:.6g} px, "
                  f"P2 translation {r.P2[0, 3]:.6g}, {r.P2[1, 3]:.6g}")
    return EXIT_OK


def add_parser(sub) -> None:
    """Declare the ``show`` command."""
    raw = RAW
    d = sub.add_parser(
        "show",
        formatter_class=raw,
        help="print a camera or rig file",
        description="Print the model, image size, parameters +- one sigma and RMS of a camera "
        "file in any supported format; for a rig file (several cameras), every camera and each "
        "camera's pose relative to the first (baseline, rotation, +- sigma).",
        epilog="examples:\n  camcal show cam.yaml\n  camcal show cameras.txt --json\n"
        "  camcal show rig.yaml\n  camcal show camchain.yaml",
    )
    d.add_argument("camera", help="camera or rig file (any supported format)")
    d.add_argument("--json", action="store_true", help="print the native mapping as JSON")
    d.set_defaults(func=run)
