"""Benchmark: chessboard detection by camcal vs OpenCV on rendered images with exact truth.

For each image size (1280x960 and 4000x3000) 20 views of a 9x6 board are rendered through a
mildly distorted lens (blur 0.7 px, noise 2 grey levels), plus 5 images with no board
(grey noise, a dark frame, rectangle clutter, smooth texture, a board of the wrong size).
Printed per method: detection rate, corner error RMS / max against the true corners (pixels),
median time per image, throughput from the median (workers / median seconds; the issue's
figure) and from the wall clock (images / total seconds, which one slow image dominates).
Methods:

* ``camcal``       : ``camcal.detect`` with its process pool (one worker per core);
* ``camcal x1``    : the same on one core (``workers=1``);
* ``cv classic``   : ``cv2.findChessboardCorners`` (ADAPTIVE_THRESH | NORMALIZE_IMAGE) +
                     ``cv2.cornerSubPix`` (11x11 window) at full resolution, one image at a time;
* ``cv SB``        : ``cv2.findChessboardCornersSB`` (default flags) alone.

OpenCV's corner order may start at either end of the board; its error is taken over the
better of the two orders (camcal's order is canonical and compared as is).

Run:  python bench/detect.py [--views 20] [--quick]
"""

from __future__ import annotations

import argparse
import multiprocessing as mp
import time

import cv2
import numpy as np

import camcal
from camcal.synth import random_poses, render
from camcal.targets import parse

SPEC = "chessboard:9x6:0.025"
CV_TIMEOUT = 20.0  # seconds allowed to OpenCV on a no-board image before we call it a hang


def make_camera(w: int, h: int) -> camcal.Camera:
    f = 0.78 * w
    K = np.array([[f, 0, (w - 1) / 2 + 3.0], [0, f, (h - 1) / 2 - 2.0], [0, 0, 1]])
    return camcal.Camera("opencv5", K=K, dist=[-0.12, 0.05, 0.0005, -0.0003, 0.0],
                         image_size=(w, h))


def no_board_images(w: int, h: int, seed: int = 0) -> list[np.ndarray]:
    rng = np.random.default_rng(seed)
    grey = np.clip(128 + rng.normal(0, 4, (h, w)), 0, 255).astype(np.uint8)
    dark = np.clip(6 + rng.normal(0, 2, (h, w)), 0, 255).astype(np.uint8)
    clutter = np.full((h, w), 235, np.uint8)
    s = max(8, w // 100)
    for _ in range(1500):  # many dark quads: the case that makes the classic search explode
        x, y = rng.integers(0, w - s), rng.integers(0, h - s)
        a, b = rng.integers(s // 2, 2 * s, 2)
        cv2.rectangle(clutter, (int(x), int(y)), (int(x + a), int(y + b)), int(rng.integers(0, 60)),
                      -1)
    tex = cv2.GaussianBlur(rng.uniform(0, 255, (h, w)).astype(np.float32), (0, 0), w / 200)
    tex = cv2.normalize(tex, None, 0, 255, cv2.NORM_MINMAX).astype(np.uint8)
    cam = make_camera(w, h)
    other = parse("chessboard:7x5:0.03")
    wrong = render(cam, other, random_poses(cam, other, 1, seed=seed)[0], blur_px=0.7,
                   noise=2.0).image
    return [grey, dark, clutter, tex, wrong]


def corner_errors(found: np.ndarray, truth: np.ndarray, either_order: bool) -> np.ndarray:
    e = np.linalg.norm(found - truth, axis=1)
    if either_order:
        e2 = np.linalg.norm(found[::-1] - truth, axis=1)
        if e2.mean() < e.mean():
            e = e2
    return e


def cv_classic(img):
    ok, c = cv2.findChessboardCorners(img, (9, 6),
                                      cv2.CALIB_CB_ADAPTIVE_THRESH | cv2.CALIB_CB_NORMALIZE_IMAGE)
    if not ok:
        return None
    c = cv2.cornerSubPix(img, c, (11, 11), (-1, -1),
                         (cv2.TERM_CRITERIA_EPS + cv2.TERM_CRITERIA_COUNT, 30, 0.01))
    return np.asarray(c, dtype=np.float64).reshape(-1, 2)


def cv_sb(img):
    ok, c = cv2.findChessboardCornersSB(img, (9, 6))
    return np.asarray(c, dtype=np.float64).reshape(-1, 2) if ok else None


def _timed_child(fn, img, q):
    t0 = time.perf_counter()
    r = fn(img)
    q.put((time.perf_counter() - t0, r is not None))


def time_with_timeout(fn, img, timeout):
    """Run an OpenCV finder in a child process so a hang can be stopped; (seconds, found)."""
    ctx = mp.get_context("fork")
    q = ctx.Queue()
    p = ctx.Process(target=_timed_child, args=(fn, img, q))
    p.start()
    p.join(timeout)
    if p.is_alive():
        p.terminate()
        p.join()
        return float("inf"), False
    return q.get()


def run_opencv(name, fn, images, truths):
    times, errs, found = [], [], 0
    for img, truth in zip(images, truths, strict=True):
        t0 = time.perf_counter()
        c = fn(img)
        times.append(time.perf_counter() - t0)
        if c is not None:
            found += 1
            errs.append(corner_errors(c, truth, either_order=True))
    return row(name, found, len(images), errs, times, sum(times), 1)


def run_camcal(name, images, truths, workers):
    t0 = time.perf_counter()
    dets = camcal.detect(images, SPEC, workers=workers)
    used = min(len(images), workers or mp.cpu_count())
    wall = time.perf_counter() - t0
    errs = [corner_errors(d.pixels, t[d.ids], either_order=False)
            for d, t in zip(dets, truths, strict=True) if d.ok]
    return row(name, sum(d.ok for d in dets), len(images), errs, [d.seconds for d in dets], wall,
               used)


def row(name, found, n, errs, times, wall, workers):
    e = np.concatenate(errs) if errs else np.array([np.nan])
    return {
        "method": name,
        "rate": 100.0 * found / n,
        "rms": float(np.sqrt(np.mean(e**2))),
        "max": float(np.max(e)),
        "median_s": float(np.median(times)),
        "ips": workers / float(np.median(times)),
        "ips_wall": n / wall,
    }


def print_table(title, rows):
    print(f"\n{title}")
    print(f"{'method':<12} {'found %':>8} {'RMS px':>8} {'max px':>8} {'median s':>9} "
          f"{'img/s':>8} {'wall img/s':>11}")
    for r in rows:
        print(f"{r['method']:<12} {r['rate']:>8.1f} {r['rms']:>8.4f} {r['max']:>8.4f} "
              f"{r['median_s']:>9.4f} {r['ips']:>8.1f} {r['ips_wall']:>11.1f}")


def bench_size(w, h, n_views, seed):
    cam = make_camera(w, h)
    t = parse(SPEC)
    poses = random_poses(cam, t, n_views, seed=seed)
    t0 = time.perf_counter()
    renders = [render(cam, t, p, blur_px=0.7, noise=2.0, seed=k) for k, p in enumerate(poses)]
    print(f"\nrendered {n_views} views at {w}x{h} in {time.perf_counter() - t0:.1f} s "
          f"({cam.model}, tilt 10-50 deg)")
    images = [r.image for r in renders]
    truths = [r.pixels for r in renders]
    # warm-up: first calls pay for OpenCV's lazy initialisation, not for detection
    camcal.detect(images[:1], SPEC, workers=1)
    cv_classic(images[0])
    cv_sb(images[0])
    rows = [
        run_camcal("camcal", images, truths, workers=None),
        run_camcal("camcal x1", images, truths, workers=1),
        run_opencv("cv classic", cv_classic, images, truths),
        run_opencv("cv SB", cv_sb, images, truths),
    ]
    print_table(f"{w}x{h}: {n_views} rendered boards (blur 0.7 px, noise 2)", rows)
    by = {r["method"]: r for r in rows}
    c, c1, cv = by["camcal"], by["camcal x1"], by["cv classic"]
    print(f"throughput camcal / cv classic = {c['ips'] / cv['ips']:.2f}x from medians "
          f"({c['ips_wall'] / cv['ips_wall']:.2f}x wall clock; one core "
          f"{c1['ips'] / cv['ips']:.2f}x / {c1['ips_wall'] / cv['ips_wall']:.2f}x)")
    return rows


def bench_no_board(w, h):
    images = no_board_images(w, h)
    names = ["grey noise", "dark", "clutter", "texture", "7x5 board"]
    dets = camcal.detect(images, SPEC, workers=1)
    print(f"\n{w}x{h}: 5 images with no 9x6 board (seconds per image; "
          f"OpenCV stopped after {CV_TIMEOUT:.0f} s)")
    print(f"{'image':<12} {'camcal':>8} {'cv classic':>11} {'cv SB':>8}  camcal reason")
    worst = 0.0
    for name, img, d in zip(names, images, dets, strict=True):
        tc, _ = time_with_timeout(cv_classic, img, CV_TIMEOUT)
        ts, _ = time_with_timeout(cv_sb, img, CV_TIMEOUT)
        worst = max(worst, d.seconds)
        fmt = lambda s: f">{CV_TIMEOUT:.0f}" if not np.isfinite(s) else f"{s:.3f}"  # noqa: E731
        print(f"{name:<12} {d.seconds:>8.3f} {fmt(tc):>11} {fmt(ts):>8}  "
              f"{'FOUND?!' if d.ok else d.reason}")
    print(f"camcal worst no-board time: {worst:.3f} s (goal < 1 s)")


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--views", type=int, default=20)
    ap.add_argument("--quick", action="store_true", help="5 views, skip 4000x3000 no-board")
    a = ap.parse_args()
    n = 5 if a.quick else a.views
    print(f"camcal {camcal.__version__}, OpenCV {cv2.__version__}, "
          f"{mp.cpu_count()} cores (shared machine: timings are indicative)")
    bench_size(1280, 960, n, seed=1)
    bench_size(4000, 3000, n, seed=2)
    bench_no_board(1280, 960)
    if not a.quick:
        bench_no_board(4000, 3000)


if __name__ == "__main__":
    main()
