"""camcal.calibrate on synthetic scenes: against ground truth, OpenCV, and bad input."""

from __future__ import annotations

import warnings

import cv2
import numpy as np
import pytest

import camcal
from camcal.calibration.views import check_views, resolve_fix
from camcal.errors import DegenerateError, InputError
from camcal.geometry import so3
from camcal.synth import board_points, observe, random_poses

SIZE = (1280, 960)
TRUE = camcal.Camera("opencv5", K=[[1000, 0, 640], [0, 1000, 480], [0, 0, 1]],
                     dist=[-0.2, 0.08, 0.001, -0.0005, -0.01], image_size=SIZE)


def scene(n_views=12, noise=0.3, seed=3, camera=TRUE, **kw):
    obj = board_points()
    poses = random_poses(camera, obj, n_views, seed=seed, **kw)
    uvs = observe(camera, obj, poses, noise, seed=seed + 100)
    return [obj] * n_views, uvs, poses


@pytest.fixture(scope="module")
def clean():
    objs, uvs, poses = scene()
    return objs, uvs, poses, camcal.calibrate(objs, uvs, SIZE)


def test_recovers_ground_truth_within_its_sigma(clean):
    _, _, poses, res = clean
    assert res.success
    assert res.covariance_names == ("fx", "fy", "cx", "cy", "k1", "k2", "p1", "p2", "k3")
    for name, sigma in res.std.items():
        assert abs(res.camera[name] - TRUE[name]) < 4 * sigma, name
    assert res.camera["skew"] == 0.0 and "skew" not in res.std
    assert 0.27 < res.sigma < 0.33  # the 0.3 px noise, estimated from the residuals
    for est, true in zip(res.cam_from_board, poses, strict=True):
        assert np.linalg.norm(so3.log(est.R @ true.R.T)) < 2e-3
        assert np.linalg.norm(est.t - true.t) < 2e-3


def test_same_optimum_as_opencv(clean):
    objs, uvs, _, res = clean
    rms, K, d, _, _ = cv2.calibrateCamera(objs, [u.reshape(-1, 1, 2) for u in uvs], SIZE,
                                          None, None)
    assert res.rms == pytest.approx(rms, rel=1e-6)
    ref = np.r_[K[0, 0], K[1, 1], K[0, 2], K[1, 2], K[0, 1], d.ravel()[:5]]
    for k, name in enumerate(res.camera.param_names):
        if name in res.std:
            assert abs(res.camera.params[k] - ref[k]) < 0.01 * res.std[name], name


def test_rms_residuals_and_covariance_are_consistent(clean):
    objs, uvs, _, res = clean
    sq = np.concatenate([np.sum(r**2, axis=1) for r in res.residuals])
    assert res.rms == pytest.approx(np.sqrt(sq.mean()), rel=1e-12)
    np.testing.assert_allclose(res.per_view_rms,
                               [np.sqrt(np.mean(np.sum(r**2, 1))) for r in res.residuals])
    np.testing.assert_allclose(res.residuals[2],
                               res.camera.project(objs[2], res.cam_from_board[2]) - uvs[2])
    np.testing.assert_allclose([res.std[n] for n in res.covariance_names],
                               np.sqrt(np.diag(res.covariance)))
    np.testing.assert_allclose(res.covariance, res.covariance.T)
    text = str(res)
    assert "fx" in text and "+-" in text and "skew" in text and "(fixed)" in text


def test_fix_semantics(clean):
    objs, uvs, _, _ = clean
    lens = camcal.models.get("opencv5")
    assert resolve_fix(lens, ("tangential", "k3")) == (("p1", "p2", "k3"), False)
    assert resolve_fix(lens, ("aspect",)) == ((), True)
    with pytest.raises(InputError, match="valid names are:.*principal_point.*k1"):
        resolve_fix(lens, ("kappa",))
    # A given fix replaces the default: the skew is estimated now, the tangential terms not.
    res = camcal.calibrate(objs, uvs, SIZE, fix=("tangential",))
    assert "skew" in res.std and abs(res.camera["skew"]) < 4 * res.std["skew"]
    assert res.camera["p1"] == 0 and res.camera["p2"] == 0 and "p1" not in res.std
    res = camcal.calibrate(objs, uvs, SIZE, fix=("skew", "principal_point", "k3"))
    assert (res.camera["cx"], res.camera["cy"]) == (639.5, 479.5)
    assert res.camera["k3"] == 0 and set(res.std) == {"fx", "fy", "k1", "k2", "p1", "p2"}
    start = TRUE.with_params(np.r_[1000.0, 990.0, TRUE.params[2:]])
    res = camcal.calibrate(objs, uvs, SIZE, fix=("skew", "aspect"), initial_camera=start)
    assert res.camera["fx"] / res.camera["fy"] == pytest.approx(1000 / 990, rel=1e-12)
    assert res.std["fx"] / res.std["fy"] == pytest.approx(1000 / 990, rel=1e-6)


def test_outliers_are_found_and_do_not_bias(clean):
    objs, uvs, _, ref = clean
    rng = np.random.default_rng(5)
    dirty, bad = [], set()
    for i, uv in enumerate(uvs):
        uv = uv.copy()
        k = rng.choice(len(uv), size=round(0.05 * len(uv)), replace=False)
        ang = rng.uniform(0, 2 * np.pi, k.size)
        uv[k] += np.c_[np.cos(ang), np.sin(ang)] * rng.uniform(5, 50, k.size)[:, None]
        dirty.append(np.clip(uv, 0, [SIZE[0] - 1, SIZE[1] - 1]))
        bad |= {(i, int(j)) for j in k}
    plain = camcal.calibrate(objs, dirty, SIZE, reject=False)
    assert max(abs(plain.camera[n] - ref.camera[n]) / s for n, s in ref.std.items()) > 5
    for robust in ("huber", None):
        res = camcal.calibrate(objs, dirty, SIZE, robust=robust)
        for n, s in ref.std.items():
            assert abs(res.camera[n] - ref.camera[n]) < 2 * s, (robust, n)
        found = {(o.view, o.index) for o in res.outliers}
        assert found == bad
        assert all("robust sigma" in o.reason for o in res.outliers)


def test_cauchy_without_rejection(clean):
    objs, uvs, _, ref = clean
    dirty = [u.copy() for u in uvs]
    for u in dirty:
        u[::17] += 30.0
    res = camcal.calibrate(objs, dirty, SIZE, robust="cauchy", reject=False)
    assert any(s.name.startswith("robust cauchy") for s in res.stages)
    for n, s in ref.std.items():
        assert abs(res.camera[n] - ref.camera[n]) < 2 * s, n


def test_a_view_that_cannot_be_initialised_is_dropped(clean):
    objs, uvs, _, _ = clean
    objs = list(objs)
    uvs = list(uvs)
    objs[3], uvs[3] = objs[3][:3], uvs[3][:3]
    line = np.c_[np.linspace(0, 0.2, 8), np.zeros(8), np.zeros(8)]
    objs[5], uvs[5] = line, TRUE.project(line, camcal.Pose.from_rvec([0.1, 0.2, 0], [0, 0, 1]))
    with pytest.warns(UserWarning, match="view 3 dropped: only 3 points"):
        res = camcal.calibrate(objs, uvs, SIZE)
    assert res.cam_from_board[3] is None and res.cam_from_board[5] is None
    assert np.isnan(res.per_view_rms[3]) and np.all(np.isnan(res.residuals[5]))
    reasons = {o.view: o.reason for o in res.outliers if o.index is None}
    assert "at least 4" in reasons[3] and "homography" in reasons[5]
    assert res.success


def test_higher_models_converge_stage_by_stage():
    cam = camcal.Camera("opencv8", K=TRUE.K,
                        dist=[0.3, -0.1, 0.0005, 0.0003, 0.01, 0.6, -0.05, 0.05], image_size=SIZE)
    objs, uvs, _ = scene(n_views=15, noise=0.2, seed=11, camera=cam)
    with warnings.catch_warnings():
        # k1..k6 of the rational model are nearly dependent over a 10x7 board: a warning is due
        warnings.simplefilter("ignore")
        res = camcal.calibrate(objs, uvs, SIZE, model="opencv8")
    assert [s.name for s in res.stages][:2] == ["radial start", "full"]
    assert res.success and res.rms < 0.3
    for n in ("fx", "fy", "cx", "cy"):
        assert abs(res.camera[n] - cam[n]) < 4 * res.std[n]
    # the distortion itself is what matters: the same pixels over the image
    uv = np.stack(np.meshgrid(np.linspace(128, 1152, 9), np.linspace(96, 864, 7)),
                  -1).reshape(-1, 2)
    rays, ok = cam.unproject(uv, return_ok=True)
    assert ok.sum() > 40
    assert np.abs(res.camera.project(rays[ok]) - uv[ok]).max() < 1.0


def test_non_coplanar_rig_views():
    rng = np.random.default_rng(1)
    cube = rng.uniform(-0.15, 0.15, (60, 3))
    cam = camcal.Camera("opencv4", K=[[800, 0, 320], [0, 810, 240], [0, 0, 1]],
                        dist=[-0.1, 0.02, 0, 0], image_size=(640, 480))
    poses = [camcal.Pose.from_rvec(rng.normal(0, 0.3, 3), [rng.normal(0, 0.05), 0, 1.0])
             for _ in range(3)]
    uvs = observe(cam, cube, poses, 0.2, seed=2)
    res = camcal.calibrate([cube] * 3, uvs, (640, 480), model="opencv4",
                           fix=("skew", "tangential"))
    assert res.success and res.rms < 0.3
    for n in ("fx", "fy", "cx", "cy", "k1"):
        assert abs(res.camera[n] - cam[n]) < 4 * res.std[n], n


def test_fronto_parallel_views_warn_about_the_focal_length():
    objs, uvs, _ = scene(n_views=8, seed=3, tilt_deg=(0.0, 0.0), roll_deg=20)
    pattern = r"do not determine .*fx.*fy|fx is poorly determined"
    with pytest.warns(UserWarning, match=pattern) as rec:
        res = camcal.calibrate(objs, uvs, SIZE)
    msgs = [str(w.message) for w in rec]
    assert any("Zhang's closed form could not determine the focal length" in m for m in msgs)
    assert any(m in res.warnings for m in msgs)


def test_bad_input_gives_clear_errors(clean):
    objs, uvs, _, _ = clean
    with pytest.raises(InputError, match="object_points has 12 views but image_points has 11"):
        camcal.calibrate(objs, uvs[:11], SIZE)
    nan = [u.copy() for u in uvs]
    nan[2][5, 0] = np.nan
    with pytest.raises(InputError, match=r"image_points\[2\] holds NaN"):
        camcal.calibrate(objs, nan, SIZE)
    with pytest.raises(InputError, match="outside the 960x1280 image"):
        camcal.calibrate(objs, uvs, (960, 1280))
    with pytest.raises(InputError, match="image_size"):
        camcal.calibrate(objs, uvs, (1280.5, 960))
    with pytest.raises(InputError, match=r"image_points\[1\] has 69 points but object_points"):
        camcal.calibrate(objs, [uvs[0], uvs[1][:-1]] + uvs[2:], SIZE)
    with pytest.raises(InputError, match="unknown lens model"):
        camcal.calibrate(objs, uvs, SIZE, model="opencv6")
    with pytest.raises(InputError, match="list with one"):
        camcal.calibrate(objs[0], uvs[0], SIZE)
    with pytest.raises(InputError, match="valid losses"):
        camcal.calibrate(objs, uvs, SIZE, robust="tukey")
    with pytest.raises(DegenerateError, match="lie on one line"):
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            camcal.calibrate([o[:3] for o in objs], [u[:3] for u in uvs], SIZE)
    views = check_views([o[:, :2] for o in objs], [u.reshape(-1, 1, 2) for u in uvs], SIZE)
    assert views.object_points[0].shape == (70, 3) and views.image_points[0].shape == (70, 2)


def test_planar_target_not_at_z0_gives_the_same_camera(clean):
    objs, uvs, _, ref = clean
    # the same board, described in a frame where it is not the plane Z = 0
    move = camcal.Pose.from_rvec([0.3, -1.2, 0.4], [0.1, 0.2, -0.5])
    moved = [move.apply(o) for o in objs]
    res = camcal.calibrate(moved, uvs, SIZE)
    assert res.rms == pytest.approx(ref.rms, rel=1e-9)
    for n, s in ref.std.items():
        assert abs(res.camera[n] - ref.camera[n]) < 1e-3 * s, n
    for a, b in zip(res.cam_from_board, ref.cam_from_board, strict=True):
        composed = b @ move.inverse()  # cam_from_moved = cam_from_board @ board_from_moved
        np.testing.assert_allclose(a.R, composed.R, atol=1e-6)
        np.testing.assert_allclose(a.t, composed.t, atol=1e-6)


def test_single_planar_view():
    cam = camcal.Camera("pinhole", K=[[1000, 0, 639.5], [0, 1000, 479.5], [0, 0, 1]],
                        image_size=SIZE)
    objs, uvs, _ = scene(n_views=1, noise=0.0, seed=8, camera=cam)
    res = camcal.calibrate(objs, uvs, SIZE, model="pinhole", fix=("skew", "principal_point"))
    assert res.success and res.rms < 1e-6
    assert res.camera["fx"] == pytest.approx(1000, rel=1e-6)


def test_batched_homographies_match_camcal_homography():
    from camcal.linear.homography import homographies

    objs, uvs, _ = scene(n_views=6, noise=0.0, seed=21,
                         camera=camcal.Camera("pinhole", K=TRUE.K, image_size=SIZE))
    planes = [o[:, :2] for o in objs]
    line = [np.c_[np.linspace(0, 1, 9), np.zeros(9)]]
    Hs, why = homographies(planes, uvs)
    assert not any(why)
    for i, H in enumerate(Hs):
        np.testing.assert_allclose(H, camcal.homography(planes[i], uvs[i]), rtol=1e-8, atol=1e-10)
    noisy = [u + np.random.default_rng(i).normal(0, 0.3, u.shape) for i, u in enumerate(uvs)]
    Hs, _ = homographies(planes, noisy)
    for i, H in enumerate(Hs):
        ref = camcal.homography(planes[i], noisy[i])
        # two estimators of the same homography: their images of the board agree to noise level
        p = np.c_[planes[i], np.ones(len(planes[i]))]
        a, b = p @ H.T, p @ ref.T
        assert np.abs(a[:, :2] / a[:, 2:] - b[:, :2] / b[:, 2:]).max() < 0.2
    Hs, why = homographies(line, [uvs[0][:9]])
    assert Hs[0] is None and "one line" in why[0]
