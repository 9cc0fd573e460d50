"""Tsai's two-stage method on synthetic data with exact ground truth, and its bad input."""

import numpy as np
import pytest

from camcal.errors import CalibrationError, DegenerateError, InputError
from camcal.geometry.pose import Pose
from camcal.linear.tsai import TsaiSensor, tsai, tsai_parameters

SENSOR = TsaiSensor(dx=0.0084, dy=0.0098, ncx=768, nfx=512)
TRUE = dict(f=8.0, kappa1=-2.5e-3, cx=261.3, cy=247.8, sx=1.02)
IMAGE = (512, 480)


def tsai_project(X, pose, f, kappa1, cx, cy, sx, sensor=SENSOR):
    """Tsai's forward model written out independently (Newton on r_d(1 + k r_d^2) = r_u)."""
    Xc = pose.apply(X)
    Xu, Yu = f * Xc[:, 0] / Xc[:, 2], f * Xc[:, 1] / Xc[:, 2]
    ru = np.hypot(Xu, Yu)
    rd = ru.copy()
    for _ in range(50):
        rd -= (rd * (1 + kappa1 * rd**2) - ru) / (1 + 3 * kappa1 * rd**2)
    s = np.where(ru > 0, rd / np.where(ru > 0, ru, 1), 1.0)
    return np.c_[sx * Xu * s / sensor.dpx + cx, Yu * s / sensor.dpy + cy]


@pytest.fixture(scope="module")
def volume():
    g = np.stack(np.meshgrid(np.arange(8.0), np.arange(8.0)), -1).reshape(-1, 2) * 25 + 10
    X = np.vstack([np.c_[g, np.full(len(g), z)] for z in (0.0, 40.0, 80.0)])
    pose = Pose.from_rvec([0.5, 0.05, 0.04], [-95.0, -80.0, 900.0])
    return X, pose


@pytest.fixture(scope="module")
def plane():
    g = np.stack(np.meshgrid(np.arange(10.0), np.arange(10.0)), -1).reshape(-1, 2) * 20 + 10
    X = np.c_[g, np.zeros(len(g))]
    pose = Pose.from_rvec([0.55, -0.3, 1.4], [60.0, -70.0, 700.0])
    return X, pose


def check(cam, pose, true_pose, truth, tol=1e-9):
    p = tsai_parameters(cam, SENSOR)
    for name in ("f", "kappa1", "cx", "cy", "sx"):
        assert abs(getattr(p, name) - truth[name]) <= tol * abs(truth[name]), name
    assert np.abs(pose.R - true_pose.R).max() < tol
    assert np.abs(pose.t - true_pose.t).max() < tol * np.abs(true_pose.t).max()


@pytest.mark.parametrize("refine", [False, True])
def test_noncoplanar_noise_free(volume, refine):
    X, pose = volume
    uv = tsai_project(X, pose, **TRUE)
    cam, est = tsai(X, uv, IMAGE, sensor=SENSOR, principal_point=(TRUE["cx"], TRUE["cy"]),
                    refine=refine)
    assert cam.model == "radial" and cam["a2"] == 0.0 and cam["skew"] == 0.0
    check(cam, est, pose, TRUE)


@pytest.mark.parametrize("refine", [False, True])
def test_coplanar_noise_free(plane, refine):
    X, pose = plane
    truth = dict(TRUE, sx=1.0)
    uv = tsai_project(X, pose, **truth)
    cam, est = tsai(X, uv, IMAGE, sensor=SENSOR, principal_point=(truth["cx"], truth["cy"]),
                    refine=refine)
    check(cam, est, pose, truth)


def test_coplanar_in_a_general_plane(plane):
    X, pose = plane
    uv = tsai_project(X, pose, **dict(TRUE, sx=1.0))
    world_from_plane = Pose.from_rvec([0.3, -0.2, 0.5], [5.0, -3.0, 20.0])
    Xw = world_from_plane.apply(X)
    cam, est = tsai(Xw, uv, IMAGE, sensor=SENSOR, principal_point=(TRUE["cx"], TRUE["cy"]))
    true_pose = pose @ world_from_plane.inverse()
    check(cam, est, true_pose, dict(TRUE, sx=1.0), tol=1e-8)


def test_camera_reproduces_tsai_model(volume):
    """The returned radial camera projects exactly like Tsai's model (the documented mapping)."""
    X, pose = volume
    uv = tsai_project(X, pose, **TRUE)
    cam, est = tsai(X, uv, IMAGE, sensor=SENSOR, principal_point=(TRUE["cx"], TRUE["cy"]))
    np.testing.assert_allclose(cam.project(X, est), uv, atol=1e-7)
    assert np.isclose(cam["fx"], TRUE["f"] * TRUE["sx"] / SENSOR.dpx)
    assert np.isclose(cam["a1"], TRUE["kappa1"] * TRUE["f"] ** 2)


def test_refinement_finds_principal_point(volume):
    X, pose = volume
    rng = np.random.default_rng(0)
    uv = tsai_project(X, pose, **TRUE) + rng.normal(0, 0.05, (len(X), 2))
    cam0, _ = tsai(X, uv, IMAGE, sensor=SENSOR, refine=False)  # image centre, wrong by 6 px
    cam, est = tsai(X, uv, IMAGE, sensor=SENSOR)
    p = tsai_parameters(cam, SENSOR)
    assert abs(p.cx - TRUE["cx"]) < 1.0 and abs(p.cy - TRUE["cy"]) < 1.0
    assert abs(p.f / TRUE["f"] - 1) < 2e-3
    rms0 = np.sqrt(np.mean((cam0.project(X, tsai(X, uv, IMAGE, sensor=SENSOR, refine=False)[1])
                            - uv) ** 2))
    rms = np.sqrt(np.mean((cam.project(X, est) - uv) ** 2))
    assert rms < 0.06 < rms0


def test_default_sensor_gives_same_camera(volume):
    X, pose = volume
    uv = tsai_project(X, pose, **TRUE)
    a, _ = tsai(X, uv, IMAGE, sensor=SENSOR, refine=False, principal_point=(261.3, 247.8))
    b, _ = tsai(X, uv, IMAGE, refine=False, principal_point=(261.3, 247.8))
    np.testing.assert_allclose(a.params, b.params, rtol=1e-8, atol=1e-12)


# --- bad input -------------------------------------------------------------------------


def test_too_few_points(volume):
    X, pose = volume
    uv = tsai_project(X, pose, **TRUE)
    with pytest.raises(DegenerateError, match="at least 11"):
        tsai(X[:9], uv[:9], IMAGE)
    with pytest.raises(DegenerateError, match="at least 5"):
        tsai(X[:4], uv[:4], IMAGE, refine=False)


def test_nan_and_lengths(volume):
    X, pose = volume
    uv = tsai_project(X, pose, **TRUE)
    with pytest.raises(InputError, match="192"):
        tsai(X[:-1], uv, IMAGE)
    uv = uv.copy()
    uv[5, 1] = np.nan
    with pytest.raises(InputError, match="NaN"):
        tsai(X, uv, IMAGE)


def test_bad_options(volume):
    X, pose = volume
    uv = tsai_project(X, pose, **TRUE)
    with pytest.raises(InputError, match="objective"):
        tsai(X, uv, IMAGE, objective="pixels")
    with pytest.raises(InputError, match="image_size"):
        tsai(X, uv, (0, 480))
    with pytest.raises(InputError, match="sensor"):
        tsai(X, uv, IMAGE, sensor=TsaiSensor(dx=-1.0))


def test_origin_on_optical_axis(volume):
    X, _ = volume
    pose = Pose.from_rvec([0.0, 0.0, 0.0], [0.0, 0.0, 900.0])  # Ty = 0
    uv = tsai_project(X - X.mean(0), pose, **TRUE)
    with pytest.raises(DegenerateError, match="shift the world coordinates"):
        tsai(X - X.mean(0), uv, IMAGE, sensor=SENSOR, principal_point=(261.3, 247.8))


def test_collinear(volume):
    X = np.outer(np.arange(12.0), [1.0, 2.0, 3.0]) + 5
    with pytest.raises(DegenerateError, match="line"):
        tsai(X, X[:, :2], IMAGE)


def test_left_handed_data(volume):
    X, pose = volume
    uv = tsai_project(X, pose, **TRUE)
    with pytest.raises(CalibrationError):
        tsai(X * [1.0, 1.0, -1.0], uv, IMAGE, sensor=SENSOR, refine=False)
