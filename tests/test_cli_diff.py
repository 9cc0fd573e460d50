"""``camcal diff``: figures agree with camcal.compare, text and JSON output, exit codes."""

from __future__ import annotations

import json

import numpy as np
import pytest
from _helpers import run

import camcal
from camcal.comparison import compare

SIZE = (640, 480)


@pytest.fixture(scope="module")
def files(tmp_path_factory):
    folder = tmp_path_factory.mktemp("diff")
    a = camcal.Camera("opencv5", params=camcal.models.get("opencv5").example, image_size=SIZE)
    p = np.array(a.params)
    p[5] += 0.02
    b = a.with_params(p)
    c = camcal.Camera("opencv8", params=camcal.models.get("opencv8").example, image_size=SIZE)
    paths = {"a": folder / "a.yaml", "b": folder / "b.yaml", "c": folder / "c.json"}
    camcal.save_camera(a, paths["a"])
    camcal.save_camera(b, paths["b"])
    camcal.save_camera(c, paths["c"])
    return paths, a, b, c


def test_json_matches_the_library(files):
    paths, a, b, _ = files
    code, out, err = run("diff", paths["a"], paths["b"], "--json")
    assert code == 0, err
    d = json.loads(out)
    ref = compare(camcal.load_camera(paths["a"]), camcal.load_camera(paths["b"]))
    assert d["rms"] == pytest.approx(ref.rms, rel=1e-9)
    assert d["max"] == pytest.approx(ref.max, rel=1e-9)
    assert d["rms_all"] == pytest.approx(ref.rms_all, rel=1e-9)
    assert d["rotation_deg"] == pytest.approx(np.degrees(ref.rotation_angle), rel=1e-9)
    assert d["translation"] is None and d["distance"] is None
    assert d["rms"] > 0.3
    assert d["model_a"] == d["model_b"] == "opencv5"


def test_text_output_at_a_distance(files):
    paths, *_ = files
    code, out, err = run("diff", paths["a"], paths["c"], "--distance", "2")
    assert code == 0, err
    assert "opencv5" in out and "opencv8" in out
    assert "fitted rotation" in out and "deg about" in out
    assert "fitted translation" in out
    ref = compare(camcal.load_camera(paths["a"]), camcal.load_camera(paths["c"]), 2.0)
    assert f"rms {ref.rms:.4f} px" in out
    assert f"max {ref.max_all:.4f} px" in out


def test_same_file_is_zero(files):
    paths, *_ = files
    code, out, _ = run("diff", paths["a"], paths["a"], "--json", "--distance", "1", "10")
    assert code == 0
    d = json.loads(out)
    assert d["max_all"] < 1e-9 and d["fit_distances"] == [1.0, 10.0]


def test_options(files):
    paths, *_ = files
    code, out, _ = run("diff", paths["a"], paths["b"], "--intrinsics-only", "--json")
    assert code == 0 and json.loads(out)["transform"] == "identity"
    code, out, _ = run("diff", paths["a"], paths["b"], "--central", "0.5", "--json")
    d = json.loads(out)
    assert code == 0 and d["central_fraction"] == 0.5
    assert d["rms"] < json.loads(run("diff", paths["a"], paths["b"], "--json")[1])["rms"]


def test_unreadable_files_exit_2(files, tmp_path):
    paths, *_ = files
    code, _, err = run("diff", paths["a"], tmp_path / "missing.yaml")
    assert code == 2 and "missing.yaml" in err
    bad = tmp_path / "bad.yaml"
    bad.write_text("not: [a camera")
    code, _, err = run("diff", bad, paths["a"])
    assert code == 2 and "bad.yaml" in err
    assert "Traceback" not in err


@pytest.mark.parametrize("argv", [["--distance", "-1"], ["--distance", "far"], ["--central", "2"]])
def test_bad_options_exit_2(files, argv):
    paths, *_ = files
    code, _, err = run("diff", paths["a"], paths["b"], *argv)
    assert code == 2 and err


def test_different_image_sizes_exit_2_with_the_fix(files, tmp_path):
    paths, a, *_ = files
    small = tmp_path / "small.yaml"
    camcal.save_camera(camcal.Camera("opencv5", params=a.params, image_size=(320, 240)), small)
    code, _, err = run("diff", paths["a"], small)
    assert code == 2 and "rescale" in err
