"""The rig report from files: ``camcal calibrate --camera ... -o rig.yaml`` then
``camcal report rig.yaml``. The residuals rebuilt from the rig file (its frame poses and the
corners files it names) are checked against ``calibrate_rig`` run on the same corners."""

from __future__ import annotations

import shutil
import warnings
from pathlib import Path

import cv2
import numpy as np
import pytest
import yaml
from test_report import SPEC, make_rig

import camcal
from camcal.calibration.files import load_result
from camcal.cli import main
from camcal.cli.rig import match_frames
from camcal.detection import Detection, load_corners, save_corners
from camcal.geometry import Pose
from camcal.report.data import from_result
from camcal.synth import random_poses, render
from camcal.targets import parse


def _render_rig(folder: Path, n_frames: int = 8) -> None:
    """A stereo pair 12 cm apart seeing a 9x6 board, rendered as left00.png / right00.png ...;
    where the board leaves a camera's image its detection fails (that camera did not see the
    frame)."""
    left = camcal.Camera("opencv5", K=[[620.0, 0, 322.0], [0, 618.0, 241.0], [0, 0, 1]],
                         dist=[-0.28, 0.09, 0.0012, -0.0008, 0.0], image_size=(640, 480))
    right = camcal.Camera("opencv5", K=[[615.0, 0, 318.0], [0, 616.0, 238.0], [0, 0, 1]],
                          dist=[-0.26, 0.08, 0.0, 0.0, 0.0], image_size=(640, 480))
    right_from_left = Pose.from_rvec([0.0, 0.03, 0.01], [-0.12, 0.0, 0.002])
    target = parse(SPEC)
    for f, p in enumerate(random_poses(left, target, n_frames, seed=3, fill=(0.3, 0.45))):
        for name, cam, pose in (("left", left, p), ("right", right, right_from_left @ p)):
            img = render(cam, target, pose, blur_px=0.6, noise=2.0, seed=f).image
            cv2.imwrite(str(folder / f"{name}{f:02d}.png"), img)


@pytest.fixture(scope="module")
def rendered(tmp_path_factory):
    folder = tmp_path_factory.mktemp("rig_images")
    _render_rig(folder)
    return folder


def _numbered(corners: dict) -> dict:
    """make_rig's detections named like images (left03.png), as the rig CLI matches frames."""
    return {n: [Detection(f"{n}{f:02d}.png", d.image_size, ids=d.ids, pixels=d.pixels,
                          object_points=d.object_points, ok=True, target=SPEC)
                for f, d in enumerate(dets) if d is not None] for n, dets in corners.items()}


def _by_frame(dets: dict, n_frames: int = 10) -> dict:
    """One entry per frame (None where the camera did not see it), as calibrate_rig takes."""
    return {n: [next((d for d in dets[n] if d.source == f"{n}{f:02d}.png"), None)
                for f in range(n_frames)] for n in dets}


def test_cli_rig_from_images_then_report_rebuilds_the_residuals(rendered, tmp_path, capsys):
    rig_file = tmp_path / "rig.yaml"
    assert main(["calibrate", "--camera", "left", str(rendered / "left*.png"), "--camera",
                 "right", str(rendered / "right*.png"), "--target", SPEC, "--fix", "k3",
                 "--allow-unpaired", "-o", str(rig_file)]) == 0
    out = capsys.readouterr().out
    # the detections are kept beside the rig file, which names them relative to itself
    files = {n: tmp_path / f"rig.{n}.corners.json" for n in ("left", "right")}
    assert all(p.is_file() for p in files.values()) and "rig.left.corners.json" in out
    doc = yaml.safe_load(rig_file.read_text())
    assert doc["calibration"]["corners"] == {n: p.name for n, p in files.items()}
    assert doc["format_version"] == 1

    page = tmp_path / "rig.html"
    assert main(["report", str(rig_file), "-o", str(page)]) == 0
    text = page.read_text()
    for anchor in ("field-left", "field-right", "views-left", "views-right", "rig-graph",
                   "rig-rectified", "geometry-rig", "coverage-right"):
        assert f'id="{anchor}"' in text, anchor
    assert "Not in this report" not in text and "figure could not be drawn" not in text

    # independent: calibrate_rig on the same corners gives the same residuals, per corner
    numbers, views = match_frames({n: load_corners(p) for n, p in files.items()},
                                  allow_unpaired=True)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        res = camcal.calibrate_rig(views, fix=("skew", "k3"))
    mem = from_result(res, corners=views)
    data = load_result(rig_file)
    saved = camcal.io.load_rig_file(rig_file)
    for a, b in zip(data.cameras, mem.cameras, strict=True):
        assert a.has_residuals and a.r.shape == b.r.shape and a.r.shape[0] > 200
        np.testing.assert_allclose(a.r, b.r, atol=1e-8, equal_nan=True)
        np.testing.assert_array_equal(a.kept, b.kept)
        np.testing.assert_allclose(a.per_view_rms, b.per_view_rms, atol=1e-9, equal_nan=True)
        # the RMS over the kept corners is the one the calibration wrote
        kept = a.r[a.kept]
        rms = np.sqrt(np.mean(np.sum(kept**2, axis=1)))
        assert rms == pytest.approx(saved.per_camera_rms[a.name], rel=1e-9)
        assert a.std["fx"] == pytest.approx(res.std[a.name]["fx"], rel=1e-9)
        assert a.sigma == pytest.approx(res.sigma, rel=1e-12)
        # the images of every frame the camera saw: thumbnails and the rectified pair
        assert all(i is not None for i, p in zip(a.images, a.poses, strict=True)
                   if p is not None)
    np.testing.assert_array_equal(data.observations, mem.observations)


def test_rig_file_moves_with_its_corners_and_a_lost_one_is_named(tmp_path, capsys):
    result, corners = make_rig()
    dets = _numbered(corners)
    src = tmp_path / "a"
    src.mkdir()
    for n in dets:
        save_corners(dets[n], src / f"{n}.json")
    assert main(["calibrate", "--camera", "left", str(src / "left.json"), "--camera", "right",
                 str(src / "right.json"), "--fix", "k3", "--allow-unpaired", "-o",
                 str(src / "rig.yaml")]) == 0
    capsys.readouterr()
    assert not list(src.glob("rig.*.corners.json"))  # corners files given: none written
    moved = shutil.copytree(src, tmp_path / "b")
    shutil.rmtree(src)
    data = load_result(moved / "rig.yaml")
    assert [cd.has_residuals for cd in data.cameras] == [True, True] and data.notes == []
    # the two frames only the left camera saw are not paired (--allow-unpaired skips them)
    assert data.observations.shape == (2, 8) and np.all(data.observations > 0)

    (moved / "right.json").unlink()
    page = tmp_path / "r.html"
    assert main(["report", str(moved / "rig.yaml"), "-o", str(page)]) == 0
    out = capsys.readouterr().out
    text = page.read_text()
    assert "right.json" in out and "is gone" in out
    assert "Not in this report" in text and "right: its corners file right.json" in text
    assert 'id="field-left"' in text and 'id="field-right"' not in text
    assert 'id="rig"' in text and 'data-camera="right"' in text  # parameters stay

    # --corners NAME=FILE gives a camera's corners file by hand; a wrong name exits 2
    save_corners(dets["right"], tmp_path / "elsewhere.json")
    assert main(["report", str(moved / "rig.yaml"), "--corners",
                 f"right={tmp_path / 'elsewhere.json'}", "-o", str(page)]) == 0
    assert 'id="field-right"' in page.read_text()
    capsys.readouterr()
    assert main(["report", str(moved / "rig.yaml"), "--corners",
                 f"middle={tmp_path / 'elsewhere.json'}", "-o", str(tmp_path / "x.html")]) == 2
    assert "middle" in capsys.readouterr().err and not (tmp_path / "x.html").exists()


def test_python_api_rig_file_and_corners_of_other_images_refused_by_name(tmp_path):
    result, corners = make_rig()
    dets = _numbered(corners)
    for n in dets:
        save_corners(dets[n], tmp_path / f"{n}.json")
    camcal.save_rig(result, tmp_path / "rig.yaml", views=_by_frame(dets),
                    corners={n: tmp_path / f"{n}.json" for n in dets})
    data = load_result(tmp_path / "rig.yaml")
    # the frames the right camera did not see are said so, not dropped
    right = data.cameras[1]
    assert right.drop_reasons == {0: "not seen by this camera", 1: "not seen by this camera"}
    assert data.observations.shape == (2, 10) and np.all(data.observations[1, :2] == 0)
    mem = from_result(result, corners=_by_frame(dets))
    for a, b in zip(data.cameras, mem.cameras, strict=True):
        np.testing.assert_allclose(a.r, b.r, atol=1e-9, equal_nan=True)
    # a rig file naming images its corners files do not hold
    doc = yaml.safe_load((tmp_path / "rig.yaml").read_text())
    for f in doc["calibration"]["frames"]:
        f["sources"] = {"left": "other.png", "right": None}
    (tmp_path / "rig.yaml").write_text(yaml.safe_dump(doc))
    data = load_result(tmp_path / "rig.yaml")
    assert not data.cameras[0].has_residuals
    assert "does not hold 10 of the images" in data.cameras[0].missing_why


def test_a_rig_file_without_frame_poses_says_so(tmp_path):
    result, _ = make_rig()
    camcal.save_rig(result.rig, tmp_path / "old.yaml")  # a bare rig: no calibration block
    data = load_result(tmp_path / "old.yaml")
    assert not any(cd.has_residuals for cd in data.cameras)
    assert "does not store the frame poses" in data.notes[0]
    page = tmp_path / "r.html"
    assert main(["report", str(tmp_path / "old.yaml"), "-o", str(page)]) == 0
    text = page.read_text()
    assert 'id="rig"' in text and 'id="residuals"' not in text
    assert "does not store the frame poses" in text


def test_the_calibration_block_round_trips_and_older_files_still_read(tmp_path):
    result, corners = make_rig()
    dets = _numbered(corners)
    views = _by_frame(dets)
    (p,) = camcal.save_rig(result, tmp_path / "rig.json", views=views,
                           corners={"left": tmp_path / "l.json", "right": tmp_path / "r.json"})
    rf = camcal.io.load_rig_file(p)
    poses, sources = camcal.io.native.rig_frames(rf)
    assert len(poses) == 10 and all(
        np.array_equal(a.R, b.R) and np.array_equal(a.t, b.t)
        for a, b in zip(poses, result.rig_from_board, strict=True))
    assert sources[0] == {"left": "left00.png", "right": None}
    assert rf.calibration["corners"] == {"left": "l.json", "right": "r.json"}
    assert rf.calibration["fixed"]["right"] == list(result.fixed["right"])
    # the rig itself reads as before; a file without the block (an older camcal) too
    assert rf.rig == result.rig
    doc = yaml.safe_load(p.read_text())
    del doc["calibration"]
    (tmp_path / "old.yaml").write_text(yaml.safe_dump(doc))
    assert camcal.io.load_rig_file(tmp_path / "old.yaml").rig == result.rig


def test_calibrate_rig_report_option_writes_the_rig_page(tmp_path, capsys):
    _, corners = make_rig()
    dets = _numbered(corners)
    for n in dets:
        save_corners(dets[n], tmp_path / f"{n}.json")
    page = tmp_path / "rig.html"
    assert main(["calibrate", "--camera", "left", str(tmp_path / "left.json"), "--camera",
                 "right", str(tmp_path / "right.json"), "--allow-unpaired", "--report",
                 str(page)]) == 0
    assert "wrote the report" in capsys.readouterr().out
    text = page.read_text()
    assert 'id="field-right"' in text and 'id="rig-graph"' in text


def test_report_from_the_rig_json(tmp_path, capsys):
    """`camcal calibrate --camera ... --json > result.json` then `camcal report result.json`:
    the JSON carries the native rig file's content (frame poses, corners files)."""
    result, corners = make_rig()
    dets = _numbered(corners)
    for n in dets:
        save_corners(dets[n], tmp_path / f"{n}.json")
    assert main(["calibrate", "--camera", "left", str(tmp_path / "left.json"), "--camera",
                 "right", str(tmp_path / "right.json"), "--allow-unpaired", "--json"]) == 0
    (tmp_path / "result.json").write_text(capsys.readouterr().out)
    data = load_result(tmp_path / "result.json")
    assert [cd.has_residuals for cd in data.cameras] == [True, True]
    assert data.command.startswith("camcal ")
    # the same records as from the result itself
    numbers, views = match_frames({n: load_corners(tmp_path / f"{n}.json") for n in dets},
                                  allow_unpaired=True)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        res = camcal.calibrate_rig(views)
    mem = from_result(res, corners=views)
    for a, b in zip(data.cameras, mem.cameras, strict=True):
        np.testing.assert_allclose(a.r, b.r, atol=1e-8, equal_nan=True)
    page = tmp_path / "r.html"
    assert main(["report", str(tmp_path / "result.json"), "-o", str(page)]) == 0
    assert 'id="field-right"' in page.read_text()


def test_frames_a_camera_did_not_see_are_not_counted_as_dropped():
    from camcal.report import metrics

    result, corners = make_rig()
    right = from_result(result, corners=corners).cameras[1]
    s = metrics.summary(right)
    assert (s["views"], s["views_used"], s["views_dropped"], s["frames_not_seen"]) == (8, 8, 0,
                                                                                       2)


def test_shell_expanded_camera_images_are_the_quoted_pattern(rendered, tmp_path, capsys):
    """``--camera left left*.png --camera right right*.png`` as the shell gives it (the files
    that follow each name; issue 26 item 2: it ended with "unrecognized arguments") is the
    calibration of the quoted pattern that camcal globs."""
    left = sorted(str(p) for p in rendered.glob("left*.png"))
    right = sorted(str(p) for p in rendered.glob("right*.png"))
    assert len(left) == len(right) == 8
    assert main(["calibrate", "--camera", "left", *left, "--camera", "right", *right,
                 "--target", SPEC, "--fix", "k3", "--allow-unpaired", "-o",
                 str(tmp_path / "shell.yaml")]) == 0
    assert main(["calibrate", "--camera", "left", str(rendered / "left*.png"), "--camera",
                 "right", str(rendered / "right*.png"), "--target", SPEC, "--fix", "k3",
                 "--allow-unpaired", "-o", str(tmp_path / "quoted.yaml")]) == 0
    assert camcal.load_rig(tmp_path / "shell.yaml") == camcal.load_rig(tmp_path / "quoted.yaml")
    assert "unrecognized" not in capsys.readouterr().err


def test_report_on_a_rig_of_images_has_every_residual(rendered, tmp_path, capsys):
    """``camcal report`` on the rig file and on the JSON of a rig calibrated from images:
    each camera's residual sections are there (issue 26 item 4: the cameras were shown but no
    residuals, as the JSON of a rig from images named no corners file)."""
    args = ["calibrate", "--camera", "left", str(rendered / "left*.png"), "--camera", "right",
            str(rendered / "right*.png"), "--target", SPEC, "--fix", "k3", "--allow-unpaired"]
    assert main(args + ["-o", str(tmp_path / "rig.yaml")]) == 0
    capsys.readouterr()
    assert main(args + ["--json"]) == 0
    (tmp_path / "result.json").write_text(capsys.readouterr().out)
    for src in (tmp_path / "rig.yaml", tmp_path / "result.json"):
        page = tmp_path / f"{src.stem}.html"
        assert main(["report", str(src), "-o", str(page)]) == 0
        text = page.read_text()
        for anchor in ("field-left", "field-right", "hist-left", "hist-right", "views-right",
                       "coverage-left", "rig-graph", "rig-rectified"):
            assert f'id="{anchor}"' in text, (src.name, anchor)
        assert "Not in this report" not in text and "figure could not be drawn" not in text
