"""Speed against mrcal: camcal's whole calibration against mrcal's final solve alone.

The same synthetic observations go to both (a 10x7 board of 3 cm, 1280x960 cameras with an
``opencv5`` lens, fx ~ 1000, 0.3 px noise). camcal runs ``camcal.calibrate`` (or
``calibrate_rig``) as a user calls it: closed form, stages, outlier stage, classical and
view-robust covariances, model-error tests. mrcal runs only ``mrcal.optimize`` from a start
near the optimum (the synthetic truth's intrinsics rounded to whole pixels, its poses), with no
outlier rejection or regularisation (the comparable problem: ``LENSMODEL_OPENCV5``), in its own
interpreter (``CAMCAL_MRCAL_PYTHON``, default ``/work/mrcal-venv/bin/python``), each timed in
its own process as the median of ``--repeat`` calls after a warm-up. Rows: 1 camera x N views,
and 2 cameras x N frames. The ratio is mrcal / camcal (> 1: camcal faster). With ``--cpu`` both
are timed by the thread's CPU time (``time.thread_time``) instead of the wall clock: on a loaded
machine it leaves out the time the process waited for a core.

With ``--splined``: 50 views of ``camcal.synth.lenses.bumped_lens`` through the board at 2 cm,
camcal's splined solve (``splined:order=3:nx=16:ny=12:fov=120``, knots and core free,
regularised) against ``mrcal.optimize`` of the same model from the same start (camcal's seed),
and their final costs.

Usage: ``python bench/mrcal_speed.py [--views 10 25 50 100] [--repeat 7] [--cpu] [--splined]``
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import tempfile
import time
import warnings

os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")

import numpy as np  # noqa: E402

import camcal  # noqa: E402
from camcal.synth import board_points, observe, random_poses  # noqa: E402

MRCAL = os.environ.get("CAMCAL_MRCAL_PYTHON", "/work/mrcal-venv/bin/python")
SIZE = (1280, 960)
OBJ = board_points(10, 7, 0.03)
CAMS = {"left": camcal.Camera("opencv5", K=[[1000, 0, 640], [0, 999, 480], [0, 0, 1]],
                              dist=[-0.2, 0.08, 8e-4, -4e-4, 0.0], image_size=SIZE),
        "right": camcal.Camera("opencv5", K=[[1010, 0, 632], [0, 1009, 470], [0, 0, 1]],
                               dist=[-0.18, 0.06, 5e-4, -2e-4, 0.0], image_size=SIZE)}
RIGHT = camcal.Pose.from_rvec([0.01, -0.02, 0.004], [-0.1, 0.001, 0.002])

_MRCAL = r"""
import json, sys, time
import numpy as np
import mrcal
d = json.load(open(sys.argv[1]))
obs = np.array(d["obs"], dtype=float)
idx = np.array(d["idx"], dtype=np.int32)
def run():
    intr = np.array(d["intr"], dtype=float)
    rt = np.array(d["rt_cam_ref"], dtype=float).reshape(-1, 6)
    fr = np.array(d["frames"], dtype=float)
    kw = dict(intrinsics=intr, rt_cam_ref=rt, rt_ref_frame=fr, points=None,
              observations_board=obs, indices_frame_camintrinsics_camextrinsics=idx,
              observations_point=None, indices_point_camintrinsics_camextrinsics=None,
              lensmodel=d["lensmodel"], imagersizes=np.array(d["sizes"], dtype=np.int32),
              calibration_object_spacing=d["spacing"], do_optimize_calobject_warp=False,
              do_apply_outlier_rejection=False, do_apply_regularization=d["regularize"],
              verbose=False)
    stats = mrcal.optimize(**kw)
    return intr, fr, stats
run()
clock = time.thread_time if d.get("cpu") else time.perf_counter
ts = []
for _ in range(d["repeat"]):
    t = clock(); intr, fr, stats = run(); ts.append(clock() - t)
print(json.dumps({"seconds": sorted(ts)[len(ts) // 2], "intr": intr.tolist(),
                  "frames": fr.tolist()}))
"""


def _mrcal(job: dict) -> dict:
    job = {**job, "cpu": _CLOCK["clock"] is time.thread_time}
    with tempfile.TemporaryDirectory() as tmp:
        jp, sp = os.path.join(tmp, "job.json"), os.path.join(tmp, "solve.py")
        with open(jp, "w") as f:
            json.dump(job, f)
        with open(sp, "w") as f:
            f.write(_MRCAL)
        out = subprocess.run([MRCAL, sp, jp], capture_output=True, text=True, check=True)
    return json.loads(out.stdout.strip().splitlines()[-1])


_CLOCK = {"clock": time.perf_counter}


def _camcal_seconds(fn, repeat: int) -> float:
    clock = _CLOCK["clock"]
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        fn()
        ts = []
        for _ in range(repeat):
            t0 = clock()
            fn()
            ts.append(clock() - t0)
    return float(np.median(ts))


def _seed(cam) -> list:
    p = cam.params
    return [round(float(v)) for v in p[:4]] + [0.0] * 5


def _grid(uvs) -> list:
    obs = np.concatenate([np.stack(uvs).reshape(len(uvs), 7, 10, 2),
                          np.ones((len(uvs), 7, 10, 1))], axis=3)
    return obs.tolist()


def single(n: int, repeat: int) -> tuple[float, float]:
    cam = CAMS["left"]
    poses = random_poses(cam, OBJ, n, seed=n)
    uvs = observe(cam, OBJ, poses, 0.3, seed=n + 1)
    tc = _camcal_seconds(lambda: camcal.calibrate([OBJ] * n, uvs, SIZE), repeat)
    job = {"intr": [_seed(cam)], "rt_cam_ref": [], "frames": [list(p.rvec) + list(p.t)
                                                             for p in poses],
           "obs": _grid(uvs), "idx": [[i, 0, -1] for i in range(n)],
           "lensmodel": "LENSMODEL_OPENCV5", "sizes": [list(SIZE)], "spacing": 0.03,
           "regularize": False, "repeat": repeat}
    return tc, _mrcal(job)["seconds"]


def rig(n: int, repeat: int) -> tuple[float, float]:
    from camcal.synth.scene import in_image

    cands = random_poses(CAMS["left"], OBJ, 3 * n, seed=n, fill=(0.3, 0.5))
    poses = [p for p in cands if np.all(in_image(CAMS["right"].project(OBJ, RIGHT @ p), SIZE,
                                                 2.0))][:n]
    ul = observe(CAMS["left"], OBJ, poses, 0.3, seed=n + 1)
    ur = observe(CAMS["right"], OBJ, [RIGHT @ p for p in poses], 0.3, seed=n + 2)
    views = {"left": [(OBJ, u) for u in ul], "right": [(OBJ, u) for u in ur]}
    tc = _camcal_seconds(lambda: camcal.calibrate_rig(views, SIZE), repeat)
    # mrcal wants the observations ordered by frame
    idx = [[f, c, c - 1] for f in range(n) for c in (0, 1)]
    both = [u for pair in zip(ul, ur, strict=True) for u in pair]
    job = {"intr": [_seed(CAMS["left"]), _seed(CAMS["right"])],
           "rt_cam_ref": [list(RIGHT.rvec) + list(RIGHT.t)],
           "frames": [list(p.rvec) + list(p.t) for p in poses], "obs": _grid(both),
           "idx": idx, "lensmodel": "LENSMODEL_OPENCV5", "sizes": [list(SIZE)] * 2,
           "spacing": 0.03, "regularize": False, "repeat": repeat}
    return tc, _mrcal(job)["seconds"]


def splined(repeat: int) -> None:
    from camcal.calibration.initialise import Initial
    from camcal.calibration.problem import CameraBlock
    from camcal.calibration.refine import refine
    from camcal.calibration.start import start_solution
    from camcal.calibration.views import Views
    from camcal.optimize import get_loss
    from camcal.synth.lenses import bumped_lens

    truth = bumped_lens()
    obj = board_points(10, 7, 0.02)
    poses = random_poses(truth, obj, 50, seed=1, fill=(0.3, 0.6))
    uvs = observe(truth, obj, poses, 0.2, seed=2)
    lens = camcal.models.get("splined:order=3:nx=16:ny=12:fov=120")
    seed = lens.seed_from(truth)
    free = ("fx", "fy", "cx", "cy") + lens.dist_names
    views = Views([obj] * 50, uvs, truth.image_size)
    block = CameraBlock("c", lens, seed, free, False, truth.image_size)
    sol = start_solution([views], [Initial(seed, {i: (p.R, p.t) for i, p in enumerate(poses)},
                                           [], [])], [block])
    tc = _camcal_seconds(lambda: refine(sol, get_loss(None), False, 200), max(1, repeat // 2))
    out = refine(sol, get_loss(None), False, 200)
    job = {"intr": [np.r_[seed[:4], seed[5:]].tolist()], "rt_cam_ref": [],
           "frames": [list(p.rvec) + list(p.t) for p in poses], "obs": _grid(uvs),
           "idx": [[i, 0, -1] for i in range(50)], "lensmodel": lens.mrcal_lensmodel,
           "sizes": [list(truth.image_size)], "spacing": 0.02, "regularize": True,
           "repeat": max(1, repeat // 2)}
    m = _mrcal(job)
    print(f"splined 16 x 12, 50 views of 70 corners, from the same seed: camcal {tc:.3f} s "
          f"({out.result.iterations} iterations, cost {out.result.cost:.8f}), mrcal "
          f"{m['seconds']:.3f} s, ratio {m['seconds'] / tc:.2f}")


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--views", type=int, nargs="+", default=[10, 25, 50, 100])
    ap.add_argument("--repeat", type=int, default=7)
    ap.add_argument("--splined", action="store_true")
    ap.add_argument("--cpu", action="store_true", help="time by thread CPU time")
    args = ap.parse_args(argv)
    if args.cpu:
        _CLOCK["clock"] = time.thread_time
    if not os.path.exists(MRCAL):
        print(f"no mrcal interpreter at {MRCAL} (set CAMCAL_MRCAL_PYTHON)")
        return 1
    if args.splined:
        splined(args.repeat)
        return 0
    print(f"camcal.calibrate (everything) vs mrcal.optimize (the final solve alone), median of "
          f"{args.repeat}, 1 thread each, {'CPU' if args.cpu else 'wall'} time")
    print(f"{'problem':>14} {'camcal ms':>10} {'mrcal ms':>9} {'ratio':>6}")
    for n in args.views:
        for label, fn in (("1 x", single), ("2 x", rig)):
            tc, tm = fn(n, args.repeat)
            print(f"{label + ' ' + str(n):>14} {1000 * tc:10.2f} {1000 * tm:9.2f} {tm / tc:6.2f}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
