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
