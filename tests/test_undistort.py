"""Undistortion maps against OpenCV's, and their defining geometric properties."""

from __future__ import annotations

import cv2
import numpy as np
import pytest

import camcal
from camcal import undistort as U
from camcal.errors import InputError

SIZE = (640, 480)


def perspective(model: str) -> camcal.Camera:
    dist = {
        "opencv5": [-0.3, 0.1, 0.001, -0.002, 0.02],
        "opencv8": [-0.3, 0.1, 0.001, -0.002, 0.02, 0.01, -0.02, 0.005],
        "opencv14": [
            -0.3,
            0.1,
            0.001,
            -0.002,
            0.02,
            0.01,
            -0.02,
            0.005,
            0.001,
            -0.001,
            0.002,
            0.0005,
            0.01,
            -0.005,
        ],
    }[model]
    return camcal.Camera(
        model, K=[[800, 0, 322.5], [0, 810, 236.25], [0, 0, 1]], dist=dist, image_size=SIZE
    )


def fisheye() -> camcal.Camera:
    return camcal.Camera(
        "fisheye",
        K=[[300, 0, 321.0], [0, 301, 238.0], [0, 0, 1]],
        dist=[0.05, -0.01, 0.002, -0.0005],
        image_size=SIZE,
    )


@pytest.mark.parametrize("model", ["opencv5", "opencv8", "opencv14"])
def test_maps_match_cv2_init_undistort_rectify_map(model):
    cam = perspective(model)
    m = U.undistort_maps(cam, alpha=0.5)
    mx, my = cv2.initUndistortRectifyMap(cam.K, cam.dist, np.eye(3), m.camera.K, SIZE, cv2.CV_32FC1)
    np.testing.assert_allclose(m.map_x, mx, atol=2e-3)
    np.testing.assert_allclose(m.map_y, my, atol=2e-3)


def test_fisheye_maps_match_cv2_fisheye_and_fov_is_honoured():
    cam = fisheye()
    m = U.undistort_maps(cam, fov=100.0)
    assert m.camera.model == "pinhole" and m.camera.image_size == SIZE
    # the outer edges of the outermost pixels are +-50 degrees from the axis
    half = (SIZE[0] / 2) / m.camera["fx"]
    assert np.isclose(np.degrees(2 * np.arctan(half)), 100.0)
    mx, my = cv2.fisheye.initUndistortRectifyMap(
        cam.K, cam.dist, np.eye(3), m.camera.K, SIZE, cv2.CV_32FC1
    )
    np.testing.assert_allclose(m.map_x, mx, atol=2e-3)
    np.testing.assert_allclose(m.map_y, my, atol=2e-3)


@pytest.mark.parametrize("cam", [perspective("opencv5"), fisheye()], ids=["opencv5", "fisheye"])
def test_map_round_trip_through_camcal_unprojection(cam):
    # output pixel -> ray -> source pixel (the map) -> unproject -> output pixel again
    m = U.undistort_maps(cam, alpha=0.0)
    h, w = m.map_x.shape
    ys, xs = np.mgrid[0:h:7, 0:w:7]
    src = np.stack([m.map_x[ys, xs], m.map_y[ys, xs]], axis=-1).astype(np.float64)
    back = U.undistort_points(src, cam, m.camera)
    # float32 maps hold source pixels to ~3e-5 px
    np.testing.assert_allclose(back, np.stack([xs, ys], axis=-1), atol=2e-4)


@pytest.mark.parametrize("cam", [perspective("opencv5"), fisheye()], ids=["opencv5", "fisheye"])
def test_alpha_zero_keeps_only_valid_pixels_alpha_one_keeps_all(cam):
    w, h = SIZE
    m0 = U.undistort_maps(cam, alpha=0.0)
    # every output pixel samples inside the source image (pixel centres 0..w-1)
    tol = 0.01
    assert m0.map_x.min() > -tol and m0.map_x.max() < w - 1 + tol
    assert m0.map_y.min() > -tol and m0.map_y.max() < h - 1 + tol
    # ... and the rectangle is tight: the map touches each side of the source image
    assert min(m0.map_x.min(), m0.map_y.min()) < 0.5
    new1 = U.new_camera_matrix(cam, alpha=1.0)
    s = np.linspace(0, 1, 200)
    border = np.concatenate(
        [
            np.column_stack([s * (w - 1), np.zeros_like(s)]),
            np.column_stack([s * (w - 1), np.full_like(s, h - 1)]),
            np.column_stack([np.zeros_like(s), s * (h - 1)]),
            np.column_stack([np.full_like(s, w - 1), s * (h - 1)]),
        ]
    )
    rays = cam.unproject(border)
    keep = rays[:, 2] > np.cos(np.radians(U.MAX_ANGLE_DEG))
    uv = U.undistort_points(border[keep], cam, new1)
    assert uv[:, 0].min() > -tol and uv[:, 0].max() < w - 1 + tol
    assert uv[:, 1].min() > -tol and uv[:, 1].max() < h - 1 + tol


@pytest.mark.parametrize("alpha", [0.0, 0.3, 1.0])
def test_new_camera_matrix_agrees_with_opencv(alpha):
    cam = perspective("opencv5")
    ref, _ = cv2.getOptimalNewCameraMatrix(cam.K, cam.dist, SIZE, alpha)
    new = U.new_camera_matrix(cam, alpha)
    # OpenCV samples a 9x9 grid and undistorts iteratively: agree to a small fraction of a pixel
    np.testing.assert_allclose(new.K, ref, atol=0.05)


def test_undistort_image_is_cv2_remap_of_the_maps():
    cam = perspective("opencv5")
    img = (np.random.default_rng(0).random((SIZE[1], SIZE[0], 3)) * 255).astype(np.uint8)
    out, new = U.undistort_image(img, cam, alpha=1.0)
    assert out.shape == img.shape and out.dtype == img.dtype and new.model == "pinhole"
    m = U.undistort_maps(cam, new)
    ref = cv2.remap(img, m.map_x, m.map_y, cv2.INTER_LINEAR, borderMode=cv2.BORDER_CONSTANT)
    assert np.array_equal(out, ref)


def test_pinhole_camera_maps_to_itself():
    cam = camcal.Camera("pinhole", K=[[500, 0, 319.5], [0, 500, 239.5], [0, 0, 1]], image_size=SIZE)
    m = U.undistort_maps(cam, alpha=0.0)
    np.testing.assert_allclose(m.camera.K, cam.K, atol=1e-9)
    xs = np.arange(SIZE[0], dtype=np.float32)
    np.testing.assert_allclose(m.map_x, np.broadcast_to(xs, m.map_x.shape), atol=1e-4)


def test_bad_input():
    cam = perspective("opencv5")
    with pytest.raises(InputError, match="alpha must be in"):
        U.undistort_maps(cam, alpha=1.5)
    with pytest.raises(InputError, match="fov must be in"):
        U.undistort_maps(cam, fov=180)
    with pytest.raises(InputError, match="calibrated at 640x480"):
        U.undistort_image(np.zeros((10, 10), np.uint8), cam)
    nosize = camcal.Camera("opencv5", K=cam.K, dist=cam.dist)
    with pytest.raises(InputError, match="image_size"):
        U.undistort_maps(nosize)


def _line_deviation(px: np.ndarray, cols: int, rows: int) -> np.ndarray:
    """Distances of grid points from the total-least-squares line of their row / column."""
    g = px.reshape(rows, cols, 2)
    out = []
    for line in list(g) + list(g.transpose(1, 0, 2)):
        c = line - line.mean(axis=0)
        normal = np.linalg.svd(c)[2][1]
        out.append(c @ normal)
    return np.concatenate(out)


def test_rendered_board_undistorted_has_straight_lines():
    from camcal.detection import detect
    from camcal.synth import render
    from camcal.targets import parse

    cam = camcal.Camera(
        "opencv5",
        K=[[620.0, 0, 322.0], [0, 618.0, 241.0], [0, 0, 1]],
        dist=[-0.28, 0.09, 0.0012, -0.0008, -0.01],
        image_size=SIZE,
    )
    target = parse("chessboard:9x6:0.025")
    pose = camcal.Pose.from_rvec([0.15, -0.2, 0.05], [-0.1, -0.06, 0.32])
    r = render(cam, target, pose, blur_px=0.7)
    out, new = U.undistort_image(r.image, cam, alpha=1.0)
    d_src, d_und = detect([r.image, out], target, workers=1)
    assert d_src.ok and d_und.ok
    bent = _line_deviation(d_src.pixels, 9, 6)
    straight = _line_deviation(d_und.pixels, 9, 6)
    # the distorted image's rows and columns bow by pixels; the undistorted ones are straight
    # to the detector's accuracy (its own RMS error on these renders is ~0.03 px)
    assert np.sqrt(np.mean(bent**2)) > 0.4 and np.abs(bent).max() > 1.0
    assert np.sqrt(np.mean(straight**2)) < 0.1
    # and the undistorted corners are where the maps say the true corners go
    truth = U.undistort_points(r.pixels, cam, new)
    assert np.abs(_line_deviation(truth, 9, 6)).max() < 1e-9
    assert np.sqrt(np.mean((d_und.pixels - truth) ** 2)) < 0.1
