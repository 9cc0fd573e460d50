"""Closed-form estimators that seed the optimiser."""

from camcal.linear.dlt import compose_projection, decompose_projection, dlt
from camcal.linear.homography import homography
from camcal.linear.pose import pose_from_homography
from camcal.linear.tsai import TsaiSensor, tsai, tsai_parameters
from camcal.linear.zhang import zhang_distortion, zhang_intrinsics

__all__ = [
    "TsaiSensor",
    "compose_projection",
    "decompose_projection",
    "dlt",
    "homography",
    "pose_from_homography",
    "tsai",
    "tsai_parameters",
    "zhang_distortion",
    "zhang_intrinsics",
]
