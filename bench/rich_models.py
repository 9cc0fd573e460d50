"""Rich lens models: how fast camcal's splined model projects, with its sparse Jacobian.

Section ``projection`` (:func:`projection_speed`): a calibration-sized problem, 50 views of a
10 x 7 board (3500 points), on ``splined:order=3:nx=16:ny=12:fov=120`` with realistic knots.
Rows: the projection alone; the projection with ``d m / d p`` and the knots' sparse Jacobian
(``Splined.project_sparse``, the solver's path: 16 knots per point); the dense fallback of the
generic API (``Model.project(jacobian=True)``, 384 knot columns per point) and the camera's
dense pixel Jacobians (``Camera.project_jacobians``); the knot block of the normal equations
``J^T J`` accumulated from the sparse form against the dense product; ``opencv8`` for scale; and
``mrcal.project`` with gradients on the same points when mrcal's interpreter is there
(``CAMCAL_MRCAL_PYTHON``, default ``/work/mrcal-venv/bin/python``). Medians of ``--repeat``
runs; ratios against the sparse path. The sparse path is also timed as the first calls of a
fresh process, before glibc's mmap threshold has risen (see the comment in the code).

Section ``fit`` (:func:`lens_no_model_fits`): ``camcal.synth.lenses.bumped_lens`` (a barrel, a
decentred element and a local bump), 50 views of a 10 x 7 board at 2 cm, 0.2 px noise, fitted with
``opencv8`` and with the splined model: residual noise estimate, model-error warnings, the
projection error against the truth (``camcal.compare``, at infinity, after the fitted rotation)
over the image, the time, peak memory growth and the regularisation's share of the cost.

Section ``uncertainty`` (:func:`splined_uncertainty`, ``--seeds``): fixed poses, a new noise draw
per seed, the splined calibration each time; the spread over the seeds of where the point seen
at each of 9 pixels of the boards' region projects (tied to the mean of the true boards, as
:mod:`camcal.calibration.projection` defines it) at the boards' median distance and at infinity,
against the reported 1-sigma of seed 0 (1.0 = honest; the issue's goal: within 25 %).

Section ``conversion``: see ``bench/conversion.py`` (the fit of one model to another).

Usage: ``python bench/rich_models.py [--repeat 21] [--views 50] [--seeds 100]
[--only projection fit uncertainty]``
"""

from __future__ import annotations

import argparse
import os
import subprocess
import tempfile
from pathlib import Path

import numpy as np
from _timing import median_time

import camcal
from camcal.models import splined as sp
from camcal.synth import in_image

MRCAL_PYTHON = os.environ.get("CAMCAL_MRCAL_PYTHON", "/work/mrcal-venv/bin/python")


def _scene(lens, views: int, seed: int = 0):
    """Camera-frame corners of ``views`` board poses, all inside the image of the example."""
    cam = camcal.Camera(lens, params=lens.example, image_size=(640, 480))
    rng = np.random.default_rng(seed)
    gx, gy = np.meshgrid(np.arange(10) * 0.04, np.arange(7) * 0.04)
    board = np.stack([gx, gy, np.zeros_like(gx)], -1).reshape(-1, 3) - [0.18, 0.12, 0.0]
    pts = []
    while len(pts) < views:
        pose = camcal.Pose.from_rvec(rng.normal(0, 0.35, 3),
                                     [rng.uniform(-0.2, 0.2), rng.uniform(-0.15, 0.15),
                                      rng.uniform(0.35, 0.7)])
        Xc = pose.apply(board)
        uv = cam.project(Xc)
        if np.all(np.isfinite(uv)) and in_image(uv, (640, 480)).all():
            pts.append(Xc)
    return cam, np.concatenate(pts)


def _jtj_sparse(knots, weights, J_core, n_dist):
    """Knot block of J^T J for pixels' x (``fx w``) rows: accumulated over the 16 x 16 knot
    pairs of each point (``np.bincount``), as a solver builds it from the sparse form."""
    nk = n_dist // 2
    pair = (knots[:, :, None] * nk + knots[:, None, :]).reshape(-1)
    ww = (weights[:, :, None] * weights[:, None, :]).reshape(-1)
    return np.bincount(pair, ww, nk * nk).reshape(nk, nk), J_core.T @ J_core


def projection_speed(args) -> None:
    lens = sp.model()
    cam, Xc = _scene(lens, args.views)
    n = Xc.shape[0]
    rng = np.random.default_rng(1)
    dist = np.array(lens.example[5:]) + rng.normal(0, 0.01, lens.n_dist)
    cam = cam.with_params(np.concatenate([cam.params[:5], dist]))
    X, Y, Z = (np.ascontiguousarray(Xc[:, i]) for i in range(3))
    o8 = camcal.models.get("opencv8")
    cam8 = camcal.Camera("opencv8", params=o8.example, image_size=(640, 480))

    # Timed first, in a fresh process: glibc's mmap threshold is still at 128 KiB, so each
    # (16, n) output is a fresh mapping whose pages fault in. Once a large array has been freed
    # (as in any solver run) the threshold rises and the same call is several times faster.
    t_fresh = median_time(lambda: lens._project_sparse_xyz(X, Y, Z, dist), args.repeat)
    sparse = lens.project_sparse(Xc, dist)
    J_dense = cam.project_jacobians(Xc).d_params.reshape(2 * n, -1)
    t_sparse = median_time(lambda: lens._project_sparse_xyz(X, Y, Z, dist), args.repeat)
    rows = [
        ("splined project (no Jacobian)", median_time(lambda: lens._project_xyz(
            X, Y, Z, dist, False), args.repeat)),
        ("splined project + d m/dp + sparse knots (solver path)", t_sparse),
        ("  the same, first calls of a fresh process", t_fresh),
        ("splined project_sparse (public, (n, 16) arrays)", median_time(
            lambda: lens.project_sparse(Xc, dist), args.repeat)),
        ("splined dense d m/d dist (2, 384, n) fallback", median_time(
            lambda: lens._project_xyz(X, Y, Z, dist, True), args.repeat)),
        ("splined Camera.project_jacobians (dense, 389 cols)", median_time(
            lambda: cam.project_jacobians(Xc), args.repeat)),
        ("J^T J knot block from the sparse form", median_time(
            lambda: _jtj_sparse(sparse.knots, sparse.weights, J_dense[:, :5], lens.n_dist),
            args.repeat)),
        ("J^T J from the dense Jacobian (7000 x 389)", median_time(
            lambda: J_dense.T @ J_dense, args.repeat)),
        ("opencv8 Camera.project_jacobians (reference)", median_time(
            lambda: cam8.project_jacobians(Xc), args.repeat)),
    ]
    mr = _mrcal_time(lens, cam.params, Xc, args.repeat)
    if mr is not None:
        rows.append(("mrcal.project with gradients (its own interpreter)", mr))
    print(f"\nsplined projection, {args.views} views x 70 corners = {n} points "
          f"({lens.name}, median of {args.repeat})")
    print(f"{'':56s} {'ms':>9s} {'x sparse path':>14s}")
    for name, t in rows:
        print(f"{name:56s} {1e3 * t:9.3f} {t / t_sparse:14.2f}")
    nk = lens.nx * lens.ny
    print(f"sparse Jacobian entries per point: {sparse.knots.shape[1]} knots of {nk}; "
          f"dense: {lens.n_dist} columns")
    if mr is None:
        print(f"(mrcal not timed: no interpreter with mrcal at {MRCAL_PYTHON})")


def _mrcal_time(lens, params, Xc, repeat: int):
    """Median time of ``mrcal.project(..., get_gradients=True)`` in mrcal's interpreter."""
    if not Path(MRCAL_PYTHON).is_file():
        return None
    code = (
        "import sys, time, numpy as np, mrcal\n"
        "z = np.load(sys.argv[1]); X = z['X']; i = z['i']; m = str(z['m'])\n"
        "mrcal.project(X, m, i, get_gradients=True)\n"
        "t = []\n"
        f"for _ in range({int(repeat)}):\n"
        "    t0 = time.perf_counter(); mrcal.project(X, m, i, get_gradients=True)\n"
        "    t.append(time.perf_counter() - t0)\n"
        "print(np.median(t))\n"
    )
    with tempfile.TemporaryDirectory() as tmp:
        path = Path(tmp) / "in.npz"
        np.savez(path, X=Xc, i=np.concatenate([params[:4], params[5:]]), m=lens.mrcal_lensmodel)
        res = subprocess.run([MRCAL_PYTHON, "-c", code, str(path)], capture_output=True,
                             text=True, timeout=300)
    if res.returncode != 0:
        return None
    return float(res.stdout.strip())


SPLINED = "splined:order=3:nx=16:ny=12:fov=120"


def _bumped(views: int = 50, seed: int = 1):
    from camcal.synth import board_points, random_poses
    from camcal.synth.lenses import bumped_lens

    truth = bumped_lens()
    obj = board_points(10, 7, 0.02)
    return truth, obj, random_poses(truth, obj, views, seed=seed, fill=(0.3, 0.6))


def lens_no_model_fits(args) -> None:
    import resource
    import time
    import warnings

    from camcal.synth import observe

    truth, obj, poses = _bumped(args.views)
    uvs = observe(truth, obj, poses, 0.2, seed=2)
    print(f"bumped_lens, {args.views} views, 0.2 px noise:")
    print(f"{'model':>38} {'sigma px':>9} {'error vs truth px':>18} {'seconds':>8} "
          f"{'peak MB':>8}  model-error warnings")
    for model in ("opencv8", SPLINED):
        before = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss
        t0 = time.perf_counter()
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            res = camcal.calibrate([obj] * len(uvs), uvs, truth.image_size, model=model)
        dt = time.perf_counter() - t0
        grow = (resource.getrusage(resource.RUSAGE_SELF).ru_maxrss - before) / 1024
        err = camcal.compare(res.camera, truth).rms
        print(f"{model:>38} {res.sigma:9.4f} {err:18.4f} {dt:8.2f} {grow:8.0f}  "
              f"{len(res.model_error)}" + (f" (regularisation {res.regularization_share:.2%} "
                                           "of the cost)" if res.regularization_share else ""))


def splined_uncertainty(args) -> None:
    import time
    import warnings

    from camcal.synth import observe

    truth, obj, poses = _bumped(args.views)
    w, h = truth.image_size
    px = np.array([[x, y] for y in (0.25 * h, 0.5 * h, 0.75 * h) for x in (0.2 * w, 0.5 * w,
                                                                           0.8 * w)])
    d0 = float(np.median([np.linalg.norm(p.t) for p in poses]))
    rays = truth.unproject(px)
    targets = {d: [p.R.T @ ((rays if d is None else d * rays) - (0 if d is None else p.t)).T
                   for p in poses] for d in (d0, None)}
    proj = {d0: [], None: []}
    ref = None
    t0 = time.perf_counter()
    for s in range(args.seeds):
        uvs = observe(truth, obj, poses, 0.2, seed=1000 + s)
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            res = camcal.calibrate([obj] * len(uvs), uvs, truth.image_size, model=SPLINED,
                                   reject=False)
        ref = ref or res
        for d in (d0, None):
            R = [p.R for p in res.cam_from_board]
            if d is None:
                q = np.mean([R[k] @ targets[d][k] for k in range(len(poses))], axis=0).T
            else:
                q = np.mean([(R[k] @ targets[d][k]).T + res.cam_from_board[k].t
                             for k in range(len(poses))], axis=0)
            proj[d].append(res.camera.project(q))
        if (s + 1) % 10 == 0:
            print(f"   {s + 1} seeds, {time.perf_counter() - t0:.0f} s", flush=True)
    print(f"splined projection uncertainty, {args.seeds} seeds: predicted (classical, seed 0) "
          f"/ Monte Carlo spread at d = {d0:.3f} and at infinity")
    worst = 0.0
    for i, p in enumerate(px):
        cells = []
        for d in (d0, None):
            arr = np.array(proj[d])[:, i]
            mc = np.sqrt(0.5 * np.sum(np.var(arr, axis=0, ddof=1)))
            pred = float(ref.projection_uncertainty(p, d)[1])
            worst = max(worst, abs(pred / mc - 1))
            cells.append(f"{pred:.4f} / {mc:.4f} = {pred / mc:5.2f}")
        print(f"   pixel ({p[0]:6.1f}, {p[1]:6.1f}): " + ";  ".join(cells))
    print(f"   largest |predicted / spread - 1| = {worst:.3f} (goal 0.25)")


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repeat", type=int, default=21)
    ap.add_argument("--views", type=int, default=50)
    ap.add_argument("--seeds", type=int, default=100)
    ap.add_argument("--only", nargs="+", default=["projection", "fit", "uncertainty"])
    args = ap.parse_args()
    if "projection" in args.only:
        projection_speed(args)
    if "fit" in args.only:
        lens_no_model_fits(args)
    if "uncertainty" in args.only:
        splined_uncertainty(args)


if __name__ == "__main__":
    main()
