"""The fleet's outlier check, tested statistically: over simulated fleets with a known spread
and cameras of unequal sigma, the deviation z has unit variance for small-sigma and
large-sigma cameras alike, p-values below 0.05 come at 5 %, chance flags about one clean
fleet in twenty, and a lens off-centre or a wrong lens is flagged (alone). A planted bug in
the statistic (the camera's own sigma, or the fleet's spread, left out) fails these."""

from __future__ import annotations

import numpy as np
import pytest

from camcal.fleet import outliers
from camcal.fleet.outliers import MIN_PEERS, flag_outliers, fleet_spread

NAMES = ["fx", "fy", "cx", "cy", "k1", "k2", "p1", "p2", "k3"]


def _fleet(rng, n: int, tau: float, het: bool = True):
    """Values of one parameter over ``n`` cameras: spread ``tau`` between units, each camera
    known to its own sigma (a third of them three times worse, as with fewer views)."""
    s = rng.uniform(0.7, 1.3, n) * (np.where(rng.random(n) < 1 / 3, 3.0, 1.0) if het else 1.0)
    return 10.0 + rng.normal(0, tau, n) + rng.normal(0, 1, n) * s, s


def _z(n: int, tau: float, fleets: int, seed: int):
    rng = np.random.default_rng(seed)
    zs, ss, ps = [], [], []
    for _ in range(fleets):
        x, s = _fleet(rng, n, tau)
        sp = fleet_spread(x, s)
        zs.append(sp.z)
        ps.append(sp.p)
        ss.append(s)
    return np.concatenate(zs), np.concatenate(ss), np.concatenate(ps)


@pytest.mark.statistical
@pytest.mark.parametrize("tau", [1.0, 3.0])
def test_z_has_unit_variance_for_cameras_of_any_sigma(tau):
    """40-camera fleets: the mean of z^2 within 10 % of 1, for the cameras known well and
    for those known three times worse (measured 0.97-0.99)."""
    z, s, _ = _z(40, tau, 600, seed=int(tau * 10))
    assert 0.9 <= np.mean(z**2) <= 1.1, np.mean(z**2)
    for part in (s < 1.5, s > 1.5):  # each sigma class on its own
        assert 0.88 <= np.mean(z[part] ** 2) <= 1.12, (part.sum(), np.mean(z[part] ** 2))


@pytest.mark.statistical
def test_p_values_are_uniform_where_the_fleet_is_large():
    """200-camera fleets: p < 0.05 for 5 % of the cameras, p < 0.2 for 20 % (within 12 %)."""
    _, _, p = _z(200, 1.5, 400, seed=7)
    assert 0.044 <= np.mean(p < 0.05) <= 0.056, np.mean(p < 0.05)
    assert 0.176 <= np.mean(p < 0.2) <= 0.224, np.mean(p < 0.2)


def _rows(x, s, model="opencv5"):
    return [{"name": f"c{i}", "model": model, "width": 640, "height": 480,
             **{n: x[i, j] for j, n in enumerate(NAMES)},
             **{f"std_{n}": s[i, j] for j, n in enumerate(NAMES)}} for i in range(len(x))]


def _clean(rng, n):
    tau = rng.uniform(0.5, 2.0, len(NAMES))
    s = rng.uniform(0.7, 1.3, (n, len(NAMES))) * rng.choice([1.0, 3.0], (n, 1))
    return 10 + rng.normal(0, 1, s.shape) * tau + rng.normal(0, 1, s.shape) * s, s, tau


@pytest.mark.statistical
def test_chance_flags_about_one_clean_fleet_in_twenty():
    """Clean fleets of 40 cameras x 9 parameters: the fraction with any flag is near the
    nominal 5 % (measured 5-9 %; the far tail is where tau, from 40 cameras, is least sure)."""
    rng = np.random.default_rng(3)
    n_flagged = sum(bool(flag_outliers(_rows(*_clean(rng, 40)[:2]))[0]) for _ in range(200))
    assert n_flagged / 200 <= 0.12, n_flagged


@pytest.mark.statistical
def test_a_lens_off_centre_and_a_wrong_lens_are_flagged_alone():
    rng = np.random.default_rng(5)
    hits = {"cx": 0, "fx": 0}
    others = 0
    for _ in range(60):
        x, s, tau = _clean(rng, 40)
        j = NAMES.index("cx")
        x[7, j] += 8 * np.hypot(tau[j], s[7, j])  # glued off-centre: 8 of what explains it
        x[:, 0] += 590.0  # focal lengths of 600 px
        x[11, 0] *= 1.05  # a wrong lens: a focal length 5 % longer (30 px, 7-20 sigma)
        flags, _ = flag_outliers(_rows(x, s))
        got = {(f.row, f.parameter) for f in flags}
        hits["cx"] += (7, "cx") in got
        hits["fx"] += (11, "fx") in got
        others += len(got - {(7, "cx"), (11, "fx")})
    assert hits["cx"] >= 55 and hits["fx"] >= 57, hits
    assert others <= 8, others  # about one false flag in twenty fleets, as above


def test_a_planted_bug_in_the_statistic_fails_the_checks(monkeypatch):
    """The camera's own sigma left out of z: the cameras known worst get z^2 far above 1."""
    real = outliers.fleet_spread

    def buggy(x, s):
        sp = real(x, s)
        s = np.asarray(s, float)
        return sp._replace(z=sp.z * np.sqrt((sp.tau**2 + s**2) / (sp.tau**2 + np.median(s)
                                                                    ** 2)))

    monkeypatch.setattr(outliers, "fleet_spread", buggy)
    rng = np.random.default_rng(9)
    zs, ss = [], []
    for _ in range(200):
        x, s = _fleet(rng, 40, 1.0)
        zs.append(outliers.fleet_spread(x, s).z)
        ss.append(s)
    z, s = np.concatenate(zs), np.concatenate(ss)
    assert np.mean(z[s > 1.5] ** 2) > 1.12  # what the unit-variance test would catch


def test_kinds_of_camera_are_compared_among_their_peers():
    rng = np.random.default_rng(2)
    x, s, _ = _clean(rng, 12)
    rows = _rows(x, s)
    fisheye = _rows(x[:MIN_PEERS - 1] * 3, s[:MIN_PEERS - 1], model="fisheye")
    flags, groups = flag_outliers(rows + fisheye)
    assert list(groups) == [("opencv5", 640, 480)]  # 4 fisheyes: too few to compare
    assert not flags  # and the fisheyes' very different values are not compared with them
    rows[3]["std_cx"] = float("nan")  # a camera without a sigma for cx is not compared on it
    _, groups = flag_outliers(rows)
    assert np.isnan(groups[("opencv5", 640, 480)][1]["cx"].z[3])
    sp = fleet_spread([1.0, 2.0, 3.0], [0.1, 0.1, 0.1])
    assert np.isnan(sp.centre) and np.all(np.isnan(sp.z))
