"""The wide-angle models ucm, eucm and ds: Basalt's parameter sets and domain, the domain
boundaries, the Kalibr conversions and camchains, undistortion and the equidistant starts.

The contract test (tests/test_models_contract.py) covers round trips, Jacobians and shapes of
every registered model with its own example lens; this file adds the published parameter sets
and the facts specific to these models.
"""

from __future__ import annotations

import warnings

import numpy as np
import pytest
import yaml

import camcal
from camcal import io, models
from camcal.errors import FormatError, InputError
from camcal.models import ucm as ucm_mod
from camcal.synth import wide_angle_views
from camcal.undistort import pinhole_view, undistort_maps, undistort_points

pytestmark = pytest.mark.filterwarnings("error")

WIDE = ("ucm", "eucm", "ds")

# Basalt's test parameter sets (basalt-headers, getTestProjections): EuRoC and TUM VI 512.
BASALT = {
    "ds": [
        [349.7560023050409, 348.72454229977037, 365.89440762590149, 249.32995565708704,
         -0.2409573942178872, 0.566996899163044],
        [0.5 * 805, 0.5 * 800, 505, 509, 0.5 * -0.150694, 0.5 * 1.48785],
    ],
    "eucm": [
        [460.76484651566468, 459.4051018049483, 365.8937161309615, 249.33499869752445,
         0.5903365915227143, 1.127468196965374],
        [191.14799816648748, 191.13150946585135, 254.95857715233118, 256.8815466235898,
         0.6291060871161842, 1.0418067403139693],
    ],
    "ucm": [
        [460.76484651566468, 459.4051018049483, 365.8937161309615, 249.33499869752445,
         0.5903365915227143],
        [191.14799816648748, 191.13150946585135, 254.95857715233118, 256.8815466235898,
         0.6291060871161842],
    ],
}
CASES = [(name, k) for name in BASALT for k in range(len(BASALT[name]))]


def basalt_camera(name: str, k: int) -> camcal.Camera:
    p = BASALT[name][k]
    return camcal.Camera(name, params=[*p[:4], 0.0, *p[4:]])


def basalt_points(z_lo: float) -> np.ndarray:
    """Basalt's integer grid x, y in [-10, 10], z in [z_lo, 5], and 20000 points between."""
    g = np.arange(-10.0, 11.0)
    X, Y, Z = np.meshgrid(g, g, np.arange(z_lo, 6.0), indexing="ij")
    grid = np.stack([X, Y, Z], axis=-1).reshape(-1, 3)
    rng = np.random.default_rng(3)
    return np.vstack([grid, rng.uniform([-10, -10, z_lo], [10, 10, 5], (20000, 3))])


@pytest.mark.parametrize("name, k", CASES)
def test_round_trip_over_basalts_domain(name, k):
    """unproject(project(p)) = p / |p| to 1e-12 for x, y in [-10, 10], z in [0, 5] (Basalt's
    test), for every point the model can project."""
    cam = basalt_camera(name, k)
    P = basalt_points(0.0)
    uv = cam.project(P)
    valid = np.isfinite(uv[:, 0])
    assert valid[np.linalg.norm(P, axis=1) > 0].all()  # the whole front half-space projects
    rays, ok = cam.unproject(uv[valid], return_ok=True)
    assert ok.all()
    expect = P[valid] / np.linalg.norm(P[valid], axis=1, keepdims=True)
    assert np.abs(rays - expect).max() < 1e-12


@pytest.mark.parametrize("name, k", CASES)
def test_round_trip_behind_the_camera(name, k):
    """z in [-5, 5]: beyond 90 degrees up to the domain's edge, where the inverse loses digits
    as the projection's Jacobian vanishes (still 1e-10 on Basalt's grid)."""
    cam = basalt_camera(name, k)
    P = basalt_points(-5.0)
    uv = cam.project(P)
    valid = np.isfinite(uv[:, 0])
    theta = np.arccos(np.clip(P[:, 2] / np.maximum(np.linalg.norm(P, axis=1), 1e-300), -1, 1))
    tmax = cam.lens.max_angle(cam.dist)
    np.testing.assert_array_equal(valid, (theta < tmax) & (np.linalg.norm(P, axis=1) > 0))
    rays, ok = cam.unproject(uv[valid], return_ok=True)
    assert ok.all()
    expect = P[valid] / np.linalg.norm(P[valid], axis=1, keepdims=True)
    assert np.abs(rays - expect).max() < 1e-10


@pytest.mark.parametrize("name, k", CASES)
def test_jacobians_of_basalts_sets(name, k):
    cam = basalt_camera(name, k)
    P = basalt_points(-5.0)[::37]
    res = cam.project_jacobians(P)
    ok = res.valid
    P, dP, dQ = P[ok], res.d_points[ok], res.d_params[ok]
    h = 1e-6
    for j in range(3):
        e = np.zeros(3)
        e[j] = h
        fd = (cam.project(P + e) - cam.project(P - e)) / (2 * h)
        np.testing.assert_allclose(dP[..., j], fd, rtol=1e-5, atol=1e-5 * np.abs(fd).max())
    for j in range(cam.lens.n_params):
        if j == 4:
            continue
        e = np.zeros(cam.lens.n_params)
        e[j] = h * max(1.0, abs(cam.params[j]))
        fd = (cam.with_params(cam.params + e).project(P)
              - cam.with_params(cam.params - e).project(P)) / (2 * e[j])
        np.testing.assert_allclose(dQ[..., j], fd, rtol=1e-5, atol=1e-5 * np.abs(fd).max())


# --- closed forms against independent forms of the same models ----------------------------
def test_ucm_is_meis_model():
    """Mei's (Kalibr's omni) projection x / (z + xi d) with fu = fx (1 + xi) is the ucm."""
    cam = basalt_camera("ucm", 0)
    xi, fu, fv, pu, pv = ucm_mod.to_omni(cam.params)
    P = basalt_points(-5.0)
    uv = cam.project(P)
    ok = np.isfinite(uv[:, 0])
    d = np.linalg.norm(P[ok], axis=1)
    den = P[ok, 2] + xi * d
    np.testing.assert_allclose(uv[ok, 0], fu * P[ok, 0] / den + pu, rtol=0, atol=1e-9)
    np.testing.assert_allclose(uv[ok, 1], fv * P[ok, 1] / den + pv, rtol=0, atol=1e-9)


def test_special_cases_are_the_known_projections():
    th = np.linspace(0.0, 2.5, 300)
    rays = np.column_stack([np.sin(th), np.zeros_like(th), np.cos(th)])
    ucm, eucm, ds = (models.get(n) for n in WIDE)
    # alpha = 0.5: stereographic, |m| = 2 tan(theta / 2)
    np.testing.assert_allclose(ucm.project(rays, [0.5])[0][:, 0], 2 * np.tan(th / 2), rtol=1e-13)
    # alpha = 0: pinhole (in front)
    front = th < 1.5
    np.testing.assert_allclose(ucm.project(rays[front], [0.0])[0][:, 0], np.tan(th[front]),
                               rtol=1e-13)
    # eucm with beta = 1 and ds with xi = 0 are the ucm
    for a in (0.3, 0.5, 0.62):
        ref, v = ucm.project(rays, [a])
        np.testing.assert_allclose(eucm.project(rays[v], [a, 1.0])[0], ref[v], rtol=1e-14)
        np.testing.assert_allclose(ds.project(rays[v], [0.0, a])[0], ref[v], rtol=1e-14)
    # ds = the ucm (alpha) of the point shifted by xi along the axis on the unit sphere
    xi, a = -0.24, 0.567
    m, v = ds.project(rays, [xi, a])
    shifted = rays + np.array([0.0, 0.0, xi])
    np.testing.assert_allclose(m[v], ucm.project(shifted[v], [a])[0], rtol=1e-13)


# --- domains -----------------------------------------------------------------------------
def test_ucm_unprojection_bound_documentation_vs_code():
    """Basalt's UCM documentation bounds Mei's scaled radius (1 - alpha)|m| by
    (1 - alpha)^2 / (2 alpha - 1), i.e. |m|^2 < 1 / (2 alpha - 1); its code instead admits
    (1 - alpha)^2 |m|^2 < 1 / (2 alpha - 1), where its square root is of a negative number.
    camcal keeps the documented bound: pixels between the two are flagged, never NaN-valid."""
    lens = models.get("ucm")
    alpha = 0.5903365915227143
    xi = alpha / (1 - alpha)
    doc = 1.0 / np.sqrt(2 * alpha - 1)  # bound on |m|
    code = doc / (1 - alpha)
    r = np.array([0.5 * doc, doc * (1 - 1e-9), doc, doc * (1 + 1e-9), 0.5 * (doc + code),
                  code * (1 - 1e-9)])
    m = np.column_stack([r, np.zeros_like(r)])
    rays, ok = lens.unproject(m, [alpha])
    assert ok.tolist() == [True, True, False, False, False, False]
    assert np.isnan(rays[~ok]).all() and np.isfinite(rays[ok]).all()
    # Basalt's code formula between the bounds: the square root's argument is negative
    s2 = ((1 - alpha) * r[3:]) ** 2
    assert np.all(1 + (1 - xi**2) * s2 < 0)
    # just inside: the ray is just inside the projection domain and maps back
    back, valid = lens.project(rays[ok], [alpha])
    assert valid.all()
    np.testing.assert_allclose(back, m[ok], rtol=1e-6)
    tmax = lens.max_angle([alpha])
    assert np.arccos(rays[1, 2]) == pytest.approx(tmax, abs=1e-3)


@pytest.mark.parametrize("name, k", CASES)
def test_projection_domain_boundary(name, k):
    """Just inside the valid cone: finite pixel, valid, unprojects back; just outside: NaN and
    flagged; the pixel radius at the edge is the unprojection bound."""
    cam = basalt_camera(name, k)
    lens, dist = cam.lens, cam.dist
    tmax = lens.max_angle(dist)
    assert np.pi / 2 < tmax < np.pi
    az = np.linspace(0, 2 * np.pi, 12, endpoint=False)
    for th, inside in ((tmax - 1e-7, True), (tmax + 1e-7, False)):
        P = np.column_stack([np.sin(th) * np.cos(az), np.sin(th) * np.sin(az),
                             np.full_like(az, np.cos(th))]) * 3.0
        m, valid = lens.project(P, dist)
        assert valid.all() == inside and (~valid).all() == (not inside)
        if inside:
            rays, ok = lens.unproject(m, dist)
            assert ok.all()
            np.testing.assert_allclose(rays, P / 3.0, atol=1e-5)
        else:
            assert np.isnan(m).all()
    # |m| at the edge: the unprojection bound 1 / sqrt(beta (2 alpha - 1)) (alpha > 0.5)
    edge = lens.project(np.array([np.sin(tmax - 1e-9), 0.0, np.cos(tmax - 1e-9)]), dist)[0][0]
    alpha = cam["alpha"]
    beta = cam["beta"] if "beta" in cam.param_names else 1.0
    assert edge == pytest.approx(1 / np.sqrt(beta * (2 * alpha - 1)), rel=1e-3)
    rays, ok = lens.unproject(np.array([[edge * 1.001, 0.0], [edge * 0.999, 0.0]]), dist)
    assert ok.tolist() == [False, True]


def test_alpha_at_most_half_projects_up_to_the_pole():
    """alpha <= 0.5: every pixel has a ray and the domain ends where the denominator does."""
    for name, dist in (("ucm", [0.4]), ("eucm", [0.45, 0.8]), ("ds", [0.3, 0.45])):
        lens = models.get(name)
        rng = np.random.default_rng(0)
        m = rng.uniform(-20, 20, (5000, 2))
        rays, ok = lens.unproject(m, dist)
        assert ok.all()
        back, valid = lens.project(rays, dist)
        assert valid.all()
        np.testing.assert_allclose(back, m, rtol=1e-8)


# --- names, bounds, conversions ----------------------------------------------------------
def test_declared_facts():
    for name in WIDE:
        lens = models.get(name)
        assert lens.initialisation == "rays" and lens.start_free == ()
        assert lens.family == name
        assert lens.bounds["alpha"] == (0.0, 1.0)
    assert models.get("ds").bounds["xi"] == (-1.0, 1.0)
    assert models.get("eucm").bounds["beta"][0] > 0
    assert models.get("ucm").formats["kalibr"] == "omni-none"
    assert models.get("eucm").formats["kalibr"] == "eucm-none"
    assert models.get("ds").formats["kalibr"] == "ds-none"
    assert models.get("ds").kalibr_order == ("xi", "alpha", "fx", "fy", "cx", "cy")
    # default: the pinhole camera
    cam = camcal.Camera("eucm", K=np.diag([500.0, 500.0, 1.0]))
    np.testing.assert_array_equal(cam.dist, [0.0, 1.0])
    X = np.array([[0.1, -0.2, 1.0]])
    for name in WIDE:
        pin = camcal.Camera(name, K=[[500, 0, 320], [0, 500, 240], [0, 0, 1]])
        np.testing.assert_allclose(pin.project(X), [[370.0, 140.0]], rtol=1e-14)


def test_xi_alpha_conversion_by_name():
    a = np.array([0.0, 0.25, 0.5, 0.5903365915227143, 0.9])
    xi = ucm_mod.xi_from_alpha(a)
    np.testing.assert_allclose(xi, a / (1 - a))
    np.testing.assert_allclose(ucm_mod.alpha_from_xi(xi), a, rtol=1e-15)
    assert ucm_mod.xi_from_alpha(0.5) == 1.0 and ucm_mod.alpha_from_xi(1.0) == 0.5
    p = basalt_camera("ucm", 0).params
    np.testing.assert_allclose(ucm_mod.from_omni(ucm_mod.to_omni(p)), p, rtol=1e-15)
    with pytest.raises(InputError, match="alpha"):
        ucm_mod.to_omni([*p[:5], 1.0])
    with pytest.raises(InputError, match="xi >= 0"):
        ucm_mod.from_omni([-0.1, 500, 500, 320, 240])


@pytest.mark.parametrize("name", WIDE)
def test_equidistant_start(name):
    """initial_dist: in bounds, and with the fitted focal length the model follows r = f theta
    (to 2 % of the radius up to 100 degrees); the ds start is on the xi < 0 branch."""
    lens = models.get(name)
    d = lens.initial_dist(np.radians(100))
    assert lens.in_bounds(np.concatenate([[1, 1, 0, 0, 0], d]))
    th = np.linspace(0.05, np.radians(100), 50)
    m, valid = lens.project(np.column_stack([np.sin(th), 0 * th, np.cos(th)]), d)
    assert valid.all()
    scale = np.sum(m[:, 0] * th) / np.sum(m[:, 0] ** 2)
    assert np.abs(scale * m[:, 0] / th - 1).max() < 0.02
    if name == "ds":
        assert d[0] < 0
    # any max_angle gives finite coefficients, even beyond what the image could show
    for top in (0.01, 1.0, 3.5, np.inf):
        assert np.all(np.isfinite(lens.initial_dist(top)))


# --- Kalibr camchains --------------------------------------------------------------------
@pytest.mark.parametrize("name, k", CASES)
def test_kalibr_camchain_round_trip(tmp_path, name, k):
    cam = basalt_camera(name, k)
    cam = camcal.Camera(name, params=cam.params, image_size=(752, 480))
    path = io.save_camera(cam, tmp_path / "camchain.yaml")
    d = yaml.safe_load(path.read_text())["cam0"]
    cm = {"ucm": "omni", "eucm": "eucm", "ds": "ds"}[name]
    assert d["camera_model"] == cm and d["distortion_model"] == "none"
    assert d["distortion_coeffs"] == [] and d["resolution"] == [752, 480]
    fx, fy, cx, cy = cam.params[:4]
    if name == "ucm":
        alpha = cam["alpha"]
        expect = [alpha / (1 - alpha), fx / (1 - alpha), fy / (1 - alpha), cx, cy]
    else:
        expect = [*cam.dist, fx, fy, cx, cy]  # [xi, alpha, fu, fv, pu, pv] for ds
    np.testing.assert_allclose(d["intrinsics"], expect, rtol=1e-15)
    back = io.load_camera(path)
    assert back.model == name and back.image_size == cam.image_size
    np.testing.assert_allclose(back.params, cam.params, rtol=1e-15)
    if name != "ucm":
        assert back == cam  # a reordering only: bit-exact


def test_kalibr_file_written_by_kalibr(tmp_path):
    text = (
        "cam0:\n  cam_overlaps: []\n  camera_model: ds\n  distortion_coeffs: []\n"
        "  distortion_model: none\n"
        "  intrinsics: [-0.2409573942178872, 0.566996899163044, 349.7560023050409,\n"
        "    348.72454229977037, 365.89440762590149, 249.32995565708704]\n"
        "  resolution: [752, 480]\n  rostopic: /cam0/image_raw\n"
    )
    p = tmp_path / "camchain-euroc.yaml"
    p.write_text(text)
    cam = io.load_camera(p)
    assert cam.model == "ds"
    np.testing.assert_array_equal(cam.params, [*BASALT["ds"][0][:4], 0.0, *BASALT["ds"][0][4:]])
    p.write_text(text.replace("camera_model: ds", "camera_model: omni"))
    with pytest.raises(FormatError, match=r"xi, fu, fv, pu, pv"):
        io.load_camera(p)


def test_kalibr_cannot_hold_what_it_cannot(tmp_path):
    cam = camcal.Camera("ucm", params=[400, 400, 320, 240, 0, 1.0], image_size=(640, 480))
    with pytest.raises(FormatError, match="native") as e:
        io.save_camera(cam, tmp_path / "camchain.yaml")
    assert "alpha" in str(e.value)
    assert not (tmp_path / "camchain.yaml").exists()
    skewed = camcal.Camera("ds", params=[400, 400, 320, 240, 1.5, -0.2, 0.6], image_size=(640, 480))
    with pytest.raises(FormatError, match="skew"):
        io.save_camera(skewed, tmp_path / "camchain.yaml")
    # and a format without these models names the ones that hold them
    with pytest.raises(FormatError, match="kalibr"):
        io.dumps_camera(camcal.Camera("eucm", params=[400, 400, 320, 240, 0, 0.6, 1.1],
                                      image_size=(640, 480)), "ros")


# --- undistortion ------------------------------------------------------------------------
@pytest.mark.parametrize("name", [*WIDE, "ocam"])
def test_undistort_to_a_pinhole_view(name):
    """A pinhole view of a chosen field of view: each output pixel's ray, projected through the
    wide-angle camera, is where the map samples; and undistort_points is its inverse."""
    lens = models.get(name)
    cam = camcal.Camera(name, params=lens.example, image_size=(640, 480))
    for fov in (60.0, 120.0, 160.0):
        view = pinhole_view(cam, fov)
        maps = undistort_maps(cam, view)
        assert maps.map_x.shape == (480, 640)
        ys, xs = np.mgrid[0:480:23, 0:640:29]
        pix = np.column_stack([xs.ravel(), ys.ravel()]).astype(float)
        rays = view.unproject(pix)
        src = cam.project(rays)
        inside = np.all((src > -0.5) & (src < np.array([639.5, 479.5])), axis=1)
        got = np.column_stack([maps.map_x[ys.ravel(), xs.ravel()],
                               maps.map_y[ys.ravel(), xs.ravel()]])
        np.testing.assert_allclose(got[inside], src[inside], atol=1e-3)  # float32 maps
        if fov <= 120:
            assert inside.mean() > 0.99  # the view lies within the wide-angle image
        back = undistort_points(src[inside], cam, view)
        np.testing.assert_allclose(back, pix[inside], atol=1e-7)



@pytest.mark.parametrize("name, k", CASES)
def test_undistort_default_view(name, k):
    """Without a field of view (alpha = 0, OpenCV's getOptimalNewCameraMatrix): every output
    pixel samples the source image; with alpha = 1 every source border pixel within 85
    degrees is kept."""
    cam = basalt_camera(name, k)
    size = (752, 480) if k == 0 else (512, 512)
    cam = camcal.Camera(name, params=cam.params, image_size=size)
    maps = undistort_maps(cam, alpha=0.0)
    w, h = size
    assert np.all((maps.map_x >= -0.5) & (maps.map_x <= w - 0.5))
    assert np.all((maps.map_y >= -0.5) & (maps.map_y <= h - 0.5))
    wide = undistort_maps(cam, alpha=1.0).camera
    assert wide["fx"] < maps.camera["fx"]


# --- calibration from camcal's own start -------------------------------------------------
SIZE = (1280, 960)
TRUTH = {"ucm": [0.6], "eucm": [0.6, 1.1], "ds": [-0.2, 0.58], "ocam": [0.001, -0.4, -0.02, 0.005]}


def wide_scene(model: str, fov_deg: float, seed: int, n_views: int = 20, noise: float = 0.3):
    """A ``model`` truth whose image circle (radius 470 px) spans ``fov_deg``, and boards all
    around it, a third near the rim (the scene of bench/wide_models.py)."""
    lens = models.get(model)
    th = np.radians(fov_deg / 2)
    f = 470.0 / lens.project(np.array([np.sin(th), 0.0, np.cos(th)]), TRUTH[model])[0][0]
    cam = camcal.Camera(model, params=[f, 0.998 * f, 642.6, 477.2, 0.0, *TRUTH[model]],
                        image_size=SIZE)
    objs, uvs = wide_angle_views(cam, fov_deg, n_views, seed, noise)
    return cam, objs, uvs


@pytest.mark.parametrize("fov", [120.0, 180.0, 220.0])
@pytest.mark.parametrize("model", list(TRUTH))
def test_calibrates_from_its_own_start(model, fov):
    """Converged to the noise level and the truth within 4 sigma (bench/wide_models.py runs
    100 seeds), from camcal's ray-based start; the data reach the stated field of view."""
    for seed in (0, 1):
        cam, objs, uvs = wide_scene(model, fov, seed)
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            res = camcal.calibrate(objs, uvs, SIZE, model=model)
        assert res.success, res.message
        assert 0.27 < res.sigma < 0.33
        for name, sigma in res.std.items():
            assert abs(res.camera[name] - cam[name]) < 4 * sigma, (model, fov, seed, name)
        rays = cam.unproject(np.concatenate(uvs))
        assert np.degrees(np.arccos(rays[:, 2].min())) > 0.45 * fov
