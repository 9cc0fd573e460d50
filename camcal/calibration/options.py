"""What a calibration is asked to do: :class:`CalibrationOptions` (the whole run) and
:class:`CameraSpec` (one camera), frozen and checked once, before any input is read.

``calibrate`` and ``calibrate_rig`` take the same options as keyword arguments (the convenience
users call) or as one object (``options=``), which is what the pipeline's stages receive instead
of long argument lists.
"""

from __future__ import annotations

import numbers
from dataclasses import replace

from camcal._dataclass import dataclass
from camcal.camera import Camera
from camcal.errors import InputError
from camcal.models.base import Model

__all__ = ["CalibrationOptions", "CameraSpec", "AUTO"]

#: The model name that asks for the model to be chosen from the data.
AUTO = "auto"


@dataclass(frozen=True)
class CalibrationOptions:
    """Options of one calibration (any number of cameras).

    Attributes
    ----------
    robust : None, "huber", "cauchy", (name, scale_px) or Loss
        Robust loss by IRLS; a name alone takes twice the MAD noise of a first least-squares fit
        as its scale.
    reject : bool
        Run the outlier stage (:mod:`camcal.calibration.outliers`).
    outlier_threshold : float
        In robust sigmas of the residual norm.
    stages : bool
        Refine stage by stage (a first stage with the model's ``start_free`` coefficients).
    max_iterations : int
        Per stage.
    cross_validate : bool
        Also calibrate two halves of the views and compare them against their predicted
        uncertainty, per camera (:mod:`camcal.calibration.selection`).
    jackknife : bool
        Also the leave-one-frame-out jackknife sigma of every camera's intrinsics.
    profile : bool
        Also the profile-likelihood +-2 sigma intervals of every camera's free intrinsics
        (least squares only).
    board_warp : bool
        Also estimate the board's flex (mrcal's two-parameter ``calobject_warp``,
        :mod:`camcal.calibration.warp`), freed in the last refinement stages.
    advise : bool
        Where the residuals show model error, fit the family's next richer model and the
        board's flex before the warning proposes either, and say what each gave
        (:mod:`camcal.calibration.advice`); False proposes the next richer model untried.
    blas_threads : int or None
        Threads the BLAS may use inside the calibration. The dense algebra here is on small
        matrices, where a second BLAS thread costs more in synchronisation than it gains (and
        on a loaded machine far more); None leaves the caller's setting alone.
    """

    robust: object = None
    reject: bool = True
    outlier_threshold: float = 5.5
    stages: bool = True
    max_iterations: int = 100
    cross_validate: bool = False
    jackknife: bool = False
    profile: bool = False
    board_warp: bool = False
    advise: bool = True
    blas_threads: int | None = 1

    def __post_init__(self):
        if self.profile and self.robust is not None:
            raise InputError("profile=True needs the least-squares fit (robust=None): the "
                             "profile of a Huber or Cauchy cost is not a likelihood; quote "
                             "std_views for a robust fit")
        try:
            ok = float(self.outlier_threshold) > 0
        except (TypeError, ValueError):
            ok = False
        if not ok:
            raise InputError(f"outlier_threshold must be a positive number of robust sigmas, "
                             f"got {self.outlier_threshold!r}")
        if not (isinstance(self.max_iterations, numbers.Integral) and self.max_iterations >= 1):
            raise InputError(f"max_iterations must be a positive integer, got "
                             f"{self.max_iterations!r}")
        if self.blas_threads is not None and not (
                isinstance(self.blas_threads, numbers.Integral) and self.blas_threads >= 1):
            raise InputError(f"blas_threads must be a positive integer or None, got "
                             f"{self.blas_threads!r}")

    def but(self, **changes) -> CalibrationOptions:
        """A copy with ``changes`` (checked again)."""
        return replace(self, **changes)


@dataclass(frozen=True)
class CameraSpec:
    """One camera of a calibration.

    Attributes
    ----------
    name : str
    model : str or Model
        A registered model name, a Model, or ``"auto"`` (chosen by held-out error).
    fix : tuple of str
        Parameters and groups held at their initial values (``resolve_fix``).
    initial_camera : Camera or None
        Start from these intrinsics instead of the closed form.
    known : bool
        The intrinsics are known: every one is held at ``initial_camera``'s values.
    """

    name: str
    model: str | Model = "opencv5"
    fix: tuple = ("skew",)
    initial_camera: Camera | None = None
    known: bool = False

    def __post_init__(self):
        fix = self.fix
        object.__setattr__(self, "fix", (fix,) if isinstance(fix, str) else tuple(fix or ()))
        if self.initial_camera is not None and not isinstance(self.initial_camera, Camera):
            raise InputError(f"the initial camera of {self.name!r} must be a Camera, got "
                             f"{type(self.initial_camera).__name__}")
        if self.auto and self.initial_camera is not None:
            raise InputError("model='auto' chooses the model; initial_camera fixes one - give "
                             "one or the other")

    @property
    def auto(self) -> bool:
        return isinstance(self.model, str) and self.model.lower() == AUTO

    @property
    def held(self) -> tuple:
        """``fix`` as the stages use it: every intrinsic for a known camera."""
        return ("intrinsics",) if self.known else self.fix
