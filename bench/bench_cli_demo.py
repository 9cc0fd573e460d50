"""Benchmark: ``camcal demo`` wall time by stage (issue 6: under 30 s here), and undistortion
maps against ``cv2.initUndistortRectifyMap`` (time and largest difference).

Run: ``python bench/bench_cli_demo.py``. Prints tables.
"""

from __future__ import annotations

import contextlib
import io
import json
import tempfile
import time

import cv2
import numpy as np

from camcal import cli, undistort


def demo_stages() -> dict[str, float]:
    """Time each stage of the demo the way ``camcal.cli.demo.run`` runs it, then the command."""
    from camcal.detection import detect
    from camcal.synth import random_poses, render
    from camcal.targets import parse

    truth = cli.demo.demo_camera()
    target = parse(cli.demo.DEMO_TARGET)
    t = {}
    t0 = time.perf_counter()
    poses = random_poses(truth, target, cli.demo.DEMO_VIEWS, seed=0)
    imgs = [
        render(truth, target, p, blur_px=0.7, noise=2.0, seed=i).image for i, p in enumerate(poses)
    ]
    t["render 25 views"] = time.perf_counter() - t0
    t0 = time.perf_counter()
    dets = detect(imgs, target)
    t["detect"] = time.perf_counter() - t0
    ok, size = cli._common._views(dets)
    t0 = time.perf_counter()
    cli.calibrate._run_calibration(ok, size, truth.model, ("skew",), None)
    t["calibrate"] = time.perf_counter() - t0
    with tempfile.TemporaryDirectory() as d:
        t0 = time.perf_counter()
        buf = io.StringIO()
        with contextlib.redirect_stdout(buf):
            code = cli.main(["demo", "--out", d, "--json"])
        t["camcal demo (whole command)"] = time.perf_counter() - t0
        res = json.loads(buf.getvalue())
    assert code == 0
    t["_worst_z"] = max(abs(v) for v in res["error_over_sigma"].values())
    return t


def demo_seeds(seeds=(1, 2, 3, 4)) -> list[tuple[int, float, float, int]]:
    """``camcal demo --seed S``: RMS, largest |error| / sigma, parameters beyond 3 sigma."""
    rows = []
    for seed in seeds:
        with tempfile.TemporaryDirectory() as d:
            buf = io.StringIO()
            with contextlib.redirect_stdout(buf):
                code = cli.main(["demo", "--out", d, "--json", "--seed", str(seed)])
            assert code == 0
            res = json.loads(buf.getvalue())
        z = np.abs(list(res["error_over_sigma"].values()))
        rows.append((seed, res["rms"], float(z.max()), int(np.sum(z > 3))))
    return rows


def maps_vs_opencv(size=(1280, 960), repeats=3):
    cam = cli.demo.demo_camera()
    s = size[0] / 640
    cam = cam.with_params(np.concatenate([cam.params[:4] * s, cam.params[4:]]))
    cam = type(cam)(cam.lens, params=cam.params, image_size=size)
    rows = []
    t_c = min(_time(lambda: undistort.undistort_maps(cam, alpha=0.0)) for _ in range(repeats))
    m = undistort.undistort_maps(cam, alpha=0.0)
    t_o = min(
        _time(
            lambda: cv2.initUndistortRectifyMap(
                cam.K, cam.dist, np.eye(3), m.camera.K, size, cv2.CV_32FC1
            )
        )
        for _ in range(repeats)
    )
    mx, my = cv2.initUndistortRectifyMap(cam.K, cam.dist, np.eye(3), m.camera.K, size, cv2.CV_32FC1)
    diff = max(np.abs(mx - m.map_x).max(), np.abs(my - m.map_y).max())
    rows.append((f"{size[0]}x{size[1]} opencv5", t_c, t_o, diff))
    return rows


def _time(f) -> float:
    t0 = time.perf_counter()
    f()
    return time.perf_counter() - t0


def main() -> None:
    t = demo_stages()
    worst = t.pop("_worst_z")
    print("camcal demo, seconds (limit 30 s)")
    print(f"{'stage':<30} {'s':>8}")
    for k, v in t.items():
        print(f"{k:<30} {v:8.2f}")
    print(f"largest |estimate - truth| / sigma: {worst:.2f}\n")
    print("camcal demo over seeds (9 estimated parameters each)")
    print(f"{'seed':>4} {'rms px':>8} {'max |err|/sigma':>16} {'beyond 3 sigma':>15}")
    for seed, rms, zmax, n3 in demo_seeds():
        print(f"{seed:>4} {rms:8.4f} {zmax:16.2f} {n3:>15}")
    print()
    print("undistortion maps: camcal (own model, numpy) vs cv2.initUndistortRectifyMap")
    print(f"{'image':<20} {'camcal s':>9} {'opencv s':>9} {'ratio':>6} {'max |diff| px':>14}")
    for name, tc, to, d in maps_vs_opencv():
        print(f"{name:<20} {tc:9.3f} {to:9.3f} {tc / to:6.1f} {d:14.2e}")


if __name__ == "__main__":
    main()
