"""Wide-angle models (ucm, eucm, ds, ocam) against Kannala-Brandt (``fisheye``).

Three tables:

1. **Approximation**: each model calibrated (``camcal.calibrate``) on noise-free views rendered
   through a Kannala-Brandt lens of 190 degrees field of view (1280x960, image circle of radius
   470 px); the RMS and largest residual say how well the model can represent that lens. The
   double sphere paper (Usenko et al. 2018, table 2) reports the double sphere about as accurate
   as Kannala-Brandt with fewer parameters, and cheaper to evaluate.
2. **Projection time** per model on 1,000,000 camera-frame points (camcal's projection kernel,
   ``project_camera_frame``), without and with Jacobians, and the ratio to ``fisheye``.
3. **Convergence**: synthetic calibration with each model as the truth at 120, 180 and 220
   degrees, ``--seeds`` seeds each (noise 0.3 px), from camcal's own start: how many converged
   (final RMS at the noise level), the share of estimated parameters within 1 and 3 sigma of
   the truth (68.3 % and 99.7 % for a right covariance) and the largest deviation in sigmas.
   ``cv2.omnidir.calibrate`` (Mei's model with its distortion fixed at zero, which is the ucm)
   runs beside ``ucm`` where ``cv2.omnidir`` exists (opencv-contrib, not a camcal dependency:
   run with it on ``PYTHONPATH``).

Timings come from a shared machine; treat them as rough.

Usage: ``python bench/wide_models.py [--seeds 100] [--n 1000000] [--repeat 5]``
"""

from __future__ import annotations

import argparse
import time
import warnings

import numpy as np
from _timing import median_time

import camcal
from camcal.camera import project_camera_frame
from camcal.synth import wide_angle_views

SIZE = (1280, 960)
RADIUS = 470.0
KB = np.array([0.03, -0.01, 0.002, -0.0003])
WIDE = ("ucm", "eucm", "ds", "ocam")
#: The truth of each model in the convergence table (a lens of the EuRoC kind).
TRUTH = {"fisheye": KB, "ucm": [0.6], "eucm": [0.6, 1.1], "ds": [-0.2, 0.58],
         "ocam": [0.001, -0.4, -0.02, 0.005]}


def truth_camera(model: str, fov_deg: float, dist=None) -> camcal.Camera:
    """A ``model`` camera whose image circle of radius 470 px spans ``fov_deg``."""
    lens = camcal.models.get(model)
    d = np.asarray(TRUTH[model] if dist is None else dist, dtype=float)
    th = np.radians(fov_deg / 2)
    m, valid = lens.project(np.array([np.sin(th), 0.0, np.cos(th)]), d)
    if not valid:
        raise ValueError(f"{model} with {d} does not reach {fov_deg / 2} degrees")
    f = RADIUS / m[0]
    return camcal.Camera(model, params=np.r_[f, 0.998 * f, 642.6, 477.2, 0.0, d],
                         image_size=SIZE)


def calibrate_quiet(objs, uvs, model, **kw):
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        return camcal.calibrate(objs, uvs, SIZE, model=model, **kw)


# --- 1. approximation of a 190-degree Kannala-Brandt lens ------------------------------------
def approximation(n_views: int = 30) -> None:
    kb = truth_camera("fisheye", 190.0)
    objs, uvs = wide_angle_views(kb, 190.0, n_views=n_views, seed=11, noise=0.0)
    print(f"\n1. Fit to a 190-degree Kannala-Brandt lens ({n_views} noise-free views, "
          f"{sum(len(o) for o in objs)} corners, 1280x960)")
    print(f"{'model':9s} {'params':>6s} {'RMS px':>9s} {'max px':>9s}  status")
    for model in ("fisheye", *WIDE):
        try:
            res = calibrate_quiet(objs, uvs, model, reject=False)
        except camcal.errors.CalibrationError as exc:
            print(f"{model:9s} failed: {exc}")
            continue
        r = np.concatenate([x for x in res.residuals if x is not None])
        n_free = len(res.std)
        print(f"{model:9s} {n_free:6d} {res.rms:9.4f} {np.nanmax(np.linalg.norm(r, axis=1)):9.4f}"
              f"  {res.status}")


# --- 2. projection time ------------------------------------------------------------------
def timing(n: int, repeat: int) -> None:
    rng = np.random.default_rng(0)
    th = np.arccos(rng.uniform(np.cos(np.radians(95)), 1.0, n))  # within 95 degrees
    az = rng.uniform(0, 2 * np.pi, n)
    P = np.column_stack([np.sin(th) * np.cos(az), np.sin(th) * np.sin(az), np.cos(th)])
    P *= rng.uniform(0.5, 5.0, (n, 1))
    print(f"\n2. Projection of {n:,} points (camera frame), median of {repeat} runs")
    print(f"{'model':9s} {'no J ms':>9s} {'ratio':>6s} {'with J ms':>10s} {'ratio':>6s}")
    ref = None
    for model in ("fisheye", *WIDE):
        cam = truth_camera(model, 190.0)
        lens, p = cam.lens, cam.params
        t0 = median_time(lambda lens=lens, p=p: project_camera_frame(lens, p, P), repeat)
        t1 = median_time(lambda lens=lens, p=p: project_camera_frame(lens, p, P, True), repeat)
        ref = ref or (t0, t1)
        print(f"{model:9s} {1e3 * t0:9.1f} {t0 / ref[0]:6.2f} {1e3 * t1:10.1f} {t1 / ref[1]:6.2f}")
    print("(ratio: time / fisheye's; below 1 is cheaper)")


# --- 3. convergence from camcal's own start ------------------------------------------------
def omnidir_run(cv2, objs, uvs, cam):
    """cv2.omnidir.calibrate with k1, k2, p1, p2 fixed at zero (= ucm); returns the ucm vector
    or None when it fails."""
    obj = [o.reshape(1, -1, 3).astype(np.float64) for o in objs]
    img = [u.reshape(1, -1, 2).astype(np.float64) for u in uvs]
    flags = (cv2.omnidir.CALIB_FIX_K1 | cv2.omnidir.CALIB_FIX_K2 | cv2.omnidir.CALIB_FIX_P1
             | cv2.omnidir.CALIB_FIX_P2 | cv2.omnidir.CALIB_FIX_SKEW)
    crit = (cv2.TERM_CRITERIA_COUNT + cv2.TERM_CRITERIA_EPS, 300, 1e-10)
    try:
        rms, K, xi, D, *_ = cv2.omnidir.calibrate(obj, img, SIZE, None, None, None, flags, crit)
    except cv2.error:
        return None, np.nan
    xi = float(np.ravel(xi)[0])
    s = 1.0 + xi
    return np.array([K[0, 0] / s, K[1, 1] / s, K[0, 2], K[1, 2], 0.0, xi / s]), float(rms)


def convergence(seeds: int) -> None:
    try:
        import cv2

        cv2_omnidir = cv2 if hasattr(cv2, "omnidir") else None
    except ImportError:  # pragma: no cover - cv2 is a dependency
        cv2_omnidir = None
    print(f"\n3. Synthetic calibration, {seeds} seeds per row (20 views, 0.3 px noise), from "
          "camcal's own start")
    print(f"{'model':14s} {'fov':>4s} {'converged':>10s} {'<1 sigma':>9s} {'<3 sigma':>9s} "
          f"{'worst':>6s} {'median s':>9s}")
    for model in (*WIDE, "fisheye"):
        for fov in (120.0, 180.0, 220.0):
            cam = truth_camera(model, fov)
            conv, z_all, worst, times, omni = 0, [], 0.0, [], []
            for s in range(seeds):
                objs, uvs = wide_angle_views(cam, fov, seed=s)
                t0 = time.perf_counter()
                try:
                    res = calibrate_quiet(objs, uvs, model)
                except camcal.errors.CalibrationError:
                    continue
                times.append(time.perf_counter() - t0)
                if not (res.success and res.rms < 0.5):
                    continue
                conv += 1
                z = [abs(res.camera[n] - cam[n]) / sd for n, sd in res.std.items()]
                z_all += z
                worst = max(worst, max(z))
                if model == "ucm" and cv2_omnidir is not None:
                    omni.append(omnidir_run(cv2_omnidir, objs, uvs, cam))
            z = np.array(z_all)
            within1 = 100 * np.mean(z < 1) if z.size else np.nan
            within3 = 100 * np.mean(z < 3) if z.size else np.nan
            print(f"{model:14s} {fov:4.0f} {conv:5d}/{seeds:<4d} {within1:8.1f}% {within3:8.1f}% "
                  f"{worst:6.2f} {np.median(times):9.3f}")
            if model == "ucm":
                if cv2_omnidir is None:
                    print(f"{'  cv2.omnidir':14s} {fov:4.0f}  not available (needs opencv-contrib)")
                else:
                    ok = [(p, r) for p, r in omni if p is not None and r < 0.5]
                    err = [abs(p[5] - cam["alpha"]) for p, _ in ok]
                    ferr = [abs(p[0] / cam["fx"] - 1) for p, _ in ok]
                    print(f"{'  cv2.omnidir':14s} {fov:4.0f} {len(ok):5d}/{len(omni):<4d} "
                          f"median |d alpha| {np.median(err) if err else np.nan:.2e}, "
                          f"median |d fx|/fx {np.median(ferr) if ferr else np.nan:.2e}")


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--seeds", type=int, default=100)
    ap.add_argument("--n", type=int, default=1_000_000)
    ap.add_argument("--repeat", type=int, default=5)
    ap.add_argument("--skip", nargs="*", default=(), choices=("fit", "time", "converge"))
    a = ap.parse_args()
    if "fit" not in a.skip:
        approximation()
    if "time" not in a.skip:
        timing(a.n, a.repeat)
    if "converge" not in a.skip:
        convergence(a.seeds)


if __name__ == "__main__":
    main()
