"""Synthetic scenes and rendered images with exact ground truth."""

from camcal.synth.hard import HardSet, hard_set
from camcal.synth.render import Rendering, pattern_labels, render
from camcal.synth.scene import board_points, in_image, observe, random_poses, wide_angle_views

__all__ = [
    "HardSet",
    "Rendering",
    "board_points",
    "hard_set",
    "in_image",
    "observe",
    "pattern_labels",
    "random_poses",
    "render",
    "wide_angle_views",
]
