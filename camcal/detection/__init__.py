"""Target detection: the only package (with synth) that imports cv2 for images.

``camcal.detect(images, target)`` finds a target in each image (see
:func:`camcal.detection.pipeline.detect`); :func:`save_corners` / :func:`load_corners` keep the
result in a versioned text file; :func:`check_board_size` tells whether the images show a
larger chessboard than the spec, and which size fits.
"""

from camcal.detection.board_size import BoardSizeCheck, check_board_size
from camcal.detection.corners_file import FORMAT_VERSION, load_corners, save_corners
from camcal.detection.detection import Detection
from camcal.detection.finders import FinderOptions
from camcal.detection.pipeline import detect, detect_one

__all__ = [
    "FORMAT_VERSION",
    "BoardSizeCheck",
    "check_board_size",
    "Detection",
    "FinderOptions",
    "detect",
    "detect_one",
    "load_corners",
    "save_corners",
]
