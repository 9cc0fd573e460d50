"""Nonlinear least squares for calibration: block-sparse Levenberg-Marquardt with a Schur
complement over per-view poses, robust losses, and the marginal covariance of the intrinsics."""

from camcal.optimize.covariance import (
    MarginalCovariance,
    marginal_covariance,
    undetermined_combinations,
)
from camcal.optimize.lm import LMResult, retract_poses, solve
from camcal.optimize.normal import NormalEquations, normal_equations, schur_reduce
from camcal.optimize.problem import LeastSquaresProblem
from camcal.optimize.reprojection import ReprojectionProblem
from camcal.optimize.robust import Cauchy, Huber, Loss, get_loss

__all__ = [
    "Cauchy",
    "Huber",
    "LMResult",
    "LeastSquaresProblem",
    "Loss",
    "MarginalCovariance",
    "NormalEquations",
    "ReprojectionProblem",
    "get_loss",
    "marginal_covariance",
    "normal_equations",
    "retract_poses",
    "schur_reduce",
    "solve",
    "undetermined_combinations",
]
