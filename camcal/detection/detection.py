"""The result of detecting a target in one image."""

from __future__ import annotations

from dataclasses import field

import numpy as np

from camcal._dataclass import dataclass

__all__ = ["Detection"]


@dataclass(eq=False)
class Detection:
    """A target found (or not) in one image.

    Attributes
    ----------
    source : str or int
        The image path, its index when images were given as arrays, or the frame's address
        ``"capture.mp4#123"`` for a frame of a video (:mod:`camcal.frames.address`).
    image_size : (width, height) or None
        None when the image could not be read.
    ids : (n,) int array
        Point ids on the target (``Target.ids``); empty when not found.
    pixels : (n, 2) array
        Sub-pixel image positions (OpenCV convention: ``(0, 0)`` is the centre of the top-left
        pixel), in the order of ``ids``.
    object_points : (n, 3) array
        Board-frame points of ``ids``.
    ok : bool
        True when the target was found.
    reason : str
        Why ``ok`` is False (empty when found).
    target : str
        Spec string of the target looked for.
    sharpness : float
        Median over the found points of the steepest grey-level slope divided by the local
        contrast, per pixel: about ``0.4 / sigma`` for a Gaussian blur of ``sigma`` pixels and
        at most 0.5 for a perfectly sharp edge. NaN when not found. Low values (< 0.1) mean
        motion or focus blur.
    ambiguous : bool
        The target looks the same after an in-plane rotation (see
        ``Target.orientation_unique``), so the ids may be rotated between views; calibrating
        from such detections needs care (one view per image is fine, multi-camera is not).
    seconds : float
        Time spent on this image.
    warnings : tuple of str
        What the user should know about a found target: corners dropped (with the reason),
        a board larger than the spec (see ``continues``).
    continues : tuple of str
        Chessboards: sides of the board frame (``"-x"``, ``"+x"``, ``"-y"``, ``"+y"``) beyond
        which the chessboard pattern goes on past the detected corners, i.e. the printed
        board is larger than the spec (empty when it is not, or it could not be seen).
    frame : int or None
        The frame number in its video (presentation order, from 0) when the image is a frame
        of a video; None for an image.
    """

    source: str | int
    image_size: tuple[int, int] | None
    ids: np.ndarray = field(default_factory=lambda: np.zeros(0, dtype=np.int64))
    pixels: np.ndarray = field(default_factory=lambda: np.zeros((0, 2)))
    object_points: np.ndarray = field(default_factory=lambda: np.zeros((0, 3)))
    ok: bool = False
    reason: str = ""
    target: str = ""
    sharpness: float = float("nan")
    ambiguous: bool = False
    seconds: float = 0.0
    warnings: tuple = ()
    continues: tuple = ()
    frame: int | None = None

    @property
    def n(self) -> int:
        """Number of points found."""
        return int(self.ids.size)

    @property
    def larger_than_spec(self) -> bool:
        """The chessboard pattern continues beyond the detected corners."""
        return bool(self.continues)

    def __repr__(self) -> str:
        state = f"{self.n} points" if self.ok else f"not found: {self.reason}"
        return f"Detection({self.source!r}, {state})"
