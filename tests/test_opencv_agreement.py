"""camcal's OpenCV-compatible models against OpenCV itself, pixels and Jacobians.

``opencv4..14`` against ``cv2.projectPoints`` (which ignores ``K[0, 1]``, so skew is 0 here),
``fisheye`` against ``cv2.fisheye.projectPoints`` including its skew ``alpha``
(``K[0, 1] = alpha fx``). Random points in front of the camera, random plausible parameters,
several seeds; max pixel difference < 1e-8 px.
"""

from __future__ import annotations

import cv2
import numpy as np
import pytest

import camcal

OPENCV_MODELS = ("opencv4", "opencv5", "opencv8", "opencv12", "opencv14")
SEEDS = range(4)

# Plausible magnitudes per coefficient (uniform in +-scale), in OpenCV order.
_SCALES = {
    "k1": 0.4, "k2": 0.2, "p1": 0.003, "p2": 0.003, "k3": 0.05, "k4": 0.4, "k5": 0.1,
    "k6": 0.03, "s1": 0.003, "s2": 0.001, "s3": 0.003, "s4": 0.001, "tau_x": 0.03,
    "tau_y": 0.03,
}


def random_setup(name: str, seed: int, n: int = 300):
    rng = np.random.default_rng(seed)
    lens = camcal.models.get(name)
    dist = np.array([rng.uniform(-1, 1) * _SCALES[d] for d in lens.dist_names])
    fx = rng.uniform(300, 1500)
    fy = fx * rng.uniform(0.95, 1.05)
    K = np.array([[fx, 0.0, rng.uniform(300, 700)], [0.0, fy, rng.uniform(200, 500)], [0, 0, 1.0]])
    rvec = rng.normal(size=3) * 0.5
    tvec = rng.normal(size=3) * 0.2 + [0.0, 0.0, 0.3]
    pose = camcal.Pose.from_rvec(rvec, tvec)
    # Points within +-35 degrees of the axis at depths 0.5-6, given in the world frame.
    z = rng.uniform(0.5, 6.0, n)
    X_cam = np.c_[rng.uniform(-0.7, 0.7, (n, 2)) * z[:, None], z]
    X = pose.inverse().apply(X_cam)
    return K, dist, rvec, tvec, pose, X


@pytest.mark.parametrize("seed", SEEDS)
@pytest.mark.parametrize("name", OPENCV_MODELS)
def test_project_points_agree(name, seed):
    K, dist, rvec, tvec, pose, X = random_setup(name, seed)
    cam = camcal.Camera(name, K=K, dist=dist)
    ref, J_cv = cv2.projectPoints(X, rvec, tvec, K, dist)
    ref = ref.reshape(-1, 2)
    res = cam.project_jacobians(X, pose)
    assert np.abs(cam.project(X, pose) - ref).max() < 1e-8
    assert np.abs(res.uv - ref).max() < 1e-8
    # OpenCV's columns: rvec(3), tvec(3), fx, fy, cx, cy, dist...; rows u0, v0, u1, v1, ...
    J_cv = J_cv.reshape(len(X), 2, -1)
    ours = np.concatenate([res.d_pose, res.d_params[..., :4], res.d_params[..., 5:]], axis=-1)
    assert ours.shape == J_cv.shape
    scale = np.abs(J_cv).max(axis=(0, 1))
    assert (np.abs(ours - J_cv).max(axis=(0, 1)) <= 1e-9 * np.maximum(scale, 1e-3)).all()


@pytest.mark.parametrize("seed", SEEDS)
def test_fisheye_agrees(seed):
    K, _, rvec, tvec, pose, X = random_setup("opencv5", seed)
    rng = np.random.default_rng(100 + seed)
    dist = rng.uniform(-1, 1, 4) * [0.05, 0.02, 0.005, 0.001]
    alpha = rng.uniform(-0.01, 0.01)
    K = K.copy()
    K[0, 1] = alpha * K[0, 0]
    cam = camcal.Camera("fisheye", K=K, dist=dist)
    ref, J_cv = cv2.fisheye.projectPoints(X.reshape(-1, 1, 3), rvec, tvec, K, dist, alpha=alpha)
    ref = ref.reshape(-1, 2)
    res = cam.project_jacobians(X, pose)
    assert np.abs(cam.project(X, pose) - ref).max() < 1e-8
    # cv2.fisheye columns: fx, fy, cx, cy, k1..k4, rvec(3), tvec(3), alpha; its fx derivative
    # holds alpha fixed, ours holds skew = alpha fx fixed.
    J_cv = J_cv.reshape(len(X), 2, 15)
    dp = res.d_params
    ours = np.concatenate(
        [dp[..., :1] + alpha * dp[..., 4:5], dp[..., 1:4], dp[..., 5:9], res.d_pose,
         K[0, 0] * dp[..., 4:5]],
        axis=-1,
    )
    scale = np.abs(J_cv).max(axis=(0, 1))
    assert (np.abs(ours - J_cv).max(axis=(0, 1)) <= 1e-9 * np.maximum(scale, 1e-3)).all()


def test_fisheye_on_axis_matches_opencv_branch():
    """OpenCV switches to xd = x below r = 1e-8; camcal's series agree there."""
    K = np.array([[500.0, 0.0, 320.0], [0.0, 500.0, 240.0], [0.0, 0.0, 1.0]])
    dist = np.array([0.1, -0.05, 0.01, -0.002])
    X = np.array([[0.0, 0.0, 1.0], [1e-9, -3e-9, 2.0], [1e-5, 2e-5, 1.0]])
    ref, _ = cv2.fisheye.projectPoints(X.reshape(-1, 1, 3), np.zeros(3), np.zeros(3), K, dist)
    uv = camcal.Camera("fisheye", K=K, dist=dist).project(X)
    assert np.abs(uv - ref.reshape(-1, 2)).max() < 1e-10


def test_skew_is_applied_by_camcal_only():
    """cv2.projectPoints ignores K[0, 1]; camcal applies skew as u = fx mx + skew my + cx."""
    K, dist, rvec, tvec, pose, X = random_setup("opencv5", 7)
    K_skew = K.copy()
    K_skew[0, 1] = 2.5
    uv0 = camcal.Camera("opencv5", K=K, dist=dist).project(X, pose)
    uv1 = camcal.Camera("opencv5", K=K_skew, dist=dist).project(X, pose)
    ref, _ = cv2.projectPoints(X, rvec, tvec, K_skew, dist)
    assert np.abs(uv0 - ref.reshape(-1, 2)).max() < 1e-8
    my = (uv0[:, 1] - K[1, 2]) / K[1, 1]
    np.testing.assert_allclose(uv1[:, 0] - uv0[:, 0], 2.5 * my, atol=1e-9)
    np.testing.assert_array_equal(uv1[:, 1], uv0[:, 1])


def test_undistort_points_agrees_where_opencv_converges():
    """Mild distortion near the centre, where cv2.undistortPoints' fixed iterations suffice."""
    K, dist, *_ = random_setup("opencv5", 3)
    dist = dist * 0.2
    cam = camcal.Camera("opencv5", K=K, dist=dist)
    rng = np.random.default_rng(5)
    uv = K[:2, 2] + rng.uniform(-150, 150, (200, 2))
    crit = (cv2.TERM_CRITERIA_COUNT | cv2.TERM_CRITERIA_EPS, 100, 1e-15)
    ref = cv2.undistortPoints(uv.reshape(-1, 1, 2), K, dist, None, None, None, crit)
    ref = ref.reshape(-1, 2)
    rays = cam.unproject(uv)
    np.testing.assert_allclose(rays[:, :2] / rays[:, 2:], ref, atol=1e-10)
