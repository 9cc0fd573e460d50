"""Benchmark: the command line's start-up and end-to-end calibration against a plain OpenCV
script (issue 13, item 17).

Goals (same machine, same run): ``camcal --help`` at most 0.25 s; ``camcal calibrate`` on the 13
OpenCV left sample images no slower than the OpenCV script; at least 2x faster on 100 images of
12 MP. Every figure is a wall time of a fresh process (``subprocess``), so interpreter start,
imports, image decoding and writing the result are all counted, for camcal and for OpenCV.

The OpenCV script is what a user writes from OpenCV's tutorial: for each image
``cv2.imread`` (greyscale), ``cv2.findChessboardCorners`` (default flags), ``cv2.cornerSubPix``
(11x11 window, 30 iterations / 0.001), then ``cv2.calibrateCamera``; one process, no pool.

The 12 MP images are rendered by ``camcal.synth`` (a 4000x3000 opencv5 camera, a 9x6 chessboard
of 30 mm squares, 25 poses x 4 noise draws, JPEG quality 92) into a cache folder, reused by later
runs (``--cache``).

Each command is run once untimed before it is timed, with ``PYTHONDONTWRITEBYTECODE`` removed
from the environment, so that both sides run from compiled bytecode as on a user's machine (an
installed package and numpy and OpenCV have theirs; a sandbox that sets the variable would
otherwise make camcal recompile each of its modules on every run, a cost no user pays). The two
commands of an end-to-end figure are timed in turn, run by run, so that a load change on a shared
machine touches both alike.

Run: ``python bench/cli.py [--repeats 5] [--images DIR] [--skip-12mp] [--n-large 100]``.
Prints tables. Timings on a shared machine are noisy: the minimum of the repeats is the figure
to compare, the median shows the spread.
"""

from __future__ import annotations

import argparse
import os
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
SAMPLES = ROOT.parent / "shared" / "datasets" / "opencv_stereo_left_right" / "images"
SPEC = "chessboard:9x6:0.03"
PATTERN = (9, 6)

OPENCV_SCRIPT = """
import sys
import cv2
import numpy as np

paths = sys.argv[1:]
objp = np.zeros((9 * 6, 3), np.float32)
objp[:, :2] = np.mgrid[0:9, 0:6].T.reshape(-1, 2) * 0.03
criteria = (cv2.TERM_CRITERIA_EPS + cv2.TERM_CRITERIA_MAX_ITER, 30, 0.001)
obj, img = [], []
size = None
for p in paths:
    gray = cv2.imread(p, cv2.IMREAD_GRAYSCALE)
    size = gray.shape[::-1]
    ok, corners = cv2.findChessboardCorners(gray, (9, 6))
    if not ok:
        continue
    corners = cv2.cornerSubPix(gray, corners, (11, 11), (-1, -1), criteria)
    obj.append(objp)
    img.append(corners)
rms, K, d, _, _ = cv2.calibrateCamera(obj, img, size, None, None)
print(f"{len(img)} views rms {rms:.4f} fx {K[0, 0]:.2f}")
"""


def _camcal_cmd() -> list[str]:
    exe = Path(sys.executable).with_name("camcal")
    return [str(exe)] if exe.exists() else [sys.executable, "-m", "camcal.cli"]


#: The environment of every timed process: bytecode is cached as on a user's machine.
ENV = {k: v for k, v in os.environ.items() if k != "PYTHONDONTWRITEBYTECODE"}


def _run_once(cmd: list[str], cwd: Path | None = None) -> tuple[float, str]:
    t0 = time.perf_counter()
    r = subprocess.run(cmd, capture_output=True, text=True, cwd=cwd, env=ENV)
    dt = time.perf_counter() - t0
    if r.returncode != 0:
        raise SystemExit(f"{' '.join(cmd[:3])} ... failed ({r.returncode}): {r.stderr[-500:]}")
    return dt, r.stdout


def _time(cmd: list[str], repeats: int, cwd: Path | None = None) -> tuple[list[float], str]:
    """Wall times of ``repeats`` fresh runs of ``cmd`` (after one untimed run) and the last
    run's output."""
    return _time_pair([cmd], repeats, cwd)[0]


def _time_pair(cmds: list[list[str]], repeats: int, cwd: Path | None = None
               ) -> list[tuple[list[float], str]]:
    """Like :func:`_time` for several commands, run in turn within each repeat."""
    for cmd in cmds:
        _run_once(cmd, cwd)
    times: list[list[float]] = [[] for _ in cmds]
    text = [""] * len(cmds)
    for _ in range(repeats):
        for i, cmd in enumerate(cmds):
            dt, text[i] = _run_once(cmd, cwd)
            times[i].append(dt)
    return list(zip(times, text, strict=True))


def _row(name: str, times: list[float], goal: str = "") -> str:
    return (f"{name:<46} {min(times):8.3f} {statistics.median(times):8.3f}   {goal}")


def startup(repeats: int) -> None:
    print("\n## start-up (fresh process each run)")
    print(f"{'':<46} {'min s':>8} {'median s':>8}")
    cmd = _camcal_cmd()
    help_t, _ = _time([*cmd, "--help"], repeats)
    print(_row("camcal --help", help_t, "goal <= 0.25 s: " + (
        "met" if min(help_t) <= 0.25 else "NOT met")))
    print(_row("camcal --version", _time([*cmd, "--version"], repeats)[0]))
    print(_row("python -c 'import camcal'",
               _time([sys.executable, "-c", "import camcal"], repeats)[0]))
    print(_row("python -c 'import camcal.cli'",
               _time([sys.executable, "-c", "import camcal.cli"], repeats)[0]))
    print(_row("python -c 'pass' (the interpreter alone)",
               _time([sys.executable, "-c", "pass"], repeats)[0]))
    print(_row("python -c 'import cv2' (for scale)",
               _time([sys.executable, "-c", "import cv2"], repeats)[0]))


def end_to_end(images: list[Path], repeats: int, label: str, goal_ratio: float) -> None:
    with tempfile.TemporaryDirectory() as tmp:
        script = Path(tmp) / "opencv_calibrate.py"
        script.write_text(OPENCV_SCRIPT)
        paths = [str(p) for p in images]
        (cv_t, cv_out), (cc_t, cc_out) = _time_pair(
            [[sys.executable, str(script), *paths],
             [*_camcal_cmd(), "calibrate", *paths, "--target", SPEC, "-o",
              str(Path(tmp) / "cam.yaml")]], repeats)
    ratio = min(cv_t) / min(cc_t)
    print(f"\n## end to end: {label}")
    print(f"{'':<46} {'min s':>8} {'median s':>8}")
    print(_row("OpenCV script (find + cornerSubPix + calibrate)", cv_t))
    print(_row(f"camcal calibrate --target {SPEC}", cc_t))
    verdict = "met" if ratio >= goal_ratio else "NOT met"
    print(f"speed-up OpenCV / camcal (min): {ratio:.2f}x   goal >= {goal_ratio:g}x: {verdict}")
    print(f"OpenCV: {cv_out.strip()}")
    first = next((ln for ln in cc_out.splitlines() if "rms" in ln), "").strip()
    print(f"camcal: {first}")


def render_large(cache: Path, n: int) -> list[Path]:
    """``n`` 12 MP JPEGs of a chessboard (25 poses x noise draws), rendered once into ``cache``."""
    import cv2
    import numpy as np

    import camcal
    from camcal.synth import random_poses, render
    from camcal.targets import parse

    cache.mkdir(parents=True, exist_ok=True)
    paths = [cache / f"view{i:03d}.jpg" for i in range(n)]
    if all(p.exists() for p in paths):
        return paths
    cam = camcal.Camera("opencv5", K=[[3200.0, 0, 1999.5], [0, 3200.0, 1499.5], [0, 0, 1]],
                        dist=[-0.12, 0.04, 0.0005, -0.0003, 0.0], image_size=(4000, 3000))
    target = parse(SPEC)
    n_poses = min(25, n)
    poses = random_poses(cam, target, n_poses, seed=7)
    t0 = time.perf_counter()
    clean = {}
    for i, p in enumerate(paths):
        k = i % n_poses
        if k not in clean:
            # 4 x 4 samples per pixel: with 2 x 2 the renders' own corners were up to 0.23 px off
            # the exact projection on some poses, which camcal rightly rejected as whole views
            clean[k] = render(cam, target, poses[k], blur_px=1.2, supersample=4).image
        if p.exists():
            continue
        rng = np.random.default_rng(i)
        img = np.clip(clean[k] + rng.normal(0, 2.0, clean[k].shape), 0, 255).astype(np.uint8)
        cv2.imwrite(str(p), img, [cv2.IMWRITE_JPEG_QUALITY, 92])
    print(f"(rendered {len(clean)} poses into {n} images of 4000x3000 in "
          f"{time.perf_counter() - t0:.0f} s, cached in {cache})")
    return paths


def main(argv=None) -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--repeats", type=int, default=5, help="runs of each small measurement")
    ap.add_argument("--images", type=Path, default=SAMPLES,
                    help="folder with OpenCV's left*.jpg samples")
    ap.add_argument("--skip-12mp", action="store_true", help="skip the 100 x 12 MP run")
    ap.add_argument("--n-large", type=int, default=100, help="number of 12 MP images")
    ap.add_argument("--large-repeats", type=int, default=2, help="runs of the 12 MP case")
    ap.add_argument("--cache", type=Path,
                    default=Path(tempfile.gettempdir()) / "camcal_bench_12mp_ss4",
                    help="where the rendered 12 MP images are kept between runs")
    args = ap.parse_args(argv)
    import platform

    print(f"# bench/cli.py on {platform.node()} ({platform.processor() or platform.machine()}), "
          f"Python {platform.python_version()}; shared machine, timings are noisy")
    startup(max(args.repeats, 10))
    left = sorted(args.images.glob("left*.jpg"))
    if len(left) == 13:
        end_to_end(left, args.repeats, "13 OpenCV left samples, 640x480", 1.25)
    else:
        print(f"\n(no OpenCV samples at {args.images}: {len(left)} left*.jpg; pass --images)")
    if not args.skip_12mp:
        large = render_large(args.cache, args.n_large)
        end_to_end(large, args.large_repeats, f"{len(large)} rendered images of 12 MP", 2.0)


if __name__ == "__main__":
    main()
