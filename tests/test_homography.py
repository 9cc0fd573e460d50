"""camcal.homography: exact recovery, agreement with OpenCV, degeneracy and bad input."""

import cv2
import numpy as np
import pytest

from camcal.errors import CalibrationError, DegenerateError, InputError
from camcal.linear.homography import homography

H_TRUE = np.array([[812.0, 14.0, 330.0], [-9.0, 790.0, 250.0], [2.0e-4, -3.0e-4, 1.0]])


def apply_h(H, X):
    p = np.c_[X, np.ones(len(X))] @ H.T
    return p[:, :2] / p[:, 2:]


@pytest.fixture(scope="module")
def board():
    g = np.stack(np.meshgrid(np.arange(9.0), np.arange(6.0)), -1).reshape(-1, 2)
    return 0.025 * g


def test_noise_free_recovery(board):
    H = homography(board, apply_h(H_TRUE, board))
    assert H[2, 2] == 1.0
    np.testing.assert_allclose(H, H_TRUE, rtol=1e-9, atol=1e-9 * np.abs(H_TRUE).max())


def test_four_points_exact():
    X = np.array([[0.0, 0.0], [1.0, 0.0], [1.0, 1.0], [0.0, 1.0]])
    H = homography(X, apply_h(H_TRUE, X))
    np.testing.assert_allclose(apply_h(H, X), apply_h(H_TRUE, X), atol=1e-9)
    np.testing.assert_allclose(H / H[2, 2], H_TRUE, rtol=1e-8, atol=1e-8 * 812)


def test_agrees_with_opencv_on_noisy_data(board):
    rng = np.random.default_rng(3)
    uv = apply_h(H_TRUE, board) + rng.normal(0, 0.5, (len(board), 2))
    H = homography(board, uv)
    Hcv, _ = cv2.findHomography(board, uv, 0)
    # OpenCV refines the algebraic solution by LM on the transfer error; both must be close
    # in the image, well inside the noise level.
    d = np.abs(apply_h(H, board) - apply_h(Hcv, board)).max()
    assert d < 0.1
    rms = np.sqrt(np.mean((apply_h(H, board) - uv) ** 2))
    assert rms < 0.6


def test_normalisation_matters_for_large_coordinates(board):
    # pixel coordinates ~1e3, plane coordinates in mm: the normalised DLT stays exact
    X = board * 1000.0 + 500.0
    H_mm = H_TRUE @ np.array([[1e-3, 0, -0.5], [0, 1e-3, -0.5], [0, 0, 1]])
    uv = apply_h(H_mm, X)
    H = homography(X, uv)
    np.testing.assert_allclose(apply_h(H, X), uv, atol=1e-8)


def test_collinear_points_raise(board):
    X = np.c_[np.linspace(0, 1, 10), 2 * np.linspace(0, 1, 10) + 1]
    with pytest.raises(DegenerateError, match="one line"):
        homography(X, apply_h(H_TRUE, X))


def test_three_of_four_collinear_raise():
    X = np.array([[0.0, 0.0], [1.0, 0.0], [2.0, 0.0], [0.0, 1.0]])
    uv = np.array([[10.0, 10.0], [100.0, 12.0], [190.0, 30.0], [12.0, 100.0]])
    with pytest.raises(DegenerateError, match="three of the 4"):
        homography(X, uv)


def test_too_few_points():
    X = np.array([[0.0, 0.0], [1.0, 0.0], [1.0, 1.0]])
    with pytest.raises(DegenerateError, match="at least 4"):
        homography(X, X)


def test_mismatched_lengths(board):
    with pytest.raises(InputError, match="54"):
        homography(board, apply_h(H_TRUE, board)[:-1])


def test_nan(board):
    uv = apply_h(H_TRUE, board)
    uv[3, 1] = np.nan
    with pytest.raises(InputError, match="NaN"):
        homography(board, uv)


def test_wrong_shape(board):
    with pytest.raises(InputError, match=r"\(\.\.\., 2\)"):
        homography(np.c_[board, np.zeros(len(board))], apply_h(H_TRUE, board))
    with pytest.raises(CalibrationError):
        homography("abc", apply_h(H_TRUE, board))
