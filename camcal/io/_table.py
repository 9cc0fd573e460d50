"""The one table that maps lens-model names between camcal and the file formats.

Every writer asks :func:`fit_to_format` how to express a camera in its format, every reader asks
:func:`camcal_model_for` what a format's model name means; nothing else in ``camcal.io`` knows a
model name. A format *holds* a camcal model when one of its models has every coefficient the
camcal model has.

OpenCV's distortion vector is prefix-compatible: ``(k1, k2, p1, p2)`` for ``opencv4``, then
``k3`` (``opencv5``), ``k4, k5, k6`` (``opencv8``), ``s1..s4`` (``opencv12``), ``tauX, tauY``
(``opencv14``); ``pinhole`` is the empty vector. So a camera of one of those models is exactly
a camera of a longer one with the extra coefficients zero, and exactly a camera of a shorter one
when the dropped coefficients are zero (e.g. ``opencv5`` calibrated with ``fix=("k3",)``).
"""

from __future__ import annotations

import numpy as np

from camcal import models
from camcal._dataclass import dataclass
from camcal.camera import Camera
from camcal.errors import FormatError, InputError

__all__ = [
    "FORMATS",
    "FormatModel",
    "MODEL_TABLE",
    "alias_for",
    "alias_rows",
    "file_values",
    "params_from_alias",
    "camcal_model_for",
    "family_members",
    "model_table",
    "fit_to_format",
    "formats_holding",
    "make_camera",
    "model_with_hint",
    "smallest_model",
]

#: File formats: name -> description. ``json`` is the native layout written as JSON.
FORMATS: dict[str, str] = {
    "native": "camcal native YAML (versioned; every model, one-sigma values, RMS)",
    "json": "camcal native JSON (same content as native)",
    "opencv": "OpenCV FileStorage YAML (camera_matrix, distortion_coefficients)",
    "ros": "ROS camera_info YAML (plumb_bob, rational_polynomial, equidistant)",
    "kalibr": "Kalibr camchain YAML (pinhole-radtan, pinhole-equi, omni-none, eucm-none, ds-none)",
    "colmap": "COLMAP cameras.txt (PINHOLE, OPENCV, FULL_OPENCV, OPENCV_FISHEYE)",
    "ocam": "OCamCalib calib_results.txt (Scaramuzza's polynomial model)",
    "mrcal": "mrcal .cameramodel (LENSMODEL_PINHOLE, LENSMODEL_OPENCV4/5/8/12, splined)",
    "basalt": "Basalt calibration.json (pinhole, kb4, ds, eucm, ucm)",
    "matlab": "MATLAB cameraParameters struct as JSON (K, RadialDistortion, "
    "TangentialDistortion; 1-based pixels)",
}

def _family(model: str) -> tuple[str, int]:
    """``(family, number of distortion coefficients)`` of a registered model (the model's
    own declaration, :attr:`camcal.models.base.Model.family`)."""
    lens = models.get(model)
    return lens.family or lens.name, lens.n_dist


@dataclass(frozen=True)
class FormatModel:
    """One row of :data:`MODEL_TABLE`: a model as a file format names it.

    Attributes
    ----------
    format : str
        Key of :data:`FORMATS`.
    name : str
        The model's name inside that format (``plumb_bob``, ``OPENCV_FISHEYE``...).
    model : str
        The camcal model it is identical to (with ``alias``'s parameters tied or fixed).
    alias : FormatAlias, optional
        Set for a name the model declares in ``format_aliases``.
    """

    format: str
    name: str
    model: str
    alias: models.FormatAlias | None = None

    @property
    def family(self) -> str:
        return _family(self.model)[0]

    @property
    def n_dist(self) -> int:
        return _family(self.model)[1]


def model_table() -> tuple[FormatModel, ...]:
    """Every (format, name in the format, camcal model) the registered models declare
    (:meth:`camcal.models.Model.format_names`). ``native`` and ``json`` hold every registered
    model under its own name and are not listed."""
    return tuple(
        FormatModel(fmt, name, m)
        for m in models.names()
        for fmt, name in models.get(m).format_names().items()
    )


def alias_rows(fmt: str) -> list[FormatModel]:
    """The names ``fmt`` has for registered models with parameters tied or fixed
    (``Model.format_aliases``): COLMAP's ``SIMPLE_RADIAL``, mrcal's ``LENSMODEL_STEREOGRAPHIC``."""
    return [
        FormatModel(fmt, name, m, alias)
        for m in models.names()
        for name, alias in models.get(m).format_aliases.get(fmt, {}).items()
    ]


def alias_for(fmt: str, name: str) -> FormatModel | None:
    """The alias row ``fmt`` calls ``name``, or None."""
    return next((r for r in alias_rows(fmt) if r.name == name), None)


def params_from_alias(row: FormatModel, values) -> np.ndarray:
    """The parameter vector ``(P,)`` of the values a file lists under an alias row (tied
    parameters share a value, ``fixed`` ones have theirs, the rest are zero)."""
    lens = models.get(row.model)
    p = np.zeros(lens.n_params)
    for n, v in row.alias.fixed.items():
        p[lens.param_names.index(n)] = v
    for entry, v in zip(row.alias.layout, values, strict=True):
        for n in (entry,) if isinstance(entry, str) else entry:
            p[lens.param_names.index(n)] = v
    return p


def _alias_holds(row: FormatModel, cam: Camera) -> np.ndarray | None:
    """The values ``cam`` has under the alias ``row`` when they are exactly it, else None."""
    if row.model != cam.model:
        return None
    values = []
    for entry in row.alias.layout:
        names = (entry,) if isinstance(entry, str) else entry
        vals = {cam[n] for n in names}
        if len(vals) != 1:
            return None
        values.append(vals.pop())
    return values if np.array_equal(params_from_alias(row, values), cam.params) else None


def file_values(cam: Camera, row: FormatModel, dist: np.ndarray) -> np.ndarray:
    """The values a file of ``row.format`` lists for ``cam`` written as ``row`` (what
    :func:`fit_to_format` returned): the model's :meth:`~camcal.models.Model.to_format`, or
    the alias's layout.

    Raises
    ------
    InputError
        From the model's ``to_format``: values the format cannot express.
    """
    if row.alias is not None:
        return np.asarray(_alias_holds(row, cam), dtype=np.float64)
    lens = models.get(row.model)
    return np.asarray(lens.to_format(row.format, np.concatenate([cam.params[:5], dist])),
                      dtype=np.float64)


#: The table as the models declare it at import time (:func:`model_table` sees later
#: registrations too).
MODEL_TABLE: tuple[FormatModel, ...] = model_table()

#: Formats that can store a non-zero skew (K[0, 1]).
HOLDS_SKEW: frozenset[str] = frozenset({"native", "json", "opencv", "ros", "ocam", "matlab"})
#: Formats that require the image size.
NEEDS_IMAGE_SIZE: frozenset[str] = frozenset({"opencv", "ros", "kalibr", "colmap", "ocam",
                                              "mrcal", "basalt", "matlab"})
_NATIVE = ("native", "json")
#: The formats that hold every camcal model (camcal's own YAML and JSON).
NATIVE_FORMATS = _NATIVE


def _rows(fmt: str) -> list[FormatModel]:
    return [r for r in model_table() if r.format == fmt]


def family_members(family: str) -> list[str]:
    """Registered models of ``family``, fewest coefficients first."""
    out = [m for m in models.names() if _family(m)[0] == family]
    return sorted(out, key=lambda m: models.get(m).n_dist)


def formats_holding(model: str) -> list[str]:
    """Formats that can store every coefficient of ``model`` (always includes ``native``)."""
    out = list(_NATIVE)
    try:
        lens = models.get(model)
    except InputError:
        return out
    fam, n = _family(model)
    for fmt in FORMATS:
        if fmt not in out and (lens.format_name(fmt) is not None or any(
                r.family == fam and r.n_dist >= n for r in _rows(fmt))):
            out.append(fmt)
    return out


def camcal_model_for(fmt: str, name: str, source: str, field: str = "model") -> str:
    """The camcal model a format's model name stands for.

    Raises
    ------
    FormatError
        ``name`` is not a model of ``fmt``; the message names ``source`` (the file) and
        ``field``, and lists the models the format has.
    """
    for r in _rows(fmt):
        if r.name == name:
            return r.model
    for m in models.names():
        configured = type(models.get(m)).from_format_name(fmt, name)
        if configured is not None:
            return configured
    valid = ", ".join(r.name for r in _rows(fmt))
    shown = repr(name) if len(repr(name)) <= 40 else repr(name)[:37] + "..."
    raise FormatError(
        f"{source}: {field}: unknown {fmt} camera model {shown}; expected one of: {valid}"
    )


def _cannot(cam: Camera, fmt: str, why: str, skew: bool = False) -> FormatError:
    holds = ", ".join(f"{r.name} (= camcal {r.model})" for r in _rows(fmt))
    others = ", ".join(f for f in formats_holding(cam.model) if not skew or f in HOLDS_SKEW)
    err = FormatError(
        f"cannot write a {cam.model!r} camera as {fmt}: {why}; {fmt} holds {holds}; "
        f"formats that hold {cam.model!r}: {others}"
    )
    err.why = f"{why}; {fmt} holds {holds}"  # without the list of single-camera formats
    return err


def fit_to_format(cam: Camera, fmt: str) -> tuple[FormatModel, np.ndarray]:
    """Choose the format's model for ``cam`` and its distortion vector in that model.

    The format's model that *is* the camera's model when there is one (``opencv5`` is
    ``plumb_bob`` in ROS); otherwise the smallest model of the same family that holds the
    camera's values, padding with zeros (COLMAP's ``OPENCV`` for an ``opencv5`` camera whose
    ``k3`` is zero, its ``FULL_OPENCV`` when ``k3`` is not).

    Returns
    -------
    row : FormatModel
    dist : (D,) array
        Distortion coefficients in the order of ``row.model``.

    Raises
    ------
    FormatError
        The format cannot hold the camera (model, non-zero extra coefficients, skew, missing
        image size); the message names the formats that can.
    """
    if fmt in _NATIVE:
        raise ValueError("native formats hold every model; no fitting needed")
    if fmt not in HOLDS_SKEW and cam.params[4] != 0.0:
        why = f"it has skew = {cam.params[4]:.6g} and {fmt} has no skew"
        raise _cannot(cam, fmt, why, skew=True)
    if fmt in NEEDS_IMAGE_SIZE and cam.image_size is None:
        raise FormatError(
            f"cannot write the camera as {fmt}: it has no image_size and {fmt} needs one; "
            "build it with Camera(..., image_size=(width, height))"
        )
    own = cam.lens.format_name(fmt)
    if own is not None:
        return FormatModel(fmt, own, cam.model), cam.dist
    fam, n = _family(cam.model)
    same = sorted((r for r in _rows(fmt) if r.family == fam), key=lambda r: r.n_dist)
    if not same:
        for r in alias_rows(fmt):
            if _alias_holds(r, cam) is not None:
                return r, cam.dist
        aliases = [r for r in alias_rows(fmt) if r.model == cam.model]
        why = "the format has no such model"
        if aliases:
            why += " (" + "; ".join(_alias_text(r) for r in aliases) + ")"
        raise _cannot(cam, fmt, why)
    dist = cam.dist
    needed = _needed(dist)
    for r in same:
        if r.n_dist >= needed:
            out = np.zeros(r.n_dist)
            k = min(n, r.n_dist)
            out[:k] = dist[:k]
            return r, out
    r = same[-1]
    extra = dist[r.n_dist :]
    names = cam.param_names[5 + r.n_dist :]
    nz = ", ".join(f"{k} = {v:.6g}" for k, v in zip(names, extra, strict=True) if v != 0.0)
    raise _cannot(cam, fmt, f"its coefficients {nz} are non-zero")


def _alias_text(row: FormatModel) -> str:
    fixed = ", ".join(f"{k} = {v:g}" for k, v in row.alias.fixed.items())
    return f"its {row.name} is {row.model} with {fixed or 'parameters tied'}"


def _needed(dist: np.ndarray) -> int:
    """How many leading coefficients hold every non-zero one."""
    nz = np.flatnonzero(dist)
    return int(nz[-1]) + 1 if nz.size else 0


def smallest_model(fmt: str, row_model: str, dist: np.ndarray) -> tuple[str, np.ndarray]:
    """The camcal model a reader returns for a format model that stands for several members of
    a family (COLMAP's ``FULL_OPENCV`` holds ``opencv5`` and ``opencv8``): the smallest member
    that holds the values among those :func:`fit_to_format` writes as this format model (those
    larger than the format's next smaller model of the family).

    Returns
    -------
    model : str
    dist : (D,) array
        The coefficients of ``model`` (the dropped ones were zero).
    """
    fam, n_row = _family(row_model)
    smaller = [r.n_dist for r in _rows(fmt) if r.family == fam and r.n_dist < n_row]
    floor = max(smaller, default=-1)
    needed = _needed(dist)
    for m in family_members(fam):
        k = models.get(m).n_dist
        if floor < k <= n_row and k >= needed:
            return m, np.asarray(dist[:k], dtype=np.float64).copy()
    return row_model, np.asarray(dist, dtype=np.float64).copy()


def model_with_hint(hint: str | None, fam_model: str, dist: np.ndarray):
    """``(hint, its coefficients)`` when ``hint`` names a registered model of ``fam_model``'s
    family that holds ``dist`` (padded with zeros or cut to its length), else None."""
    if not hint or hint not in models.names():
        return None
    fam, _ = _family(fam_model)
    k = models.get(hint).n_dist
    if _family(hint)[0] != fam or k < _needed(dist):
        return None
    out = np.zeros(k)
    m = min(k, dist.size)
    out[:m] = dist[:m]
    return hint, out


def make_camera(model: str, fx, fy, cx, cy, skew, dist, image_size, source: str) -> Camera:
    """Build a camera read from ``source``, turning bad values into a FormatError naming it.

    ``dist`` may be longer than the model's coefficients when the extra ones are zero (a
    family member read from a longer vector).
    """
    lens = models.get(model)
    d = np.asarray(dist, dtype=np.float64).reshape(-1)
    if d.size < lens.n_dist or np.any(d[lens.n_dist :] != 0.0):
        raise FormatError(
            f"{source}: model {lens.name} takes {lens.n_dist} distortion coefficients "
            f"({', '.join(lens.dist_names) or 'none'}), the file has {d.size}"
        )
    d = d[: lens.n_dist]
    try:
        params = np.concatenate([np.array([fx, fy, cx, cy, skew], dtype=np.float64), d])
        return Camera(lens, params=params, image_size=image_size)
    except (InputError, TypeError, ValueError, OverflowError) as exc:
        raise FormatError(f"{source}: {exc}") from None
