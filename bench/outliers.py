"""Outlier rejection: does it find the bad corners and keep the clean ones?

Synthetic scenes as in ``bench/calibrate.py`` (10x7 board, 1280x960 ``opencv5``, 25 views,
0.3 px noise); in each seed 5 % of the corners are displaced by 5-50 px in a random direction.
For the default stage (``calibrate(...)``) and with a Huber loss (``robust="huber"``) the table
gives the precision (rejected corners that were displaced) and recall (displaced corners that
were rejected) over all seeds, the number of clean corners rejected, the seeds with any, and the
clean views dropped. A second part checks noise-free data with a lens model that is too lean
(an ``opencv8`` truth fitted with ``opencv5``): no clean corner may be rejected there, the
model error must be reported instead.

Usage: ``python bench/outliers.py [--seeds 500]``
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
TRUE = camcal.Camera("opencv5", K=[[1000, 0, 640], [0, 1000, 480], [0, 0, 1]],
                     dist=[-0.2, 0.08, 0.001, -0.0005, -0.01], image_size=SIZE)
LEAN = camcal.Camera("opencv8", K=[[1000, 0, 645], [0, 1000, 480], [0, 0, 1]],
                     dist=[-0.2, 0.08, 0.001, -0.0005, -0.01, 0.5, -0.2, 0.1], image_size=SIZE)


OBJ = board_points()


def displaced(seed):
    rng = np.random.default_rng(seed)
    poses = random_poses(TRUE, OBJ, 25, seed=seed)
    uvs = observe(TRUE, OBJ, poses, 0.3, seed=seed + 1)
    bad = []
    for uv in uvs:
        m = rng.random(len(uv)) < 0.05
        ang = rng.uniform(0, 2 * np.pi, m.sum())
        mag = rng.uniform(5, 50, m.sum())
        uv[m] += np.c_[np.cos(ang), np.sin(ang)] * mag[:, None]
        # a displaced corner stays in the image, as a detector's would
        np.clip(uv, 0.0, [SIZE[0] - 1.0, SIZE[1] - 1.0], out=uv)
        bad.append(set(np.nonzero(m)[0].tolist()))
    return uvs, bad


def score(seeds: int, robust) -> None:
    tp = fp = fn = 0
    seeds_fp = views_dropped = 0
    t0 = time.perf_counter()
    for s in range(seeds):
        uvs, bad = displaced(s)
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            res = camcal.calibrate([OBJ] * 25, uvs, SIZE, robust=robust)
        rejected = [set() for _ in uvs]
        for o in res.outliers:
            if o.index is None:
                views_dropped += 1
                rejected[o.view] |= set(range(len(OBJ)))
            else:
                rejected[o.view].add(o.index)
        f = 0
        for v in range(25):
            tp += len(rejected[v] & bad[v])
            f += len(rejected[v] - bad[v])
            fn += len(bad[v] - rejected[v])
        fp += f
        seeds_fp += f > 0
    precision = tp / max(tp + fp, 1)
    recall = tp / max(tp + fn, 1)
    label = "default" if robust is None else f"robust={robust}"
    print(f"{label:>15} {precision:10.4f} {recall:8.4f} {fp:13d} {seeds_fp:15d} "
          f"{views_dropped:13d}   ({time.perf_counter() - t0:.0f} s)")


def lean(seeds: int) -> None:
    rejected = warned = 0
    for s in range(seeds):
        poses = random_poses(LEAN, OBJ, 25, seed=s, tilt_deg=(0, 45), fill=(0.5, 0.9))
        uvs = observe(LEAN, OBJ, poses, 0.0)
        with warnings.catch_warnings(record=True) as caught:
            warnings.simplefilter("always")
            res = camcal.calibrate([OBJ] * 25, uvs, SIZE)
        rejected += sum(len(OBJ) if o.index is None else 1 for o in res.outliers)
        warned += any(issubclass(w.category, ModelErrorWarning) for w in caught)
    print(f"\nnoise-free, lean model (opencv8 truth, opencv5 fit), {seeds} seeds: {rejected} "
          f"clean corners rejected (goal 0); model error reported in {warned} of {seeds} seeds")


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--seeds", type=int, default=500)
    ap.add_argument("--lean-seeds", type=int, default=50)
    args = ap.parse_args(argv)
    print(f"5 % of corners displaced by 5-50 px, 25 views, 0.3 px noise, {args.seeds} seeds")
    print(f"{'stage':>15} {'precision':>10} {'recall':>8} {'clean lost':>13} "
          f"{'seeds with any':>15} {'views dropped':>13}")
    score(args.seeds, None)
    score(args.seeds, "huber")
    lean(args.lean_seeds)
    return 0


if __name__ == "__main__":
    sys.exit(main())
