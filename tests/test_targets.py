"""Tests of camcal.targets: spec parsing and board geometry (checked against OpenCV's boards)."""

import cv2
import numpy as np
import pytest

from camcal.errors import InputError
from camcal.targets import AprilGrid, Charuco, Chessboard, CircleGrid, parse


def test_chessboard_points_match_opencv_tutorial_layout():
    t = parse("chessboard:9x6:0.025")
    assert isinstance(t, Chessboard) and t.n_points == 54
    ref = np.zeros((54, 3))
    ref[:, :2] = np.mgrid[0:9, 0:6].T.reshape(-1, 2) * 0.025
    np.testing.assert_allclose(t.object_points, ref)
    assert np.array_equal(t.ids, np.arange(54))
    assert t.orientation_unique
    assert not parse("chessboard:8x6:1").orientation_unique  # 180 deg symmetric colours
    assert not parse("chessboard:7x7:1").orientation_unique  # square
    assert parse(t.spec) == t


@pytest.mark.parametrize("legacy", [False, True])
@pytest.mark.parametrize("size", [(5, 7), (6, 8), (11, 8)])
def test_charuco_matches_opencv_board(size, legacy):
    spec = f"charuco:{size[0]}x{size[1]}:0.04:0.03:DICT_5X5_100" + (":legacy" if legacy else "")
    t = parse(spec)
    assert isinstance(t, Charuco) and t.partial_ok and t.legacy == legacy
    d = cv2.aruco.getPredefinedDictionary(cv2.aruco.DICT_5X5_100)
    b = cv2.aruco.CharucoBoard(size, 0.04, 0.03, d)
    b.setLegacyPattern(legacy)
    ref = np.asarray(b.getChessboardCorners()).reshape(-1, 3)
    np.testing.assert_allclose(t.object_points, ref, atol=1e-7)
    centres = np.array([np.asarray(o).reshape(-1, 3).mean(0) for o in b.getObjPoints()])
    ids = np.asarray(b.getIds()).ravel()
    squares = np.floor(centres[np.argsort(ids), :2] / 0.04).astype(int)
    assert np.array_equal(squares, t.marker_squares())
    assert parse(t.spec) == t


def test_circle_grids_follow_opencv_ordering():
    a = parse("circles:4x11:0.02:asymmetric")
    assert isinstance(a, CircleGrid) and a.asymmetric and a.n_points == 44
    ref = [((2 * j + i % 2) * 0.02, i * 0.02, 0) for i in range(11) for j in range(4)]
    np.testing.assert_allclose(a.object_points, ref)
    assert a.orientation_unique
    s = parse("circles:7x5:0.03")
    assert not s.asymmetric and not s.orientation_unique  # symmetric grid: 180 deg ambiguous
    np.testing.assert_allclose(s.object_points[8], [0.03, 0.03, 0])


def test_aprilgrid_follows_kalibr_numbering():
    t = parse("aprilgrid:6x6:0.088:0.3")
    assert isinstance(t, AprilGrid) and t.n_points == 144 and t.partial_ok
    pitch = 0.088 * 1.3
    # point r * 12 + c of the 12x12 corner grid, row-major from the bottom-left (y up)
    np.testing.assert_allclose(t.object_points[0], [0, 0, 0])
    np.testing.assert_allclose(t.object_points[1], [0.088, 0, 0])
    np.testing.assert_allclose(t.object_points[2], [pitch, 0, 0])
    np.testing.assert_allclose(t.object_points[12], [0, 0.088, 0])
    np.testing.assert_allclose(t.object_points[3 * 12 + 3], [0.088 + pitch, 0.088 + pitch, 0])
    # tag 7 = tag row 1, column 1: corners TL, TR, BR, BL in OpenCV's marker order
    ids = t.tag_point_ids([7])[0]
    P = t.points(ids)[:, :2]
    x0 = y0 = pitch
    np.testing.assert_allclose(P, [[x0, y0 + 0.088], [x0 + 0.088, y0 + 0.088],
                                   [x0 + 0.088, y0], [x0, y0]])
    np.testing.assert_allclose(t.front_view, np.diag([1, -1, -1]))


@pytest.mark.parametrize(
    "spec, match",
    [
        ("chessboard:9x6", "has 2 fields"),
        ("chessboard:9x6:0.025:1", "has 4 fields"),
        ("chessboard:9by6:0.025", "COLSxROWS"),
        ("chessboard:9x6:abc", "expected a number"),
        ("chessboard:9x6:-1", "positive"),
        ("charuco:11x8:0.015:0.011:DICT_9X9_7", "unknown ArUco dictionary"),
        ("charuco:11x8:0.015:0.02:DICT_5X5_100", "smaller than the square"),
        ("charuco:11x8:0.015:0.011:DICT_4X4_50:new", "legacy"),
        ("charuco:21x18:0.015:0.011:DICT_4X4_50", "needs 189 markers"),
        ("circles:4x11:0.02:diagonal", "asymmetric"),
        ("aprilgrid:6x6:0.088", "has 3 fields"),
        ("aprilgrid:6x6:0.088:3", "spacing ratio"),
        ("hexagons:3x3:1", "unknown target kind"),
    ],
)
def test_malformed_specs_show_the_grammar(spec, match):
    with pytest.raises(InputError, match=match) as e:
        parse(spec)
    assert "chessboard:9x6:0.025" in str(e.value)  # grammar with an example


def test_points_by_id():
    t = parse("chessboard:4x3:2")
    np.testing.assert_allclose(t.points([5, 0]), [[2, 2, 0], [0, 0, 0]])
    with pytest.raises(InputError, match="not on"):
        t.points([12])
    with pytest.raises(InputError):
        parse(42)
