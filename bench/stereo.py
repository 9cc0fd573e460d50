"""Stereo rectification: camcal vs cv2.stereoRectify (agreement, exactness, speed, real pairs).

1. Agreement with ``cv2.stereoRectify`` (CALIB_ZERO_DISPARITY) on a pinhole and on a distorted
   opencv5 pair, and what OpenCV's approximations cost: at alpha = 1 how far the source border
   lands outside the rectified image (should be 0: every source pixel kept), at alpha = 0 how
   many pixels of the valid rectangle have no source (should be 0).
2. Time of the rectification and of its remap tables (float32 and fixed point) beside
   ``cv2.stereoRectify`` + ``cv2.initUndistortRectifyMap``, at 640x480 and 1280x960.
3. The OpenCV stereo samples (``../shared/datasets/opencv_stereo_left_right``, skipped when
   absent): vertical disparity of matching corners after rectification and stereo_calib.cpp's
   average epipolar error, for corners from OpenCV's detector + cornerSubPix 11x11 (as
   stereo_calib.cpp) and from camcal.detect, calibrated by cv2.stereoCalibrate (opencv5, k3
   fixed) and by camcal.calibrate_rig.

Usage: ``python bench/stereo.py [--repeat 3]`` (timings on a shared machine are indicative).
"""

from __future__ import annotations

import argparse
import warnings
from pathlib import Path

import cv2
import numpy as np
from _timing import median_time

import camcal
from camcal.stereo import rectification_errors, stereo_rectify

DATASETS = Path(__file__).resolve().parents[2] / "shared" / "datasets"
K1 = np.array([[520.0, 0, 330.0], [0, 515.0, 245.0], [0, 0, 1]])
K2 = np.array([[530.0, 0, 310.0], [0, 528.0, 236.0], [0, 0, 1]])
D1 = np.array([-0.29, 0.10, 0.001, -0.0003, 0.0])
D2 = np.array([-0.28, 0.11, -0.0006, 0.0001, -0.01])


def pair(size, d1, d2, scale=1.0):
    S = np.diag([scale, scale, 1.0])
    cams = [camcal.Camera("opencv5", K=S @ K, dist=d, image_size=size)
            for K, d in ((K1, d1), (K2, d2))]
    right = camcal.Pose.from_rvec([0.021, -0.034, 0.012], [-0.1, 0.003, 0.002])
    return camcal.Rig({"left": cams[0], "right": cams[1]},
                      {"left": camcal.Pose.identity(), "right": right})


def cv2_rect(rig, alpha, size):
    c1, c2 = rig.camera("left"), rig.camera("right")
    p = rig.pose("left", "right")
    return cv2.stereoRectify(c1.K, c1.dist, c2.K, c2.dist, size, p.R, p.t.reshape(3, 1),
                             flags=cv2.CALIB_ZERO_DISPARITY, alpha=alpha)


def rel(a, b):
    return float(np.max(np.abs(a - b)) / np.max(np.abs(b)))


def border(size, n=4000):
    s = np.linspace(0, 1, n)
    w, h = size[0] - 1, size[1] - 1
    return np.concatenate([np.column_stack(c) for c in (
        (s * w, 0 * s), (s * w, 0 * s + h), (0 * s, s * h), (0 * s + w, s * h))])


def overshoot(p, size):
    return float(max(-p[:, 0].min(), -p[:, 1].min(), p[:, 0].max() - size[0] + 1,
                     p[:, 1].max() - size[1] + 1))


def no_source(mx, my, roi, size):
    x, y, w, h = roi
    sx, sy = mx[y:y + h, x:x + w], my[y:y + h, x:x + w]
    tol = 1e-3
    ok = (sx >= -tol) & (sx <= size[0] - 1 + tol) & (sy >= -tol) & (sy <= size[1] - 1 + tol)
    return int((~ok).sum())


def agreement():
    size = (640, 480)
    print("1. agreement with cv2.stereoRectify (max |difference| / max |entry|)")
    print(f"{'pair':<12}{'alpha':>6}{'R1, R2':>10}{'P1':>10}{'P2':>10}{'Q':>10}"
          f"{'roi diff':>10}")
    for label, d1, d2 in (("pinhole", np.zeros(5), np.zeros(5)), ("distorted", D1, D2)):
        rig = pair(size, d1, d2)
        for alpha in (0.0, 0.5, 1.0):
            r = stereo_rectify(rig, "left", "right", alpha=alpha)
            o = cv2_rect(rig, alpha, size)
            roi = max(np.max(np.abs(np.subtract(r.valid1, o[5]))),
                      np.max(np.abs(np.subtract(r.valid2, o[6]))))
            print(f"{label:<12}{alpha:>6}{max(rel(r.R1, o[0]), rel(r.R2, o[1])):>10.1e}"
                  f"{rel(r.P1, o[2]):>10.1e}{rel(r.P2, o[3]):>10.1e}{rel(r.Q, o[4]):>10.1e}"
                  f"{roi:>10}")
    rig = pair(size, D1, D2)
    print("\n   distorted pair: alpha=1 source border beyond the rectified image (px, 0 = exact);"
          " alpha=0 pixels of the valid rectangle without a source")
    r1, o1 = stereo_rectify(rig, "left", "right", alpha=1.0), cv2_rect(rig, 1.0, size)
    r0, o0 = stereo_rectify(rig, "left", "right", alpha=0.0), cv2_rect(rig, 0.0, size)
    crit = (cv2.TERM_CRITERIA_COUNT | cv2.TERM_CRITERIA_EPS, 100, 1e-15)
    for k, n in enumerate(("left", "right")):
        cam = rig.camera(n)
        b = border(size)
        po = cv2.undistortPoints(b.reshape(-1, 1, 2), cam.K, cam.dist, R=o1[k], P=o1[2 + k],
                                 criteria=crit).reshape(-1, 2)
        om = cv2.initUndistortRectifyMap(cam.K, cam.dist, o0[k], o0[2 + k], size, cv2.CV_32FC1)
        print(f"   {n:<6} alpha=1 overshoot: camcal {overshoot(r1.rectify_points(b, k), size):+.2e}"
              f"  OpenCV {overshoot(po, size):+.3f};  alpha=0 pixels without source: camcal "
              f"{no_source(*r0.maps()[k], (r0.valid1, r0.valid2)[k], size)}  OpenCV "
              f"{no_source(*om, o0[5 + k], size)}")


def speed(repeat):
    print(f"\n2. time, median of {repeat} runs, ms (shared machine: indicative)")
    print(f"{'image':<11}{'camcal rectify':>15}{'float maps':>12}{'fixed maps':>12}"
          f"{'cv2 rectify':>13}{'cv2 float maps':>16}{'cv2 fixed maps':>16}")
    for size, scale in (((640, 480), 1.0), ((1280, 960), 2.0)):
        rig = pair(size, D1, D2, scale)
        t_r = median_time(lambda rig=rig: stereo_rectify(rig, "left", "right"), repeat)
        rect = stereo_rectify(rig, "left", "right")

        def maps(fixed, rig=rig):
            stereo_rectify(rig, "left", "right").maps(fixed)

        t_mf = median_time(lambda: maps(False), repeat) - t_r
        t_mi = median_time(lambda: maps(True), repeat) - t_r
        o = cv2_rect(rig, 0.0, size)
        t_o = median_time(lambda rig=rig, size=size: cv2_rect(rig, 0.0, size), repeat)
        cams = (rig.camera("left"), rig.camera("right"))

        def cv_maps(kind, o=o, cams=cams, size=size):
            for k in (0, 1):
                cv2.initUndistortRectifyMap(cams[k].K, cams[k].dist, o[k], o[2 + k], size, kind)

        t_of = median_time(lambda: cv_maps(cv2.CV_32FC1), repeat)
        t_oi = median_time(lambda: cv_maps(cv2.CV_16SC2), repeat)
        del rect
        print(f"{size[0]}x{size[1]:<7}{1e3 * t_r:>15.1f}{1e3 * t_mf:>12.1f}{1e3 * t_mi:>12.1f}"
              f"{1e3 * t_o:>13.1f}{1e3 * t_of:>16.1f}{1e3 * t_oi:>16.1f}")


def opencv_corners(paths):
    out = []
    for p in paths:
        g = cv2.imread(str(p), cv2.IMREAD_GRAYSCALE)
        ok, c = cv2.findChessboardCorners(
            g, (9, 6), flags=cv2.CALIB_CB_ADAPTIVE_THRESH | cv2.CALIB_CB_NORMALIZE_IMAGE)
        if not ok:
            raise SystemExit(f"OpenCV finds no board in {p}")
        c = cv2.cornerSubPix(g, c, (11, 11), (-1, -1),
                             (cv2.TERM_CRITERIA_COUNT + cv2.TERM_CRITERIA_EPS, 30, 0.01))
        out.append(c.reshape(-1, 2).astype(np.float64))
    return out


def real_pairs():
    folder = DATASETS / "opencv_stereo_left_right" / "images"
    print("\n3. OpenCV stereo samples: vertical disparity of matching corners (px RMS) and "
          "stereo_calib.cpp's average epipolar error (px)")
    if not folder.is_dir():
        print("   (data set not available; skipped)")
        return
    left, right = sorted(folder.glob("left*.jpg")), sorted(folder.glob("right*.jpg"))
    size = (640, 480)
    obj = np.zeros((54, 3))
    obj[:, :2] = np.mgrid[0:9, 0:6].T.reshape(-1, 2) * 30.0
    dl, dr = camcal.detect(left, "chessboard:9x6:30"), camcal.detect(right, "chessboard:9x6:30")
    sources = {
        "OpenCV detector + cornerSubPix 11x11": (opencv_corners(left), opencv_corners(right),
                                                 [obj] * len(left)),
        "camcal.detect": ([d.pixels for d in dl], [d.pixels for d in dr],
                          [d.object_points for d in dl]),
    }
    print(f"   {'corners':<38}{'calibration':<35}{'rectification':<16}{'alpha':>6}"
          f"{'vertical':>10}{'epipolar':>10}{'f':>9}")
    crit = (cv2.TERM_CRITERIA_COUNT + cv2.TERM_CRITERIA_EPS, 100, 1e-5)
    for src, (p1s, p2s, objs) in sources.items():
        o32 = [o.astype(np.float32) for o in objs]
        i1, i2 = [p.astype(np.float32) for p in p1s], [p.astype(np.float32) for p in p2s]
        g = [cv2.calibrateCamera(o32, i, size, None, None, flags=cv2.CALIB_FIX_K3)[1:3]
             for i in (i1, i2)]
        _, Ka, Da, Kb, Db, R, T, _, F = cv2.stereoCalibrate(
            o32, i1, i2, g[0][0], g[0][1], g[1][0], g[1][1], size,
            flags=cv2.CALIB_USE_INTRINSIC_GUESS | cv2.CALIB_FIX_K3, criteria=crit)
        rigs = {"cv2.stereoCalibrate": camcal.Rig(
            {"left": camcal.Camera("opencv5", K=Ka, dist=Da.ravel(), image_size=size),
             "right": camcal.Camera("opencv5", K=Kb, dist=Db.ravel(), image_size=size)},
            {"left": camcal.Pose.identity(), "right": camcal.Pose(R, T.ravel())})}
        for reject in (True, False):
            with warnings.catch_warnings():
                warnings.simplefilter("ignore")
                res = camcal.calibrate_rig(
                    {"left": list(zip(objs, p1s, strict=True)),
                     "right": list(zip(objs, p2s, strict=True))},
                    image_sizes=size, models="opencv5", fix=("skew", "k3"), reject=reject)
            rigs[f"camcal.calibrate_rig{'' if reject else ' reject=False'}"] = res.rig
        p1, p2 = np.concatenate(p1s), np.concatenate(p2s)
        for cal, rig in rigs.items():
            for alpha in (0.0, 1.0):
                if cal == "cv2.stereoCalibrate":
                    o = cv2_rect(rig, alpha, size)
                    c1, c2 = rig.camera("left"), rig.camera("right")
                    r1 = cv2.undistortPoints(p1.reshape(-1, 1, 2), c1.K, c1.dist, R=o[0], P=o[2])
                    r2 = cv2.undistortPoints(p2.reshape(-1, 1, 2), c2.K, c2.dist, R=o[1], P=o[3])
                    v = np.sqrt(np.mean((r1.reshape(-1, 2)[:, 1] - r2.reshape(-1, 2)[:, 1]) ** 2))
                    u1 = cv2.undistortPoints(p1.reshape(-1, 1, 2), c1.K, c1.dist, P=c1.K)
                    u2 = cv2.undistortPoints(p2.reshape(-1, 1, 2), c2.K, c2.dist, P=c2.K)
                    l2 = cv2.computeCorrespondEpilines(u1, 1, F).reshape(-1, 3)
                    l1 = cv2.computeCorrespondEpilines(u2, 2, F).reshape(-1, 3)
                    u1, u2 = u1.reshape(-1, 2), u2.reshape(-1, 2)
                    epi = np.mean(np.abs(np.sum(np.c_[u1, np.ones(len(u1))] * l1, axis=1))
                                  + np.abs(np.sum(np.c_[u2, np.ones(len(u2))] * l2, axis=1)))
                    print(f"   {src:<38}{cal:<35}{'OpenCV':<16}{alpha:>6}{v:>10.4f}"
                          f"{epi:>10.4f}{o[2][0, 0]:>9.2f}")
                rect = stereo_rectify(rig, "left", "right", alpha=alpha)
                e = rectification_errors(rig, rect, p1, p2)
                print(f"   {src:<38}{cal:<35}{'camcal':<16}{alpha:>6}{e.vertical_rms:>10.4f}"
                      f"{e.epipolar_mean:>10.4f}{rect.P1[0, 0]:>9.2f}")


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repeat", type=int, default=3)
    args = ap.parse_args()
    cv2.setNumThreads(1)
    print(f"OpenCV {cv2.__version__}")
    agreement()
    speed(args.repeat)
    real_pairs()


if __name__ == "__main__":
    main()
