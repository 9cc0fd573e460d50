"""Lens-model conversion (``camcal.convert.convert_model``): how well one model holds another.

Two tables, each conversion fitted over the source's valid region (an ``--grid`` of rays, and
measured also at the centres of its cells):

1. **ds -> opencv8** against the field of view: a double-sphere lens (``xi = -0.2, alpha =
   0.6``, 640x480) whose image diagonal spans 60 to 200 degrees, converted to OpenCV's rational
   model; RMS and worst fit error (px) and the verdict at camcal's default tolerance (0.1 px).
   Beyond 180 degrees a perspective model cannot hold the rays at all (refused before fitting).
2. **Every pair**: each registered model's example lens (``Model.example``, a strongly
   distorting 640x480 lens, skew 0) converted to every other model: the worst fit error (px),
   ``dom`` where the target's domain cannot hold the source's rays (refused), ``-`` for a model
   to itself. A model with more than 30 parameters (a spline) is left out unless ``--rich``.

Usage: ``python bench/conversion.py [--grid 40 30] [--rich]``; the first table is issue 24's
"ds -> opencv8 of a 120-degree lens".
"""

from __future__ import annotations

import argparse
import time

import numpy as np

import camcal
from camcal import models
from camcal.convert import DEFAULT_TOL, convert_model
from camcal.errors import InputError

SIZE = (640, 480)
DS_DIST = (-0.2, 0.6)


def ds_of_fov(fov_deg: float) -> camcal.Camera:
    """The double-sphere lens whose image diagonal spans ``fov_deg`` degrees."""
    lens = models.get("ds")
    th = np.radians(fov_deg / 2)
    m, valid = lens.project(np.array([np.sin(th), 0.0, np.cos(th)]), np.array(DS_DIST))
    if not valid:
        raise ValueError(f"ds {DS_DIST} does not reach {fov_deg / 2} degrees")
    f = np.hypot(SIZE[0] / 2, SIZE[1] / 2) / m[0]
    return camcal.Camera("ds", params=[f, f, (SIZE[0] - 1) / 2, (SIZE[1] - 1) / 2, 0.0,
                                       *DS_DIST], image_size=SIZE)


def fov_table(grid) -> None:
    print(f"\nds -> opencv8 over the valid region ({grid[0]} x {grid[1]} grid; tolerance "
          f"{DEFAULT_TOL:g} px)")
    print(f"{'diagonal FOV':>12s} {'max angle':>9s} {'rms px':>10s} {'worst px':>10s} "
          f"{'s':>6s}  verdict")
    for fov in (60, 90, 120, 150, 170, 200):
        src = ds_of_fov(fov)
        t = time.perf_counter()
        try:
            c = convert_model(src, "opencv8", grid=grid, tol=None)
        except InputError as exc:
            print(f"{fov:>12d} {'':>9s} {'':>10s} {'':>10s} {time.perf_counter() - t:6.2f}  "
                  f"refused: {str(exc).split(': ', 1)[1][:70]}...")
            continue
        dt = time.perf_counter() - t
        verdict = "holds" if c.worst <= DEFAULT_TOL else "refused at the default tolerance"
        print(f"{fov:>12d} {c.max_angle:9.1f} {c.rms:10.2e} {c.worst:10.2e} {dt:6.2f}  "
              f"{verdict}")


def example(model: str) -> camcal.Camera:
    lens = models.get(model)
    return camcal.Camera(model, params=[*lens.example[:4], 0.0, *lens.example[5:]],
                         image_size=SIZE)


def pairs_table(grid, rich: bool) -> None:
    names = [m for m in models.names() if rich or models.get(m).n_params <= 30]
    short = {m: m if len(m) <= 8 else m.split(":")[0][:8] for m in names}
    print(f"\nevery pair: worst fit error (px) of the target (columns) fitted to each model's "
          f"example lens (rows); dom = its domain cannot hold the rays ({grid[0]} x {grid[1]} "
          "grid)")
    print(f"{'from/to':>10s} " + " ".join(f"{short[m]:>8s}" for m in names))
    held, total, t0 = 0, 0, time.perf_counter()
    for a in names:
        src = example(a)
        cells = []
        for b in names:
            if a == b:
                cells.append(f"{'-':>8s}")
                continue
            total += 1
            try:
                c = convert_model(src, b, grid=grid, tol=None)
            except InputError:
                cells.append(f"{'dom':>8s}")
                continue
            held += c.worst <= DEFAULT_TOL
            cells.append(f"{c.worst:8.2g}")
        print(f"{short[a]:>10s} " + " ".join(cells))
    print(f"{held} of {total} conversions within {DEFAULT_TOL:g} px "
          f"({time.perf_counter() - t0:.0f} s in all)")


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--grid", type=int, nargs=2, default=(40, 30), metavar=("NX", "NY"))
    p.add_argument("--rich", action="store_true", help="include models of >30 parameters")
    args = p.parse_args()
    fov_table(tuple(args.grid))
    pairs_table(tuple(args.grid), args.rich)


if __name__ == "__main__":
    main()
