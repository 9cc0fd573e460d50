"""Bad input at every public entry point raises a camcal error that names the problem.

One table of malformed calls: each must raise a subclass of ``CalibrationError`` (never a raw
numpy / OpenCV exception) whose message contains the given words, which point at the fix.
"""

from __future__ import annotations

import numpy as np
import pytest

import camcal
from camcal.errors import CalibrationError, DegenerateError, FormatError, InputError

K = [[800.0, 0.0, 320.0], [0.0, 800.0, 240.0], [0.0, 0.0, 1.0]]
RNG = np.random.default_rng(0)
CUBE = RNG.uniform(-1, 1, (20, 3)) + [0, 0, 5]
PLANE = np.c_[RNG.uniform(-1, 1, (20, 2)), np.zeros(20)] + [0, 0, 5]
UV20 = RNG.uniform(0, 600, (20, 2))
BOARD = np.c_[np.mgrid[0:7, 0:5].T.reshape(-1, 2) * 0.03, np.zeros(35)]


def _cam():
    return camcal.Camera("opencv5", K=K, image_size=(640, 480))


CASES = {
    "unknown model": (lambda: camcal.Camera("brown", K=K), InputError, "valid models"),
    "wrong dist length": (lambda: camcal.Camera("opencv5", K=K, dist=[0.1, 0.2]), InputError,
                          "k1"),
    "wrong params length": (lambda: camcal.Camera("pinhole", params=[1, 2, 3]), InputError,
                            "fx"),
    "K not triangular": (lambda: camcal.Camera("pinhole", K=np.ones((3, 3))), InputError, "K"),
    "negative focal": (lambda: camcal.Camera("pinhole", K=np.diag([-1.0, 1.0, 1.0])),
                       InputError, "positive"),
    "points of wrong shape": (lambda: _cam().project(np.zeros((4, 2))), InputError, "(..., 3)"),
    "NaN points": (lambda: _cam().project([[0.0, np.nan, 1.0]]), InputError, "NaN"),
    "pixels of wrong shape": (lambda: _cam().unproject(np.zeros((4, 3))), InputError, "(..., 2)"),
    "pose not a rotation": (lambda: camcal.Pose(np.ones((3, 3)), np.zeros(3)), InputError,
                            "rotation"),
    "dlt: too few points": (lambda: camcal.dlt(CUBE[:5], UV20[:5]), DegenerateError, "6"),
    "dlt: coplanar": (lambda: camcal.dlt(PLANE, UV20), DegenerateError, "plane"),
    "dlt: mismatched lengths": (lambda: camcal.dlt(CUBE, UV20[:12]), InputError, "12"),
    "dlt: NaN": (lambda: camcal.dlt(np.where(np.arange(60).reshape(20, 3) == 7, np.nan, CUBE),
                                    UV20), InputError, "NaN"),
    "homography: collinear": (lambda: camcal.homography(np.c_[np.arange(6.0), np.arange(6.0)],
                                                        UV20[:6]), DegenerateError, "line"),
    "calibrate: list lengths": (lambda: camcal.calibrate([BOARD] * 3, [BOARD[:, :2]] * 2,
                                                         (640, 480)), InputError, "views"),
    "calibrate: unknown fix": (lambda: camcal.calibrate([BOARD] * 3, [BOARD[:, :2] * 2e3 + 50] * 3,
                                                        (640, 480), fix=("k9",)),
                               InputError, "valid names"),
    "calibrate: bad image size": (lambda: camcal.calibrate([BOARD] * 3, [BOARD[:, :2]] * 3,
                                                           (0, 480)), InputError, "image_size"),
    "target: malformed spec": (lambda: camcal.targets.parse("chessboard:9x6"), InputError,
                               "chessboard:9x6:0.025"),
    "detect: single path not a list": (lambda: camcal.detect("a.png", "chessboard:9x6:0.025"),
                                       InputError, "list"),
}


@pytest.mark.parametrize("name", list(CASES))
def test_bad_input_raises_a_camcal_error_naming_the_problem(name):
    call, kind, words = CASES[name]
    with pytest.raises(kind) as info:
        call()
    assert isinstance(info.value, CalibrationError)
    assert words.lower() in str(info.value).lower(), str(info.value)


def test_malformed_camera_file_is_a_format_error_naming_the_file(tmp_path):
    p = tmp_path / "broken.yaml"
    p.write_text("format_version: 1\nmodel: opencv5\nparameters: [1, 2\n")
    with pytest.raises(FormatError) as info:
        camcal.load_camera(p)
    assert "broken.yaml" in str(info.value)


def test_missing_camera_file_names_the_path(tmp_path):
    with pytest.raises(CalibrationError) as info:
        camcal.load_camera(tmp_path / "nope.yaml")
    assert "nope.yaml" in str(info.value)


def test_unreadable_image_is_a_per_image_reason_not_an_exception(tmp_path):
    bad = tmp_path / "text.jpg"
    bad.write_text("not an image")
    d = camcal.detect([bad, tmp_path / "missing.png"], "chessboard:9x6:0.025", workers=1)
    assert [x.ok for x in d] == [False, False]
    assert all(x.reason for x in d)
