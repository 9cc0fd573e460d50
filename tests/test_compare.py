"""camcal.compare: the projection difference of two calibrations after the implied transform.

References: exact constructions (a camera against itself; a pinhole against the tilted-sensor
``opencv14`` camera that sees exactly the pinhole's rays rotated), synthetic correspondences
with a known transform, and a brute-force fit with scipy and OpenCV's own projection and
undistortion (independent of camcal's models and solver).
"""

from __future__ import annotations

import cv2
import numpy as np
import pytest
from scipy.optimize import least_squares

import camcal
from camcal.comparison import Comparison, compare, implied_transform
from camcal.errors import DegenerateError, InputError
from camcal.grid import central_mask, image_grid
from camcal.models.opencv import tilt_matrix

SIZE = (640, 480)
MODELS = camcal.models.names()


def example_camera(name: str) -> camcal.Camera:
    return camcal.Camera(name, params=camcal.models.get(name).example, image_size=SIZE)


def rot(axis, deg) -> np.ndarray:
    axis = np.asarray(axis, dtype=float)
    return camcal.so3.rotvec_to_matrix(np.radians(deg) * axis / np.linalg.norm(axis))


def rotated_pinhole(K: np.ndarray, tau_x: float, tau_y: float):
    """The ``opencv14`` camera whose rays are the pinhole ``K``'s rays rotated by ``R^T``,
    ``R = R_y(tau_y) R_x(tau_x)`` the sensor tilt: ``K_b T R^T = K`` with ``T = P R`` the tilt
    homography, so ``K_b = K P^-1``. Returns the camera and ``b_from_a = R^T``."""
    cx, sx = np.cos(tau_x), np.sin(tau_x)
    cy, sy = np.cos(tau_y), np.sin(tau_y)
    Rx = np.array([[1, 0, 0], [0, cx, sx], [0, -sx, cx]])
    Ry = np.array([[cy, 0, -sy], [0, 1, 0], [sy, 0, cy]])
    R = Ry @ Rx
    P = np.array([[R[2, 2], 0, -R[0, 2]], [0, R[2, 2], -R[1, 2]], [0, 0, 1]])
    # The construction rests on camcal's tilt convention: check it, so a change shows here.
    np.testing.assert_allclose(P @ R, tilt_matrix(tau_x, tau_y), atol=1e-15)
    dist = np.zeros(14)
    dist[12:] = tau_x, tau_y
    return camcal.Camera("opencv14", K=K @ np.linalg.inv(P), dist=dist, image_size=SIZE), R.T


# --- exact cases -----------------------------------------------------------------------------
@pytest.mark.parametrize("name", MODELS)
@pytest.mark.parametrize("distance", [None, 2.0])
def test_camera_against_itself_is_zero(name, distance):
    cam = example_camera(name)
    c = compare(cam, cam, distance=distance)
    assert isinstance(c, Comparison)
    assert c.pixels.shape == (40, 60, 2) and c.diff.shape == (40, 60, 2)
    assert c.valid.all(), "the example lenses are invertible over the whole image"
    assert c.max_all < 1e-9 and c.rms < 1e-9
    assert c.rotation_angle < 1e-10
    assert np.linalg.norm(c.b_from_a.t) < 1e-9
    assert c.fit_mask.any() and not c.fit_mask[~c.central].any()


@pytest.mark.parametrize("distance", [None, 3.0, (1.0, 10.0)])
def test_rotated_camera_fits_the_rotation(distance):
    K = np.array([[600.0, 0.0, 330.0], [0.0, 590.0, 245.0], [0.0, 0.0, 1.0]])
    a = camcal.Camera("pinhole", K=K, image_size=SIZE)
    b, b_from_a = rotated_pinhole(K, np.radians(1.0), 0.0)
    # Without the fit the two differ by ~10 px: the test is not vacuous.
    assert compare(a, b, transform="identity").rms > 5.0
    c = compare(a, b, distance=distance)
    assert c.max_all < 1e-9
    assert np.degrees(c.rotation_angle) == pytest.approx(1.0, abs=1e-9)
    np.testing.assert_allclose(c.b_from_a.R, b_from_a, atol=1e-12)
    np.testing.assert_allclose(c.b_from_a.t, 0.0, atol=1e-9)
    # and the other way round: the inverse rotation
    c2 = compare(b, a, distance=distance)
    assert c2.max_all < 1e-9
    np.testing.assert_allclose(c2.b_from_a.R, b_from_a.T, atol=1e-12)


def test_rotation_about_two_axes():
    K = np.array([[500.0, 0.0, 320.0], [0.0, 500.0, 240.0], [0.0, 0.0, 1.0]])
    a = camcal.Camera("pinhole", K=K, image_size=SIZE)
    b, b_from_a = rotated_pinhole(K, np.radians(0.6), np.radians(-0.8))
    c = compare(a, b)
    assert c.max_all < 1e-9
    np.testing.assert_allclose(c.b_from_a.R, b_from_a, atol=1e-12)
    angle = np.linalg.norm(camcal.so3.matrix_to_rotvec(b_from_a))
    assert c.rotation_angle == pytest.approx(angle, abs=1e-12)


# --- the fit on synthetic correspondences, every model ---------------------------------------
@pytest.mark.parametrize("name", MODELS)
def test_implied_rotation_every_model(name):
    cam = example_camera(name)
    uv = image_grid(SIZE, (30, 20)).reshape(-1, 2)
    rays = cam.unproject(uv)
    R = rot([0.3, -1.0, 0.4], 1.0)
    q_b = cam.project(rays @ R.T)  # where a camera rotated by R sees a's rays
    pose = implied_transform(cam, rays, q_b)
    np.testing.assert_allclose(pose.R, R, atol=1e-12)
    np.testing.assert_array_equal(pose.t, 0.0)


@pytest.mark.parametrize("name", MODELS)
@pytest.mark.parametrize("distances", [(2.0,), (1.0, 5.0)])
def test_implied_translation_every_model(name, distances):
    """At a finite distance a rotated and translated camera is recovered exactly."""
    cam = example_camera(name)
    uv = image_grid(SIZE, (30, 20)).reshape(-1, 2)
    rays = cam.unproject(uv)
    R = rot([1.0, 0.2, -0.5], 1.0)
    t = np.array([0.03, -0.02, 0.05])
    d = np.repeat(distances, rays.shape[0])
    P = np.tile(rays, (len(distances), 1)) * d[:, None]
    q_b = cam.project(P @ R.T + t)
    pose = implied_transform(cam, np.tile(rays, (len(distances), 1)), q_b, distance=d)
    np.testing.assert_allclose(pose.R, R, atol=1e-10)
    np.testing.assert_allclose(pose.t, t, atol=1e-10)
    res = cam.project(P @ pose.R.T + pose.t) - q_b
    assert np.abs(res).max() < 1e-8


def test_translation_has_no_effect_at_infinity():
    cam = example_camera("opencv5")
    c = compare(cam, cam, transform=camcal.Pose.from_rvec([0, 0, 0], [5.0, 1.0, 2.0]))
    assert c.transform == "given" and c.max_all < 1e-9
    c = compare(cam, cam, 10.0, transform=camcal.Pose.from_rvec([0, 0, 0], [0.1, 0.0, 0.0]))
    assert c.rms > 1.0  # at 10 units a 0.1 sideways shift moves the points by ~5 px


# --- an independent reference: brute force with OpenCV and scipy -----------------------------
def _opencv_field(K, dist_a, dist_b, uv, rvec):
    """OpenCV's own undistortion (camera a) and projection (camera b), rotation ``rvec``."""
    crit = (cv2.TERM_CRITERIA_COUNT | cv2.TERM_CRITERIA_EPS, 2000, 1e-14)
    xy = cv2.undistortPoints(uv.reshape(-1, 1, 2), K, dist_a, criteria=crit).reshape(-1, 2)
    X = np.c_[xy, np.ones(len(xy))]
    q, _ = cv2.projectPoints(X, np.asarray(rvec, float), np.zeros(3), K, dist_b)
    return q.reshape(-1, 2) - uv


def test_different_k1_matches_brute_force():
    """The fitted rotation and the field against a brute-force fit (scipy) of OpenCV's own
    undistortion and projection over the same fit pixels."""
    # OpenCV's projectPoints ignores the skew of K, camcal applies it: use a skew-free camera
    # so that the two compute the same thing term by term.
    p = np.array(camcal.models.get("opencv5").example)
    p[4] = 0.0
    a = camcal.Camera("opencv5", params=p.copy(), image_size=SIZE)
    p[5] += 0.02
    b = a.with_params(p.copy())
    c = compare(a, b)
    assert c.rms > 0.3  # a real difference, not a vanishing one

    uv = c.pixels[c.fit_mask]
    sol = least_squares(
        lambda r: _opencv_field(a.K, a.dist, b.dist, uv, r).ravel(),
        np.zeros(3), xtol=1e-15, ftol=1e-15, gtol=1e-15,
    )
    np.testing.assert_allclose(c.b_from_a.rvec, sol.x, atol=1e-9)
    ref = _opencv_field(a.K, a.dist, b.dist, c.pixels.reshape(-1, 2), sol.x)
    ref_mag = np.hypot(*ref.T).reshape(c.valid.shape)
    np.testing.assert_allclose(c.magnitude, ref_mag, atol=1e-6)
    assert c.rms == pytest.approx(np.sqrt(np.mean(ref_mag[c.central] ** 2)), abs=1e-6)
    assert c.max == pytest.approx(ref_mag[c.central].max(), abs=1e-6)
    # the brute-force optimum is a minimum: a perturbed rotation is worse
    worse = _opencv_field(a.K, a.dist, b.dist, uv, sol.x + [2e-5, 0, 0])
    assert np.sum(worse**2) > np.sum(sol.fun**2)


def test_fit_reduces_the_identity_difference():
    a = example_camera("opencv5")
    p = np.array(a.params)
    p[2] += 3.0  # principal point moved by 3 px: mostly a rotation
    b = a.with_params(p)
    raw = compare(a, b, transform="identity")
    fitted = compare(a, b)
    assert raw.rms == pytest.approx(3.0, rel=0.05)
    assert fitted.rms < 0.2 * raw.rms
    assert np.degrees(fitted.rotation_angle) == pytest.approx(np.degrees(3.0 / 520.0), rel=0.1)


def test_identity_transform_is_the_plain_difference():
    a = example_camera("opencv5")
    b = example_camera("opencv8")
    c = compare(a, b, transform="identity")
    direct = b.project(a.unproject(c.pixels)) - c.pixels
    np.testing.assert_allclose(c.diff, direct, atol=1e-12)
    assert c.transform == "identity" and not c.fit_mask.any()


# --- the field, its evaluation and its statistics --------------------------------------------
def test_at_matches_the_grid_and_custom_pixels():
    a = example_camera("opencv5")
    b = example_camera("opencv4")
    c = compare(a, b, 5.0)
    np.testing.assert_allclose(c.at(c.pixels), c.diff, atol=1e-12)
    pts = np.array([[10.0, 20.0], [320.0, 240.0], [600.5, 400.25]])
    own = compare(a, b, 5.0, pixels=pts, transform=c.b_from_a)
    np.testing.assert_allclose(c.at(pts), own.diff, atol=1e-12)
    assert c.at(pts).shape == (3, 2)
    # another distance with the same transform
    far = c.at(pts, distance=None)
    assert not np.allclose(far, c.at(pts))


def test_statistics_over_the_central_region():
    a = example_camera("opencv5")
    b = example_camera("opencv4")
    c = compare(a, b)
    mag = np.hypot(*(c.diff.reshape(-1, 2)).T).reshape(c.valid.shape)
    central = central_mask(c.pixels, SIZE, 0.8)
    np.testing.assert_array_equal(c.central, central & c.valid)
    assert c.rms == pytest.approx(np.sqrt(np.mean(mag[central] ** 2)), rel=1e-12)
    assert c.max == pytest.approx(mag[central].max(), rel=1e-12)
    assert c.max_all == pytest.approx(mag.max(), rel=1e-12)
    assert c.max_all >= c.max
    # The central box: 10 % margins.
    u, v = c.pixels[..., 0], c.pixels[..., 1]
    inside = (np.abs(u - 319.5) <= 256.0) & (np.abs(v - 239.5) <= 192.0)
    np.testing.assert_array_equal(central, inside)
    d = c.to_dict()
    assert d["rms"] == pytest.approx(c.rms) and d["translation"] is None
    assert d["model_a"] == "opencv5" and d["model_b"] == "opencv4"


def test_fit_region_choices():
    a = example_camera("opencv5")
    p = np.array(a.params)
    p[5] += 0.03
    b = a.with_params(p)
    central = compare(a, b)
    everywhere = compare(a, b, fit_region="all")
    assert everywhere.fit_mask.sum() > central.fit_mask.sum()
    # each fit is best on its own region
    assert central.rms <= everywhere.rms + 1e-12
    assert everywhere.rms_all <= central.rms_all + 1e-12
    disc = np.hypot(central.pixels[..., 0] - 319.5, central.pixels[..., 1] - 239.5) < 80
    small = compare(a, b, fit_region=disc)
    np.testing.assert_array_equal(small.fit_mask, disc)
    assert small.fit_rms < central.fit_rms


def test_sigma_weights_and_normalises():
    a = example_camera("opencv5")
    b = example_camera("opencv4")
    plain = compare(a, b)
    same = compare(a, b, sigma=0.5)
    np.testing.assert_allclose(same.b_from_a.R, plain.b_from_a.R, atol=1e-12)
    np.testing.assert_allclose(same.normalized, plain.magnitude / 0.5, rtol=1e-9)
    assert same.rms_normalized == pytest.approx(plain.rms / 0.5, rel=1e-9)
    # a sigma that is huge outside a disc is (nearly) a fit on the disc
    r = np.hypot(plain.pixels[..., 0] - 319.5, plain.pixels[..., 1] - 239.5)
    disc = r < 100
    sigma = np.where(disc, 1.0, 1e6)
    weighted = compare(a, b, sigma=sigma)
    on_disc = compare(a, b, fit_region=disc)
    np.testing.assert_allclose(weighted.b_from_a.rvec, on_disc.b_from_a.rvec, atol=1e-9)
    assert plain.normalized is None and plain.rms_normalized is None
    d = weighted.to_dict()
    assert "rms_normalized" in d


def test_different_models_and_fisheye_beyond_90_degrees():
    fe = example_camera("fisheye")
    rays = fe.unproject(image_grid(SIZE))
    assert (rays[..., 2] < 0).any(), "the example fisheye sees beyond 90 degrees"
    p = np.array(fe.params)
    p[5] += 0.01
    fe2 = fe.with_params(p)
    c = compare(fe, fe2)
    behind = rays[..., 2] < 0
    assert c.valid[behind].all() and np.isfinite(c.diff[behind]).all()
    assert c.max_all > 0.5
    # a perspective camera cannot see behind itself: those pixels are invalid, not wrong
    persp = camcal.Camera("opencv5", params=[190, 189, 321.3, 238.7, 0, 0, 0, 0, 0, 0],
                          image_size=SIZE)
    c = compare(fe, persp)
    assert np.degrees(c.rotation_angle) < 5.0
    well_behind = rays[..., 2] < -0.1
    assert well_behind.any()
    assert not c.valid[well_behind].any()
    assert np.isnan(c.diff[well_behind]).all()
    assert np.isfinite(c.rms)


def test_rescale_same_sensor_other_resolution():
    a = example_camera("opencv5")
    p = np.array(a.params)
    half = camcal.Camera(
        "opencv5",
        params=[p[0] / 2, p[1] / 2, (p[2] + 0.5) / 2 - 0.5, (p[3] + 0.5) / 2 - 0.5, p[4] / 2,
                *p[5:]],
        image_size=(320, 240),
    )
    with pytest.raises(InputError, match="rescale=True"):
        compare(a, half)
    c = compare(a, half, rescale=True)
    assert c.max_all < 1e-9 and c.cam_b.image_size == SIZE
    crop = camcal.Camera("opencv5", params=p, image_size=(600, 480))
    with pytest.raises(InputError, match="crop"):
        compare(a, crop, rescale=True)


def test_one_image_size_missing_uses_the_other():
    a = example_camera("opencv5")
    b = camcal.Camera("opencv5", params=a.params)
    assert compare(a, b).max_all < 1e-9
    assert compare(b, a).pixels.shape == (40, 60, 2)
    with pytest.raises(InputError, match="image_size"):
        compare(b, b)
    c = compare(b, b, pixels=[[100.0, 100.0], [200.0, 150.0], [300.0, 120.0], [50.0, 300.0]])
    assert c.central.all() and c.max_all < 1e-9


@pytest.mark.parametrize(
    "kwargs, match",
    [
        (dict(distance=-1.0), "positive"),
        (dict(distance="far"), "distance"),
        (dict(distance=[]), "non-empty"),
        (dict(fit_region="edges"), "fit_region"),
        (dict(fit_region=np.ones((3, 3), bool)), "shape"),
        (dict(transform="rigid"), "transform"),
        (dict(sigma=-1.0), "positive"),
        (dict(sigma=np.ones(7)), "sigma"),
        (dict(central=1.5), "central"),
        (dict(pixels=np.ones((4, 3))), r"\(\.\.\., 2\)"),
    ],
)
def test_bad_input(kwargs, match):
    cam = example_camera("opencv5")
    with pytest.raises(InputError, match=match):
        compare(cam, cam, **kwargs)


def test_not_a_camera():
    with pytest.raises(InputError, match="camcal.Camera"):
        compare(example_camera("opencv5"), "b.yaml")


def test_too_few_pixels_is_degenerate():
    cam = example_camera("opencv5")
    one = np.zeros((40, 60), dtype=bool)
    one[20, 30] = True
    with pytest.raises(DegenerateError, match="pixels"):
        compare(cam, cam, fit_region=one)
