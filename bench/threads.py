"""BLAS threads inside the solver: one thread against two, on a quiet and on a loaded machine.

The calibration's dense linear algebra is on small matrices; OpenBLAS's second thread only adds
synchronisation, and on a loaded machine it waits for a busy core at every small call. camcal
limits the BLAS to one thread inside ``calibrate`` / ``calibrate_rig`` (threadpoolctl,
``CalibrationOptions.blas_threads``, default 1) whatever the process's environment; this table
shows why.

Each cell runs in a fresh process that starts with OpenBLAS at 2 threads
(``OPENBLAS_NUM_THREADS=2``) and calls ``calibrate_rig`` (4 cameras x 100 frames, the scene of
``bench/rig.py``) or ``calibrate`` (1 camera x 50 views) with ``blas_threads=1`` (camcal's
default) or ``blas_threads=None`` (the environment's 2 threads); the median of ``--repeat`` calls
after one warm-up. "loaded": a busy-loop process on each core for the whole measurement
(what a shared machine, or the user's own detection threads, look like).

Usage: ``python bench/threads.py [--repeat 5]``
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys


def _child(root: str, case: str, threads, repeat: int) -> float:
    code = f"""
import json, sys, time, warnings
sys.path.insert(0, {root!r})
sys.path.insert(0, {root + '/bench'!r})
import numpy as np
import camcal
from camcal.calibration.options import CalibrationOptions
import rig as R
opts = CalibrationOptions(blas_threads={threads!r})
if {case!r} == "rig":
    cams = {{"left": R.opencv5(1000, 640, 480, -0.2, 0.08),
             "right": R.opencv5(1010, 632, 470, -0.18, 0.06),
             "c": R.opencv5(990, 645, 485, -0.22, 0.09),
             "d": R.opencv5(1005, 636, 476, -0.19, 0.07)}}
    cfr = {{"left": camcal.Pose.identity(),
            "right": camcal.Pose.from_rvec([0.01, -0.02, 0.004], [-0.1, 0.001, 0.002]),
            "c": camcal.Pose.from_rvec([-0.01, 0.01, 0.0], [0.1, 0.0, 0.0]),
            "d": camcal.Pose.from_rvec([0.0, 0.015, -0.01], [0.0, -0.1, 0.0])}}
    views = R.common(R.scene(cams, cfr, 400, seed=11)[0])
    views = {{k: v[:100] for k, v in views.items()}}
    run = lambda: camcal.calibrate_rig(views, R.SIZE, options=opts)
else:
    from camcal.synth import board_points, observe, random_poses
    cam = R.opencv5(1000, 640, 480, -0.2, 0.08)
    obj = board_points()
    poses = random_poses(cam, obj, 50, seed=3)
    uvs = observe(cam, obj, poses, 0.3, seed=4)
    run = lambda: camcal.calibrate([obj] * 50, uvs, R.SIZE, options=opts)
with warnings.catch_warnings():
    warnings.simplefilter("ignore")
    run()
    times = []
    for _ in range({repeat}):
        t0 = time.perf_counter(); run(); times.append(time.perf_counter() - t0)
print(json.dumps(sorted(times)[len(times) // 2]))
"""
    env = dict(os.environ, OPENBLAS_NUM_THREADS="2", OMP_NUM_THREADS="2")
    out = subprocess.run([sys.executable, "-c", code], env=env, capture_output=True, text=True,
                         check=True)
    return float(json.loads(out.stdout.strip().splitlines()[-1]))


def _load(n: int):
    return [subprocess.Popen([sys.executable, "-c", "while True: pass"]) for _ in range(n)]


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repeat", type=int, default=5)
    args = ap.parse_args(argv)
    root = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
    print(f"calibrate_rig 4 x 100 and calibrate 1 x 50, median of {args.repeat} calls, "
          f"OpenBLAS started at 2 threads; {os.cpu_count()} cores")
    print(f"{'machine':>8} {'problem':>10} {'1 thread s':>11} {'2 threads s':>12} {'ratio':>6}")
    for label, n_load in (("quiet", 0), ("loaded", os.cpu_count() or 2)):
        procs = _load(n_load)
        try:
            for case in ("rig", "single"):
                one = _child(root, case, 1, args.repeat)
                two = _child(root, case, None, args.repeat)
                name = "4 x 100" if case == "rig" else "1 x 50"
                print(f"{label:>8} {name:>10} {one:11.3f} {two:12.3f} {two / one:6.2f}")
        finally:
            for p in procs:
                p.kill()
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
