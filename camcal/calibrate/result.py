"""The result types of calibration: :class:`CalibrationResult` (one camera) and
:class:`RigResult` (a rig), and the refinement :class:`Stage` reports."""

from __future__ import annotations

from dataclasses import field

import numpy as np

from camcal._dataclass import dataclass
from camcal.camera import Camera
from camcal.geometry.pose import Pose
from camcal.rig import Rig

__all__ = ["CalibrationResult", "RigResult", "Stage"]

_CONVERGED = ("gradient", "cost", "step")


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
    covariance_views : (F, F) array
        View-robust covariance (cluster sandwich over views,
        :mod:`camcal.calibrate.uncertainty`) of the same parameters as ``covariance``.
    std_views : dict
        One sigma from ``covariance_views``: honest when residuals are correlated within views.
    rms_all : float
        RMS over every corner of the kept views, rejected ones included.
    rejected_regions : str
        Where in the image the rejected corners lie.
    model_error : list of str
        The model-error evidence (also issued as :class:`camcal.errors.ModelErrorWarning`).
    projection : ProjectionModel
        What :meth:`projection_uncertainty` propagates (:mod:`camcal.calibrate.projection`).
    cross_validation : dict or None
        With ``cross_validate=True``: the halves' ratio of difference to predicted uncertainty
        (:class:`camcal.calibrate.selection.CrossValidation`).
    model_ranking : list of dict or None
        With ``model="auto"``: every model's held-out RMS (:mod:`camcal.calibrate.selection`).
    validity : dict or None
        Where the fitted distortion is monotonic and invertible
        (:meth:`camcal.validity.ValidRegion.to_dict`), kept when that region does not cover the
        image (None: it does; :meth:`valid_region` computes it in any case).
    std_jackknife : dict
        With ``jackknife=True``: one sigma by the leave-one-view-out jackknife.
    profile_interval, profile_interval_views : dict
        With ``profile=True``: parameter name -> ``(low, high)``, the profile-likelihood
        +-2 sigma interval (classical, and scaled to the view-robust sigma); asymmetric where
        the cost is not quadratic; a bound is NaN where the data do not bound the parameter
        (:mod:`camcal.calibrate.profile`).
    views : Views
        The validated input (for the report's residual sections).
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
    covariance_views: np.ndarray | None = None
    std_views: dict = field(default_factory=dict)
    rms_all: float = float("nan")
    rejected_regions: str = "none"
    model_error: list = field(default_factory=list)
    projection: object = field(default=None, repr=False)
    cross_validation: dict | None = None
    model_ranking: list | None = None
    validity: dict | None = None
    std_jackknife: dict = field(default_factory=dict)
    profile_interval: dict = field(default_factory=dict)
    profile_interval_views: dict = field(default_factory=dict)
    views: object = field(default=None, repr=False)

    @property
    def success(self) -> bool:
        return self.status in _CONVERGED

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
            the pixel cannot be unprojected). See :mod:`camcal.calibrate.projection`.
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
        """Write the HTML calibration report (:func:`camcal.report.html.write_report`);
        returns its path."""
        from camcal.report.html import write_report

        return write_report(self, path, **kw)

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


@dataclass
class RigResult:
    """The outcome of :func:`camcal.calibrate_rig`.

    Attributes
    ----------
    rig : Rig
        The cameras and their poses ``cam_from_rig``; the first camera is the rig frame.
    cameras : dict name -> Camera
    cam_from_rig : dict name -> Pose
    rig_from_board : list of Pose or None
        One pose per input frame; None where no camera's view of it was used.
    rms : float
        Over every used corner of every camera, pixels (OpenCV's definition).
    per_camera_rms : dict name -> float
    per_frame_rms : (F, C) array
        RMS per input frame and camera (columns in camera order); NaN where unused.
    residuals : dict name -> list of (n_i, 2) arrays or None
        Projected minus observed pixels per camera and frame (rejected corners included);
        None where the camera did not see the board (or the view was dropped).
    outliers : dict name -> list of Outlier
        Rejected corners and dropped views per camera (``view`` is the frame number).
    covariance : (F, F) array
        Covariance of the free parameters, in the order ``covariance_names``: each camera's
        free intrinsics (``"left.fx"``), then per camera ``c > 0`` its rotation (``"right.rx"``
        ... radians, a left perturbation of ``cam_from_rig``) and translation (``"right.tx"``
        ..., the target's unit).
    covariance_names : tuple of str
    std : dict name -> dict
        One sigma of every free intrinsic per camera and, for cameras after the first, of the
        pose relative to camera 0: ``rx, ry, rz`` in degrees and ``tx, ty, tz`` in the
        target's unit.
    sigma : float
        Estimated noise per pixel coordinate.
    dof : int
    fixed : dict name -> tuple of str
    status, message : str
    iterations : int
    cost : float
    stages : list of Stage
    warnings : list of str
    covariance_views : (F, F) array
        View-robust covariance (cluster sandwich over frames) of ``covariance_names``.
    std_views : dict name -> dict
        One sigma from ``covariance_views``, laid out as ``std``.
    model_error : list of str
    """

    rig: Rig
    rig_from_board: list
    rms: float
    per_camera_rms: dict
    per_frame_rms: np.ndarray
    residuals: dict
    outliers: dict
    covariance: np.ndarray
    covariance_names: tuple
    std: dict
    sigma: float
    dof: int
    fixed: dict
    status: str
    message: str
    iterations: int
    cost: float
    stages: list = field(default_factory=list)
    warnings: list = field(default_factory=list)
    covariance_views: np.ndarray | None = None
    std_views: dict = field(default_factory=dict)
    model_error: list = field(default_factory=list)
    projection: dict = field(default_factory=dict, repr=False)

    def projection_uncertainty(self, pixels, distance=None, camera: str | None = None,
                               which: str = "classical"):
        """As :meth:`CalibrationResult.projection_uncertainty` for one camera of the rig
        (default: the first); ``distance`` along the ray from that camera."""
        name = self.rig.names[0] if camera is None else self.rig._name(camera)
        return self.projection[name].sigma_of(pixels, distance, which)

    @property
    def cameras(self) -> dict[str, Camera]:
        return self.rig.cameras

    @property
    def cam_from_rig(self) -> dict[str, Pose]:
        return self.rig.cam_from_rig

    @property
    def success(self) -> bool:
        return self.status in _CONVERGED

    def report(self, path, **kw):
        """Write the HTML calibration report (:func:`camcal.report.html.write_report`);
        returns its path."""
        from camcal.report.html import write_report

        return write_report(self, path, **kw)

    def __str__(self) -> str:
        names = self.rig.names
        n_frames = sum(p is not None for p in self.rig_from_board)
        lines = [
            f"camcal rig calibration: {len(names)} cameras, {n_frames} of "
            f"{len(self.rig_from_board)} frames used; rms {self.rms:.4f} px, sigma "
            f"{self.sigma:.4f} px (dof {self.dof}); {self.message} ({self.iterations} iterations)"
        ]
        for n in names:
            cam = self.rig.camera(n)
            std = self.std.get(n, {})
            lines.append(f"  camera {n} ({cam.model}, rms {self.per_camera_rms[n]:.4f} px)")
            width = max(len(p) for p in cam.param_names)
            for p, v in zip(cam.param_names, cam.params, strict=True):
                tail = f"+- {std[p]:.2g}" if p in std else "(fixed)"
                lines.append(f"    {p:<{width}} = {v: .6g} {tail}")
            if n != names[0]:
                pose = self.rig.pose(names[0], n)
                rv = np.degrees(pose.rvec)
                sr = [std.get(k) for k in ("rx", "ry", "rz")]
                st = [std.get(k) for k in ("tx", "ty", "tz")]
                fmt = lambda v, s: f"{v: .5g}" + ("" if s is None else f" +- {s:.2g}")  # noqa: E731
                lines.append(f"    {n}_from_{names[0]}: rotation (deg) "
                             + ", ".join(fmt(a, b) for a, b in zip(rv, sr, strict=True))
                             + "; translation " + ", ".join(fmt(a, b) for a, b in
                                                            zip(pose.t, st, strict=True))
                             + f"; baseline {self.rig.baseline(names[0], n):.6g}")
        for w in self.warnings:
            lines.append(f"  warning: {w}")
        return "\n".join(lines)
