"""The neighbour check of coded targets (camcal.detection.finders.drop_inconsistent): points
that converged onto the wrong feature are dropped, correct ones kept, judged against the
known projection of the board and against OpenCV's per-point LMEDS homographies."""

import cv2
import numpy as np
import pytest

import camcal
from camcal.detection.finders import drop_inconsistent
from camcal.synth import random_poses
from camcal.targets import parse

CAM = camcal.Camera("opencv5", K=[[1000.0, 0, 643.0], [0, 1000.0, 478.0], [0, 0, 1]],
                    dist=[-0.25, 0.09, 5e-4, -3e-4, 0.0], image_size=(1280, 960))


def _views(spec: str, n: int, seed: int):
    t = parse(spec)
    poses = random_poses(CAM, t, n, seed=seed)
    rng = np.random.default_rng(seed)
    return t, [CAM.project(t.object_points, p) + rng.normal(0.0, 0.05, (t.n_points, 2))
               for p in poses]


def _radius(t) -> float:
    if t.kind == "charuco":
        return 2.05 * t.square  # as _find_charuco
    return 1.05 * (1.0 + t.spacing_ratio) * t.tag_size * np.sqrt(2.0)  # as _find_aprilgrid


def _opencv_lmeds(pixels, obj, radius, tol_px=0.75, min_neighbours=6):
    """The check one point at a time with cv2.findHomography(LMEDS) (the reference)."""
    out = pixels.copy()
    fin = np.all(np.isfinite(pixels), axis=1)
    d_obj = np.linalg.norm(obj[:, None, :2] - obj[None, :, :2], axis=-1)
    miss = np.full(len(pixels), np.nan)
    for i in np.flatnonzero(fin):
        nb = fin & (d_obj[i] <= radius)
        nb[i] = False
        if nb.sum() < min_neighbours:
            continue
        H, _ = cv2.findHomography(obj[nb, :2], pixels[nb], cv2.LMEDS)
        if H is None:
            continue
        q = H @ np.array([obj[i, 0], obj[i, 1], 1.0])
        miss[i] = np.linalg.norm(q[:2] / q[2] - pixels[i])
    if np.any(np.isfinite(miss)):
        tol = max(tol_px, 4.0 * np.median(miss[np.isfinite(miss)]))
        out[~(np.isnan(miss) | (miss <= tol))] = np.nan
    return out


def _plant(px, k, rng):
    bad = rng.choice(len(px), size=k, replace=False)
    out = px.copy()
    step = rng.normal(0.0, 1.0, (k, 2))
    out[bad] += step / np.linalg.norm(step, axis=1, keepdims=True) * rng.uniform(2.0, 6.0, (k, 1))
    return out, bad


def _judged(t, radius) -> np.ndarray:
    """The points with the six neighbours within ``radius`` that a homography check needs."""
    from camcal.detection.refine import neighbours

    return (neighbours(t.object_points, radius) >= 0).sum(axis=1) >= 6


@pytest.mark.parametrize("spec", ["charuco:11x8:0.015:0.011:DICT_5X5_100",
                                  "aprilgrid:6x6:0.088:0.3"])
def test_a_few_wrong_points_are_dropped_and_no_right_one(spec):
    """Three corners 4-8 px off (a marker's corner is 0.13 squares from a ChArUco corner, 4-6
    px here) among those the check can judge (edges included): exactly those are dropped, in
    every view; a clean view loses nothing. (Smaller errors can pass: a homography over two
    squares misses the next corner by 0.4-0.6 px under this lens, and the tolerance is four
    times the median miss.)"""
    t, views = _views(spec, 6, seed=11)
    rng = np.random.default_rng(3)
    obj, radius = t.object_points, _radius(t)
    judged = np.flatnonzero(_judged(t, radius))
    for px in views:
        assert np.isfinite(drop_inconsistent(px, obj, radius)).all()
        bad = rng.choice(judged, size=3, replace=False)
        dirty = px.copy()
        step = rng.normal(0.0, 1.0, (3, 2))
        dirty[bad] += step / np.linalg.norm(step, axis=1, keepdims=True) * rng.uniform(
            4.0, 8.0, (3, 1))
        dropped = np.flatnonzero(~np.isfinite(drop_inconsistent(dirty, obj, radius)[:, 0]))
        assert sorted(dropped.tolist()) == sorted(bad.tolist())


def test_missing_points_are_neither_judged_nor_used():
    """Missing points stay missing and move no judgement: the wrong ones are still found, the
    points kept are returned as given."""
    t, views = _views("charuco:11x8:0.015:0.011:DICT_5X5_100", 3, seed=5)
    radius = _radius(t)
    judged = np.flatnonzero(_judged(t, radius))
    rng = np.random.default_rng(8)
    for px in views:
        bad = rng.choice(judged, size=2, replace=False)
        dirty = px.copy()
        dirty[bad] += [4.0, -3.5]
        gone = rng.choice(np.setdiff1d(np.arange(len(px)), bad), size=6, replace=False)
        dirty[gone] = np.nan
        out = drop_inconsistent(dirty, t.object_points, radius)
        lost = set(np.flatnonzero(~np.isfinite(out[:, 0])).tolist())
        assert set(bad) | set(gone) <= lost and len(lost) <= len(bad) + len(gone) + 1
        keep = np.isfinite(out[:, 0])
        np.testing.assert_array_equal(out[keep], dirty[keep])  # kept points are not moved


def test_at_least_as_good_as_opencvs_lmeds_point_by_point():
    """Over views with 0 to 12 wrong corners of a 24x17 ChArUco board and an AprilGrid, the
    batched check catches at least as many of them as cv2.findHomography(LMEDS) point by
    point, and drops no more right ones."""
    score = {"ours": [0, 0], "opencv": [0, 0]}  # [wrong ones caught, right ones dropped]
    rng = np.random.default_rng(21)
    for spec in ("charuco:24x17:0.01:0.0075:DICT_5X5_250", "aprilgrid:6x6:0.088:0.3"):
        t, views = _views(spec, 4, seed=2)
        obj, radius = t.object_points, _radius(t)
        for px in views:
            for k in (0, 1, 4, 12):
                dirty, bad = _plant(px, k, rng)
                planted = np.zeros(len(px), bool)
                planted[bad] = True
                for name, fn in (("ours", drop_inconsistent), ("opencv", _opencv_lmeds)):
                    gone = ~np.isfinite(fn(dirty, obj, radius)[:, 0])
                    score[name][0] += int((gone & planted).sum())
                    score[name][1] += int((gone & ~planted).sum())
    assert score["ours"][0] >= score["opencv"][0], score
    assert score["ours"][1] <= score["opencv"][1], score
    assert score["ours"][0] > 0.9 * (4 * (1 + 4 + 12) * 2), score


def test_four_point_homographies_match_opencv():
    """The closed-form homographies through the unit square take the four points exactly to
    their images, agree with cv2.findHomography on them (which rounds the points to float32),
    and are not finite for three collinear points."""
    from camcal.detection.finders import _four_point_homographies

    rng = np.random.default_rng(4)
    # quadrilaterals about a square of 4 cm (OpenCV rounds the points to float32: near
    # degenerate ones would measure its rounding, not this formula)
    square = np.array([[-0.02, -0.02], [0.02, -0.02], [0.02, 0.02], [-0.02, 0.02]])
    src = square + rng.uniform(-0.006, 0.006, (50, 4, 2))
    # a tilted board's view, each corner off it by up to a pixel (the four points set the map)
    Hv = np.array([[900.0, 40.0, 640.0], [-30.0, 880.0, 480.0], [2.0, -1.5, 1.0]])
    p = np.concatenate([src, np.ones((50, 4, 1))], -1) @ Hv.T
    dst = p[..., :2] / p[..., 2:] + rng.normal(0.0, 0.5, (50, 4, 2))
    H = _four_point_homographies(src, dst)
    q = np.concatenate([src, np.ones((50, 4, 1))], -1) @ np.transpose(H, (0, 2, 1))
    np.testing.assert_allclose(q[..., :2] / q[..., 2:], dst, atol=1e-8)
    grid = np.stack(np.meshgrid(np.linspace(-0.02, 0.02, 5), np.linspace(-0.02, 0.02, 5)),
                    -1).reshape(-1, 2)
    for k in range(50):
        ref, _ = cv2.findHomography(src[k], dst[k], 0)
        ours = cv2.perspectiveTransform(grid[None], H[k])[0]
        theirs = cv2.perspectiveTransform(grid[None], ref)[0]
        assert np.abs(ours - theirs).max() < 2e-3  # px: OpenCV works on float32 points
    line = np.array([[[0.0, 0.0], [1.0, 0.0], [2.0, 0.0], [0.0, 1.0]]])
    with np.errstate(all="ignore"):
        assert not np.isfinite(_four_point_homographies(line, line * 3.0 + 1.0)).all()
