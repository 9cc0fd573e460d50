"""Statistical accuracy of ``camcal.calibrate``: spread over noise seeds vs the Cramer-Rao bound.

One fixed N = 25 scene (10x7 board, 1280x960 ``opencv5`` camera, fx ~ 1000) is observed with
``--seeds`` independent draws of 0.3 px Gaussian pixel noise and calibrated each time with the
defaults. Per free intrinsic parameter the table gives

- the bias (mean estimate minus truth) and the empirical RMSE about the truth,
- the Cramer-Rao bound: the square root of the diagonal of ``sigma^2 (J^T J)^-1`` restricted to the
  intrinsics, with ``J`` the Jacobian of all pixels with respect to all parameters (intrinsics
  and every pose) at the TRUE values, by central differences of ``Camera.project`` (independent of
  the optimiser's analytic Jacobians and of its pose parametrisation),
- the sigma camcal reports (mean over seeds) against the empirical standard deviation.

Goals: RMSE / CRLB <= 1.05 (an efficient estimator) and reported / empirical within 10 %. With
S seeds a ratio of standard deviations is itself uncertain by about ``1 / sqrt(2 S)`` (5 % at
S = 200), printed as "+-" under the table.

Usage: ``python bench/accuracy.py [--seeds 200]``
"""

from __future__ import annotations

import argparse
import os
import warnings

for _var in ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS"):
    os.environ.setdefault(_var, "1")

import numpy as np  # noqa: E402

import camcal  # noqa: E402
from camcal.synth import board_points, observe, random_poses  # noqa: E402

SIZE = (1280, 960)
TRUE = camcal.Camera("opencv5", K=[[1000.0, 0, 640.0], [0, 1000.0, 480.0], [0, 0, 1]],
                     dist=[-0.2, 0.08, 0.001, -0.0005, -0.01], image_size=SIZE)
NOISE = 0.3
FREE = ("fx", "fy", "cx", "cy", "k1", "k2", "p1", "p2", "k3")


def crlb(obj: np.ndarray, poses, h: float = 1e-6) -> np.ndarray:
    """Cramer-Rao standard deviations of FREE at the truth, by central differences."""
    names = TRUE.param_names
    free_idx = [names.index(n) for n in FREE]
    V, n = len(poses), obj.shape[0]
    J = np.zeros((V * n * 2, len(FREE) + 6 * V))

    def pixels(params, pose_params):
        cam = TRUE.with_params(params)
        return np.concatenate([cam.project(obj, camcal.Pose.from_params(p)).ravel()
                               for p in pose_params])

    p0 = TRUE.params.copy()
    q0 = np.array([p.params for p in poses])
    for c, k in enumerate(free_idx):
        step = h * max(1.0, abs(p0[k]))
        dp = np.zeros_like(p0)
        dp[k] = step
        J[:, c] = (pixels(p0 + dp, q0) - pixels(p0 - dp, q0)) / (2 * step)
    for v in range(V):
        rows = slice(v * n * 2, (v + 1) * n * 2)
        for k in range(6):
            step = h * max(1.0, abs(q0[v, k]))
            dq = np.zeros(6)
            dq[k] = step
            plus = TRUE.project(obj, camcal.Pose.from_params(q0[v] + dq)).ravel()
            minus = TRUE.project(obj, camcal.Pose.from_params(q0[v] - dq)).ravel()
            J[rows, len(FREE) + 6 * v + k] = (plus - minus) / (2 * step)
    # invert in unit-diagonal scaling (pixels and distortion coefficients differ by 1e6)
    d = np.linalg.norm(J, axis=0)
    cov = NOISE**2 * np.linalg.inv((J / d).T @ (J / d)) / np.outer(d, d)
    return np.sqrt(np.diag(cov)[: len(FREE)])


def main(argv=None) -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--seeds", type=int, default=200)
    ap.add_argument("--views", type=int, default=25)
    args = ap.parse_args(argv)
    obj = board_points()
    poses = random_poses(TRUE, obj, args.views, seed=7)
    bound = crlb(obj, poses)
    est = np.empty((args.seeds, len(FREE)))
    rep = np.empty_like(est)
    n_warn = 0
    for s in range(args.seeds):
        uvs = observe(TRUE, obj, poses, NOISE, seed=1000 + s)
        with warnings.catch_warnings(record=True) as w:
            warnings.simplefilter("always")
            res = camcal.calibrate([obj] * args.views, uvs, SIZE)
        n_warn += len(w)
        est[s] = [res.camera[n] for n in FREE]
        rep[s] = [res.std[n] for n in FREE]
    truth = np.array([TRUE[n] for n in FREE])
    err = est - truth
    rmse = np.sqrt(np.mean(err**2, axis=0))
    spread = np.std(est, axis=0, ddof=1)
    reported = np.mean(rep, axis=0)
    print(f"camcal.calibrate accuracy: N = {args.views} views, {args.seeds} noise seeds of "
          f"{NOISE} px, opencv5, skew fixed ({n_warn} warnings)")
    head = (f"{'param':>6} {'true':>10} {'bias':>10} {'RMSE':>10} {'CRLB':>10} {'RMSE/CRLB':>9} "
            f"{'empirical':>10} {'reported':>10} {'rep/emp':>7}")
    print(head)
    print("-" * len(head))
    for k, name in enumerate(FREE):
        print(f"{name:>6} {truth[k]:>10.5g} {err[:, k].mean():>10.3g} {rmse[k]:>10.3g} "
              f"{bound[k]:>10.3g} {rmse[k] / bound[k]:>9.3f} {spread[k]:>10.3g} "
              f"{reported[k]:>10.3g} {reported[k] / spread[k]:>7.3f}")
    se = 1.0 / np.sqrt(2 * args.seeds)
    ok1 = np.all(rmse / bound <= 1.05)
    ok2 = np.all(np.abs(reported / spread - 1) <= 0.10)
    print(f"sampling uncertainty of each ratio: +-{se:.3f} (1 sigma)")
    print(f"goal RMSE/CRLB <= 1.05: {'met' if ok1 else 'NOT met'}; "
          f"reported sigma within 10 % of the spread: {'met' if ok2 else 'NOT met'}")


if __name__ == "__main__":
    main()
