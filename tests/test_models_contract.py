"""The contract every registered lens model keeps; a new model is tested by being registered.

Each model's own ``example`` parameters (a strong, plausible lens on a 640x480 image) are used:
round trip over the whole image, analytic Jacobians against central differences, broadcasting
shapes, parameter names and counts, the domain rule, bad input.
"""

from __future__ import annotations

import numpy as np
import pytest

import camcal
from camcal import models
from camcal.errors import InputError
from camcal.models import CORE_NAMES, PerspectiveModel, Splined

# No warning may escape a model: off-domain points are masked, not divided by zero.
pytestmark = pytest.mark.filterwarnings("error")

NAMES = models.names()
W, H = 640, 480


def camera(name: str) -> camcal.Camera:
    return camcal.Camera(name, params=models.get(name).example, image_size=(W, H))


def pixel_grid(step: float = 4.0, margin: float = 0.5) -> np.ndarray:
    """Pixels covering the whole image, edges included ((-0.5, -0.5) is the top-left corner)."""
    u = np.arange(-margin, W - 1 + margin + 1e-9, step)
    v = np.arange(-margin, H - 1 + margin + 1e-9, step)
    uu, vv = np.meshgrid(np.append(u, W - 1 + margin), np.append(v, H - 1 + margin))
    return np.stack([uu, vv], axis=-1)


def scene_points(name: str, n: int = 60, seed: int = 0) -> np.ndarray:
    """Points that project inside the image, at random depths in [0.5, 5]."""
    cam = camera(name)
    rng = np.random.default_rng(seed)
    uv = rng.uniform([0, 0], [W - 1, H - 1], size=(n, 2))
    rays = cam.unproject(uv)
    return rays * rng.uniform(0.5, 5.0, size=(n, 1))


def central_difference(fun, x: np.ndarray, rel_step: float = 1e-6) -> np.ndarray:
    """d fun / d x by central differences; fun maps (k,) -> (..., 2), result (..., 2, k)."""
    cols = []
    for i in range(x.size):
        h = rel_step * max(1.0, abs(x[i]))
        e = np.zeros_like(x)
        e[i] = h
        cols.append((fun(x + e) - fun(x - e)) / (2 * h))
    return np.stack(cols, axis=-1)


def rel_err(J: np.ndarray, ref: np.ndarray) -> float:
    """Largest error per Jacobian column, relative to that column's largest entry."""
    J = J.reshape(-1, J.shape[-1])
    ref = ref.reshape(-1, ref.shape[-1])
    scale = np.maximum(np.abs(ref).max(axis=0), 1e-12)
    return float((np.abs(J - ref).max(axis=0) / scale).max())


@pytest.mark.parametrize("name", NAMES)
def test_names_counts_groups(name):
    lens = models.get(name)
    assert lens.name == name and name == name.lower()
    assert lens.param_names == CORE_NAMES + lens.dist_names
    assert len(set(lens.param_names)) == lens.n_params == 5 + lens.n_dist
    assert len(lens.example) == lens.n_params
    for group, members in lens.groups.items():
        assert members and set(members) <= set(lens.param_names), group
    assert lens.groups["principal_point"] == ("cx", "cy")
    cam = camera(name)
    assert cam.param_names == lens.param_names
    assert cam.params.shape == (lens.n_params,)
    assert cam.dist.shape == (lens.n_dist,)
    np.testing.assert_array_equal(cam.K[[0, 1, 0, 1, 0], [0, 1, 2, 2, 1]], cam.params[:5])
    for pname, value in zip(lens.param_names, lens.example, strict=True):
        assert cam[pname] == value


@pytest.mark.parametrize("name", NAMES)
def test_wrong_parameter_count_is_named(name):
    lens = models.get(name)
    with pytest.raises(InputError, match=rf"takes {lens.n_params} parameters"):
        camcal.Camera(name, params=np.ones(lens.n_params + 1))
    with pytest.raises(InputError, match=r"distortion coefficients"):
        camcal.Camera(name, K=np.eye(3), dist=np.zeros(lens.n_dist + 2))
    with pytest.raises(InputError, match=r"distortion coefficients"):
        lens.project(np.array([0.1, 0.2, 1.0]), np.zeros(lens.n_dist + 1))


@pytest.mark.parametrize("name", NAMES)
def test_round_trip_whole_image(name):
    """project(unproject(uv)) == uv to 1e-9 px at every pixel of the image, edges included."""
    cam = camera(name)
    uv = pixel_grid()
    rays, ok = cam.unproject(uv, return_ok=True)
    assert ok.all(), f"{np.count_nonzero(~ok)} pixels not invertible"
    np.testing.assert_allclose(np.linalg.norm(rays, axis=-1), 1.0, atol=1e-14)
    back = cam.project(rays)
    assert np.abs(back - uv).max() < 1e-9


@pytest.mark.parametrize("name", NAMES)
def test_round_trip_points(name):
    X = scene_points(name)
    cam = camera(name)
    rays, ok = cam.unproject(cam.project(X), return_ok=True)
    assert ok.all()
    np.testing.assert_allclose(rays, X / np.linalg.norm(X, axis=-1, keepdims=True), atol=1e-12)


@pytest.mark.parametrize("name", NAMES)
def test_unproject_never_silently_wrong(name):
    """Far outside the image the models fold or end: every pixel is exact or flagged NaN."""
    cam = camera(name)
    rng = np.random.default_rng(1)
    uv = rng.uniform([-3 * W, -3 * H], [4 * W, 4 * H], size=(4000, 2))
    rays, ok = cam.unproject(uv, return_ok=True)
    assert np.isnan(rays[~ok]).all()
    assert np.isfinite(rays[ok]).all()
    back = cam.project(rays[ok])
    assert np.abs(back - uv[ok]).max() < 1e-8 * max(1.0, np.abs(uv).max() / 1000)


@pytest.mark.parametrize("name", NAMES)
def test_jacobians_match_central_differences(name):
    cam = camera(name)
    X_cam = scene_points(name, n=25, seed=2)
    pose = camcal.Pose.from_rvec([0.2, -0.35, 0.1], [0.05, -0.1, 0.4])
    X = pose.inverse().apply(X_cam)  # world points that land inside the image
    res = cam.project_jacobians(X, pose)
    assert res.valid.all()
    np.testing.assert_allclose(res.uv, cam.project(X, pose), rtol=0, atol=1e-10)

    params = cam.params.copy()
    # A splined model's pixels are affine in each parameter (u = fx (u_st + sum w c) + ...),
    # so a unit step is exact, and it lifts the smallest B-spline weights (1e-9 at a patch's
    # edge) above the rounding noise that a 1e-6 step leaves (~3e-8 px).
    step = 0.5 if isinstance(cam.lens, Splined) else 1e-6
    J = central_difference(lambda p: cam.with_params(p).project(X, pose), params, step)
    assert rel_err(res.d_params, J) < 1e-6

    pp = pose.params
    J = central_difference(lambda q: cam.project(X, camcal.Pose.from_params(q)), pp)
    assert rel_err(res.d_pose, J) < 1e-6

    for i in range(len(X)):
        J = central_difference(lambda x, i=i: cam.project(x, pose), X[i])
        assert rel_err(res.d_points[i], J) < 1e-6


@pytest.mark.parametrize("name", NAMES)
def test_lens_jacobians_off_axis_and_on_axis(name):
    """Kernel Jacobians at awkward points: the optical axis, tiny and large off-axis angles."""
    lens = models.get(name)
    dist = np.array(lens.example[5:])
    pts = np.array([[0.0, 0.0, 1.0], [1e-7, -2e-7, 1.0], [3e-3, 1e-3, 2.0], [0.4, -0.3, 0.9]])
    # Beyond 90 degrees; not for a splined model whose knots end before 90 degrees, where its
    # edge patch is extrapolated and its basis cancels to ~1e-10 (tests/test_splined.py checks
    # behind the camera on a configuration whose knots reach 100 degrees).
    if not isinstance(lens, PerspectiveModel) and not (isinstance(lens, Splined)
                                                       and lens.fov < 180):
        pts = np.vstack([pts, [[1.0, 0.5, -0.2], [0.3, -0.2, -0.5]]])
    m, valid, J_p, J_d = lens.project(pts, dist, jacobian=True)
    assert valid.all()
    for i, p in enumerate(pts):
        J = central_difference(lambda q: lens.project(q, dist)[0], p, rel_step=1e-7)
        assert np.abs(J_p[i] - J).max() < 1e-6 * max(1.0, np.abs(J).max()), (i, p)
        if lens.n_dist:
            J = central_difference(lambda d, p=p: lens.project(p, d)[0], dist, rel_step=1e-6)
            assert np.abs(J_d[i] - J).max() < 1e-6 * max(1.0, np.abs(J).max()), (i, p)


@pytest.mark.parametrize("name", NAMES)
@pytest.mark.parametrize("lead", [(), (7,), (3, 4)])
def test_broadcasting_shapes(name, lead):
    cam = camera(name)
    n = int(np.prod(lead, dtype=int))
    X = scene_points(name, n=max(n, 1), seed=3)[:n] if lead else scene_points(name, n=1)[0]
    X = X.reshape(lead + (3,))
    pose = camcal.Pose.from_rvec([0.0, 0.0, 0.1], [0.0, 0.0, 0.0])
    uv = cam.project(X)
    assert uv.shape == lead + (2,)
    res = cam.project_jacobians(X, pose)
    P = cam.lens.n_params
    assert res.uv.shape == lead + (2,)
    assert res.valid.shape == lead
    assert res.d_points.shape == lead + (2, 3)
    assert res.d_params.shape == lead + (2, P)
    assert res.d_pose.shape == lead + (2, 6)
    rays, ok = cam.unproject(uv, return_ok=True)
    assert rays.shape == lead + (3,) and ok.shape == lead
    m, valid, J_p, J_d = cam.lens.project(X, cam.dist, jacobian=True)
    assert m.shape == lead + (2,) and J_p.shape == lead + (2, 3)
    assert J_d.shape == lead + (2, cam.lens.n_dist)
    # Row-by-row equals batch: broadcasting must not mix points.
    flat = cam.project(X.reshape(-1, 3))
    np.testing.assert_array_equal(flat.reshape(uv.shape), uv)


@pytest.mark.parametrize("name", NAMES)
def test_domain_rule(name):
    """At the camera centre, straight behind it, and (perspective models) at or behind the
    image plane z = 0: NaN pixel, valid False, NaN Jacobian rows, and the neighbours unharmed."""
    cam = camera(name)
    lens = cam.lens
    bad = [[0.0, 0.0, 0.0], [0.0, 0.0, -1.0]]
    if isinstance(lens, PerspectiveModel):
        bad += [[0.3, 0.1, 0.0], [0.2, -0.1, -2.0], [5.0, 5.0, -1e-9]]
    good = scene_points(name, n=3, seed=4)
    X = np.vstack([good, bad])
    res = cam.project_jacobians(X)
    nb = len(bad)
    assert res.valid.tolist() == [True] * 3 + [False] * nb
    assert np.isnan(res.uv[3:]).all() and np.isfinite(res.uv[:3]).all()
    assert np.isnan(res.d_points[3:]).all() and np.isnan(res.d_params[3:]).all()
    assert np.isfinite(res.d_params[:3]).all()
    uv = cam.project(X)
    assert np.isnan(uv[3:]).all()
    np.testing.assert_array_equal(uv[:3], res.uv[:3])
    m, valid = lens.project(X, cam.dist)
    assert valid.tolist() == [True] * 3 + [False] * nb and np.isnan(m[3:]).all()


@pytest.mark.parametrize("name", NAMES)
def test_bad_points_raise(name):
    cam = camera(name)
    with pytest.raises(InputError, match=r"\(\.\.\., 3\)"):
        cam.project(np.zeros((5, 2)))
    with pytest.raises(InputError, match="NaN or inf"):
        cam.project([[0.1, 0.2, np.nan]])
    with pytest.raises(InputError, match="NaN or inf"):
        cam.project([[0.1, np.inf, 1.0]])
    with pytest.raises(InputError, match=r"\(\.\.\., 2\)"):
        cam.unproject(np.zeros((4, 3)))
    with pytest.raises(InputError, match="numeric"):
        cam.project([["a", "b", "c"]])


@pytest.mark.parametrize(
    "name, dist",
    [
        ("opencv4", [-0.6, 0.08, 0.0, 0.0]),  # folds at r = 0.806 and rises again from r = 1.96
        ("opencv5", [-0.5, 0.05, 0.001, 0.0, 0.002]),
        ("opencv8", [-0.6, 0.08, 0.0, 0.0, 0.0, 0.01, 0.0, 0.0]),
    ],
)
def test_outer_branch_is_flagged(name, dist):
    """Beyond the radial fold a polynomial lens rises again: the Newton solution there maps
    back to the pixel exactly but is the wrong ray, so unprojection must flag it."""
    lens = models.get(name)
    dist = np.array(dist)
    rmax = lens.fold_radius(dist)
    assert np.isfinite(rmax)
    rng = np.random.default_rng(8)
    m = rng.uniform(-4, 4, size=(3000, 2))
    xy, ok = lens.undistort(m, dist)
    assert ok.any() and not ok.all()
    assert (np.hypot(xy[ok, 0], xy[ok, 1]) < rmax).all()
    assert np.isnan(xy[~ok]).all()
    np.testing.assert_allclose(lens.distort(xy[ok], dist), m[ok], rtol=0, atol=1e-12)
    # every distorted radius inside the first lobe is inverted, on the inner branch
    r = np.linspace(0, 0.999 * rmax, 200)
    inner = lens.distort(np.c_[r, np.zeros_like(r)], dist)
    back, ok = lens.undistort(inner, dist)
    assert ok.all()
    np.testing.assert_allclose(back[:, 0], r, rtol=0, atol=1e-11)
