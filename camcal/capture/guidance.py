"""Capture guidance: where to hold the board next.

:func:`guide` takes a calibration (or views and a camera) and returns the next board poses to
capture, best first. Each candidate is judged as :mod:`camcal.capture.selection` judges a
view - by what it would add to the calibration's information (the calibration's own
Jacobians at its solution, :mod:`camcal.capture.information`) - except that the candidate is
not a detection but a pose the user could hold: its corners are the current camera's
projection of the board at that pose, and their noise is the calibration's. The next best
pose is the one that most lowers the worst-case projection uncertainty over the image (at the
working distance and at infinity; AprilCal's "Max Expected Reprojection Error", Richardson,
Strom & Olson, IROS 2013), or most raises the determinant of the information
(``criterion="d-optimal"``; Peng & Sturm's "Calibration wizard", ICCV 2019, reduces the trace
of the intrinsics' covariance, of which the determinant is the unit-free form).
The list is a plan: the second pose is the best given the first, and so on, so the poses do
not repeat each other.

*Candidates* come from a dictionary - board centres on a grid of image positions, distances
at which the board spans a given fraction of the image diagonal, and orientations tilted by
0, 25 and 50 degrees from facing the camera about eight axes across the line of sight (the
angle a detector sees) - of which only the poses that keep the whole board inside the image
(10 px from its border, where a detector finds it) and in front of the camera are kept. For a
rig, every camera's dictionary is offered, each pose with all the cameras that see the whole
board: a pose seen by two cameras counts for the baseline.

*Enough.* When the worst-case projection uncertainty is already below ``enough`` (default
twice the noise sigma), the guidance says so; it still lists the poses that would help most.
The worst case sits in the image's corners (which no board's corners reach: they are
extrapolated) and at infinity; when even there the calibration is within twice the noise of a
single corner, it is within the noise over most of the image, and each further view changes
the worst case by a percent or two (``bench/capture.py --guidance``).
"""

from __future__ import annotations

import math
import warnings
from collections.abc import Mapping

import numpy as np

from camcal._dataclass import dataclass
from camcal.camera import Camera
from camcal.capture.information import (
    Blocks,
    Linearisation,
    ProjectionGrid,
    Totals,
    log_det,
    worst_sigma,
)
from camcal.errors import InputError
from camcal.geometry import so3
from camcal.geometry.pose import Pose
from camcal.targets import Target, parse

__all__ = ["Guidance", "Suggestion", "candidate_poses", "guide", "ENOUGH_SIGMA"]

#: "Enough" when the worst-case projection uncertainty is below this multiple of the noise.
ENOUGH_SIGMA = 2.0
#: The dictionary's defaults: board-centre positions (nx, ny), fills of the image diagonal,
#: tilts in degrees (each about ``AZIMUTHS`` axes in the image plane).
POSITIONS = (5, 4)
FILLS = (0.3, 0.45, 0.65)
TILTS = (0.0, 25.0, 50.0)
AZIMUTHS = 8
MARGIN_PX = 10.0
_OUTLINE_STEPS = 12  # points per edge of a drawn outline (distortion bends the edges)
_WORDS = ("right", "bottom right", "bottom", "bottom left", "left", "top left", "top",
          "top right")


@dataclass(eq=False)  # arrays: no field-wise ==
class Suggestion:
    """One board pose to capture.

    Attributes
    ----------
    pose : Pose
        ``cam_from_board`` of the (first) camera.
    predicted : float
        Worst-case 1-sigma projection uncertainty over the image after adding this pose (and
        the ones before it in the list), pixels.
    gain : float
        Relative improvement of the criterion by this pose.
    outline : (k, 2) array
        The board's printed outline in the first camera's image, pixels (a closed polygon
        along the edges; empty when the first camera of a rig does not see the pose).
    outlines : dict name -> (k, 2) array
        Every camera that sees the whole board at this pose.
    centre : (2,) array
        Pixel of the board's centre in the first camera (NaN when it does not see it).
    distance : float
        Of the board's centre from the first camera, target units.
    tilt_deg : float
        Angle between the board's normal and the first camera's line of sight to it.
    description : str
        In words, for the person holding the board.
    """

    pose: Pose
    predicted: float
    gain: float
    outline: np.ndarray
    outlines: dict
    centre: np.ndarray
    distance: float
    tilt_deg: float
    description: str

    def to_dict(self) -> dict:
        return {"rvec": self.pose.rvec.tolist(), "t": self.pose.t.tolist(),
                "predicted_px": _num(self.predicted), "gain": _num(self.gain),
                "outlines_px": {k: np.round(v, 2).tolist() for k, v in self.outlines.items()},
                "centre_px": [_num(c) for c in self.centre], "distance": self.distance,
                "tilt_deg": self.tilt_deg, "description": self.description}


def _num(v):
    return float(v) if np.isfinite(v) else None


@dataclass(eq=False)  # arrays: no field-wise ==
class Guidance:
    """The next board poses to capture, best first (a sequence of :class:`Suggestion`).

    Attributes
    ----------
    suggestions : list of Suggestion
    current : float
        Worst-case projection uncertainty of the views so far, pixels.
    enough : float
        The threshold below which the views are enough, pixels.
    sigma : float
        Noise per pixel coordinate, pixels.
    distance : float
        Working distance (median board distance of the views so far), target units.
    criterion : str
    n_views : int
        Views so far.
    n_candidates : int
        Poses of the dictionary that keep the board in view.
    image_sizes : dict name -> (width, height)
    existing : dict name -> list of (k, 2) arrays
        The outlines of the views so far (for the picture).
    """

    suggestions: list
    current: float
    enough: float
    sigma: float
    distance: float
    criterion: str
    n_views: int
    n_candidates: int
    image_sizes: dict
    existing: dict

    def __len__(self) -> int:
        return len(self.suggestions)

    def __getitem__(self, k):
        return self.suggestions[k]

    def __iter__(self):
        return iter(self.suggestions)

    @property
    def is_enough(self) -> bool:
        """Whether the views so far are already enough (``current <= enough``)."""
        return bool(self.current <= self.enough)

    def lines(self) -> list[str]:
        """The guidance as sentences (the command line and the report's section)."""
        out = [f"{self.n_views} views so far: worst-case projection uncertainty "
               f"{_px(self.current)} over the image (at {self.distance:.3g} and at infinity; "
               f"noise {self.sigma:.3g} px)"]
        if self.is_enough:
            out.append(f"the views are enough: the worst-case projection uncertainty is below "
                       f"{self.enough:.3g} px ({ENOUGH_SIGMA:g} x the noise); more views "
                       "would change little")
        else:
            out.append(f"not yet enough (the target is {self.enough:.3g} px, {ENOUGH_SIGMA:g} "
                       "x the noise); add views next:")
        for k, s in enumerate(self.suggestions, 1):
            out.append(f"{k}. {s.description}: worst case -> {_px(s.predicted)} "
                       f"({100 * s.gain:.0f} % better)")
        return out

    def section(self) -> dict:
        """The report's "where to add views next" section: its title, sentences, the
        suggestions (poses, outlines, predicted criterion) and the picture's data."""
        return {"title": "Where to add views next", "lines": self.lines(),
                "enough": self.is_enough, "current_px": _num(self.current),
                "enough_px": self.enough, "sigma_px": self.sigma, "distance": self.distance,
                "criterion": self.criterion, "n_views": self.n_views,
                "n_candidates": self.n_candidates,
                "image_sizes": {k: list(v) for k, v in self.image_sizes.items()},
                "suggestions": [s.to_dict() for s in self.suggestions]}

    def picture(self, path=None, camera: str | None = None, image=None) -> np.ndarray:
        """The outlines on the image: the views so far in grey, the suggestions numbered in
        colour (the first thickest). Returns the BGR image and writes it as PNG to ``path``.

        Parameters
        ----------
        path : str or PathLike, optional
        camera : str, optional
            Which camera of a rig (default: the first).
        image : (h, w) or (h, w, 3) uint8 array, optional
            A frame of that camera to draw on (default: a white canvas).
        """
        import cv2

        name = camera if camera is not None else next(iter(self.image_sizes))
        if name not in self.image_sizes:
            raise InputError(f"camera {name!r} is not one of {list(self.image_sizes)}")
        w, h = self.image_sizes[name]
        if image is None:
            canvas = np.full((h, w, 3), 255, np.uint8)
        else:
            img = np.asarray(image)
            if img.shape[:2] != (h, w):
                raise InputError(f"image is {img.shape[1]}x{img.shape[0]}, the camera's image "
                                 f"is {w}x{h}")
            img = img.astype(np.uint8)
            canvas = cv2.cvtColor(img, cv2.COLOR_GRAY2BGR) if img.ndim == 2 else img.copy()
        scale = max(1, round(max(w, h) / 640))
        # the image's border, so that a white canvas shows where the image ends
        cv2.rectangle(canvas, (0, 0), (w - 1, h - 1), (90, 90, 90), scale)
        for o in self.existing.get(name, []):
            cv2.polylines(canvas, [_int(o)], True, (170, 170, 170), scale, cv2.LINE_AA)
        colours = [(40, 40, 220), (30, 140, 240), (40, 170, 40), (200, 120, 30), (160, 60, 160)]
        for k, s in reversed(list(enumerate(self.suggestions))):
            o = s.outlines.get(name)
            if o is None or not len(o):
                continue
            col = colours[k % len(colours)]
            cv2.polylines(canvas, [_int(o)], True, col, scale * (3 if k == 0 else 2),
                          cv2.LINE_AA)
            c = o.mean(axis=0)
            cv2.putText(canvas, str(k + 1), (int(c[0]) - 8 * scale, int(c[1]) + 8 * scale),
                        cv2.FONT_HERSHEY_SIMPLEX, 0.8 * scale, col, 2 * scale, cv2.LINE_AA)
        if path is not None:
            from camcal.io.atomic import atomic_write_bytes

            atomic_write_bytes(path, _png(canvas))
        return canvas

    def png(self, camera: str | None = None, image=None) -> bytes:
        """:meth:`picture` as PNG bytes (for a report: ``data:image/png;base64,...``)."""
        return _png(self.picture(camera=camera, image=image))


def _png(canvas: np.ndarray) -> bytes:
    import cv2

    ok, buf = cv2.imencode(".png", canvas)
    if not ok:  # pragma: no cover - PNG encoding of a uint8 image does not fail
        raise InputError("could not encode the guidance picture as PNG")
    return buf.tobytes()


def _int(o: np.ndarray) -> np.ndarray:
    return np.round(o).astype(np.int32).reshape(-1, 1, 2)


def _px(v: float) -> str:
    return f"{v:.3g} px" if np.isfinite(v) else "undetermined"


# --- the dictionary ---------------------------------------------------------------------------
def _outline_points(t: Target) -> np.ndarray:
    """``(4 _OUTLINE_STEPS, 3)`` points along the printed outline's edges, a closed loop."""
    x0, y0, x1, y1 = t.outline
    s = np.linspace(0.0, 1.0, _OUTLINE_STEPS, endpoint=False)
    edges = [np.column_stack([x0 + (x1 - x0) * s, np.full_like(s, y0)]),
             np.column_stack([np.full_like(s, x1), y0 + (y1 - y0) * s]),
             np.column_stack([x1 - (x1 - x0) * s, np.full_like(s, y1)]),
             np.column_stack([np.full_like(s, x0), y1 - (y1 - y0) * s])]
    P = np.concatenate(edges)
    return np.column_stack([P, np.zeros(len(P))])


def _inside(uv: np.ndarray, size, margin: float) -> np.ndarray:
    """``(..., n, 2)`` -> ``(...,)``: every point finite and ``margin`` px inside the image."""
    w, h = size
    ok = np.isfinite(uv).all(axis=-1)
    ok &= (uv[..., 0] >= margin - 0.5) & (uv[..., 0] <= w - 0.5 - margin)
    ok &= (uv[..., 1] >= margin - 0.5) & (uv[..., 1] <= h - 0.5 - margin)
    return ok.all(axis=-1)


def candidate_poses(camera: Camera, target, positions=POSITIONS, fills=FILLS, tilts=TILTS,
                    azimuths: int = AZIMUTHS, margin_px: float = MARGIN_PX) -> list[Pose]:
    """The dictionary of board poses that keep the whole board in view (``cam_from_board``).

    Board centres on an ``nx x ny`` grid of pixels (from 10 % to 90 % of the width and
    height), at the distances where the board spans each of ``fills`` of the image diagonal,
    facing the camera along the line of sight to its centre (the printed side,
    ``target.front_view``) and tilted from there by each of ``tilts`` (degrees) about
    ``azimuths`` axes across the line of sight (one orientation at tilt 0).

    Parameters
    ----------
    camera : Camera
        With an ``image_size``.
    target : Target or spec str
    positions : (nx, ny)
    fills : sequence of float
    tilts : sequence of float
        Degrees, below 90.
    azimuths : int
    margin_px : float
        The whole printed outline and every point stay this far inside the image.

    Returns
    -------
    list of Pose
    """
    t = parse(target) if isinstance(target, str) else target
    if not isinstance(t, Target):
        raise InputError(f"target must be a Target or a spec string, got {type(target).__name__}")
    if not isinstance(camera, Camera) or camera.image_size is None:
        raise InputError("the camera needs an image_size to place the board in its image")
    if any(not (0.0 <= a < 90.0) for a in tilts):
        raise InputError(f"tilts must be degrees in [0, 90), got {tilts}")
    w, h = camera.image_size
    X = t.object_points
    O = _outline_points(t)
    x0, y0, x1, y1 = t.outline
    centre = np.array([(x0 + x1) / 2, (y0 + y1) / 2, 0.0])
    size = math.hypot(x1 - x0, y1 - y0)
    f = 0.5 * (camera.params[0] + camera.params[1])
    diag = math.hypot(w, h)
    nx, ny = positions
    px = np.stack(np.meshgrid(np.linspace(0.1, 0.9, nx) * (w - 1),
                              np.linspace(0.1, 0.9, ny) * (h - 1)), axis=-1).reshape(-1, 2)
    rays = camera.unproject(px)
    orient = [np.eye(3)]
    for a in tilts:
        if a <= 0:
            continue
        for k in range(int(azimuths)):
            phi = 2 * math.pi * k / int(azimuths)
            orient.append(so3.exp(math.radians(a) * np.array([math.cos(phi), math.sin(phi), 0.0])))
    front = np.asarray(t.front_view, dtype=np.float64)
    Rs, ts = [], []
    for ray in rays:
        if not (np.all(np.isfinite(ray)) and ray[2] > 0):
            continue
        # the board faces the camera along the ray through its centre, then tilts about axes
        # across that line of sight: the tilt is the angle a detector sees
        r = ray / np.linalg.norm(ray)
        axis = np.cross([0.0, 0.0, 1.0], r)
        s_ = np.linalg.norm(axis)
        Q = so3.exp(axis / s_ * math.atan2(s_, r[2])) if s_ > 1e-12 else np.eye(3)
        for fill in fills:
            d = f * size / (fill * diag)
            P = r * d
            for Rt in orient:
                R = Q @ Rt @ front
                Rs.append(R)
                ts.append(P - R @ centre)
    if not Rs:
        return []
    R = np.stack(Rs)
    T = np.stack(ts)
    pts = np.concatenate([X, O])
    cam_pts = np.einsum("vij,nj->vni", R, pts) + T[:, None]
    front_ok = (cam_pts[..., 2] > 0).all(axis=1)
    uv = camera.project(cam_pts)
    keep = front_ok & _inside(uv, (w, h), margin_px)
    return [Pose(R[k], T[k]) for k in np.flatnonzero(keep)]


# --- the state: a calibration, or views and a camera -----------------------------------------
@dataclass(eq=False)
class _State:
    lin: Linearisation
    blocks: Blocks  # the views so far
    per_cam: list  # per camera, per frame so far: (X, uv) or None
    poses: list  # rig_from_board of the frames so far


def _from_result(res) -> _State:
    from camcal.calibration.problem import _ASPECT_LABEL
    from camcal.capture.selection import view_weights

    rig = getattr(res, "rig_result", res)
    parts, per_cam = [], []
    frames = [f for f, p in enumerate(rig.rig_from_board) if p is not None]
    for n in rig.rig.names:
        cr = rig.camera_results[n]
        cam = rig.cameras[n]
        free = tuple(p for p in cam.param_names if p not in set(cr.fixed))
        aspect = any(_ASPECT_LABEL in str(c) for c in cr.covariance_names)
        parts.append((n, cam, free, aspect, rig.cam_from_rig[n]))
        dropped = {o.view for o in cr.outliers if o.index is None}
        bad: dict[int, set] = {}
        for o in cr.outliers:
            if o.index is not None:
                bad.setdefault(o.view, set()).add(o.index)
        col = []
        views = cr.views
        for f in frames:
            X = None if views is None else views.object_points[f]
            if X is None or f in dropped:
                col.append(None)
                continue
            keep = np.ones(len(X), bool)
            keep[list(bad.get(f, ()))] = False
            col.append((X[keep], views.image_points[f][keep]))
        per_cam.append(col)
    if not any(v is not None for col in per_cam for v in col):
        raise InputError("the calibration result holds no views to judge new ones against "
                         "(a result read back from a file?); give the views and camera=")
    lin = Linearisation(parts, float(rig.sigma))
    poses = [rig.rig_from_board[f] for f in frames]
    w = view_weights(np.asarray(rig.per_frame_rms)[frames], lin.sigma)
    return _State(lin, lin.blocks(per_cam, poses, w), per_cam, poses)


def _from_views(views, camera, image_size, fix, sigma) -> _State:
    from camcal.calibration.views import check_rig_views, per_camera, resolve_fix
    from camcal.capture.selection import _as_views, _posed, view_weights

    inp = _as_views(views, image_size)
    if camera is None:
        raise InputError("guide needs a calibration result, or views with camera= (the "
                         "camera they were taken with)")
    cams = dict(camera) if isinstance(camera, Mapping) else {inp.names[0]: camera}
    if set(cams) != set(inp.names):
        raise InputError(f"camera= must name the cameras {inp.names}, got {list(cams)}")
    for n, c in cams.items():
        if not isinstance(c, Camera):
            raise InputError(f"camera {n!r} must be a camcal.Camera, got {type(c).__name__}")
        if inp.sizes[n] is None:
            inp.sizes[n] = c.image_size
    checked = check_rig_views(inp.views, dict(inp.sizes))
    fixes = per_camera(("skew",) if fix is None else fix, inp.names, "fix")
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        posed = _posed(inp, _Known(cams))
    s = float(posed.sigma if sigma is None else sigma)
    parts = []
    for n in inp.names:
        fixed, aspect = resolve_fix(cams[n].lens, fixes[n])
        free = tuple(p for p in cams[n].param_names if p not in fixed)
        parts.append((n, cams[n], free, aspect, posed.cam_from_rig[n]))
    lin = Linearisation(parts, s)
    frames = [f for f, p in enumerate(posed.rig_from_board) if p is not None]
    per_cam = [[(cv.by_frame.object_points[f], cv.by_frame.image_points[f])
                if cv.by_frame.object_points[f] is not None else None for f in frames]
               for cv in checked]
    poses = [posed.rig_from_board[f] for f in frames]
    w = view_weights(posed.per_frame_rms[frames], s)
    return _State(lin, lin.blocks(per_cam, poses, w), per_cam, poses)


class _Known:
    """What :func:`camcal.capture.selection._posed` reads of a reference: the cameras."""

    def __init__(self, cameras: dict):
        self.cameras = cameras


# --- guide ------------------------------------------------------------------------------------
def guide(result_or_views, target, n: int = 5, *, camera=None, image_size=None,
          criterion: str = "projection", fix=None, sigma: float | None = None,
          enough: float | None = None, positions=POSITIONS, fills=FILLS, tilts=TILTS,
          margin_px: float = MARGIN_PX) -> Guidance:
    """The next board poses to capture, best first.

    Parameters
    ----------
    result_or_views : CalibrationResult, RigResult, or views
        A calibration (its cameras, views, poses and noise), or the views so far (as
        :func:`camcal.select_views` takes them) with ``camera=``.
    target : Target or spec str
        The board.
    n : int
        How many poses.
    camera : Camera or dict name -> Camera, optional
        With views: the camera(s) they were taken with (e.g. ``camcal.load_camera``).
    image_size : (width, height) or dict, optional
        With views that are not Detections.
    criterion : {"projection", "d-optimal"}
    fix : sequence of str or dict, optional
        With views: the parameters the calibration holds (default ``("skew",)``).
    sigma : float, optional
        With views: the corners' noise, pixels (default: from fitting the views' poses with
        the camera held, which a camera from other data overstates).
    enough : float, optional
        Pixels; default :data:`ENOUGH_SIGMA` times the noise.
    positions, fills, tilts, margin_px
        The dictionary (:func:`candidate_poses`).

    Returns
    -------
    Guidance

    Raises
    ------
    InputError
        Bad arguments; no pose of the dictionary keeps the board in view.
    """
    from camcal.capture.selection import CRITERIA

    t = parse(target) if isinstance(target, str) else target
    if not isinstance(t, Target):
        raise InputError(f"target must be a Target or a spec string, got {type(target).__name__}")
    if isinstance(n, bool) or not isinstance(n, int) or n < 1:
        raise InputError(f"n must be a positive integer, got {n!r}")
    if criterion not in CRITERIA:
        raise InputError(f"criterion must be one of {CRITERIA}, got {criterion!r}")
    if enough is not None and not (isinstance(enough, int | float) and enough > 0):
        raise InputError(f"enough must be a positive number of pixels, got {enough!r}")
    if hasattr(result_or_views, "rig_result") or hasattr(result_or_views, "camera_results"):
        st = _from_result(result_or_views)
    else:
        st = _from_views(result_or_views, camera, image_size, fix, sigma)
    lin = st.lin
    from camcal.capture.selection import _working_distance

    distance = _working_distance(lin, st.per_cam, st.poses)
    pg = ProjectionGrid(lin, distance)
    cand_poses, cand_views = _candidates(lin, t, positions, fills, tilts, margin_px)
    if not cand_poses:
        raise InputError("no pose of the dictionary keeps the whole board inside the image; "
                         "the board is too large for this camera at these fills - give "
                         "smaller fills")
    cb = lin.blocks(cand_views, cand_poses)
    tot = Totals.empty(st.blocks).add(st.blocks, np.arange(st.blocks.n)).without_prior()
    current = float(worst_sigma(pg, tot))
    threshold = float(ENOUGH_SIGMA * lin.sigma if enough is None else enough)
    picks = _plan(pg, tot, cb, criterion, min(n, len(cand_poses)), lin.n_shared, current)
    suggestions = [_suggestion(lin, t, cand_poses[k], pred, gain) for k, pred, gain in picks]
    existing = {p.name: [] for p in lin.parts}
    O = _outline_points(t)
    for c, part in enumerate(lin.parts):
        for f, pose in enumerate(st.poses):
            if st.per_cam[c][f] is not None:
                existing[part.name].append(part.camera.project(O, part.cam_from_rig @ pose))
    return Guidance(suggestions, current, threshold, lin.sigma, distance, criterion,
                    st.blocks.n, len(cand_poses),
                    {p.name: tuple(p.camera.image_size) for p in lin.parts}, existing)


def _candidates(lin: Linearisation, t: Target, positions, fills, tilts, margin_px):
    """Every camera's dictionary in the rig frame, each pose with the cameras that see the
    whole board: ``(poses, per-camera views)``."""
    poses = []
    for part in lin.parts:
        rig_from_cam = part.cam_from_rig.inverse()
        poses += [rig_from_cam @ p for p in candidate_poses(part.camera, t, positions, fills,
                                                              tilts, margin_px=margin_px)]
    X = t.object_points
    O = _outline_points(t)
    views = []
    for part in lin.parts:
        col = []
        for p in poses:
            cp = part.cam_from_rig @ p
            pts = cp.apply(np.concatenate([X, O]))
            uv = part.camera.project(pts[: len(X)]) if np.all(pts[:, 2] > 0) else None
            ok = uv is not None and _inside(np.concatenate([uv, part.camera.project(
                pts[len(X):])]), part.camera.image_size, margin_px)
            col.append((X, uv) if ok else None)
        views.append(col)
    return poses, views


def _plan(pg, tot: Totals, cb: Blocks, criterion: str, n: int, S: int, current: float):
    """Greedy: ``n`` of ``(candidate index, predicted worst-case sigma, relative gain)``."""
    picks = []
    remaining = np.ones(cb.n, bool)
    cur_d = -float(log_det(tot))
    for _ in range(n):
        idx = np.flatnonzero(remaining)
        sub = cb.take(idx)
        if criterion == "projection":
            vals = worst_sigma(pg, tot, sub)
        else:
            vals = -log_det(tot, sub)
        k = int(np.argmin(vals))
        tot = tot.add(cb, idx[k])
        pred = float(worst_sigma(pg, tot))
        if criterion == "projection":
            gain = (current - pred) / current if np.isfinite(current) else np.nan
        else:
            d = float(vals[k])
            gain = 1.0 - math.exp(-(cur_d - d) / (2 * S)) if np.isfinite(cur_d) else np.nan
            cur_d = d
        picks.append((int(idx[k]), pred, gain))
        current = pred
        remaining[idx[k]] = False
    return picks


def _suggestion(lin: Linearisation, t: Target, pose: Pose, predicted: float,
                gain: float) -> Suggestion:
    O = _outline_points(t)
    x0, y0, x1, y1 = t.outline
    centre3 = np.array([(x0 + x1) / 2, (y0 + y1) / 2, 0.0])
    outlines = {}
    for part in lin.parts:
        cp = part.cam_from_rig @ pose
        pts = cp.apply(O)
        if np.all(pts[:, 2] > 0):
            uv = part.camera.project(pts)
            if _inside(uv, part.camera.image_size, 0.0):
                outlines[part.name] = uv
    first = lin.parts[0]
    cam_pose = first.cam_from_rig @ pose
    c = cam_pose.apply(centre3)
    dist = float(np.linalg.norm(c))
    normal = cam_pose.R @ np.linalg.inv(np.asarray(t.front_view, float)) @ np.array([0, 0, 1.0])
    tilt = math.degrees(math.acos(min(1.0, abs(float(normal @ c)) / dist)))
    centre_px = first.camera.project(c) if first.name in outlines else np.full(2, np.nan)
    words = _describe(first.camera, centre_px, dist, tilt, normal, list(outlines), lin)
    return Suggestion(pose=cam_pose, predicted=predicted, gain=gain,
                      outline=outlines.get(first.name, np.zeros((0, 2))), outlines=outlines,
                      centre=centre_px, distance=dist, tilt_deg=tilt, description=words)


def _describe(cam: Camera, centre_px, dist, tilt, normal, seen, lin) -> str:
    w, h = cam.image_size
    if np.all(np.isfinite(centre_px)):
        u, v = centre_px
        col = ("left", "", "right")[min(2, int(3 * u / w))]
        row = ("top", "", "bottom")[min(2, int(3 * v / h))]
        region = f"{row} {col}".strip() or "centre"
        pos = f"board centre at ({u:.0f}, {v:.0f}) px ({region} of the image)"
    else:
        pos = "board outside the first camera's view"
    s = f"{pos}, {dist:.3g} from the camera"
    if tilt < 5:
        s += ", facing the camera"
    else:
        # the far side of a plane with normal n leans towards -(n_x, n_y) in the image
        a = math.degrees(math.atan2(-normal[1], -normal[0])) % 360
        s += f", tilted {tilt:.0f} deg with its {_WORDS[int(((a + 22.5) % 360) // 45)]} edge " \
             "farther away"
    if len(lin.parts) > 1:
        s += f" (seen by {', '.join(seen)})"
    return s
