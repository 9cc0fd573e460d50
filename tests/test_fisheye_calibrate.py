"""Fisheye calibration on wide-angle synthetic data, up to and beyond 190 degrees field of view."""

from __future__ import annotations

import numpy as np
import pytest

import camcal
from camcal.calibration.initialise import initialise_fisheye
from camcal.calibration.views import check_views
from camcal.synth import wide_angle_views

SIZE = (1280, 960)
DIST = np.array([0.03, -0.01, 0.002, -0.0003])


def fisheye_scene(fov_deg: float, n_views=20, seed=0, noise=0.3):
    """Boards all around a fisheye whose image circle (radius 470 px) spans ``fov_deg``; a third
    of the views sit near the rim. Corners outside the image are not observed (partial views)."""
    th = np.deg2rad(fov_deg / 2)
    r_max = th * (1 + DIST[0] * th**2 + DIST[1] * th**4 + DIST[2] * th**6 + DIST[3] * th**8)
    f = 470.0 / r_max
    cam = camcal.Camera("fisheye", K=[[f, 0, 639.5], [0, f, 479.5], [0, 0, 1]], dist=DIST,
                        image_size=SIZE)
    objs, uvs = wide_angle_views(cam, fov_deg, n_views, seed, noise, within_fov=False)
    return cam, objs, uvs


@pytest.fixture(scope="module", params=[120.0, 190.0])
def calibrated(request):
    cam, objs, uvs = fisheye_scene(request.param)
    return request.param, cam, objs, uvs, camcal.calibrate(objs, uvs, SIZE, model="fisheye")


def test_converges_to_the_truth(calibrated):
    fov, cam, objs, _, res = calibrated
    assert res.success, res.message
    assert [s.name for s in res.stages][:2] == ["core start", "full"]
    assert 0.27 < res.sigma < 0.33
    for name, sigma in res.std.items():
        assert abs(res.camera[name] - cam[name]) < 4 * sigma, (fov, name)


def test_data_reach_beyond_90_degrees(calibrated):
    fov, cam, objs, uvs, res = calibrated
    rays = cam.unproject(np.concatenate(uvs))
    widest = np.rad2deg(np.arccos(np.clip(rays[:, 2], -1, 1))).max()
    assert widest > 0.45 * fov  # corners near the rim of the image circle are used
    if fov > 180:
        assert widest > 90.0


def test_start_does_not_assume_a_pinhole(calibrated):
    fov, cam, objs, uvs, res = calibrated
    views = check_views(objs, uvs, SIZE)
    init = initialise_fisheye(views, camcal.models.get("fisheye"), ("skew",), False)
    f0 = init.params[0]
    assert abs(f0 / cam["fx"] - 1) < 0.1  # the equidistant focal length, within 10 %
    assert len(init.poses) == len(objs)


def test_batched_focal_search_matches_the_per_view_construction():
    from camcal.calibration.initialise import (
        _equidistant_rays,
        _fisheye_scores,
        _orthonormality_error,
    )
    from camcal.linear.homography import ray_homography as _ray_homography

    cam, objs, uvs = fisheye_scene(150.0, n_views=4, seed=3)
    planes = [o[:, :2] for o in objs]
    centre = np.array([639.5, 479.5])
    fs = np.array([150.0, cam["fx"], 600.0])
    batched = _fisheye_scores(fs, planes, uvs, centre)
    loop = [sum(_orthonormality_error(_ray_homography(P, _equidistant_rays(u, f, centre)))
                for P, u in zip(planes, uvs, strict=True)) for f in fs]
    np.testing.assert_allclose(batched, loop, rtol=1e-6, atol=1e-12)
    assert np.argmin(batched) == 1  # the true focal length scores best
