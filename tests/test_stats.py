"""camcal._stats: the medians agree with numpy's."""

import warnings

import numpy as np
import pytest

from camcal._stats import median, nanmedian


@pytest.mark.parametrize("shape", [(1,), (2,), (7,), (8,), (5, 6), (4, 3, 5)])
def test_median_matches_numpy(shape):
    rng = np.random.default_rng(sum(shape))
    a = rng.normal(size=shape)
    assert median(a) == np.median(a)
    for axis in range(a.ndim):
        np.testing.assert_array_equal(median(a, axis=axis), np.median(a, axis=axis))
    np.testing.assert_array_equal(median(a, axis=-1), np.median(a, axis=-1))


def test_median_nan_and_empty():
    a = np.array([[1.0, np.nan, 3.0], [4.0, 5.0, 6.0]])
    np.testing.assert_array_equal(median(a, axis=1), [np.nan, 5.0])
    assert np.isnan(median(a))
    assert np.isnan(median(np.zeros(0)))
    assert isinstance(median([3, 1, 2]), float) and median([3, 1, 2]) == 2.0


def test_nanmedian_matches_numpy():
    rng = np.random.default_rng(3)
    a = rng.normal(size=(40, 9))
    a[rng.random(a.shape) < 0.3] = np.nan
    a[5] = np.nan  # an all-NaN row
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", RuntimeWarning)
        ref1 = np.nanmedian(a, axis=1)
        ref0 = np.nanmedian(a, axis=0)
    np.testing.assert_array_equal(nanmedian(a, axis=1), ref1)
    np.testing.assert_array_equal(nanmedian(a, axis=0), ref0)


def test_median_keeps_float32_as_numpy_does():
    a = np.random.default_rng(5).normal(size=10).astype(np.float32)
    assert median(a) == float(np.median(a))


def test_index_set_operations_match_numpy():
    from camcal._stats import isin_indices, unique_indices

    rng = np.random.default_rng(8)
    a = rng.integers(0, 40, size=200)
    np.testing.assert_array_equal(unique_indices(a), np.unique(a))
    v = rng.integers(0, 60, size=15)
    np.testing.assert_array_equal(isin_indices(a, v), np.isin(a, v))
    np.testing.assert_array_equal(isin_indices(a.reshape(20, 10), []), np.zeros((20, 10), bool))
    assert unique_indices([]).size == 0 and isin_indices([], [3]).size == 0
