"""End to end on real images: the OpenCV / Bouguet stereo chessboard set, through the CLI.

Reference: J.-Y. Bouguet, Camera Calibration Toolbox for Matlab, "Fifth calibration example"
(individual left and right calibrations, 14 views; OpenCV ships 13 of them), as recorded in
``../shared/datasets/opencv_stereo_left_right/PROVENANCE.md``.
"""

from __future__ import annotations

import json
from pathlib import Path

import cv2
import numpy as np
import pytest
from _shared_data import DATASETS

from camcal import cli, load_camera

DATA = DATASETS / "opencv_stereo_left_right"
pytestmark = pytest.mark.skipif(not (DATA / "images").is_dir(), reason=f"{DATA} not present")

# Bouguet's published individual calibrations (fc, cc, kc[0])
BOUGUET = {
    "left": {"fx": 533.00371, "fy": 533.15260, "cx": 341.58612, "cy": 234.25940, "k1": -0.28947},
    "right": {"fx": 536.98262, "fy": 536.56938, "cx": 326.47209, "cy": 249.33257, "k1": -0.28936},
}


def opencv_rms(images: list[Path]) -> float:
    """OpenCV's own detector + cornerSubPix + calibrateCamera (k1, k2, p1, p2; k3 fixed)."""
    pattern = (9, 6)
    objp = np.zeros((54, 3), np.float32)
    objp[:, :2] = np.mgrid[0:9, 0:6].T.reshape(-1, 2) * 0.03
    obj, img = [], []
    crit = (cv2.TERM_CRITERIA_EPS + cv2.TERM_CRITERIA_MAX_ITER, 30, 0.001)
    for p in images:
        gray = cv2.imread(str(p), cv2.IMREAD_GRAYSCALE)
        found, corners = cv2.findChessboardCorners(gray, pattern)
        assert found, p
        corners = cv2.cornerSubPix(gray, corners, (11, 11), (-1, -1), crit)
        obj.append(objp)
        img.append(corners.reshape(-1, 2))
    rms, *_ = cv2.calibrateCamera(obj, img, gray.shape[::-1], None, None, flags=cv2.CALIB_FIX_K3)
    return float(rms)


def line_deviation(px: np.ndarray) -> np.ndarray:
    """Distances of the 9x6 corners from the least-squares line of their row / column, px."""
    g = px.reshape(6, 9, 2)
    out = []
    for line in list(g) + list(g.transpose(1, 0, 2)):
        c = line - line.mean(axis=0)
        out.append(c @ np.linalg.svd(c)[2][1])
    return np.concatenate(out)


@pytest.mark.parametrize("side", ["left", "right"])
def test_cli_calibrate_matches_bouguet_and_beats_opencv_rms(tmp_path, capsys, side):
    images = sorted((DATA / "images").glob(f"{side}*.jpg"))
    assert len(images) == 13
    out = tmp_path / f"{side}.yaml"
    args = ["calibrate", *map(str, images), "--target", "chessboard:9x6:0.03", "--workers", "1"]
    code = cli.main([*args, "--model", "opencv5", "--fix", "k3", "-o", str(out), "--json"])
    assert code == 0
    res = json.loads(capsys.readouterr().out)
    cam = load_camera(out)
    ref = BOUGUET[side]
    for f in ("fx", "fy"):
        assert abs(cam[f] / ref[f] - 1) < 0.015, (f, cam[f], ref[f])
    for c in ("cx", "cy"):
        assert abs(cam[c] - ref[c]) < 3.0, (c, cam[c], ref[c])
    assert abs(cam["k1"] - ref["k1"]) < 0.02
    assert cam["k3"] == 0.0 and cam["skew"] == 0.0
    # camcal's RMS is over the corners it kept; it is no worse over every corner either
    ref_rms = opencv_rms(images)
    assert res["rms"] <= ref_rms and res["rms_all_corners"] <= ref_rms

    # undistorted with that camera, the board's rows and columns are straight
    from camcal.detection import detect

    und = tmp_path / "undistorted"
    assert cli.main(["undistort", str(out), *map(str, images), "-o", str(und)]) == 0
    spec = "chessboard:9x6:0.03"
    before = detect([str(p) for p in images], spec, workers=1)
    after = detect([str(und / p.name) for p in images], spec, workers=1)
    assert all(d.ok for d in after)
    bent = np.concatenate([line_deviation(d.pixels) for d in before])
    straight = np.concatenate([line_deviation(d.pixels) for d in after])
    rms = float(np.sqrt(np.mean(straight**2)))
    assert rms < 0.15 and rms < 0.25 * np.sqrt(np.mean(bent**2))
