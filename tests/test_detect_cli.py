"""The command line on the detector's warnings: a board larger than --target (real samples,
skipped without them)."""

from __future__ import annotations

import json

from _helpers import run
from _shared_data import dataset


def _left_images():
    return sorted(str(p) for p in (dataset("opencv_stereo_left_right") / "images").glob("left*"))


def test_calibrate_stops_with_exit_2_naming_the_board_that_fits(tmp_path):
    """The 9x6 samples with --target chessboard:8x6:0.03: detect warns per image and writes the
    warnings into the corners file; calibrate (from images or that file) exits 2 naming 9x6."""
    left = _left_images()
    corners = tmp_path / "c.json"
    code, out, err = run("detect", *left, "--target", "chessboard:8x6:0.03", "-o", corners)
    assert code == 0, err
    assert "larger than the 8x6 inner corners" in err and "chessboard:9x6:0.03" in err
    doc = json.loads(corners.read_text())
    found = [e for e in doc["detections"] if e["ok"]]
    assert found and all(e["continues"] and e["warnings"] for e in found)
    for args in ((*left, "--target", "chessboard:8x6:0.03"), ("--corners", corners)):
        code, out, err = run("calibrate", *args)
        assert code == 2, (code, err)
        assert "chessboard:9x6:0.03" in err and "larger than" in err
        assert out == ""


def test_calibrate_json_lists_the_detection_warnings():
    code, out, err = run("calibrate", *_left_images(), "--target", "chessboard:9x6:0.03",
                         "--json")
    assert code == 0, err
    assert json.loads(out)["detection_warnings"] == []  # nothing to warn about on these
