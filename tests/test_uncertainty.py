"""Uncertainty a user can trust: view-robust sigma against the jackknife, projection
uncertainty against a Monte Carlo, model-error evidence, model selection, cross-validation."""

from __future__ import annotations

import warnings

import numpy as np
import pytest
from _shared_data import dataset

import camcal
from camcal.errors import ModelErrorWarning
from camcal.synth import board_points, observe, random_poses

SIZE = (1280, 960)
CLEAN = camcal.Camera("opencv5", K=[[1000, 0, 645], [0, 1000, 480], [0, 0, 1]],
                      dist=[-0.2, 0.08, 0.001, -0.0005, -0.01], image_size=SIZE)
# A rational lens fitted with opencv5: the model is too lean at the image periphery.
LEAN = camcal.Camera("opencv8", K=[[1000, 0, 645], [0, 1000, 480], [0, 0, 1]],
                     dist=[-0.2, 0.08, 0.001, -0.0005, -0.01, 0.5, -0.2, 0.1], image_size=SIZE)


def scene(cam, seed, noise=0.3, n=25, poses=None):
    obj = board_points()
    if poses is None:
        poses = random_poses(cam, obj, n, seed=seed, tilt_deg=(0, 45), fill=(0.5, 0.9))
    return [obj] * len(poses), observe(cam, obj, poses, noise, seed=seed + 500), poses


def calibrate(objs, uvs, **kw):
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        res = camcal.calibrate(objs, uvs, SIZE, **kw)
    return res, [w for w in caught if issubclass(w.category, ModelErrorWarning)]


def test_view_robust_sigma_matches_the_jackknife_on_real_images():
    root = dataset("opencv_stereo_left_right") / "images"
    for cam in ("left", "right"):
        dets = camcal.detect(sorted(str(p) for p in root.glob(f"{cam}*.jpg")),
                             "chessboard:9x6:30", workers=1)
        res, _ = calibrate([d.object_points for d in dets], [d.pixels for d in dets],
                           fix=("skew", "k3"), jackknife=True)
        for p in ("fx", "fy", "cx", "cy", "k1", "k2"):
            ratio = res.std_views[p] / res.std_jackknife[p]
            assert 1 / 1.3 < ratio < 1.3, (cam, p, ratio)
            # the classical sigma is the one that is too small on real images
            assert res.std[p] < res.std_views[p], (cam, p)


def test_clean_data_two_sigmas_agree_and_no_model_error_warning():
    objs, uvs, _ = scene(CLEAN, 1)
    res, me = calibrate(objs, uvs)
    assert not me
    for p in ("fx", "fy", "cx", "cy"):
        assert 0.6 < res.std_views[p] / res.std[p] < 1.6


def test_lean_model_is_reported():
    objs, uvs, _ = scene(LEAN, 2)
    res, me = calibrate(objs, uvs)
    text = " ".join(str(w.message) for w in me)
    assert "opencv8" in text and res.model_error
    assert "structured beyond what noise explains" in text


def test_auto_picks_a_richer_model_for_a_rational_lens_and_opencv5_for_a_clean_one():
    objs, uvs, _ = scene(LEAN, 3)
    res, _ = calibrate(objs, uvs, model="auto")
    assert models_n(res.camera.model) >= models_n("opencv8")
    assert res.model_ranking and res.model_ranking[0]["model"]
    objs, uvs, _ = scene(CLEAN, 3)
    res, _ = calibrate(objs, uvs, model="auto")
    assert res.camera.model == "opencv5"


def models_n(name):
    return camcal.models.get(name).n_params


def test_projection_uncertainty_matches_a_monte_carlo():
    """Same poses, new noise: where the point seen at a pixel (tied to the mean of the boards)
    projects after each recalibration, against the predicted 1-sigma."""
    objs, uvs, poses = scene(CLEAN, 4)
    ref, _ = calibrate(objs, uvs)
    px = np.array([[645.0, 480.0], [100.0, 100.0], [1180.0, 860.0]])
    d = 0.6
    rays = CLEAN.unproject(px)
    # the true points, in each true board frame
    pts = [p.inverse().apply(d * rays) for p in poses]
    out = []
    for s in range(40):
        o, u, _ = scene(CLEAN, 1000 + s, poses=poses)
        res, _ = calibrate(o, u)
        cam_pts = np.mean([res.cam_from_board[k].apply(pts[k]) for k in range(len(poses))],
                          axis=0)
        out.append(res.camera.project(cam_pts))
    spread = np.sqrt(0.5 * np.sum(np.var(np.array(out), axis=0, ddof=1), axis=-1))
    pred = ref.projection_uncertainty(px, d)[:, 1]
    np.testing.assert_allclose(pred, spread, rtol=0.35)


def test_uncertainty_map_shape_and_bad_input():
    objs, uvs, _ = scene(CLEAN, 5)
    res, _ = calibrate(objs, uvs)
    px, sig = res.uncertainty_map(grid=(12, 8))
    assert px.shape == (8, 12, 2) and sig.shape == (8, 12, 2)
    assert np.all(sig[..., 0] >= sig[..., 1] - 1e-12)  # worst direction >= RMS
    with pytest.raises(camcal.errors.InputError):
        res.projection_uncertainty(px, distance=-1.0)
    with pytest.raises(camcal.errors.InputError):
        res.projection_uncertainty(px, which="other")


def test_cross_validation_of_clean_halves_is_near_one():
    objs, uvs, _ = scene(CLEAN, 6)
    res, me = calibrate(objs, uvs, cross_validate=True)
    assert 0.5 < res.cross_validation["ratio"] < 2.0
    assert res.cross_validation["dof"] == 9  # opencv5 less the skew
    assert not me


def test_cross_validation_of_lean_halves_warns():
    objs, uvs, _ = scene(LEAN, 6)
    res, me = calibrate(objs, uvs, cross_validate=True)
    assert res.cross_validation["ratio"] > 2.0
    assert any("two halves of the views" in str(w.message) and "opencv8" in str(w.message)
               for w in me)
