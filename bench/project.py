"""Projection throughput: camcal vs OpenCV on 1,000,000 world points.

Rows: ``opencv5`` against ``cv2.projectPoints`` and ``fisheye`` against
``cv2.fisheye.projectPoints``, each without and with Jacobians (camcal's
``Camera.project`` / ``Camera.project_jacobians``: points, intrinsics and pose). Each timing is
the median of several runs; the ratio is throughput camcal / OpenCV (> 1: camcal faster).

OpenCV's Python bindings always allocate and fill the Jacobian output, so both OpenCV rows of a
model time the same call. Single-threaded numpy and OpenCV (``cv2.setNumThreads(1)``) unless
``--threads`` says otherwise.

Usage: ``python bench/project.py [--n 1000000] [--repeat 7]``
"""

from __future__ import annotations

import argparse

import cv2
import numpy as np
from _timing import median_time

import camcal


def setup(n: int, seed: int = 0):
    rng = np.random.default_rng(seed)
    z = rng.uniform(1.0, 5.0, n)
    X_cam = np.c_[rng.uniform(-0.6, 0.6, (n, 2)) * z[:, None], z]
    pose = camcal.Pose.from_rvec([0.1, -0.2, 0.05], [0.1, -0.05, 0.3])
    X = np.ascontiguousarray(pose.inverse().apply(X_cam))
    return X, pose


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--n", type=int, default=1_000_000)
    ap.add_argument("--repeat", type=int, default=7)
    ap.add_argument("--threads", type=int, default=1, help="OpenCV threads (default 1)")
    args = ap.parse_args()
    cv2.setNumThreads(args.threads)
    X, pose = setup(args.n)
    rvec, tvec = pose.rvec, pose.t
    K = np.array([[800.0, 0.0, 640.0], [0.0, 805.0, 480.0], [0.0, 0.0, 1.0]])
    d5 = np.array([-0.28, 0.09, 0.0012, -0.0009, -0.02])
    d4 = np.array([0.03, -0.006, 0.0008, -0.0001])
    cam5 = camcal.Camera("opencv5", K=K, dist=d5)
    camf = camcal.Camera("fisheye", K=K, dist=d4)
    Xf = X.reshape(-1, 1, 3)

    # Same answers first: a fast wrong projection is worth nothing.
    ref5, _ = cv2.projectPoints(X, rvec, tvec, K, d5)
    reff, _ = cv2.fisheye.projectPoints(Xf, rvec, tvec, K, d4)
    err5 = np.abs(cam5.project(X, pose) - ref5.reshape(-1, 2)).max()
    errf = np.abs(camf.project(X, pose) - reff.reshape(-1, 2)).max()

    rows = [
        ("opencv5", "no", lambda: cam5.project(X, pose),
         lambda: cv2.projectPoints(X, rvec, tvec, K, d5)),
        ("opencv5", "yes", lambda: cam5.project_jacobians(X, pose),
         lambda: cv2.projectPoints(X, rvec, tvec, K, d5)),
        ("fisheye", "no", lambda: camf.project(X, pose),
         lambda: cv2.fisheye.projectPoints(Xf, rvec, tvec, K, d4)),
        ("fisheye", "yes", lambda: camf.project_jacobians(X, pose),
         lambda: cv2.fisheye.projectPoints(Xf, rvec, tvec, K, d4)),
    ]
    print(f"{args.n:,} points, median of {args.repeat} runs, OpenCV {cv2.__version__}, "
          f"numpy {np.__version__}, cv2 threads {cv2.getNumThreads()}")
    print(f"max |camcal - OpenCV|: opencv5 {err5:.2e} px, fisheye {errf:.2e} px")
    print(f"{'model':<9}{'jacobians':<11}{'camcal ms':>11}{'OpenCV ms':>11}"
          f"{'camcal Mpt/s':>14}{'ratio':>8}")
    for model, jac, ours, theirs in rows:
        t_ours = median_time(ours, args.repeat)
        t_cv = median_time(theirs, args.repeat)
        print(f"{model:<9}{jac:<11}{1e3 * t_ours:>11.1f}{1e3 * t_cv:>11.1f}"
              f"{args.n / t_ours / 1e6:>14.1f}{t_cv / t_ours:>8.2f}")


if __name__ == "__main__":
    main()
