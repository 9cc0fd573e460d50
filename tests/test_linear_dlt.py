"""DLT and the decomposition of M: exact recovery, normalisation, OpenCV agreement, bad input."""

import cv2
import numpy as np
import pytest

from camcal.errors import DegenerateError, InputError
from camcal.geometry.pose import Pose
from camcal.linear.dlt import compose_projection, decompose_projection, dlt, projection_system

K_SKEW = np.array([[820.0, 3.5, 330.0], [0.0, 790.0, 245.0], [0.0, 0.0, 1.0]])
K_ZERO = np.array([[820.0, 0.0, 330.0], [0.0, 790.0, 245.0], [0.0, 0.0, 1.0]])
POSE = Pose.from_rvec([0.3, -0.2, 0.1], [0.1, -0.05, 2.0])


def project(M, X):
    p = np.c_[X, np.ones(len(X))] @ M.T
    return p[:, :2] / p[:, 2:]


@pytest.fixture(scope="module")
def cube():
    rng = np.random.default_rng(0)
    return rng.uniform(-0.5, 0.5, (30, 3))


def rel(a, b):
    return np.abs(a - b).max() / np.abs(b).max()


@pytest.mark.parametrize("normalize", [True, False])
def test_dlt_noise_free(cube, normalize):
    M = compose_projection(K_SKEW, POSE)
    Me = dlt(cube, project(M, cube), normalize=normalize)
    assert np.isclose(np.linalg.norm(Me), 1.0)
    assert rel(Me * np.sign(Me[2, 3]) * np.linalg.norm(M), M) < 1e-9
    K, pose = decompose_projection(Me)
    assert rel(K, K_SKEW) < 1e-9
    assert np.abs(pose.R - POSE.R).max() < 1e-9
    assert rel(pose.t, POSE.t) < 1e-9


def test_dlt_six_points_minimal(cube):
    M = compose_projection(K_SKEW, POSE)
    K, pose = decompose_projection(dlt(cube[:6], project(M, cube[:6])))
    assert rel(K, K_SKEW) < 1e-8
    assert rel(pose.t, POSE.t) < 1e-8


def test_dlt_sign_puts_points_in_front(cube):
    M = compose_projection(K_SKEW, POSE)
    Me = dlt(cube, project(-M, cube))
    depth = np.c_[cube, np.ones(len(cube))] @ Me[2]
    assert np.all(depth > 0)


def test_decompose_any_scale_and_sign():
    M = compose_projection(K_SKEW, POSE)
    for s in (1.0, -1.0, 1e-4, -3e5):
        K, pose = decompose_projection(s * M)
        assert rel(K, K_SKEW) < 1e-12
        np.testing.assert_allclose(pose.R, POSE.R, atol=1e-12)
        np.testing.assert_allclose(pose.t, POSE.t, atol=1e-12)
        np.testing.assert_allclose(compose_projection(K, pose), M, rtol=1e-12, atol=1e-9)


def test_zero_skew_closed_form_agrees_with_rq():
    M = compose_projection(K_ZERO, POSE)
    K1, p1 = decompose_projection(M, method="rq")
    K2, p2 = decompose_projection(M, method="forsyth-ponce-zero-skew")
    assert rel(K1, K_ZERO) < 1e-12
    np.testing.assert_allclose(K2, K1, rtol=1e-12, atol=1e-9)
    np.testing.assert_allclose(p2.R, p1.R, atol=1e-12)
    np.testing.assert_allclose(p2.t, p1.t, atol=1e-12)


def test_zero_skew_closed_form_ignores_skew():
    K2, _ = decompose_projection(compose_projection(K_SKEW, POSE), "forsyth-ponce-zero-skew")
    assert K2[0, 1] == 0.0  # documented: only "rq" keeps the skew
    assert abs(K2[0, 0] - 820.0) > 1e-6


def test_decompose_agrees_with_opencv():
    rng = np.random.default_rng(5)
    for _ in range(5):
        pose = Pose.from_rvec(rng.normal(0, 1, 3), rng.normal(0, 1, 3))
        # OpenCV keeps the sign it is given (negative focal lengths for -M); camcal fixes it,
        # tested above, so compare on a positively scaled M
        M = 2.5 * compose_projection(K_SKEW, pose)
        K, est = decompose_projection(M)
        Kcv, Rcv, Ccv = cv2.decomposeProjectionMatrix(M)[:3]
        np.testing.assert_allclose(K, Kcv / Kcv[2, 2], rtol=1e-10, atol=1e-8)
        np.testing.assert_allclose(est.R, Rcv, atol=1e-10)
        centre = Ccv[:3, 0] / Ccv[3, 0]
        np.testing.assert_allclose(-est.R.T @ est.t, centre, atol=1e-9)


def noisy_views(seed, n_trials=10):
    rng = np.random.default_rng(seed)
    M = compose_projection(K_SKEW, Pose(POSE.R, POSE.t * 1000.0))  # world in mm
    for _ in range(n_trials):
        X = rng.uniform(-500, 500, (40, 3))
        yield X, project(M, X) + rng.normal(0, 0.5, (40, 2))


def test_normalisation_makes_dlt_invariant_to_world_frame_on_noisy_data():
    # Hartley's normalisation makes the estimate independent of the choice of world origin and
    # unit; the plain DLT is not (its algebraic error weights the entries of M unevenly).
    offset = np.array([4000.0, -3000.0, 2500.0])
    d_norm, d_plain = [], []
    for X, uv in noisy_views(2):
        for normalize, out in ((True, d_norm), (False, d_plain)):
            a = project(dlt(X, uv, normalize=normalize), X)
            b = project(dlt(X + offset, uv, normalize=normalize), X + offset)
            out.append(np.abs(a - b).max())
    assert max(d_norm) < 1e-8
    assert np.median(d_plain) > 1e-4


def test_normalisation_conditions_w():
    X, uv = next(noisy_views(3, 1))
    cond_plain = np.linalg.cond(projection_system(X, uv))
    Xn = (X - X.mean(0)) * np.sqrt(3) / np.linalg.norm(X - X.mean(0), axis=1).mean()
    un = (uv - uv.mean(0)) * np.sqrt(2) / np.linalg.norm(uv - uv.mean(0), axis=1).mean()
    cond_norm = np.linalg.cond(projection_system(Xn, un))
    assert cond_plain > 1e4 * cond_norm


def test_noisy_reprojection_near_noise_level():
    for X, uv in noisy_views(4, 3):
        rms = np.sqrt(np.mean((project(dlt(X, uv), X) - uv) ** 2))
        assert 0.3 < rms < 0.6


# --- bad input -------------------------------------------------------------------------


def test_too_few_points(cube):
    M = compose_projection(K_SKEW, POSE)
    with pytest.raises(DegenerateError, match="at least 6"):
        dlt(cube[:5], project(M, cube[:5]))


def test_coplanar_points(cube):
    X = cube.copy()
    X[:, 2] = 0.3
    M = compose_projection(K_SKEW, POSE)
    with pytest.raises(DegenerateError, match="one plane.*planar method"):
        dlt(X, project(M, X))


def test_tilted_plane_is_coplanar_too(cube):
    X = cube.copy()
    X[:, 2] = 0.2 * X[:, 0] - 0.5 * X[:, 1] + 0.1
    M = compose_projection(K_SKEW, POSE)
    with pytest.raises(DegenerateError, match="one plane"):
        dlt(X, project(M, X))


def test_nearly_coplanar_points(cube):
    X = cube.copy()
    X[:, 2] = 0.3 + 1e-8 * np.random.default_rng(9).normal(size=len(X))
    M = compose_projection(K_SKEW, POSE)
    with pytest.raises(DegenerateError, match="one plane"):
        dlt(X, project(M, X))


def test_collinear_points():
    X = np.outer(np.linspace(-1, 1, 10), [1.0, 2.0, 0.5])
    M = compose_projection(K_SKEW, POSE)
    with pytest.raises(DegenerateError, match="one line"):
        dlt(X, project(M, X))


def test_nan_and_lengths(cube):
    M = compose_projection(K_SKEW, POSE)
    uv = project(M, cube)
    with pytest.raises(InputError, match="30.*29|29.*30"):
        dlt(cube[:-1], uv)
    uv[2, 0] = np.nan
    with pytest.raises(InputError, match="NaN"):
        dlt(cube, uv)
    with pytest.raises(InputError, match=r"\(\.\.\., 3\)"):
        dlt(cube[:, :2], uv)


def test_decompose_bad_input():
    with pytest.raises(InputError, match="shape"):
        decompose_projection(np.eye(3))
    with pytest.raises(InputError, match="unknown method"):
        decompose_projection(compose_projection(K_SKEW, POSE), method="qr")
    with pytest.raises(DegenerateError, match="singular"):
        decompose_projection(np.hstack([np.ones((3, 3)), np.ones((3, 1))]))
