"""Memory: the peak resident-set growth of ``camcal.calibrate`` against ``cv2.calibrateCamera``.

The observations of ``bench/calibrate.py`` (a 10x7 board, a 1280x960 ``opencv5`` camera, 0.3 px
noise), N views for N in 100, 400, 1600, 3200. Each library calibrates them in a fresh process
(``--repeat`` processes each, alternating; the median is printed): the observations are made
and converted to the library's input layout, the process's peak RSS is reset (Linux:
``/proc/self/clear_refs``, then ``VmHWM``), the calibration runs once, and the growth is the
peak minus the RSS before it. Both get the defaults a user calls (camcal: closed form, stages,
outlier stage, classical and view-robust covariances, model-error tests; OpenCV: k1, k2, p1,
p2, k3). One thread each.

With ``--root DIR`` the camcal of another checkout (e.g. an earlier commit made by ``git
worktree add``) is measured instead of this one.

Usage: ``python bench/memory.py [--views 100 400 1600 3200] [--repeat 3] [--root DIR]``
"""

from __future__ import annotations

import argparse
import os
import subprocess
import sys

_CHILD = r"""
import os, sys, warnings
for v in ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS"):
    os.environ[v] = "1"
import numpy as np
import cv2
import camcal
sys.path.insert(0, sys.argv[3])
from calibrate import SIZE, scene

def status(key):
    with open("/proc/self/status") as f:
        for line in f:
            if line.startswith(key + ":"):
                return int(line.split()[1])  # kB
    raise SystemExit(f"no {key} in /proc/self/status")

n, which = int(sys.argv[1]), sys.argv[2]
cv2.setNumThreads(1)
objs, uvs = scene(n)
if which == "opencv":
    cv_obj = [np.ascontiguousarray(o, dtype=np.float64) for o in objs]
    cv_img = [np.ascontiguousarray(u, dtype=np.float64).reshape(-1, 1, 2) for u in uvs]
    def run():
        return cv2.calibrateCamera(cv_obj, cv_img, SIZE, None, None)
else:
    warnings.simplefilter("ignore")
    def run():
        return camcal.calibrate(objs, uvs, SIZE)
with open("/proc/self/clear_refs", "w") as f:
    f.write("5")  # reset VmHWM to the current RSS
before = status("VmRSS")
out = run()
print(status("VmHWM") - before)
"""


def _growth(n: int, which: str, root: str) -> float:
    here = os.path.dirname(os.path.abspath(__file__))
    # camcal from root, run from its bench folder (``-c`` puts the working directory first
    # on the path: a checkout there would shadow root)
    out = subprocess.run([sys.executable, "-c", _CHILD, str(n), which, here],
                         env={**os.environ, "PYTHONPATH": root}, cwd=here,
                         capture_output=True, text=True, check=True)
    return int(out.stdout.split()[-1]) / 1024.0  # MB


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--views", type=int, nargs="+", default=[100, 400, 1600, 3200])
    ap.add_argument("--repeat", type=int, default=3)
    ap.add_argument("--root", default=os.path.dirname(os.path.dirname(os.path.abspath(__file__))),
                    help="the checkout whose camcal is measured (default: this one)")
    args = ap.parse_args(argv)
    if not os.path.exists("/proc/self/clear_refs"):
        print("needs Linux's /proc/self/clear_refs (peak RSS reset)")
        return 1
    print(f"peak RSS growth of one calibration, fresh process, median of {args.repeat}; "
          f"camcal from {args.root}")
    head = f"{'N':>5} {'camcal MB':>10} {'OpenCV MB':>10} {'ratio':>6}"
    print(head)
    print("-" * len(head))
    for n in args.views:
        ours, theirs = [], []
        for _ in range(args.repeat):
            ours.append(_growth(n, "camcal", args.root))
            theirs.append(_growth(n, "opencv", args.root))
        a, b = sorted(ours)[len(ours) // 2], sorted(theirs)[len(theirs) // 2]
        print(f"{n:>5} {a:>10.1f} {b:>10.1f} {a / b:>6.2f}", flush=True)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
