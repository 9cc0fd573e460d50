"""The statistical tier: claims about uncertainty, outliers and cross-validation, checked over
enough seeds that a 10 % bias fails (``pytest -m statistical`` runs them alone; CI runs them
with everything else, in well under a minute each on two cores).

Every number here is deterministic (fixed seeds), so a band is tested, not a probability:
each band was set from the measured value and the size of the bias it must catch, and the
planted bugs that motivated the tier (no small-sample correction of the view-robust sigma, a
doubled outlier threshold, a biased cross-validation statistic) each fall outside it:

- classical sigma, i.i.d. noise, 200 captures of 10 views: pooled ``mean z^2`` is 1.00; a sigma
  10 % too small gives 1.24, 10 % too large 0.83 (band 0.87 - 1.15);
- view-robust sigma against the leave-one-view-out jackknife it approximates to first order, 20
  captures of 20 views: the ratio is 1.026 with a spread of 0.005 over captures; without the
  leverage (CR3) correction it is 0.84 (band 0.98 - 1.07);
- view-robust sigma where the residuals are correlated within views (each view's board bent
  by its own random 2 mm): it covers the truth at +-2 sigma in 0.92 - 0.98 of captures per
  parameter where the classical one covers 0.37 - 0.55;
- the outlier stage at its threshold (5.5 robust sigma): corners displaced by 8 - 10 sigma are
  found (recall 1.0), by 3 sigma almost never; a doubled threshold finds none of the first,
  a halved one many of the second;
- the halves' cross-validation ratio with the right model, 60 captures: mean 1.00 (sd 0.29 over
  captures, standard error 0.04); a statistic 13 % off gives 0.87 or 1.13 (band 0.90 - 1.10).
"""

from __future__ import annotations

import warnings

import numpy as np
import pytest

import camcal
from camcal.synth import board_points, observe, random_poses

pytestmark = pytest.mark.statistical

SIZE = (640, 480)
CAM = camcal.Camera("opencv4", K=[[500, 0, 322], [0, 502, 241], [0, 0, 1]],
                    dist=[-0.2, 0.05, 0.001, -0.001], image_size=SIZE)
OBJ = board_points(8, 6, 0.03)
NAMES = ("fx", "fy", "cx", "cy", "k1", "k2", "p1", "p2")


def _capture(seed: int, n_views: int, bend: float = 0.0):
    """Views of the 8x6 board through CAM with 0.3 px noise; with ``bend``, each view's board
    bent by its own random amount (sd ``bend`` m at the centre, mrcal's two-parameter shape)."""
    poses = random_poses(CAM, OBJ, n_views, seed=seed, tilt_deg=(10, 45))
    if not bend:
        return [OBJ] * n_views, observe(CAM, OBJ, poses, 0.3, seed=10000 + seed)
    rng = np.random.default_rng(20000 + seed)
    x = (OBJ[:, 0] - OBJ[:, 0].min()) / np.ptp(OBJ[:, 0])
    y = (OBJ[:, 1] - OBJ[:, 1].min()) / np.ptp(OBJ[:, 1])
    uvs = []
    for k, pose in enumerate(poses):
        a, b = rng.normal(0.0, bend, 2)
        bent = OBJ.copy()
        bent[:, 2] += a * 4 * x * (1 - x) + b * 4 * y * (1 - y)
        uvs.append(observe(CAM, bent, [pose], 0.3, seed=10000 + seed * 100 + k)[0])
    return [OBJ] * n_views, uvs


def _calibrate(objs, uvs, **kw):
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        return camcal.calibrate(objs, uvs, SIZE, model="opencv4", **kw)


def _errors_and_sigmas(n_seeds: int, n_views: int, bend: float = 0.0):
    E, S, SV = [], [], []
    for seed in range(n_seeds):
        res = _calibrate(*_capture(seed, n_views, bend), reject=False)
        E.append([res.camera[n] - CAM[n] for n in NAMES])
        S.append([res.std[n] for n in NAMES])
        SV.append([res.std_views[n] for n in NAMES])
    return np.array(E), np.array(S), np.array(SV)


def test_classical_sigma_is_the_spread_of_the_estimates():
    E, S, _ = _errors_and_sigmas(200, 10)
    z2 = float(np.mean((E / S) ** 2))
    assert 0.87 < z2 < 1.15, z2
    coverage = float(np.mean(np.abs(E / S) < 2.0))
    assert 0.935 < coverage < 0.975, coverage


def test_view_robust_sigma_is_the_jackknife_to_first_order():
    ratios = []
    for seed in range(20):
        res = _calibrate(*_capture(seed, 20), reject=False, jackknife=True)
        ratios.append([res.std_views[n] / res.std_jackknife[n] for n in NAMES])
    ratios = np.array(ratios)
    assert 0.98 < float(ratios.mean()) < 1.07, ratios.mean(axis=0)
    assert float(ratios.std()) < 0.03


def test_view_robust_sigma_covers_where_residuals_are_correlated_within_views():
    E, S, SV = _errors_and_sigmas(120, 15, bend=0.002)
    cover_v = np.mean(np.abs(E / SV) < 2.0, axis=0)
    cover_c = np.mean(np.abs(E / S) < 2.0, axis=0)
    assert np.all(cover_v > 0.88), cover_v
    assert float(cover_v.mean()) > 0.92, cover_v
    assert np.all(cover_c < 0.7), cover_c  # what the view-robust sigma is for


def _with_outliers(seed: int, shift_sigmas, fraction: float = 0.04):
    """A capture with ``fraction`` of its corners displaced by ``shift_sigmas`` (a (lo, hi)
    range, in noise sigmas, random direction); returns the views and the displaced (view,
    corner) pairs."""
    objs, uvs = _capture(seed, 12)
    rng = np.random.default_rng(30000 + seed)
    planted = set()
    for v, uv in enumerate(uvs):
        for i in np.flatnonzero(rng.random(uv.shape[0]) < fraction):
            d = rng.uniform(*shift_sigmas) * 0.3
            a = rng.uniform(0, 2 * np.pi)
            uv[i] += d * np.array([np.cos(a), np.sin(a)])
            planted.add((v, int(i)))
    return objs, uvs, planted


def _found(res) -> set:
    return {(o.view, o.index) for o in res.outliers if o.index is not None}


def _rates(shift_sigmas, n_seeds: int = 15):
    """Recall, precision and false finds of the outlier stage at its default threshold."""
    tp = fp = fn = 0
    for seed in range(n_seeds):
        objs, uvs, planted = _with_outliers(seed, shift_sigmas)
        found = _found(_calibrate(objs, uvs))
        tp += len(found & planted)
        fp += len(found - planted)
        fn += len(planted - found)
    return tp / max(tp + fn, 1), tp / max(tp + fp, 1), fp


def test_outliers_beyond_the_threshold_are_found_and_nothing_else():
    recall, precision, false = _rates((8.0, 10.0))
    assert recall > 0.97 and precision > 0.97, (recall, precision, false)


def test_corners_well_inside_the_threshold_are_kept():
    recall, _, _ = _rates((2.5, 3.5))
    assert recall < 0.05, recall  # displaced by 3 sigma: noise, as far as the stage can tell


def test_a_clean_capture_loses_no_corner():
    for seed in range(15):
        res = _calibrate(*_capture(seed, 12))
        assert not res.outliers, (seed, res.outliers[:3])


def test_the_halves_agree_within_their_predicted_uncertainty():
    ratios = [_calibrate(*_capture(seed, 20), reject=False,
                         cross_validate=True).cross_validation["ratio"] for seed in range(60)]
    mean = float(np.mean(ratios))
    assert 0.90 < mean < 1.10, mean
