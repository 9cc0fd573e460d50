"""camcal._stats: the medians agree with numpy's; camcal._rows: its row reductions give
numpy's bits."""

import warnings

import numpy as np
import pytest

from camcal._stats import median, nanmedian, small_median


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


def test_small_median_matches_numpy():
    """One sort gives np.median's value for odd and even counts, float32 and integers; NaN
    where a value is NaN or there are none."""
    rng = np.random.default_rng(5)
    for n in (1, 2, 5, 8, 54):
        for a in (rng.normal(size=n), rng.normal(size=n).astype(np.float32),
                  rng.integers(0, 9, size=(n, 1))):
            assert small_median(a) == pytest.approx(float(np.median(a)), rel=1e-7, abs=1e-7)
    assert np.isnan(small_median(np.array([1.0, np.nan, 2.0])))
    assert np.isnan(small_median(np.zeros(0)))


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


# --- camcal._rows: row-wise reductions by components --------------------------------------------

@pytest.mark.parametrize("d", [1, 2, 3])
def test_row_reductions_equal_numpy_bit_for_bit(d):
    from camcal._rows import finite_rows, norms, sq_norms

    rng = np.random.default_rng(d)
    a = rng.normal(scale=1e3, size=(500, d)) * rng.choice([1e-8, 1.0, 1e8], size=(500, d))
    a[3, 0] = np.nan
    a[7, -1] = np.inf
    a[11] = -np.inf
    assert np.array_equal(sq_norms(a), np.sum(a**2, axis=1), equal_nan=True)
    assert np.array_equal(norms(a), np.linalg.norm(a, axis=1), equal_nan=True)
    assert np.array_equal(finite_rows(a), np.all(np.isfinite(a), axis=1))
    b = a.reshape(50, 10, d)
    assert np.array_equal(sq_norms(b), np.sum(b**2, axis=-1), equal_nan=True)


def test_select_rows_copies_only_a_real_selection():
    from camcal._rows import select_rows

    a = np.arange(12.0).reshape(6, 2)
    assert select_rows(a, np.ones(6, bool)) is a
    keep = np.array([1, 0, 1, 0, 0, 1], bool)
    assert np.array_equal(select_rows(a, keep), a[keep])
