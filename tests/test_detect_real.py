"""camcal.detect on OpenCV's real left/right chessboard images (skips without the dataset)."""


import numpy as np
import pytest
from _shared_data import DATASETS

import camcal
from camcal.targets import parse

DATA = DATASETS / "opencv_stereo_left_right"
IMAGES = sorted((DATA / "images").glob("*.jpg")) if DATA.is_dir() else []

pytestmark = pytest.mark.skipif(len(IMAGES) != 26, reason=f"dataset not found at {DATA}")


@pytest.fixture(scope="module")
def detections():
    return camcal.detect([str(p) for p in IMAGES], "chessboard:9x6:0.03", workers=2)


def _opencv_reference(path):
    """OpenCV's own detector + cornerSubPix with the parameters of its calibration sample."""
    import cv2

    g = cv2.imread(str(path), cv2.IMREAD_GRAYSCALE)
    ok, c = cv2.findChessboardCorners(
        g, (9, 6), cv2.CALIB_CB_ADAPTIVE_THRESH | cv2.CALIB_CB_NORMALIZE_IMAGE
    )
    assert ok, path
    c = cv2.cornerSubPix(g, c, (11, 11), (-1, -1),
                         (cv2.TERM_CRITERIA_EPS + cv2.TERM_CRITERIA_COUNT, 30, 0.01))
    return c.reshape(-1, 2)


def test_all_26_images_are_detected(detections):
    assert len(detections) == 26
    assert all(d.ok for d in detections), [(d.source, d.reason) for d in detections if not d.ok]
    t = parse("chessboard:9x6:0.03")
    for d in detections:
        assert d.image_size == (640, 480) and d.n == 54 and not d.ambiguous
        np.testing.assert_array_equal(d.object_points, t.object_points)


def _local_square_px(pixels):
    """Per corner: the shortest image distance to a grid neighbour (one square), pixels."""
    P = pixels.reshape(6, 9, 2)
    d = np.full((6, 9), np.inf)
    dx = np.linalg.norm(np.diff(P, axis=1), axis=-1)
    dy = np.linalg.norm(np.diff(P, axis=0), axis=-1)
    d[:, :-1] = np.minimum(d[:, :-1], dx)
    d[:, 1:] = np.minimum(d[:, 1:], dx)
    d[:-1] = np.minimum(d[:-1], dy)
    d[1:] = np.minimum(d[1:], dy)
    return d.ravel()


def test_corners_agree_with_opencv_to_a_tenth_of_a_pixel(detections):
    """Where OpenCV's 23x23 cornerSubPix window fits inside the squares around a corner
    (square >= 3 x 11 px), camcal agrees with it to 0.1 px. On the most foreshortened
    corners that window reaches the neighbouring corners and the board edge and OpenCV slides
    off by up to 6 px (left02.jpg corner 45); camcal shrinks its window there instead."""
    fits, rest = [], []
    for path, d in zip(IMAGES, detections, strict=True):
        ref = _opencv_reference(path)
        e = np.linalg.norm(d.pixels - ref, axis=1)  # same ordering as OpenCV on this set
        ok = _local_square_px(d.pixels) >= 3 * 11
        fits.append(e[ok])
        rest.append(e[~ok])
    fits, rest = np.concatenate(fits), np.concatenate(rest)
    assert fits.size > 0.5 * 26 * 54
    assert fits.max() < 0.1, fits.max()
    everything = np.concatenate([fits, rest])
    assert np.mean(everything < 0.1) > 0.97


def _outer_square_grey(gray, P, corner, step):
    """Mean grey of the outer corner square diagonally beyond grid corner ``corner``."""
    j, i = corner
    dj, di = step
    p = P[j, i] - 0.3 * (P[j, i + di] - P[j, i]) - 0.3 * (P[j + dj, i] - P[j, i])
    x, y = np.rint(p).astype(int)
    return float(gray[y - 1 : y + 2, x - 1 : x + 2].mean())


def test_orientation_is_canonical_in_every_view(detections):
    """Corner 0 is the end whose outer square is black, in every view (so the board is never
    flipped between views): on the 10x7-square board the outer squares beyond corners 0 and
    8 are black and white."""
    import cv2

    for path, d in zip(IMAGES, detections, strict=True):
        g = cv2.imread(str(path), cv2.IMREAD_GRAYSCALE)
        P = d.pixels.reshape(6, 9, 2)
        black = _outer_square_grey(g, P, (0, 0), (1, 1))
        white = _outer_square_grey(g, P, (0, 8), (1, -1))
        assert black + 40 < white, (path.name, black, white)
