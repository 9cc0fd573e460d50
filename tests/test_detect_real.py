"""camcal.detect on OpenCV's real left/right chessboard images (skips without the dataset)."""


import numpy as np
import pytest
from _shared_data import DATASETS

import camcal
from camcal.detection import check_board_size
from camcal.targets import parse

DATA = DATASETS / "opencv_stereo_left_right"
IMAGES = sorted((DATA / "images").glob("*.jpg")) if DATA.is_dir() else []

pytestmark = pytest.mark.skipif(len(IMAGES) != 26, reason=f"dataset not found at {DATA}")


@pytest.fixture(scope="module")
def detections():
    return camcal.detect([str(p) for p in IMAGES], "chessboard:9x6:0.03", workers=2)


def test_all_26_images_are_detected(detections):
    assert len(detections) == 26
    assert all(d.ok for d in detections), [(d.source, d.reason) for d in detections if not d.ok]
    t = parse("chessboard:9x6:0.03")
    for d in detections:
        assert d.image_size == (640, 480) and d.n == 54 and not d.ambiguous
        assert not d.warnings and not d.continues
        np.testing.assert_array_equal(d.object_points, t.object_points)


def _opencv_corners(path, window):
    """OpenCV's detector and cornerSubPix with half-window ``window``."""
    import cv2

    g = cv2.imread(str(path), cv2.IMREAD_GRAYSCALE)
    ok, c = cv2.findChessboardCorners(
        g, (9, 6), cv2.CALIB_CB_ADAPTIVE_THRESH | cv2.CALIB_CB_NORMALIZE_IMAGE
    )
    assert ok, path
    c = cv2.cornerSubPix(g, c, (window, window), (-1, -1),
                         (cv2.TERM_CRITERIA_EPS + cv2.TERM_CRITERIA_COUNT, 30, 0.01))
    return c.reshape(-1, 2).astype(np.float64)


def _same_order(c, ref):
    """OpenCV's order may start at either end of the board: the one closer to ``ref``."""
    if np.linalg.norm(c[::-1] - ref, axis=1).mean() < np.linalg.norm(c - ref, axis=1).mean():
        return c[::-1]
    return c


@pytest.mark.parametrize("camera", ["left", "right"])
def test_corners_beat_every_cornersubpix_window_against_the_arbiter(detections, camera):
    """The arbiter of issue 12: a camera calibrated (Huber loss) from OpenCV's corners refined
    by cornerSubPix with a 5x5 half-window, projecting each board point. camcal's corners are
    closer to its predictions (RMS over the 702 corners of a camera) than OpenCV's with any of
    the windows 3, 5 and 11, although the arbiter was fitted to the 5x5 ones, and no corner is
    more than 1 px off (the 11x11 window slides off the outer corners of steep views by up to
    6 px; camcal's earlier fixed window by 2-3 px)."""
    sel = [k for k, p in enumerate(IMAGES) if p.name.startswith(camera)]
    t = parse("chessboard:9x6:0.03")
    ours = [detections[k].pixels for k in sel]
    cv = {w: [_same_order(_opencv_corners(IMAGES[k], w), detections[k].pixels) for k in sel]
          for w in (3, 5, 11)}
    res = camcal.calibrate([t.object_points] * len(sel), cv[5], (640, 480), model="opencv5",
                           robust="huber", reject=False)
    pred = [res.camera.project(t.object_points, pose) for pose in res.cam_from_board]

    def err(corners):
        return np.concatenate([np.linalg.norm(c - p, axis=1)
                               for c, p in zip(corners, pred, strict=True)])

    e = err(ours)
    rms = {w: float(np.sqrt(np.mean(err(c) ** 2))) for w, c in cv.items()}
    ours_rms = float(np.sqrt(np.mean(e**2)))
    assert e.size == 702
    assert ours_rms <= min(rms.values()), (ours_rms, rms)
    assert e.max() < 1.0, e.max()


def test_the_same_corners_for_any_worker_count_and_run(detections):
    for workers in (1, 4, 2):
        again = camcal.detect([str(p) for p in IMAGES], "chessboard:9x6:0.03", workers=workers)
        for a, b in zip(detections, again, strict=True):
            assert np.array_equal(a.pixels, b.pixels) and a.warnings == b.warnings


def test_a_spec_smaller_than_the_board_is_reported():
    """The samples show a 9x6 board; searched for as 8x6 (a sub-grid OpenCV does find), every
    detection warns that the pattern continues, and check_board_size names 9x6."""
    left = [str(p) for p in IMAGES if p.name.startswith("left")]
    dets = camcal.detect(left, "chessboard:8x6:0.03")
    found = [d for d in dets if d.ok]
    assert len(found) >= 10
    assert all(d.continues and any("larger than" in w for w in d.warnings) for d in found)
    check = check_board_size(dets)
    assert check.larger and check.fits == "chessboard:9x6:0.03"
    assert "9x6" in check.message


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


@pytest.mark.parametrize("camera", ["left", "right"])
def test_no_outward_drift_from_cornersubpix(detections, camera):
    """Issue 26: camcal's corners minus cornerSubPix's (5x5 half-window, started at camcal's
    corners) along the radius from the principal point of a calibration. The point symmetry
    of the image itself drifted outwards with the radius (+0.035 px below 100 px, +0.13-0.14
    beyond 200 px) under the off-axis flare of this lens; the default, corrected by the
    symmetry of the high-passed image, stays within 0.03 px below 200 px and 0.06 beyond."""
    import cv2

    sel = [k for k, p in enumerate(IMAGES) if p.name.startswith(camera)]
    t = parse("chessboard:9x6:0.03")
    crit = (cv2.TERM_CRITERIA_EPS + cv2.TERM_CRITERIA_COUNT, 50, 1e-4)
    ours = [detections[k].pixels for k in sel]
    cv = [cv2.cornerSubPix(cv2.imread(str(IMAGES[k]), cv2.IMREAD_GRAYSCALE),
                           p.astype(np.float32).reshape(-1, 1, 2), (5, 5), (-1, -1),
                           crit).reshape(-1, 2).astype(np.float64)
          for k, p in zip(sel, ours, strict=True)]
    res = camcal.calibrate([t.object_points] * len(sel), cv, (640, 480), model="opencv5")
    P = np.concatenate(cv)
    out = P - res.camera.K[:2, 2]
    r = np.linalg.norm(out, axis=1)
    radial = np.sum((np.concatenate(ours) - P) * out, axis=1) / r
    far = r >= 200
    assert far.sum() >= 40
    assert abs(radial[~far].mean()) < 0.03, radial[~far].mean()
    assert abs(radial[far].mean()) < 0.06, radial[far].mean()


def test_the_first_search_runs_on_a_coarse_copy():
    """Issue 26 item 9 (speed, measured by ``python bench/detect.py --speed``, never timed
    here): OpenCV's classic search costs 2-10 ms on these 640x480 views of a room and half of
    that or less on a 320x240 copy, so the ladder's first rung searches that copy; it finds
    the board in most of the 26 images (24 with OpenCV 5.1), the others go on to the image
    itself."""
    import cv2

    from camcal.detection.finders import coarse_chessboard

    t = parse("chessboard:9x6:0.03")
    rungs = [coarse_chessboard(cv2.imread(str(p), cv2.IMREAD_GRAYSCALE), t)[1] for p in IMAGES]
    assert all(rungs), rungs
    assert rungs.count("classic-coarse") >= 20, rungs
