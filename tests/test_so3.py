"""Rotations against cv2.Rodrigues and against exact ground truth near 0 and pi.

cv2.Rodrigues (vector -> matrix) is accurate everywhere, so camcal's matrices are held to it at
1e-12 at every angle. Its matrix -> vector direction loses digits near 0 and pi (it works from
the trace alone there), so camcal's inverse is checked against the known rotation vector at
those angles and against cv2 elsewhere.
"""

from __future__ import annotations

import cv2
import numpy as np
import pytest

from camcal.geometry import so3

ANGLES = [0.0, 1e-15, 1e-12, 1e-8, 1e-5, 1e-3, 0.0099, 0.0101, 0.3, 1.0, 2.0, 3.0,
          np.pi - 1e-3, np.pi - 1e-6, np.pi - 1e-9, np.pi]


def axes(n: int, seed: int) -> np.ndarray:
    v = np.random.default_rng(seed).normal(size=(n, 3))
    return v / np.linalg.norm(v, axis=1, keepdims=True)


def same_rotation_vector(a: np.ndarray, b: np.ndarray) -> float:
    """Distance between rotation vectors, treating r and -r as equal at angle pi."""
    d = np.abs(a - b).max()
    if np.linalg.norm(b) > np.pi - 1e-6:
        d = min(d, np.abs(a + b).max())
    return float(d)


@pytest.mark.parametrize("angle", ANGLES)
def test_matrix_matches_cv2_rodrigues(angle):
    for n in axes(10, 0):
        r = n * angle
        np.testing.assert_allclose(so3.rotvec_to_matrix(r), cv2.Rodrigues(r)[0], rtol=0, atol=1e-12)


@pytest.mark.parametrize("angle", ANGLES)
def test_exp_times_is_rodrigues_times_the_matrix(angle):
    """The solver's step ``exp(r) @ R``, batched, on both sides of the series' switch (every
    angle below it, and one of them above)."""
    n = axes(10, 2)
    R = np.stack([cv2.Rodrigues(v)[0] for v in axes(10, 3) * 1.3])
    for r in (n * angle, np.vstack([n[:9] * angle, [[0.0, 0.2, 0.0]]])):
        want = np.stack([cv2.Rodrigues(v)[0] @ Ri for v, Ri in zip(r, R, strict=True)])
        np.testing.assert_allclose(so3.exp_times(r, R), want, rtol=0, atol=1e-12)


@pytest.mark.parametrize("angle", ANGLES)
def test_rotvec_exact_at_all_angles(angle):
    """matrix_to_rotvec(rotvec_to_matrix(r)) == r, including near 0 and pi."""
    for n in axes(10, 1):
        r = n * angle
        back = so3.matrix_to_rotvec(so3.rotvec_to_matrix(r))
        assert same_rotation_vector(back, r) < 1e-12
        assert np.linalg.norm(back) <= np.pi + 1e-15


@pytest.mark.parametrize("angle", [0.05, 0.3, 1.0, 2.0, 3.0])
def test_rotvec_matches_cv2_away_from_0_and_pi(angle):
    for n in axes(10, 2):
        R = cv2.Rodrigues(n * angle)[0]
        ours = so3.matrix_to_rotvec(R)
        np.testing.assert_allclose(ours, cv2.Rodrigues(R)[0].ravel(), rtol=0, atol=1e-12)


def test_cv2_loses_digits_where_ours_does_not():
    """Documents why the ground truth is used near 0 and pi."""
    r = axes(1, 3)[0] * 1e-8
    R = so3.rotvec_to_matrix(r)
    assert np.abs(so3.matrix_to_rotvec(R) - r).max() < 1e-20
    assert np.abs(cv2.Rodrigues(R)[0].ravel() - r).max() > 1e-10


def test_batched_matches_single():
    r = axes(12, 4) * np.linspace(0, np.pi, 12)[:, None]
    R = so3.rotvec_to_matrix(r.reshape(3, 4, 3))
    assert R.shape == (3, 4, 3, 3)
    for i, ri in enumerate(r):
        np.testing.assert_array_equal(R.reshape(-1, 3, 3)[i], so3.rotvec_to_matrix(ri))
    back = so3.matrix_to_rotvec(R)
    assert back.shape == (3, 4, 3)


@pytest.mark.parametrize("angle", [0.0, 1e-9, 0.005, 0.5, 2.5, np.pi - 1e-5])
def test_rotation_jacobian_central_differences(angle):
    for n in axes(4, 5):
        r = n * angle + (0.0 if angle else 0.0)
        _, dR = so3.rotvec_to_matrix(r, jacobian=True)
        h = 1e-6
        for k in range(3):
            e = np.zeros(3)
            e[k] = h
            num = (so3.rotvec_to_matrix(r + e) - so3.rotvec_to_matrix(r - e)) / (2 * h)
            np.testing.assert_allclose(dR[..., k], num, rtol=0, atol=1e-9)


@pytest.mark.parametrize("angle", [0.0, 1e-9, 0.005, 0.5, 2.5, np.pi - 1e-5])
def test_left_jacobian(angle):
    """d (R(r) X) / d r = -[R X]_x J_l(r), checked by central differences."""
    X = np.array([0.3, -1.2, 2.0])
    for n in axes(4, 6):
        r = n * angle
        Jl = so3.left_jacobian(r)
        analytic = -so3.hat(so3.rotvec_to_matrix(r) @ X) @ Jl
        h = 1e-6
        num = np.stack(
            [(so3.rotvec_to_matrix(r + e) @ X - so3.rotvec_to_matrix(r - e) @ X) / (2 * h)
             for e in np.eye(3) * h],
            axis=-1,
        )
        np.testing.assert_allclose(analytic, num, rtol=0, atol=1e-9)


@pytest.mark.parametrize("angle", ANGLES)
def test_quaternion_round_trips(angle):
    for n in axes(6, 7):
        r = n * angle
        R = so3.rotvec_to_matrix(r)
        q = so3.matrix_to_quaternion(R)
        assert q[0] >= 0 and abs(np.linalg.norm(q) - 1) < 1e-15
        np.testing.assert_allclose(so3.quaternion_to_matrix(q), R, rtol=0, atol=1e-15 * 8)
        np.testing.assert_allclose(so3.rotvec_to_quaternion(r), q, rtol=0, atol=1e-14 * 8)
        assert same_rotation_vector(so3.quaternion_to_rotvec(q), r) < 1e-12


def test_quaternion_convention():
    """Hamilton, scalar first: 90 degrees about z is (cos 45, 0, 0, sin 45)."""
    q = so3.rotvec_to_quaternion([0.0, 0.0, np.pi / 2])
    np.testing.assert_allclose(q, [np.sqrt(0.5), 0.0, 0.0, np.sqrt(0.5)], atol=1e-15)
    R = so3.quaternion_to_matrix(q)
    np.testing.assert_allclose(R @ [1.0, 0.0, 0.0], [0.0, 1.0, 0.0], atol=1e-15)
    # q and -q are the same rotation; output is normalised to w >= 0
    np.testing.assert_allclose(so3.quaternion_to_matrix(-q), R, atol=1e-15)


def test_hat_is_cross_product():
    a, b = np.array([0.3, -0.2, 0.9]), np.array([-1.0, 0.5, 0.25])
    np.testing.assert_allclose(so3.hat(a) @ b, np.cross(a, b), atol=1e-16)
