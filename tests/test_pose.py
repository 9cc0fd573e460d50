"""Pose: X_dst = R X_src + t, named dst_from_src, against cv2 and 4x4 matrix algebra."""

from __future__ import annotations

import cv2
import numpy as np
import pytest

import camcal
from camcal import Pose
from camcal.errors import InputError


def random_pose(seed: int) -> Pose:
    rng = np.random.default_rng(seed)
    return Pose.from_rvec(rng.normal(size=3), rng.normal(size=3))


def test_from_rvec_matches_cv2_and_maps_world_to_camera():
    rvec, t = np.array([0.2, -0.5, 1.1]), np.array([0.3, -0.1, 2.0])
    pose = Pose.from_rvec(rvec, t)
    np.testing.assert_allclose(pose.R, cv2.Rodrigues(rvec)[0], atol=1e-15)
    X = np.random.default_rng(0).normal(size=(10, 3))
    np.testing.assert_allclose(pose.apply(X), X @ pose.R.T + t, atol=1e-15)
    # cv2.projectPoints with the identity camera sees the same camera-frame points
    uv, _ = cv2.projectPoints(X, rvec, t, np.eye(3), None)
    Xc = pose.apply(X)
    np.testing.assert_allclose(uv.reshape(-1, 2), Xc[:, :2] / Xc[:, 2:], atol=1e-12)
    np.testing.assert_allclose(pose.rvec, rvec, atol=1e-15)
    np.testing.assert_allclose(pose.params, np.r_[rvec, t], atol=1e-15)


def test_composition_reads_right_to_left():
    cam_from_rig, rig_from_world = random_pose(1), random_pose(2)
    cam_from_world = cam_from_rig @ rig_from_world
    np.testing.assert_allclose(
        cam_from_world.matrix, cam_from_rig.matrix @ rig_from_world.matrix, atol=1e-14
    )
    X = np.random.default_rng(3).normal(size=(5, 3))
    np.testing.assert_allclose(
        cam_from_world.apply(X), cam_from_rig.apply(rig_from_world.apply(X)), atol=1e-14
    )


def test_inverse_and_identity():
    pose = random_pose(4)
    for T in ((pose @ pose.inverse()).matrix, (pose.inverse() @ pose).matrix):
        np.testing.assert_allclose(T, np.eye(4), atol=1e-14)
    np.testing.assert_allclose(pose.inverse().matrix, np.linalg.inv(pose.matrix), atol=1e-13)
    np.testing.assert_array_equal(Pose.identity().matrix, np.eye(4))


def test_constructors_round_trip():
    pose = random_pose(5)
    for other in (
        Pose.from_matrix(pose.matrix),
        Pose.from_matrix(pose.matrix[:3]),
        Pose.from_params(pose.params),
        Pose.from_quaternion(pose.quaternion, pose.t),
    ):
        np.testing.assert_allclose(other.matrix, pose.matrix, atol=1e-14)


def test_apply_broadcasts():
    pose = random_pose(6)
    X = np.random.default_rng(7).normal(size=(2, 3, 3))
    out = pose.apply(X)
    assert out.shape == (2, 3, 3)
    np.testing.assert_allclose(out[1, 2], pose.R @ X[1, 2] + pose.t, atol=1e-15)
    assert pose.apply([1.0, 2.0, 3.0]).shape == (3,)


def test_bad_input():
    with pytest.raises(InputError, match="not a rotation matrix"):
        Pose(np.diag([1.0, 1.0, -1.0]), np.zeros(3))
    with pytest.raises(InputError, match="not a rotation matrix"):
        Pose(2 * np.eye(3), np.zeros(3))
    with pytest.raises(InputError, match="3 elements"):
        Pose.from_rvec([0.1, 0.2], [0, 0, 0])
    with pytest.raises(InputError, match="NaN or inf"):
        Pose.from_rvec([0.1, np.nan, 0.2], [0, 0, 0])
    with pytest.raises(InputError, match="4x4 or 3x4"):
        Pose.from_matrix(np.eye(3))
    with pytest.raises(InputError, match=r"\(\.\.\., 3\)"):
        random_pose(0).apply(np.zeros((4, 2)))
    with pytest.raises(TypeError):
        random_pose(0) @ np.eye(4)


def test_public_names():
    assert camcal.Pose is Pose


@pytest.mark.parametrize("thin", [1e-3, 1e-5, 1e-7, 0.0])
def test_plane_from_points_line_test_at_z0_matches_the_singular_values(thin):
    """Points at Z = 0 are tested for a line from their 2x2 scatter matrix; the verdict is the
    singular values' (s2 <= 1e-6 s1 is a line)."""
    from camcal.errors import DegenerateError
    from camcal.linear.pose import plane_from_points

    rng = np.random.default_rng(3)
    u = rng.uniform(-1, 1, 40)
    xy = np.c_[u, 0.5 * u + thin * rng.uniform(-1, 1, 40)] @ [[0.8, 0.6], [-0.6, 0.8]] + 3.0
    X = np.c_[xy, np.zeros(40)]
    s = np.linalg.svd(xy - xy.mean(axis=0), compute_uv=False)
    if s[1] <= 1e-6 * s[0]:
        with pytest.raises(DegenerateError, match="one line"):
            plane_from_points(X)
    else:
        pose = plane_from_points(X)
        np.testing.assert_array_equal(pose.R, np.eye(3))
        np.testing.assert_array_equal(pose.t, np.zeros(3))
