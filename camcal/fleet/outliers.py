"""Cameras whose parameters lie outside the fleet's own spread by more than their own
uncertainty explains: a lens glued off-centre, a wrong lens fitted.

A calibration's sigma says how well a camera's parameter is known; it cannot say whether the
value is right for that kind of camera. Its peers can. Cameras of one model and image size
spread about a common value ``mu`` by the manufacturing tolerance ``tau``, and each camera's
estimate spreads further by its own sigma ``s_i``: ``x_i ~ N(mu, tau^2 + s_i^2)``, the
random-effects model of a meta-analysis. For each parameter:

1. a robust start, so that the cameras being looked for do not hide themselves: the median
   ``m`` and the ``tau`` at which the standardised deviations ``(x_i - m) / sqrt(tau^2 +
   s_i^2)`` have a MAD-scale of 1 (0 when they have less without it); cameras beyond 3.5 of
   those are left out of step 2;
2. ``tau`` and ``mu`` from the others by the Paule-Mandel estimator (Paule & Mandel 1982,
   J. Res. NBS 87:377; preferred to DerSimonian-Laird's by Veroniki et al. 2016, Res. Synth.
   Methods 7:55): ``tau^2`` where the weighted sum of squares ``sum w_i (x_i - mu)^2``,
   ``w_i = 1 / (tau^2 + s_i^2)``, equals its expectation ``k - 1``;
3. each camera's deviation in units of what explains it,
   ``z_i = (x_i - mu) / sqrt(tau^2 + s_i^2 + var(mu))``, ``var(mu) = 1 / sum w_i``, read as
   Student's t with ``k - 1`` degrees of freedom (``tau`` is estimated from ``k`` cameras).

A camera is flagged where that deviation is one chance gives in one fleet of twenty
(Bonferroni over the ``m`` values tested: two-sided p below ``0.05 / m``), so that a fleet of
10 000 cameras does not drown in flags. Measured over simulated clean fleets whose cameras'
sigmas differ threefold (tests/test_batch_outliers.py): ``z`` has unit variance (its mean
square 0.97-0.99 at 40 cameras, for the cameras known best and worst alike), p-values are
uniform at 200 cameras, and chance flags 5-9 % of clean 40-camera fleets (the far tail is
where ``tau``, estimated from 40 cameras, is least sure).
"""

from __future__ import annotations

import math
from typing import NamedTuple

import numpy as np

__all__ = ["FAMILY_RATE", "Flag", "MIN_PEERS", "Spread", "flag_outliers", "fleet_spread"]

#: Fewer cameras of a kind than this: no spread to compare with.
MIN_PEERS = 5
#: Clean fleets in which chance flags a camera: 1 in 20.
FAMILY_RATE = 0.05
#: Robust deviations beyond which a camera is left out of the fleet's estimate.
_CLEAN = 3.5


class Flag(NamedTuple):
    """A camera's parameter outside the fleet's spread.

    Attributes
    ----------
    row : int
        Index of the camera's row in the summary.
    parameter : str
    value, centre, tau, sigma, z : float
        The camera's value, the fleet's centre ``mu``, its spread beyond the cameras' sigmas,
        the camera's own sigma, and the deviation in units of what explains it.
    p : float
        Two-sided p-value of ``z`` (Student's t, ``dof`` degrees of freedom).
    """

    row: int
    parameter: str
    value: float
    centre: float
    tau: float
    sigma: float
    z: float
    p: float


class Spread(NamedTuple):
    """A parameter over one kind of camera (NaN without enough peers).

    Attributes
    ----------
    centre, tau : float
        The fleet's value and spread beyond the cameras' sigmas.
    z, p : (n,) arrays
        Each camera's deviation and its two-sided p-value (NaN: no value or sigma).
    dof : int
        Degrees of freedom of ``z``.
    """

    centre: float
    tau: float
    z: np.ndarray
    p: np.ndarray
    dof: int


def _root(f, hi: float) -> float:
    """The ``t >= 0`` where the decreasing ``f`` crosses 0, given ``f(0) > 0`` (Brent's
    method, after growing ``hi`` until ``f(hi) <= 0``)."""
    from scipy.optimize import brentq

    while f(hi) > 0:
        hi *= 4.0
    return float(brentq(f, 0.0, hi, xtol=1e-14 * hi, rtol=1e-12))


def _robust_tau2(x: np.ndarray, s: np.ndarray, m: float) -> float:
    """The ``tau^2`` at which the deviations from ``m`` have a MAD-scale of 1."""
    def excess(t2):
        return 1.4826 * float(np.median(np.abs(x - m) / np.sqrt(t2 + s**2))) - 1.0

    if excess(0.0) <= 0:
        return 0.0
    return _root(excess, (1.4826 * float(np.median(np.abs(x - m)))) ** 2
                 + float(np.max(s)) ** 2)


def _paule_mandel(x: np.ndarray, s: np.ndarray) -> tuple[float, float, float]:
    """``(mu, tau^2, var(mu))`` of the Paule-Mandel estimator."""
    k = len(x)

    def excess(t2):
        w = 1.0 / (s**2 + t2)
        mu = float(np.sum(w * x) / np.sum(w))
        return float(np.sum(w * (x - mu) ** 2)) - (k - 1)

    t2 = 0.0 if excess(0.0) <= 0 else _root(excess, float(np.var(x)) + float(np.max(s)) ** 2)
    w = 1.0 / (s**2 + t2)
    return float(np.sum(w * x) / np.sum(w)), t2, float(1.0 / np.sum(w))


def fleet_spread(x, s) -> Spread:
    """The fleet's centre and spread of one parameter, and each camera's deviation (module
    docstring).

    Parameters
    ----------
    x, s : (n,) arrays
        Each camera's value and one sigma (NaN, or a sigma of 0: not compared).
    """
    from scipy.special import stdtr  # Student's t CDF (scipy.stats costs a second to import)

    x, s = np.asarray(x, float), np.asarray(s, float)
    ok = np.isfinite(x) & np.isfinite(s) & (s > 0)
    z, p = np.full(x.shape, np.nan), np.full(x.shape, np.nan)
    n = int(ok.sum())
    if n < MIN_PEERS:
        return Spread(math.nan, math.nan, z, p, 0)
    xo, so = x[ok], s[ok]
    m = float(np.median(xo))
    t2 = _robust_tau2(xo, so, m)
    z0 = (xo - m) / np.sqrt(t2 + so**2 + 0.5 * math.pi * float(np.median(t2 + so**2)) / n)
    keep = np.abs(z0) <= _CLEAN
    if keep.sum() < MIN_PEERS:
        keep[:] = True
    mu, t2, var_mu = _paule_mandel(xo[keep], so[keep])
    dof = int(keep.sum()) - 1
    z[ok] = (xo - mu) / np.sqrt(t2 + so**2 + var_mu)
    p[ok] = 2.0 * stdtr(dof, -np.abs(z[ok]))
    return Spread(mu, math.sqrt(t2), z, p, dof)


def flag_outliers(rows: list[dict], rate: float = FAMILY_RATE) -> tuple[list[Flag], dict]:
    """The cameras of summary ``rows`` outside their peers' spread.

    Parameters
    ----------
    rows : list of dict
        One per camera: ``model``, ``width``, ``height``, each parameter's value under its
        name and its sigma under ``std_<name>`` (a row without a model is no camera).
    rate : float
        Clean fleets in which chance flags a camera (Bonferroni over the values tested).

    Returns
    -------
    flags : list of Flag
        Smallest p first.
    groups : dict (model, width, height) -> (row indices, dict parameter -> Spread)
        Every kind of camera with enough peers, for the fleet page.
    """
    kinds: dict[tuple, list[int]] = {}
    for i, r in enumerate(rows):
        if r.get("model"):
            kinds.setdefault((r["model"], r.get("width"), r.get("height")), []).append(i)
    groups, tested = {}, 0
    for kind, idx in kinds.items():
        if len(idx) < MIN_PEERS:
            continue
        names = list(dict.fromkeys(k[4:] for i in idx for k in rows[i] if k.startswith("std_")))
        spreads = {}
        for name in names:
            sp = fleet_spread([_num(rows[i].get(name)) for i in idx],
                              [_num(rows[i].get(f"std_{name}")) for i in idx])
            if math.isfinite(sp.centre):
                spreads[name] = sp
                tested += int(np.isfinite(sp.z).sum())
        if spreads:
            groups[kind] = (idx, spreads)
    level = rate / max(1, tested)
    flags = []
    for idx, spreads in groups.values():
        for name, sp in spreads.items():
            for k, row in enumerate(idx):
                if np.isfinite(sp.p[k]) and sp.p[k] < level:
                    flags.append(Flag(row, name, _num(rows[row].get(name)), sp.centre, sp.tau,
                                      _num(rows[row].get(f"std_{name}")), float(sp.z[k]),
                                      float(sp.p[k])))
    flags.sort(key=lambda f: (f.p, -abs(f.z)))
    return flags, groups


def _num(v) -> float:
    try:
        return float(v)
    except (TypeError, ValueError):
        return math.nan
