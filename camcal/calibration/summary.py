"""Stage 5 of calibration: the result objects, their figures and the warnings.

RMS is OpenCV's ``sqrt(sum |r_i|^2 / n)`` over the corners used; it is also given over every
corner of the kept views, rejected ones included, so that rejection cannot hide a bad fit.
"""

from __future__ import annotations

import numpy as np

from camcal import models
from camcal._rows import finite_rows, select_rows, sq_norms
from camcal._stats import isin_indices, median, unique_indices
from camcal.calibration.fit import Fit, _residuals_all
from camcal.calibration.outliers import (
    peripheral_cluster_test,
    region_summary,
    regional_test,
    robust_sigma,
)
from camcal.calibration.refine import Solution, final_residuals
from camcal.calibration.uncertainty import Uncertainty, covariances
from camcal.calibration.views import Outlier
from camcal.camera import Camera
from camcal.geometry.pose import Pose
from camcal.optimize import undetermined_combinations

__all__ = ["Summary", "implausible", "next_richer_model", "validity_check"]

# View-robust over classical sigma beyond which the residuals are called correlated.
_CORRELATED_RATIO = 1.8
# Fewest model-error corners (beyond the threshold, consistent with their neighbours) to warn on.
_MIN_EVIDENCE = 8
# p-values below which the regional map and the periphery of the rejected corners count.
_REGIONAL_P = 1e-3
_CLUSTER_P = 1e-3
_MIN_CLUSTER = 5


class Summary:
    """Figures of a fitted :class:`Solution` shared by the single-camera and rig results."""

    def __init__(self, fitted: Fit, n_frames_in: int, counts: list[list[int | None]]):
        sol: Solution = fitted.sol
        self.sol = sol
        self.fit = fitted
        self._block_cov: dict = {}  # (camera, kind) -> camera_block_cov
        self._undetermined: dict = {}  # camera -> undetermined
        self.unc: Uncertainty = covariances(sol.problem, sol.result)
        live_keys = self._used_figures(n_frames_in)
        akey = self._all_figures(n_frames_in, counts, live_keys)
        self.poses = [None] * n_frames_in
        for f, pose in zip(sol.obs.frames, Pose._trusted_many(sol.R, sol.t), strict=True):
            self.poses[f] = pose
        C = sol.n_cameras
        self.outliers: list[list[Outlier]] = [[] for _ in range(C)]
        self.rejected_regions = ["none"] * C
        self.evidence = [0] * C
        self.evidence_regions = ["none"] * C
        if fitted.verdict is not None:
            self._verdict_figures(n_frames_in, akey)

    def _used_figures(self, n_frames_in: int) -> np.ndarray:
        """RMS over the corners used, per camera and per (frame, camera); returns the
        ``camera * n_frames_in + frame`` keys of the views used."""
        sol, C = self.sol, self.sol.n_cameras
        r_used = final_residuals(sol)
        self.r_used = r_used
        sq = sq_norms(r_used)
        self.rms = float(np.sqrt(np.mean(sq)))
        obs = sol.obs
        self.per_camera_rms = [float(np.sqrt(np.mean(sq[obs.cam == c])))
                               if np.any(obs.cam == c) else float("nan") for c in range(C)]
        key = obs.cam * n_frames_in + np.asarray(obs.frames)[obs.frame]
        n_k = np.bincount(key, minlength=C * n_frames_in)
        ss_k = np.bincount(key, weights=sq, minlength=C * n_frames_in)
        with np.errstate(invalid="ignore", divide="ignore"):
            self.per_frame_rms = np.sqrt(ss_k / n_k).reshape(C, n_frames_in).T
        return unique_indices(key)

    def _all_figures(self, n_frames_in: int, counts, live_keys) -> np.ndarray:
        """Every corner of every kept view, rejected ones included: the residuals per view and
        their RMS; returns each corner's ``camera * n_frames_in + frame`` key."""
        sol, C = self.sol, self.sol.n_cameras
        all_obs = self.fit.all_obs
        r_all = _residuals_all(all_obs, sol, None)
        # NaN for a view that was dropped, None where the camera did not see the board: one
        # array holds every view's rows (views of it by np.split), filled in one assignment
        n_view = np.array([[0 if counts[c][f] is None else counts[c][f]
                            for f in range(n_frames_in)] for c in range(C)]).reshape(-1)
        start = np.concatenate([[0], np.cumsum(n_view)])
        flat = np.full((int(start[-1]), 2), np.nan)
        akey = all_obs.cam * n_frames_in + np.asarray(all_obs.frames)[all_obs.frame]
        kept_all = isin_indices(akey, live_keys)
        at = start[select_rows(akey, kept_all)] + select_rows(all_obs.corner, kept_all)
        flat[at] = select_rows(r_all, kept_all)
        bounds = start.tolist()
        views = [flat[a:b] for a, b in zip(bounds[:-1], bounds[1:], strict=True)]
        self.residuals = [[None if counts[c][f] is None else views[c * n_frames_in + f]
                           for f in range(n_frames_in)] for c in range(C)]
        ra = select_rows(r_all, kept_all)
        fin = finite_rows(ra)
        ca = select_rows(all_obs.cam, kept_all)[fin]
        ra = select_rows(ra, fin)
        self.rms_all = float(np.sqrt(np.mean(sq_norms(ra)))) if ra.size else np.nan
        self.camera_rms_all = [self.rms_all if C == 1 else _rms(select_rows(ra, ca == c))
                               for c in range(C)]
        return akey

    def _verdict_figures(self, n_frames_in: int, akey: np.ndarray) -> None:
        """The outlier stage's verdict: dropped views and rejected corners, where the rejected
        corners and the model-error evidence lie."""
        sol, v, all_obs = self.sol, self.fit.verdict, self.fit.all_obs
        for (c, f), why in sorted(v.bad_views.items()):
            self.outliers[c].append(Outlier(int(f), None, why))
        dropped_rows = isin_indices(akey, [c * n_frames_in + f for c, f in v.bad_views])
        self.dropped_rows = dropped_rows
        for j in np.nonzero(v.bad & ~dropped_rows)[0]:
            c = int(all_obs.cam[j])
            self.outliers[c].append(Outlier(int(all_obs.frames[all_obs.frame[j]]),
                                            int(all_obs.corner[j]), str(v.reasons[j])))
        for c, cb in enumerate(sol.cameras):
            pp = cb.params[2:4]
            m = all_obs.cam == c
            rej = v.bad & ~dropped_rows & m
            self.rejected_regions[c] = region_summary(all_obs.uv[rej], cb.image_size, pp)
            ev = v.consistent & m
            self.evidence[c] = int(np.count_nonzero(ev))
            self.evidence_regions[c] = region_summary(all_obs.uv[ev], cb.image_size, pp)

    def camera_block_cov(self, c: int, which: str = "classical"):
        """``(names, covariance)`` of camera ``c``'s free intrinsics (full-parameter
        coordinates); computed once per camera and kind (the arrays are shared)."""
        if (c, which) not in self._block_cov:
            self._block_cov[(c, which)] = self._camera_block_cov(c, which)
        return self._block_cov[(c, which)]

    def _camera_block_cov(self, c: int, which: str):
        prob = self.sol.problem
        cov_z = self.unc.classical if which == "classical" else self.unc.views
        o0, o1 = prob.intr_offsets[c], prob.intr_offsets[c + 1]
        B = prob.subs[c].basis
        full = B @ cov_z[o0:o1, o0:o1] @ B.T
        cb = prob.cameras[c]
        names = [n for n in cb.lens.param_names if n in cb.free]
        rows = [cb.lens.param_names.index(n) for n in names]
        return names, full[np.ix_(rows, rows)]

    def undetermined(self, c: int) -> list:
        """Camera ``c``'s parameter combinations the data do not determine
        (:func:`camcal.optimize.undetermined_combinations`), computed once."""
        if c not in self._undetermined:
            prob = self.sol.problem
            o0, o1 = prob.intr_offsets[c], prob.intr_offsets[c + 1]
            self._undetermined[c] = undetermined_combinations(
                self.unc.information[o0:o1, o0:o1], prob.labels[c])
        return self._undetermined[c]

    def messages(self, c: int, label: str = "") -> list[str]:
        """Warnings about camera ``c``: undetermined parameters, correlated residuals and model
        error."""
        prob = self.sol.problem
        cb = prob.cameras[c]
        out = []
        who = f"camera {label}: " if label else ""
        for combo, lam in self.undetermined(c):
            out.append(
                f"{who}the data do not determine {combo} (relative information {lam:.1e}); its "
                "uncertainty is not meaningful - add views with the board tilted (30-50 degrees) "
                "in different directions and covering the image corners, or fix these parameters"
            )
        names, cov = self.camera_block_cov(c)
        std = dict(zip(names, np.sqrt(np.abs(np.diag(cov))), strict=True))
        for n in ("fx", "fy"):
            v = cb.params[cb.lens.param_names.index(n)]
            if n in std and np.isfinite(std[n]) and std[n] > 0.05 * v:
                out.append(f"{who}{n} is poorly determined: {v:.1f} +- {std[n]:.1f} px; add "
                           "tilted views")
        return out

    def model_error(self, c: int, label: str = "", advice=None) -> list[str]:
        """The model-error evidence of camera ``c`` as warning texts, each ending with
        ``advice`` (a callable giving the text, asked only when there is evidence: see
        :mod:`camcal.calibration.advice`; None: the next richer model, untried)."""
        cb = self.sol.problem.cameras[c]
        who = f"camera {label}: " if label else ""
        found = self._evidence(c, who, "{advice}")
        if not found:
            return []
        if advice is None:
            richer = next_richer_model(cb.lens.name)
            text = (f"try model {richer!r}" if richer else "try a model with more coefficients")
        else:
            text = advice()
        return [m.replace("{advice}", text) for m in found]

    def _evidence(self, c: int, who: str, advice: str) -> list[str]:
        cb = self.sol.problem.cameras[c]
        out = []
        n_obs = int(np.count_nonzero(self.fit.all_obs.cam == c))
        if self.evidence[c] >= max(_MIN_EVIDENCE, 5e-3 * n_obs):
            out.append(
                f"{who}{self.evidence[c]} corners have residuals far beyond the noise that "
                f"move together with their neighbours ({self.evidence_regions[c]}): the lens "
                f"model is too lean for this lens (they were kept, not rejected); {advice}")
        obs = self.sol.obs
        m = obs.cam == c
        r_used = select_rows(self.r_used, m)
        known = self.fit.noise_at_solution
        noise = float(known[c]) if known is not None else robust_sigma(r_used)
        stat, dof, p = regional_test(select_rows(obs.uv, m), r_used, cb.image_size, noise)
        if p < _REGIONAL_P:
            out.append(
                f"{who}the mean residual over the image (20 x 14 cells) is structured beyond "
                f"what noise explains (chi-square {stat:.0f} on {dof} degrees of freedom, p = "
                f"{p:.1e}): the lens model is too lean (or the board not flat, or the corners "
                f"biased by the detector); {advice}")
        v = self.fit.verdict
        if v is not None:
            all_obs = self.fit.all_obs
            ma = all_obs.cam == c
            rej = v.bad & ma & ~self.dropped_rows
            k, n, pc = peripheral_cluster_test(all_obs.uv[rej], select_rows(all_obs.uv, ma),
                                               cb.params[2:4], cb.image_size)
            if n >= _MIN_CLUSTER and pc < _CLUSTER_P:
                out.append(
                    f"{who}{k} of the {n} rejected corners lie in the outer third of the image "
                    f"(p = {pc:.1e} if rejection were blind to position): that is where a lean "
                    f"lens model fails first, so they are evidence of model error rather than "
                    f"bad corners ({self.rejected_regions[c]}); {advice}")
        names, cl = self.camera_block_cov(c, "classical")
        _, vw = self.camera_block_cov(c, "views")
        core = [k for k, n in enumerate(names) if n in ("fx", "fy", "cx", "cy")]
        prob = self.sol.problem
        determined = not self.undetermined(c)
        if core and determined and prob.n_views >= 6:
            ratio = np.sqrt(np.abs(np.diag(vw)[core]) / np.maximum(np.abs(np.diag(cl)[core]),
                                                                   1e-300))
            med = float(median(ratio))
            if np.isfinite(med) and med > _CORRELATED_RATIO:
                out.append(
                    f"{who}the view-robust sigma of the intrinsics is {med:.1f} x the classical "
                    "one: residuals are correlated within views (a lens model too lean, a board "
                    f"that is not flat, or a detector bias); quote the view-robust sigma; {advice}")
        return out


def _rms(r: np.ndarray) -> float:
    return float(np.sqrt(np.mean(sq_norms(r)))) if r.size else float("nan")


def std_of(names, cov: np.ndarray, degrees=()) -> dict:
    """One sigma per name from a covariance ``(K, K)`` over ``names`` (the names in
    ``degrees`` are angles in radians, given in degrees)."""
    sd = np.sqrt(np.abs(np.diag(cov)))
    return {n: float(np.degrees(s)) if n in degrees else float(s)
            for n, s in zip(names, sd, strict=True)}


def next_richer_model(name: str) -> str | None:
    """The family member with the next larger number of coefficients (None: none)."""
    lens = models.get(name)
    fam = lens.family or lens.name
    richer = sorted((models.get(m) for m in models.names()
                     if (models.get(m).family or m) == fam and models.get(m).n_dist > lens.n_dist),
                    key=lambda m: m.n_dist)
    return richer[0].name if richer else None



def validity_check(camera: Camera, grid=(12, 9)):
    """``(warning text or None, region dict or None)``: where the fitted distortion is monotonic
    and invertible (:mod:`camcal.validity`). A coarse grid is tested first; the full region is
    traced only when some grid pixel fails, so a good fit pays about a millisecond."""
    from camcal.grid import image_grid
    from camcal.validity import valid_pixels, valid_region, validity_warning

    if camera.image_size is None:
        return None, None
    px = image_grid(camera.image_size, grid).reshape(-1, 2)
    if np.all(valid_pixels(camera, px)):
        return None, None
    # to 0.05 px on 180 azimuths: ample for the warning and the stored outline, and about six
    # times faster than the full precision where a lean model folds inside the image
    region = valid_region(camera, n_azimuths=180, precision=0.05)
    return validity_warning(region), region.to_dict()


def implausible(result) -> list[str]:
    """Why a converged calibration cannot be right, each with its likely cause (empty: nothing
    found). Used by the command line to exit 1 instead of writing a camera that cannot be used.

    Checks: RMS far above any detector's noise (3 px), the principal point outside the image,
    focal lengths far apart (more than 20 %) with the aspect free, and distortion that is not
    invertible over most of the image (under half of it valid).
    """
    cam = result.camera
    out = []
    if result.rms > 3.0:
        out.append(f"the RMS reprojection error is {result.rms:.3g} px, far above any "
                   "detector's noise: a wrong board size or square size, images of more than "
                   "one camera, or the wrong lens model")
    if cam.image_size is not None:
        w, h = cam.image_size
        cx, cy = cam["cx"], cam["cy"]
        if not (0 <= cx <= w - 1 and 0 <= cy <= h - 1):
            out.append(f"the principal point ({cx:.1f}, {cy:.1f}) lies outside the {w}x{h} "
                       "image: too few or too similar views, or the wrong lens model; add "
                       "tilted views or fix principal_point")
    fixed = set(getattr(result, "fixed", ()))
    if not {"fx", "fy"} & fixed and cam["fy"] > 0 and abs(cam["fx"] / cam["fy"] - 1.0) > 0.2:
        out.append(f"fx = {cam['fx']:.1f} and fy = {cam['fy']:.1f} px differ by "
                   f"{abs(cam['fx'] / cam['fy'] - 1):.0%}: real pixels are nearly square; "
                   "weak views or the wrong model (fix aspect to hold fx/fy)")
    region = getattr(result, "validity", None)
    if region and region.get("fraction", 1.0) < 0.5:
        out.append(f"the fitted distortion is invertible over only {region['fraction']:.0%} of "
                   "the image: the fit extrapolates wildly; add views near the image corners "
                   "or fix the highest-order coefficients")
    return out


_EXTRINSIC_NAMES = ("rx", "ry", "rz", "tx", "ty", "tz")


def extrinsics_cov(summ: Summary, c: int, which: str = "classical"):
    """``(names, covariance (6, 6))`` of camera ``c``'s extrinsic coordinates (``rx, ry, rz``
    radians, ``tx, ty, tz`` target units); None for the camera that defines the rig frame."""
    e = summ.sol.problem.ext_offsets[c]
    if e is None:
        return None
    cov_z = summ.unc.classical if which == "classical" else summ.unc.views
    return _EXTRINSIC_NAMES, cov_z[e:e + 6, e:e + 6]


def warp_cov(summ: Summary, which: str = "classical"):
    """``(names, covariance (2, 2))`` of the board's flex, or None when it was not estimated."""
    prob = summ.sol.problem
    if prob.warp is None:
        return None
    from camcal.calibration.warp import WARP_NAMES

    w = prob.warp_offset
    cov_z = summ.unc.classical if which == "classical" else summ.unc.views
    return WARP_NAMES, cov_z[w:w + 2, w:w + 2]
