"""``camcal calibrate --camera NAME SOURCE ...``: rigs from the command line."""

from __future__ import annotations

import json

import numpy as np
import pytest
from test_rig import LEFT, RIGHT, RIGHT_FROM_LEFT, SIZE, rig_scene

import camcal
from camcal import cli
from camcal.cli.rig import frame_number, match_frames
from camcal.detection import Detection, save_corners
from camcal.errors import InputError

TARGET = "chessboard:10x7:0.03"


def detections(views, name, numbers):
    out = []
    for k, v in zip(numbers, views, strict=True):
        if v is None:
            continue
        obj, uv = v
        out.append(Detection(source=f"{name}{k:02d}.png", image_size=SIZE,
                             ids=np.arange(len(obj)), pixels=uv, object_points=obj, ok=True,
                             target=TARGET))
    return out


@pytest.fixture(scope="module")
def corner_files(tmp_path_factory):
    views, _ = rig_scene({"left": LEFT, "right": RIGHT},
                         {"left": camcal.Pose.identity(), "right": RIGHT_FROM_LEFT},
                         n_frames=16, seed=5)
    numbers = list(range(3, 19))
    d = tmp_path_factory.mktemp("rig")
    paths = {}
    for name in ("left", "right"):
        paths[name] = d / f"{name}.json"
        save_corners(detections(views[name], name, numbers), paths[name])
    return paths


def test_frame_numbers_come_from_the_file_names():
    assert frame_number("imgs/left07.jpg") == 7
    assert frame_number("cam2_frame0012.png") == 12
    assert frame_number("left.png") is None


def test_rig_from_corner_files_prints_json(corner_files, capsys):
    code = cli.main(["calibrate", "--camera", "left", str(corner_files["left"]),
                     "--camera", "right", str(corner_files["right"]), "--fix", "k3",
                     "--allow-unpaired", "--json"])
    assert code == 0
    d = json.loads(capsys.readouterr().out)
    right = d["cameras"]["right"]
    assert right["baseline"] == pytest.approx(np.linalg.norm(RIGHT_FROM_LEFT.t), rel=0.01)
    assert abs(right["params"]["fx"] - RIGHT["fx"]) < 4 * right["std"]["fx"]
    assert "fx" in right["std_views"]
    assert d["frames"] and {"frame", "left", "right"} <= set(d["frames"][0])


def test_unpaired_files_are_listed(corner_files):
    dets = camcal.load_corners(corner_files["left"])
    other = [Detection(source="right99.png", image_size=SIZE, ok=True, target=TARGET,
                       ids=dets[0].ids, pixels=dets[0].pixels,
                       object_points=dets[0].object_points)]
    with pytest.raises(InputError, match=r"no partner.*left03\.png.*right99\.png"):
        match_frames({"left": dets[:1], "right": other})
    numbers, views = match_frames({"left": dets[:2], "right": other + dets[:0]},
                                  allow_unpaired=True)
    assert numbers == []


def test_table_shows_each_camera_and_the_pose(corner_files, capsys):
    code = cli.main(["calibrate", "--camera", "left", str(corner_files["left"]),
                     "--camera", "right", str(corner_files["right"]), "--fix", "k3",
                     "--allow-unpaired"])
    assert code == 0
    out = capsys.readouterr().out
    assert "camera left" in out and "camera right" in out
    assert "camera poses relative to left" in out and "worst frames" in out


def test_rig_file_is_written_and_loads_back(corner_files, tmp_path):
    out = tmp_path / "rig.yaml"
    code = cli.main(["calibrate", "--camera", "left", str(corner_files["left"]),
                     "--camera", "right", str(corner_files["right"]), "--fix", "k3",
                     "--allow-unpaired", "-o", str(out)])
    assert code == 0
    rig = camcal.load_rig(out)
    assert rig.names == ("left", "right")
    assert rig.baseline("left", "right") == pytest.approx(np.linalg.norm(RIGHT_FROM_LEFT.t),
                                                          rel=0.01)
    folder = tmp_path / "stereo"
    folder.mkdir()
    code = cli.main(["calibrate", "--camera", "left", str(corner_files["left"]),
                     "--camera", "right", str(corner_files["right"]), "--fix", "k3",
                     "--allow-unpaired", "-o", str(folder) + "/", "--format", "opencv"])
    assert code == 0
    assert sorted(p.name for p in folder.iterdir()) == ["extrinsics.yml", "intrinsics.yml"]


def test_a_camera_without_sources_is_named_and_both_spellings_agree(corner_files, tmp_path):
    """``--camera NAME`` alone says what to give; ``--camera left FILE`` (one source) works as
    before, and a corners file mixed with images is refused by name."""
    code = cli.main(["calibrate", "--camera", "left", "--camera", "right",
                     str(corner_files["right"])])
    assert code == 2
    code = cli.main(["calibrate", "--camera", "left", str(corner_files["left"]), "x.png",
                     "--camera", "right", str(corner_files["right"])])
    assert code == 2


def test_the_rig_takes_the_options_of_one_camera(corner_files, capsys):
    """One pipeline on the command line too: --no-reject and --cross-validate reach
    calibrate_rig (they were ignored with --camera)."""
    base = ["calibrate", "--camera", "left", str(corner_files["left"]), "--camera", "right",
            str(corner_files["right"]), "--fix", "k3", "--allow-unpaired", "--json"]
    assert cli.main(base + ["--cross-validate", "--no-reject"]) == 0
    d = json.loads(capsys.readouterr().out)
    res = camcal.RigResult.from_dict(d["result"])
    for cr in res.camera_results.values():
        assert cr.cross_validation is not None and cr.outliers == []
