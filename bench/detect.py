"""Benchmark: chessboard detection by camcal vs OpenCV, on rendered images with exact truth and
on OpenCV's real sample images against an independent arbiter.

Sections (all by default; ``--quick`` runs fewer views and skips 4000x3000 no-board images):

* throughput and accuracy: for each image size (1280x960 and 4000x3000) 20 views of a 9x6
  board rendered through a mildly distorted lens (blur 0.7 px, noise 2 grey levels), plus 5
  images with no board (grey noise, a dark frame, rectangle clutter, smooth texture, a board
  of the wrong size). Printed per method: detection rate, corner error RMS / max against the
  true corners (pixels), median time per image, throughput from the median (workers / median
  seconds; the issue's figure) and from the wall clock (images / total seconds);
* hard sets (``camcal.synth.hard_set``, 640x480): steep views with strong barrel distortion,
  boards cut by the image border, low contrast with noise, a 180-degree fisheye: detection
  rate of camcal, of OpenCV's classic and SB detectors and of the two together (found if
  either finds it), and camcal's corner errors;
* real images (``../shared/datasets/opencv_stereo_left_right`` beside the repository, skipped
  when absent): the arbiter is a camera calibrated (``camcal.calibrate``, Huber loss, no
  rejection) from OpenCV's corners refined by ``cornerSubPix`` with a 5x5 half-window; every
  detector's corners are compared with its projection of each board point (RMS, max, corners
  more than 1 px off, over the 702 corners per camera);
* speed on the 13 left sample images (``--speed`` alone): camcal with one and two workers
  against OpenCV's classic finder + cornerSubPix, wall clock and CPU time;
* ``--psf``: the refinements under an off-axis flare (issue 26) by rendered truth, and their
  radial trend against cornerSubPix on the sample images;
* ``--baseline DIR``: every image whose board another checkout's camcal finds and this one
  misses, or the reverse (the hard sets at 640x480 and 1280x960, the sample images);
* ``--refine``: the three sub-pixel refinements of ``camcal.detection.refine`` through the whole
  pipeline, per board type (chessboard, ChArUco, AprilGrid) and hard set;
* ``--coded``: ChArUco and AprilGrid renders, camcal's detection time against OpenCV's own
  detector (``--repeat N`` rounds);
* ``--pools``: the parallel executors considered for ``camcal.detect`` (threads, and process
  pools started by fork, forkserver and spawn) on the same images.

Methods:

* ``camcal``       : ``camcal.detect`` with its thread pool (one worker per core);
* ``camcal x1``    : the same on one core (``workers=1``);
* ``cv classic``   : ``cv2.findChessboardCorners`` (ADAPTIVE_THRESH | NORMALIZE_IMAGE) +
                     ``cv2.cornerSubPix`` (11x11 window) at full resolution, one image at a time;
* ``cv SB``        : ``cv2.findChessboardCornersSB`` (default flags) alone.

OpenCV's corner order may start at either end of the board; its error is taken over the
better of the two orders (camcal's order is canonical and compared as is).

``--repeat N`` runs every timed call N times and keeps, per image, the fastest run (and the
fastest wall clock): on a shared machine the other users' load only ever adds time, so the
minimum is the steadiest estimate of what the code costs (the default, one run, is what the
figures of issue 12 were taken with).

Run:  python bench/detect.py [--views 20] [--quick] [--repeat N] [--refine] [--pools] [--psf]
      [--speed [--rounds 7]] [--baseline DIR] [--coded]
"""

from __future__ import annotations

import argparse
import multiprocessing as mp
import os
import time
from pathlib import Path

import cv2
import numpy as np

import camcal
from camcal.detection import FinderOptions, detect_one
from camcal.synth import hard_set, random_poses, render
from camcal.synth.hard import KINDS
from camcal.targets import parse

SPEC = "chessboard:9x6:0.025"
CV_TIMEOUT = 20.0  # seconds allowed to OpenCV on a no-board image before we call it a hang
REPEAT = 1  # runs per timed call; per image the fastest is kept (--repeat)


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


def cv_classic(img, size=(9, 6), window=11):
    ok, c = cv2.findChessboardCorners(img, size,
                                      cv2.CALIB_CB_ADAPTIVE_THRESH | cv2.CALIB_CB_NORMALIZE_IMAGE)
    if not ok:
        return None
    c = cv2.cornerSubPix(img, c, (window, window), (-1, -1),
                         (cv2.TERM_CRITERIA_EPS + cv2.TERM_CRITERIA_COUNT, 30, 0.01))
    return np.asarray(c, dtype=np.float64).reshape(-1, 2)


def cv_sb(img, size=(9, 6)):
    ok, c = cv2.findChessboardCornersSB(img, size)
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
        best = np.inf
        for _ in range(REPEAT):
            t0 = time.perf_counter()
            c = fn(img)
            best = min(best, time.perf_counter() - t0)
        times.append(best)
        if c is not None:
            found += 1
            errs.append(corner_errors(c, truth, either_order=True))
    return row(name, found, len(images), errs, times, sum(times), 1)


def run_camcal(name, images, truths, workers):
    wall, seconds = np.inf, np.full(len(images), np.inf)
    for _ in range(REPEAT):
        t0 = time.perf_counter()
        dets = camcal.detect(images, SPEC, workers=workers)
        wall = min(wall, time.perf_counter() - t0)
        seconds = np.minimum(seconds, [d.seconds for d in dets])
    used = min(len(images), workers or os.cpu_count())
    errs = [corner_errors(d.pixels, t[d.ids], either_order=False)
            for d, t in zip(dets, truths, strict=True) if d.ok]
    return row(name, sum(d.ok for d in dets), len(images), errs, list(seconds), wall, used)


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
    seconds = [d.seconds for d in dets]
    for _ in range(REPEAT - 1):
        seconds = np.minimum(seconds, [d.seconds for d in camcal.detect(images, SPEC, workers=1)])
    print(f"\n{w}x{h}: 5 images with no 9x6 board (seconds per image, camcal's fastest of "
          f"{REPEAT}; OpenCV stopped after {CV_TIMEOUT:.0f} s)")
    print(f"{'image':<12} {'camcal':>8} {'cv classic':>11} {'cv SB':>8}  camcal reason")
    worst = 0.0
    for name, img, d, sec in zip(names, images, dets, seconds, strict=True):
        tc, _ = time_with_timeout(cv_classic, img, CV_TIMEOUT)
        ts, _ = time_with_timeout(cv_sb, img, CV_TIMEOUT)
        worst = max(worst, sec)
        fmt = lambda s: f">{CV_TIMEOUT:.0f}" if not np.isfinite(s) else f"{s:.3f}"  # noqa: E731
        print(f"{name:<12} {sec:>8.3f} {fmt(tc):>11} {fmt(ts):>8}  "
              f"{'FOUND?!' if d.ok else d.reason}")
    print(f"camcal worst no-board time: {worst:.3f} s")


def bench_hard(n_views: int, seed: int = 21):
    """Hard rendered sets: detection rates against OpenCV's detectors, camcal's corner errors."""
    print(f"\nhard sets (640x480, {n_views} views each): found / OpenCV classic / OpenCV SB / "
          "either of the two; camcal's corner errors (px)")
    print(f"{'set':<13} {'camcal':>6} {'classic':>8} {'SB':>4} {'either':>7} {'RMS px':>8} "
          f"{'max px':>7} {'dropped':>8} {'s/img':>6}")
    for kind in KINDS:
        hs = hard_set(kind, n_views, seed=seed)
        t = hs.target
        size = (t.cols, t.rows)
        ims = [r.image for r in hs.renderings]
        t0 = time.perf_counter()
        dets = camcal.detect(ims, t)
        per = (time.perf_counter() - t0) / n_views
        fc = [cv_classic(im, size) is not None for im in ims]
        fs = [cv_sb(im, size) is not None for im in ims]
        either = sum(a or b for a, b in zip(fc, fs, strict=True))
        errs = [np.linalg.norm(d.pixels - r.pixels[d.ids], axis=1)
                for d, r in zip(dets, hs.renderings, strict=True) if d.ok]
        e = np.concatenate(errs) if errs else np.array([np.nan])
        dropped = sum(t.n_points - d.n for d in dets if d.ok)
        print(f"{kind:<13} {sum(d.ok for d in dets):>6} {sum(fc):>8} {sum(fs):>4} {either:>7} "
              f"{np.sqrt(np.nanmean(e**2)):>8.4f} {np.nanmax(e):>7.3f} {dropped:>8} {per:>6.3f}")


def _real_images():
    data = Path(__file__).resolve().parents[2] / "shared" / "datasets" / "opencv_stereo_left_right"
    return sorted((data / "images").glob("*.jpg")) if data.is_dir() else []


def bench_real():
    """OpenCV's 26 sample images against the arbiter of issue 12 (see the module docstring)."""
    paths = _real_images()
    if len(paths) != 26:
        print("\nreal images: ../shared/datasets/opencv_stereo_left_right not found, skipped")
        return
    t = parse("chessboard:9x6:0.03")
    dets = camcal.detect([str(p) for p in paths], t)
    print(f"\nreal images (OpenCV samples, 9x6): camcal found {sum(d.ok for d in dets)} of 26; "
          "distance to the arbiter's projection, px")
    print(f"{'camera':<6} {'corners':<22} {'RMS':>6} {'max':>6} {'> 1 px':>7}")
    for camera in ("left", "right"):
        sel = [k for k, p in enumerate(paths) if p.name.startswith(camera)]
        gray = [cv2.imread(str(paths[k]), cv2.IMREAD_GRAYSCALE) for k in sel]
        ours = [dets[k].pixels for k in sel]
        rows = {"camcal": ours}
        for w in (3, 5, 11):
            cs = [cv_classic(g, window=w) for g in gray]
            rows[f"OpenCV cornerSubPix {w}x{w}"] = [_same_order(c, o) for c, o in
                                                    zip(cs, ours, strict=True)]
        arb = camcal.calibrate([t.object_points] * len(sel), rows["OpenCV cornerSubPix 5x5"],
                               (640, 480), model="opencv5", robust="huber", reject=False)
        pred = [arb.camera.project(t.object_points, p) for p in arb.cam_from_board]
        for name, cs in rows.items():
            e = np.concatenate([np.linalg.norm(c - p, axis=1)
                                for c, p in zip(cs, pred, strict=True)])
            print(f"{camera:<6} {name:<22} {np.sqrt(np.mean(e**2)):>6.3f} {e.max():>6.2f} "
                  f"{int(np.sum(e > 1.0)):>7}")


def bench_real_speed(rounds: int = 7):
    """Issue 26 item 9: camcal.detect on the 13 left sample images (640x480 JPEGs, decoded
    once) against OpenCV's classic finder (ADAPTIVE_THRESH | NORMALIZE_IMAGE) + cornerSubPix
    11x11 per image, and camcal with two workers against one. Rounds alternate the methods;
    per method the fastest round is kept (the other users of a shared machine only add time),
    as wall clock and as the process's CPU time (which their load moves less)."""
    paths = [p for p in _real_images() if p.name.startswith("left")]
    if len(paths) != 13:
        print("\nspeed on real images: ../shared/datasets/opencv_stereo_left_right not found, "
              "skipped")
        return
    gray = [cv2.imread(str(p), cv2.IMREAD_GRAYSCALE) for p in paths]
    t = parse("chessboard:9x6:0.03")
    runs = {
        "cv classic + cornerSubPix": lambda: [cv_classic(g) for g in gray],
        "camcal x1": lambda: camcal.detect(gray, t, workers=1),
        "camcal x2": lambda: camcal.detect(gray, t, workers=2),
        "camcal x1 symmetry-plain": lambda: camcal.detect(
            gray, t, workers=1, options=FinderOptions(refine="symmetry-plain")),
        "camcal x2 symmetry-plain": lambda: camcal.detect(
            gray, t, workers=2, options=FinderOptions(refine="symmetry-plain")),
    }
    for fn in runs.values():  # warm-up
        fn()
    wall = {k: np.inf for k in runs}
    cpu = {k: np.inf for k in runs}
    for _ in range(max(1, rounds)):
        for k, fn in runs.items():
            c0, t0 = time.process_time(), time.perf_counter()
            fn()
            wall[k] = min(wall[k], time.perf_counter() - t0)
            cpu[k] = min(cpu[k], time.process_time() - c0)
    n = len(gray)
    print(f"\nspeed on the 13 left sample images (640x480, decoded), fastest of {rounds} "
          "alternating rounds: ms per image")
    print(f"{'method':<28} {'wall':>7} {'CPU':>7} {'vs cv (wall)':>13} {'vs cv (CPU)':>12}")
    ref = "cv classic + cornerSubPix"
    for k in runs:
        print(f"{k:<28} {1e3 * wall[k] / n:>7.2f} {1e3 * cpu[k] / n:>7.2f} "
              f"{wall[ref] / wall[k]:>12.2f}x {cpu[ref] / cpu[k]:>11.2f}x")
    for m in ("", " symmetry-plain"):
        print(f"two workers / one{m or ' (default)'}: "
              f"{wall[f'camcal x1{m}'] / wall[f'camcal x2{m}']:.2f}x (wall clock)")


def _same_order(c, ref):
    if np.linalg.norm(c[::-1] - ref, axis=1).mean() < np.linalg.norm(c - ref, axis=1).mean():
        return c[::-1]
    return c


def bench_refine(n_views: int = 6):
    """The refinements of camcal.detection.refine through the whole pipeline, by rendered truth."""
    cam = make_camera(1280, 960)
    sets = []
    for spec in ("chessboard:9x6:0.025", "charuco:11x8:0.015:0.011:DICT_5X5_100",
                 "aprilgrid:6x6:0.088:0.3"):
        t = parse(spec)
        poses = random_poses(cam, t, n_views, seed=3)
        sets.append((f"{t.kind} 1280x960", t, [render(cam, t, p, blur_px=0.7, noise=2.0, seed=k)
                                                for k, p in enumerate(poses)]))
    for kind in KINDS:
        hs = hard_set(kind, n_views, seed=4)
        sets.append((f"chessboard {kind}", hs.target, hs.renderings))
    print(f"\nrefinement by rendered truth ({n_views} views per set): corner RMS / max, px")
    from camcal.detection.refine import METHODS

    print(f"{'set':<24} " + " ".join(f"{m:>18}" for m in METHODS))
    for name, t, rs in sets:
        cells = []
        for m in METHODS:
            ds = camcal.detect([r.image for r in rs], t, options=FinderOptions(refine=m))
            e = [np.linalg.norm(d.pixels - r.pixels[d.ids], axis=1)
                 for d, r in zip(ds, rs, strict=True) if d.ok]
            e = np.concatenate(e) if e else np.array([np.nan])
            cells.append(f"{np.sqrt(np.nanmean(e**2)):>8.4f} / {np.nanmax(e):>7.3f}")
        print(f"{name:<24} " + " ".join(f"{c:>18}" for c in cells))


_RADII = (0, 100, 150, 200, 250, 300, 400)
_PSF_METHODS = ("symmetry-plain", "symmetry", "saddle", "subpix")


def _radial_rows(found, ref, centre):
    """Per method: the mean radial component (about ``centre``) of its corners minus ``ref``
    (the truth or another method's) per radius bin of ``_RADII``, and the RMS distance."""
    from camcal.synth.flare import radial_error

    out = {}
    for name, corners in found.items():
        d = np.concatenate(corners) - np.concatenate(ref)
        radial, r = radial_error(np.concatenate(corners), np.concatenate(ref), centre)
        cells = []
        for lo, hi in zip(_RADII[:-1], _RADII[1:], strict=True):
            sel = (r >= lo) & (r < hi)
            cells.append(float(radial[sel].mean()) if sel.sum() >= 3 else np.nan)
        out[name] = (cells, float(np.sqrt(np.mean(np.sum(d * d, axis=1)))))
    return out


def _print_radial(title, rows):
    print(f"\n{title}")
    print(f"{'method':<22} " + " ".join(f"{f'{a}-{b}':>8}" for a, b in
                                         zip(_RADII[:-1], _RADII[1:], strict=True))
          + f" {'RMS':>7}")
    for name, (cells, rms) in rows.items():
        print(f"{name:<22} " + " ".join(f"{c:>+8.3f}" for c in cells) + f" {rms:>7.3f}")


def _cornersubpix(gray, start, window):
    crit = (cv2.TERM_CRITERIA_EPS + cv2.TERM_CRITERIA_COUNT, 50, 1e-4)
    c = cv2.cornerSubPix(gray, start.astype(np.float32).reshape(-1, 1, 2), (window, window),
                         (-1, -1), crit)
    return np.asarray(c, dtype=np.float64).reshape(-1, 2)


def _by_method(images, t):
    """Every refinement's corners through the whole pipeline, and cornerSubPix's 5x5 and 11x11
    started at the plain symmetry's."""
    found = {}
    for m in _PSF_METHODS:
        dets = camcal.detect(images, t, workers=1, options=FinderOptions(refine=m))
        assert all(d.ok and d.n == t.n_points for d in dets), m
        found[m] = [d.pixels for d in dets]
    for w in (5, 11):
        found[f"cornerSubPix {w}x{w}"] = [_cornersubpix(g, p, w) for g, p in
                                          zip(images, found["symmetry-plain"], strict=True)]
    return found


def bench_psf(n_views: int = 12):
    """Issue 26: the refinements under an off-axis flare (camcal.synth.render's bands), by
    rendered truth, and their radial trend against cornerSubPix on OpenCV's sample images."""
    from camcal.synth.flare import flare_set

    for name, flare in (("clean (blur 0.8 px, noise 1.5)", False),
                        ("flare: a fifth of the light magnified 0.8 % and defocused 1.8 px",
                         True)):
        hs = flare_set("moderate", n_views, flare=flare)
        found = _by_method([r.image for r in hs.renderings], hs.target)
        _print_radial(f"renders 640x480, {n_views} views, {name}: radial error (method - truth) "
                      "by distance from the axis (px), and RMS", _radial_rows(
                          found, [r.pixels for r in hs.renderings], hs.camera.K[:2, 2]))
    # A strong flare on a board of small squares (a held-out real set of another lens has
    # this trend): the plain symmetry +0.4-0.6 px beyond 250 px.
    hs = flare_set("strong", 20)
    t, rs = hs.target, hs.renderings
    found = _by_method([r.image for r in rs], t)
    _print_radial("renders 640x480, 13x12 board of 20 mm, 20 views, strong flare: three tenths "
                  "of the light magnified 1.5 % and defocused 2.5 px: radial error (method - "
                  "truth), and RMS", _radial_rows(found, [r.pixels for r in rs],
                                                  hs.camera.K[:2, 2]))
    print("  opencv5 with k3 fixed from each method's corners (truth: fx 540, k1 -0.35, k2 "
          "0.15)")
    for name, corners in found.items():
        r = camcal.calibrate([t.object_points] * len(rs), corners, (640, 480), model="opencv5",
                             fix=("skew", "k3"))
        print(f"  {name:<22} fx {r.camera.K[0, 0]:7.2f}  k1 {r.camera.dist[0]:+.4f} "
              f"(sigma {r.std['k1']:.5f})  k2 {r.camera.dist[1]:+.4f}  RMS {r.rms:.3f}")
    paths = _real_images()
    if len(paths) != 26:
        print("\nreal images: ../shared/datasets/opencv_stereo_left_right not found, skipped")
        return
    t = parse("chessboard:9x6:0.03")
    for camera in ("left", "right"):
        gray = [cv2.imread(str(p), cv2.IMREAD_GRAYSCALE) for p in paths
                if p.name.startswith(camera)]
        found = _by_method(gray, t)
        for ref in ("cornerSubPix 5x5", "cornerSubPix 11x11"):
            res = camcal.calibrate([t.object_points] * len(gray), found[ref], (640, 480),
                                   model="opencv5")
            rows = _radial_rows({k: v for k, v in found.items() if k != ref}, found[ref],
                                res.camera.K[:2, 2])
            _print_radial(f"OpenCV samples, {camera} (13 images): radial difference (method - "
                          f"{ref}) by distance from the principal point (px), and RMS", rows)
        print(f"\n{camera}: opencv5 with k3 fixed (Bouguet's model) from each method's corners")
        for name, corners in found.items():
            r = camcal.calibrate([t.object_points] * len(gray), corners, (640, 480),
                                 model="opencv5", fix=("skew", "k3"))
            k = r.camera.K
            print(f"  {name:<22} fx {k[0, 0]:7.2f}  cx {k[0, 2]:6.2f}  cy {k[1, 2]:6.2f}  "
                  f"k1 {r.camera.dist[0]:+.4f}  k2 {r.camera.dist[1]:+.4f}  RMS {r.rms:.3f}")


_FINDER = """
import pickle, sys, warnings
import camcal
warnings.simplefilter("ignore")
groups = pickle.load(open(sys.argv[1], "rb"))
out = {}
for name, spec, items in groups:
    dets = camcal.detect(items, spec, workers=1)
    out[name] = [(bool(d.ok), 0 if d.ids is None else len(d.ids), str(d.reason)) for d in dets]
print(camcal.__file__, file=sys.stderr)
pickle.dump(out, open(sys.argv[2], "wb"))
"""


def _baseline_groups(n_views: int, seeds=(5, 21), scales=(1, 2)):
    """``(name, spec, images)`` per hard set, seed and scale (640x480, 1280x960: the ladder
    differs above 640 px; arrays rendered here, so both versions see the same pixels) and the
    real images (paths), with a label per image."""
    groups, labels = [], {}
    for scale in scales:
        for kind in KINDS:
            for seed in seeds:
                hs = hard_set(kind, n_views, seed=seed, scale=scale)
                w, h = hs.camera.image_size
                name = f"{kind} {w}x{h} seed {seed}"
                groups.append((name, hs.target.spec, [r.image for r in hs.renderings]))
                labels[name] = [f"view {k}" for k in range(n_views)]
    paths = _real_images()
    if paths:
        groups.append(("OpenCV samples 9x6", "chessboard:9x6:0.03", [str(p) for p in paths]))
        labels["OpenCV samples 9x6"] = [p.name for p in paths]
    return groups, labels


def against_baseline(baseline: str, n_views: int) -> None:
    """Every image whose board this checkout finds and the ``baseline`` checkout misses, or the
    reverse (issue 26 item 6: detection must never lose a board it used to find)."""
    import pickle
    import subprocess
    import sys
    import tempfile

    here = str(Path(__file__).resolve().parents[1])
    roots = {"baseline": str(Path(baseline).resolve()), "current": here}
    for root in roots.values():
        if not (Path(root) / "camcal" / "__init__.py").is_file():
            raise SystemExit(f"--baseline: no camcal package in {root}")
    groups, labels = _baseline_groups(n_views)
    found = {}
    with tempfile.TemporaryDirectory() as tmp:
        jobs = Path(tmp) / "groups.pkl"
        jobs.write_bytes(pickle.dumps(groups))
        for name, root in roots.items():
            out = Path(tmp) / f"{name}.pkl"
            env = {**os.environ, "PYTHONPATH": root}
            run = subprocess.run([sys.executable, "-c", _FINDER, str(jobs), str(out)], env=env,
                                 capture_output=True, text=True, cwd=root)
            if run.returncode != 0:
                raise SystemExit(f"--baseline: the {name} checkout failed:\n{run.stderr}")
            used = run.stderr.strip().splitlines()[-1]
            if not Path(used).resolve().is_relative_to(Path(root)):
                raise SystemExit(f"--baseline: the {name} run imported {used}, not {root}")
            found[name] = pickle.loads(out.read_bytes())
    print(f"detection, baseline {roots['baseline']} against this checkout ({here}): boards "
          "found per set, then every image found by one and missed by the other")
    print(f"{'set':<34} {'images':>6} {'baseline':>8} {'current':>8} {'lost':>5} {'gained':>6}")
    lost, gained = [], []
    for name, _, items in groups:
        b, c = found["baseline"][name], found["current"][name]
        for label, x, y in zip(labels[name], b, c, strict=True):
            if x[0] and not y[0]:
                lost.append((name, label, x, y))
            elif y[0] and not x[0]:
                gained.append((name, label, x, y))
        nl = sum(1 for e in lost if e[0] == name)
        ng = sum(1 for e in gained if e[0] == name)
        print(f"{name:<34} {len(items):>6} {sum(x[0] for x in b):>8} "
              f"{sum(y[0] for y in c):>8} {nl:>5} {ng:>6}")
    for title, rows in (("found by the baseline, missed by this checkout", lost),
                        ("found by this checkout, missed by the baseline", gained)):
        print(f"\n{title}: {len(rows)}")
        for name, label, x, y in rows:
            miss = y if not y[0] else x
            print(f"  {name}, {label}: {max(x[1], y[1])} corners; the other: {miss[2]}")


def _pool_job(args):
    image, spec = args
    return detect_one(image, spec)


def bench_pools(n: int = 20):
    """Start-up and throughput of the executors considered for camcal.detect (two workers)."""
    from concurrent.futures import ProcessPoolExecutor

    cam = make_camera(1280, 960)
    t = parse(SPEC)
    ims = [render(cam, t, p, blur_px=0.7, noise=2.0, seed=k).image
           for k, p in enumerate(random_poses(cam, t, n, seed=5))]
    print(f"\nexecutors: {n} images of 1280x960 as arrays, two workers, seconds per call "
          "(first call / second call)")
    t0 = time.perf_counter()
    camcal.detect(ims, t, workers=2)
    first = time.perf_counter() - t0
    t0 = time.perf_counter()
    camcal.detect(ims, t, workers=2)
    print(f"{'threads (camcal)':<18} {first:6.2f} / {time.perf_counter() - t0:6.2f}")
    for method in ("fork", "forkserver", "spawn"):
        if method not in mp.get_all_start_methods():
            continue
        times = []
        ctx = mp.get_context(method)
        for _ in range(2):  # a fresh pool per call, as detect() would need
            t0 = time.perf_counter()
            with ProcessPoolExecutor(max_workers=2, mp_context=ctx) as ex:
                list(ex.map(_pool_job, [(im, SPEC) for im in ims]))
            times.append(time.perf_counter() - t0)
        print(f"{method:<18} {times[0]:6.2f} / {times[1]:6.2f}")


def bench_coded(n_views: int = 8, rounds: int = 3):
    """ChArUco and AprilGrid boards (renders at 1280x960, as ``--refine``): ``camcal.detect``
    on one worker, the first pass (new point sets and layouts) and the fastest of ``rounds``,
    against OpenCV's own detector at full resolution (``CharucoDetector.detectBoard``;
    ``ArucoDetector.detectMarkers`` for the tags, which OpenCV has no grid for): ms per image,
    corners found, and camcal's corner RMS against the rendered truth."""
    from camcal.detection.finders import _april_detector, _charuco_detector

    cam = make_camera(1280, 960)
    print(f"\ncoded targets, {n_views} renders each at 1280x960: ms per image (one worker)")
    print(f"{'target':<40} {'camcal 1st':>10} {'camcal':>8} {'OpenCV':>8} {'corners':>8} "
          f"{'cv pts':>7} {'RMS px':>7}")
    for spec in ("charuco:11x8:0.015:0.011:DICT_5X5_100",
                 "charuco:24x17:0.01:0.0075:DICT_5X5_250", "aprilgrid:6x6:0.088:0.3"):
        t = parse(spec)
        poses = random_poses(cam, t, n_views, seed=3)
        rs = [render(cam, t, p, blur_px=0.7, noise=2.0, seed=k) for k, p in enumerate(poses)]
        ims = [r.image for r in rs]
        if t.kind == "charuco":
            det = _charuco_detector(t.spec)

            def cv_run(im, det=det):
                corners, ids, _, _ = det.detectBoard(im)
                return 0 if ids is None else len(ids)
        else:
            det = _april_detector()

            def cv_run(im, det=det):
                corners, ids, _ = det.detectMarkers(im)
                return 0 if ids is None else 4 * len(ids)
        t0 = time.perf_counter()
        ds = camcal.detect(ims, t, workers=1)
        first = time.perf_counter() - t0
        ours, theirs = np.inf, np.inf
        for _ in range(max(1, rounds)):
            t0 = time.perf_counter()
            camcal.detect(ims, t, workers=1)
            ours = min(ours, time.perf_counter() - t0)
            t0 = time.perf_counter()
            n_cv = sum(cv_run(im) for im in ims)
            theirs = min(theirs, time.perf_counter() - t0)
        e = np.concatenate([np.linalg.norm(d.pixels - r.pixels[d.ids], axis=1)
                            for d, r in zip(ds, rs, strict=True) if d.ok])
        e = e[np.isfinite(e)]
        n = len(ims)
        print(f"{spec:<40} {1e3 * first / n:>10.1f} {1e3 * ours / n:>8.1f} "
              f"{1e3 * theirs / n:>8.1f} {e.size:>8} {n_cv:>7} {np.sqrt(np.mean(e**2)):>7.4f}")


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--views", type=int, default=20)
    ap.add_argument("--quick", action="store_true", help="5 views, skip 4000x3000 no-board")
    ap.add_argument("--repeat", type=int, default=1,
                    help="runs per timed call, the fastest kept per image (shared machines)")
    ap.add_argument("--refine", action="store_true", help="compare the refinements only")
    ap.add_argument("--pools", action="store_true", help="compare the parallel executors only")
    ap.add_argument("--baseline", metavar="DIR",
                    help="another checkout (e.g. git archive of an older commit): list every "
                         "image whose board one version finds and the other misses")
    ap.add_argument("--speed", action="store_true",
                    help="the speed on the 13 left sample images only (against OpenCV, and two "
                         "workers against one)")
    ap.add_argument("--rounds", type=int, default=7, help="rounds of --speed")
    ap.add_argument("--coded", action="store_true",
                    help="ChArUco and AprilGrid detection speed against OpenCV's only")
    ap.add_argument("--psf", action="store_true",
                    help="the refinements under an off-axis flare and on the real images only")
    a = ap.parse_args()
    n = 5 if a.quick else a.views
    global REPEAT
    REPEAT = max(1, a.repeat)
    print(f"camcal {camcal.__version__}, OpenCV {cv2.__version__}, "
          f"{os.cpu_count()} cores (shared machine: timings are indicative; "
          f"{f'fastest of {REPEAT} runs per image' if REPEAT > 1 else 'one run per image'})")
    if a.baseline:
        against_baseline(a.baseline, 10 if a.quick else a.views)
        return
    if a.speed:
        bench_real_speed(a.rounds)
        return
    if a.coded:
        bench_coded(rounds=max(1, a.repeat))
        return
    if a.refine or a.pools or a.psf:
        if a.refine:
            bench_refine()
        if a.pools:
            bench_pools()
        if a.psf:
            import warnings

            from camcal.errors import ModelErrorWarning

            warnings.simplefilter("ignore", ModelErrorWarning)
            bench_psf()
        return
    bench_size(1280, 960, n, seed=1)
    bench_size(4000, 3000, n, seed=2)
    bench_no_board(1280, 960)
    if not a.quick:
        bench_no_board(4000, 3000)
    bench_hard(10 if a.quick else 20)
    bench_real()
    bench_real_speed(3 if a.quick else a.rounds)


if __name__ == "__main__":
    main()
