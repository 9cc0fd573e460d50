"""Rotations and rigid transforms."""

from camcal.geometry import so3
from camcal.geometry.pose import Pose

__all__ = ["Pose", "so3"]
