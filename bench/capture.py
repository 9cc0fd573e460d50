"""Video capture: decoding (OpenCV against PyAV), triage throughput (decode + triage), view
selection and capture guidance.

Run as ``python bench/capture.py`` (``--decode`` for the decoder comparison only,
``--throughput`` for the triage only, ``--selection`` for the view selection,
``--guidance`` for the simulated users of ``camcal.guide``; the last two are not in the
default run: they take about 10 and 15 minutes). The synthetic videos
(``camcal.synth.board_video``: a board carried between random poses, held still
fronto-parallel in the middle for 30 % of the frames, out of view for 10 %, motion-blurred on
15 %) are rendered once into ``--cache``:
600 frames at 640x480 and 300 at 1920x1080, in MPEG-4 part 2 (``mp4v``, lossy as a phone's
video is; OpenCV's wheel has no H.264 encoder), and the same number of frames without a board
(clutter and noise). Each row is the median of ``--repeat`` runs of
``camcal.capture.triage`` over the whole file (decode included), with the check against the
truth: frames without a board or blurred that were not rejected as such, and sharp frames
with the whole board in view that were lost (rejected as no board or blurred).

The decoder section times grey frames from ``cv2.VideoCapture`` (the luma plane, as
camcal reads them; and through BGR with a conversion) and from PyAV when it is installed
(``pip install av``; its grey conversion, and its luma plane taken by hand), on the same
files (H.264 written by PyAV's libx264 when PyAV is there).

The selection section (``camcal.select_views``) calibrates from K = 15, 25, 40 views of each
video's sharp detections (triage with ``min_move=0``: every sharp board, the held stretches
included) chosen four ways - the selection (``"projection"`` and ``"d-optimal"``), uniform
subsampling in time, 20 random subsets - and from all of them, over ``--seeds`` videos per
size (the throughput section's video is the first), and reports the true projection error of
each (``camcal.compare`` against the truth camera at infinity after the fitted rotation, RMS
over the whole image; medians over the videos). It times the selection and the whole video
pipeline (triage, selection, calibration) with its peak memory.

The guidance section simulates three users who start from the same 5 near-fronto-parallel
central views (corner noise ``--noise`` px): one places the board where ``camcal.guide`` says
(with 3 cm and 5 degrees RMS of placement error), one keeps it near the centre with small
tilts, one places it at random (a random pose of guide's dictionary, with the same placement
error). After each view it recalibrates and records the true projection error, the
worst-case projection uncertainty, ROS ``camera_calibration``'s progress bars and its "good
enough" and OpenCV's interactive-calibration "done" rule (both as published in their source:
see ``ros_bars`` and ``opencv_done``).
"""

from __future__ import annotations

import argparse
import os
import platform
import tempfile
import time
from pathlib import Path

import numpy as np

import camcal
from camcal.capture import triage
from camcal.synth import board_video, random_poses, render

CASES = {"640x480": (640, 480, 600), "1920x1080": (1920, 1080, 300)}


def camera(w: int, h: int) -> camcal.Camera:
    f = 0.9 * w
    return camcal.Camera("opencv5", K=np.array([[f, 0, (w - 1) / 2], [0, f, (h - 1) / 2],
                                                [0, 0, 1.0]]),
                         dist=np.array([-0.1, 0.02, 0, 0, 0]), image_size=(w, h))


def videos(cache: Path, name: str):
    """The board video and the no-board video of a case, rendered once (their truths too)."""
    import pickle

    w, h, n = CASES[name]
    cache.mkdir(parents=True, exist_ok=True)
    out = {}
    for kind, kw in (("board", {}), ("empty", {"empty_fraction": 1.0, "held_fraction": 0.0,
                                               "blur_fraction": 0.0})):
        path = cache / f"{kind}_{name}.mp4"
        truth = cache / f"{kind}_{name}.pkl"
        if not (path.exists() and truth.exists()):
            t0 = time.perf_counter()
            tr = board_video(path, camera(w, h), n_frames=n, seed=3, fourcc="mp4v", **kw)
            truth.write_bytes(pickle.dumps(tr._replace(camera=None, poses=None)))
            print(f"rendered {path} ({n} frames) in {time.perf_counter() - t0:.0f} s")
        out[kind] = (path, pickle.loads(truth.read_bytes()))
    return out


def check(tr, verdicts) -> tuple[int, int, int]:
    """(empty frames not rejected as no board, blurred frames kept or duplicate, sharp full
    frames lost)."""
    st = [v.status for v in verdicts]
    empty = sum(1 for k, s in enumerate(st) if not tr.present[k] and s != "no board")
    blurred = sum(1 for k, s in enumerate(st) if tr.blur[k] > 0 and s in ("kept", "duplicate"))
    lost = sum(1 for k, s in enumerate(st) if tr.full[k] and tr.blur[k] == 0
               and s in ("no board", "blurred"))
    return empty, blurred, lost


def throughput(cache: Path, repeat: int, workers_list) -> None:
    print("\n## decode + triage, camcal.capture.triage (chessboard 9x6), frames/s\n")
    print("| video | frames | workers | seconds | frames/s | boards | kept | rejected "
          "| empty not rejected | blurred not rejected | sharp full lost |")
    print("|---|---|---|---|---|---|---|---|---|---|---|")
    for name in CASES:
        vids = videos(cache, name)
        for kind, (path, tr) in vids.items():
            for workers in workers_list:
                times = []
                for _ in range(repeat):
                    t0 = time.perf_counter()
                    r = triage(path, tr.target, workers=workers)
                    times.append(time.perf_counter() - t0)
                s = float(np.median(times))
                rej = ", ".join(f"{k} {v}" for k, v in sorted(r.stats.rejected.items()))
                e, b, lost = check(tr, r.verdicts)
                print(f"| {kind} {name} | {r.stats.frames} | {workers} | {s:.2f} | "
                      f"{r.stats.frames / s:.0f} | {r.stats.boards} | {r.stats.kept} | {rej} | "
                      f"{e} | {b} | {lost} |", flush=True)


def decode(cache: Path, repeat: int) -> None:
    import cv2

    try:
        import av
    except ImportError:
        av = None
    print("\n## decoding grey frames, frames/s (200 frames)\n")
    cols = ["cv2 luma (camcal)", "cv2 BGR + cvtColor"] + (
        ["PyAV to_ndarray gray", "PyAV luma plane"] if av else [])
    print("| video | " + " | ".join(cols) + " |")
    print("|---" * (len(cols) + 1) + "|")
    t = camcal.targets.parse("chessboard:9x6:0.03")
    for name, (w, h, _) in CASES.items():
        cam = camera(w, h)
        imgs = [render(cam, t, p, supersample=2, noise=2.0, seed=i).image
                for i, p in enumerate(random_poses(cam, t, 10))]
        files = []
        for four, ext in (("mp4v", "mp4"), ("MJPG", "avi")):
            path = cache / f"decode_{name}_{four}.{ext}"
            if not path.exists():
                wr = cv2.VideoWriter(str(path), cv2.VideoWriter_fourcc(*four), 30, (w, h))
                for k in range(200):
                    wr.write(cv2.cvtColor(imgs[k % 10], cv2.COLOR_GRAY2BGR))
                wr.release()
            files.append((f"{name} {four}", path))
        if av:
            path = cache / f"decode_{name}_h264.mp4"
            if not path.exists():
                c = av.open(str(path), "w")
                s = c.add_stream("libx264", rate=30)
                s.width, s.height, s.pix_fmt = w, h, "yuv420p"
                for k in range(200):
                    fr = av.VideoFrame.from_ndarray(cv2.cvtColor(imgs[k % 10], cv2.COLOR_GRAY2RGB),
                                                    format="rgb24")
                    for pk in s.encode(fr):
                        c.mux(pk)
                for pk in s.encode():
                    c.mux(pk)
                c.close()
            files.append((f"{name} H.264", path))
        for label, path in files:
            fns = [lambda p=path: _cv(p, True), lambda p=path: _cv(p, False)]
            if av:
                fns += [lambda p=path: _av(av, p, False), lambda p=path: _av(av, p, True)]
            cells = []
            for fn in fns:
                ts = []
                for _ in range(repeat):
                    t0 = time.perf_counter()
                    n = fn()
                    ts.append(time.perf_counter() - t0)
                cells.append(f"{n / float(np.median(ts)):.0f}")
            print(f"| {label} | " + " | ".join(cells) + " |", flush=True)


def _cv(path, luma: bool) -> int:
    import cv2

    if luma:
        from camcal.capture import open_source

        return sum(1 for _ in open_source(path))
    cap = cv2.VideoCapture(str(path))
    n = 0
    while True:
        ok, f = cap.read()
        if not ok:
            return n
        cv2.cvtColor(f, cv2.COLOR_BGR2GRAY)
        n += 1


def _av(av, path, luma: bool) -> int:
    c = av.open(str(path))
    s = c.streams.video[0]
    s.thread_type = "AUTO"
    n = 0
    for fr in c.decode(s):
        if luma:
            p = fr.planes[0]
            np.frombuffer(p, np.uint8).reshape(-1, p.line_size)[: fr.height, : fr.width]
        else:
            fr.to_ndarray(format="gray")
        n += 1
    c.close()
    return n


# --- view selection --------------------------------------------------------------------------
SELECT_K = (15, 25, 40)


def sharp_detections(cache: Path, name: str, seed: int):
    """Every sharp detection of the case's video of ``seed`` (triage with ``min_move=0``),
    cached; seed 3 is the throughput section's video."""
    import pickle

    from camcal.capture import TriageOptions

    w, h, n = CASES[name]
    cache.mkdir(parents=True, exist_ok=True)
    path = cache / (f"board_{name}.mp4" if seed == 3 else f"board_{name}_seed{seed}.mp4")
    dets_file = cache / f"sharp_{name}_seed{seed}.pkl"
    if dets_file.exists() and path.exists():
        return path, pickle.loads(dets_file.read_bytes())
    if not path.exists():
        t0 = time.perf_counter()
        board_video(path, camera(w, h), n_frames=n, seed=seed, fourcc="mp4v")
        print(f"rendered {path} ({n} frames) in {time.perf_counter() - t0:.0f} s", flush=True)
    r = triage(path, "chessboard:9x6:0.03", TriageOptions(min_move=0))
    dets_file.write_bytes(pickle.dumps(r.detections))
    return path, r.detections


def true_error(dets, idx, truth) -> float:
    """RMS over the whole image of the projection difference from the truth at infinity,
    after the fitted rotation, of the calibration from the views ``idx``."""
    import warnings

    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        res = camcal.calibrate([dets[i].object_points for i in idx],
                               [dets[i].pixels for i in idx], dets[0].image_size)
    return camcal.compare(res.camera, truth, central=1.0).rms


def selection(cache: Path, seeds, n_random: int = 20) -> None:
    from camcal.capture import select_views

    print("\n## view selection: true projection error (px, RMS over the image at infinity "
          "after the fitted rotation), medians over the videos\n")
    for name in CASES:
        w, h, n = CASES[name]
        truth = camera(w, h)
        rows = {K: [] for K in SELECT_K}
        alls, timing = [], []
        for seed in seeds:
            _, dets = sharp_detections(cache, name, seed)
            rng = np.random.default_rng(seed)
            e_all = true_error(dets, range(len(dets)), truth)
            alls.append(e_all)
            t0 = time.perf_counter()
            sel = select_views(dets, max_views=max(SELECT_K), min_gain=0)
            t_sel = time.perf_counter() - t0
            dopt = select_views(dets, max_views=max(SELECT_K), min_gain=0,
                                criterion="d-optimal")
            t0 = time.perf_counter()
            default = select_views(dets)
            timing.append((len(dets), t_sel, time.perf_counter() - t0, len(default),
                           true_error(dets, list(default), truth)))
            for K in SELECT_K:
                uni = np.linspace(0, len(dets) - 1, K).round().astype(int)
                rnd = [true_error(dets, np.sort(rng.choice(len(dets), K, replace=False)), truth)
                       for _ in range(n_random)]
                rows[K].append((true_error(dets, sel.indices[:K], truth),
                                true_error(dets, dopt.indices[:K], truth),
                                true_error(dets, uni, truth), float(np.median(rnd))))
            print(f"{name} seed {seed}: {len(dets)} sharp detections; all {e_all:.4f}; "
                  + "; ".join(f"K={K} sel {r[-1][0]:.4f} d-opt {r[-1][1]:.4f} uniform "
                              f"{r[-1][2]:.4f} random {r[-1][3]:.4f}"
                              for K, r in rows.items()), flush=True)
        print(f"\n### {name}, {n} frames, {len(seeds)} videos\n")
        print("medians over the videos; the ratios are the median (and the largest) of each "
              "video's own ratio\n")
        print("| K | selected (projection) | selected (d-optimal) | uniform | random (median of "
              f"{n_random}) | all sharp | selected / uniform | selected / random | "
              "selected / all |")
        print("|---|---|---|---|---|---|---|---|---|")
        for K in SELECT_K:
            r = np.array(rows[K])  # (videos, 4)
            m = np.median(r, axis=0)
            ratios = [r[:, 0] / r[:, 2], r[:, 0] / r[:, 3], r[:, 0] / np.array(alls)]
            print(f"| {K} | {m[0]:.4f} | {m[1]:.4f} | {m[2]:.4f} | {m[3]:.4f} | "
                  f"{np.median(alls):.4f} | " + " | ".join(
                      f"{np.median(q):.2f} ({q.max():.2f})" for q in ratios) + " |")
        t = np.median(np.array(timing), axis=0)
        print(f"\nselect_views on {t[0]:.0f} sharp detections: {t[1]:.2f} s for 40 views; "
              f"default (stop below 1 % gain) {t[2]:.2f} s, {t[3]:.0f} views kept, true error "
              f"{t[4]:.4f} px (medians over the videos)", flush=True)


def pipeline(cache: Path) -> None:
    """The whole video calibration (triage, selection, calibration) in a fresh process, timed,
    with its peak memory and the true error; and ``camcal calibrate`` on the video as it is
    today (every frame detected in full, no selection)."""
    import json
    import subprocess
    import sys

    print("\n## the video pipeline: triage + select_views + calibrate, a fresh process\n")
    print("| video | triage | seconds | peak RSS MB | detections | selected | rms px | "
          "true error px |")
    print("|---|---|---|---|---|---|---|---|")
    code = (
        "import json, time, resource, warnings, camcal\n"
        "from camcal.capture import TriageOptions, triage, select_views\n"
        "t0 = time.perf_counter()\n"
        "r = triage({path!r}, 'chessboard:9x6:0.03', TriageOptions(min_move={move}))\n"
        "sel = select_views(r.detections)\n"
        "d = [r.detections[i] for i in sel]\n"
        "with warnings.catch_warnings():\n"
        "    warnings.simplefilter('ignore')\n"
        "    res = camcal.calibrate([x.object_points for x in d], [x.pixels for x in d], "
        "r.image_size)\n"
        "print(json.dumps([time.perf_counter() - t0, "
        "resource.getrusage(resource.RUSAGE_SELF).ru_maxrss, len(r.detections), len(sel), "
        "res.rms, res.camera.params.tolist()]))\n")
    env = {k: v for k, v in os.environ.items() if k != "PYTHONDONTWRITEBYTECODE"}
    for name in CASES:
        w, h, _ = CASES[name]
        path = str(cache / f"board_{name}.mp4")
        for move, label in (("None", "default (duplicates out)"), ("0", "min_move=0")):
            out = subprocess.run([sys.executable, "-c", code.format(path=path, move=move)],
                                 env=env, capture_output=True, text=True, check=True)
            secs, rss, kept, nsel, rms, params = json.loads(out.stdout.splitlines()[-1])
            cam = camcal.Camera("opencv5", params=np.array(params), image_size=(w, h))
            err = camcal.compare(cam, camera(w, h), central=1.0).rms
            print(f"| {name} | {label} | {secs:.1f} | {rss / 1024:.0f} | {kept} | {nsel} | "
                  f"{rms:.3f} | {err:.4f} |", flush=True)
    path = str(cache / "board_640x480.mp4")
    t0 = time.perf_counter()
    r = subprocess.run([sys.executable, "-m", "camcal.cli", "calibrate", path, "--target",
                        "chessboard:9x6:0.03"], env=env, capture_output=True, text=True)
    print(f"\n`camcal calibrate board_640x480.mp4` (triage and view selection, the default), "
          f"the whole command in a fresh process: {time.perf_counter() - t0:.1f} s, exit "
          f"{r.returncode}", flush=True)


# --- capture guidance: simulated users --------------------------------------------------------
GUIDE_TARGET = "chessboard:9x6:0.03"
GUIDE_SIZE = (640, 480)
PLACE_T, PLACE_DEG = 0.03, 5.0  # RMS placement error of a user told where to put the board
WORST_GOAL = 0.1  # px


class Users:
    """Three simulated users calibrating ``camera(640, 480)`` with a 9x6 chessboard."""

    def __init__(self, noise: float):
        from camcal.capture import candidate_poses

        self.t = camcal.targets.parse(GUIDE_TARGET)
        self.truth = camera(*GUIDE_SIZE)
        self.noise = noise
        self.dictionary = candidate_poses(self.truth, self.t)
        x0, y0, x1, y1 = self.t.outline
        self.centre = np.array([(x0 + x1) / 2, (y0 + y1) / 2, 0.0])
        self.size = float(np.hypot(x1 - x0, y1 - y0))

    def visible(self, pose) -> bool:
        from camcal.synth import in_image

        if np.any(pose.apply(self.t.object_points)[:, 2] <= 0):
            return False
        return bool(in_image(self.truth.project(self.t.object_points, pose), GUIDE_SIZE,
                             10.0).all())

    def central(self, rng, tilt_max: float, spread: float):
        """Near the centre (``spread`` of the width and height), tilted up to ``tilt_max``
        degrees, rolled up to 10 degrees, spanning 40-60 % of the diagonal."""
        from camcal.geometry import so3

        w, h = GUIDE_SIZE
        for _ in range(500):
            px = np.array([(w - 1) / 2, (h - 1) / 2]) + rng.uniform(-spread, spread, 2) * [w, h]
            ray = self.truth.unproject(px)
            d = self.truth.params[0] * self.size / (rng.uniform(0.4, 0.6) * np.hypot(w, h))
            ax = np.append(rng.normal(size=2), 0.0)
            R = so3.exp(ax / np.linalg.norm(ax) * np.radians(rng.uniform(0, tilt_max))) @ \
                so3.exp([0.0, 0.0, np.radians(rng.uniform(-10, 10))])
            pose = camcal.Pose(R, ray / ray[2] * d - R @ self.centre)
            if self.visible(pose):
                return pose
        raise RuntimeError("no central pose")

    def placed(self, rng, pose):
        """``pose`` as a person places it: rotated about the board's centre by a random angle
        of 5 degrees RMS and moved by 3 cm RMS (redrawn while the board leaves the view)."""
        from camcal.geometry import so3

        c = pose.apply(self.centre)
        for _ in range(100):
            dR = so3.exp(rng.normal(0, np.radians(PLACE_DEG) / np.sqrt(3), 3))
            p = camcal.Pose(dR @ pose.R, dR @ (pose.t - c) + c + rng.normal(
                0, PLACE_T / np.sqrt(3), 3))
            if self.visible(p):
                return p
        return pose

    def observe(self, rng, pose):
        uv = self.truth.project(self.t.object_points, pose)
        return uv + rng.normal(0, self.noise, uv.shape)

    def calibrate(self, views):
        import warnings

        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            return camcal.calibrate([self.t.object_points] * len(views), views, GUIDE_SIZE)

    def record(self, res, views) -> dict:
        from camcal.capture.information import cell_centres

        g = cell_centres(GUIDE_SIZE)
        d = float(np.median([np.linalg.norm(p.apply(self.centre)) for p in res.cam_from_board
                             if p is not None]))
        worst = max(np.nanmax(res.projection_uncertainty(g, d)[:, 0]),
                    np.nanmax(res.projection_uncertainty(g, None)[:, 0]))
        return {"views": len(views), "error": camcal.compare(res.camera, self.truth,
                                                            central=1.0).rms,
                "worst": float(worst), "ros": ros_bars(views, self.t, GUIDE_SIZE),
                "opencv_state": opencv_state(res, views, GUIDE_SIZE),
                "opencv": opencv_done(res, views, GUIDE_SIZE)}

    def run(self, seed: int, user: str, n_add: int, until_goal: bool = False) -> list[dict]:
        from camcal.capture import guide

        start = np.random.default_rng(seed)  # the same start for every user
        rng = np.random.default_rng([seed, ("guided", "unguided", "random").index(user)])
        views = [self.observe(start, self.central(start, 8.0, 0.05)) for _ in range(5)]
        res = self.calibrate(views)
        hist = [self.record(res, views)]
        for _ in range(n_add):
            if user == "guided":
                pose = self.placed(rng, guide(res, self.t, n=1)[0].pose)
            elif user == "unguided":
                pose = self.central(rng, 15.0, 0.15)
            else:
                pose = self.placed(rng, self.dictionary[rng.integers(len(self.dictionary))])
            views.append(self.observe(rng, pose))
            res = self.calibrate(views)
            hist.append(self.record(res, views))
            if until_goal and hist[-1]["worst"] <= WORST_GOAL and len(hist) > 11:
                break
        return hist


def ros_bars(views, t, size) -> dict:
    """ROS ``camera_calibration``'s rule on a sequence of views (calibrator.py, as published):
    a view's parameters are X, Y (the corners' mean, the image shrunk by half the board's
    side, clipped to [0, 1]), size (the square root of the outside quadrilateral's area over
    the image's) and skew (twice the departure from 90 degrees of the angle at the up-right
    outside corner, at most 1); a view joins the database when its parameters differ by more
    than 0.2 (L1) from every view in it; the progress of each parameter is its range over the
    database (X and Y from their minimum, size and skew from 0) over 0.7, 0.7, 0.4, 0.5, at
    most 1; "good enough" when every bar is full or the database holds 40 views."""
    w, h = size
    cols = t.cols
    db = []
    for uv in views:
        ul, ur, dr, dl = uv[0], uv[cols - 1], uv[-1], uv[-cols]
        a, b, c = ur - ul, dr - ur, dl - dr
        p, q = b + c, a + b
        area = abs(p[0] * q[1] - p[1] * q[0]) / 2.0
        u1, u2 = ul - ur, dr - ur
        ang = np.arccos(np.dot(u1, u2) / (np.linalg.norm(u1) * np.linalg.norm(u2)))
        skew = min(1.0, 2.0 * abs(np.pi / 2 - ang))
        border = np.sqrt(area)
        px = min(1.0, max(0.0, (uv[:, 0].mean() - border / 2) / (w - border)))
        py = min(1.0, max(0.0, (uv[:, 1].mean() - border / 2) / (h - border)))
        params = np.array([px, py, np.sqrt(area / (w * h)), skew])
        if not db or min(np.abs(params - q_).sum() for q_ in db) > 0.2:
            db.append(params)
    P = np.array(db)
    lo = np.array([P[:, 0].min(), P[:, 1].min(), 0.0, 0.0])
    prog = np.minimum((P.max(axis=0) - lo) / np.array([0.7, 0.7, 0.4, 0.5]), 1.0)
    return {"bars": prog, "samples": len(db),
            "good_enough": bool(len(db) >= 40 or np.all(prog == 1.0))}


def opencv_done(res, views, size) -> bool:
    return all(opencv_state(res, views, size).values())


def opencv_state(res, views, size) -> dict:
    """OpenCV's interactive-calibration "done" rule (calibController.cpp, as published): more
    than 10 frames; RMS below 0.5 px; 1.96 sigma of fx and fy below 5 % of them and of cx, cy
    below 5 % of cx, cy; each of k1, k2, p1, p2, k3 with sigma at most its own magnitude
    (a coefficient below 0.005 in magnitude counts as fixed, as its auto-tuning fixes it);
    and the corners' coverage of a 10 x 10 grid of cells with mean / std of the counts above
    1.8. Returns each condition's state."""
    cam, s = res.camera, res.std
    conf = all(1.96 * s.get(k, 0.0) / abs(cam[k]) < 0.05 for k in ("fx", "fy", "cx", "cy"))
    conf &= all(abs(cam[k]) < 0.005 or s.get(k, 0.0) / abs(cam[k]) <= 1
                for k in ("k1", "k2", "p1", "p2", "k3"))
    w, h = size
    uv = np.concatenate(views)
    i = np.clip((uv[:, 0] // (w // 10)).astype(int), 0, 9)
    j = np.clip((uv[:, 1] // (h // 10)).astype(int), 0, 9)
    counts = np.bincount(i * 10 + j, minlength=100)
    return {"frames": len(views) > 10, "rms": bool(res.rms < 0.5), "confidence": bool(conf),
            "coverage": bool(counts.mean() / (counts.std() + 1e-7) > 1.8)}


def _first(hist, key) -> int | None:
    return next((r["views"] for r in hist if key(r)), None)


def guidance(seeds: int, noise: float) -> None:
    users = Users(noise)
    print(f"\n## capture guidance: simulated users ({seeds} seeds, corner noise {noise} px; "
          "start: 5 near-fronto-parallel central views)\n")
    hist = {u: [] for u in ("guided", "unguided", "random")}
    t0 = time.perf_counter()
    for seed in range(seeds):
        for u in hist:
            hist[u].append(users.run(seed, u, 15 if u == "unguided" else 40,
                                     until_goal=u != "unguided"))
        print(f"seed {seed} done ({time.perf_counter() - t0:.0f} s)", flush=True)
    print("\n### true projection error (px, RMS over the image at infinity after the fitted "
          "rotation), median over the seeds\n")
    print("| views added | guided | unguided | random | guided / unguided | guided / random |")
    print("|---|---|---|---|---|---|")
    for k in (0, 5, 10, 15):
        m = {u: float(np.median([h[min(k, len(h) - 1)]["error"] for h in hs]))
             for u, hs in hist.items()}
        print(f"| {k} | {m['guided']:.4f} | {m['unguided']:.4f} | {m['random']:.4f} | "
              f"{m['guided'] / m['unguided']:.2f} | {m['guided'] / m['random']:.2f} |")
    print(f"\n### views (start included) until the worst-case projection uncertainty is "
          f"{WORST_GOAL} px (at most 45)\n")
    print("| user | median | reached in | worst case after 15 added (median) |")
    print("|---|---|---|---|")
    for u, hs in hist.items():
        n = [_first(h, lambda r: r["worst"] <= WORST_GOAL) for h in hs]
        got = [x for x in n if x is not None]
        med = np.median([x if x is not None else 99 for x in n])
        print(f"| {u} | {'>45' if med > 45 else f'{med:.0f}'} | {len(got)} of {len(n)} | "
              f"{np.median([h[min(15, len(h) - 1)]['worst'] for h in hs]):.3f} px |")
    print("\n### ROS camera_calibration's bars (X, Y, size, skew) and OpenCV's \"done\", "
          "medians\n")
    print("| user | views added | X | Y | size | skew | ROS good enough | OpenCV done | "
          "camcal enough (worst <= 2 sigma) |")
    print("|---|---|---|---|---|---|---|---|---|")
    for u, hs in hist.items():
        for k in (0, 5, 10, 15):
            rs = [h[min(k, len(h) - 1)] for h in hs]
            bars = np.median([r["ros"]["bars"] for r in rs], axis=0)
            print(f"| {u} | {k} | " + " | ".join(f"{b:.2f}" for b in bars) +
                  f" | {sum(r['ros']['good_enough'] for r in rs)}/{len(rs)} | "
                  f"{sum(r['opencv'] for r in rs)}/{len(rs)} | "
                  f"{sum(r['worst'] <= 2 * noise for r in rs)}/{len(rs)} |")
    print("\n### when each rule first says done: views (start included) and the true error "
          "then, medians (- : never within the run)\n")
    print("| user | ROS good enough | error then | OpenCV done | error then |")
    print("|---|---|---|---|---|")
    for u, hs in hist.items():
        cells = []
        for key in (lambda r: r["ros"]["good_enough"], lambda r: r["opencv"]):
            at = [(_first(h, key), h) for h in hs]
            hit = [(n, h) for n, h in at if n is not None]
            if len(hit) * 2 < len(at):
                cells += [f"- ({len(hit)}/{len(at)})", "-"]
                continue
            errs = [next(r["error"] for r in h if r["views"] == n) for n, h in hit]
            cells += [f"{np.median([n for n, _ in hit]):.0f} ({len(hit)}/{len(at)})",
                      f"{np.median(errs):.4f}"]
        print(f"| {u} | " + " | ".join(cells) + " |")
    print("\n### OpenCV's conditions at the end of each run (frames > 10, RMS < 0.5 px, "
          "confidence intervals, coverage of a 10 x 10 grid): runs meeting each\n")
    print("| user | views at the end (median) | frames | rms | confidence | coverage |")
    print("|---|---|---|---|---|---|")
    for u, hs in hist.items():
        last = [h[-1] for h in hs]
        print(f"| {u} | {np.median([r['views'] for r in last]):.0f} | " + " | ".join(
            f"{sum(r['opencv_state'][c] for r in last)}/{len(last)}"
            for c in ("frames", "rms", "confidence", "coverage")) + " |")


def main(argv=None) -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--decode", action="store_true", help="only the decoder comparison")
    ap.add_argument("--throughput", action="store_true", help="only the triage throughput")
    ap.add_argument("--selection", action="store_true",
                    help="the view selection (true error of selected, uniform, random subsets; "
                    "the video pipeline's time and memory)")
    ap.add_argument("--guidance", action="store_true", help="the simulated users of guide")
    ap.add_argument("--seeds", type=int, nargs="+", default=[3, 4, 5],
                    help="videos per size of the selection section (seed 3 is the "
                    "throughput section's video)")
    ap.add_argument("--users", type=int, default=20, help="seeds of the simulated users")
    ap.add_argument("--noise", type=float, default=0.05,
                    help="corner noise of the simulated users, px")
    ap.add_argument("--repeat", type=int, default=3, help="runs per row (median)")
    ap.add_argument("--workers", type=int, nargs="+", default=[2, 1],
                    help="worker counts of the triage rows")
    ap.add_argument("--cache", type=Path,
                    default=Path(tempfile.gettempdir()) / "camcal_bench_capture",
                    help="where the synthetic videos are kept between runs")
    args = ap.parse_args(argv)
    print(f"camcal {camcal.__version__ if hasattr(camcal, '__version__') else ''} on "
          f"{platform.machine()}, {os.cpu_count()} cores, load {os.getloadavg()[0]:.1f}")
    both = not (args.decode or args.throughput or args.selection or args.guidance)
    if args.decode or both:
        decode(args.cache, args.repeat)
    if args.throughput or both:
        throughput(args.cache, args.repeat, args.workers)
    if args.selection:
        selection(args.cache, args.seeds)
        pipeline(args.cache)
    if args.guidance:
        guidance(args.users, args.noise)


if __name__ == "__main__":
    main()
