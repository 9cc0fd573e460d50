"""Synthetic scenes and rendered images with exact ground truth."""

from camcal.synth.render import Rendering, pattern_labels, render
from camcal.synth.scene import in_image, observe, random_poses

__all__ = ["Rendering", "in_image", "observe", "pattern_labels", "random_poses", "render"]
