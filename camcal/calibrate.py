"""Camera calibration from target observations: ``camcal.calibrate``.

The pipeline is a sequence of named stages, each a function that returns values:

1. :func:`check_views` - validate the per-view lists (same input as ``cv2.calibrateCamera``).
2. :func:`initialise` - closed forms: a planar target gives homographies and Zhang's intrinsics
   (Zhang, TPAMI 2000, sections 3.1 and 3.3), a non-coplanar target the DLT and its
   decomposition (Hartley & Zisserman, 2nd ed., sections 7.1 and 6.2.4), a fisheye an
   equidistant start found without a pinhole assumption (:func:`initialise_fisheye`). Views that
   cannot be initialised are dropped with a reason.
3. :func:`refine` - Levenberg-Marquardt on the reprojection error (:mod:`camcal.optimize`),
   stage by stage: a radial start (core + ``k1, k2``) before the full model where the model has
   many coefficients.
4. :func:`reject_outliers` - corners whose residual is far beyond the robust noise level, and
   views that do not fit, are removed with a reason; the model is then refined again.
5. :func:`summarise` - RMS as OpenCV defines it, per-view RMS, residuals, and the marginal
   covariance of the free intrinsics with a warning for every combination the data do not
   determine.
"""

from __future__ import annotations

import warnings
from collections.abc import Sequence
from dataclasses import dataclass, field

import numpy as np

from camcal import models
from camcal._checks import as_view
from camcal.camera import Camera, project_camera_frame
from camcal.errors import CalibrationError, DegenerateError, InputError
from camcal.geometry.pose import Pose
from camcal.linear import (
    decompose_projection,
    dlt,
    homography,
    zhang_distortion,
    zhang_intrinsics,
)
from camcal.linear.pose import nearest_rotation
from camcal.models.base import Model
from camcal.optimize import (
    LMResult,
    ReprojectionProblem,
    get_loss,
    marginal_covariance,
    solve,
    undetermined_combinations,
)
from camcal.optimize.robust import Loss

__all__ = [
    "CalibrationResult",
    "Outlier",
    "Views",
    "calibrate",
    "check_views",
    "resolve_fix",
    "initialise",
    "initialise_fisheye",
    "refine",
    "reject_outliers",
    "summarise",
]

# Groups every model understands (besides its own ``Model.groups`` and parameter names).
_CORE_GROUPS = {
    "skew": ("skew",),
    "principal_point": ("cx", "cy"),
    "focal": ("fx", "fy"),
}
_ASPECT = "aspect"

# Rounds of the outlier stage (each refits when it removed something).
_OUTLIER_ROUNDS = 3

# Median absolute deviation to standard deviation for a Gaussian.
_MAD_TO_SIGMA = 1.482602218505602


@dataclass(frozen=True)
class Outlier:
    """A rejected observation: one corner (``index`` into the view's points) or a whole view
    (``index`` None), with the reason."""

    view: int
    index: int | None
    reason: str


@dataclass
class Views:
    """Validated observations: per-view ``(n_i, 3)`` target points and ``(n_i, 2)`` pixels."""

    object_points: list[np.ndarray]
    image_points: list[np.ndarray]
    image_size: tuple[int, int]

    @property
    def n_views(self) -> int:
        return len(self.object_points)


@dataclass
class Stage:
    """One refinement stage: which parameters were free and how the solver ended."""

    name: str
    free: tuple[str, ...]
    status: str
    iterations: int
    rms: float


@dataclass
class CalibrationResult:
    """The outcome of :func:`calibrate`.

    Attributes
    ----------
    camera : Camera
    cam_from_board : list of Pose or None
        One pose per input view; None for a view that was dropped (see ``outliers``).
    rms : float
        ``sqrt(sum |r_i|^2 / n)`` over the ``n`` corners used, pixels: the RMS that
        ``cv2.calibrateCamera`` returns.
    per_view_rms : (V,) array
        The same per input view (over its used corners); NaN for dropped views.
    residuals : list of (n_i, 2) arrays
        Projected minus observed pixels for every corner of every input view (rejected corners
        included, so they can be inspected); NaN for dropped views.
    outliers : list of Outlier
        Rejected corners and dropped views, each with the reason.
    covariance : (F, F) array
        Covariance of the free intrinsic parameters ``covariance_names``, pixels^2 etc.
    covariance_names : tuple of str
    std : dict
        Parameter name -> one-sigma uncertainty (free parameters only).
    sigma : float
        Estimated noise per pixel coordinate, from the residuals and the degrees of freedom.
    dof : int
    fixed : tuple of str
        Parameters held fixed.
    status, message : str
        How the final solver run ended.
    iterations : int
        Total solver iterations over all stages.
    cost : float
        Final ``0.5 * sum rho(|r|^2)``.
    stages : list of Stage
    warnings : list of str
        Everything that was also issued as a Python warning.
    initial_params : (P,) array
        The closed-form start the refinement began from.
    """

    camera: Camera
    cam_from_board: list
    rms: float
    per_view_rms: np.ndarray
    residuals: list
    outliers: list
    covariance: np.ndarray
    covariance_names: tuple
    std: dict
    sigma: float
    dof: int
    fixed: tuple
    status: str
    message: str
    iterations: int
    cost: float
    stages: list = field(default_factory=list)
    warnings: list = field(default_factory=list)
    initial_params: np.ndarray | None = None

    @property
    def success(self) -> bool:
        return self.status in ("gradient", "cost", "step")

    def __str__(self) -> str:
        n_used = sum(p is not None for p in self.cam_from_board)
        n_corners = sum(int(np.count_nonzero(np.isfinite(r[:, 0]))) for r in self.residuals)
        lines = [
            f"camcal calibration: model {self.camera.model}, {n_used} of "
            f"{len(self.cam_from_board)} views, {n_corners} corners, "
            f"{len(self.outliers)} outlier(s) rejected",
            f"  rms {self.rms:.4f} px, sigma {self.sigma:.4f} px (dof {self.dof}); "
            f"{self.message} ({self.iterations} iterations)",
        ]
        width = max(len(n) for n in self.camera.param_names)
        for name, value in zip(self.camera.param_names, self.camera.params, strict=True):
            if name in self.std:
                lines.append(f"  {name:<{width}} = {value: .6g} +- {self.std[name]:.2g}")
            else:
                lines.append(f"  {name:<{width}} = {value: .6g} (fixed)")
        for w in self.warnings:
            lines.append(f"  warning: {w}")
        return "\n".join(lines)


# --- stage 1: input -------------------------------------------------------------------------
def _as_view_list(a, name: str) -> list:
    if isinstance(a, np.ndarray):
        if a.ndim == 3 or (a.ndim == 4 and a.shape[2] == 1):
            return list(a)
        raise InputError(
            f"{name} must be a list with one (n_i, {3 if 'object' in name else 2}) array per view "
            f"(as for cv2.calibrateCamera), got one array of shape {a.shape}"
        )
    if not isinstance(a, Sequence) or isinstance(a, str):
        raise InputError(f"{name} must be a list with one array per view, got {type(a).__name__}")
    return list(a)


def check_views(object_points, image_points, image_size) -> Views:
    """Validate per-view observations.

    Parameters
    ----------
    object_points : sequence of (n_i, 3) arrays (or (n_i, 2): ``Z = 0`` implied)
    image_points : sequence of (n_i, 2) arrays
        OpenCV's ``(n_i, 1, 2)`` is accepted too.
    image_size : (width, height)

    Returns
    -------
    Views

    Raises
    ------
    InputError
        Mismatched list or point counts, NaN/inf, an image size that is not two positive
        integers, or pixels that lie outside the image (a swapped ``(height, width)``).
    """
    obj = _as_view_list(object_points, "object_points")
    img = _as_view_list(image_points, "image_points")
    if len(obj) != len(img):
        raise InputError(
            f"object_points has {len(obj)} views but image_points has {len(img)}; give one "
            "array of each per view"
        )
    if not obj:
        raise InputError("no views given; calibrate needs at least one view of the target")
    try:
        w, h = (int(s) for s in image_size)
        ok = w > 0 and h > 0 and (w, h) == tuple(image_size)
    except (TypeError, ValueError):
        ok = False
    if not ok:
        raise InputError(f"image_size must be (width, height) in whole pixels, got {image_size!r}")
    fast = _check_stacked(obj, img, w, h)
    if fast is not None:
        return fast
    objs, imgs = [], []
    for i, (X, uv) in enumerate(zip(obj, img, strict=True)):
        X, uv = as_view(X, uv, i)
        lo, hi = uv.min(axis=0, initial=0.0), uv.max(axis=0, initial=0.0)
        if lo[0] < -1.0 or lo[1] < -1.0 or hi[0] > w or hi[1] > h:
            raise InputError(
                f"image_points[{i}] reach u in [{lo[0]:.1f}, {hi[0]:.1f}], v in [{lo[1]:.1f}, "
                f"{hi[1]:.1f}], outside the {w}x{h} image; image_size must be (width, height) "
                "of the images the points were detected in"
            )
        objs.append(X)
        imgs.append(uv)
    return Views(objs, imgs, (w, h))


def _check_stacked(obj: list, img: list, w: int, h: int) -> Views | None:
    """The common case - every view has the same number of points - checked in one pass over
    stacked arrays. Returns None when anything is irregular or wrong, so that the per-view
    checks produce the message."""
    try:
        X = np.asarray(obj, dtype=np.float64)
        U = np.asarray(img, dtype=np.float64)
    except (TypeError, ValueError):  # ragged lists or non-numeric entries
        return None
    if X.ndim < 3 or U.ndim < 3 or X.shape[-1] not in (2, 3) or U.shape[-1] != 2:
        return None
    X = X.reshape(X.shape[0], -1, X.shape[-1])
    U = U.reshape(U.shape[0], -1, 2)
    if X.shape[1] != U.shape[1] or X.shape[1] == 0:
        return None
    if X.shape[-1] == 2:
        X = np.concatenate([X, np.zeros(X.shape[:-1] + (1,))], axis=-1)
    if not (np.isfinite(X).all() and np.isfinite(U).all()):
        return None
    lo, hi = U.min(axis=(0, 1)), U.max(axis=(0, 1))
    if lo[0] < -1.0 or lo[1] < -1.0 or hi[0] > w or hi[1] > h:
        return None
    return Views(list(X), list(U), (w, h))


def resolve_fix(lens: Model, fix) -> tuple[tuple[str, ...], bool]:
    """Expand ``fix`` (parameter names and groups) to parameter names.

    Groups: ``"skew"``, ``"principal_point"`` (cx, cy), ``"focal"`` (fx, fy), ``"aspect"``
    (fx/fy held at its initial ratio), the model's own groups (``"tangential"``, ``"radial"``,
    ``"rational"``, ...) and any single parameter name.

    Returns
    -------
    fixed : tuple of str
        Fixed parameter names, in the model's order.
    aspect : bool
        Whether ``fx / fy`` is held fixed.

    Raises
    ------
    InputError
        An unknown name; the message lists the valid ones for this model.
    """
    if fix is None:
        fix = ()
    if isinstance(fix, str):
        fix = (fix,)
    groups = dict(_CORE_GROUPS)
    groups.update(lens.groups)
    names = lens.param_names
    fixed: set[str] = set()
    aspect = False
    for item in fix:
        key = str(item)
        if key == _ASPECT:
            aspect = True
        elif key in groups:
            fixed.update(groups[key])
        elif key in names:
            fixed.add(key)
        else:
            valid = sorted(set(groups) | {_ASPECT}) + list(names)
            raise InputError(
                f"cannot fix {item!r} for model {lens.name!r}; valid names are: "
                f"{', '.join(valid)}"
            )
    if "fx" in fixed or "fy" in fixed:
        aspect = False  # a fixed focal length already holds the ratio
    return tuple(n for n in names if n in fixed), aspect


def _basis(lens: Model, free: Sequence[str], aspect: bool, p: np.ndarray):
    """Columns mapping the free-parameter vector into the full parameter vector, and names."""
    names = lens.param_names
    cols, labels = [], []
    for n in free:
        if aspect and n == "fx":
            continue
        c = np.zeros(len(names))
        c[names.index(n)] = 1.0
        if aspect and n == "fy":
            c[0] = p[0] / p[1]  # d fx = (fx / fy) d fy: the ratio stays where it started
            labels.append("fy (fx/fy fixed)")
        else:
            labels.append(n)
        cols.append(c)
    B = np.array(cols).T if cols else np.zeros((len(names), 0))
    return B, labels


# --- stage 2: initialisation ----------------------------------------------------------------
def _plane_frame(X: np.ndarray):
    """``(R, c, planar)``: rows of ``R`` span the points' best plane through their centroid
    ``c``; ``planar`` when all points lie on it (relative tolerance 1e-6). A board given in its
    own plane ``Z = 0`` (the usual case) keeps its frame: ``R = I``, ``c = 0``."""
    if not np.any(X[:, 2]):
        return np.eye(3), np.zeros(3), True
    c = X.mean(axis=0)
    _, s, Vt = np.linalg.svd(X - c, full_matrices=False)
    planar = s.size < 3 or s[2] <= 1e-6 * s[0]
    R = Vt if np.linalg.det(Vt) > 0 else Vt * np.array([[1.0], [1.0], [-1.0]])
    return R, c, planar


def _pose(R: np.ndarray, t: np.ndarray) -> Pose:
    """A Pose from the optimiser's rotations, which are orthonormal by construction (products
    of exact exponentials): skips the per-pose re-validation, which costs more than the whole
    refinement step per view."""
    return Pose._trusted(R, t)


def _image_centre(size) -> np.ndarray:
    return np.array([(size[0] - 1) / 2.0, (size[1] - 1) / 2.0])


@dataclass
class Initial:
    """Output of :func:`initialise`: a parameter vector, poses of the kept views and why the
    others were dropped."""

    params: np.ndarray
    poses: dict[int, tuple[np.ndarray, np.ndarray]]  # view -> (R, t) of cam_from_board
    dropped: list[Outlier]
    notes: list[str]


# The closed forms only seed the optimiser; beyond this many views they gain nothing but time
# (Zhang's intrinsics, and his linear k1, k2).
_INIT_VIEWS = 30
_DIST_VIEWS = 10


def _subset(ids: list[int], n: int) -> list[int]:
    """Up to ``n`` views spread evenly over ``ids``."""
    if len(ids) <= n:
        return list(ids)
    pick = np.unique(np.linspace(0, len(ids) - 1, n).round().astype(int))
    return [ids[k] for k in pick]


def _min_points(planar: bool) -> int:
    return 4 if planar else 6


def initialise(views: Views, lens: Model, fixed: Sequence[str], aspect: bool,
               initial_camera: Camera | None = None) -> Initial:
    """Closed-form start for every view that allows one.

    Planar target: per-view homographies (:func:`camcal.homography`), Zhang's intrinsics
    (:func:`camcal.zhang_intrinsics` on up to 30 views; with the principal point at the image
    centre when it is fixed, skew zero when fixed) and poses (batched as
    :func:`camcal.pose_from_homography`); then ``k1, k2`` by Zhang's linear least squares
    (section 3.3, :func:`camcal.zhang_distortion` on up to 10 views) for the OpenCV models.
    Non-coplanar target: per-view DLT and RQ decomposition; ``K`` is the median over views.
    The fisheye model uses :func:`initialise_fisheye`.

    Returns
    -------
    Initial

    Raises
    ------
    DegenerateError
        No view could be initialised.
    """
    if lens.name == "fisheye":
        return initialise_fisheye(views, lens, fixed, aspect, initial_camera)
    allX = np.concatenate(views.object_points)
    Rp, c, planar = _plane_frame(allX)
    dropped, notes = [], []
    n_min = _min_points(planar)
    idx = []
    for i, X in enumerate(views.object_points):
        if X.shape[0] < n_min:
            dropped.append(Outlier(i, None, f"only {X.shape[0]} points; a "
                                   f"{'planar' if planar else 'non-coplanar'} target needs "
                                   f"at least {n_min} per view"))
        else:
            idx.append(i)
    centre = _image_centre(views.image_size)
    K0 = None if initial_camera is None else initial_camera.K
    if planar:
        K, poses = _init_planar(views, idx, Rp, c, fixed, aspect, centre, K0, dropped, notes)
    else:
        K, poses = _init_dlt(views, idx, fixed, centre, K0, dropped)
    if not poses:
        reasons = "; ".join(f"view {o.view}: {o.reason}" for o in dropped)
        raise DegenerateError(f"no view could be initialised ({reasons})")
    p = np.zeros(lens.n_params)
    p[:5] = K[0, 0], K[1, 1], K[0, 2], K[1, 2], K[0, 1]
    if initial_camera is not None:
        p[5:] = initial_camera.params[5:]
    elif lens.name.startswith("opencv") and not {"k1", "k2"} & set(fixed):
        keep = _subset(sorted(poses), _DIST_VIEWS)
        try:
            k = zhang_distortion(K, [_pose(*poses[i]) for i in keep],
                                 [views.object_points[i] for i in keep],
                                 [views.image_points[i] for i in keep])
            if np.all(np.isfinite(k)) and np.all(np.abs(k) < 10):
                p[5:7] = k
        except (DegenerateError, InputError) as exc:
            notes.append(f"no linear k1, k2 start ({exc}); starting from zero distortion")
    return Initial(p, poses, dropped, notes)


def _homographies(planes: dict, views: Views, dropped: list) -> dict:
    """Board-to-pixel homographies of the views in ``planes`` (view -> (n, 2) plane points).

    Views with the same number of points are solved together: the normalised DLT of
    :func:`camcal.homography` (Hartley & Zisserman, algorithm 4.2), batched over the
    ``(V, 2n, 9)`` systems. A view whose batched system is rank deficient goes through
    :func:`camcal.homography` itself, which names the degeneracy for the drop reason.
    """
    Hs = {}
    by_n: dict[int, list[int]] = {}
    for i, P in planes.items():
        by_n.setdefault(P.shape[0], []).append(i)
    for n, ids in by_n.items():
        P = np.stack([planes[i] for i in ids])
        U = np.stack([views.image_points[i] for i in ids])
        T1, Pn = _normalise(P)
        T2, Un = _normalise(U)
        # Normalised DLT with h33 = 1 (Hartley & Zisserman, section 4.1.2), by the 8x8 normal
        # equations of the normalised system. After Hartley's normalisation they are well
        # conditioned, h33 (the image of the board's centroid, in front of the camera) is far
        # from zero, and the accuracy is far beyond what a start for the optimiser needs.
        # With p = (X, Y, 1) the rows of A are (p, 0, -u p) and (0, p, -v p), so A^T A is
        # made of four 3x3 moment matrices - no 2n x 9 system is ever built.
        p = np.concatenate([Pn, np.ones(Pn.shape[:-1] + (1,))], axis=-1)
        u, v = Un[..., 0:1], Un[..., 1:2]
        pt = p.transpose(0, 2, 1)
        S = pt @ p
        Su = pt @ (u * p)
        Sv = pt @ (v * p)
        Suv = pt @ ((u * u + v * v) * p)
        G = np.zeros((len(ids), 9, 9))
        G[:, 0:3, 0:3] = S
        G[:, 3:6, 3:6] = S
        G[:, 0:3, 6:9] = -Su
        G[:, 6:9, 0:3] = -Su
        G[:, 3:6, 6:9] = -Sv
        G[:, 6:9, 3:6] = -Sv
        G[:, 6:9, 6:9] = Suv
        # Points on a line (in the plane or in the image) leave H undetermined: such views go
        # through camcal.homography, which names the degeneracy. After the normalisation the
        # 2x2 second moments are O(1), so a small determinant means collinear.
        spread = np.minimum(_second_moment_det(Pn), _second_moment_det(Un))
        good = (spread > 1e-6) & (n >= 5)
        h8 = np.zeros((len(ids), 8))
        try:
            h8[good] = np.linalg.solve(G[good, :8, :8], -G[good, :8, 8:9])[..., 0]
        except np.linalg.LinAlgError:
            good[:] = False
        Hn = np.concatenate([h8, np.ones((len(ids), 1))], axis=1).reshape(-1, 3, 3)
        H = np.linalg.solve(T2, Hn @ T1)
        with np.errstate(all="ignore"):
            H = H / H[:, 2:3, 2:3]
        good &= np.all(np.isfinite(H), axis=(1, 2))
        for k, i in enumerate(ids):
            if good[k]:
                Hs[i] = H[k]
                continue
            try:
                Hs[i] = homography(planes[i], views.image_points[i])
            except DegenerateError as exc:
                dropped.append(Outlier(i, None, f"no homography: {exc}"))
    return Hs


def _second_moment_det(P: np.ndarray) -> np.ndarray:
    """``det(P^T P / n)`` per view of centred ``(V, n, 2)`` points."""
    n = P.shape[1]
    a = np.sum(P[..., 0] ** 2, axis=1) / n
    b = np.sum(P[..., 0] * P[..., 1], axis=1) / n
    c = np.sum(P[..., 1] ** 2, axis=1) / n
    return a * c - b * b


def _normalise(P: np.ndarray):
    """Hartley's isotropic normalisation of ``(V, n, 2)`` point sets: ``(V, 3, 3)`` similarities
    and the normalised points."""
    c = P.mean(axis=1, keepdims=True)
    d = np.mean(np.linalg.norm(P - c, axis=2), axis=1)
    s = np.sqrt(2.0) / np.where(d > 0, d, 1.0)
    T = np.zeros((P.shape[0], 3, 3))
    T[:, 0, 0] = T[:, 1, 1] = s
    T[:, :2, 2] = -s[:, None] * c[:, 0, :]
    T[:, 2, 2] = 1.0
    return T, (P - c) * s[:, None, None]


def _poses_from_homographies(K: np.ndarray, H: np.ndarray):
    """``cam_from_plane`` rotations ``(V, 3, 3)`` and translations ``(V, 3)`` from homographies
    ``(V, 3, 3)``, batched as :func:`camcal.pose_from_homography` (Zhang 2000, section 3.1 and
    appendix C), and a flag for boards seen edge-on."""
    A = np.linalg.solve(K, H)
    n1 = np.linalg.norm(A[:, :, 0], axis=1)
    n2 = np.linalg.norm(A[:, :, 1], axis=1)
    ok = (n1 > 0) & (n2 > 0)
    lam = 1.0 / np.sqrt(np.where(ok, n1 * n2, 1.0))
    lam = np.where(A[:, 2, 2] < 0, -lam, lam)  # the board in front: t_z > 0
    r1 = lam[:, None] * A[:, :, 0]
    r2 = lam[:, None] * A[:, :, 1]
    Q = np.stack([r1, r2, np.cross(r1, r2)], axis=2)
    U, sv, Vt = np.linalg.svd(Q)
    d = np.sign(np.linalg.det(U @ Vt))
    U[:, :, 2] *= np.where(d == 0, 1.0, d)[:, None]
    ok &= sv[:, 2] > 1e-9
    return U @ Vt, lam[:, None] * A[:, :, 2], ok


def _init_planar(views, idx, Rp, c, fixed, aspect, centre, K0, dropped, notes):
    # Board points in the plane's own frame, so that a board not at Z = 0 works too:
    # X_plane = Rp (X - c), and cam_from_board = cam_from_plane @ plane_from_board.
    if np.any(c) or np.any(Rp != np.eye(3)):
        planes = {i: ((views.object_points[i] - c) @ Rp.T)[:, :2] for i in idx}
    else:
        planes = {i: views.object_points[i][:, :2] for i in idx}
    Hs = _homographies(planes, views, dropped)
    if not Hs:
        return None, {}
    ids = sorted(Hs)
    if K0 is not None:
        K = K0.copy()
    else:
        sub = _subset(ids, _INIT_VIEWS)
        K = _zhang_start([Hs[i] for i in sub], fixed, aspect, centre, views.image_size, notes)
    R, t, ok = _poses_from_homographies(K, np.stack([Hs[i] for i in ids]))
    # cam_from_board = cam_from_plane @ plane_from_board, plane_from_board = (Rp, -Rp c)
    t = t - np.einsum("vij,j->vi", R, Rp @ c)
    R = R @ Rp
    poses = {}
    for k, i in enumerate(ids):
        if ok[k]:
            poses[i] = (R[k], t[k])
        else:
            dropped.append(Outlier(i, None, "no pose from the homography: the board is seen "
                                   "edge-on"))
    return K, poses


def _zhang_start(Hs, fixed, aspect, centre, size, notes):
    zero_skew = "skew" in fixed
    pp = centre if ("cx" in fixed and "cy" in fixed) else None
    attempts = [(zero_skew, pp), (True, pp), (True, centre)]
    K = None
    for zs, p in attempts:
        try:
            K = zhang_intrinsics(Hs, zero_skew=zs, principal_point=p, image_size=size)
        except (DegenerateError, InputError):
            continue
        if np.all(np.isfinite(K)) and K[0, 0] > 0 and K[1, 1] > 0:
            break
        K = None
    if K is None:
        f = float(max(size))
        K = np.array([[f, 0.0, centre[0]], [0.0, f, centre[1]], [0.0, 0.0, 1.0]])
        notes.append(
            "Zhang's closed form could not determine the focal length (views nearly parallel "
            f"to the image plane?); starting from f = {f:.0f} px, the image's larger side"
        )
    if "skew" in fixed:
        K[0, 1] = 0.0
    if pp is not None:
        K[:2, 2] = centre
    if aspect:
        f = np.sqrt(K[0, 0] * K[1, 1])
        K[0, 0] = K[1, 1] = f
    return K


def _init_dlt(views, idx, fixed, centre, K0, dropped):
    Ks, poses = {}, {}
    for i in idx:
        try:
            M = dlt(views.object_points[i], views.image_points[i])
            Ki, pose = decompose_projection(M)
        except DegenerateError as exc:
            dropped.append(Outlier(i, None, f"no DLT: {exc}"))
            continue
        depth = views.object_points[i] @ pose.R[2] + pose.t[2]
        if np.mean(depth > 0) < 0.5:
            # M ~ K [R | t] with det R = -1: no rigid motion puts the points in front.
            dropped.append(Outlier(i, None, (
                "the target's coordinates are mirrored (a left-handed frame): with det R = +1 "
                "the points fall behind the camera; flip one axis of object_points (e.g. Z -> -Z)"
            )))
            continue
        Ks[i] = Ki
        poses[i] = (pose.R, pose.t)
    if not poses:
        return None, {}
    K = np.median(np.array(list(Ks.values())), axis=0) if K0 is None else K0.copy()
    if "skew" in fixed and K0 is None:
        K[0, 1] = 0.0
    if "cx" in fixed and "cy" in fixed and K0 is None:
        K[:2, 2] = centre
    if K0 is not None or len(Ks) > 1:
        # Re-derive each pose for the common K: [R | t] ~ K^-1 M, made a rotation.
        for i in poses:
            Mi = Ks[i] @ np.hstack([poses[i][0], poses[i][1][:, None]])
            A = np.linalg.solve(K, Mi)
            s = np.cbrt(np.linalg.det(A[:, :3]))
            poses[i] = (nearest_rotation(A[:, :3] / s), A[:, 3] / s)
    return K, poses


def _equidistant_rays(uv: np.ndarray, f: float, centre: np.ndarray) -> np.ndarray:
    m = (uv - centre) / f
    theta = np.linalg.norm(m, axis=1)
    s = np.where(theta > 0, np.sin(theta) / np.where(theta > 0, theta, 1.0), 1.0)
    return np.column_stack([m * s[:, None], np.cos(theta)])


def _ray_homography(P: np.ndarray, rays: np.ndarray) -> np.ndarray:
    """``H`` with ``rays ~ H [X, Y, 1]`` (positive scale) by the DLT on ``ray x H p = 0``.

    The cross-product form holds for rays in any direction, including beyond 90 degrees off
    the axis, where a pixel homography has no meaning."""
    c = P.mean(axis=0)
    s = np.sqrt(2.0) / np.mean(np.linalg.norm(P - c, axis=1))
    T = np.array([[s, 0.0, -s * c[0]], [0.0, s, -s * c[1]], [0.0, 0.0, 1.0]])
    p = np.column_stack([(P - c) * s, np.ones(len(P))])
    a = rays
    z = np.zeros_like(p)
    A = np.vstack([
        np.hstack([z, -a[:, 2:3] * p, a[:, 1:2] * p]),
        np.hstack([a[:, 2:3] * p, z, -a[:, 0:1] * p]),
        np.hstack([-a[:, 1:2] * p, a[:, 0:1] * p, z]),
    ])
    _, _, Vt = np.linalg.svd(A, full_matrices=False)
    H = Vt[-1].reshape(3, 3) @ T
    if np.sum(np.einsum("ij,nj,ni->n", H, np.column_stack([P, np.ones(len(P))]), a)) < 0:
        H = -H
    return H


def _fisheye_scores(fs: np.ndarray, planes: list, pixels: list, centre: np.ndarray):
    """Sum over views of the ray homographies' departure from orthonormal first columns, for
    each equidistant focal length in ``fs`` (F,): batched :func:`_ray_homography` over F x V.

    Views are zero-padded to a common point count: zero rows leave each 9x9 Gram matrix of the
    cross-product system unchanged.
    """
    V, n = len(planes), max(p.shape[0] for p in planes)
    T, Pn = [], np.zeros((V, n, 3))
    U = np.zeros((V, n, 2))
    mask = np.zeros((V, n))
    for v, (P, uv) in enumerate(zip(planes, pixels, strict=True)):
        c = P.mean(axis=0)
        sc = np.sqrt(2.0) / np.mean(np.linalg.norm(P - c, axis=1))
        T.append(np.array([[sc, 0.0, -sc * c[0]], [0.0, sc, -sc * c[1]], [0.0, 0.0, 1.0]]))
        Pn[v, : len(P), :2] = (P - c) * sc
        Pn[v, : len(P), 2] = 1.0
        U[v, : len(P)] = uv
        mask[v, : len(P)] = 1.0
    m = (U - centre)[None] / fs[:, None, None, None]  # (F, V, n, 2)
    theta = np.linalg.norm(m, axis=-1)
    sinc = np.sin(theta) / np.where(theta > 0, theta, 1.0)
    sinc = np.where(theta > 0, sinc, 1.0)
    a = np.concatenate([m * sinc[..., None], np.cos(theta)[..., None]], axis=-1)
    a = a * mask[None, :, :, None]
    p = np.broadcast_to(Pn[None], a.shape)
    F = fs.size
    A = np.zeros((F, V, n, 3, 9))
    A[..., 0, 3:6] = -a[..., 2:3] * p
    A[..., 0, 6:9] = a[..., 1:2] * p
    A[..., 1, 0:3] = a[..., 2:3] * p
    A[..., 1, 6:9] = -a[..., 0:1] * p
    A[..., 2, 0:3] = -a[..., 1:2] * p
    A[..., 2, 3:6] = a[..., 0:1] * p
    A = A.reshape(F * V, 3 * n, 9)
    _, vec = np.linalg.eigh(np.matmul(A.transpose(0, 2, 1), A))
    H = vec[:, :, 0].reshape(F, V, 3, 3) @ np.array(T)[None]
    h1, h2 = H[..., 0], H[..., 1]
    n1, n2 = np.sum(h1 * h1, -1), np.sum(h2 * h2, -1)
    err = ((n1 - n2) / (n1 + n2)) ** 2 + np.sum(h1 * h2, -1) ** 2 / (n1 * n2)
    return err.sum(axis=1)


def _orthonormality_error(H: np.ndarray) -> float:
    h1, h2 = H[:, 0], H[:, 1]
    n1, n2 = h1 @ h1, h2 @ h2
    return float(((n1 - n2) / (n1 + n2)) ** 2 + (h1 @ h2) ** 2 / (n1 * n2))


def initialise_fisheye(views: Views, lens: Model, fixed: Sequence[str], aspect: bool,
                       initial_camera: Camera | None = None) -> Initial:
    """Start for wide-angle lenses that does not assume a pinhole (no pixel homography).

    With the principal point at the image centre and the equidistant projection
    ``r = f theta`` (Kannala & Brandt 2006, eq. 3, all ``k = 0``), every pixel has a ray on the
    unit sphere, valid up to 180 degrees off the axis. For the right ``f`` the rays of a planar
    board satisfy ``ray ~ [r1 r2 t] [X, Y, 1]^T`` with orthonormal ``r1, r2``; ``f`` is found by
    a one-dimensional search minimising the departure of the ray homographies' first two columns
    from orthonormality (Zhang's two constraints with ``K = I``). The poses then follow from the
    same ray homographies. Only planar targets are supported.

    Returns
    -------
    Initial

    Raises
    ------
    DegenerateError
        A non-coplanar target, or no view could be initialised.
    """
    allX = np.concatenate(views.object_points)
    Rp, c, planar = _plane_frame(allX)
    if not planar:
        raise DegenerateError(
            "the fisheye initialisation supports planar targets only (its poses come from "
            "ray homographies); calibrate with a planar board"
        )
    plane_from_board = Pose(Rp, -Rp @ c)
    dropped, notes = [], []
    idx = []
    for i, X in enumerate(views.object_points):
        if X.shape[0] < 4:
            dropped.append(Outlier(i, None, f"only {X.shape[0]} points; need at least 4"))
        else:
            idx.append(i)
    if not idx:
        raise DegenerateError("no view has the 4 points a fisheye start needs")
    planes = {i: (views.object_points[i] @ Rp.T - Rp @ c)[:, :2] for i in idx}
    if initial_camera is not None:
        f0 = 0.5 * (initial_camera.params[0] + initial_camera.params[1])
        centre = initial_camera.params[2:4].copy()
    else:
        centre = _image_centre(views.image_size)
        # The search uses up to 8 views spread over the list, all candidate f at once.
        probe = idx[:: max(1, len(idx) // 8)][:8]
        P = [planes[i] for i in probe]
        U = [views.image_points[i] for i in probe]
        # f from half the diagonal / pi to 4x the half diagonal: fields of view (at the image
        # corners) from 360 down to about 29 degrees; then a finer grid around the best.
        half_diag = 0.5 * float(np.hypot(*views.image_size))
        grid = np.geomspace(half_diag / np.pi, 4.0 * half_diag, 48)
        k = int(np.argmin(_fisheye_scores(grid, P, U, centre)))
        fine = np.linspace(grid[max(k - 1, 0)], grid[min(k + 1, grid.size - 1)], 48)
        f0 = float(fine[np.argmin(_fisheye_scores(fine, P, U, centre))])
    poses = {}
    for i in idx:
        H = _ray_homography(planes[i], _equidistant_rays(views.image_points[i], f0, centre))
        n1, n2 = np.linalg.norm(H[:, 0]), np.linalg.norm(H[:, 1])
        lam = 1.0 / np.sqrt(n1 * n2)
        r1, r2 = lam * H[:, 0], lam * H[:, 1]
        Q = np.column_stack([r1, r2, np.cross(r1, r2)])
        if np.linalg.svd(Q, compute_uv=False)[2] <= 1e-9:
            dropped.append(Outlier(i, None, "the board is seen edge-on"))
            continue
        pose = Pose(nearest_rotation(Q), lam * H[:, 2]) @ plane_from_board
        poses[i] = (pose.R, pose.t)
    if not poses:
        raise DegenerateError("no view could be initialised (all boards seen edge-on)")
    p = np.zeros(lens.n_params)
    p[:4] = f0, f0, centre[0], centre[1]
    if initial_camera is not None:
        p[:] = initial_camera.params
    return Initial(p, poses, dropped, notes)


# --- stage 3: refinement --------------------------------------------------------------------
def _stage_plan(lens: Model, free: Sequence[str]) -> list[tuple[str, tuple[str, ...]]]:
    """The sequence of free-parameter sets: a radial start before a model with many terms."""
    core = tuple(n for n in free if n in ("fx", "fy", "cx", "cy", "skew"))
    plan = []
    if lens.name == "fisheye":
        plan.append(("equidistant", core))
    elif lens.n_dist > 5:
        radial = core + tuple(n for n in free if n in ("k1", "k2"))
        plan.append(("radial start", radial))
    plan.append(("full", tuple(free)))
    return plan


@dataclass
class Observations:
    """All kept corners as flat arrays, with their view and corner index."""

    X: np.ndarray
    uv: np.ndarray
    view: np.ndarray  # index into the kept views (0..K-1)
    corner: np.ndarray  # index of the corner within its input view
    views: list[int]  # input view number of each kept view


def _observations(views: Views, keep_views: Sequence[int], corner_mask=None) -> Observations:
    if corner_mask is None:
        counts = np.array([views.object_points[i].shape[0] for i in keep_views])
        starts = np.cumsum(counts) - counts
        return Observations(
            np.concatenate([views.object_points[i] for i in keep_views]),
            np.concatenate([views.image_points[i] for i in keep_views]),
            np.repeat(np.arange(len(keep_views)), counts),
            np.arange(int(counts.sum())) - np.repeat(starts, counts),
            list(keep_views),
        )
    Xs, us, vs, cs = [], [], [], []
    for k, i in enumerate(keep_views):
        n = views.object_points[i].shape[0]
        m = np.ones(n, bool) if corner_mask is None else corner_mask[i]
        Xs.append(views.object_points[i][m])
        us.append(views.image_points[i][m])
        vs.append(np.full(int(m.sum()), k))
        cs.append(np.nonzero(m)[0])
    return Observations(np.concatenate(Xs), np.concatenate(us), np.concatenate(vs),
                        np.concatenate(cs), list(keep_views))


def _run(lens, params, free, aspect, obs, R, t, loss, **kw) -> tuple[LMResult, ReprojectionProblem]:
    B, _ = _basis(lens, free, aspect, params)
    prob = ReprojectionProblem(lens, params, B, obs.X, obs.uv, obs.view, len(obs.views))
    res = solve(prob, np.zeros(B.shape[1]), R, t, loss=loss, **kw)
    return res, prob


def _final_residuals(prob: ReprojectionProblem, res: LMResult) -> np.ndarray:
    """Residuals at the solution in the problem's order (kept by the solver when it has them)."""
    if res.residuals is not None:
        return res.residuals
    return prob.residuals(res.z, res.R, res.t)[0]


def refine(lens: Model, params: np.ndarray, free: Sequence[str], aspect: bool,
           obs: Observations, R: np.ndarray, t: np.ndarray, loss: Loss,
           stages: bool = True, max_iterations: int = 100):
    """Levenberg-Marquardt stage by stage (:func:`_stage_plan`); the last stage is the full
    model, solved to convergence.

    Returns
    -------
    params : (P,) array
    R : (V, 3, 3) array, t : (V, 3) array
    result : LMResult
        Of the last stage.
    problem : ReprojectionProblem
        Of the last stage.
    reports : list of Stage
    """
    plan = _stage_plan(lens, free) if stages else [("full", tuple(free))]
    reports = []
    res = prob = None
    for k, (name, stage_free) in enumerate(plan):
        last = k == len(plan) - 1
        kw = {} if last else {"ftol": 1e-6, "xtol": 1e-6, "gtol": 1e-6}
        res, prob = _run(lens, params, stage_free, aspect, obs, R, t, loss,
                         max_iterations=max_iterations if last else 30, **kw)
        if not last and not np.isfinite(res.cost):
            continue
        params, R, t = prob.params(res.z), res.R, res.t
        rms = float(np.sqrt(2.0 * res.cost / max(1, np.count_nonzero(res.used))))
        reports.append(Stage(name, tuple(stage_free), res.status, res.iterations, rms))
    return params, R, t, res, prob, reports


# --- stage 4: outliers ----------------------------------------------------------------------
def robust_sigma(r: np.ndarray) -> float:
    """Noise per coordinate from residuals ``(M, 2)`` by the median absolute deviation."""
    return float(_MAD_TO_SIGMA * np.median(np.abs(r)))


def reject_outliers(obs: Observations, r: np.ndarray, threshold: float, min_views: int = 3):
    """Corners with ``|r| > threshold * sigma`` (``sigma`` by the MAD of all residual
    coordinates) and views whose RMS exceeds ``3 x`` the median view RMS and ``threshold x
    sigma / 2``, or that lost more than half of their corners.

    For Gaussian noise ``|r|^2 / sigma^2`` is chi-square with 2 degrees of freedom, so a clean
    corner exceeds ``threshold = 5.5`` with probability ``exp(-5.5^2 / 2) = 2.7e-7``.

    Parameters
    ----------
    obs : Observations
    r : (M, 2) residuals, pixels
    threshold : float
        In units of the robust sigma.
    min_views : int
        Views are judged only when at least this many remain.

    Returns
    -------
    bad_corner : (M,) bool
    bad_views : dict input view -> reason
    corner_reasons : (M,) str array (empty where not bad)
    """
    sigma = max(robust_sigma(r), 1e-12)
    norm = np.linalg.norm(r, axis=1)
    bad = norm > threshold * sigma
    reasons = np.full(bad.size, "", dtype=object)
    for j in np.nonzero(bad)[0]:
        reasons[j] = f"residual {norm[j]:.2f} px > {threshold:g} x robust sigma {sigma:.3g} px"
    bad_views = {}
    V = len(obs.views)
    if V >= min_views:
        n = np.bincount(obs.view, minlength=V)
        nbad = np.bincount(obs.view, weights=bad, minlength=V)
        ss = np.bincount(obs.view, weights=np.where(bad, 0.0, norm**2), minlength=V)
        vrms = np.sqrt(ss / np.maximum(n - nbad, 1))
        med = np.median(vrms)
        for k in range(V):
            if nbad[k] > 0.5 * n[k]:
                bad_views[obs.views[k]] = (f"{int(nbad[k])} of {int(n[k])} corners are outliers "
                                           "(a wrong detection or point order?)")
            elif vrms[k] > 3.0 * med and vrms[k] > 0.5 * threshold * sigma:
                bad_views[obs.views[k]] = (f"view rms {vrms[k]:.3g} px > 3 x the median view "
                                           f"rms {med:.3g} px (the board moved or bent?)")
    return bad, bad_views, reasons


# --- stage 5: summary -----------------------------------------------------------------------
def summarise(views: Views, lens: Model, params, obs: Observations, R, t, res: LMResult,
              prob: ReprojectionProblem, free, aspect, fixed, outliers, stages, notes,
              image_size) -> CalibrationResult:
    """Assemble the :class:`CalibrationResult` and issue the warnings on undetermined
    parameters."""
    camera = Camera(lens, params=params, image_size=image_size)
    n_in = views.n_views
    poses = [None] * n_in
    for k, i in enumerate(obs.views):
        poses[i] = _pose(R[k], t[k])
    residuals = [np.full((X.shape[0], 2), np.nan) for X in views.object_points]
    r_used = np.empty((obs.X.shape[0], 2))
    r_used[prob.order] = _final_residuals(prob, res)
    counts = [views.object_points[i].shape[0] for i in obs.views]
    if sum(counts) == obs.X.shape[0]:
        r_all = r_used  # no corner was rejected: the problem holds every corner, in order
    else:
        # Every corner of every kept view, rejected ones included, in one batched projection.
        allX = np.concatenate([views.object_points[i] for i in obs.views])
        alluv = np.concatenate([views.image_points[i] for i in obs.views])
        vk = np.repeat(np.arange(len(obs.views)), counts)
        Xc = np.einsum("mij,mj->mi", R[vk], allX) + t[vk]
        uv, _ = project_camera_frame(lens, np.asarray(params, dtype=np.float64), Xc)
        r_all = uv - alluv
    for i, part in zip(obs.views, np.split(r_all, np.cumsum(counts)[:-1]), strict=True):
        residuals[i] = part
    sq = np.sum(r_used**2, axis=1)
    n_k = np.bincount(obs.view, minlength=len(obs.views))
    ss_k = np.bincount(obs.view, weights=sq, minlength=len(obs.views))
    per_view = np.full(n_in, np.nan)
    per_view[obs.views] = np.sqrt(ss_k / n_k)
    rms = float(np.sqrt(np.mean(sq)))

    mc = marginal_covariance(prob, res)
    names = [n for n in lens.param_names if n in free]
    B = prob.basis
    rows = [lens.param_names.index(n) for n in names]
    cov_full = B @ mc.covariance @ B.T
    cov = cov_full[np.ix_(rows, rows)]
    _, labels = _basis(lens, free, aspect, params)
    msgs = list(notes)
    if res.status not in ("gradient", "cost", "step"):
        msgs.append(f"the optimiser did not converge ({res.message}); the result may not be "
                    "a minimum - check the views or raise max_iterations")
    for combo, lam in undetermined_combinations(mc.information, labels):
        msgs.append(
            f"the data do not determine {combo} (relative information {lam:.1e}); its "
            "uncertainty is not meaningful - add views with the board tilted (30-50 degrees) "
            "in different directions and covering the image corners, or fix these parameters"
        )
    std = {}
    for n, v in zip(names, np.sqrt(np.abs(np.diag(cov))), strict=True):
        std[n] = float(v)
    for n in ("fx", "fy"):
        if n in std and np.isfinite(std[n]) and std[n] > 0.05 * camera[n]:
            msgs.append(
                f"{n} is poorly determined: {camera[n]:.1f} +- {std[n]:.1f} px; add tilted views"
            )
    for m in msgs:
        warnings.warn(m, stacklevel=3)
    iterations = sum(s.iterations for s in stages)
    return CalibrationResult(
        camera=camera, cam_from_board=poses, rms=rms, per_view_rms=per_view,
        residuals=residuals, outliers=outliers, covariance=cov, covariance_names=tuple(names),
        std=std, sigma=mc.sigma, dof=mc.dof, fixed=tuple(fixed), status=res.status,
        message=res.message, iterations=iterations, cost=res.cost, stages=stages,
        warnings=msgs,
    )


# --- the pipeline ---------------------------------------------------------------------------
def calibrate(
    object_points,
    image_points,
    image_size,
    model: str | Model = "opencv5",
    fix=("skew",),
    robust=None,
    *,
    reject: bool = True,
    outlier_threshold: float = 5.5,
    initial_camera: Camera | None = None,
    stages: bool = True,
    max_iterations: int = 100,
) -> CalibrationResult:
    """Calibrate one camera from views of a target (the input of ``cv2.calibrateCamera``).

    Parameters
    ----------
    object_points : sequence of (n_i, 3) arrays
        Target points per view, in the target's frame (any unit; the poses come out in it).
        ``(n_i, 2)`` means ``Z = 0``.
    image_points : sequence of (n_i, 2) arrays
        Their pixels (OpenCV convention: ``(0, 0)`` is the centre of the top-left pixel).
    image_size : (width, height)
    model : str or Model
        A name from ``camcal.models.names()``.
    fix : sequence of str
        Parameters held at their initial value: names and groups (see :func:`resolve_fix`):
        ``"skew"``, ``"principal_point"`` (held at the image centre), ``"aspect"``,
        ``"focal"``, ``"tangential"``, ``"k3"``, any parameter name. A given ``fix`` replaces
        the default ``("skew",)``: ``fix=("tangential",)`` estimates the skew.
    robust : None, "huber", "cauchy", (name, scale_px) or Loss
        Robust loss by IRLS. With a name only, the scale is twice the noise level estimated
        by the MAD of the residuals of a first least-squares solution.
    reject : bool
        Run the outlier stage: remove corners beyond ``outlier_threshold`` robust sigmas and
        inconsistent views (see :func:`reject_outliers`), then refine again.
    outlier_threshold : float
        In robust sigmas of the residual norm.
    initial_camera : Camera, optional
        Start from these intrinsics (they also give the fixed values and the aspect ratio)
        instead of the closed form.
    stages : bool
        Refine stage by stage (radial start first for models with many coefficients).
    max_iterations : int
        Per stage.

    Returns
    -------
    CalibrationResult

    Raises
    ------
    InputError
        Bad input (shapes, lengths, NaN, image size, unknown model or ``fix`` names).
    DegenerateError
        No view can be initialised.
    CalibrationError
        The solver fails from the start (every corner behind the camera).

    Warns
    -----
    UserWarning
        A dropped view, a parameter combination the data do not determine, a failed closed
        form.
    """
    lens = models.get(model)
    views = check_views(object_points, image_points, image_size)
    fixed, aspect = resolve_fix(lens, fix)
    if initial_camera is not None and initial_camera.model != lens.name:
        raise InputError(f"initial_camera has model {initial_camera.model!r}, not {lens.name!r}")
    free = tuple(n for n in lens.param_names if n not in fixed)

    init = initialise(views, lens, fixed, aspect, initial_camera)
    outliers = list(init.dropped)
    for o in init.dropped:
        warnings.warn(f"view {o.view} dropped: {o.reason}", stacklevel=2)
    keep = sorted(init.poses)
    obs = _observations(views, keep)
    R = np.stack([init.poses[i][0] for i in keep])
    t = np.stack([init.poses[i][1] for i in keep])
    params = init.params

    loss = get_loss(None)
    robust_loss = None if robust is None else get_loss(robust)
    params, R, t, res, prob, reports = refine(lens, params, free, aspect, obs, R, t, loss,
                                              stages, max_iterations)
    if not np.isfinite(res.cost):
        raise CalibrationError(f"the refinement could not start: {res.message}")
    if robust_loss is not None:
        if not (isinstance(robust, Loss) or isinstance(robust, tuple | list)):
            r = _final_residuals(prob, res)
            robust_loss = type(robust_loss)(2.0 * max(robust_sigma(r[res.used]), 1e-6))
        params, R, t, res, prob, more = refine(lens, params, free, aspect, obs, R, t,
                                               robust_loss, False, max_iterations)
        reports += [Stage("robust " + robust_loss.name, s.free, s.status, s.iterations, s.rms)
                    for s in more]
    final_loss = loss if robust_loss is None else robust_loss
    if reject:
        mask = [np.ones(X.shape[0], bool) for X in views.object_points]
        # A few rounds: removing the gross outliers sharpens the fit and the noise estimate,
        # which can expose smaller ones.
        for _ in range(_OUTLIER_ROUNDS):
            r = np.empty((prob.n_obs, 2))
            r[prob.order] = _final_residuals(prob, res)
            bad, bad_views, why = reject_outliers(obs, r, outlier_threshold)
            if not (np.any(bad) or bad_views):
                break
            for j in np.nonzero(bad)[0]:
                i = obs.views[obs.view[j]]
                if i in bad_views:
                    continue
                mask[i][obs.corner[j]] = False
                outliers.append(Outlier(int(i), int(obs.corner[j]), str(why[j])))
            n_min = 4
            for i in obs.views:
                if i not in bad_views and np.count_nonzero(mask[i]) < n_min:
                    bad_views[i] = (f"only {np.count_nonzero(mask[i])} corners left after "
                                    "removing outliers")
            for i, reason in bad_views.items():
                outliers.append(Outlier(int(i), None, reason))
                warnings.warn(f"view {i} dropped: {reason}", stacklevel=2)
            keep_k = [k for k, i in enumerate(obs.views) if i not in bad_views]
            if not keep_k:
                raise DegenerateError("every view was rejected as inconsistent: "
                                      + "; ".join(bad_views.values()))
            obs = _observations(views, [obs.views[k] for k in keep_k], mask)
            R, t = R[keep_k], t[keep_k]
            params, R, t, res, prob, more = refine(lens, params, free, aspect, obs, R, t,
                                                   final_loss, False, max_iterations)
            reports += [Stage("after outliers", s.free, s.status, s.iterations, s.rms)
                        for s in more]
    result = summarise(views, lens, params, obs, R, t, res, prob, free, aspect, fixed, outliers,
                       reports, init.notes, views.image_size)
    result.initial_params = init.params
    return result
