"""Synthetic scenes and rendered images with exact ground truth."""

from camcal.synth.scene import in_image, observe, random_poses

__all__ = ["in_image", "observe", "random_poses"]
