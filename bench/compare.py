"""Speed of comparing two calibrations and of finding a model's valid region.

Rows:

* ``compare``: ``camcal.compare(a, b)`` on the default 60 x 40 grid, for every registered model
  against a copy with ``k1`` (or the first coefficient) changed by 0.02 (a real difference, so
  the Gauss-Newton fit does some work), at infinity (rotation fit) and at a finite distance
  (rotation and translation). Goal: well under 100 ms for ``opencv5``.
* ``valid_region``: ``camcal.validity.valid_region(cam)`` on every model's example lens (which
  covers the image) and on lenses whose distortion folds inside the image.

* ``halves``: the issue's check "two calibrations from disjoint halves of clean synthetic data
  differ by 0.5-2 times their predicted combined uncertainty over the central 80 % of the
  image; with model error, by more than 2 times". The scene of ``bench/uncertainty.py``
  (25 views of a 10x7 board at 1280x960, centres anywhere, tilt up to 45 degrees, 0.3 px noise,
  rejection on): clean ``opencv5``, and an ``opencv8`` lens (k4, k5, k6 = 0.5, -0.2, 0.1) fitted
  with ``opencv5``. Three ways to halve the views: balanced for coverage (what
  ``cross_validate=True`` does), by capture order (first 13 / last 12) and at random; and two
  ways to calibrate them: warm-started from the full calibration (``cross_validate=True``) and
  from scratch with ``camcal.calibrate`` on each half (what a user does by hand). The figure
  is :func:`camcal.calibration.selection.compare_halves`' ``ratio``, the normalised difference
  ``sqrt(d^T D'^+ d / k)`` (1 when the predicted uncertainty is honest, chi-square based);
  the per-pixel form ``ratio_pixel`` and the ratio of RMS magnitudes ``ratio_rms`` are shown
  for comparison. Each row: median, range, and the share of seeds in the goal (clean: 0.5-2,
  model error: > 2).

Each timing is the median of ``--repeat`` runs after a warm-up; single process.

Usage: ``python bench/compare.py [--repeat 15] [--halves-seeds 50] [--skip speed halves]``
"""

from __future__ import annotations

import argparse
import os
import sys
import time
import warnings

os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")

import numpy as np  # noqa: E402
from _timing import median_time  # noqa: E402

import camcal  # noqa: E402
from camcal.calibration import selection  # noqa: E402
from camcal.calibration.options import CalibrationOptions, CameraSpec  # noqa: E402
from camcal.calibration.start import fit_camera  # noqa: E402
from camcal.calibration.views import check_views  # noqa: E402
from camcal.comparison import compare  # noqa: E402
from camcal.synth import board_points, observe, random_poses  # noqa: E402
from camcal.validity import valid_region  # noqa: E402

SIZE = (640, 480)


def example(name: str) -> camcal.Camera:
    return camcal.Camera(name, params=camcal.models.get(name).example, image_size=SIZE)


def perturbed(cam: camcal.Camera) -> camcal.Camera:
    p = np.array(cam.params)
    if p.size > 5:
        p[5] += 0.02
    else:
        p[0] *= 1.002
    return cam.with_params(p)


# the scene of bench/uncertainty.py
BIG = (1280, 960)
CLEAN = camcal.Camera("opencv5", K=[[1000, 0, 645], [0, 1000, 480], [0, 0, 1]],
                      dist=[-0.2, 0.08, 0.001, -0.0005, -0.01], image_size=BIG)
LEAN = camcal.Camera("opencv8", K=[[1000, 0, 645], [0, 1000, 480], [0, 0, 1]],
                     dist=[-0.2, 0.08, 0.001, -0.0005, -0.01, 0.5, -0.2, 0.1], image_size=BIG)


def halves(seeds: int) -> None:
    obj = board_points()
    rows: dict = {}
    t0 = time.perf_counter()
    for s in range(seeds):
        for case, cam in (("clean", CLEAN), ("model error", LEAN)):
            poses = random_poses(cam, obj, 25, seed=300 + s, tilt_deg=(0, 45), fill=(0.5, 0.9))
            uvs = observe(cam, obj, poses, 0.3, seed=900 + s)
            views = check_views([obj] * 25, uvs, BIG)
            perm = np.random.default_rng(s).permutation(25)
            splits = {"balanced": selection.split_views(views),
                      "capture order": (list(range(13)), list(range(13, 25))),
                      "random": (sorted(perm[:13]), sorted(perm[13:]))}
            with warnings.catch_warnings():
                warnings.simplefilter("ignore")
                fitted = fit_camera(views, CameraSpec("camera"), CalibrationOptions()).fitted
                for split, h in splits.items():
                    cv = selection.cross_validate(fitted, views, h)
                    rows.setdefault((case, split, "warm"), []).append(cv)
                    ra = camcal.calibrate([obj] * len(h[0]), [uvs[i] for i in h[0]], BIG)
                    rb = camcal.calibrate([obj] * len(h[1]), [uvs[i] for i in h[1]], BIG)
                    rows.setdefault((case, split, "scratch"), []).append(
                        selection.compare_halves(ra, rb, BIG, h))
        if (s + 1) % 10 == 0:
            print(f"   ... {s + 1} seeds, {time.perf_counter() - t0:.0f} s", flush=True)
    print(f"\nhalves of 25 views, {seeds} seeds ({time.perf_counter() - t0:.0f} s): normalised "
          "difference over the central 80 %; median [range] share-in-goal")
    print(f"{'case':12s} {'split':14s} {'halves fit':10s} {'ratio (goal)':>30s} "
          f"{'ratio_pixel':>26s} {'ratio_rms':>26s} {'k':>3s}")
    for (case, split, how), cvs in rows.items():
        cells = []
        for attr in ("ratio", "ratio_pixel", "ratio_rms"):
            x = np.array([getattr(c, attr) for c in cvs])
            share = np.mean((x >= 0.5) & (x <= 2.0)) if case == "clean" else np.mean(x > 2.0)
            cells.append(f"{np.median(x):6.2f} [{x.min():5.2f}, {x.max():6.2f}] {share:5.2f}")
        k = int(np.median([c.dof for c in cvs]))
        print(f"{case:12s} {split:14s} {how:10s} {cells[0]:>30s} {cells[1]:>26s} "
              f"{cells[2]:>26s} {k:3d}")
    print("   goal: clean within 0.5-2 (share of seeds), model error above 2")


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repeat", type=int, default=15)
    ap.add_argument("--halves-seeds", type=int, default=50)
    ap.add_argument("--skip", nargs="*", default=(), choices=["speed", "halves"])
    args = ap.parse_args()
    if "speed" not in args.skip:
        speed(args.repeat)
    if "halves" not in args.skip:
        halves(args.halves_seeds)


def speed(repeat: int) -> None:
    print("compare(a, b), 60 x 40 grid, median ms")
    print(f"{'model':10s} {'infinity':>9s} {'d = 2':>9s} {'rms px':>9s}")
    for name in camcal.models.names():
        a = example(name)
        b = perturbed(a)
        t_inf = 1e3 * median_time(lambda a=a, b=b: compare(a, b), repeat)
        t_fin = 1e3 * median_time(lambda a=a, b=b: compare(a, b, 2.0), repeat)
        print(f"{name:10s} {t_inf:9.1f} {t_fin:9.1f} {compare(a, b).rms:9.4f}")

    print()
    print("valid_region(cam), 360 azimuths + 60 x 40 mask, median ms")
    cases = [(f"{n} example", example(n)) for n in camcal.models.names()]
    cases += [
        ("opencv5 fold", camcal.Camera("opencv5", params=[500, 500, 320, 240, 0, -0.5, 0.05,
                                                          0, 0, 0], image_size=SIZE)),
        ("opencv5 fold+tang", camcal.Camera("opencv5", params=[500, 500, 320, 240, 0, -0.4,
                                                               0.02, 0.003, 0.001, 0],
                                            image_size=SIZE)),
        ("fisheye fold", camcal.Camera("fisheye", params=[190, 190, 320, 240, 0, -0.1, 0, 0, 0],
                                       image_size=SIZE)),
    ]
    print(f"{'lens':18s} {'ms':>7s} {'fraction':>9s} {'radius px':>11s}")
    for label, cam in cases:
        t = 1e3 * median_time(lambda cam=cam: valid_region(cam), max(3, repeat // 3))
        r = valid_region(cam)
        print(f"{label:18s} {t:7.1f} {r.fraction:9.3f} {r.radius:11.4f}")


if __name__ == "__main__":
    sys.exit(main())
