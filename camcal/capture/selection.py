"""Informative view selection: which of many detections (a video's frames) to calibrate from.

A video gives hundreds of sharp views of the board, most of them near-repeats of each other:
the board held still, or carried slowly through the same part of the image. Calibrating from
all of them costs time and gives the repeats the weight of their number; a handful chosen
well determines the camera as well. :func:`select_views` chooses them by what each adds to
the calibration's *information* - the calibration's own Jacobians, not a proxy for coverage:

1. **Linearisation point.** A reference calibration on up to 50 views spread over the
   candidates (farthest-point sampling on each view's corner footprint: centre, extent and
   shape in the image), then every candidate's board pose with those intrinsics held
   (:func:`camcal.calibrate` with ``fix=("intrinsics",)``, a pose-only fit). A candidate
   whose corners miss that fit by more than ``max(10 sigma, 0.5 px)`` RMS is a detection
   blunder and is left out.
2. **Per-view information.** Each candidate's Schur-reduced contribution
   ``I_v = U_v - W_v V_v^-1 W_v^T`` to the normal matrix of the free intrinsics (for a rig: of
   every camera's intrinsics and the extrinsics - a frame seen by two cameras carries the
   cross terms that fix the baseline), and the per-view terms of the projection uncertainty
   (:mod:`camcal.capture.information`). Information adds over views. A view whose corners
   scatter about the reference by more than twice the noise (their RMS with the view's pose
   fitted) is noisier than the rest - blurred, compressed, the board bent or held at a
   grazing angle - and its information is weighted by ``(2 sigma / rms)^2``: the held,
   compressed stretches of the bench's videos (corners 0.13 px off, five times the others)
   count a twentieth.
3. **Greedy selection.** Starting from no view (a weak prior - a thousandth of the mean
   view's diagonal information - makes the first choices well posed), add the view that most
   improves the criterion, evaluating every remaining candidate at once by batched updates of
   the sums:

   * ``"projection"`` (default): the worst case over the image of the 1-sigma projection
     uncertainty (mrcal's, :mod:`camcal.calibration.projection`: at a coarse grid of pixels,
     at the working distance - the median board distance - and at infinity), AprilCal's
     *Max Expected Reprojection Error* (Richardson, Strom & Olson, "AprilCal: Assisted and
     repeatable camera calibration", IROS 2013), which chooses the next view by the worst
     expected error over the image;
   * ``"d-optimal"``: the determinant of the information (D-optimal design). Peng & Sturm
     ("Calibration wizard: A guidance system for camera calibration based on modelling
     geometric and corner uncertainty", ICCV 2019) choose the next pose by the largest
     reduction of the intrinsics' expected uncertainty (the trace of their covariance); the
     determinant is its form that does not depend on the parameters' units.

   It stops when the best remaining view improves the criterion by less than ``min_gain``
   (1 %) - the criterion is the noise ``sigma`` estimated by the reference calibration times
   a geometric factor, so the threshold is a fraction of what the noise allows - once the
   views determine every parameter on their own (the prior no longer matters), or at
   ``max_views``.

Greedy selection is not optimal for either criterion, but information is additive and each
step's choice is exact given the ones before. On the bench's synthetic videos
(``bench/capture.py --selection``: 3 videos of 600 frames at 640x480 and 3 of 300 at
1920x1080, every sharp detection a candidate) the selected 15, 25 or 40 views had a median
true projection error 0.10-0.47 of uniform subsampling's and 0.16-0.47 of random subsets'
(per video, at worst 1.7 and 1.3); the corners of those renders are biased per view (held,
compressed stretches; 0.02-0.13 px), so more views stop helping early and any subset can be
lucky. Choosing 40 of 450 candidates takes 1-4 s on a loaded two-core machine.
"""

from __future__ import annotations

import math
import warnings
from collections.abc import Mapping, Sequence

import numpy as np

from camcal._dataclass import dataclass
from camcal.capture.information import (
    Blocks,
    Linearisation,
    ProjectionGrid,
    Totals,
    log_det,
    worst_sigma,
)
from camcal.errors import DegenerateError, InputError

__all__ = ["ViewSelection", "select_views", "CRITERIA", "REFERENCE_VIEWS"]

CRITERIA = ("projection", "d-optimal")
#: Views of the reference calibration (the linearisation point); all when there are fewer.
REFERENCE_VIEWS = 50
#: A view whose corners miss the reference by more than this many sigma (RMS) is a blunder.
_BLUNDER_SIGMA = 10.0
_BLUNDER_PX = 0.5
#: A view whose corners scatter about the reference by more than this many sigma (RMS) is
#: weighted down (:func:`view_weights`).
NOISY = 2.0


@dataclass(eq=False)  # arrays: no field-wise ==
class ViewSelection(Sequence):
    """The views chosen by :func:`select_views`, most informative first.

    A sequence of the chosen indices (``for i in sel``, ``sel[0]``, ``len(sel)``,
    ``np.asarray(sel)``), with what the choice rests on.

    Attributes
    ----------
    indices : (K,) int array
        Indices into the input (frame numbers for a rig), in the order chosen.
    criterion : str
        ``"projection"`` or ``"d-optimal"``.
    predicted : (K,) array
        Worst-case 1-sigma projection uncertainty over the image (at the working distance and
        at infinity, every camera) predicted after each chosen view, pixels; infinite while
        the views do not yet determine every parameter.
    predicted_all : float
        The same from every usable candidate.
    gains : (K,) array
        Relative improvement of the criterion by each chosen view (NaN for the first ones,
        before the parameters are determined).
    min_gain : float
    stopped : str
        Why the selection ended.
    sigma : float
        Noise per pixel coordinate of the reference calibration, pixels.
    distance : float
        Working distance (median board distance), target units.
    n_candidates : int
        Usable views offered (detected, posed, not blunders).
    left_out : dict index -> str
        Views offered but not usable, with the reason.
    sources : list of str
        The chosen views' sources (``"capture.mp4#123"``) where the input were Detections
        (``str(index)`` otherwise).
    reference : RigResult
        The reference calibration (the linearisation point).
    """

    indices: np.ndarray
    criterion: str
    predicted: np.ndarray
    predicted_all: float
    gains: np.ndarray
    min_gain: float
    stopped: str
    sigma: float
    distance: float
    n_candidates: int
    left_out: dict
    sources: list
    reference: object = None

    def __len__(self) -> int:
        return int(self.indices.size)

    def __getitem__(self, k):
        if isinstance(k, slice):
            return [int(i) for i in self.indices[k]]
        return int(self.indices[k])

    def __iter__(self):
        return (int(i) for i in self.indices)

    def __array__(self, dtype=None, copy=None):
        return np.asarray(self.indices, dtype=dtype)

    def __repr__(self) -> str:
        return (f"ViewSelection({len(self)} of {self.n_candidates} views, {self.criterion}, "
                f"predicted {self.predicted[-1] if len(self) else float('nan'):.4g} px)")

    def lines(self) -> list[str]:
        """What was kept and why, as sentences (for the command line and the report)."""
        K = len(self)
        if K == 0:
            return ["no view selected"]
        what = ("the worst-case projection uncertainty over the image"
                if self.criterion == "projection" else "the determinant of the information")
        out = [f"kept {K} of {self.n_candidates} usable views, chosen one by one by what each "
               f"adds to {what} ({self.criterion}; noise {self.sigma:.3g} px from a reference "
               f"calibration)",
               f"predicted worst-case projection uncertainty {_px(self.predicted[-1])} at "
               f"{self.distance:.3g} and at infinity (all {self.n_candidates} views: "
               f"{_px(self.predicted_all)})",
               f"stopped: {self.stopped}"]
        if self.left_out:
            reasons = {}
            for r in self.left_out.values():
                reasons[r] = reasons.get(r, 0) + 1
            out.append("left out: " + "; ".join(f"{n} {r}" for r, n in reasons.items()))
        return out

    def to_dict(self) -> dict:
        """JSON types (the report's "kept frames" data)."""
        return {"indices": [int(i) for i in self.indices], "sources": list(self.sources),
                "criterion": self.criterion,
                "predicted_px": [_num(v) for v in self.predicted],
                "predicted_all_px": _num(self.predicted_all),
                "gains": [_num(v) for v in self.gains], "min_gain": self.min_gain,
                "stopped": self.stopped, "sigma_px": self.sigma, "distance": self.distance,
                "n_candidates": self.n_candidates,
                "left_out": {str(k): v for k, v in self.left_out.items()}}


def _num(v: float):
    return float(v) if np.isfinite(v) else None


def _px(v: float) -> str:
    return f"{v:.3g} px" if np.isfinite(v) else "undetermined"


def select_views(detections, image_size=None, model="opencv5", max_views: int | None = None,
                 criterion: str = "projection", *, fix=None, min_gain: float = 0.01,
                 reference=None) -> ViewSelection:
    """The views to calibrate from, chosen greedily by what each adds to the information.

    See the module docstring for the method.

    Parameters
    ----------
    detections : sequence or dict name -> sequence
        One camera: per view a :class:`~camcal.Detection` (failed ones are skipped), an
        ``(object_points (n, 3), pixels (n, 2))`` pair, or None. A rig: per camera such a
        sequence with one entry per frame (as :func:`camcal.calibrate_rig` takes); the frames
        are selected, each with all the cameras that see it.
    image_size : (width, height) or dict name -> (width, height), optional
        Needed unless the views are Detections.
    model : str or dict name -> str
        Lens model(s) of the calibration the views are for.
    max_views : int, optional
        At most this many views (default: until a view adds less than ``min_gain``).
    criterion : {"projection", "d-optimal"}
    fix : sequence of str or dict name -> sequence, optional
        Parameters the calibration will hold (as ``calibrate``'s ``fix``; default
        ``("skew",)``); held parameters carry no information to gain.
    min_gain : float
        Stop when the best remaining view improves the criterion by less than this fraction
        (0 selects until ``max_views`` or no candidate is left).
    reference : CalibrationResult or RigResult, optional
        A calibration of these cameras to linearise at (skips the reference calibration).

    Returns
    -------
    ViewSelection
        A sequence of the chosen indices, most informative first.

    Raises
    ------
    InputError
        Bad arguments, or fewer than two usable views.
    DegenerateError, CalibrationError
        The reference calibration fails (the message says why).
    """
    if criterion not in CRITERIA:
        raise InputError(f"criterion must be one of {CRITERIA}, got {criterion!r}")
    if max_views is not None and (isinstance(max_views, bool) or not isinstance(max_views, int)
                                  or max_views < 1):
        raise InputError(f"max_views must be a positive integer or None, got {max_views!r}")
    if not (isinstance(min_gain, int | float) and math.isfinite(min_gain) and min_gain >= 0):
        raise InputError(f"min_gain must be a non-negative fraction, got {min_gain!r}")
    views = _as_views(detections, image_size)
    cand = _candidates(views, model, fix, reference)
    return _greedy(cand, criterion, max_views, float(min_gain))


# --- input -----------------------------------------------------------------------------------
@dataclass(eq=False)
class _Input:
    names: list
    views: dict  # name -> list per frame: Detection / pair / None, as given
    sizes: dict
    single: bool
    sources: list  # per frame, a label


def _as_views(detections, image_size) -> _Input:
    from camcal.calibration.views import per_camera

    if isinstance(detections, Mapping):
        if not detections:
            raise InputError("detections is an empty dict; give camera name -> views")
        names = list(detections)
        views = {n: list(detections[n]) for n in names}
        single = False
    elif isinstance(detections, Sequence) and not isinstance(detections, str):
        names = ["camera"]
        views = {"camera": list(detections)}
        single = True
    else:
        raise InputError(f"detections must be a list of views (Detections or (object_points, "
                         f"pixels) pairs) or a dict camera name -> list, got "
                         f"{type(detections).__name__}")
    sizes = per_camera(image_size, names, "image_size")
    first = views[names[0]]
    sources = []
    for f in range(len(first)):
        src = next((getattr(views[n][f], "source", None) for n in names
                    if f < len(views[n]) and views[n][f] is not None), None)
        sources.append(str(src) if src is not None else str(f))
    return _Input(names, views, sizes, single, sources)


# --- the linearisation point ------------------------------------------------------------------
@dataclass(eq=False)
class _Candidates:
    frames: np.ndarray  # input frame index of each usable candidate
    blocks: Blocks
    lin: Linearisation
    grid: ProjectionGrid
    left_out: dict
    reference: object
    sources: list


def _candidates(inp: _Input, model, fix, reference) -> _Candidates:
    from camcal.calibration.views import check_rig_views, per_camera, resolve_fix

    cams = check_rig_views(inp.views, dict(inp.sizes))
    F = cams[0].n_frames
    usable = sorted(set().union(*[set(cv.seen) for cv in cams]))
    if len(usable) < 2:
        raise InputError(f"only {len(usable)} usable view(s); selection needs at least two")
    fixes = per_camera(("skew",) if fix is None else fix, inp.names, "fix")
    models = per_camera(model, inp.names, "model")
    with warnings.catch_warnings():
        # the reference and the pose fit are internal: their warnings are the final
        # calibration's to give
        warnings.simplefilter("ignore")
        ref = reference if reference is not None else _reference(inp, cams, usable, models,
                                                                 fixes)
        rig = getattr(ref, "rig_result", ref)
        if not hasattr(rig, "cameras") or set(rig.cameras) != set(inp.names):
            raise InputError(f"reference must be a calibration of the cameras {inp.names}")
        posed = _posed(inp, rig)
    sigma = float(rig.sigma)
    parts = []
    for n in inp.names:
        cam = rig.cameras[n]
        fixed, aspect = resolve_fix(cam.lens, fixes[n])
        free = tuple(p for p in cam.param_names if p not in fixed)
        parts.append((n, cam, free, aspect, posed.cam_from_rig[n]))
    lin = Linearisation(parts, sigma)
    left_out = {f: "not seen" for f in range(F) if f not in set(usable)}
    limit = max(_BLUNDER_SIGMA * sigma, _BLUNDER_PX)
    frames = []
    for f in usable:
        pose = posed.rig_from_board[f]
        if pose is None:
            left_out[f] = "no pose"
            continue
        rms = np.asarray(posed.per_frame_rms[f], dtype=float)
        if np.any(rms[np.isfinite(rms)] > limit):
            left_out[f] = f"corners off the reference by more than {limit:.2g} px"
            continue
        frames.append(f)
    if len(frames) < 2:
        raise InputError(f"only {len(frames)} view(s) fit the reference calibration; "
                         "selection needs at least two")
    per_cam = [[(cv.by_frame.object_points[f], cv.by_frame.image_points[f])
                if cv.by_frame.object_points[f] is not None else None for f in frames]
               for cv in cams]
    poses = [posed.rig_from_board[f] for f in frames]
    blocks = lin.blocks(per_cam, poses, view_weights(posed.per_frame_rms[frames], sigma))
    distance = _working_distance(lin, per_cam, poses)
    return _Candidates(np.asarray(frames), blocks, lin, ProjectionGrid(lin, distance),
                       left_out, ref, inp.sources)


def view_weights(rms: np.ndarray, sigma: float) -> np.ndarray:
    """``(F,)`` weights of frames whose corners scatter about the calibration by ``rms``
    ``(F, C)`` (NaN where a camera does not see the frame): ``(NOISY sigma / rms)^2`` for the
    frame's worst camera, at most 1 - a frame noisier than ``NOISY`` times the noise (blurred,
    compressed, a bent board) counts as that much less information."""
    r = np.asarray(rms, dtype=np.float64).reshape(len(rms), -1)
    worst = np.where(np.isnan(r), -np.inf, r).max(axis=1)
    ok = np.isfinite(worst) & (worst > 0)
    w = np.ones(worst.shape)
    w[ok] = np.minimum(1.0, (NOISY * sigma / worst[ok]) ** 2)
    return w


def _footprint(X: np.ndarray, uv: np.ndarray, size) -> np.ndarray:
    """Five numbers describing where a view's corners lie in the image: centre, spread along
    u and v, and their correlation (the board's place, size, tilt and roll, roughly)."""
    w, h = size
    m = uv.mean(axis=0)
    c = np.cov(uv.T) if uv.shape[0] > 1 else np.zeros((2, 2))
    su, sv = math.sqrt(max(c[0, 0], 0.0)), math.sqrt(max(c[1, 1], 0.0))
    r = c[0, 1] / (su * sv) if su * sv > 0 else 0.0
    return np.array([m[0] / w, m[1] / h, 2 * su / w, 2 * sv / h, 0.5 * r])


def _spread(inp: _Input, cams, usable: list, n: int) -> list[int]:
    """``n`` of the usable frames by farthest-point sampling on the cameras' footprints."""
    if len(usable) <= n:
        return list(usable)
    D = []
    for f in usable:
        row = []
        for cv in cams:
            X = cv.by_frame.object_points[f]
            if X is None:
                row.append(np.array([0.0, 0.0, 0.0, 0.0, 0.0, 1.0]))
            else:
                row.append(np.append(_footprint(X, cv.by_frame.image_points[f],
                                                 cv.by_frame.image_size), 0.0))
        D.append(np.concatenate(row))
    D = np.asarray(D)
    first = int(np.argmax(np.linalg.norm(D - D.mean(axis=0), axis=1)))
    chosen = [first]
    dist = np.linalg.norm(D - D[first], axis=1)
    for _ in range(n - 1):
        k = int(np.argmax(dist))
        chosen.append(k)
        dist = np.minimum(dist, np.linalg.norm(D - D[k], axis=1))
    return [usable[k] for k in sorted(chosen)]


def _reference(inp: _Input, cams, usable, models, fixes):
    """The reference calibration on up to :data:`REFERENCE_VIEWS` spread views."""
    from camcal.calibration.driver import calibrate_rig

    sub = _spread(inp, cams, usable, REFERENCE_VIEWS)
    views = {cv.name: [_pair(cv, f) for f in sub] for cv in cams}
    sizes = {cv.name: cv.by_frame.image_size for cv in cams}
    try:
        return calibrate_rig(views, sizes, models=models, fix=fixes)
    except (InputError, DegenerateError):
        if len(sub) == len(usable):
            raise
        # the spread subset may leave a camera unconnected: all the views then
        views = {cv.name: [_pair(cv, f) for f in usable] for cv in cams}
        return calibrate_rig(views, sizes, models=models, fix=fixes)


def _pair(cv, f):
    X = cv.by_frame.object_points[f]
    return None if X is None else (X, cv.by_frame.image_points[f])


@dataclass(eq=False)
class _Posed:
    """Board poses of every input frame (None where not fitted) with the cameras held."""

    rig_from_board: list
    per_frame_rms: np.ndarray  # (F, C)
    cam_from_rig: dict
    sigma: float


def _posed(inp: _Input, rig) -> _Posed:
    """Every frame's board pose with the reference's intrinsics held (a pose-only fit; the
    extrinsics of a rig are refitted on all the frames)."""
    from camcal.calibration.driver import calibrate_rig

    sizes = {n: rig.cameras[n].image_size for n in inp.names}
    views = {n: [None if (e is None or (hasattr(e, "ok") and not e.ok)) else e
                 for e in inp.views[n]] for n in inp.names}
    F = len(views[inp.names[0]])
    # only the frames some camera sees: calibrate_rig's poses of a single camera are indexed
    # by its seen views, not by frame, when a frame is None
    frames = [f for f in range(F) if any(views[n][f] is not None for n in inp.names)]
    res = calibrate_rig({n: [views[n][f] for f in frames] for n in inp.names}, sizes,
                        cameras=dict(rig.cameras), reject=False, stages=False)
    poses: list = [None] * F
    rms = np.full((F, len(inp.names)), np.nan)
    for k, f in enumerate(frames):
        poses[f] = res.rig_from_board[k]
        rms[f] = res.per_frame_rms[k]
    return _Posed(poses, rms, dict(res.cam_from_rig), float(res.sigma))


def _working_distance(lin: Linearisation, per_cam, poses) -> float:
    """Median distance from the cameras to the board's centre over the views, target units."""
    d = []
    for c, part in enumerate(lin.parts):
        for f, pose in enumerate(poses):
            v = per_cam[c][f]
            if v is None:
                continue
            centre = np.asarray(v[0], dtype=float).reshape(-1, 3).mean(axis=0)
            p = part.cam_from_rig.apply(pose.apply(centre))
            d.append(float(np.linalg.norm(p)))
    return float(np.median(d))


# --- the greedy selection ---------------------------------------------------------------------
def _greedy(cand: _Candidates, criterion: str, max_views, min_gain: float) -> ViewSelection:
    blocks, pg = cand.blocks, cand.grid
    S = cand.lin.n_shared
    tot = Totals.empty(blocks)
    remaining = np.ones(blocks.n, bool)
    chosen, predicted, gains = [], [], []
    current = np.inf  # criterion of the set so far (with the prior): sigma or -log det
    limit = blocks.n if max_views is None else min(max_views, blocks.n)
    stopped = f"every one of the {blocks.n} usable views is kept"
    determined = False
    while len(chosen) < limit:
        idx = np.flatnonzero(remaining)
        sub = blocks.take(idx)
        if criterion == "projection":
            vals = worst_sigma(pg, tot, sub)
            k = int(np.argmin(vals))
            best = float(vals[k])
            gain = (current - best) / current if np.isfinite(current) else np.nan
        else:
            vals = -log_det(tot, sub)
            k = int(np.argmin(vals))
            best = float(vals[k])
            gain = (1.0 - math.exp(-(current - best) / (2 * S))) if np.isfinite(current) \
                else np.nan
        if determined and min_gain > 0 and gain < min_gain:
            stopped = (f"the next best view ({cand.sources[cand.frames[idx[k]]]}) would improve "
                       f"the criterion by {100 * max(gain, 0.0):.2g} % (< {100 * min_gain:g} %)")
            break
        chosen.append(int(idx[k]))
        remaining[idx[k]] = False
        tot = tot.add(blocks, idx[k])
        plain = float(worst_sigma(pg, tot.without_prior()))
        # the views fix every parameter themselves once the prior no longer changes the
        # projection criterion (by a percent)
        determined = determined or bool(np.isfinite(plain) and plain <= 1.01 * float(
            worst_sigma(pg, tot)))
        predicted.append(plain if np.isfinite(plain) else np.inf)
        gains.append(gain if determined else np.nan)
        current = best
    else:
        if max_views is not None and limit == max_views and limit < blocks.n:
            stopped = f"max_views={max_views} reached"
    all_tot = Totals.empty(blocks).without_prior().add(blocks, np.arange(blocks.n))
    sel = cand.frames[np.asarray(chosen, dtype=np.intp)]
    return ViewSelection(
        indices=sel, criterion=criterion, predicted=np.asarray(predicted, dtype=float),
        predicted_all=float(worst_sigma(pg, all_tot)), gains=np.asarray(gains, dtype=float),
        min_gain=min_gain, stopped=stopped, sigma=cand.lin.sigma, distance=pg.distance,
        n_candidates=int(blocks.n), left_out=dict(sorted(cand.left_out.items())),
        sources=[cand.sources[f] for f in sel], reference=cand.reference)
