"""The splined model on its own (no mrcal needed): names and configuration, the knot layout,
the B-spline's defining properties, Jacobians (dense and sparse), unprojection and its flags,
seeding, mrcal's regularisation, and undistortion and rectification of a splined camera.

The comparison with mrcal itself is in ``tests/test_splined_mrcal.py``.
"""

from __future__ import annotations

import math

import numpy as np
import pytest

import camcal
from camcal import models
from camcal.errors import InputError
from camcal.models import splined as sp
from camcal.synth.lenses import bumped_lens
from camcal.undistort import new_camera_matrix, undistort_maps, undistort_points

pytestmark = pytest.mark.filterwarnings("error")

SIZE = (640, 480)
CONFIGS = [(3, 16, 12, 120), (2, 16, 12, 120), (3, 9, 7, 200), (2, 7, 6, 200)]
ids = ["o{}_{}x{}_fov{}".format(*c) for c in CONFIGS]


def example_camera(lens) -> camcal.Camera:
    return camcal.Camera(lens, params=lens.example, image_size=SIZE)


def random_knots(lens, rng, sigma=0.05) -> np.ndarray:
    return rng.normal(0.0, sigma, lens.n_dist)


def rays_at(u: np.ndarray) -> np.ndarray:
    """Unit rays whose stereographic coordinates are ``u (..., 2)``."""
    v = np.concatenate([u, 1.0 - 0.25 * (u * u).sum(-1, keepdims=True)], axis=-1)
    return v / np.linalg.norm(v, axis=-1, keepdims=True)


def grid_u(lens, n: int, rng, beyond: float = 1.0) -> np.ndarray:
    ex, ey = lens.knot_extent()
    return rng.uniform(-1, 1, size=(n, 2)) * beyond * np.array([ex, ey])


# --- names and configuration -------------------------------------------------------------------
def test_default_configuration_is_registered_and_configured_names_parse():
    default = "splined:order=3:nx=16:ny=12:fov=120"
    assert default in models.names()
    lens = models.get(default)
    assert models.get("SPLINED:fov=120:ny=12:nx=16:order=3") is lens
    assert sp.model() is lens and sp.model(3, 16, 12, 120) is lens
    other = models.get("splined:order=2:nx=30:ny=20:fov=170")
    assert other is sp.model(2, 30, 20, 170) and other.name == "splined:order=2:nx=30:ny=20:fov=170"
    assert other.name not in models.names()  # only the default is listed
    cam = camcal.Camera("splined:ny=20:nx=30:order=2:fov=170", params=other.example)
    assert cam.model == other.name and cam.lens is other
    assert lens.n_params == 5 + 2 * 16 * 12
    assert lens.n_dist == 384 and other.n_dist == 1200


@pytest.mark.parametrize(
    "name, match",
    [
        ("splined", "needs its configuration"),
        ("splined:order=3:nx=16:ny=12", "lacks fov"),
        ("splined:order=4:nx=16:ny=12:fov=120", "order 2 or 3"),
        ("splined:order=3:nx=3:ny=12:fov=120", "at least 4"),
        ("splined:order=3:nx=16:ny=12:fov=360", "1..359"),
        ("splined:order=3:nx=16:ny=12:fov=12.5", "whole number"),
        ("splined:order=3:nx=16:ny=12:fov=120:k=1", "unknown key 'k'"),
        ("splined:order=3:order=3:nx=16:ny=12:fov=120", "twice"),
    ],
)
def test_malformed_configuration_lists_the_keys(name, match):
    with pytest.raises(InputError, match=match) as err:
        models.get(name)
    if "twice" not in match:
        for key in ("order", "nx", "ny", "fov"):
            assert key in str(err.value)


def test_unknown_model_names_the_configured_family():
    with pytest.raises(InputError, match=r"splined:KEY=VALUE"):
        models.get("spline")


def test_parameter_order_is_mrcals():
    """Core, then for each knot row iy and column ix: delta_u_x, delta_u_y."""
    lens = sp.model(3, 5, 4, 90)
    names = lens.param_names
    assert names[:5] == ("fx", "fy", "cx", "cy", "skew")
    assert names[5:9] == ("dux_0_0", "duy_0_0", "dux_0_1", "duy_0_1")
    assert names[5 + 2 * (2 * 5 + 3)] == "dux_2_3" and names[5 + 2 * (2 * 5 + 3) + 1] == "duy_2_3"
    assert lens.groups["spline"] == names[5:]
    assert lens.groups["spline_x"] == names[5::2] and lens.groups["spline_y"] == names[6::2]
    # and the knot Jacobian agrees: knot (iy, ix) moves the point through its own coefficient
    X = rays_at(np.array([[0.3, -0.2]]))
    d = np.zeros(lens.n_dist)
    sparse = lens.project_sparse(X, d)
    k = sparse.knots[0, np.argmax(sparse.weights[0])]
    iy, ix = divmod(int(k), lens.nx)
    d[names.index(f"dux_{iy}_{ix}") - 5] = 1e-3
    assert lens.project(X, d)[0][0, 0] > lens.project(X, np.zeros(lens.n_dist))[0][0, 0]


# --- the knot layout and the spline's properties -----------------------------------------------
@pytest.mark.parametrize("config", CONFIGS, ids=ids)
def test_knot_layout_spans_the_field_of_view(config):
    """The spline's own patches end exactly at fov / 2 off the axis across; knots are evenly
    spaced, the same in x and y, centred on the axis."""
    order, nx, ny, fov = config
    lens = sp.model(*config)
    ux, uy = lens.knots()
    u_edge = 2 * math.tan(math.radians(fov) / 4)
    step = ux[1] - ux[0]
    np.testing.assert_allclose(np.diff(ux), step, rtol=1e-12)
    np.testing.assert_allclose(np.diff(uy), step, rtol=1e-12)
    np.testing.assert_allclose(ux + ux[::-1], 0, atol=1e-15)
    if order == 3:
        # a cubic segment lies between knots: the covered interval ends at the 2nd/2nd-last knot
        np.testing.assert_allclose([ux[1], ux[-2]], [-u_edge, u_edge], rtol=1e-14)
    else:
        # a quadratic patch is centred on a knot: it ends half a spacing past the 2nd knot
        np.testing.assert_allclose([ux[1] - step / 2, ux[-2] + step / 2], [-u_edge, u_edge],
                                   rtol=1e-14)
    assert lens.spline_domain()[0] == pytest.approx(u_edge, rel=1e-14)


@pytest.mark.parametrize("config", CONFIGS, ids=ids)
def test_zero_knots_are_the_stereographic_projection(config):
    lens = sp.model(*config)
    rng = np.random.default_rng(0)
    th = rng.uniform(0, math.radians(min(170, config[3] / 2)), 500)
    az = rng.uniform(-math.pi, math.pi, 500)
    X = np.stack([np.sin(th) * np.cos(az), np.sin(th) * np.sin(az), np.cos(th)], -1)
    X *= rng.uniform(0.1, 10, (500, 1))
    m, valid = lens.project(X, np.zeros(lens.n_dist))
    assert valid.all()
    r = 2 * np.tan(th / 2)
    np.testing.assert_allclose(m, np.stack([r * np.cos(az), r * np.sin(az)], -1), atol=1e-13)


@pytest.mark.parametrize("config", CONFIGS, ids=ids)
def test_partition_of_unity_sparse_equals_dense_and_locality(config):
    """B-spline weights sum to 1 (a constant knot field shifts every point by it, beyond the
    grid too); the sparse Jacobian is the dense one; a knot moves only the points whose patch
    holds it."""
    lens = sp.model(*config)
    rng = np.random.default_rng(1)
    X = rays_at(grid_u(lens, 400, rng, beyond=1.4))
    d = random_knots(lens, rng)
    s = lens.project_sparse(X, d)
    K = (lens.order + 1) ** 2
    assert s.knots.shape == (400, K) and s.weights.shape == (400, K)
    np.testing.assert_allclose(s.weights.sum(-1), 1.0, atol=1e-9)
    assert all(len(set(row)) == K for row in s.knots)
    shift = np.tile([0.01, -0.02], lens.nx * lens.ny)
    np.testing.assert_allclose(lens.project(X, d + shift)[0] - lens.project(X, d)[0],
                               np.broadcast_to([0.01, -0.02], (400, 2)), atol=1e-9)
    m, valid, J_p, J_d = lens.project(X, d, jacobian=True)
    np.testing.assert_array_equal(s.m, m)
    np.testing.assert_array_equal(s.J_p, J_p)
    dense = np.zeros((400, 2, lens.n_dist))
    rows = np.arange(400)[:, None]
    dense[rows, 0, 2 * s.knots] = s.weights
    dense[rows, 1, 2 * s.knots + 1] = s.weights
    np.testing.assert_array_equal(dense, J_d)
    # the solver's pixel blocks are the camera's parameter Jacobian, zero outside them
    params = np.concatenate([[300.0, 290.0, 320.0, 240.0, 0.7], d])
    J_cam = camcal.Camera(lens, params=params).project_jacobians(X).d_params
    cols, blocks = s.pixel_blocks(params)
    np.testing.assert_allclose(np.take_along_axis(J_cam, cols[:, None, :], axis=-1), blocks,
                               rtol=1e-14, atol=1e-12)
    rest = J_cam[..., 5:].copy()
    np.put_along_axis(rest, cols[:, None, :] - 5, 0.0, axis=-1)
    assert not rest.any()
    k = int(s.knots[0, 5])
    bump = np.zeros(lens.n_dist)
    bump[2 * k] = 0.1
    moved = np.abs(lens.project(X, d + bump)[0] - m).max(-1) > 0
    np.testing.assert_array_equal(moved, (s.knots == k).any(-1) & (np.abs(
        s.weights[np.arange(400), np.argmax(s.knots == k, axis=-1)]) > 0))


@pytest.mark.parametrize("config", CONFIGS, ids=ids)
def test_spline_is_continuous_across_patches_and_at_the_clamp(config):
    """Value and first derivative agree on both sides of every patch boundary (C1 for order 2,
    C2 for 3 includes it), inside the grid and where the edge patch is clamped."""
    lens = sp.model(*config)
    rng = np.random.default_rng(2)
    d = random_knots(lens, rng)
    ux, _ = lens.knots()
    step = ux[1] - ux[0]
    offset = 0.0 if lens.order == 3 else 0.5 * step  # quadratic patches end between knots
    xs = np.concatenate([ux[:-1] + offset, [ux[-1] + 3 * step, ux[0] - 3 * step]])
    eps = 1e-7
    for y in (0.0, 0.37 * step, 10 * step):
        yy = np.full_like(xs, y)
        vl, vr = (lens._delta(xs + s * eps, yy, d, True) for s in (-1, 1))
        slope = np.maximum(np.abs(vl[2][0]), np.abs(vr[2][0])) + np.maximum(
            np.abs(vl[2][2]), np.abs(vr[2][2]))
        for k in (0, 1):  # value: no jump beyond what the slope explains
            assert (np.abs(vr[k] - vl[k]) <= 2.5 * eps * slope + 1e-12).all()
        for a, b in zip(vl[2], vr[2], strict=True):  # first derivatives: no jump either
            assert np.abs(b - a).max() < 1e-4 * max(1.0, np.abs(a).max())


@pytest.mark.parametrize("config", CONFIGS, ids=ids)
def test_jacobians_match_central_differences_to_the_edge_and_behind(config):
    """Over the whole knot grid (behind the camera for the 200-degree configurations)."""
    lens = sp.model(*config)
    rng = np.random.default_rng(3)
    u = grid_u(lens, 30, rng)
    X = rays_at(u) * rng.uniform(0.5, 3, (30, 1))
    if config[3] > 180:
        assert (X[:, 2] < 0).any()
    d = random_knots(lens, rng)
    m, valid, J_p, J_d = lens.project(X, d, jacobian=True)
    assert valid.all()
    h = 1e-6
    for j in range(3):
        e = np.zeros(3)
        e[j] = h
        num = (lens.project(X + e, d)[0] - lens.project(X - e, d)[0]) / (2 * h)
        assert np.abs(num - J_p[..., j]).max() < 1e-6 * max(1.0, np.abs(J_p).max())
    # affine in the knots: a unit step is exact
    for j in rng.choice(lens.n_dist, 40, replace=False):
        e = np.zeros(lens.n_dist)
        e[j] = 1.0
        num = (lens.project(X, d + e)[0] - lens.project(X, d - e)[0]) / 2
        assert np.abs(num - J_d[..., j]).max() < 1e-12


# --- unprojection ------------------------------------------------------------------------------
@pytest.mark.parametrize("config", CONFIGS, ids=ids)
def test_unprojection_round_trips_over_the_grid(config):
    lens = sp.model(*config)
    rng = np.random.default_rng(4)
    d = random_knots(lens, rng, sigma=0.01)
    u = grid_u(lens, 2000, rng, beyond=0.999)
    rays = rays_at(u)
    m, _ = lens.project(rays, d)
    back, ok = lens.unproject(m, d)
    assert ok.all()
    np.testing.assert_allclose(back, rays, atol=1e-11)


def test_wrapped_outer_branch_and_outside_the_grid_are_flagged():
    """A strong barrel's edge patches fold the image back beyond the knots: pixels there are
    flagged (NaN), never given a ray on the far branch; rays outside the grid have no pixel's
    inverse either. The pixels before the fold still unproject."""
    lens = sp.model(3, 10, 8, 120)
    ux, uy = np.meshgrid(*lens.knots())
    r2 = ux * ux + uy * uy
    d = np.stack([-0.25 * r2 * ux, -0.25 * r2 * uy], -1).reshape(-1)
    far = rays_at(np.array([[2.2, 1.5], [-2.0, 1.9], [1.6, 0.0]]))  # beyond the grid
    m_far, valid = lens.project(far, d)
    assert valid.all()
    rays, ok = lens.unproject(m_far, d)
    assert np.isnan(rays[~ok]).all()
    # a pixel of a far ray is flagged, or has an inverse on the inner branch, inside the grid
    u_back = 2 * rays[ok, :2] / (1 + rays[ok, 2:])
    assert (np.abs(u_back) <= lens.knot_extent()).all()
    far_u = np.array([[2.2, 1.5], [-2.0, 1.9], [1.6, 0.0]])[ok]
    assert (np.linalg.norm(u_back - far_u, axis=-1) > 0.1).all()
    rng = np.random.default_rng(5)
    m = rng.uniform(-4, 4, size=(3000, 2))
    rays, ok = lens.unproject(m, d)
    assert ok.any() and not ok.all()
    back, _ = lens.project(rays[ok], d)
    np.testing.assert_allclose(back, m[ok], atol=1e-9)
    u = 2 * rays[ok, :2] / (1 + rays[ok, 2:])
    ex, ey = lens.knot_extent()
    assert (np.abs(u[:, 0]) <= ex).all() and (np.abs(u[:, 1]) <= ey).all()
    # the image of the meridian through each accepted ray grows all the way out
    t = np.linspace(0.02, 1, 50)[:, None, None]
    mm = lens.project(rays_at(t * u[None]), d)[0]
    assert (np.diff(np.hypot(mm[..., 0], mm[..., 1]), axis=0) > 0).all()


# --- seeding -----------------------------------------------------------------------------------
def test_fit_knots_recovers_a_spline_and_initial_dist_is_equidistant():
    lens = sp.model(3, 12, 9, 140)
    rng = np.random.default_rng(6)
    d = random_knots(lens, rng)
    u = grid_u(lens, 6000, rng, beyond=1.0)
    m, _ = lens.project(rays_at(u), d)
    np.testing.assert_allclose(lens.fit_knots(u, m), d, atol=1e-6)
    d0 = lens.initial_dist(math.radians(65))
    th = np.radians(np.linspace(0, 65, 30))
    m, _ = lens.project(np.stack([np.sin(th), 0 * th, np.cos(th)], -1), d0)
    assert np.abs(m[:, 0] - th).max() < 2e-3  # |m| = theta, up to the spline's flexibility


# --- regularisation ----------------------------------------------------------------------------
def test_regularization_terms_directions_and_scales():
    lens = sp.model(3, 9, 7, 120)  # odd: a centre knot
    n_meas = 2 * 30 * 70
    ux, uy = np.meshgrid(*lens.knots())
    r = np.hypot(ux, uy)
    with np.errstate(invalid="ignore", divide="ignore"):
        ex, ey = np.where(r > 0, ux / r, 1.0), np.where(r > 0, uy / r, 0.0)
    core = [300.0, 300.0, 319.5, 239.5, 0.0]
    radial = np.concatenate([core, (0.2 * np.stack([ex, ey], -1)).reshape(-1)])
    reg = lens.regularization(radial, SIZE, n_meas)
    assert reg.residuals.size == 2 * 9 * 7 + 2
    res = reg.residuals[:-2].reshape(-1, 2)
    np.testing.assert_allclose(res[:, 1], 0, atol=1e-15)  # no tangential part
    # mrcal's scale: knot values of 0.2 on every term would cost 0.5 % / 2 of N px^2; radially
    # only, half that
    np.testing.assert_allclose((res[:, 0] ** 2).sum(), n_meas * 0.005 / 2 / 2, rtol=1e-12)
    np.testing.assert_allclose(reg.residuals[-2:], 0, atol=1e-15)  # centred principal point
    tangential = np.concatenate([core, (0.2 * np.stack([-ey, ex], -1)).reshape(-1)])
    res = lens.regularization(tangential, SIZE, n_meas).residuals[:-2].reshape(-1, 2)
    centre = (r == 0).reshape(-1)
    assert centre.sum() == 1
    np.testing.assert_allclose(res[~centre, 0], 0, atol=1e-15)
    np.testing.assert_allclose(np.abs(res[~centre, 1]), 10 * 0.2 * reg.scale_knots, rtol=1e-12)
    np.testing.assert_allclose(np.abs(res[centre, 1]), 0.2 * reg.scale_knots, rtol=1e-12)
    # the principal point 500 px off in x and y costs 0.5 % / 2 of N
    off = np.array(radial)
    off[2:4] += 500
    reg = lens.regularization(off, SIZE, n_meas)
    np.testing.assert_allclose((reg.residuals[-2:] ** 2).sum(), n_meas * 0.005 / 2, rtol=1e-12)


def test_regularization_is_linear_with_its_jacobian_and_obeys_the_free_flags():
    lens = sp.model(2, 8, 6, 100)
    rng = np.random.default_rng(7)
    p = np.concatenate([[300, 301, 330, 250, 0.0], random_knots(lens, rng)])
    reg = lens.regularization(p, SIZE, 5000)
    J = reg.jacobian(lens.n_params)
    q = p + rng.normal(0, 0.1, p.size)
    np.testing.assert_allclose(lens.regularization(q, SIZE, 5000).residuals - reg.residuals,
                               J @ (q - p), atol=1e-13)
    assert not J[:, [0, 1, 4]].any()  # fx, fy and skew are not regularised
    only_core = lens.regularization(p, SIZE, 5000, free_knots=False)
    assert only_core.residuals.size == 2 and only_core.scale_knots == 0
    only_knots = lens.regularization(p, SIZE, 5000, free_core=False)
    assert only_knots.residuals.size == lens.n_dist and only_knots.scale_centre == 0
    assert lens.regularization(p, SIZE, 5000, free_core=False, free_knots=False).residuals.size == 0
    # two cameras share the budget: each camera's terms shrink by sqrt(2)
    two = lens.regularization(p, SIZE, 5000, n_cameras=2)
    np.testing.assert_allclose(two.residuals * math.sqrt(2), reg.residuals, rtol=1e-12)
    with pytest.raises(InputError, match="parameters"):
        lens.regularization(p[:-1], SIZE, 5000)
    with pytest.raises(InputError, match="positive"):
        lens.regularization(p, SIZE, 0)
    assert models.get("opencv5").regularization(np.zeros(10), SIZE, 100) is None


# --- a splined camera through undistortion and rectification -----------------------------------
def test_undistortion_of_a_splined_camera():
    cam = example_camera(sp.model())
    pin = new_camera_matrix(cam, alpha=0.0)
    rng = np.random.default_rng(8)
    X = rays_at(rng.uniform(-0.6, 0.6, (300, 2))) * rng.uniform(1, 4, (300, 1))
    uv_s, uv_p = cam.project(X), pin.project(X)
    np.testing.assert_allclose(undistort_points(uv_s, cam, pin), uv_p,
                               atol=1e-8)
    maps = undistort_maps(cam, pin)
    iu = np.round(uv_p).astype(int)
    keep = (iu[:, 0] >= 0) & (iu[:, 0] < pin.image_size[0]) & (iu[:, 1] >= 0) & (
        iu[:, 1] < pin.image_size[1])
    ray = np.column_stack([(iu[keep] - pin.params[2:4]) / pin.params[:2], np.ones(keep.sum())])
    src = np.stack([maps.map_x[iu[keep, 1], iu[keep, 0]], maps.map_y[iu[keep, 1], iu[keep, 0]]],
                   -1)
    np.testing.assert_allclose(src, cam.project(ray), atol=1e-3)  # float32 maps


def test_rectification_of_a_splined_pair():
    left = example_camera(sp.model())
    p = np.array(left.params)
    p[5:] *= 0.8
    right = camcal.Camera(left.lens, params=p, image_size=SIZE)
    rig = camcal.Rig({"left": left, "right": right},
                     {"left": camcal.Pose.from_rvec([0, 0, 0], [0, 0, 0]),
                      "right": camcal.Pose.from_rvec([0.01, -0.02, 0.005], [-0.12, 0.001, 0])})
    rect = camcal.stereo_rectify(rig, "left", "right", alpha=0.0)
    rng = np.random.default_rng(9)
    X = rays_at(rng.uniform(-0.4, 0.4, (200, 2))) * rng.uniform(2, 6, (200, 1))
    Xr = rig.cam_from_rig["right"].apply(X)
    r1 = rect.rectify_points(left.project(X), 0)
    r2 = rect.rectify_points(right.project(Xr), 1)
    assert np.abs(r1[:, 1] - r2[:, 1]).max() < 1e-6


# --- the synthetic lens ------------------------------------------------------------------------
def test_bumped_lens_has_its_bump_where_asked():
    cam = bumped_lens(SIZE, bump_px=2.0, bump_at=(0.72, 0.3))
    flat = bumped_lens(SIZE, bump_px=0.0)
    assert cam.model.startswith("splined:") and cam.image_size == SIZE
    centre = np.array([[0.72 * 640, 0.3 * 480]])
    rays = flat.unproject(centre)
    shift = cam.project(rays) - flat.project(rays)
    assert 1.8 < np.hypot(*shift[0]) < 2.2
    far = flat.unproject(np.array([[100.0, 400.0], [320.0, 240.0]]))
    assert np.abs(cam.project(far) - flat.project(far)).max() < 0.05
    # the whole image unprojects and round-trips
    g = np.stack(np.meshgrid(np.linspace(0, 639, 33), np.linspace(0, 479, 25)), -1)
    r, ok = cam.unproject(g, return_ok=True)
    assert ok.all() and np.abs(cam.project(r) - g).max() < 1e-9
