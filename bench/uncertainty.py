"""Is camcal's uncertainty honest? Monte Carlo checks of every figure the uncertainty issue names.

Synthetic scenes: a 10x7 board (30 mm squares), 1280x960, 25 views whose centres lie anywhere
in the image, tilted up to 45 degrees, the board spanning 50-90 % of the image diagonal; 0.3 px
Gaussian noise. Two lenses:

- *clean*: ``opencv5`` truth (fx 1000, cx 645, k1 -0.2 ...), fitted with ``opencv5``;
- *lean*: an ``opencv8`` truth (the same plus k4, k5, k6 = 0.5, -0.2, 0.1), fitted with
  ``opencv5``, which is too lean for it at the image periphery.

0. Real images (the OpenCV samples in ``../shared``; skipped when absent): the classical,
   view-robust and jackknife sigma of fx, fy, cx, cy, k1, k2 (left and right, ``opencv5``,
   skew and k3 fixed), and the profile interval's width against the classical one.
1. Sigma against the spread: fixed poses, a new noise draw per seed; the empirical standard
   deviation of every estimated intrinsic against the mean reported classical and view-robust
   sigma (1.0 = honest).
2. Projection uncertainty at 9 pixels (centre, edge midpoints, corners) and 3 distances (the
   boards' median distance, 10 times it, infinity): the spread over seeds of where the point
   seen at the pixel (tied to the mean of the boards) projects, against the predicted 1-sigma.
3. Model-error detection with the default rejection on: the share of seeds that raise
   ``ModelErrorWarning`` for the lean and the clean lens (new poses every seed).
4. ``model="auto"`` (new poses every seed, rejection on): the share of lean seeds choosing
   ``opencv8`` or richer and of clean seeds choosing ``opencv5``; after the choice, the
   coverage of +-2 sigma (classical and view-robust) of every intrinsic the chosen model shares
   with the truth, and of the profile-likelihood +-2 sigma intervals (``profile=True``,
   :mod:`camcal.calibration.profile`; ``--no-profile`` leaves them out); seconds per
   calibration. Progress every 10 seeds.
5. Cost: the view-robust covariance against the whole calibration at 100 views; a 60 x 40
   projection-uncertainty map; ``cross_validate=True`` against the plain calibration (clean and
   lean lens, interleaved runs); ``profile=True`` against the plain calibration.

Usage: ``python bench/uncertainty.py [--seeds 200] [--auto-seeds 200] [--skip ...]``
(``--skip real sigma detection auto cost`` runs only the cross-validation cost).
"""

from __future__ import annotations

import argparse
import os
import sys
import time
import warnings

os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")

import numpy as np  # noqa: E402

import camcal  # noqa: E402
from camcal.errors import ModelErrorWarning  # noqa: E402
from camcal.synth import board_points, observe, random_poses  # noqa: E402

SIZE = (1280, 960)
CLEAN = camcal.Camera("opencv5", K=[[1000, 0, 645], [0, 1000, 480], [0, 0, 1]],
                      dist=[-0.2, 0.08, 0.001, -0.0005, -0.01], image_size=SIZE)
LEAN = camcal.Camera("opencv8", K=[[1000, 0, 645], [0, 1000, 480], [0, 0, 1]],
                     dist=[-0.2, 0.08, 0.001, -0.0005, -0.01, 0.5, -0.2, 0.1], image_size=SIZE)
CORE = ("fx", "fy", "cx", "cy")


OBJ = board_points()


def poses_for(cam, seed, n=25):
    return random_poses(cam, OBJ, n, seed=seed, tilt_deg=(0, 45), fill=(0.5, 0.9))


def run(cam, poses, seed, **kw):
    uvs = observe(cam, OBJ, poses, 0.3, seed=seed)
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        res = camcal.calibrate([OBJ] * len(poses), uvs, SIZE, **kw)
    return res, any(issubclass(w.category, ModelErrorWarning) for w in caught)


def sigma_vs_spread(seeds: int) -> None:
    poses = poses_for(CLEAN, 1)
    ref, _ = run(CLEAN, poses, 0)
    names = list(ref.std)
    est, cl, vw = [], [], []
    # projection: 9 pixels x 3 distances, tied to the mean of the (true) boards
    w, h = SIZE
    px = np.array([[x, y] for y in (0.0, (h - 1) / 2, h - 1.0) for x in (0.0, (w - 1) / 2,
                                                                          w - 1.0)])
    d0 = float(np.median([np.linalg.norm(p.t) for p in poses]))
    dists = [d0, 10 * d0, None]
    rays = CLEAN.unproject(px)
    targets = {}
    for d in dists:
        q = rays if d is None else d * rays
        targets[d] = [p.R.T @ (q - (0 if d is None else p.t)).T for p in poses]
    proj = {d: [] for d in dists}
    t0 = time.perf_counter()
    for s in range(seeds):
        res, _ = run(CLEAN, poses, 1000 + s)
        est.append([res.camera[n] for n in names])
        cl.append([res.std[n] for n in names])
        vw.append([res.std_views[n] for n in names])
        for d in dists:
            if d is None:
                q = np.mean([res.cam_from_board[k].R @ targets[d][k]
                             for k in range(len(poses))], axis=0).T
            else:
                q = np.mean([(res.cam_from_board[k].R @ targets[d][k]).T + res.cam_from_board[k].t
                             for k in range(len(poses))], axis=0)
            proj[d].append(res.camera.project(q))
    dt = time.perf_counter() - t0
    est, cl, vw = map(np.array, (est, cl, vw))
    spread = est.std(axis=0, ddof=1)
    print(f"1. clean opencv5, 25 views, {seeds} seeds ({dt:.0f} s): reported sigma / spread "
          f"(relative standard error of the spread {1 / np.sqrt(2 * (seeds - 1)):.3f})")
    print(f"{'param':>6} {'spread':>10} {'classical':>10} {'ratio':>6} {'view-robust':>12} "
          f"{'ratio':>6}")
    for k, n in enumerate(names):
        print(f"{n:>6} {spread[k]:10.4g} {cl[:, k].mean():10.4g} {cl[:, k].mean() / spread[k]:6.3f}"
              f" {vw[:, k].mean():12.4g} {vw[:, k].mean() / spread[k]:6.3f}")
    rc = cl.mean(axis=0) / spread
    rv = vw.mean(axis=0) / spread
    print(f"   classical within 10 %: {np.mean(np.abs(rc - 1) <= 0.10):.2f} of parameters "
          f"(worst {np.max(np.abs(rc - 1)):.3f}); view-robust within 15 %: "
          f"{np.mean(np.abs(rv - 1) <= 0.15):.2f} (worst {np.max(np.abs(rv - 1)):.3f})")
    print(f"\n2. projection uncertainty, predicted (classical, from seed 0) / Monte Carlo spread; "
          f"distances {d0:.3f}, {10 * d0:.2f}, infinity")
    labels = ["top-left", "top", "top-right", "left", "centre", "right", "bottom-left",
              "bottom", "bottom-right"]
    print(f"{'pixel':>13} " + " ".join(f"{('d=' + format(d, '.3g')) if d else 'infinity':>12}"
                                       for d in dists))
    worst = 0.0
    for i, lab in enumerate(labels):
        cells = []
        for d in dists:
            arr = np.array(proj[d])[:, i]
            mc = np.sqrt(0.5 * np.sum(np.var(arr, axis=0, ddof=1)))
            pred = float(ref.projection_uncertainty(px[i], d)[1])
            worst = max(worst, abs(pred / mc - 1))
            cells.append(f"{pred / mc:12.3f}")
        print(f"{lab:>13} " + " ".join(cells))
    print(f"   largest |predicted / spread - 1| = {worst:.3f} (goal 0.20)")


def detection(seeds: int) -> None:
    hits = {"lean": 0, "clean": 0}
    t0 = time.perf_counter()
    for s in range(seeds):
        for name, cam in (("lean", LEAN), ("clean", CLEAN)):
            _, warned = run(cam, poses_for(cam, 10 + s), 5000 + s)
            hits[name] += warned
    dt = time.perf_counter() - t0
    print(f"\n3. ModelErrorWarning with rejection on, {seeds} seeds each ({dt:.0f}"
          f" s): lean {hits['lean'] / seeds:.3f} (goal >= 0.95), clean {hits['clean'] / seeds:.3f}"
          f" (goal <= 0.05)")


def _inside(truth: float, interval) -> bool:
    lo, hi = interval
    return bool(np.nan_to_num(lo, nan=-np.inf) <= truth <= np.nan_to_num(hi, nan=np.inf))


def auto(seeds: int, profile: bool = True) -> None:
    """``model="auto"`` on the issue's scene; coverage of +-2 sigma (classical and view-robust)
    of every intrinsic the chosen model shares with the truth, and (``profile``) of the
    profile-likelihood +-2 sigma intervals (classical and view-robust)."""
    picks = {"lean": [], "clean": []}
    cover = {"lean": {}, "clean": {}}
    times = {"lean": [], "clean": []}
    t0 = time.perf_counter()
    for s in range(seeds):
        for name, cam in (("lean", LEAN), ("clean", CLEAN)):
            t1 = time.perf_counter()
            res, _ = run(cam, poses_for(cam, 20 + s), 7000 + s, model="auto", profile=profile)
            times[name].append(time.perf_counter() - t1)
            picks[name].append(res.camera.model)
            for n in res.std:
                if n not in cam.param_names:
                    continue
                err = abs(res.camera[n] - cam[n])
                c = cover[name].setdefault(n, [[], [], [], []])
                c[0].append(err <= 2 * res.std[n])
                c[1].append(err <= 2 * res.std_views[n])
                if profile:
                    c[2].append(_inside(cam[n], res.profile_interval[n]))
                    c[3].append(_inside(cam[n], res.profile_interval_views[n]))
        if (s + 1) % 10 == 0 or s + 1 == seeds:
            rich = np.mean([camcal.models.get(m).n_params >= camcal.models.get("opencv8").n_params
                            for m in picks["lean"]])
            c5 = np.mean([m == "opencv5" for m in picks["clean"]])
            print(f"   ... {s + 1} seeds, {time.perf_counter() - t0:.0f} s: lean opencv8 or "
                  f"richer {rich:.3f}, clean opencv5 {c5:.3f}", flush=True)
    n8 = camcal.models.get("opencv8").n_params
    rich = np.mean([camcal.models.get(m).n_params >= n8 for m in picks["lean"]])
    c5 = np.mean([m == "opencv5" for m in picks["clean"]])
    print(f"\n4. model='auto', {seeds} seeds each ({time.perf_counter() - t0:.0f} s): lean chose "
          f"opencv8 or richer {rich:.3f} (goal >= 0.9), clean chose opencv5 {c5:.3f} "
          "(goal >= 0.9)")
    for name in ("lean", "clean"):
        counts = {m: picks[name].count(m) for m in sorted(set(picks[name]))}
        t = np.array(times[name])
        print(f"   {name}: choices {counts}; {np.median(t):.2f} s per calibration "
              f"(range {t.min():.2f}-{t.max():.2f}{'; profile=True included' if profile else ''})")
        print(f"   {name}: +-2 sigma coverage after the choice, classical / view-robust "
              "(goal >= 0.9):")
        print("     " + ", ".join(f"{n} {np.mean(c[0]):.2f}/{np.mean(c[1]):.2f} (n={len(c[0])})"
                                  for n, c in cover[name].items()))
        if profile:
            print(f"   {name}: coverage of the profile-likelihood +-2 sigma intervals "
                  "(profile=True), classical / view-robust (goal >= 0.9):")
            print("     " + ", ".join(f"{n} {np.mean(c[2]):.2f}/{np.mean(c[3]):.2f}"
                                      for n, c in cover[name].items()))


def cost() -> None:
    from camcal.calibration.uncertainty import covariances

    poses = random_poses(CLEAN, OBJ, 100, seed=3)
    uvs = observe(CLEAN, OBJ, poses, 0.3, seed=4)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        camcal.calibrate([OBJ] * 100, uvs, SIZE)
        t = []
        for _ in range(5):
            t0 = time.perf_counter()
            res = camcal.calibrate([OBJ] * 100, uvs, SIZE)
            t.append(time.perf_counter() - t0)
    # the view-robust part alone: the classical covariance is needed anyway
    from camcal.calibration.options import CalibrationOptions, CameraSpec
    from camcal.calibration.start import fit_camera
    from camcal.calibration.views import check_views

    views = check_views([OBJ] * 100, uvs, SIZE)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        fitted = fit_camera(views, CameraSpec("camera"), CalibrationOptions()).fitted
    sol = fitted.sol
    tv = []
    for _ in range(5):
        t0 = time.perf_counter()
        covariances(sol.problem, sol.result)
        tv.append(time.perf_counter() - t0)
    from camcal.optimize import marginal_covariance

    tc = []
    for _ in range(5):
        t0 = time.perf_counter()
        marginal_covariance(sol.problem, sol.result)
        tc.append(time.perf_counter() - t0)
    extra = np.median(tv) - np.median(tc)
    print(f"\n5. cost at 100 views: calibrate {np.median(t) * 1e3:.1f} ms; both covariances "
          f"{np.median(tv) * 1e3:.1f} ms, classical alone {np.median(tc) * 1e3:.1f} ms: the "
          f"view-robust one adds {extra * 1e3:.1f} ms = {extra / np.median(t):.1%} of the "
          "calibration (goal <= 10 %)")
    tm = []
    for _ in range(5):
        t0 = time.perf_counter()
        res.uncertainty_map()
        tm.append(time.perf_counter() - t0)
    print(f"   60 x 40 projection-uncertainty map: {np.median(tm) * 1e3:.1f} ms (goal <= 100 ms)")
    cross_validation_cost()
    profile_cost()


def profile_cost(seeds: int = 10) -> None:
    """``profile=True`` against the plain calibration on section 4's scene (the model the auto
    choice makes: opencv5 for the clean lens, opencv8 for the lean one), one capture per seed."""
    for name, cam, model in (("clean", CLEAN, "opencv5"), ("lean", LEAN, "opencv8")):
        ratios, plain, prof = [], [], []
        for s in range(seeds):
            uvs = observe(cam, OBJ, poses_for(cam, 20 + s), 0.3, seed=7000 + s)
            with warnings.catch_warnings():
                warnings.simplefilter("ignore")
                t0 = time.perf_counter()
                camcal.calibrate([OBJ] * 25, uvs, SIZE, model=model)
                t1 = time.perf_counter()
                camcal.calibrate([OBJ] * 25, uvs, SIZE, model=model, profile=True)
                t2 = time.perf_counter()
            plain.append(t1 - t0)
            prof.append(t2 - t1)
            ratios.append((t2 - t1) / (t1 - t0))
        r = np.array(ratios)
        print(f"   profile=True at 25 views, {name} ({model}), {seeds} captures: "
              f"{np.median(prof):.2f} s against {np.median(plain) * 1e3:.0f} ms plain, "
              f"{np.median(r):.1f} x (range {r.min():.1f}-{r.max():.1f} x)")


def cross_validation_cost(repeat: int = 7) -> None:
    """``cross_validate=True`` against the plain calibration, 25 views, clean and lean lens
    (interleaved runs; median and range of the per-pair ratio)."""
    for name, cam in (("clean", CLEAN), ("lean", LEAN)):
        poses = poses_for(cam, 1)
        uvs = observe(cam, OBJ, poses, 0.3, seed=2)
        a, b = [], []
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            camcal.calibrate([OBJ] * 25, uvs, SIZE, cross_validate=True)
            for _ in range(repeat):
                t0 = time.perf_counter()
                camcal.calibrate([OBJ] * 25, uvs, SIZE)
                a.append(time.perf_counter() - t0)
                t0 = time.perf_counter()
                camcal.calibrate([OBJ] * 25, uvs, SIZE, cross_validate=True)
                b.append(time.perf_counter() - t0)
        r = np.array(b) / np.array(a)
        print(f"   cross_validate at 25 views, {name}: {np.median(b) / np.median(a):.2f} x the "
              f"plain calibration ({np.median(b) * 1e3:.0f} / {np.median(a) * 1e3:.0f} ms; "
              f"per-pair ratios {r.min():.2f}-{r.max():.2f}; goal <= 3)")


def real() -> None:
    """The real check: the OpenCV sample images (left and right, ``opencv5``, skew and k3
    fixed), classical, view-robust and leave-one-view-out jackknife sigma, and the
    profile-likelihood +-2 sigma interval; skipped when ``../shared`` is absent."""
    from pathlib import Path

    root = (Path(__file__).resolve().parents[2] / "shared" / "datasets"
            / "opencv_stereo_left_right" / "images")
    if not root.is_dir():
        print(f"\n0. real images: {root} not found, skipped")
        return
    print("\n0. OpenCV sample images, opencv5 with skew and k3 fixed: one sigma classical, "
          "view-robust, jackknife; view-robust / jackknife (goal within 1.3); profile "
          "+-2 sigma / (4 classical sigma) as the interval's width")
    print(f"   {'camera':6s} {'param':5s} {'classical':>10s} {'view-rob.':>10s} {'jackknife':>10s}"
          f" {'vr / jk':>8s} {'jk / cl':>8s} {'profile width':>14s}")
    for cam in ("left", "right"):
        dets = camcal.detect(sorted(str(p) for p in root.glob(f"{cam}*.jpg")),
                             "chessboard:9x6:30", workers=1)
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            res = camcal.calibrate([d.object_points for d in dets], [d.pixels for d in dets],
                                   dets[0].image_size, fix=("skew", "k3"), jackknife=True,
                                   profile=True)
        for p in ("fx", "fy", "cx", "cy", "k1", "k2"):
            cl, vr, jk = res.std[p], res.std_views[p], res.std_jackknife[p]
            lo, hi = res.profile_interval[p]
            print(f"   {cam:6s} {p:5s} {cl:10.4g} {vr:10.4g} {jk:10.4g} {vr / jk:8.2f} "
                  f"{jk / cl:8.2f} {(hi - lo) / (4 * cl):14.3f}")


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--seeds", type=int, default=200)
    ap.add_argument("--auto-seeds", type=int, default=200)
    ap.add_argument("--no-profile", action="store_true",
                    help="section 4 without profile=True (faster; no profile coverage)")
    ap.add_argument("--skip", nargs="*", default=(),
                    choices=["real", "sigma", "detection", "auto", "cost", "cv-cost"])
    args = ap.parse_args(argv)
    if "real" not in args.skip:
        real()
    if "sigma" not in args.skip:
        sigma_vs_spread(args.seeds)
    if "detection" not in args.skip:
        detection(args.seeds)
    if "auto" not in args.skip:
        auto(args.auto_seeds, profile=not args.no_profile)
    if "cost" not in args.skip:
        cost()
    elif "cv-cost" not in args.skip:
        cross_validation_cost()
    return 0


if __name__ == "__main__":
    sys.exit(main())
