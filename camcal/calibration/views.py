"""Stage 1 of calibration: the input views, checked once, and the names in ``fix=``."""

from __future__ import annotations

from collections.abc import Mapping, Sequence

import numpy as np

from camcal._checks import as_view
from camcal._dataclass import dataclass
from camcal.errors import InputError
from camcal.models.base import Model

__all__ = ["ASPECT", "CameraViews", "Outlier", "Views", "check_rig_views", "check_views",
           "per_camera", "resolve_fix", "single_camera"]

#: The pseudo-group of ``fix=`` that holds ``fx / fy`` at its initial ratio.
ASPECT = "aspect"


@dataclass(frozen=True)
class Outlier:
    """A rejected observation: one corner (``index`` into the view's points) or a whole view
    (``index`` None), with the reason."""

    view: int
    index: int | None
    reason: str


@dataclass(eq=False)  # arrays: no field-wise ==
class Views:
    """Validated observations: per-view ``(n_i, 3)`` target points and ``(n_i, 2)`` pixels."""

    object_points: list[np.ndarray]
    image_points: list[np.ndarray]
    image_size: tuple[int, int]

    @property
    def n_views(self) -> int:
        return len(self.object_points)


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
    # per coordinate (a reduction over the short last axis would go row by row)
    u, v = U[..., 0], U[..., 1]
    lo, hi = (u.min(), v.min()), (u.max(), v.max())
    if lo[0] < -1.0 or lo[1] < -1.0 or hi[0] > w or hi[1] > h:
        return None
    return Views(list(X), list(U), (w, h))


def resolve_fix(lens: Model, fix) -> tuple[tuple[str, ...], bool]:
    """Expand ``fix`` (parameter names and groups) to parameter names.

    Groups (:attr:`camcal.models.base.Model.groups`, one spelling each): ``"skew"``,
    ``"principal_point"`` (cx, cy), ``"focal"`` (fx, fy), ``"distortion"`` (every
    coefficient), ``"intrinsics"`` (every parameter), the model's own groups
    (``"tangential"``, ``"radial"``, ``"rational"``, ...), ``"aspect"`` (fx/fy held at its
    initial ratio) and any single parameter name.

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
    groups = lens.groups
    names = lens.param_names
    fixed: set[str] = set()
    aspect = False
    for item in fix:
        key = str(item)
        if key == ASPECT:
            aspect = True
        elif key in groups:
            fixed.update(groups[key])
        elif key in names:
            fixed.add(key)
        else:
            valid = sorted(set(groups) | {ASPECT}) + list(names)
            raise InputError(
                f"cannot fix {item!r} for model {lens.name!r}; valid names are: "
                f"{', '.join(valid)}"
            )
    if "fx" in fixed or "fy" in fixed:
        aspect = False  # a fixed focal length already holds the ratio
    return tuple(n for n in names if n in fixed), aspect



@dataclass(eq=False)  # arrays: no field-wise ==
class CameraViews:
    """One camera's validated observations, by frame.

    Attributes
    ----------
    name : str
    by_frame : Views
        One entry per input frame (``None`` where the camera did not see the board).
    seen : list of int
        The frames the camera saw, ascending.
    compact : Views
        The views of ``seen`` only (what the camera is initialised and fitted from on its own);
        view ``k`` of it is frame ``seen[k]``.
    """

    name: str
    by_frame: Views
    seen: list[int]
    compact: Views

    @property
    def n_frames(self) -> int:
        return self.by_frame.n_views

    @property
    def image_size(self) -> tuple[int, int]:
        return self.compact.image_size

    def counts(self) -> list[int | None]:
        """Corners per input frame (None where not seen)."""
        return [None if X is None else X.shape[0] for X in self.by_frame.object_points]


def single_camera(views: Views, name: str = "camera") -> CameraViews:
    """A single camera's checked views as the one camera of a rig: every view is a frame."""
    return CameraViews(name, views, list(range(views.n_views)), views)


def per_camera(value, names, what: str) -> dict:
    """``value`` for each camera: a mapping that names every camera, or one value for all.

    Raises
    ------
    InputError
        A mapping that misses a camera or names an unknown one.
    """
    if isinstance(value, Mapping):
        missing = [n for n in names if n not in value]
        extra = [n for n in value if n not in names]
        if missing or extra:
            raise InputError(f"{what} must name every camera {list(names)} (missing {missing}, "
                             f"unknown {extra}) or be one value for all")
        return {n: value[n] for n in names}
    return {n: value for n in names}


def _entry(e, name: str, f: int):
    """``(object_points, pixels)`` of one camera's view of one frame, or None."""
    if e is None:
        return None
    if hasattr(e, "ok") and hasattr(e, "pixels"):
        if not e.ok:
            return None
        return e.object_points, e.pixels
    if isinstance(e, tuple | list) and len(e) == 2:
        return e
    raise InputError(f"views[{name!r}][{f}] must be a Detection, an (object_points, pixels) "
                     f"pair or None, got {type(e).__name__}")


def _frame_count(views, names) -> int:
    lengths = {n: len(views[n]) for n in names}
    if len(set(lengths.values())) != 1:
        raise InputError(f"every camera needs one entry per frame (None where it did not see the "
                         f"board); got frame counts {lengths}")
    return next(iter(lengths.values()))


def check_rig_views(views, image_sizes: dict) -> list[CameraViews]:
    """Validate a rig's per-camera, per-frame views (``calibrate_rig``'s input).

    Parameters
    ----------
    views : mapping name -> list
        One entry per frame: a Detection, an ``(object_points, pixels)`` pair, or None.
    image_sizes : dict name -> (width, height) or None
        None: taken from the camera's Detections.

    Raises
    ------
    InputError
        Frame counts that differ, a camera without any view, a missing image size, bad entries.
    """
    names = list(views)
    F = _frame_count(views, names)
    out = []
    for n in names:
        entries = [_entry(e, n, f) for f, e in enumerate(views[n])]
        seen = [f for f, e in enumerate(entries) if e is not None]
        if not seen:
            raise InputError(f"camera {n!r} sees the board in none of the {F} frames; give its "
                             "views or leave the camera out")
        size = image_sizes[n]
        if size is None:
            dets = [views[n][f] for f in seen if hasattr(views[n][f], "image_size")]
            if not dets:
                raise InputError(f"image_sizes[{n!r}] is needed (the views are not Detections)")
            size = tuple(dets[0].image_size)
        compact = check_views([entries[f][0] for f in seen], [entries[f][1] for f in seen], size)
        obj: list = [None] * F
        img: list = [None] * F
        for k, f in enumerate(seen):
            obj[f] = compact.object_points[k]
            img[f] = compact.image_points[k]
        out.append(CameraViews(n, Views(obj, img, compact.image_size), seen, compact))
    return out
