"""Profile-likelihood intervals (``calibrate(..., profile=True)``): the linearised interval where
the cost is quadratic, the defining likelihood ratio at every bound (checked through the public
``calibrate`` with the parameter fixed), and the truth covered where the Wald interval misses it
(the rational model's curved valley)."""

from __future__ import annotations

import contextlib
import io as _io
import json
import warnings

import numpy as np
import pytest

import camcal
from camcal import cli
from camcal.errors import InputError
from camcal.synth import board_points, observe, random_poses

SIZE = (1280, 960)
CLEAN = camcal.Camera("opencv5", K=[[1000, 0, 645], [0, 1000, 480], [0, 0, 1]],
                      dist=[-0.2, 0.08, 0.001, -0.0005, -0.01], image_size=SIZE)
RATIONAL = camcal.Camera("opencv8", K=[[1000, 0, 645], [0, 1000, 480], [0, 0, 1]],
                         dist=[-0.2, 0.08, 0.001, -0.0005, -0.01, 0.5, -0.2, 0.1],
                         image_size=SIZE)
OBJ = board_points()


def views(cam, pose_seed, noise_seed):
    """``bench/uncertainty.py``'s scene: 25 views, centres anywhere, tilt up to 45 degrees."""
    poses = random_poses(cam, OBJ, 25, seed=pose_seed, tilt_deg=(0, 45), fill=(0.5, 0.9))
    return [OBJ] * 25, observe(cam, OBJ, poses, 0.3, seed=noise_seed)


def calibrate(objs, uvs, **kw):
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        res = camcal.calibrate(objs, uvs, SIZE, **kw)
    return res, [str(w.message) for w in caught]


@pytest.fixture(scope="module")
def clean():
    objs, uvs = views(CLEAN, 21, 7001)
    return objs, uvs, calibrate(objs, uvs, profile=True)


@pytest.fixture(scope="module")
def curved():
    # a capture of bench/uncertainty.py's lean scene whose k1 estimate has moved 4.6 Wald
    # sigma along the rational model's valley (seed 16 of its model="auto" loop)
    objs, uvs = views(RATIONAL, 36, 7016)
    return objs, uvs, calibrate(objs, uvs, model="opencv8", profile=True)


def test_profile_interval_is_the_linearised_one_where_the_cost_is_quadratic(clean):
    _, _, (res, msgs) = clean
    assert set(res.profile_interval) == set(res.std) == set(res.profile_interval_views)
    for n, (lo, hi) in res.profile_interval.items():
        th, s = res.camera[n], res.std[n]
        # the well-determined parameters of a clean opencv5 fit: within 5 % of +-2 sigma
        assert lo < th < hi
        assert abs((th - lo) / (2 * s) - 1) < 0.05, (n, lo, th, s)
        assert abs((hi - th) / (2 * s) - 1) < 0.05, (n, hi, th, s)
        # the view-robust interval is +-2 std_views there
        lv, hv = res.profile_interval_views[n]
        sv = res.std_views[n]
        assert abs((hv - lv) / (4 * sv) - 1) < 0.05, (n, lv, hv, sv)
    assert not any("linearised sigma is not reliable" in m for m in msgs)


def _likelihood_ratio(objs, uvs, res, name, value, steps=1):
    """``2 (c(value) - c_min) / sigma^2`` with ``name`` held at ``value`` and every other
    intrinsic and pose refined, independently of camcal's solver: scipy's Levenberg-Marquardt
    (MINPACK) on residuals from ``Camera.project`` and scipy's rotations, walked from the
    solution to ``value`` in ``steps`` equal steps (each started at the last; the first
    shifted along the covariance's linear prediction)."""
    from scipy.optimize import least_squares
    from scipy.spatial.transform import Rotation

    cam = res.camera
    names = list(cam.param_names)
    free = [i for i, n in enumerate(names) if n in res.std and n != name]
    X, U = np.asarray(objs[0], float), np.asarray(uvs, float)
    n_i, n_v = len(free), len(uvs)
    p0 = np.array(cam.params, dtype=float)
    cn = list(res.covariance_names)
    C = np.asarray(res.covariance)
    trace = C[:, cn.index(name)] / C[cn.index(name), cn.index(name)]
    x = np.concatenate([p0[free]] + [np.r_[q.rvec, q.t] for q in res.cam_from_board])
    x[:n_i] += np.array([trace[cn.index(names[i])] for i in free]) * (
        (value - p0[names.index(name)]) / steps)
    for v_k in np.linspace(p0[names.index(name)], value, steps + 1)[1:]:
        p0[names.index(name)] = v_k

        def residuals(x):
            p = p0.copy()
            p[free] = x[:n_i]
            pose = x[n_i:].reshape(n_v, 6)
            R = Rotation.from_rotvec(pose[:, :3]).as_matrix()
            Xc = np.einsum("vij,nj->vni", R, X) + pose[:, None, 3:]
            return (cam.with_params(p).project(Xc) - U).ravel()

        fit = least_squares(residuals, x, method="lm", x_scale="jac", xtol=1e-12, ftol=1e-12,
                            gtol=1e-12)
        x = fit.x
    return 2.0 * (fit.cost - res.cost) / res.sigma**2


# Where the profile is a single smooth valley. (Deep in the rational model's valley, as for
# the curved capture's k1 below its estimate, independent local solvers end in different local
# minima - the likelihood there is multi-modal - so there the bound is not a fixed number to
# compare with.)
@pytest.mark.parametrize("case, name, side, steps", [
    ("clean", "fx", 0, 1), ("clean", "fx", 1, 1), ("clean", "k1", 0, 1), ("clean", "k1", 1, 1),
    ("curved", "fx", 0, 1), ("curved", "cx", 1, 1), ("curved", "k6", 1, 4)])
def test_every_bound_is_where_the_likelihood_ratio_reaches_four(clean, curved, case, name,
                                                                side, steps):
    objs, uvs, (res, _) = clean if case == "clean" else curved
    assert not res.outliers  # the refit below uses every corner too
    b = res.profile_interval[name][side]
    lr = _likelihood_ratio(objs, uvs, res, name, b, steps)
    assert lr == pytest.approx(4.0, rel=0.03), (case, name, b, lr)


def test_profile_covers_the_truth_where_the_wald_interval_does_not(curved):
    _, _, (res, msgs) = curved
    for n in ("k1", "k4"):
        th, s, truth = res.camera[n], res.std[n], RATIONAL[n]
        assert abs(th - truth) > 3 * s, (n, th, truth, s)  # Wald misses by far
        lo, hi = res.profile_interval[n]
        lo, hi = np.nan_to_num(lo, nan=-np.inf), np.nan_to_num(hi, nan=np.inf)  # nan: unbounded
        assert lo <= truth <= hi
        # and the interval is lopsided: it reaches far along the valley towards the truth
        assert hi - th > 3 * (th - lo)
    # k2 is bounded on both sides, far from its Wald interval; k1 is unbounded on one side
    note = next(m for m in msgs if "linearised sigma is not reliable" in m)
    assert "k2 [" in note and "profile_interval" in note
    assert note in res.warnings
    unbounded = next(m for m in msgs if "the data do not bound" in m)
    assert "k1" in unbounded.split(" at +-")[0] and unbounded in res.warnings
    # the core intrinsics are not in the valley: their intervals are the linearised ones
    for n in ("fx", "fy", "cx", "cy"):
        lo, hi = res.profile_interval[n]
        assert abs((hi - lo) / (4 * res.std[n]) - 1) < 0.05


def test_profile_with_a_robust_loss_is_refused_before_any_work():
    objs, uvs = views(CLEAN, 21, 7001)
    with pytest.raises(InputError, match="robust=None"):
        camcal.calibrate(objs, uvs, SIZE, robust="huber", profile=True)
    # before the input is even read: a malformed input gets the same answer, not its own error
    with pytest.raises(InputError, match="robust=None"):
        camcal.calibrate([OBJ], [np.zeros((3, 2))], SIZE, robust="huber", profile=True)


def test_without_profile_the_result_has_no_intervals(clean):
    objs, uvs, _ = clean
    res, _ = calibrate(objs, uvs)
    assert res.profile_interval == {} and res.profile_interval_views == {}


def test_cli_profile_writes_the_intervals_to_json_and_the_camera_file(tmp_path):
    from camcal.detection import Detection, save_corners

    cam = cli.demo.demo_camera()
    obj = board_points(9, 6, 0.025)
    poses = random_poses(cam, obj, 12, seed=3)
    uvs = observe(cam, obj, poses, 0.2, seed=4)
    dets = [Detection(source=f"v{i}.png", image_size=cam.image_size, ok=True,
                      ids=np.arange(len(obj)), object_points=obj, pixels=uv,
                      target=cli.demo.DEMO_TARGET)
            for i, uv in enumerate(uvs)]
    corners = tmp_path / "corners.json"
    save_corners(dets, corners)
    out = tmp_path / "camera.yaml"
    buf, err = _io.StringIO(), _io.StringIO()
    with contextlib.redirect_stdout(buf), contextlib.redirect_stderr(err):
        code = cli.main(["calibrate", "--corners", str(corners), "--profile", "--json",
                         "-o", str(out)])
    assert code == 0, err.getvalue()
    d = json.loads(buf.getvalue())
    assert set(d["profile_interval"]) == set(d["std"])
    for n, (lo, hi) in d["profile_interval"].items():
        v = d["camera"]["parameters"][n]
        assert lo < v < hi
        assert abs((hi - lo) / (4 * d["std"][n]) - 1) < 0.1
    cal = camcal.io.load_camera_file(out).calibration
    assert cal["profile_interval"] == d["profile_interval"]
    assert set(cal["profile_interval_views"]) == set(d["std"])

    buf = _io.StringIO()
    with contextlib.redirect_stdout(buf), contextlib.redirect_stderr(_io.StringIO()):
        assert cli.main(["calibrate", "--corners", str(corners), "--profile"]) == 0
    assert "profile +-2 sigma" in buf.getvalue()
    buf = _io.StringIO()
    with contextlib.redirect_stdout(buf), contextlib.redirect_stderr(_io.StringIO()):
        assert cli.main(["show", str(out)]) == 0
    assert "profile +-2 sigma" in buf.getvalue()


@pytest.mark.parametrize("model, fix", [("fisheye", ("skew",)), ("ds", ("skew",)),
                                        ("opencv5", ("skew", "aspect"))])
def test_other_models_and_a_fixed_aspect_ratio_give_the_linearised_interval(model, fix):
    # well-determined scenes: the profile interval is the Wald one within a few percent (with
    # the aspect ratio fixed, fx and fy are held together, so neither walks off unbounded)
    cam = camcal.Camera(model, params=camcal.models.get(model).example, image_size=(640, 480))
    obj = board_points()
    uvs = observe(cam, obj, random_poses(cam, obj, 15, seed=2), 0.2, seed=3)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        res = camcal.calibrate([obj] * 15, uvs, (640, 480), model=model, fix=fix, profile=True)
    assert set(res.profile_interval) == set(res.std)
    for n, (lo, hi) in res.profile_interval.items():
        assert abs((hi - lo) / (4 * res.std[n]) - 1) < 0.05, (n, lo, hi, res.std[n])


def test_report_shows_the_profile_intervals(curved, tmp_path):
    _, _, (res, _) = curved
    path = tmp_path / "report.html"
    res.report(path)
    html = path.read_text()
    assert "profile +-2 sigma" in html and "unbounded" in html
    lo, hi = res.profile_interval["k2"]
    assert f"[{lo:.5g}, {hi:.5g}]" in html


def test_an_unbounded_side_shows_in_the_cli_table():
    # "[unbounded, ...]" would be a rich markup tag (and vanish) unless escaped
    from camcal.cli._common import _interval_text
    from camcal.cli._text import strip_markup

    assert strip_markup(_interval_text((float("nan"), 0.2953))) == "[unbounded, 0.2953]"
    assert strip_markup(_interval_text((-1.653, None))) == "[-1.653, unbounded]"
