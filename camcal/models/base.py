"""The lens-model interface and registry.

A lens model maps a point in the camera frame to *distorted normalised image coordinates*
``m = (mx, my)``; the intrinsic core then gives the pixel ``u = fx mx + skew my + cx``,
``v = fy my + cy``. Each model is declared once, as a subclass of :class:`Model` decorated with
:func:`register`; the registry, file formats, CLI choices and the contract test all work from it.

Parameter vectors are laid out as the intrinsic core ``(fx, fy, cx, cy, skew)`` followed by the
model's distortion coefficients ``dist_names`` in OpenCV order (see ``docs/conventions.md``).
"""

from __future__ import annotations

from collections.abc import Callable, Mapping
from typing import ClassVar, NamedTuple

import numpy as np

from camcal.errors import InputError
from camcal.models._solve import newton_2d

__all__ = [
    "CORE_GROUPS", "CORE_NAMES", "FILE_CORE", "FormatAlias", "INITIALISATIONS", "Model",
    "OPENCV_APIS", "PerspectiveModel", "register", "get", "names", "register_configured",
]

CORE_NAMES: tuple[str, ...] = ("fx", "fy", "cx", "cy", "skew")

#: Groups every model has, one spelling each; a model's own ``groups`` (``"radial"``,
#: ``"tangential"``, ``"rational"``, ``"thin_prism"``, ``"tilt"``, ...) are added to these, plus
#: ``"distortion"`` (all its coefficients) and ``"intrinsics"`` (every parameter). Plain
#: parameter names (``"k3"``, ``"skew"``) work in ``fix=`` too.
CORE_GROUPS: dict[str, tuple[str, ...]] = {
    "focal": ("fx", "fy"),
    "principal_point": ("cx", "cy"),
    "skew": ("skew",),
}

#: How :mod:`camcal.calibrate` seeds a model from views of a target (``Model.initialisation``):
#: ``"perspective"`` - homographies and Zhang's closed form (planar target) or the DLT (3D
#: target), valid for lenses close to a pinhole; ``"rays"`` - an equidistant start found without
#: a pinhole assumption (ray homographies on the unit sphere), for wide-angle lenses, planar
#: targets only; ``"seeded"`` - a lean model (``Model.seed_model``) is calibrated in full first
#: and this model fitted to its projection (``Model.seed_from``), as mrcal does for its splined
#: models.
INITIALISATIONS: tuple[str, ...] = ("perspective", "rays", "seeded")

#: The intrinsic core as most file formats list it: no skew (a format that holds skew writes
#: the matrix ``K``).
FILE_CORE: tuple[str, ...] = ("fx", "fy", "cx", "cy")

#: OpenCV's APIs a model's coefficients belong to (``Model.opencv_api``): ``"calib3d"`` -
#: ``cv::projectPoints``' ``distCoeffs`` (4, 5, 8, 12 or 14 of them; a shorter vector is the
#: longer one with the rest zero), ``"fisheye"`` - ``cv::fisheye``'s ``D``.
OPENCV_APIS: tuple[str, ...] = ("calib3d", "fisheye")


class FormatAlias(NamedTuple):
    """Another name a file format has for a model with some parameters tied or fixed (COLMAP's
    ``SIMPLE_RADIAL`` is ``opencv4`` with ``fx = fy`` and only ``k1``): ``Model.format_aliases``.

    A reader takes it; a writer uses it only for a camera that no other name of the format
    holds and whose parameters are exactly what the alias implies.

    Attributes
    ----------
    layout : tuple
        The file's values in order: each a parameter name, or a tuple of names that one value
        sets (``("fx", "fy")``: a single focal length).
    fixed : mapping of str to float
        Values of parameters the file does not list; every other parameter is zero.
    """

    layout: tuple
    fixed: Mapping[str, float] = {}

    def names(self) -> tuple[str, ...]:
        """Every parameter the layout sets, in order."""
        return tuple(n for e in self.layout for n in ((e,) if isinstance(e, str) else e))

def _check_format_facts(cls, all_names: tuple[str, ...]) -> None:
    """The format facts of a model class name its own parameters (a typo fails at import)."""
    if cls.opencv_api is not None and cls.opencv_api not in OPENCV_APIS:
        raise RuntimeError(f"{cls.__name__}.opencv_api must be one of {OPENCV_APIS} or None")
    for fmt, layout in cls.format_layouts.items():
        want = sorted(n for n in all_names if n != "skew")
        if sorted(layout) != want:
            raise RuntimeError(
                f"{cls.__name__}.format_layouts[{fmt!r}] must list each of {want} once"
            )
    for fmt, aliases in cls.format_aliases.items():
        for name, alias in aliases.items():
            named = list(alias.names()) + list(alias.fixed)
            if len(set(named)) != len(named) or any(n not in all_names for n in named):
                raise RuntimeError(
                    f"{cls.__name__}.format_aliases[{fmt!r}][{name!r}] must name parameters "
                    f"of the model, each once"
                )


_REGISTRY: dict[str, Model] = {}
#: Configured families (``splined:order=3:nx=16:ny=12:fov=120``): the name before the first
#: ``:`` -> a factory taking the whole lowercase name and returning the configured model (or
#: raising InputError that lists the family's configuration keys).
_CONFIGURED: dict[str, Callable[[str], Model]] = {}


class Model:
    """A lens model, declared once.

    Subclasses set ``name``, ``dist_names`` (distortion coefficient names, in order) and
    ``groups`` (named subsets usable in ``fix=``), and implement :meth:`project` and
    :meth:`unproject`. Models are stateless: coefficients are passed in.

    A model also carries the facts that the rest of camcal derives from it, so that nothing
    else lists models or branches on their names:

    - ``family``: models of one family have distortion vectors that are prefixes of one
      another (``pinhole`` and ``opencv4 .. opencv14``), so a camera of one is exactly a camera
      of a longer one with the extra coefficients zero (file formats rely on it);
    - ``formats``: file format -> the name this model has in that format (``{"ros":
      "plumb_bob"}``); read by :mod:`camcal.io` through :meth:`format_names` (which a model
      whose name carries its configuration overrides, with :meth:`from_format_name` the
      other way);
    - ``format_layouts``: file format -> the parameters a file of that format lists for the
      model, in the file's order, where it is not ``(fx, fy, cx, cy, *dist_names)``
      (:meth:`format_layout`; Kalibr's ``ds`` lists ``xi, alpha`` first); a layout that is a
      conversion rather than an order is :meth:`to_format` / :meth:`from_format` overridden
      (Kalibr's ``omni`` for ``ucm``);
    - ``format_aliases``: file format -> other names it has for the model with parameters
      tied or fixed (:class:`FormatAlias`);
    - ``opencv_api``: which of OpenCV's APIs (:data:`OPENCV_APIS`) takes the model's
      coefficients, or None;
    - ``initialisation``: one of :data:`INITIALISATIONS` (``seed_model`` and
      :meth:`seed_from` for ``"seeded"``);
    - ``linear_radial``: the two coefficients of ``x_d = x (1 + k1 r^2 + k2 r^4)`` that Zhang's
      linear least squares (Zhang 2000, section 3.3) can seed, or ``()``;
    - ``start_free``: the distortion coefficients freed in a first refinement stage before the
      full model (``()`` = the core alone; ``None`` = no such stage);
    - ``bounds``: parameter name -> ``(low, high)``, the parameter's valid interval (kept
      during refinement);
    - ``auto_select``: whether ``model="auto"`` may try it.
    - ``knot_sparse``: its points depend on a few distortion parameters each (a spline's
      knots), given by ``_project_sparse_xyz``.

    Domain rule, the same for every model: a point outside the model's domain (at or behind the
    camera for a perspective model, beyond the model's maximum angle for a fisheye) projects to
    NaN, its ``valid`` flag is False, and its Jacobian rows are NaN.
    """

    name: ClassVar[str] = ""
    dist_names: ClassVar[tuple[str, ...]] = ()
    groups: ClassVar[dict[str, tuple[str, ...]]] = {}
    description: ClassVar[str] = ""
    #: A plausible, strongly distorting parameter vector ``(fx, fy, cx, cy, skew, *dist)`` for
    #: a 640x480 image, invertible over the whole image: the contract test runs on it, so a
    #: new model gets its tests by being registered.
    example: ClassVar[tuple[float, ...]] = ()
    family: ClassVar[str] = ""
    formats: ClassVar[dict[str, str]] = {}
    format_layouts: ClassVar[dict[str, tuple[str, ...]]] = {}
    format_aliases: ClassVar[dict[str, dict[str, FormatAlias]]] = {}
    opencv_api: ClassVar[str | None] = None
    initialisation: ClassVar[str] = "perspective"
    linear_radial: ClassVar[tuple[str, ...]] = ()
    start_free: ClassVar[tuple[str, ...] | None] = None
    bounds: ClassVar[dict[str, tuple[float, float]]] = {}
    #: Whether ``model="auto"`` may try this model: False for a rich model (hundreds of
    #: parameters, its own staged solve and regularisation), which is chosen by name.
    auto_select: ClassVar[bool] = True
    #: With ``initialisation = "seeded"``: the lean model calibrated first.
    seed_model: ClassVar[str] = ""
    #: Each point depends on a few of the distortion parameters only (a spline's knots): the
    #: model provides ``_project_sparse_xyz`` and the solver keeps its Jacobian sparse
    #: (:mod:`camcal.optimize.sparse`).
    knot_sparse: ClassVar[bool] = False

    def __init_subclass__(cls, **kwargs):
        super().__init_subclass__(**kwargs)
        own = {k: v for k, v in cls.__dict__.get("groups", {}).items()}
        merged = dict(CORE_GROUPS)
        if cls.dist_names:
            merged["distortion"] = tuple(cls.dist_names)
        merged.update(own)
        merged["intrinsics"] = CORE_NAMES + tuple(cls.dist_names)
        all_names = CORE_NAMES + tuple(cls.dist_names)
        known = set(all_names)  # a splined model's groups name hundreds of knots
        for g, members in merged.items():
            unknown = [p for p in members if p not in known]
            if unknown:
                raise RuntimeError(f"group {g!r} of {cls.__name__} names unknown {unknown}")
        cls.groups = merged
        if cls.initialisation not in INITIALISATIONS:
            raise RuntimeError(f"{cls.__name__}.initialisation must be one of {INITIALISATIONS}")
        for attr in ("linear_radial", "bounds"):
            unknown = [p for p in getattr(cls, attr) if p not in all_names]
            if unknown:
                raise RuntimeError(f"{cls.__name__}.{attr} names unknown parameters {unknown}")
        if cls.start_free is not None and any(p not in cls.dist_names for p in cls.start_free):
            raise RuntimeError(f"{cls.__name__}.start_free must name distortion coefficients")
        if cls.name and len(cls.example) != len(CORE_NAMES) + len(cls.dist_names):
            raise RuntimeError(f"{cls.__name__}.example must hold all {cls.__name__} parameters")
        _check_format_facts(cls, all_names)

    @property
    def param_names(self) -> tuple[str, ...]:
        """All parameter names: the intrinsic core followed by ``dist_names``."""
        return CORE_NAMES + self.dist_names

    @property
    def n_params(self) -> int:
        return len(CORE_NAMES) + len(self.dist_names)

    @property
    def n_dist(self) -> int:
        return len(self.dist_names)

    def in_bounds(self, params: np.ndarray) -> bool:
        """Whether a full parameter vector ``(P,)`` lies inside :attr:`bounds`."""
        for name, (lo, hi) in self.bounds.items():
            v = params[self.param_names.index(name)]
            if not (lo <= v <= hi):
                return False
        return True

    def default_dist(self) -> np.ndarray:
        """Distortion coefficients of the undistorted lens (all zero)."""
        return np.zeros(self.n_dist)

    def initial_dist(self, max_angle: float) -> np.ndarray:
        """Coefficients with which the model approximates the equidistant projection
        ``|m| = theta`` (normalised radius equal to the angle off the axis) up to ``max_angle``
        radians: the start of the ``"rays"`` initialisation, which finds an equidistant focal
        length. Default :meth:`default_dist` (exact for Kannala-Brandt, whose zero coefficients
        are the equidistant model); a model of another shape overrides it.
        """
        return self.default_dist()

    # --- file formats (read by camcal.io) -------------------------------------------------
    def format_names(self) -> dict[str, str]:
        """File format -> this model's name in it: :attr:`formats`. A model whose name carries
        its configuration (a spline's order and knots) overrides this to derive the names
        from it."""
        return dict(self.formats)

    def format_name(self, fmt: str) -> str | None:
        """This model's name in file format ``fmt``, or None when the format has none."""
        return self.format_names().get(fmt)

    @classmethod
    def from_format_name(cls, fmt: str, name: str) -> str | None:
        """The camcal model name of a configured model of this class that format ``fmt``
        calls ``name`` (mrcal's ``LENSMODEL_SPLINED_STEREOGRAPHIC_order=3_...``), or None.

        Only a class whose format names carry a configuration overrides it; names listed in
        :attr:`formats` are found without it."""
        return None

    def format_layout(self, fmt: str) -> tuple[str, ...]:
        """The parameters a file of format ``fmt`` lists for this model, in the file's order:
        :attr:`format_layouts` for ``fmt``, else ``(fx, fy, cx, cy, *dist_names)``. A model
        whose format stores other quantities (see :meth:`to_format`) returns their names."""
        return self.format_layouts.get(fmt, FILE_CORE + tuple(self.dist_names))

    def to_format(self, fmt: str, params) -> np.ndarray:
        """The values a file of format ``fmt`` lists for the parameter vector ``params``
        ``(P,)``, in :meth:`format_layout` order (skew is not among them).

        A model whose format stores other quantities than its parameters (Kalibr's ``omni``
        for ``ucm``) overrides it and :meth:`from_format`; either raises InputError for
        parameters the format cannot express."""
        p = np.asarray(params, dtype=np.float64).reshape(-1)
        return np.array([p[self.param_names.index(n)] for n in self.format_layout(fmt)])

    def from_format(self, fmt: str, values) -> np.ndarray:
        """The parameter vector ``(P,)`` (skew 0) of the values a file of format ``fmt`` lists,
        the inverse of :meth:`to_format`.

        Raises
        ------
        InputError
            Not as many values as the layout has; the message lists the layout.
        """
        layout = self.format_layout(fmt)
        v = np.asarray(values, dtype=np.float64).reshape(-1)
        if v.size != len(layout):
            raise InputError(
                f"{fmt} lists {len(layout)} values for {self.name} ({', '.join(layout)}); "
                f"got {v.size}"
            )
        p = np.zeros(self.n_params)
        for n, x in zip(layout, v, strict=True):
            p[self.param_names.index(n)] = x
        return p

    def project(self, p_cam: np.ndarray, dist: np.ndarray, jacobian: bool = False):
        """Camera-frame points to distorted normalised coordinates.

        Parameters
        ----------
        p_cam : (..., 3) array
            Points in the camera frame (x right, y down, z forward).
        dist : (D,) array
            Distortion coefficients, ``D = len(dist_names)``.
        jacobian : bool
            Also return derivatives.

        Returns
        -------
        m : (..., 2) array
            Distorted normalised coordinates; NaN outside the domain.
        valid : (...,) bool array
        J_p : (..., 2, 3) array, only when ``jacobian``
            ``d m / d p_cam``.
        J_d : (..., 2, D) array, only when ``jacobian``
            ``d m / d dist``. Both are views on component-major storage (``J[..., i, j]``
            contiguous); ``np.ascontiguousarray`` gives C order.
        """
        p = np.asarray(p_cam, dtype=np.float64)
        shape = p.shape[:-1]
        dist = self.check_dist(dist)
        X, Y, Z = (p[..., i].reshape(-1) for i in range(3))
        out = self._project_xyz(X, Y, Z, dist, jacobian)
        mx, my, valid, all_valid = out[:4]
        m = np.empty(shape + (2,))
        m[..., 0] = mx.reshape(shape)
        m[..., 1] = my.reshape(shape)
        valid = valid.reshape(shape)
        if not jacobian:
            m[~valid] = np.nan
            return m, valid
        # Component-major storage, handed out as (..., 2, 3) / (..., 2, D) views: each
        # J[..., i, j] slice is contiguous.
        Jp = np.empty((2, 3, p.size // 3))
        for k, jk in enumerate(out[4]):
            Jp[k // 3, k % 3] = jk
        J_p = _trailing(Jp, shape)
        J_d = _trailing(out[5], shape)
        if not valid.all():
            m[~valid] = np.nan
            J_p[~valid] = np.nan
            J_d[~valid] = np.nan
        return m, valid, J_p, J_d

    def _project_xyz(self, X, Y, Z, dist, jacobian):
        """Component kernel of :meth:`project` on flat ``(n,)`` arrays.

        The hot path shared by :mod:`camcal.camera` and :mod:`camcal.optimize` (a stable
        contract despite the underscore). Returned arrays are read-only by convention: they may
        alias each other or the inputs (e.g. ``dmx/dY`` and ``dmy/dX`` can be one array).

        Returns ``(mx, my, valid, all_valid)`` and, with ``jacobian``, also the six entries
        ``(dmx/dX, dmx/dY, dmx/dZ, dmy/dX, dmy/dY, dmy/dZ)`` and ``J_d`` of shape ``(2, D, n)``.
        ``valid`` is the complete domain flag (a model with no value at some ``Z > 0`` clears
        it there); rows outside the domain may hold anything and callers overwrite them with
        NaN. ``all_valid`` is ``valid.all()``, returned so callers can skip the masking.
        With ``jacobian="xy"`` a model may return None for ``J_d`` (callers that need only the
        point Jacobian, as the validity tests).
        """
        raise NotImplementedError

    def check_dist(self, dist) -> np.ndarray:
        """Validate a distortion vector: finite, ``n_dist`` long.

        Raises
        ------
        InputError
            Wrong length (the message lists the coefficient names) or NaN/inf.
        """
        d = np.asarray(dist, dtype=np.float64).reshape(-1)
        if d.size != self.n_dist:
            raise InputError(
                f"model {self.name!r} takes {self.n_dist} distortion coefficients "
                f"({', '.join(self.dist_names) or 'none'}), got {d.size}"
            )
        if not np.isfinite(d).all():
            raise InputError(f"distortion coefficients of {self.name!r} hold NaN or inf: {d}")
        return d


    def unproject(self, m: np.ndarray, dist: np.ndarray):
        """Distorted normalised coordinates to unit rays in the camera frame.

        Parameters
        ----------
        m : (..., 2) array
        dist : (D,) array

        Returns
        -------
        rays : (..., 3) array
            Unit direction vectors; NaN where the inversion failed.
        ok : (...,) bool array
            False where the model is not invertible at ``m`` or the solver did not converge.
        """
        raise NotImplementedError

    def first_stage(self, free) -> tuple[str, ...] | None:
        """The parameters freed in a first refinement stage before all of ``free``: the
        intrinsic core and :attr:`start_free` (None: no such stage)."""
        if self.start_free is None:
            return None
        return tuple(n for n in free if n in CORE_NAMES or n in self.start_free)

    def seed_from(self, camera) -> np.ndarray:
        """This model's parameters fitted to ``camera``'s projection (the ``"seeded"``
        initialisation); only a seeded model defines it."""
        raise NotImplementedError(f"model {self.name!r} is not seeded from another")

    def correction(self, params: np.ndarray, rays: np.ndarray) -> np.ndarray | None:
        """``(..., 2)`` pixels a generic model's correction moves the image of ``rays``
        ``(..., 3)`` by, against the model's own core (a splined model's B-spline field, as
        mrcal's ``mrcal-show-splined-model-correction`` draws it); None for a model that is a
        core and its coefficients only (the default)."""
        return None

    def regularization(self, params, image_size, n_measurements, **options):
        """Regularisation residuals the model asks the solver to add (mrcal's, for a model
        ported from mrcal), or None: the default, no regularisation. See
        :meth:`camcal.models.splined.Splined.regularization` for the one model that has them.
        """
        return None

    def __repr__(self) -> str:
        return f"<lens model {self.name!r}: {', '.join(self.param_names)}>"


class PerspectiveModel(Model):
    """A model that distorts the pinhole-normalised point ``(x, y) = (X/Z, Y/Z)``.

    Subclasses implement :meth:`_distort_xy` on separate ``x`` and ``y`` component arrays (the
    hot path: no stacking of intermediates) and may override :meth:`undistort`; the default
    inverts :meth:`_distort_xy` with the vectorised damped Newton solver of
    :func:`camcal.models._solve.newton_2d`. The domain is ``Z > 0``.
    """

    #: True when :meth:`_distort_xy` can have no value (NaN) at some ideal point.
    _distort_can_fail: ClassVar[bool] = False

    def _distort_xy(self, x: np.ndarray, y: np.ndarray, dist: np.ndarray, jacobian: bool):
        """Component kernel of :meth:`distort`.

        Returns ``(mx, my)``, or with ``jacobian`` ``(mx, my, (j00, j01, j10, j11), J_d)`` where
        ``j..`` are the entries of ``d m / d (x, y)`` and ``J_d`` is ``(2, D, n)``
        (component-major, so every row is written contiguously). With
        ``jacobian="xy"`` a model may skip ``J_d`` (return None): the Newton inverse needs only
        the 2x2 part.
        """
        raise NotImplementedError

    def distort(self, xy: np.ndarray, dist: np.ndarray, jacobian: bool = False):
        """Ideal normalised coordinates to distorted ones.

        Parameters
        ----------
        xy : (..., 2) array
        dist : (D,) array
        jacobian : bool

        Returns
        -------
        m : (..., 2) array
            NaN where the model has no value (outside its domain).
        J_xy : (..., 2, 2) array, only when ``jacobian``
        J_d : (..., 2, D) array, only when ``jacobian``
        """
        xy = np.asarray(xy, dtype=np.float64)
        shape = xy.shape[:-1]
        x = xy[..., 0].reshape(-1)
        y = xy[..., 1].reshape(-1)
        out = self._distort_xy(x, y, np.asarray(dist, dtype=np.float64), jacobian)
        m = np.empty(shape + (2,))
        m[..., 0] = out[0].reshape(shape)
        m[..., 1] = out[1].reshape(shape)
        if not jacobian:
            return m
        j00, j01, j10, j11 = out[2]
        J = np.empty(shape + (2, 2))
        J[..., 0, 0] = j00.reshape(shape)
        J[..., 0, 1] = j01.reshape(shape)
        J[..., 1, 0] = j10.reshape(shape)
        J[..., 1, 1] = j11.reshape(shape)
        return m, J, _trailing(out[3], shape)

    def undistort(self, m: np.ndarray, dist: np.ndarray):
        """Distorted normalised coordinates to ideal ones.

        Default: damped Newton on ``distort(xy) = m`` started at ``xy = m``, with a per-point
        convergence flag; points where the distortion folds over (``det d m / d xy <= 0`` at
        the solution) or the iteration fails are flagged and NaN.

        Returns
        -------
        xy : (..., 2) array
            NaN where not converged.
        ok : (...,) bool array
            Per-point convergence flag.
        """
        m = np.asarray(m, dtype=np.float64)
        shape = m.shape[:-1]
        tx = m[..., 0].reshape(-1)
        ty = m[..., 1].reshape(-1)
        dist = np.asarray(dist, dtype=np.float64)

        def fun(x, y):
            mx, my, (j00, j01, j10, j11), _ = self._distort_xy(x, y, dist, "xy")
            return mx, my, j00, j01, j10, j11

        x, y, ok = newton_2d(fun, tx, ty, tx, ty)
        xy = np.empty(shape + (2,))
        xy[..., 0] = x.reshape(shape)
        xy[..., 1] = y.reshape(shape)
        return xy, ok.reshape(shape)

    def _project_xyz(self, X, Y, Z, dist, jacobian):
        valid = Z > 0
        all_valid = bool(valid.all())
        # Points off the domain are computed at Z = 1 and overwritten with NaN afterwards, so
        # no division warning escapes and the rule is applied in one place.
        inv_z = 1.0 / (Z if all_valid else np.where(valid, Z, 1.0))
        x = X * inv_z
        y = Y * inv_z
        out = self._distort_xy(x, y, dist, jacobian)
        mx, my = out[0], out[1]
        if self._distort_can_fail:
            valid = valid & np.isfinite(mx)
            all_valid = bool(valid.all())
        if not jacobian:
            return mx, my, valid, all_valid
        j00, j01, j10, j11 = out[2]
        # d(x, y)/d(X, Y, Z) = [[1/Z, 0, -x/Z], [0, 1/Z, -y/Z]]
        a00 = j00 * inv_z
        a01 = j01 * inv_z
        a10 = j10 * inv_z
        a11 = j11 * inv_z
        a02 = -(a00 * x + a01 * y)
        a12 = -(a10 * x + a11 * y)
        return mx, my, valid, all_valid, (a00, a01, a02, a10, a11, a12), out[3]

    def unproject(self, m, dist):
        xy, ok = self.undistort(m, dist)
        rays = np.empty(xy.shape[:-1] + (3,))
        rays[..., :2] = xy
        rays[..., 2] = 1.0
        rays /= np.linalg.norm(rays, axis=-1, keepdims=True)
        rays[~ok] = np.nan
        return rays, ok


def _trailing(a: np.ndarray, shape: tuple[int, ...]) -> np.ndarray:
    """View a component-major ``(r, c, n)`` array as ``shape + (r, c)`` (no copy)."""
    a = a.reshape(a.shape[:2] + shape)
    return np.moveaxis(a, (0, 1), (-2, -1))


def register(cls: type[Model]) -> type[Model]:
    """Class decorator: add a model to the registry under ``cls.name``."""
    if not cls.name or cls.name in _REGISTRY:
        raise RuntimeError(f"lens model name {cls.name!r} is empty or already registered")
    _REGISTRY[cls.name] = cls()
    return cls


def register_configured(family: str, factory: Callable[[str], Model]) -> None:
    """Register a configured family: ``get("family:key=value:...")`` calls ``factory(name)``
    (with the whole lowercase name), which parses the configuration and returns the model.
    A family registers its default configuration with :func:`register` too, so that
    :func:`names` lists it and the contract test runs over it."""
    if not family or ":" in family or family in _CONFIGURED:
        raise RuntimeError(f"configured family name {family!r} is empty, has ':' or is taken")
    _CONFIGURED[family] = factory


def names() -> tuple[str, ...]:
    """Names of all registered lens models, in registration order."""
    return tuple(_REGISTRY)


def get(name: str | Model) -> Model:
    """Return the registered model called ``name`` (a model instance passes through).

    Raises
    ------
    InputError
        If no model has that name; the message lists the valid names. A configured name
        (``splined:order=3:nx=16:ny=12:fov=120``) goes to its family's parser, whose error for
        a malformed configuration lists the valid keys.
    """
    if isinstance(name, Model):
        return name
    key = str(name).lower()
    if key in _REGISTRY:
        return _REGISTRY[key]
    family = key.partition(":")[0]
    if family in _CONFIGURED:
        return _CONFIGURED[family](key)
    configured = "".join(f", {f}:KEY=VALUE:..." for f in _CONFIGURED)
    raise InputError(
        f"unknown lens model {name!r}; valid models are: {', '.join(_REGISTRY)}{configured}"
    )
