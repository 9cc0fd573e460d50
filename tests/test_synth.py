"""Tests of camcal.synth: scene generation and exact observations."""

import cv2
import numpy as np
import pytest

import camcal
from camcal.errors import InputError
from camcal.synth import in_image, observe, random_poses


def _board(cols=9, rows=6, square=0.025):
    g = np.mgrid[0:cols, 0:rows].T.reshape(-1, 2) * square
    return np.hstack([g, np.zeros((g.shape[0], 1))])


@pytest.fixture(scope="module")
def cam():
    K = np.array([[800.0, 0, 319.5], [0, 810.0, 239.5], [0, 0, 1]])
    return camcal.Camera("pinhole", K=K, image_size=(640, 480))


def test_random_poses_are_seeded_and_in_view(cam):
    X = _board()
    a = random_poses(cam, X, 12, seed=3)
    b = random_poses(cam, X, 12, seed=3)
    c = random_poses(cam, X, 12, seed=4)
    assert len(a) == 12
    assert all(np.allclose(p.matrix, q.matrix) for p, q in zip(a, b, strict=True))
    assert not np.allclose(a[0].matrix, c[0].matrix)
    for p in a:
        uv = cam.project(X, p)
        assert np.all(in_image(uv, cam.image_size, margin=10.0))
        # tilt = angle between the board normal and the optical axis
        tilt = np.degrees(np.arccos(p.R[2, 2]))
        assert 10.0 - 1e-9 <= tilt <= 50.0 + 1e-9
        assert np.all(p.apply(X)[:, 2] > 0)


def test_random_poses_cover_the_image(cam):
    X = _board()
    poses = random_poses(cam, X, 9, seed=0)
    uv = np.concatenate(observe(cam, X, poses))
    w, h = cam.image_size
    hist, _, _ = np.histogram2d(uv[:, 0], uv[:, 1], bins=3, range=[[0, w], [0, h]])
    assert np.all(hist > 0), hist  # every ninth of the image holds corners


def test_observe_matches_opencv_projection(cam):
    X = _board()
    poses = random_poses(cam, X, 4, seed=1)
    dist = np.zeros(5)
    for pose, uv in zip(poses, observe(cam, X, poses), strict=True):
        ref, _ = cv2.projectPoints(X, pose.rvec, pose.t, cam.K, dist)
        np.testing.assert_allclose(uv, ref.reshape(-1, 2), atol=1e-9)


def test_observe_noise_statistics(cam):
    X = _board(20, 20, 0.005)
    poses = random_poses(cam, X, 3, seed=2)
    exact = observe(cam, X, poses)
    noisy = observe(cam, X, poses, noise_px=0.5, seed=7)
    again = observe(cam, X, poses, noise_px=0.5, seed=7)
    d = np.concatenate(noisy) - np.concatenate(exact)
    assert abs(d.std() - 0.5) < 0.03
    assert abs(d.mean()) < 0.03
    assert np.array_equal(np.concatenate(noisy), np.concatenate(again))


def test_observe_outside_raises_unless_allowed(cam):
    X = _board()
    far_left = camcal.Pose.from_rvec([0, 0, 0], [-1.0, 0, 1.0])
    with pytest.raises(InputError, match="outside"):
        observe(cam, X, [far_left])
    uv = observe(cam, X, [far_left], allow_outside=True)[0]
    assert uv.shape == (54, 2) and np.all(uv[:, 0] < 0)


def test_random_poses_bad_input(cam):
    X = _board()
    with pytest.raises(InputError):
        random_poses(cam, X, 0)
    with pytest.raises(InputError):
        random_poses(camcal.Camera("pinhole", K=cam.K), X, 3)  # no image size
    with pytest.raises(InputError):
        random_poses(cam, np.zeros((5, 2)), 3)
    with pytest.raises(camcal.errors.DegenerateError):
        random_poses(cam, X * 1000, 2, fill=(5.0, 6.0), max_tries=20)
