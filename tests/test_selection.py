"""Cross-validation halves and model selection: the warm-started fits reach the minimum a
calibration from scratch reaches, the halves' statistic is the normalised difference it claims
to be, and only models of the data's kind are candidates."""

from __future__ import annotations

import warnings

import numpy as np
import pytest

import camcal
from camcal.calibration import selection
from camcal.calibration.options import CalibrationOptions, CameraSpec
from camcal.calibration.start import fit_camera
from camcal.calibration.views import check_views
from camcal.synth import board_points, observe, random_poses

SIZE = (1280, 960)
CLEAN = camcal.Camera("opencv5", K=[[1000, 0, 645], [0, 1000, 480], [0, 0, 1]],
                      dist=[-0.2, 0.08, 0.001, -0.0005, -0.01], image_size=SIZE)
LEAN = camcal.Camera("opencv8", K=[[1000, 0, 645], [0, 1000, 480], [0, 0, 1]],
                     dist=[-0.2, 0.08, 0.001, -0.0005, -0.01, 0.5, -0.2, 0.1], image_size=SIZE)


OBJ = board_points()


def full_fit(cam, seed, model="opencv5"):
    poses = random_poses(cam, OBJ, 25, seed=seed, tilt_deg=(0, 45), fill=(0.5, 0.9))
    uvs = observe(cam, OBJ, poses, 0.3, seed=seed + 500)
    views = check_views([OBJ] * 25, uvs, SIZE)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        fitted = fit_camera(views, CameraSpec("camera", model), CalibrationOptions()).fitted
    return views, uvs, fitted


def scratch(uvs, ids, model="opencv5"):
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        return camcal.calibrate([OBJ] * len(ids), [uvs[i] for i in ids], SIZE, model=model)


@pytest.fixture(scope="module")
def clean():
    return full_fit(CLEAN, 11)


def test_warm_half_reaches_the_minimum_of_a_calibration_from_scratch(clean):
    views, uvs, fitted = clean
    ia, _ = selection.split_views(views)
    warm = selection.fit_subset(selection.restrict(fitted.sol, ia), fitted.loss)
    cold = scratch(uvs, ia)
    assert not cold.outliers  # clean data: the same corners
    # equal to far below their uncertainty (both stop at the solver's convergence tolerance)
    for n, sd in cold.std.items():
        assert abs(warm.camera[n] - cold.camera[n]) < 1e-3 * sd, n
    # and the same predicted uncertainty (the classical one; the halves need no other)
    px = np.array([[100.0, 100.0], [640.0, 480.0], [1200.0, 900.0]])
    np.testing.assert_allclose(warm.projection.covariance(px),
                               cold.projection.covariance(px), rtol=1e-4)


def test_richer_model_warm_started_from_the_baseline_reaches_its_own_minimum():
    views, uvs, fitted = full_fit(LEAN, 12)
    ia, _ = selection.split_views(views)
    lens = camcal.models.get("opencv8")
    start = selection.with_model(fitted.sol, lens, ("skew",))
    # the extra coefficients start at zero: the same projection as the baseline's
    p5 = dict(zip(fitted.sol.cameras[0].lens.param_names, fitted.sol.cameras[0].params,
                  strict=True))
    for n, v in zip(lens.param_names, start.cameras[0].params, strict=True):
        assert v == p5.get(n, 0.0)
    warm = selection.fit_subset(selection.restrict(start, ia), fitted.loss)
    cold = scratch(uvs, ia, "opencv8")
    for n in ("fx", "fy", "cx", "cy"):
        assert abs(warm.camera[n] - cold.camera[n]) < 1e-3 * cold.std[n], n
    # the same lens (its rational coefficients trade off along an undetermined combination):
    # the rays of a grid of pixels agree to well under 0.01 px at f = 1000 px
    px = camcal.grid.image_grid(SIZE, (8, 6)).reshape(-1, 2)
    dv = warm.camera.unproject(px) - cold.camera.unproject(px)
    assert np.mean(np.isfinite(dv[:, 0])) > 0.9
    assert np.nanmax(np.abs(dv)) * 1000 < 0.01


def test_joint_factor_is_the_joint_covariance(clean):
    views, _, fitted = clean
    half = selection.fit_subset(selection.restrict(fitted.sol, range(12)), fitted.loss)
    px = np.array([[10.0, 20.0], [640.0, 480.0], [1000.0, 100.0], [300.0, 900.0]])
    for d in (None, 0.7):
        A = half.projection.joint_factor(px, d).reshape(8, -1)
        J = half.projection.joint_covariance(px, d).reshape(8, 8)
        np.testing.assert_allclose(A @ A.T, J, rtol=1e-9, atol=1e-12 * np.abs(J).max())


def test_halves_statistic_removes_a_rotation_and_counts_the_intrinsics(clean):
    views, _, fitted = clean
    ia, ib = selection.split_views(views)
    ra = selection.fit_subset(selection.restrict(fitted.sol, ia), fitted.loss)
    # a camera against itself turned by a rotation: nothing left after the fitted rotation
    same = selection.compare_halves(ra, ra, SIZE)
    assert same.ratio < 1e-6 and same.difference_rms < 1e-6
    rb = selection.fit_subset(selection.restrict(fitted.sol, ib), fitted.loss)
    cv = selection.compare_halves(ra, rb, SIZE, (ia, ib))
    assert cv.dof == 9  # opencv5 with the skew fixed
    assert 0.5 < cv.ratio < 2.0
    assert cv.predicted_rms > 0 and np.isfinite(cv.ratio_pixel) and np.isfinite(cv.ratio_rms)


def test_model_error_halves_differ_beyond_their_uncertainty():
    views, _, fitted = full_fit(LEAN, 13)
    cv = selection.cross_validate(fitted, views)
    assert cv.ratio > 2.0, cv


def test_only_models_of_the_datas_kind_are_candidates(clean):
    _, _, fitted = clean
    names = selection.suitable_models(fitted, camcal.models.get("opencv5"))
    assert "opencv5" in names and "opencv8" in names
    assert all(camcal.models.get(n).initialisation == "perspective" for n in names)
    # every registered model the automatic choice may try (not the splined one, which needs
    # its own staged fit)
    assert set(selection.suitable_models(None, camcal.models.get("opencv5"))) == {
        n for n in camcal.models.names() if camcal.models.get(n).auto_select}
    assert not any(n.startswith("splined") for n in selection.suitable_models(
        None, camcal.models.get("opencv5")))
