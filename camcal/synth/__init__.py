"""Synthetic scenes and rendered images with exact ground truth."""

from camcal.synth.flare import flare_set
from camcal.synth.hard import HardSet, hard_set
from camcal.synth.render import Band, Rendering, pattern_labels, render
from camcal.synth.scene import board_points, in_image, observe, random_poses, wide_angle_views
from camcal.synth.video import VideoTruth, board_video, images_to_video, motion_kernel

__all__ = [
    "Band",
    "HardSet",
    "Rendering",
    "VideoTruth",
    "board_points",
    "board_video",
    "flare_set",
    "hard_set",
    "images_to_video",
    "in_image",
    "motion_kernel",
    "observe",
    "pattern_labels",
    "random_poses",
    "render",
    "wide_angle_views",
]
