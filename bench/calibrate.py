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
(``cv2.setNumThreads(1)``) unless ``--threads`` says otherwise. The first calibration raises
glibc's allocator thresholds for the process (``camcal._alloc``); OpenCV's calls, in the same
process, run with them too (``CAMCAL_MALLOC=default`` keeps the system's for both).

With ``--baseline DIR`` (a checkout of another camcal version, e.g. 0.1.0 made by
``git worktree add DIR v0.1.0-commit``) it instead times that version's ``camcal.calibrate``
against this one on the same observations (pickled once, so both see identical arrays), each
in a fresh process per round, the two alternating round by round (``--rounds``), and prints
per N the fastest and the median round of each and the ratio baseline / current (> 1: this
version faster). That is the check of "at the same speed or better" that does not depend on
OpenCV's own time, which moves between runs and days on a shared machine.

Usage: ``python bench/calibrate.py [--repeat 5] [--views 10 25 50 100 200 400]
[--baseline DIR --rounds 6]``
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


_TIMER = """
import pickle, sys, time, warnings
import numpy as np
import camcal
warnings.simplefilter("ignore")
scenes, size, repeat = pickle.load(open(sys.argv[1], "rb"))
out = []
for n, (objs, uvs) in scenes.items():
    camcal.calibrate(objs, uvs, size)
    ts = []
    for _ in range(repeat):
        t0 = time.perf_counter()
        camcal.calibrate(objs, uvs, size)
        ts.append(time.perf_counter() - t0)
    out.append(f"{n} {float(np.median(ts))!r}")
print(" ".join(out))
"""


def against_baseline(baseline: str, views, repeat: int, rounds: int) -> None:
    """This checkout's ``camcal.calibrate`` against the one in ``baseline`` (see the module
    docstring), on identical observations."""
    import pickle
    import subprocess
    import tempfile
    from pathlib import Path

    here = str(Path(__file__).resolve().parents[1])
    roots = {"baseline": str(Path(baseline).resolve()), "current": here}
    for root in roots.values():
        if not (Path(root) / "camcal" / "__init__.py").is_file():
            raise SystemExit(f"--baseline: no camcal package in {root}")
    with tempfile.TemporaryDirectory() as tmp:
        data = Path(tmp) / "scenes.pkl"
        data.write_bytes(pickle.dumps(({n: scene(n) for n in views}, SIZE, repeat)))
        times = {name: {n: [] for n in views} for name in roots}
        for _ in range(rounds):
            for name, root in roots.items():
                env = {**os.environ, "PYTHONPATH": root}
                # run in the temporary folder: ``-c`` puts the working directory first on the
                # path, and a checkout there would shadow ``root``
                out = subprocess.run([sys.executable, "-c", _TIMER, str(data)], env=env,
                                     cwd=tmp, capture_output=True, text=True,
                                     check=True).stdout.split()
                for n, t in zip(out[::2], out[1::2], strict=True):
                    times[name][int(n)].append(float(t))
    print(f"camcal.calibrate, baseline {roots['baseline']} against this checkout: the same "
          f"observations, median of {repeat} runs per round, {rounds} rounds alternating")
    head = (f"{'N':>5} {'baseline min':>13} {'current min':>12} {'ratio':>6} "
            f"{'baseline med':>13} {'current med':>12} {'ratio':>6}")
    print(head)
    print("-" * len(head))
    for n in views:
        b, c = np.array(times["baseline"][n]), np.array(times["current"][n])
        print(f"{n:>5} {1e3 * b.min():>11.2f}ms {1e3 * c.min():>10.2f}ms "
              f"{b.min() / c.min():>6.2f} {1e3 * np.median(b):>11.2f}ms "
              f"{1e3 * np.median(c):>10.2f}ms {np.median(b) / np.median(c):>6.2f}")


def main(argv=None) -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repeat", type=int, default=5)
    ap.add_argument("--views", type=int, nargs="+", default=[10, 25, 50, 100, 200, 400])
    ap.add_argument("--threads", type=int, default=1)
    ap.add_argument("--baseline", help="a checkout of another camcal version to time against")
    ap.add_argument("--rounds", type=int, default=6, help="rounds of the --baseline comparison")
    args = ap.parse_args(argv)
    if args.baseline:
        against_baseline(args.baseline, args.views, args.repeat, args.rounds)
        return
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
