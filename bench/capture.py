"""Video capture: decoding (OpenCV against PyAV) and triage throughput (decode + triage).

Run as ``python bench/capture.py`` (``--decode`` for the decoder comparison only,
``--throughput`` for the triage only). The synthetic videos (``camcal.synth.board_video``: a
board carried between random poses, held still fronto-parallel in the middle for 30 % of the
frames, out of view for 10 %, motion-blurred on 15 %) are rendered once into ``--cache``:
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


def main(argv=None) -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--decode", action="store_true", help="only the decoder comparison")
    ap.add_argument("--throughput", action="store_true", help="only the triage throughput")
    ap.add_argument("--repeat", type=int, default=3, help="runs per row (median)")
    ap.add_argument("--workers", type=int, nargs="+", default=[2, 1],
                    help="worker counts of the triage rows")
    ap.add_argument("--cache", type=Path,
                    default=Path(tempfile.gettempdir()) / "camcal_bench_capture",
                    help="where the synthetic videos are kept between runs")
    args = ap.parse_args(argv)
    print(f"camcal {camcal.__version__ if hasattr(camcal, '__version__') else ''} on "
          f"{platform.machine()}, {os.cpu_count()} cores, load {os.getloadavg()[0]:.1f}")
    both = not (args.decode or args.throughput)
    if args.decode or both:
        decode(args.cache, args.repeat)
    if args.throughput or both:
        throughput(args.cache, args.repeat, args.workers)


if __name__ == "__main__":
    main()
