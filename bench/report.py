"""Size and time of the calibration report (``camcal.report.write_report``).

Goals (issue 11): for 25 views the page is at most 5 MB and written in at most 3 s; for 400
views at most 15 MB and 15 s. Each scene is a synthetic 640x480 ``opencv5`` calibration of a
9x6 chessboard with 0.2 px noise, two moved corners and one bent view (so the page has
rejected corners and a dropped view to draw); ``--images N`` views are rendered to PNG files
so the page carries thumbnails (views beyond N reuse those files: the thumbnails' cost, at most
36 per camera, is what matters, not their content). The time is ``write_report`` alone (the
calibration is not counted): the first run in a fresh process (it includes importing
matplotlib, as a ``camcal report`` run does; its CPU time too) and the best of ``--repeat``.

``--rig N`` adds a stereo rig of N frames (two ``opencv5`` cameras 12 cm apart, every view
rendered): the page from the ``RigResult`` and, as ``camcal report rig.yaml`` does, from the
native rig file and its corners files (reading them and re-projecting every corner through the
saved frame poses is counted). The issue sets no goal for rigs.

With ``--real 'left*.jpg' --target chessboard:9x6:0.025`` the script detects and calibrates
those images instead and reports on them; ``--screenshot PATH`` saves a full-page screenshot of
the last page with headless Chromium (``/usr/bin/chromium``, driven by playwright), as
``docs/report.png`` was made.

Usage: ``python bench/report.py [--views 25 400] [--images 25] [--repeat 2] [--rig 25]``
"""

from __future__ import annotations

import argparse
import glob
import os
import sys
import tempfile
import time
import warnings
from pathlib import Path

import numpy as np

import camcal
from camcal.detection import Detection
from camcal.report import write_report

SPEC = "chessboard:9x6:0.025"
GOALS = {25: (5.0, 3.0), 400: (15.0, 15.0)}


def scene(n_views: int, n_images: int, folder: Path):
    import cv2

    from camcal.synth import observe, random_poses, render
    from camcal.targets import parse

    truth = camcal.Camera("opencv5", K=[[620.0, 0, 322.0], [0, 618.0, 241.0], [0, 0, 1]],
                          dist=[-0.28, 0.09, 0.0012, -0.0008, -0.01], image_size=(640, 480))
    target = parse(SPEC)
    poses = random_poses(truth, target, n_views, seed=1)
    uvs = observe(truth, target.object_points, poses, noise_px=0.2, seed=1)
    uvs[1][5] += [4.0, -3.0]
    uvs[2][12] += [-3.0, 4.0]
    uvs[-1] = uvs[-1] + np.random.default_rng(0).normal(0, 3.0, uvs[-1].shape)
    paths = []
    for i in range(min(n_images, n_views)):
        p = folder / f"view{i:03d}.png"
        if not p.exists():
            cv2.imwrite(str(p), render(truth, target, poses[i], blur_px=0.6, noise=2.0,
                                       seed=i).image)
        paths.append(str(p))
    dets = [Detection(paths[i % len(paths)] if paths else i, truth.image_size,
                      ids=target.ids.copy(), pixels=uv, object_points=target.object_points,
                      ok=True, target=SPEC) for i, uv in enumerate(uvs)]
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        res = camcal.calibrate([d.object_points for d in dets], [d.pixels for d in dets],
                               truth.image_size, model="opencv5")
    return res, dets


def rig_scene(n_frames: int, folder: Path):
    """A stereo pair seeing a 9x6 board: ``(RigResult, detections per camera and frame, rig
    file)``; the rig file and one corners file per camera are written to ``folder``."""
    import cv2

    from camcal.detection import save_corners
    from camcal.synth import random_poses, render
    from camcal.targets import parse

    left = camcal.Camera("opencv5", K=[[620.0, 0, 322.0], [0, 618.0, 241.0], [0, 0, 1]],
                         dist=[-0.28, 0.09, 0.0012, -0.0008, 0.0], image_size=(640, 480))
    right = camcal.Camera("opencv5", K=[[615.0, 0, 318.0], [0, 616.0, 238.0], [0, 0, 1]],
                          dist=[-0.26, 0.08, 0.0, 0.0, 0.0], image_size=(640, 480))
    cam_from_rig = {"left": camcal.Pose.identity(),
                    "right": camcal.Pose.from_rvec([0.0, 0.03, 0.01], [-0.12, 0.0, 0.002])}
    target = parse(SPEC)
    rng = np.random.default_rng(2)
    views: dict = {"left": [], "right": []}
    poses = random_poses(left, target, n_frames, seed=3, fill=(0.3, 0.45))
    for f, p in enumerate(poses):
        for name, cam in (("left", left), ("right", right)):
            cfb = cam_from_rig[name] @ p
            uv = cam.project(target.object_points, cfb)
            inside = np.all((uv > 0) & (uv < np.array(cam.image_size) - 1), axis=1)
            if inside.sum() < 20:
                views[name].append(None)
                continue
            path = folder / f"rig_{name}{f:03d}.png"
            if not path.exists():
                cv2.imwrite(str(path), render(cam, target, cfb, blur_px=0.6, noise=2.0,
                                              seed=f).image)
            views[name].append(Detection(
                str(path), cam.image_size, ids=target.ids[inside],
                pixels=uv[inside] + rng.normal(0, 0.2, (int(inside.sum()), 2)),
                object_points=target.object_points[inside], ok=True, target=SPEC))
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        res = camcal.calibrate_rig(views, fix=("skew", "k3"))
    files = {}
    for name, dets in views.items():
        files[name] = folder / f"rig_{name}.corners.json"
        save_corners([d for d in dets if d is not None], files[name])
    (rig_file,) = camcal.io.save_rig(res, folder / "rig.yaml", views=views, corners=files)
    return res, views, rig_file


def timed_file(rig_file: Path, out: Path, repeat: int):
    """As :func:`timed`, for ``load_result(rig file)`` + ``write_report``."""
    from camcal.calibration.files import load_result

    times, cpu = [], []
    for _ in range(repeat):
        t0, c0 = time.perf_counter(), time.process_time()
        write_report(load_result(rig_file), out)
        times.append(time.perf_counter() - t0)
        cpu.append(time.process_time() - c0)
    return times, cpu


def real(pattern: str, spec: str):
    from camcal.detection import detect

    paths = sorted(glob.glob(pattern))
    if not paths:
        sys.exit(f"no file matches {pattern!r}")
    dets = detect(paths, spec)
    ok = [d for d in dets if d.ok]
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        res = camcal.calibrate([d.object_points for d in ok], [d.pixels for d in ok],
                               ok[0].image_size, model="opencv5", fix=("skew", "k3"))
    return res, dets


def screenshot(html: Path, png: Path, width: int = 1200) -> None:
    from playwright.sync_api import sync_playwright

    with sync_playwright() as p:
        b = p.chromium.launch(executable_path="/usr/bin/chromium", args=["--no-sandbox"])
        page = b.new_page(viewport={"width": width, "height": 900})
        page.goto(html.resolve().as_uri())
        page.screenshot(path=str(png), full_page=True)
        b.close()


def timed(res, dets, out: Path, repeat: int, command: str | None = None):
    """Wall-clock seconds per run, and the process CPU seconds of the first run (less
    sensitive to other jobs on a shared machine)."""
    times, cpu = [], []
    for _ in range(repeat):
        t0, c0 = time.perf_counter(), time.process_time()
        write_report(res, out, corners=dets, command=command)
        times.append(time.perf_counter() - t0)
        cpu.append(time.process_time() - c0)
    return times, cpu


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--views", type=int, nargs="+", default=[25, 400])
    ap.add_argument("--images", type=int, default=25, help="rendered views with images")
    ap.add_argument("--repeat", type=int, default=2)
    ap.add_argument("--rig", type=int, default=0, metavar="N",
                    help="also a stereo rig of N frames (0: none)")
    ap.add_argument("--real", help="glob of real images to calibrate and report on instead")
    ap.add_argument("--target", default=SPEC)
    ap.add_argument("--out", help="folder for the pages (default: a temporary one)")
    ap.add_argument("--screenshot", help="full-page PNG of the last page written")
    args = ap.parse_args()
    tmp = tempfile.TemporaryDirectory()
    folder = Path(args.out or tmp.name)
    folder.mkdir(parents=True, exist_ok=True)
    rows = []
    last = None
    if args.real:
        res, dets = real(args.real, args.target)
        out = folder / "report.html"
        t = timed(res, dets, out, args.repeat,
                  f"camcal calibrate {args.real} --target {args.target} --fix k3")
        rows.append((f"real ({len(dets)} images)", t, out.stat().st_size / 1e6, None))
        last = out
    else:
        for n in args.views:
            res, dets = scene(n, args.images, folder)
            out = folder / f"report_{n}.html"
            t = timed(res, dets, out, args.repeat)
            rows.append((f"{n} views", t, out.stat().st_size / 1e6, GOALS.get(n)))
            last = out
        if args.rig:
            res, views, rig_file = rig_scene(args.rig, folder)
            out = folder / "report_rig.html"
            t = timed(res, views, out, args.repeat)
            rows.append((f"rig {args.rig} frames", t, out.stat().st_size / 1e6, None))
            out = folder / "report_rig_file.html"
            t = timed_file(rig_file, out, args.repeat)
            rows.append(("  from rig.yaml", t, out.stat().st_size / 1e6, None))
            last = out
    print(f"camcal {camcal.__version__}, {os.cpu_count()} cores (shared, noisy machine); "
          "write_report only, calibration not counted")
    print(f"{'scene':<20} {'first s':>8} {'cpu s':>7} {'best s':>8} {'size MB':>8}  goal "
          "(judged on the first run)")
    for name, (t, cpu), mb, goal in rows:
        g = "" if goal is None else (
            f"<= {goal[0]:g} MB, <= {goal[1]:g} s: "
            + ("met" if mb <= goal[0] and t[0] <= goal[1] else "NOT met"))
        print(f"{name:<20} {t[0]:8.2f} {cpu[0]:7.2f} {min(t):8.2f} {mb:8.2f}  {g}")
    if args.screenshot and last is not None:
        screenshot(last, Path(args.screenshot))
        print(f"screenshot {args.screenshot}")


if __name__ == "__main__":
    main()
