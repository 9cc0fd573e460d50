"""The result of a calibration: one type for any number of cameras.

:class:`RigResult` is what the pipeline returns (a single camera is a rig of one); each camera's
part of it is a :class:`CameraResult`. :class:`CalibrationResult`, what :func:`camcal.calibrate`
returns, is the single-camera view of a :class:`RigResult`: it holds no data and no logic of its
own, only the names a single-camera user expects. Results serialise themselves
(:meth:`RigResult.to_dict`, :meth:`RigResult.from_dict`), so a report can be written from a
saved result without calibrating again.
"""

from __future__ import annotations

from dataclasses import field

import numpy as np

from camcal._dataclass import dataclass
from camcal.calibration.projection import ProjectionModel
from camcal.calibration.views import Outlier, Views
from camcal.camera import Camera
from camcal.errors import FormatError
from camcal.geometry.pose import Pose
from camcal.rig import Rig

__all__ = ["CalibrationResult", "CameraResult", "RigResult", "Stage", "RESULT_FORMAT"]

_CONVERGED = ("gradient", "cost", "step")
#: ``format`` and ``format_version`` of :meth:`RigResult.to_dict`.
RESULT_FORMAT = ("camcal-result", 1)


@dataclass
class Stage:
    """One refinement stage: which parameters were free and how the solver ended."""

    name: str
    free: tuple[str, ...]
    status: str
    iterations: int
    rms: float


@dataclass(eq=False)  # arrays: no field-wise ==
class CameraResult:
    """One camera's part of a calibration.

    Attributes
    ----------
    name : str
    camera : Camera
    rms : float
        Over the camera's used corners, pixels (OpenCV's definition).
    per_view_rms : (F,) array
        Per input frame (view) over its used corners; NaN where the view was dropped or not
        seen.
    residuals : list of (n_f, 2) arrays or None
        Projected minus observed pixels of every corner of every frame the camera saw (rejected
        corners included); NaN in dropped views; None where the camera did not see the board.
    outliers : list of Outlier
        Rejected corners and dropped views (``view`` is the frame number), each with the reason.
    covariance, covariance_views : (K, K) arrays
        Classical and view-robust covariance of the free intrinsics ``covariance_names``.
    covariance_names : tuple of str
    std, std_views : dict
        One sigma of each free intrinsic from them.
    fixed : tuple of str
    model_error : list of str
        This camera's model-error evidence.
    rms_all : float
        RMS over every corner of the kept views, rejected ones included.
    rejected_regions : str
        Where in the image the rejected corners lie.
    validity : dict or None
        Where the fitted distortion is monotonic and invertible, when that does not cover the
        image (:meth:`camcal.validity.ValidRegion.to_dict`).
    initial_params : (P,) array or None
        The closed-form start.
    projection : ProjectionModel
        What the projection uncertainty propagates.
    views : Views or None
        The validated input, one entry per frame (None where not seen).
    extrinsics_std, extrinsics_std_views : dict
        Cameras after the first: one sigma of ``cam_from_rig`` relative to camera 0 (``rx, ry,
        rz`` in degrees, ``tx, ty, tz`` in the target's unit).
    cross_validation : dict or None
        With ``cross_validate=True``: :meth:`~camcal.calibration.selection.CrossValidation.
        to_dict`.
    model_ranking : list of dict or None
        With ``model="auto"``: every candidate's held-out RMS.
    std_jackknife : dict
        With ``jackknife=True``.
    profile_interval, profile_interval_views : dict
        With ``profile=True``: name -> ``(low, high)`` at +-2 sigma.
    """

    name: str
    camera: Camera
    rms: float
    per_view_rms: np.ndarray
    residuals: list
    outliers: list
    covariance: np.ndarray
    covariance_names: tuple
    std: dict
    covariance_views: np.ndarray
    std_views: dict
    fixed: tuple
    model_error: list = field(default_factory=list)
    rms_all: float = float("nan")
    rejected_regions: str = "none"
    validity: dict | None = None
    initial_params: np.ndarray | None = None
    projection: ProjectionModel | None = field(default=None, repr=False)
    views: Views | None = field(default=None, repr=False)
    extrinsics_std: dict = field(default_factory=dict)
    extrinsics_std_views: dict = field(default_factory=dict)
    cross_validation: dict | None = None
    model_ranking: list | None = None
    std_jackknife: dict = field(default_factory=dict)
    profile_interval: dict = field(default_factory=dict)
    profile_interval_views: dict = field(default_factory=dict)


@dataclass(eq=False)  # arrays: no field-wise ==
class RigResult:
    """The outcome of :func:`camcal.calibrate_rig` (and, viewed by :class:`CalibrationResult`,
    of :func:`camcal.calibrate`).

    Attributes
    ----------
    rig : Rig
        The cameras and their poses ``cam_from_rig``; the first camera is the rig frame.
    rig_from_board : list of Pose or None
        One pose per input frame; None where no camera's view of it was used.
    rms : float
        Over every used corner of every camera, pixels (OpenCV's definition).
    per_frame_rms : (F, C) array
        RMS per input frame and camera (columns in camera order); NaN where unused.
    covariance, covariance_views : (K, K) arrays
        Classical and view-robust covariance of every free parameter, in the order
        ``covariance_names``: each camera's free intrinsics (``"left.fx"``), then per camera
        ``c > 0`` its rotation (``"right.rx"`` ... radians, a left perturbation of
        ``cam_from_rig``) and translation (``"right.tx"`` ..., the target's unit).
    covariance_names : tuple of str
    sigma : float
        Estimated noise per pixel coordinate.
    dof : int
    status, message : str
        How the final solver run ended.
    iterations : int
        Solver iterations over all stages.
    cost : float
        Final ``0.5 * sum rho(|r|^2)``.
    stages : list of Stage
    warnings : list of str
        Everything that was also issued as a Python warning.
    model_error : list of str
    camera_results : dict name -> CameraResult
        Each camera's part, in the rig's order.
    fallbacks : list of str
        Where a statistic fell back to a weaker computation (also in ``warnings``).
    board_warp : (warp_x, warp_y) or None
        With ``board_warp=True``: the board's flex, mrcal's ``calobject_warp`` (how far the
        middle of the board stands out of the plane of its edges along x and y, target units;
        :mod:`camcal.calibration.warp`). ``board_warp_std`` and ``board_warp_std_views`` hold
        its classical and view-robust one sigma (``warp_x``, ``warp_y``).
    regularization_share : float or None
        For a model with regularisation terms (a splined one, mrcal's): their share of the
        final cost (mrcal aims at about 1 %); None without such terms.
    """

    rig: Rig
    rig_from_board: list
    rms: float
    per_frame_rms: np.ndarray
    covariance: np.ndarray
    covariance_names: tuple
    covariance_views: np.ndarray
    sigma: float
    dof: int
    status: str
    message: str
    iterations: int
    cost: float
    camera_results: dict
    stages: list = field(default_factory=list)
    warnings: list = field(default_factory=list)
    model_error: list = field(default_factory=list)
    fallbacks: list = field(default_factory=list)
    board_warp: tuple | None = None
    board_warp_std: dict = field(default_factory=dict)
    board_warp_std_views: dict = field(default_factory=dict)
    regularization_share: float | None = None

    # --- per-camera views, keyed by camera name ---------------------------------------------
    @property
    def cameras(self) -> dict[str, Camera]:
        return self.rig.cameras

    @property
    def cam_from_rig(self) -> dict[str, Pose]:
        return self.rig.cam_from_rig

    @property
    def success(self) -> bool:
        return self.status in _CONVERGED

    def _each(self, attr: str) -> dict:
        return {n: getattr(cr, attr) for n, cr in self.camera_results.items()}

    @property
    def per_camera_rms(self) -> dict:
        return self._each("rms")

    @property
    def residuals(self) -> dict:
        return self._each("residuals")

    @property
    def outliers(self) -> dict:
        return self._each("outliers")

    @property
    def fixed(self) -> dict:
        return self._each("fixed")

    @property
    def projection(self) -> dict:
        return self._each("projection")

    @property
    def std(self) -> dict:
        """name -> one sigma of every free intrinsic and, for cameras after the first, of the
        pose relative to camera 0 (``rx, ry, rz`` degrees, ``tx, ty, tz`` target units)."""
        return {n: {**cr.std, **cr.extrinsics_std} for n, cr in self.camera_results.items()}

    @property
    def std_views(self) -> dict:
        """As :attr:`std`, from the view-robust covariance."""
        return {n: {**cr.std_views, **cr.extrinsics_std_views}
                for n, cr in self.camera_results.items()}

    def projection_uncertainty(self, pixels, distance=None, camera: str | None = None,
                               which: str = "classical"):
        """As :meth:`CalibrationResult.projection_uncertainty` for one camera of the rig
        (default: the first); ``distance`` along the ray from that camera."""
        name = self.rig.names[0] if camera is None else self.rig._name(camera)
        return self.camera_results[name].projection.sigma_of(pixels, distance, which)

    def report(self, path, **kw):
        """Write the HTML calibration report (:func:`camcal.report.write_report`); returns its
        path."""
        from camcal.report.html import write_report

        return write_report(self, path, **kw)

    def to_dict(self) -> dict:
        """Everything in the result as JSON types (NaN as None), for :meth:`from_dict`."""
        from camcal.calibration import serial

        return serial.rig_result_to_dict(self)

    @classmethod
    def from_dict(cls, d: dict) -> RigResult:
        """The result :meth:`to_dict` wrote.

        Raises
        ------
        FormatError
            Not a camcal result, a newer format, or a malformed field (the message names it).
        """
        from camcal.calibration import serial

        if not isinstance(d, dict) or d.get("format") != RESULT_FORMAT[0]:
            raise FormatError("not a camcal result: expected a mapping with format "
                              f"{RESULT_FORMAT[0]!r} (written by RigResult.to_dict)")
        return serial.rig_result_from_dict(d, cls, CameraResult, Stage)

    def __str__(self) -> str:
        names = self.rig.names
        n_frames = sum(p is not None for p in self.rig_from_board)
        lines = [
            f"camcal rig calibration: {len(names)} cameras, {n_frames} of "
            f"{len(self.rig_from_board)} frames used; rms {self.rms:.4f} px, sigma "
            f"{self.sigma:.4f} px (dof {self.dof}); {self.message} ({self.iterations} iterations)"
        ]
        std = self.std
        for n in names:
            lines += _camera_lines(self, n, std.get(n, {}))
        lines += _warp_lines(self.board_warp, self.board_warp_std)
        if self.regularization_share is not None:
            lines.append(f"  regularisation: {self.regularization_share:.2%} of the cost")
        for w in self.warnings:
            lines.append(f"  warning: {w}")
        return "\n".join(lines)


def _camera_lines(res: RigResult, n: str, std: dict) -> list[str]:
    names = res.rig.names
    cam = res.rig.camera(n)
    lines = [f"  camera {n} ({cam.model}, rms {res.per_camera_rms[n]:.4f} px)"]
    width = max(len(p) for p in cam.param_names)
    for p, v in zip(cam.param_names, cam.params, strict=True):
        tail = f"+- {std[p]:.2g}" if p in std else "(fixed)"
        lines.append(f"    {p:<{width}} = {v: .6g} {tail}")
    if n != names[0]:
        pose = res.rig.pose(names[0], n)
        rv = np.degrees(pose.rvec)
        sr = [std.get(k) for k in ("rx", "ry", "rz")]
        st = [std.get(k) for k in ("tx", "ty", "tz")]

        def fmt(v, s):
            return f"{v: .5g}" + ("" if s is None else f" +- {s:.2g}")

        lines.append(f"    {n}_from_{names[0]}: rotation (deg) "
                     + ", ".join(fmt(a, b) for a, b in zip(rv, sr, strict=True))
                     + "; translation " + ", ".join(fmt(a, b) for a, b in
                                                    zip(pose.t, st, strict=True))
                     + f"; baseline {res.rig.baseline(names[0], n):.6g}")
    return lines


def _warp_lines(warp, std: dict) -> list[str]:
    if warp is None:
        return []
    return ["  board warp " + ", ".join(
        f"{n} = {v: .4g}" + (f" +- {std[n]:.2g}" if n in std else "")
        for n, v in zip(("warp_x", "warp_y"), warp, strict=True)) + " (target units)"]


def _of_camera(attr: str, doc: str) -> property:
    def get(self):
        return getattr(self._camera_result, attr)

    def set(self, value):
        setattr(self._camera_result, attr, value)

    return property(get, set, doc=doc)


def _of_rig(attr: str, doc: str) -> property:
    def get(self):
        return getattr(self.rig_result, attr)

    def set(self, value):
        setattr(self.rig_result, attr, value)

    return property(get, set, doc=doc)


class CalibrationResult:
    """The outcome of :func:`calibrate`: the single-camera view of a :class:`RigResult` of one
    camera (``rig_result``), under the names a single-camera user expects. Every attribute
    reads (and writes) the rig result's; see :class:`CameraResult` and :class:`RigResult`.

    Attributes
    ----------
    camera : Camera
    cam_from_board : list of Pose or None
        One pose per input view; None for a view that was dropped (see ``outliers``).
    rms : float
        ``sqrt(sum |r_i|^2 / n)`` over the ``n`` corners used, pixels: the RMS that
        ``cv2.calibrateCamera`` returns.
    per_view_rms : (V,) array
    residuals : list of (n_i, 2) arrays
    outliers : list of Outlier
    covariance, covariance_views : (K, K) arrays, over ``covariance_names``
    std, std_views : dict
    sigma : float
    dof : int
    fixed : tuple of str
    status, message : str
    iterations : int
    cost : float
    stages : list of Stage
    warnings : list of str
    initial_params, rms_all, rejected_regions, model_error, projection, validity, views,
    cross_validation, model_ranking, std_jackknife, profile_interval, profile_interval_views :
        As in :class:`CameraResult`.
    rig_result : RigResult
    """

    def __init__(self, rig_result: RigResult):
        self.rig_result = rig_result

    @property
    def _camera_result(self) -> CameraResult:
        return next(iter(self.rig_result.camera_results.values()))

    camera = _of_camera("camera", "The calibrated camera.")
    per_view_rms = _of_camera("per_view_rms", "(V,) RMS per view over its used corners.")
    residuals = _of_camera("residuals", "Projected minus observed pixels, per view.")
    outliers = _of_camera("outliers", "Rejected corners and dropped views.")
    covariance = _of_camera("covariance", "Covariance of the free intrinsics.")
    covariance_names = _of_camera("covariance_names", "Names of the covariance's rows.")
    std = _of_camera("std", "One sigma of each free intrinsic.")
    covariance_views = _of_camera("covariance_views", "View-robust covariance.")
    std_views = _of_camera("std_views", "View-robust one sigma.")
    fixed = _of_camera("fixed", "Parameters held fixed.")
    initial_params = _of_camera("initial_params", "The closed-form start.")
    rms_all = _of_camera("rms_all", "RMS over every corner of the kept views.")
    rejected_regions = _of_camera("rejected_regions", "Where rejected corners lie.")
    model_error = _of_camera("model_error", "The model-error evidence.")
    projection = _of_camera("projection", "What projection_uncertainty propagates.")
    validity = _of_camera("validity", "Where the fitted distortion is invertible.")
    views = _of_camera("views", "The validated input.")
    cross_validation = _of_camera("cross_validation", "The halves' verdict.")
    model_ranking = _of_camera("model_ranking", "Held-out RMS of each candidate model.")
    std_jackknife = _of_camera("std_jackknife", "Leave-one-view-out jackknife sigma.")
    profile_interval = _of_camera("profile_interval", "Profile-likelihood intervals.")
    profile_interval_views = _of_camera("profile_interval_views",
                                        "Profile intervals at the view-robust sigma.")
    cam_from_board = _of_rig("rig_from_board", "Board pose per view (None: dropped).")
    rms = _of_rig("rms", "RMS over the used corners, pixels.")
    sigma = _of_rig("sigma", "Noise per pixel coordinate.")
    dof = _of_rig("dof", "Degrees of freedom.")
    status = _of_rig("status", "How the final solver run ended.")
    message = _of_rig("message", "The solver's message.")
    iterations = _of_rig("iterations", "Solver iterations over all stages.")
    cost = _of_rig("cost", "Final cost.")
    stages = _of_rig("stages", "The refinement stages.")
    warnings = _of_rig("warnings", "Everything also issued as a warning.")
    fallbacks = _of_rig("fallbacks", "Statistics that fell back.")
    board_warp = _of_rig("board_warp", "The board's flex (warp_x, warp_y), or None.")
    board_warp_std = _of_rig("board_warp_std", "One sigma of the board's flex.")
    board_warp_std_views = _of_rig("board_warp_std_views", "View-robust sigma of the flex.")
    regularization_share = _of_rig("regularization_share",
                                   "The regularisation's share of the cost, or None.")

    @property
    def success(self) -> bool:
        return self.rig_result.success

    def replace(self, **changes) -> CalibrationResult:
        """A copy with the attributes ``changes`` (any of this class's names), as
        :func:`dataclasses.replace` makes for a dataclass; the original is unchanged."""
        from dataclasses import replace

        cr = replace(self._camera_result)
        rr = replace(self.rig_result, camera_results={cr.name: cr})
        out = CalibrationResult(rr)
        for k, v in changes.items():
            if not isinstance(getattr(CalibrationResult, k, None), property):
                raise AttributeError(f"CalibrationResult has no attribute {k!r}")
            setattr(out, k, v)
        return out

    def projection_uncertainty(self, pixels, distance=None, which: str = "classical"):
        """1-sigma of where the point seen at each pixel projects after recalibration.

        Parameters
        ----------
        pixels : (..., 2) array
        distance : float, optional
            Of the point along its ray, in the target's unit; None: at infinity.
        which : "classical" or "views"
            Propagate the classical or the view-robust covariance.

        Returns
        -------
        (..., 2) array
            The 1-sigma in the worst direction and the RMS over both axes, pixels (NaN where
            the pixel cannot be unprojected). See :mod:`camcal.calibration.projection`.
        """
        return self.projection.sigma_of(pixels, distance, which)

    def projection_covariance(self, pixels, distance=None, which: str = "classical"):
        """``(..., 2, 2)`` covariance behind :meth:`projection_uncertainty`, pixels^2."""
        return self.projection.covariance(pixels, distance, which)

    def uncertainty_map(self, distance=None, grid=(60, 40), which: str = "classical"):
        """``(pixels (ny, nx, 2), sigma (ny, nx, 2))`` of :meth:`projection_uncertainty` on a
        regular grid over the image (:func:`camcal.grid.image_grid`)."""
        from camcal.grid import image_grid

        px = image_grid(self.camera.image_size, grid)
        return px, self.projection_uncertainty(px, distance, which)

    def valid_region(self):
        """Where the fitted lens model is monotonic and invertible
        (:func:`camcal.validity.valid_region`)."""
        from camcal.validity import valid_region

        return valid_region(self.camera)

    def report(self, path, **kw):
        """Write the HTML calibration report (:func:`camcal.report.write_report`); returns its
        path."""
        from camcal.report.html import write_report

        return write_report(self, path, **kw)

    def to_dict(self) -> dict:
        """The rig result's :meth:`RigResult.to_dict`."""
        return self.rig_result.to_dict()

    @classmethod
    def from_dict(cls, d: dict) -> CalibrationResult:
        """The result :meth:`to_dict` wrote (a result of one camera).

        Raises
        ------
        FormatError
            Not a camcal result, or one of more than one camera.
        """
        rr = RigResult.from_dict(d)
        if len(rr.camera_results) != 1:
            raise FormatError(f"this result holds {len(rr.camera_results)} cameras; read it "
                              "with RigResult.from_dict")
        return cls(rr)

    def __repr__(self) -> str:
        return (f"CalibrationResult(model={self.camera.model!r}, rms={self.rms:.4g}, "
                f"views={len(self.cam_from_board)})")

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
        lines += _warp_lines(self.board_warp, self.board_warp_std)
        if self.regularization_share is not None:
            lines.append(f"  regularisation: {self.regularization_share:.2%} of the cost")
        for w in self.warnings:
            lines.append(f"  warning: {w}")
        return "\n".join(lines)


__all__ += ["Outlier"]
