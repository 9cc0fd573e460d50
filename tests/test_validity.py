"""camcal.validity: where a lens model is monotonic and invertible.

References: the analytic folds of the radial polynomial ``r (1 + k1 r^2 + k2 r^4)`` (its
derivative ``1 + 3 k1 r^2 + 5 k2 r^4`` vanishes) and of the Kannala-Brandt fisheye
(``d theta_d / d theta`` vanishes), the pinhole (valid everywhere), and, for every registered
model, brute-force pointwise checks on either side of the boundary found.
"""

from __future__ import annotations

import numpy as np
import pytest

import camcal
from camcal.errors import InputError
from camcal.grid import image_grid
from camcal.validity import (
    ValidRegion,
    _forward,
    _local_tests,
    valid_pixels,
    valid_region,
    validity_warning,
)

SIZE = (640, 480)
MODELS = camcal.models.names()


def smallest_positive_root(coeffs_high_first) -> float:
    r = np.roots(coeffs_high_first)
    r = r[(np.abs(r.imag) < 1e-12) & (r.real > 0)].real
    return float(r.min())


def opencv_fold(k1: float, k2: float) -> tuple[float, float]:
    """Ideal radius of the fold of ``r (1 + k1 r^2 + k2 r^4)`` and its distorted radius."""
    u = smallest_positive_root([5 * k2, 3 * k1, 1.0])  # in u = r^2
    r = np.sqrt(u)
    return r, r * (1 + k1 * u + k2 * u * u)


def folding_opencv5(k1=-0.5, k2=0.05, f=500.0) -> camcal.Camera:
    return camcal.Camera("opencv5", params=[f, f, 320, 240, 0, k1, k2, 0, 0, 0], image_size=SIZE)


# --- the analytic cases ----------------------------------------------------------------------
def test_pinhole_covers_everything():
    cam = camcal.Camera("pinhole", params=[500, 500, 320, 240, 0], image_size=SIZE)
    r = valid_region(cam)
    assert isinstance(r, ValidRegion)
    assert r.mask.shape == (40, 60) and r.mask.all()
    assert r.fraction == 1.0 and r.covers_image
    assert r.radius == np.inf and np.isinf(r.boundary).all()
    assert validity_warning(r) is None
    # the outline is the image's edge
    assert r.polygon.shape == (4, 2)
    u, v = r.polygon.T
    on_u = np.isclose(u, -0.5) | np.isclose(u, 639.5)
    assert (on_u | np.isclose(v, -0.5) | np.isclose(v, 479.5)).all()


@pytest.mark.parametrize(
    "k1, k2, f", [(-0.5, 0.05, 500.0), (-0.4, 0.02, 450.0), (-0.6, 0.1, 520.0)]
)
def test_opencv5_fold_inside_the_image(k1, k2, f):
    cam = folding_opencv5(k1, k2, f)
    r_f, rd_f = opencv_fold(k1, k2)
    fold_px = f * rd_f
    assert fold_px < np.hypot(320, 240), "the fold must lie inside the image for this test"
    reg = valid_region(cam)
    assert reg.radius == pytest.approx(fold_px, abs=1e-6)
    np.testing.assert_allclose(reg.boundary, fold_px, atol=1e-6)
    assert not reg.covers_image and reg.fraction < 1.0
    # The mask against the analytic rule: a grid pixel is valid iff its radius is inside.
    rho = np.hypot(reg.pixels[..., 0] - 320, reg.pixels[..., 1] - 240)
    clear = np.abs(rho - fold_px) > 1e-3
    np.testing.assert_array_equal(reg.mask[clear], (rho < fold_px)[clear])
    # The ray at the edge is at the ideal radius of the fold (the radial derivative's zero).
    edge = np.array([[320 + reg.boundary[0] * np.cos(reg.azimuths[0]) * (1 - 1e-12),
                      240 + reg.boundary[0] * np.sin(reg.azimuths[0]) * (1 - 1e-12)]])
    ray = cam.unproject(edge)
    assert np.hypot(*ray[0, :2]) / ray[0, 2] == pytest.approx(r_f, abs=1e-4)
    text = validity_warning(reg)
    assert text is not None and "opencv5" in text and f"{fold_px:.1f} px" in text
    assert f"{100 * reg.fraction:.1f} %" in text


def test_fraction_is_the_area_of_the_disc_inside_the_image():
    cam = folding_opencv5()
    reg = valid_region(cam)
    # reference: a fine raster of the image, inside the fold circle or not
    u = np.linspace(-0.5, 639.5, 2001)
    v = np.linspace(-0.5, 479.5, 1501)
    rho = np.hypot(u[None, :] - 320, v[:, None] - 240)
    assert reg.fraction == pytest.approx(np.mean(rho < reg.radius), abs=2e-3)
    # the outline: on the fold circle or on the image's edge, never outside the image
    pu, pv = reg.polygon.T
    on_circle = np.isclose(np.hypot(pu - 320, pv - 240), reg.radius, atol=1e-6)
    on_edge = np.isclose(pu, -0.5) | np.isclose(pu, 639.5) | np.isclose(pv, -0.5)
    on_edge |= np.isclose(pv, 479.5)
    assert (on_circle | on_edge).all() and on_circle.sum() > 100


def test_principal_point_outside_the_image():
    cam = camcal.Camera("opencv5", params=[500, 500, 900, -100, 0, -0.3, 0.1, 0, 0, 0],
                        image_size=SIZE)
    reg = valid_region(cam)
    assert reg.covers_image and reg.fraction == pytest.approx(1.0, abs=1e-12)
    assert reg.polygon.min(axis=0) == pytest.approx([-0.5, -0.5])
    assert reg.polygon.max(axis=0) == pytest.approx([639.5, 479.5])


def test_fold_radius_with_unequal_focal_lengths():
    k1, k2 = -0.5, 0.05
    cam = camcal.Camera("opencv5", params=[540, 480, 320, 240, 0, k1, k2, 0, 0, 0],
                        image_size=SIZE)
    _, rd_f = opencv_fold(k1, k2)
    reg = valid_region(cam)
    # an ellipse of half-axes fx rd_f, fy rd_f: the closest point is straight up or down
    assert reg.radius == pytest.approx(480 * rd_f, abs=1e-6)
    phi = reg.azimuths
    ellipse = 1.0 / np.hypot(np.cos(phi) / (540 * rd_f), np.sin(phi) / (480 * rd_f))
    np.testing.assert_allclose(reg.boundary, ellipse, atol=1e-6)


def test_fisheye_valid_to_its_fold():
    k1 = -0.1
    cam = camcal.Camera("fisheye", params=[190, 190, 320, 240, 0, k1, 0, 0, 0], image_size=SIZE)
    theta_max = np.sqrt(-1.0 / (3 * k1))  # d/dtheta theta (1 + k1 theta^2) = 0
    assert theta_max > np.pi / 2, "the fold lies beyond 90 degrees"
    fold_px = 190 * theta_max * (1 + k1 * theta_max**2)
    reg = valid_region(cam)
    assert reg.radius == pytest.approx(fold_px, abs=1e-6)
    np.testing.assert_allclose(reg.boundary, fold_px, atol=1e-6)
    assert not reg.covers_image
    rho = np.hypot(reg.pixels[..., 0] - 320, reg.pixels[..., 1] - 240)
    clear = np.abs(rho - fold_px) > 1e-3
    np.testing.assert_array_equal(reg.mask[clear], (rho < fold_px)[clear])


def test_tangential_distortion_refines_the_smallest_radius():
    cam = camcal.Camera("opencv5", params=[500, 500, 320, 240, 0, -0.4, 0.02, 0.003, 0.001, 0],
                        image_size=SIZE)
    reg = valid_region(cam)
    assert reg.radius <= reg.boundary.min()
    # a brute-force scan of 2001 azimuths around the smallest sample
    j = int(np.argmin(reg.boundary))
    fine = reg.azimuths[j] + np.linspace(-np.radians(1), np.radians(1), 2001)
    dense = valid_region(cam, n_azimuths=8)  # only to reach the helper's settings
    from camcal.validity import _boundary

    b = _boundary(cam, dense.principal_point, fine, dense.search_radius, 1e-6)
    assert reg.radius == pytest.approx(b.min(), abs=1e-6)


def test_local_tests_match_the_analytic_derivative():
    """Tests 3 and 4 on rays on both sides of the fold, against the sign of the polynomial's
    derivative ``1 + 3 k1 r^2 + 5 k2 r^4``."""
    k1, k2 = -0.5, 0.05
    cam = folding_opencv5(k1, k2)
    r = np.linspace(0.05, 1.3, 200)
    phi = np.linspace(0, 2 * np.pi, 200)
    rays = np.stack([r * np.cos(phi), r * np.sin(phi), np.ones_like(r)], axis=1)
    rays /= np.linalg.norm(rays, axis=1, keepdims=True)
    det, radial = _local_tests(rays, _forward(cam, rays))
    deriv = 1 + 3 * k1 * r**2 + 5 * k2 * r**4
    clear = np.abs(deriv) > 1e-6
    np.testing.assert_array_equal((radial > 0)[clear], (deriv > 0)[clear])
    np.testing.assert_array_equal((det > 0)[clear], (deriv > 0)[clear])
    assert (deriv < 0).any() and (deriv > 0).any()


# --- every registered model ------------------------------------------------------------------
@pytest.mark.parametrize("name", MODELS)
def test_example_lens_covers_the_image(name):
    """The contract: every model's example lens is invertible over the whole 640x480 image."""
    cam = camcal.Camera(name, params=camcal.models.get(name).example, image_size=SIZE)
    reg = valid_region(cam)
    assert reg.covers_image and reg.fraction == 1.0
    assert all(n == 0 for n in reg.reasons.values())
    assert validity_warning(cam) is None
    assert reg.contains(image_grid(SIZE, (7, 5))).all()


@pytest.mark.parametrize("name", MODELS)
def test_wide_view_boundary_is_where_the_tests_change(name):
    """With a quarter of the example's focal length the image sees far wider: wherever a
    boundary is found, the pointwise tests hold everywhere inside it and fail within 1e-6 px
    beyond it (the first failure; near some models' edges the round trip flickers about its
    1e-6 px tolerance, so the pixels after the first failure may pass again)."""
    p = np.array(camcal.models.get(name).example)
    p[:2] /= 4.0
    p[4] /= 4.0
    cam = camcal.Camera(name, params=p, image_size=SIZE)
    reg = valid_region(cam, n_azimuths=72)
    fin = np.isfinite(reg.boundary) & (reg.boundary > 0)
    pp = reg.principal_point
    if fin.any():
        b, phi = reg.boundary[fin], reg.azimuths[fin]
        d = np.stack([np.cos(phi), np.sin(phi)], axis=1)
        t = np.r_[np.linspace(0.0, 1.0, 40) ** 0.5, 1.0]  # denser towards the edge
        rho = np.minimum(t[None, :] * b[:, None], b[:, None] - 1e-4)
        inside = pp + rho[..., None] * d[:, None, :]
        assert valid_pixels(cam, inside).all()
        beyond = pp + (b[:, None] + np.array([1e-9, 1e-8, 1e-7, 1e-6]))[..., None] * d[:, None]
        assert (~valid_pixels(cam, beyond)).any(axis=1).all()
        assert reg.radius <= b.min() + 1e-9
    # grid mask = pointwise tests, except pixels cut off beyond a fold
    pointwise = valid_pixels(cam, reg.pixels)
    assert not (reg.mask & ~pointwise).any()
    assert np.count_nonzero(pointwise & ~reg.mask) == reg.reasons["beyond_fold"]
    # the area fraction and the grid's fraction agree to the grid's resolution
    assert reg.fraction == pytest.approx(reg.mask.mean(), abs=0.03)
    # the outline stays in the image
    u, v = reg.polygon.T
    assert (u >= -0.5 - 1e-9).all() and (u <= 639.5 + 1e-9).all()
    assert (v >= -0.5 - 1e-9).all() and (v <= 479.5 + 1e-9).all()
    assert reg.covers_image == (validity_warning(reg) is None)


def test_contains_agrees_with_the_mask():
    reg = valid_region(folding_opencv5())
    np.testing.assert_array_equal(reg.contains(reg.pixels), reg.mask)
    assert reg.contains([320.0, 240.0])
    assert not reg.contains([[0.0, 0.0]])[0]


def test_to_dict():
    reg = valid_region(folding_opencv5())
    d = reg.to_dict()
    assert d["radius_px"] == pytest.approx(reg.radius, abs=1e-3)
    assert d["covers_image"] is False and d["image_size"] == [640, 480]
    assert len(d["polygon"]) == len(reg.polygon) > 100
    full = valid_region(camcal.Camera("pinhole", params=[500, 500, 320, 240, 0], image_size=SIZE))
    assert full.to_dict()["radius_px"] is None


def test_image_size_argument_and_errors():
    cam = camcal.Camera("pinhole", params=[500, 500, 320, 240, 0])
    with pytest.raises(InputError, match="image_size"):
        valid_region(cam)
    assert valid_region(cam, image_size=(100, 80)).image_size == (100, 80)
    with pytest.raises(InputError, match="camcal.Camera"):
        valid_region("cam.yaml")
    with pytest.raises(InputError, match="n_azimuths"):
        valid_region(cam, image_size=SIZE, n_azimuths=3)
    with pytest.raises(InputError, match="tol"):
        valid_region(cam, image_size=SIZE, tol=0)
    with pytest.raises(InputError, match="ValidRegion"):
        validity_warning(42)


def test_rational_fit_whose_meridians_have_no_fold_angle():
    """A fitted opencv8 camera (from a rig calibration) on which some meridians have no fold
    angle: the outline is traced without projecting NaN rays."""
    cam = camcal.Camera("opencv8", params=[900.321761, 900.47735, 640.977795, 480.186116, 0.0,
                                           0.238264, -2.188332, 0.000514, 0.000246, 0.0,
                                           0.54258, -2.204142, -0.545531],
                        image_size=(1280, 960))
    reg = valid_region(cam)
    assert 0.5 < reg.fraction < 1.0
    assert not reg.covers_image


def test_coarse_precision_outline_matches_the_precise_one():
    # a lean model folding inside the image: the outline a calibration summary stores
    cam = camcal.Camera("opencv5", K=[[1000, 0, 640], [0, 1000, 480], [0, 0, 1]],
                        dist=[0.2, -0.8, 0.001, 0.0005, 0.1], image_size=(1280, 960))
    fine = valid_region(cam)
    coarse = valid_region(cam, n_azimuths=180, precision=0.05)
    assert not fine.covers_image and not coarse.covers_image
    assert abs(coarse.radius - fine.radius) <= 0.1
    assert abs(coarse.fraction - fine.fraction) <= 1e-3
    # the coarse boundary lies inside the fine one, by at most the bracket it stopped at
    fine_at = np.interp(coarse.azimuths, fine.azimuths, fine.boundary, period=2 * np.pi)
    ok = np.isfinite(coarse.boundary) & np.isfinite(fine_at)
    assert np.all(coarse.boundary[ok] <= fine_at[ok] + 1e-6)
    assert np.all(coarse.boundary[ok] >= fine_at[ok] - 0.5)
    with pytest.raises(InputError, match="precision"):
        valid_region(cam, precision=0.0)


@pytest.mark.parametrize("name", MODELS)
def test_local_tests_from_the_kernel_match_the_pixel_jacobians(name):
    """Tests 3 and 4 from the lens kernel's d m / d p equal the same derivatives taken from
    Camera.project_jacobians (d uv / d p, brought back to normalised coordinates by K^-1)."""
    cam = camcal.Camera(name, params=camcal.models.get(name).example, image_size=SIZE)
    rays = cam.unproject(image_grid(SIZE, (9, 7)).reshape(-1, 2))
    rays = rays[np.isfinite(rays).all(axis=1)]
    det, radial = _local_tests(rays, _forward(cam, rays))
    pj = cam.project_jacobians(rays)
    fx, fy, cx, cy, skew = cam.params[:5]
    K2inv = np.linalg.inv(np.array([[fx, skew], [0.0, fy]]))
    rho = np.hypot(rays[:, 0], rays[:, 1])
    theta, phi = np.arctan2(rho, rays[:, 2]), np.arctan2(rays[:, 1], rays[:, 0])
    e_t = np.stack([np.cos(theta) * np.cos(phi), np.cos(theta) * np.sin(phi), -np.sin(theta)], 1)
    e_p = np.stack([-np.sin(phi), np.cos(phi), np.zeros_like(phi)], 1)
    dm_t = np.einsum("ij,njk,nk->ni", K2inv, pj.d_points, e_t)
    dm_p = np.einsum("ij,njk,nk->ni", K2inv, pj.d_points, e_p)
    m = (pj.uv - [cx, cy]) @ K2inv.T
    r = np.linalg.norm(m, axis=1)
    far = r > 1e-9
    want_det = dm_t[:, 0] * dm_p[:, 1] - dm_t[:, 1] * dm_p[:, 0]
    want_radial = np.sum(m[far] / r[far, None] * dm_t[far], axis=1)
    np.testing.assert_allclose(det, want_det, rtol=1e-9, atol=1e-12)
    np.testing.assert_allclose(radial[far], want_radial, rtol=1e-9, atol=1e-12)
