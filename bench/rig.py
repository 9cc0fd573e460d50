"""Rig calibration: speed against OpenCV, and whether the reported sigma is the real spread.

1. Speed. The same synthetic observations (a 10x7 board, 1280x960 ``opencv5`` cameras, 0.3 px
   noise, every camera seeing every frame) go to camcal and to OpenCV, each as a user would run
   it from the corners:

   - 2 cameras x N frames: ``camcal.calibrate_rig(views, fix=("skew", "k3"))`` against
     ``cv2.calibrateCamera`` for each camera followed by ``cv2.stereoCalibrate`` with
     ``CALIB_USE_INTRINSIC_GUESS | CALIB_FIX_K3`` (the same free parameters);
   - 4 cameras x 100 frames: the same against ``cv2.calibrateMultiview`` (pinhole model for all,
     as OpenCV needs, intrinsics from ``calibrateCamera`` as its guess).

   Median wall time of ``--repeat`` runs (alternating, one warm-up), the ratio OpenCV / camcal,
   and both RMS values. Single-threaded numpy and OpenCV.

2. Monte Carlo (``--seeds``, default 400). A rig of 4 cameras with mixed models (two ``opencv5``,
   one ``fisheye`` seeing about 180 degrees, one ``opencv8``: a wide-angle lens, fx 600, with
   strong barrel distortion) where camera d never sees the board in a frame camera a sees: the
   even frames are placed to cover camera a's image and the odd ones camera d's, a sees only
   the even ones and d only the odd ones (20 each). Fixed poses, a new noise draw per seed. For
   every estimated intrinsic and extrinsic the table gives the mean reported sigma over the
   empirical spread of the estimates (1.0 = honest), the same with the rms of the reported
   sigma, and the share of seeds whose error from the truth lies inside their own +-2 sigma
   (0.95 = honest). At 400 seeds the spread itself has a relative standard error of 3.5 %, so
   an honest sigma is within 10 % of it for every parameter; at 100 seeds (7.1 %) about one
   parameter in six misses 10 % by chance alone.

   An earlier camera d (fx 900, mild distortion k1 0.3, k4 0.6) left its rational coefficients
   undetermined by its 20 views (reported sigma of k1 about 150; camcal warned so in every
   seed): estimates that wander along a flat valley from seed to seed have no spread a
   linearised sigma could match, so that lens could not test the sigma.

Usage: ``python bench/rig.py [--repeat 5] [--seeds 400] [--skip-speed] [--skip-mc]``
"""

from __future__ import annotations

import argparse
import os
import sys
import time
import warnings

os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")
os.environ.setdefault("OMP_NUM_THREADS", "1")

import cv2  # noqa: E402
import numpy as np  # noqa: E402

import camcal  # noqa: E402
from camcal.synth import board_points, random_poses  # noqa: E402
from camcal.synth.scene import in_image  # noqa: E402

cv2.setNumThreads(1)
SIZE = (1280, 960)


def opencv5(f, cx, cy, k1, k2):
    return camcal.Camera("opencv5", K=[[f, 0, cx], [0, f * 0.999, cy], [0, 0, 1]],
                         dist=[k1, k2, 0.0008, -0.0004, 0.0], image_size=SIZE)


def scene(cams, cam_from_rig, n_frames, noise=0.3, seed=0, drop=(), poses=None):
    names = list(cams)
    obj = board_points()
    if poses is None:
        poses = random_poses(cams[names[0]], obj, n_frames, seed=seed, fill=(0.3, 0.5))
    rng = np.random.default_rng(seed + 1000)
    views = {n: [] for n in names}
    for f, rig_from_board in enumerate(poses):
        for n in names:
            uv = cams[n].project(obj, cam_from_rig[n] @ rig_from_board)
            ok = np.all(in_image(uv, SIZE, 2.0)) and (n, f) not in drop
            views[n].append((obj, uv + rng.normal(0, noise, uv.shape)) if ok else None)
    return views, poses


def common(views):
    n = len(next(iter(views.values())))
    keep = [f for f in range(n) if all(v[f] is not None for v in views.values())]
    return {k: [v[f] for f in keep] for k, v in views.items()}


def run_camcal(views):
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        return camcal.calibrate_rig(views, SIZE, models="opencv5", fix=("skew", "k3"))


def run_stereo_cv(views):
    names = list(views)
    obj = [v[0].astype(np.float32) for v in views[names[0]]]
    pts = {n: [v[1].astype(np.float32) for v in views[n]] for n in names}
    flags = cv2.CALIB_FIX_K3
    K, D = {}, {}
    for n in names:
        _, K[n], D[n], _, _ = cv2.calibrateCamera(obj, pts[n], SIZE, None, None, flags=flags)
    rms, *_ = cv2.stereoCalibrate(obj, pts[names[0]], pts[names[1]], K[names[0]], D[names[0]],
                                  K[names[1]], D[names[1]], SIZE,
                                  flags=cv2.CALIB_USE_INTRINSIC_GUESS | cv2.CALIB_FIX_K3)
    return rms


def run_multiview_cv(views):
    names = list(views)
    F = len(views[names[0]])
    obj = [views[names[0]][f][0].astype(np.float32) for f in range(F)]
    pts = [[views[n][f][1].astype(np.float32) for f in range(F)] for n in names]
    mask = np.ones((len(names), F), dtype=np.uint8)
    Ks, Ds = [], []
    for c in range(len(names)):
        _, K, D, _, _ = cv2.calibrateCamera(obj, pts[c], SIZE, None, None, flags=cv2.CALIB_FIX_K3)
        Ks.append(K)
        Ds.append(D)
    models = np.full(len(names), cv2.CALIB_MODEL_PINHOLE, dtype=np.uint8)
    flags_intr = np.full(len(names), cv2.CALIB_FIX_K3, dtype=int)
    out = cv2.calibrateMultiview(obj, pts, [SIZE] * len(names), mask, models, Ks, Ds, None, None,
                                 flagsForIntrinsics=flags_intr,
                                 flags=cv2.CALIB_USE_INTRINSIC_GUESS)
    return out[0]


def timed(fn, *a):
    t = time.perf_counter()
    out = fn(*a)
    return time.perf_counter() - t, out


def alternate(fa, fb, views, repeat):
    fa(views)
    fb(views)
    ta, tb = [], []
    for _ in range(repeat):
        t, ra = timed(fa, views)
        ta.append(t)
        t, rb = timed(fb, views)
        tb.append(t)
    return float(np.median(ta)), float(np.median(tb)), ra, rb


def speed(repeat: int) -> None:
    cams = {"left": opencv5(1000, 640, 480, -0.2, 0.08),
            "right": opencv5(1010, 632, 470, -0.18, 0.06)}
    cfr = {"left": camcal.Pose.identity(),
           "right": camcal.Pose.from_rvec([0.01, -0.02, 0.004], [-0.1, 0.001, 0.002])}
    print("camcal.calibrate_rig vs OpenCV " + cv2.__version__ + f": 10x7 board, 1280x960 opencv5 "
          f"(k3 and skew fixed), 0.3 px noise; median of {repeat} runs, 1 thread")
    print(f"{'cameras x frames':>17} {'camcal s':>9} {'OpenCV s':>9} {'ratio':>6} "
          f"{'camcal rms':>11} {'OpenCV rms':>11}  OpenCV function")
    for n in (10, 25, 50, 100):
        views = common(scene(cams, cfr, 3 * n, seed=n)[0])
        views = {k: v[:n] for k, v in views.items()}
        tc, to, rc, ro = alternate(run_camcal, run_stereo_cv, views, repeat)
        label = f"2 x {len(views['left'])}"
        print(f"{label:>17} {tc:9.4f} {to:9.4f} {to / tc:6.2f} "
              f"{rc.rms:11.7f} {ro:11.7f}  calibrateCamera x2 + stereoCalibrate")
    cams4 = dict(cams)
    cams4["c"] = opencv5(990, 645, 485, -0.22, 0.09)
    cams4["d"] = opencv5(1005, 636, 476, -0.19, 0.07)
    cfr4 = dict(cfr)
    cfr4["c"] = camcal.Pose.from_rvec([-0.01, 0.01, 0.0], [0.1, 0.0, 0.0])
    cfr4["d"] = camcal.Pose.from_rvec([0.0, 0.015, -0.01], [0.0, -0.1, 0.0])
    views = common(scene(cams4, cfr4, 400, seed=11)[0])
    views = {k: v[:100] for k, v in views.items()}
    try:
        tc, to, rc, ro = alternate(run_camcal, run_multiview_cv, views, max(1, repeat // 2))
        label = f"4 x {len(views['left'])}"
        print(f"{label:>17} {tc:9.4f} {to:9.4f} {to / tc:6.2f} "
              f"{rc.rms:11.7f} {float(ro):11.7f}  calibrateCamera x4 + calibrateMultiview")
    except cv2.error as exc:
        print(f"4 x 100: cv2.calibrateMultiview failed: {str(exc).splitlines()[-1]}")


def mixed_rig():
    fish = camcal.Camera("fisheye", K=[[330, 0, 640], [0, 330, 480], [0, 0, 1]],
                         dist=[0.02, -0.005, 0.001, -0.0002], image_size=SIZE)
    # a wide-angle lens with strong barrel distortion, the kind the rational model is for: its
    # coefficients are determined by 20 views (a milder lens leaves them undetermined)
    c8 = camcal.Camera("opencv8", K=[[600, 0, 640], [0, 600, 480], [0, 0, 1]],
                       dist=[-0.4, 0.15, 0.0005, 0.0003, 0.0, -0.1, 0.2, 0.0], image_size=SIZE)
    cams = {"a": opencv5(1000, 640, 480, -0.2, 0.08), "b": opencv5(1010, 632, 470, -0.18, 0.06),
            "c": fish, "d": c8}
    cfr = {"a": camcal.Pose.identity(),
           "b": camcal.Pose.from_rvec([0.01, -0.03, 0.005], [-0.12, 0.002, 0.001]),
           "c": camcal.Pose.from_rvec([0.0, 0.02, 0.0], [-0.08, 0.0, 0.0]),
           "d": camcal.Pose.from_rvec([0.0, -0.01, 0.01], [-0.05, 0.01, 0.0])}
    return cams, cfr


def mc_poses(cams, cfr, n: int, seed: int) -> list:
    """``rig_from_board`` of the Monte Carlo's frames: the even ones placed to cover camera a's
    image (a, b and c see them), the odd ones to cover camera d's (b and c may see them too)."""
    obj = board_points()
    for_a = random_poses(cams["a"], obj, n // 2, seed=seed, fill=(0.3, 0.5))
    for_d = random_poses(cams["d"], obj, n // 2, seed=seed + 1, fill=(0.3, 0.5))
    poses = []
    for pa, pd in zip(for_a, for_d, strict=True):
        poses += [cfr["a"].inverse() @ pa, cfr["d"].inverse() @ pd]
    return poses


def monte_carlo(seeds: int) -> None:
    cams, cfr = mixed_rig()
    n = 40
    drop = {("d", f) for f in range(0, n, 2)} | {("a", f) for f in range(1, n, 2)}
    models = {"a": "opencv5", "b": "opencv5", "c": "fisheye", "d": "opencv8"}
    fix = {"a": ("skew", "k3"), "b": ("skew", "k3"), "c": ("skew",), "d": ("skew", "k3")}
    poses = mc_poses(cams, cfr, n, seed=7)
    est, rep, rep_v, z = {}, {}, {}, {}
    truth = {}
    for cam, c in cams.items():
        truth.update({(cam, p): v for p, v in zip(c.param_names, c.params, strict=True)})
    t0 = time.perf_counter()
    fails = 0
    for s in range(seeds):
        views, _ = scene(cams, cfr, n, seed=7 + 1000 * (s + 1), drop=drop, poses=poses)
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            try:
                res = camcal.calibrate_rig(views, SIZE, models=models, fix=fix)
            except camcal.errors.CalibrationError:
                fails += 1
                continue
        for cam in cams:
            for p, v in zip(res.cameras[cam].param_names, res.cameras[cam].params, strict=True):
                if p in res.std[cam]:
                    est.setdefault((cam, p), []).append(v)
                    rep.setdefault((cam, p), []).append(res.std[cam][p])
                    rep_v.setdefault((cam, p), []).append(res.std_views[cam][p])
                    z.setdefault((cam, p), []).append((v - truth[(cam, p)]) / res.std[cam][p])
            if cam != "a":
                pose = res.rig.pose("a", cam)
                rel = pose @ cfr[cam].inverse()
                vals = list(np.degrees(rel.rvec)) + list(pose.t)
                err = list(np.degrees(rel.rvec)) + list(pose.t - cfr[cam].t)
                for k, p in enumerate(("rx", "ry", "rz", "tx", "ty", "tz")):
                    est.setdefault((cam, p), []).append(vals[k])
                    z.setdefault((cam, p), []).append(err[k] / res.std[cam][p])
                    rep.setdefault((cam, p), []).append(res.std[cam][p])
                    rep_v.setdefault((cam, p), []).append(res.std_views[cam][p])
    dt = time.perf_counter() - t0
    print(f"\nMonte Carlo: 4-camera rig (opencv5, opencv5, fisheye ~180 deg, opencv8), {n} "
          f"frames, camera d never with camera a; {seeds} seeds ({fails} failed), {dt:.0f} s")
    print("(ratio: mean reported sigma / spread of the estimates; view-robust: the same for "
          "std_views; +-2 sigma: share of seeds whose error from the truth is inside their own "
          "+-2 sigma, 0.95 when honest)")
    print(f"{'camera.param':>14} {'spread':>10} {'mean sigma':>11} {'ratio':>6} "
          f"{'rms ratio':>10} {'view-robust':>12} {'+-2 sigma':>10}")
    ratios, rms_ratios = [], []
    for key in est:
        spread = float(np.std(est[key], ddof=1))
        m = float(np.nanmean(rep[key]))
        rms = float(np.sqrt(np.nanmean(np.square(rep[key]))))
        mv = float(np.nanmean(rep_v[key]))
        zz = np.asarray(z[key])
        cover = float(np.mean(np.abs(zz[np.isfinite(zz)]) <= 2.0))
        ratios.append(m / spread)
        rms_ratios.append(rms / spread)
        print(f"{key[0] + '.' + key[1]:>14} {spread:10.4g} {m:11.4g} {m / spread:6.2f} "
              f"{rms / spread:10.2f} {mv / spread:12.2f} {cover:10.2f}")
    se = 1.0 / np.sqrt(2 * (seeds - fails - 1))
    for label, r in (("mean sigma / spread", np.array(ratios)),
                     ("rms sigma / spread", np.array(rms_ratios))):
        print(f"ratio {label}: median {np.median(r):.3f}, min {r.min():.3f}, max {r.max():.3f}; "
              f"share within 10 %: {np.mean(np.abs(r - 1) <= 0.10):.2f}")
    print(f"(the spread itself has a relative standard error of {se:.3f} at this many seeds; "
          "the rms of the reported sigma is what the spread estimates when each seed's error is "
          "normal with its own sigma, the mean is smaller wherever the sigma varies by seed)")


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repeat", type=int, default=5)
    ap.add_argument("--seeds", type=int, default=400)
    ap.add_argument("--skip-speed", action="store_true")
    ap.add_argument("--skip-mc", action="store_true")
    args = ap.parse_args(argv)
    if not args.skip_speed:
        speed(args.repeat)
    if not args.skip_mc:
        monte_carlo(args.seeds)
    return 0


if __name__ == "__main__":
    sys.exit(main())
