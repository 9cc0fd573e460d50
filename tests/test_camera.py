"""Camera: construction, parameters, projection matrix, skew, pose handling, bad input."""

from __future__ import annotations

import numpy as np
import pytest

import camcal
from camcal import Camera, Pose
from camcal.errors import InputError

K = np.array([[800.0, 0.7, 320.5], [0.0, 790.0, 240.25], [0.0, 0.0, 1.0]])
DIST5 = np.array([-0.2, 0.05, 0.001, -0.002, 0.01])


def test_k_dist_and_params_are_the_same_camera():
    a = Camera("opencv5", K=K, dist=DIST5, image_size=(640, 480))
    params = np.r_[800.0, 790.0, 320.5, 240.25, 0.7, DIST5]
    b = Camera("opencv5", params=params, image_size=(640, 480))
    assert a == b
    np.testing.assert_array_equal(a.K, K)
    np.testing.assert_array_equal(a.dist, DIST5)
    assert a.param_names == ("fx", "fy", "cx", "cy", "skew", "k1", "k2", "p1", "p2", "k3")
    assert a.model == "opencv5" and a.lens is camcal.models.get("opencv5")
    assert a["k3"] == 0.01 and a["skew"] == 0.7
    with pytest.raises(KeyError, match="parameters: fx, fy"):
        a["k4"]
    assert not a.params.flags.writeable
    assert Camera("OpenCV5", K=K).model == "opencv5"
    np.testing.assert_array_equal(Camera("opencv5", K=K).dist, np.zeros(5))


def test_with_params_keeps_model_and_size():
    cam = Camera("fisheye", K=K, image_size=(1280, 960))
    p = cam.params.copy()
    p[5] = 0.01
    other = cam.with_params(p)
    assert other.model == "fisheye" and other.image_size == (1280, 960) and other["k1"] == 0.01
    assert other != cam


def test_projection_matrix_is_the_pinhole_part():
    cam = Camera("pinhole", K=K)
    pose = Pose.from_rvec([0.1, -0.2, 0.3], [0.2, 0.1, 3.0])
    M = cam.projection_matrix(pose)
    X = np.random.default_rng(0).uniform(-1, 1, (20, 3))
    h = np.c_[X, np.ones(20)] @ M.T
    np.testing.assert_allclose(cam.project(X, pose), h[:, :2] / h[:, 2:], atol=1e-10)
    np.testing.assert_allclose(cam.projection_matrix(), np.c_[K, np.zeros(3)], atol=0)
    np.testing.assert_allclose(camcal.compose_projection(K, pose), M, atol=1e-12)


def test_skew_enters_u_only():
    X = np.array([[0.3, -0.4, 2.0]])
    K0 = K.copy()
    K0[0, 1] = 0.0
    uv0 = Camera("pinhole", K=K0).project(X)
    uv1 = Camera("pinhole", K=K).project(X)
    np.testing.assert_allclose(uv1 - uv0, [[0.7 * (-0.4 / 2.0), 0.0]], atol=1e-12)


def test_pixel_convention_principal_point():
    """The optical axis lands on (cx, cy): pixel (0, 0) is the centre of the top-left pixel."""
    for name in camcal.models.names():
        cam = Camera(name, params=camcal.models.get(name).example)
        np.testing.assert_allclose(cam.project([0.0, 0.0, 1.0]), cam.params[2:4], atol=1e-12)
        ray = cam.unproject(cam.params[2:4])
        np.testing.assert_allclose(ray, [0.0, 0.0, 1.0], atol=1e-12)


def test_jacobians_without_pose():
    cam = Camera("opencv5", K=K, dist=DIST5)
    X = np.array([[0.1, 0.2, 1.5], [-0.3, 0.1, 2.0]])
    res = cam.project_jacobians(X)
    np.testing.assert_array_equal(res.d_pose, 0.0)
    uv, valid, J_p, J_params = camcal.camera.project_camera_frame(cam.lens, cam.params, X, True)
    np.testing.assert_array_equal(res.d_points, J_p)
    np.testing.assert_array_equal(res.d_params, J_params)
    np.testing.assert_array_equal(res.uv, uv)


def test_unproject_return_ok():
    cam = Camera("radial", params=(500.0, 500.0, 320.0, 240.0, 0.0, -0.5, 0.0))
    # the radial fold is at r_d = 1/sqrt(1.5) = 0.816 -> 408 px from the centre
    rays, ok = cam.unproject([[320.0, 240.0], [320.0 + 300, 240.0], [320.0 + 500, 240.0]], True)
    assert ok.tolist() == [True, True, False]
    assert np.isnan(rays[2]).all()
    assert cam.unproject([320.0, 240.0]).shape == (3,)


def test_unknown_model_lists_valid_names():
    with pytest.raises(InputError, match="valid models are: pinhole, radial, opencv4") as exc:
        Camera("brown", K=K)
    for name in camcal.models.names():
        assert name in str(exc.value)


@pytest.mark.parametrize(
    "kwargs, message",
    [
        ({"K": np.eye(3)[:2]}, r"shape \(3, 3\)"),
        ({"K": [[800, 0, 320], [1, 800, 240], [0, 0, 1]]}, "upper triangular"),
        ({"K": 2 * K}, r"divide by K\[2, 2\]"),
        ({"K": np.diag([-1.0, 1.0, 1.0])}, "focal lengths must be positive"),
        ({"K": K, "dist": [0.1, np.nan, 0, 0, 0]}, "NaN or inf"),
        ({"K": K, "dist": [0.1, 0.2]}, r"takes 5 distortion coefficients \(k1, k2, p1, p2, k3\)"),
        ({"params": np.ones(11)}, "takes 10 parameters"),
        ({"params": np.ones(10), "K": K}, "either params or K"),
        ({}, "needs K"),
        ({"K": K, "image_size": (640,)}, r"\(width, height\)"),
        ({"K": K, "image_size": (640, 0)}, "positive"),
    ],
)
def test_bad_construction(kwargs, message):
    with pytest.raises(InputError, match=message):
        Camera("opencv5", **kwargs)


def test_pose_must_be_a_pose():
    cam = Camera("opencv5", K=K)
    with pytest.raises(InputError, match="must be a camcal.Pose"):
        cam.project([0.0, 0.0, 1.0], np.eye(4))
    with pytest.raises(InputError, match="must be a camcal.Pose"):
        cam.project_jacobians([0.0, 0.0, 1.0], np.eye(4))


def test_kernel_rejects_wrong_parameter_count():
    lens = camcal.models.get("opencv8")
    with pytest.raises(InputError, match=r"takes 13 parameters \(fx, fy, cx, cy, skew, k1"):
        camcal.camera.project_camera_frame(lens, np.ones(10), np.array([0.0, 0.0, 1.0]))
