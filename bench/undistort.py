"""Unprojection accuracy and speed: camcal's Newton solver vs cv2.undistortPoints.

For strongly distorted lenses, every 2nd pixel of a 1280x960 image (edges included) is
unprojected to a ray and projected back; the table gives the pixel round-trip error
``|project(unproject(uv)) - uv|`` (max and 99th percentile), the share of pixels camcal flags
as not invertible, and the time. OpenCV is run with its default criteria (a fixed 5 iterations
for ``cv2.undistortPoints``, 10 for ``cv2.fisheye.undistortPoints``) and with a generous
criteria (100 iterations, eps 1e-15); its rays are re-projected with camcal's projection, which
agrees with ``cv2.projectPoints`` to < 1e-12 px (tests/test_opencv_agreement.py).

Usage: ``python bench/undistort.py [--step 2] [--repeat 3]``
"""

from __future__ import annotations

import argparse
import time

import cv2
import numpy as np

import camcal

W, H = 1280, 960
# The contract test's example lenses (camcal.models.get(name).example, strong but invertible over
# the whole image) scaled from 640x480 to 1280x960. The fisheye uses fx = 520 so the image stays
# inside 90 degrees, where cv2.fisheye.undistortPoints' z > 0 output can represent it.
SCALE = 2.0
MODELS = ("radial", "opencv5", "opencv8", "opencv14", "fisheye")


def lens_camera(model: str) -> camcal.Camera:
    p = np.array(camcal.models.get(model).example)
    p[:5] *= SCALE
    if model == "fisheye":
        p[:2] = (520.0, 519.0)
    return camcal.Camera(model, params=p, image_size=(W, H))


def timed(fn, repeat: int):
    out = fn()
    times = []
    for _ in range(repeat):
        t0 = time.perf_counter()
        fn()
        times.append(time.perf_counter() - t0)
    return out, float(np.median(times))


def pixel_grid(step: int) -> np.ndarray:
    u = np.append(np.arange(-0.5, W - 0.5, step), W - 0.5)
    v = np.append(np.arange(-0.5, H - 0.5, step), H - 0.5)
    uu, vv = np.meshgrid(u, v)
    return np.stack([uu.ravel(), vv.ravel()], axis=-1)


def errors(cam: camcal.Camera, rays: np.ndarray, uv: np.ndarray) -> np.ndarray:
    ok = np.isfinite(rays).all(axis=-1)
    err = np.full(len(uv), np.inf)
    err[ok] = np.linalg.norm(cam.project(rays[ok]) - uv[ok], axis=-1)
    return err


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--step", type=int, default=2)
    ap.add_argument("--repeat", type=int, default=3)
    args = ap.parse_args()
    cv2.setNumThreads(1)
    uv = pixel_grid(args.step)
    generous = (cv2.TERM_CRITERIA_COUNT | cv2.TERM_CRITERIA_EPS, 100, 1e-15)
    print(f"{len(uv):,} pixels of a {W}x{H} image, median of {args.repeat} runs, "
          f"OpenCV {cv2.__version__}")
    print(f"{'lens':<10}{'method':<30}{'max err px':>12}{'p99 err px':>12}{'flagged':>9}"
          f"{'ms':>9}")
    for model in MODELS:
        label = model
        cam = lens_camera(model)
        Kl, dist = cam.K, cam.dist
        (rays, ok), t = timed(lambda cam=cam: cam.unproject(uv, return_ok=True), args.repeat)
        rows = [("camcal Newton", errors(cam, rays, uv), 1.0 - ok.mean(), t)]
        if model == "radial":  # not an OpenCV model: camcal's closed form only
            rows[0] = ("camcal closed form", *rows[0][1:])
        pts = uv.reshape(-1, 1, 2)
        for crit_name, crit in (("default", None), ("100 it, eps 1e-15", generous)):
            if model == "radial":
                break
            if model == "fisheye":
                def run(crit=crit, Kl=Kl, dist=dist, pts=pts):
                    if crit is None:
                        return cv2.fisheye.undistortPoints(pts, Kl, dist)
                    return cv2.fisheye.undistortPoints(pts, Kl, dist, criteria=crit)
                name = "cv2.fisheye.undistortPoints"
            else:
                Kl = Kl.copy()
                Kl[0, 1] = 0.0  # OpenCV's perspective models have no skew
                cam = cam.with_params(np.r_[cam.params[:4], 0.0, cam.params[5:]])

                def run(crit=crit, Kl=Kl, dist=dist, pts=pts):
                    if crit is None:
                        return cv2.undistortPoints(pts, Kl, dist)
                    return cv2.undistortPoints(pts, Kl, dist, None, None, None, crit)
                name = "cv2.undistortPoints"
            xy, t = timed(run, args.repeat)
            xy = xy.reshape(-1, 2)
            r = np.c_[xy, np.ones(len(xy))]
            r /= np.linalg.norm(r, axis=-1, keepdims=True)
            rows.append((f"{name.split('.')[-1]} {crit_name}", errors(cam, r, uv), 0.0, t))
        for method, err, flagged, t in rows:
            fin = err[np.isfinite(err)]
            print(f"{label:<10}{method:<30}{fin.max():>12.2e}{np.percentile(fin, 99):>12.2e}"
                  f"{100 * flagged:>8.2f}%{1e3 * t:>9.1f}")


if __name__ == "__main__":
    main()
