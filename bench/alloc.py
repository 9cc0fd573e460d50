"""The allocator thresholds of ``camcal._alloc``: page faults and time per calibration, with
camcal's thresholds and with the system's (``CAMCAL_MALLOC=default``).

The observations of ``bench/calibrate.py`` (a 10x7 board, a 1280x960 ``opencv5`` camera, 0.3 px
noise), N views for N in 10, 25, 100, 400. Each setting runs in its own fresh process (the
thresholds are per process), the settings alternating ``--rounds`` times: after two untimed
calibrations, ``--repeat`` calibrations of the same views are timed by the process's CPU time
(user and system: the kernel's work of faulting pages in is the cost), and their minor page
faults counted (``getrusage``). Per N the table gives the median over the rounds of each
figure per calibration, and the ratio of the times (> 1: camcal's thresholds faster). Linux
with glibc only (elsewhere camcal leaves the allocator alone). One BLAS thread.

Usage: ``python bench/alloc.py [--views 10 25 100 400] [--repeat 10] [--rounds 3]``
"""

from __future__ import annotations

import argparse
import os
import subprocess
import sys
from pathlib import Path

_CHILD = r"""
import os, resource, sys, warnings
for v in ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS"):
    os.environ[v] = "1"
import camcal
sys.path.insert(0, sys.argv[3])
from calibrate import SIZE, scene
warnings.simplefilter("ignore")
objs, uvs = scene(int(sys.argv[1]))
repeat = int(sys.argv[2])
for _ in range(2):
    camcal.calibrate(objs, uvs, SIZE)
a = resource.getrusage(resource.RUSAGE_SELF)
for _ in range(repeat):
    camcal.calibrate(objs, uvs, SIZE)
b = resource.getrusage(resource.RUSAGE_SELF)
cpu = (b.ru_utime + b.ru_stime) - (a.ru_utime + a.ru_stime)
print(cpu / repeat, (b.ru_minflt - a.ru_minflt) / repeat)
"""

_TUNABLES = ("MALLOC_TRIM_THRESHOLD_", "MALLOC_MMAP_THRESHOLD_", "MALLOC_TOP_PAD_",
             "MALLOC_MMAP_MAX_", "GLIBC_TUNABLES", "CAMCAL_MALLOC")


def _run(n: int, repeat: int, system: bool) -> tuple[float, float]:
    env = {k: v for k, v in os.environ.items() if k not in _TUNABLES}
    if system:
        env["CAMCAL_MALLOC"] = "default"
    here = str(Path(__file__).resolve().parent)
    out = subprocess.run([sys.executable, "-c", _CHILD, str(n), str(repeat), here], env=env,
                         capture_output=True, text=True, check=True).stdout.split()
    return float(out[0]), float(out[1])


def main(argv=None) -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--views", type=int, nargs="+", default=[10, 25, 100, 400])
    ap.add_argument("--repeat", type=int, default=10)
    ap.add_argument("--rounds", type=int, default=3)
    args = ap.parse_args(argv)
    import platform
    import statistics

    if platform.system() != "Linux" or platform.libc_ver()[0] != "glibc":
        raise SystemExit("bench/alloc.py: the thresholds are glibc's; nothing to compare here")
    print(f"camcal.calibrate, CPU time and minor page faults per calibration, median of "
          f"{args.rounds} fresh processes per setting ({args.repeat} calibrations each)")
    head = (f"{'N':>5} {'system ms':>10} {'faults':>8} {'camcal ms':>10} {'faults':>8} "
            f"{'ratio':>6}")
    print(head)
    print("-" * len(head))
    for n in args.views:
        runs = {True: [], False: []}
        for _ in range(args.rounds):
            for system in (True, False):
                runs[system].append(_run(n, args.repeat, system))
        (ts, fs), (tc, fc) = ([statistics.median(x) for x in zip(*runs[s], strict=True)]
                              for s in (True, False))
        print(f"{n:>5} {1e3 * ts:>10.2f} {fs:>8.0f} {1e3 * tc:>10.2f} {fc:>8.0f} "
              f"{ts / tc:>6.2f}", flush=True)


if __name__ == "__main__":
    main()
