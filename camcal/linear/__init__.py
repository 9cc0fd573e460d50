"""Closed-form estimators that seed the optimiser."""

from camcal.linear.dlt import compose_projection, decompose_projection, dlt
from camcal.linear.homography import homography
from camcal.linear.pose import pose_from_homography
from camcal.linear.zhang import zhang_distortion, zhang_intrinsics

__all__ = [
    "compose_projection",
    "decompose_projection",
    "dlt",
    "homography",
    "pose_from_homography",
    "zhang_distortion",
    "zhang_intrinsics",
]
