"""``camcal rectify``: pairs by file number, writes rectified pairs, refuses bad input (exit 2)."""

from __future__ import annotations

import cv2
import numpy as np
import pytest
from _helpers import run

import camcal
from camcal import synth
from camcal.cli.rectify import frame_number, pair_by_number
from camcal.errors import InputError
from camcal.stereo import rectify_images, stereo_rectify

SIZE = (640, 480)
TARGET = "chessboard:9x6:0.03"


def make_rig(model="opencv5", params=None):
    lens = camcal.models.get(model)
    cams = [camcal.Camera(model, params=params or lens.example, image_size=SIZE) for _ in (0, 1)]
    return camcal.Rig(
        {"left": cams[0], "right": cams[1]},
        {"left": camcal.Pose.identity(),
         "right": camcal.Pose.from_rvec([0.01, -0.02, 0.005], [-0.1, 0.002, 0.001])},
    )


@pytest.fixture
def rig_file(tmp_path, monkeypatch):
    """A rig file read by ``camcal.io.load_rig``: the real one when it exists, else (until the
    rig file formats land) a stand-in that returns the rig, so the command itself is tested."""
    rig = make_rig()
    path = tmp_path / "rig.yaml"
    if hasattr(camcal, "save_rig") and hasattr(camcal.io, "load_rig"):
        camcal.save_rig(rig, path)
    else:
        path.write_text("stand-in\n")
        monkeypatch.setattr(camcal.io, "load_rig", lambda p: rig, raising=False)
    return path, rig


@pytest.fixture
def pairs(tmp_path):
    """Two rendered frames of a board seen by both cameras: left01/02.png, right01/02.png."""
    rig = make_rig()
    folder = tmp_path / "images"
    folder.mkdir()
    paths = {"left": [], "right": []}
    for i, t in enumerate(([-0.07, -0.05, 0.6], [-0.02, -0.04, 0.7]), start=1):
        left_from_board = camcal.Pose.from_rvec([0.1, -0.15 * i, 0.03], t)
        for name, pose in (("left", left_from_board),
                           ("right", rig.pose("left", "right") @ left_from_board)):
            img = synth.render(rig.camera(name), TARGET, pose, blur_px=0.7).image
            p = folder / f"{name}{i:02d}.png"
            cv2.imwrite(str(p), img)
            paths[name].append(p)
    return paths


def test_writes_rectified_pairs_equal_to_the_library(rig_file, pairs, tmp_path):
    path, rig = rig_file
    out = tmp_path / "rect"
    code, text, err = run("rectify", path, *pairs["left"], "--right", *pairs["right"],
                          "-o", out, "--alpha", "0.5")
    assert code == 0, err
    assert "wrote 2 rectified pair(s)" in text and "horizontal" in text
    rect = stereo_rectify(rig, "left", "right", alpha=0.5)
    for a, b in zip(pairs["left"], pairs["right"], strict=True):
        ra, rb = rectify_images(rect, cv2.imread(str(a), cv2.IMREAD_UNCHANGED),
                                cv2.imread(str(b), cv2.IMREAD_UNCHANGED))
        np.testing.assert_array_equal(cv2.imread(str(out / a.name), cv2.IMREAD_UNCHANGED), ra)
        np.testing.assert_array_equal(cv2.imread(str(out / b.name), cv2.IMREAD_UNCHANGED), rb)
    assert not list(out.glob(".*.tmp"))  # atomic writes leave no temporary files


def test_pairs_are_matched_by_number_not_by_order(rig_file, pairs, tmp_path):
    path, _ = rig_file
    out = tmp_path / "rect"
    code, _, err = run("rectify", path, *pairs["left"][::-1], "--right", *pairs["right"],
                       "-o", out)
    assert code == 0, err
    # frame 1 on both sides, whatever order the shell gave
    assert [p.name for p in sorted(out.iterdir())] == [
        "left01.png", "left02.png", "right01.png", "right02.png"]


def test_fisheye_pair_with_fov(tmp_path, monkeypatch):
    rig = make_rig("fisheye")
    monkeypatch.setattr(camcal.io, "load_rig", lambda p: rig, raising=False)
    path = tmp_path / "rig.yaml"
    path.write_text("stand-in\n")
    img = np.full((SIZE[1], SIZE[0]), 128, np.uint8)
    cv2.imwrite(str(tmp_path / "cam0_5.png"), img)
    cv2.imwrite(str(tmp_path / "cam1_5.png"), img)
    out = tmp_path / "out"
    code, text, err = run("rectify", path, tmp_path / "cam0_5.png", "--right",
                          tmp_path / "cam1_5.png", "-o", out, "--fov", "100")
    assert code == 0, err
    assert cv2.imread(str(out / "cam0_5.png")).shape[:2] == (SIZE[1], SIZE[0])
    # without a field of view the 180-degree lens has no finite pinhole view
    code, _, err = run("rectify", path, tmp_path / "cam0_5.png", "--right",
                       tmp_path / "cam1_5.png", "-o", tmp_path / "o2")
    assert code == 2 and "fov" in err


def test_unmatched_files_are_listed_in_one_error(rig_file, pairs, tmp_path):
    path, _ = rig_file
    extra_l = pairs["left"][0].with_name("left07.png")
    extra_r = pairs["left"][0].with_name("right09.png")
    nonum = pairs["left"][0].with_name("leftx.png")
    for p in (extra_l, extra_r, nonum):
        p.write_bytes(pairs["left"][0].read_bytes())
    out = tmp_path / "rect"
    code, _, err = run("rectify", path, *pairs["left"], extra_l, nonum, "--right",
                       *pairs["right"], extra_r, "-o", out)
    assert code == 2
    assert "left07.png" in err and "right09.png" in err and "leftx.png" in err
    assert "\n" not in err.strip()  # one message
    assert not out.exists()  # nothing written


def test_fov_with_alpha_is_an_error(rig_file, pairs, tmp_path):
    path, _ = rig_file
    code, _, err = run("rectify", path, *pairs["left"], "--right", *pairs["right"], "-o",
                       tmp_path / "x", "--alpha", "1", "--fov", "90")
    assert code == 2 and "either --alpha or --fov" in err
    assert not (tmp_path / "x").exists()


@pytest.mark.parametrize("case", ["alpha", "overwrite", "missing-rig", "camera", "output-file",
                                  "same-names"])
def test_bad_input_exits_2_with_the_fix(case, rig_file, pairs, tmp_path):
    path, _ = rig_file
    left, right = pairs["left"], pairs["right"]
    out = tmp_path / "rect"
    args = {
        "alpha": ([path, *left, "--right", *right, "-o", out, "--alpha", "2"], "[0, 1]"),
        "overwrite": ([path, *left, "--right", *right, "-o", left[0].parent], "overwrite"),
        "missing-rig": ([tmp_path / "none.yaml", *left, "--right", *right, "-o", out],
                        "does not exist"),
        "camera": ([path, *left, "--right", *right, "-o", out, "--cameras", "left", "mid"],
                   "no camera 'mid'"),
        "output-file": ([path, *left, "--right", *right, "-o", left[0]], "is a file"),
    }
    if case == "same-names":
        other = tmp_path / "other"
        other.mkdir()
        copies = []
        for p in right:
            q = other / p.name.replace("right", "left")
            q.write_bytes(p.read_bytes())
            copies.append(q)
        args[case] = ([path, *left, "--right", *copies, "-o", out], "same file name")
    argv, message = args[case]
    code, _, err = run("rectify", *argv)
    assert code == 2, err
    assert message in err
    assert "Traceback" not in err


def test_unreadable_pair_is_reported_and_the_others_written(rig_file, pairs, tmp_path):
    path, _ = rig_file
    bad = pairs["right"][1]
    bad.write_bytes(b"not an image")
    out = tmp_path / "rect"
    code, text, err = run("rectify", path, *pairs["left"], "--right", *pairs["right"], "-o", out)
    assert code == 2
    assert "cannot read image" in err and bad.name in err
    assert "wrote 1 rectified pair(s)" in text
    assert sorted(p.name for p in out.iterdir()) == ["left01.png", "right01.png"]


def test_frame_numbers():
    from pathlib import Path

    assert frame_number(Path("left07.jpg")) == 7
    assert frame_number(Path("cam1_frame0012.png")) == 12
    assert frame_number(Path("x.png")) is None
    pairs = pair_by_number([Path("a2.png"), Path("a10.png")], [Path("b10.png"), Path("b02.png")])
    assert [(p.name, q.name) for p, q in pairs] == [("a2.png", "b02.png"), ("a10.png", "b10.png")]
    with pytest.raises(InputError, match="both frame 7"):
        pair_by_number([Path("a7.png"), Path("a07.png")], [Path("b7.png")])
