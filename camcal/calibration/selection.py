"""Cross-validation and model selection: is the lens model good enough, and which one is?

*Halves.* The views are split into two halves balanced for coverage (each view's corners
centroid is put in a 3 x 3 cell of the image; the views of each cell are dealt out in turn), and
each half is calibrated alone, warm-started from the full calibration (:func:`fit_subset`: one
Levenberg-Marquardt stage on the corners the full calibration kept; no closed form, restarts,
outlier rounds, view-robust covariance or summary). If the model is right, the two calibrations
differ only by noise: their projection difference (:func:`camcal.compare`, at infinity, after
the implied rotation) over the central 80 % of the image, normalised by its predicted
covariance (the halves' joint projection covariances, projected like the difference onto what
the rotation fit leaves), is about 1 (:func:`compare_halves`). Above 2 says the model is too
lean (or the board not flat): each half fits its own views' error.

*Model selection* (``model="auto"``). The baseline model is calibrated on all the views; every
candidate of the data's kind (:func:`suitable_models`) is then fitted on one half, warm-started
from that solution, and judged on the views of the other - their poses fitted with the
intrinsics held, so only the lens model is tested - and the other way round. A model whose fit
leaves a parameter combination undetermined loses ties (its coefficients are not supported by
the data). The baseline is kept unless another model is significantly better on the held-out
views (paired over views, :func:`_better`); then the simplest of the significantly better
models not significantly worse than the best is chosen.
"""

from __future__ import annotations

import warnings
from dataclasses import replace
from types import SimpleNamespace

import numpy as np

from camcal import models
from camcal._dataclass import dataclass
from camcal._stats import isin_indices
from camcal.calibration.problem import CameraBlock
from camcal.calibration.refine import Solution, final_residuals, refine
from camcal.calibration.views import Views, resolve_fix
from camcal.camera import Camera
from camcal.errors import CalibrationError, InputError
from camcal.models.base import Model
from camcal.optimize.robust import Loss

__all__ = ["CrossValidation", "ModelScore", "split_views", "split_frames", "cross_validate",
           "rank_models"]

# Halves that differ by more than this many predicted sigmas show model error.
CROSS_RATIO = 2.0


def _cell(uv: np.ndarray, image_size, i: int) -> tuple:
    w, h = image_size
    c = uv.mean(axis=0)
    cx = min(int(3 * c[0] / w), 2)
    cy = min(int(3 * c[1] / h), 2)
    spread = float(np.linalg.norm(uv.std(axis=0)))
    return (cy * 3 + cx, spread, i)


def _deal(cells: list) -> tuple[list[int], list[int]]:
    cells.sort()
    a, b = [], []
    for k, (_, _, i) in enumerate(cells):
        (a if k % 2 == 0 else b).append(i)
    return sorted(a), sorted(b)


def split_views(views: Views) -> tuple[list[int], list[int]]:
    """Two halves of the view indices, balanced for where in the image the views are: each
    view's corners' centroid is put in a 3 x 3 cell of the image, and the views of each cell
    (ordered by their spread) are dealt out in turn."""
    return _deal([_cell(uv, views.image_size, i) for i, uv in enumerate(views.image_points)])


def _subset(views: Views, ids) -> Views:
    return Views([views.object_points[i] for i in ids], [views.image_points[i] for i in ids],
                 views.image_size)


# --- warm-started fits on a subset of the views ----------------------------------------------
def restrict(sol: Solution, views_in) -> Solution:
    """``sol`` on the input views ``views_in`` only (those of them it kept), at its poses and
    intrinsics: the warm start of a fit on a subset (its corners are those ``sol`` used)."""
    pos = {f: k for k, f in enumerate(sol.obs.frames)}
    kept = [pos[f] for f in views_in if f in pos]
    if not kept:
        raise CalibrationError("none of these views was kept by the full calibration")
    sub = sol.obs.select(isin_indices(sol.obs.frame, kept), frames_kept=kept)
    return replace(sol, obs=sub, R=sol.R[kept], t=sol.t[kept], problem=None, result=None,
                   stages=[])


def with_model(sol: Solution, lens: Model, fix) -> Solution:
    """``sol`` with camera 0's lens replaced by ``lens``: parameters carried over by name (the
    intrinsic core, and the coefficients the two models share), the others at the undistorted
    lens's values; free as ``fix`` says. A model whose coefficients extend the baseline's
    (``opencv8`` over ``opencv5``) starts exactly at the baseline's solution."""
    cb = sol.cameras[0]
    fixed, aspect = resolve_fix(lens, fix)
    p = np.concatenate([np.asarray(cb.params[:5], dtype=np.float64), lens.default_dist()])
    old = dict(zip(cb.lens.param_names, cb.params, strict=True))
    for k, n in enumerate(lens.param_names):
        if k >= 5 and n in old:
            p[k] = old[n]
    free = tuple(n for n in lens.param_names if n not in fixed)
    block = CameraBlock(cb.name, lens, p, free, aspect, cb.image_size)
    return replace(sol, cameras=[block], problem=None, result=None, stages=[])


def hold_intrinsics(sol: Solution, params, warp=None) -> Solution:
    """``sol`` with camera 0's intrinsics held at ``params`` (and the board's flex at ``warp``,
    a :class:`~camcal.calibration.warp.BoardWarp`, default ``sol``'s): only the poses are
    fitted."""
    cb = sol.cameras[0]
    block = replace(cb, params=np.asarray(params, dtype=np.float64), free=())
    warp = sol.warp if warp is None else warp
    warp = None if warp is None else warp.held()
    return replace(sol, cameras=[block], problem=None, result=None, stages=[], warp=warp)


@dataclass
class HalfFit:
    """A warm-started fit of a subset of the views: what comparing it needs and no more
    (the classical covariance only; no rejection, jackknife, summary or maps). ``camera``,
    ``projection`` and ``undetermined`` are camera 0's; ``cameras``, ``projections`` and
    ``undetermined_all`` every camera's."""

    cameras: list  # Camera per camera
    projections: list  # ProjectionModel per camera
    sol: Solution
    undetermined_all: list  # per camera: the first combination not determined, or ""

    @property
    def camera(self) -> Camera:
        return self.cameras[0]

    @property
    def projection(self):
        return self.projections[0]

    @property
    def undetermined(self) -> str:
        return self.undetermined_all[0]

    def of(self, c: int) -> SimpleNamespace:
        """Camera ``c``'s ``camera`` and ``projection`` (what :func:`compare_halves` reads)."""
        return SimpleNamespace(camera=self.cameras[c], projection=self.projections[c])


def fit_subset(sol: Solution, loss: Loss, max_iterations: int = 50) -> HalfFit:
    """Refine a warm start (:func:`restrict`, :func:`with_model`) in one stage and give every
    camera's classical projection uncertainty.

    Raises
    ------
    CalibrationError
        The refinement cannot start or ends at a non-finite cost.
    """
    from camcal.calibration.projection import projection_model
    from camcal.calibration.uncertainty import Uncertainty
    from camcal.optimize import marginal_covariance, undetermined_combinations
    from camcal.optimize.linalg import scaled_inverse

    out = refine(sol, loss, False, max_iterations)
    if not np.isfinite(out.result.cost):
        raise CalibrationError(f"the refinement could not start: {out.result.message}")
    mc = marginal_covariance(out.problem, out.result)
    cov = mc.covariance
    if cov.shape[0] and not np.all(np.isfinite(cov)):
        # a direction the half does not determine: it drops out of the comparison
        cov = mc.sigma**2 * scaled_inverse(mc.information, singular="pinv")[0]
    # the view-robust covariance is not used by the comparison: NaN, not computed
    unc = Uncertainty(cov, np.full_like(cov, np.nan), mc.information, mc.sigma, mc.dof)
    holder = SimpleNamespace(sol=out, unc=unc)
    prob = out.problem
    cams, projs, und = [], [], []
    for c, cb in enumerate(out.cameras):
        cams.append(Camera(cb.lens, params=cb.params, image_size=cb.image_size))
        projs.append(projection_model(holder, c, mc.pose_inverse))
        o0, o1 = prob.intr_offsets[c], prob.intr_offsets[c + 1]
        u = (undetermined_combinations(mc.information[o0:o1, o0:o1], prob.labels[c])
             if o1 > o0 else [])
        und.append(u[0][0] if u else "")
    return HalfFit(cams, projs, out, und)


@dataclass
class CrossValidation:
    """The halves' verdict.

    Attributes
    ----------
    ratio : float
        The halves' normalised difference over the central 80 % of the image (about 1 when
        the model fits; above 2: model error): ``sqrt(d^T D^+ d / k)`` with ``d`` the
        difference field after the fitted rotation, ``D`` its predicted covariance (projected
        the same way) and ``k`` its rank (see :func:`compare_halves`).
    difference_rms : float
        RMS projection difference over the central 80 %, per axis, pixels.
    predicted_rms : float
        RMS of the combined predicted 1-sigma there, per axis, pixels.
    halves : tuple of two lists of int
        The view numbers of each half.
    ratio_rms : float
        ``difference_rms / predicted_rms``: the same expectation as ``ratio`` but dominated by
        the one or two parameter directions that move the projection most, so it scatters
        widely from seed to seed.
    ratio_pixel : float
        ``sqrt(mean over pixels of d_i^T B_i^-1 d_i / 2)`` with ``B_i`` the 2 x 2 block of
        ``D`` at pixel ``i``.
    dof : int
        ``k``, the number of independent directions of the predicted difference.
    n_pixels, n_excluded : int
        Pixels compared, and those left out because one half's lens cannot unproject them.
    """

    ratio: float
    difference_rms: float
    predicted_rms: float
    halves: tuple
    ratio_rms: float = float("nan")
    ratio_pixel: float = float("nan")
    dof: int = 0
    n_pixels: int = 0
    n_excluded: int = 0

    def to_dict(self) -> dict:
        return {"ratio": self.ratio, "difference_rms_px": self.difference_rms,
                "predicted_rms_px": self.predicted_rms, "ratio_rms": self.ratio_rms,
                "ratio_pixel": self.ratio_pixel, "dof": int(self.dof),
                "halves": [list(map(int, h)) for h in self.halves],
                "pixels": int(self.n_pixels), "pixels_excluded": int(self.n_excluded)}


def compare_halves(ra, rb, image_size, halves=((), ())) -> CrossValidation:
    """Compare two calibrations of disjoint views against their predicted uncertainty.

    ``ra``, ``rb``: anything with ``.camera`` and ``.projection`` (a
    :class:`~camcal.calibration.result.CalibrationResult` or a :class:`HalfFit`).

    The difference ``d`` is :func:`camcal.compare` at infinity over a 20 x 14 grid of the
    central 80 % of the image, after the rotation it fits there. The two calibrations are
    independent, so the projections' joint covariance over the compared pixels is
    ``D = Sigma_a + Sigma_b`` (:meth:`ProjectionModel.joint_covariance`, the cross-pixel terms
    included). The fitted rotation removes the part of the difference along the rotation's own
    directions (``J_r``, pixels per radian, from camera a's rays), so the prediction is projected
    the same way: with ``P = J_r J_r^+``, ``D' = (I - P) D (I - P)^T``. If the prediction is
    honest, ``d ~ N(0, D')`` and ``d^T D'^+ d`` is chi-square with ``k = rank D'`` degrees of
    freedom, so ``ratio = sqrt(d^T D'^+ d / k)`` is 1 within about ``1 / sqrt(2 k)``. At
    infinity the projection depends on the intrinsics and the rotation of the boards' mean
    frame, which the fit removes, so ``k`` is the number of free intrinsics (9 for ``opencv5``
    with the skew fixed): the pseudo-inverse keeps the ``k`` largest eigen-directions of ``D'``
    (those above ``1e-9`` of the largest); the rest of the spectrum, 3-4 orders of magnitude
    lower, is second order (the two calibrations' Jacobians differ slightly). (A ratio of RMS
    magnitudes, ``ratio_rms``, has the same expectation but is dominated by the one or two
    directions that move the projection most: nearly chi-square with one or two degrees of
    freedom.)
    """
    from camcal.comparison import compare
    from camcal.geometry import so3
    from camcal.grid import central_mask, image_grid

    px = image_grid(image_size, (20, 14)).reshape(-1, 2)
    px = px[central_mask(px, image_size, 0.8)]
    cmp = compare(ra.camera, rb.camera, pixels=px, fit_region="all")
    ok = cmp.valid
    px = px[ok]
    dd = cmp.diff[ok]
    # D = A A^T with A = [A_a, A_b] (the halves are independent): everything below stays
    # low-rank, 2 n x K with K ~ 2 (intrinsics + 9), instead of dense 2 n x 2 n algebra
    Aa, Ab = ra.projection.joint_factor(px), rb.projection.joint_factor(px)
    # a pixel that one half's lens cannot unproject (its fit folds there) has no predicted
    # spread: it is left out, and counted
    fin = (np.all(np.isfinite(Aa), axis=(1, 2)) & np.all(np.isfinite(Ab), axis=(1, 2))
           & np.all(np.isfinite(dd), axis=1))
    excluded = int(np.count_nonzero(~fin))
    px, dd, Aa, Ab = px[fin], dd[fin], Aa[fin], Ab[fin]
    n = px.shape[0]
    if n == 0:
        raise CalibrationError("the two halves' lens models cannot both unproject any pixel of "
                               "the central 80 % of the image: they are too different to compare "
                               "(a fit that folds inside the image; try a leaner model)")
    d = dd.reshape(-1)
    A = np.concatenate([Aa, Ab], axis=2).reshape(2 * n, -1)
    # directions of a small rotation of camera a's rays, in pixels
    cam = ra.camera
    rays = cam.unproject(px)
    jac = cam.project_jacobians(rays)
    Jr = -np.einsum("nij,njk->nik", np.ascontiguousarray(jac.d_points), so3.hat(rays))
    Q = np.linalg.qr(Jr.reshape(2 * n, 3))[0]
    Ap = A - Q @ (Q.T @ A)  # (I - P) A, P = Q Q^T: D' = Ap Ap^T
    expected = float(np.sum(Ap**2)) / n
    measured = float(d @ d) / n
    U, sv, _ = np.linalg.svd(Ap, full_matrices=False)
    lam = sv**2  # eigenvalues of D', descending
    # the rank: at most the free intrinsics (the rotation's directions are projected out); the
    # eigenvalues beyond them are second-order (a's and b's Jacobians differ slightly) and
    # would count directions that the difference does not have
    n_intr = min(ra.projection.intr_cols.size, rb.projection.intr_cols.size)
    keep = lam > 1e-9 * max(float(lam[0]), 1e-300) if lam.size else lam > 0
    keep &= np.arange(lam.size) < n_intr
    k = int(np.count_nonzero(keep))
    z = U[:, keep].T @ d
    ratio = float(np.sqrt(np.sum(z**2 / lam[keep]) / k)) if k else float("inf")
    Ab = Ap.reshape(n, 2, -1)
    B = np.matmul(Ab, Ab.transpose(0, 2, 1))  # (n, 2, 2) per-pixel blocks of D'
    dd = d.reshape(n, 2)
    q = np.einsum("ni,ni->n", dd, np.linalg.solve(B, dd[..., None])[..., 0])
    ratio_pixel = float(np.sqrt(np.mean(q) / 2.0))
    ratio_rms = float(np.sqrt(measured / expected)) if expected > 0 else float("inf")
    return CrossValidation(ratio, float(np.sqrt(measured / 2.0)), float(np.sqrt(expected / 2.0)),
                           tuple(list(h) for h in halves), ratio_rms, ratio_pixel, k, n, excluded)


def split_frames(cams) -> tuple[list[int], list[int]]:
    """Two halves of the frames of cameras ``cams`` (:class:`~camcal.calibration.views.
    CameraViews`), balanced for where in the image the boards are: each frame is placed by the
    camera that saw most of its corners (a single camera: :func:`split_views`)."""
    if len(cams) == 1:
        return split_views(cams[0].compact)
    cells = []
    for f in range(cams[0].n_frames):
        seen = [cv for cv in cams if cv.by_frame.image_points[f] is not None]
        if not seen:
            continue
        cv = max(seen, key=lambda cv: cv.by_frame.image_points[f].shape[0])
        cells.append(_cell(cv.by_frame.image_points[f], cv.image_size, f))
    return _deal(cells)


def cross_validate(fitted, views, halves=None, max_iterations: int = 50):
    """Calibrate each half of the frames and compare them against their predicted uncertainty.

    Each half is refined from the full calibration ``fitted`` (a
    :class:`~camcal.calibration.fit.Fit`): its intrinsics, extrinsics and its frames' poses, on
    the corners the full calibration kept (its outlier verdict stands), in one
    Levenberg-Marquardt stage with the full fit's loss. The minimum it converges to is the
    half's own; the warm start only saves the closed form, the stages, the restarts and the
    outlier rounds, and keeps the half in the basin of the full solution. See
    :func:`compare_halves` for the statistic.

    Parameters
    ----------
    fitted : Fit
    views : Views or list of CameraViews
        The input views of the one camera, or of every camera of a rig (for the default split).
    halves : pair of sequences of int, optional
        Input frame (view) numbers of each half; default: balanced for coverage
        (:func:`split_views`, :func:`split_frames`).

    Returns
    -------
    CrossValidation, or for a list of cameras a list of one per camera

    Raises
    ------
    CalibrationError
        A half cannot be fitted (a camera that no frame of it shows, a non-finite cost).
    """
    rig = isinstance(views, list)
    if halves is None:
        halves = split_frames(views) if rig else split_views(views)
    ia, ib = halves
    if rig:
        _check_halves_see(fitted.sol.obs, views, (ia, ib))
    ra = fit_subset(restrict(fitted.sol, ia), fitted.loss, max_iterations)
    rb = fit_subset(restrict(fitted.sol, ib), fitted.loss, max_iterations)
    h = (list(ia), list(ib))
    if not rig:
        return compare_halves(ra, rb, views.image_size, h)
    return [compare_halves(ra.of(c), rb.of(c), cv.image_size, h) for c, cv in enumerate(views)]


def _check_halves_see(obs, cams, halves) -> None:
    """Raise unless every camera has used corners in both halves of the frames."""
    frames = np.asarray(obs.frames)[obs.frame]
    for half in halves:
        here = isin_indices(frames, list(half))
        for c, cv in enumerate(cams):
            if not np.any(here & (obs.cam == c)):
                raise CalibrationError(
                    f"camera {cv.name!r} has no used view in one half of the frames, so the "
                    "halves cannot both calibrate it; cross-validation needs every camera in "
                    "at least two frames, spread over the capture")


@dataclass
class ModelScore:
    """One model's held-out result."""

    model: str
    n_params: int
    rms: float  # held-out reprojection RMS, pixels (NaN: not fitted)
    note: str  # why a model was ruled out, or ""
    per_view_mse: np.ndarray | None = None

    def to_dict(self) -> dict:
        return {"model": self.model, "parameters": self.n_params,
                "held_out_rms": None if not np.isfinite(self.rms) else self.rms,
                "note": self.note}


def _held_out(start: Solution, train, test, loss: Loss, max_iterations: int):
    """Fit ``start``'s model on the views ``train`` (warm, :func:`fit_subset`); per-view mean
    squared residual on the views ``test`` with their poses fitted and the intrinsics held, so
    that only the lens model is judged. Every model is judged on the same corners (those the
    baseline calibration kept). Also the first combination the training fit left
    undetermined ("" if none)."""
    trained = fit_subset(restrict(start, train), loss, max_iterations)
    held = refine(hold_intrinsics(restrict(start, test), trained.camera.params,
                                  trained.sol.warp), loss, False, max_iterations)
    if not np.isfinite(held.result.cost):
        raise CalibrationError("the held-out views could not be fitted with these intrinsics")
    sq = np.sum(final_residuals(held) ** 2, axis=1)
    F = held.obs.n_frames
    mse = (np.bincount(held.obs.frame, weights=sq, minlength=F)
           / np.maximum(np.bincount(held.obs.frame, minlength=F), 1))
    return mse, trained.undetermined


def _better(a: ModelScore, b: ModelScore) -> bool:
    """Whether ``a``'s held-out error is significantly below ``b``'s: paired over the views, the
    mean log ratio of their errors above 2 standard errors and above 1 % (log ratios, because a
    few views at the edge of the image carry most of a lean model's error)."""
    d = np.log(b.per_view_mse) - np.log(a.per_view_mse)
    se = d.std(ddof=1) / np.sqrt(d.size) if d.size > 1 else 0.0
    return bool(d.mean() > 2.0 * se and d.mean() > np.log(1.01))


# Largest angle off the axis (degrees) of the observed target points up to which the data
# count as a normal lens: only the baseline's kind of model (perspective, for opencv5) is then
# a candidate.
_WIDE_DEG = 60.0


def suitable_models(fitted, baseline: Model) -> list[str]:
    """The registered models whose kind suits the data: those initialised like ``baseline``
    (perspective models, for ``opencv5``), and every registered model when the observed
    target points, placed by the baseline fit's poses, lie more than 60 degrees off the axis
    (a wide-angle lens) or when there is no baseline fit.

    The angle is the data's, not the fitted lens's at the image corners: a lean model's
    distortion can fold near the corners of a normal lens (and fail to unproject there) without
    the lens being wide.
    """
    names = [n for n in models.names() if models.get(n).auto_select]
    if fitted is None:
        return names
    sol = fitted.sol
    f = sol.obs.frame
    Xc = np.einsum("mij,mj->mi", sol.R[f], sol.obs.X) + sol.t[f]
    angle = np.degrees(np.arctan2(np.hypot(Xc[:, 0], Xc[:, 1]), Xc[:, 2]))
    if angle.size and float(np.max(angle)) < _WIDE_DEG:
        return [n for n in names if models.get(n).initialisation == baseline.initialisation]
    return names


def _model_fix(lens: Model, fix) -> tuple[str, ...]:
    """The names of ``fix`` that ``lens`` has (``k3`` means nothing to ``opencv4``)."""
    names = set(lens.param_names)
    return tuple(x for x in fix if x in names or x in lens.groups or x == "aspect")


def rank_models(views: Views, fix, fit_fn, candidates=None, baseline: str = "opencv5",
                max_iterations: int = 50) -> tuple[str, list[ModelScore]]:
    """Rank the candidate models by held-out error.

    ``fit_fn(views, model, fix) -> Fit`` is the full calibration (closed form, stages,
    outlier stage). The baseline model (``calibrate``'s default) is calibrated on all the views
    once; every candidate of its kind is then fitted on each balanced half (:func:`split_views`)
    warm-started from that solution (:func:`with_model`: a richer model of the family starts
    exactly at the baseline's solution, with its extra coefficients at zero) and judged on the
    other half (:func:`_held_out`). A candidate of another kind (a wide-angle model, for data
    that need one: :func:`suitable_models`) is calibrated in full first and warm-started from
    its own solution. Default candidates: :func:`suitable_models`.

    The ``baseline`` is kept unless another model is significantly better (:func:`_better`);
    then the simplest of the significantly better models that is not significantly worse than
    the best of them is chosen. A model whose fit left a combination of its coefficients
    undetermined loses every tie.

    Returns
    -------
    chosen : str
    scores : list of ModelScore, fewest parameters first

    Raises
    ------
    CalibrationError
        No model could be fitted.
    """
    base_lens = models.get(baseline)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        try:
            base_fit = fit_fn(views, baseline, _model_fix(base_lens, fix))
        except CalibrationError:
            base_fit = None
    if candidates is None:
        candidates = suitable_models(base_fit, base_lens)
    ia, ib = split_views(views)
    scores = []
    for name in candidates:
        lens = models.get(name)
        try:
            f = _model_fix(lens, fix)
            with warnings.catch_warnings():
                warnings.simplefilter("ignore")
                if base_fit is not None and lens.initialisation == base_lens.initialisation:
                    own = base_fit
                    start = with_model(base_fit.sol, lens, f)
                else:
                    own = fit_fn(views, name, f)
                    start = own.sol
                m1, u1 = _held_out(start, ia, ib, own.loss, max_iterations)
                m2, u2 = _held_out(start, ib, ia, own.loss, max_iterations)
            mse = np.concatenate([m1, m2])
            if not np.all(np.isfinite(mse)) or np.any(mse <= 0):
                raise CalibrationError("some held-out views could not be fitted")
            note = u1 or u2
            scores.append(ModelScore(name, lens.n_params, float(np.sqrt(mse.mean())),
                                     f"loses ties: the data do not determine {note}"
                                     if note else "", mse))
        except (CalibrationError, InputError, ValueError, np.linalg.LinAlgError) as exc:
            scores.append(ModelScore(name, lens.n_params, float("nan"),
                                     f"ruled out: {str(exc)[:160]}"))
    fitted = [s for s in scores if np.isfinite(s.rms)]
    if not fitted:
        raise CalibrationError("no lens model could be fitted to these views: "
                               + "; ".join(f"{s.model}: {s.note}" for s in scores))

    def order(s):
        return (bool(s.note), s.n_params, s.rms)

    base = next((s for s in fitted if s.model == baseline), min(fitted, key=order))
    better = [s for s in fitted if _better(s, base)]
    if not better:
        chosen = base
    else:
        best = min(better, key=lambda s: s.rms)
        chosen = next(s for s in sorted(better, key=order) if not _better(best, s))
    scores.sort(key=lambda s: (not np.isfinite(s.rms), s.n_params, s.rms))
    return chosen.model, scores
