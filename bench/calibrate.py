"""Calibration speed and agreement: ``camcal.calibrate`` vs ``cv2.calibrateCamera``.

The same synthetic observations go to both: a 10x7 board, a 1280x960 ``opencv5`` camera with
fx ~ 1000, 0.3 px Gaussian noise, N views for N in 10, 25, 50, 100, 200, 400. Per N the table
gives the median wall time of each (``--repeat`` runs, alternating, same process, after one
warm-up), the ratio OpenCV / camcal (> 1: camcal faster), both RMS values, their relative
difference, and the largest parameter difference in units of camcal's reported sigma.

Both sides get the defaults a user would call: ``camcal.calibrate(obj, img, size)`` (model
opencv5, skew fixed; closed-form start, refinement, outlier check, covariance) and
``cv2.calibrateCamera(obj, img, size, None, None)`` (k1, k2, p1, p2, k3, zero skew); the same
float64 data, already in each library's input layout. Single-threaded numpy (BLAS) and OpenCV
(``cv2.setNumThreads(1)``) unless ``--threads`` says otherwise.

Usage: ``python bench/calibrate.py [--repeat 5] [--views 10 25 50 100 200 400]``
"""

from __future__ import annotations

import argparse
import os
import sys
import time


def _threads_from_argv() -> int:
    # BLAS reads its thread count at import, so this must run before numpy is imported.
    if "--threads" in sys.argv:
        return int(sys.argv[sys.argv.index("--threads") + 1])
    return 1


_THREADS = _threads_from_argv()
for _var in ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS"):
    os.environ.setdefault(_var, str(_THREADS))

import cv2  # noqa: E402
import numpy as np  # noqa: E402

import camcal  # noqa: E402
from camcal.synth import board_points, observe, random_poses  # noqa: E402

SIZE = (1280, 960)
TRUE = camcal.Camera("opencv5", K=[[1000.0, 0, 640.0], [0, 1000.0, 480.0], [0, 0, 1]],
                     dist=[-0.2, 0.08, 0.001, -0.0005, -0.01], image_size=SIZE)


def scene(n_views: int, seed: int = 1):
    obj = board_points()
    poses = random_poses(TRUE, obj, n_views, seed=seed)
    return [obj] * n_views, observe(TRUE, obj, poses, 0.3, seed=seed + 1)


def run(n_views: int, repeat: int):
    objs, uvs = scene(n_views)
    cv_obj = [np.ascontiguousarray(o, dtype=np.float64) for o in objs]
    cv_img = [np.ascontiguousarray(u, dtype=np.float64).reshape(-1, 1, 2) for u in uvs]

    def ours():
        return camcal.calibrate(objs, uvs, SIZE)

    def theirs():
        return cv2.calibrateCamera(cv_obj, cv_img, SIZE, None, None)

    res, ref = ours(), theirs()  # warm-up, and the values compared
    t_ours, t_cv = [], []
    for _ in range(repeat):
        t0 = time.perf_counter()
        ours()
        t_ours.append(time.perf_counter() - t0)
        t0 = time.perf_counter()
        theirs()
        t_cv.append(time.perf_counter() - t0)
    rms_cv, K, d = ref[0], ref[1], ref[2].ravel()
    cv_params = dict(zip(TRUE.param_names,
                         np.r_[K[0, 0], K[1, 1], K[0, 2], K[1, 2], K[0, 1], d[:5]], strict=True))
    dz = max(abs(res.camera[n] - cv_params[n]) / s for n, s in res.std.items())
    return (float(np.median(t_ours)), float(np.median(t_cv)), res.rms, rms_cv, dz,
            res.iterations)


def main(argv=None) -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repeat", type=int, default=5)
    ap.add_argument("--views", type=int, nargs="+", default=[10, 25, 50, 100, 200, 400])
    ap.add_argument("--threads", type=int, default=1)
    args = ap.parse_args(argv)
    cv2.setNumThreads(args.threads)
    print(f"camcal.calibrate vs cv2.calibrateCamera {cv2.__version__}: 10x7 board, {SIZE[0]}x"
          f"{SIZE[1]}, opencv5, 0.3 px noise; median of {args.repeat} runs, {args.threads} "
          "thread(s)")
    head = (f"{'N':>5} {'camcal s':>9} {'ms/view':>7} {'OpenCV s':>9} {'ratio':>6} "
            f"{'camcal rms':>11} {'OpenCV rms':>11} {'rel diff':>9} {'max |dp|/sigma':>14} "
            f"{'iters':>5}")
    print(head)
    print("-" * len(head))
    for n in args.views:
        t_ours, t_cv, rms, rms_cv, dz, iters = run(n, args.repeat)
        print(f"{n:>5} {t_ours:>9.4f} {1e3 * t_ours / n:>7.3f} {t_cv:>9.4f} {t_cv / t_ours:>6.2f} "
              f"{rms:>11.7f} "
              f"{rms_cv:>11.7f} {abs(rms / rms_cv - 1):>9.1e} {dz:>14.2e} {iters:>5}",
              flush=True)


if __name__ == "__main__":
    main()
