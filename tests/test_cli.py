"""The camcal command line: demo within 3 sigma, every command, exit codes, bad input."""

from __future__ import annotations

import contextlib
import io as _io
import json
import subprocess
import sys
from pathlib import Path

import cv2
import numpy as np
import pytest
from _helpers import run

import camcal
from camcal import cli
from camcal.errors import DegenerateError

SPEC = cli.demo.DEMO_TARGET


@pytest.fixture(scope="module")
def demo(tmp_path_factory):
    """``camcal demo --json`` once for the module: its result and output folder."""
    out = tmp_path_factory.mktemp("demo")
    code, stdout, err = run("demo", "--out", out, "--json")
    assert code == 0, err
    return json.loads(stdout), out


@pytest.fixture(scope="module")
def images(tmp_path_factory):
    """Four rendered views of the demo board written as PNG files, and a blank image."""
    from camcal.synth import random_poses, render
    from camcal.targets import parse

    folder = tmp_path_factory.mktemp("images")
    cam = cli.demo.demo_camera()
    target = parse(SPEC)
    paths = []
    for i, pose in enumerate(random_poses(cam, target, 4, seed=7)):
        p = folder / f"view{i}.png"
        cv2.imwrite(str(p), render(cam, target, pose, blur_px=0.7, noise=1.0, seed=i).image)
        paths.append(p)
    blank = folder / "blank.png"
    cv2.imwrite(str(blank), np.full((480, 640), 128, np.uint8))
    return paths, blank


# --- demo ---
def test_demo_estimates_within_three_sigma_of_the_truth(demo):
    res, out = demo
    truth = cli.demo.demo_camera()
    est = res["camera"]["parameters"]
    sigma = res["camera"]["sigma"]
    assert set(sigma) == set(truth.param_names) - {"skew"}
    for name, s in sigma.items():
        assert abs(est[name] - truth[name]) <= 3 * s, (name, est[name], truth[name], s)
    assert res["rms"] < 0.2
    assert (out / "camera.yaml").is_file() and (out / "corners.json").is_file()


def test_demo_files_load(demo):
    from camcal.detection import load_corners

    res, out = demo
    cf = camcal.io.load_camera_file(out / "camera.yaml")
    assert cf.camera.model == "opencv5" and cf.target == SPEC and cf.n_views == 25
    assert cf.rms == res["rms"]
    dets = load_corners(out / "corners.json")
    assert len(dets) == 25 and all(d.ok for d in dets)


def test_demo_prints_a_table_beside_the_truth(tmp_path, monkeypatch):
    monkeypatch.setattr(cli.demo, "DEMO_VIEWS", 8)  # the table, not the accuracy, is tested here
    code, out, _ = run("demo", "--out", tmp_path / "d")
    assert code == 0
    assert "truth" in out and "sigma" in out and "k1" in out
    assert (tmp_path / "d" / "camera.yaml").is_file()


# --- show / convert ---
def test_show(demo):
    _, out = demo
    code, text, _ = run("show", out / "camera.yaml")
    assert code == 0 and "opencv5" in text and "fx" in text and "fixed" in text
    code, text, _ = run("show", out / "camera.yaml", "--json")
    d = json.loads(text)
    assert d["model"] == "opencv5" and d["format"] == "native"


@pytest.mark.parametrize(
    "fmt, name",
    [("opencv", "cam.yaml"), ("ros", "cam.yaml"), ("colmap", "cameras.txt"), ("json", "cam.json")],
)
def test_convert_round_trips_the_projection(demo, tmp_path, fmt, name):
    _, out = demo
    dst = tmp_path / name
    code, _, err = run("convert", out / "camera.yaml", "--to", fmt, "-o", dst)
    assert code == 0, err
    a = camcal.load_camera(out / "camera.yaml")
    b = camcal.load_camera(dst)
    X = np.column_stack([np.random.default_rng(0).uniform(-0.4, 0.4, (30, 2)), np.ones(30)])
    np.testing.assert_allclose(b.project(X), a.project(X), atol=1e-9)


def test_convert_to_a_format_that_cannot_hold_the_model(demo, tmp_path):
    _, out = demo
    dst = tmp_path / "camchain.yaml"
    code, _, err = run("convert", out / "camera.yaml", "--to", "kalibr", "-o", dst)
    assert code == 2 and "k3" in err and "native, json, opencv, ros, colmap" in err
    assert not dst.exists()


# --- detect / calibrate ---
def test_detect_then_calibrate_from_corners(images, tmp_path):
    paths, blank = images
    corners = tmp_path / "corners.json"
    code, out, err = run("detect", *paths, blank, "--target", SPEC, "-o", corners, "--workers", "1")
    assert code == 0, err
    assert "4 of 5" in out and "blank.png" in err  # the failure is listed
    cam_file = tmp_path / "cam.yaml"
    code, out, err = run(
        "calibrate", "--corners", corners, "--model", "opencv4", "-o", cam_file, "--json"
    )
    assert code == 0, err
    d = json.loads(out)
    assert d["camera"]["model"] == "opencv4" and d["camera"]["target"] == SPEC
    assert len(d["views"]) == 4 and d["output"]["format"] == "native"
    truth = cli.demo.demo_camera()
    cam = camcal.load_camera(cam_file)
    assert abs(cam["fx"] / truth["fx"] - 1) < 0.02


def test_calibrate_from_images_prints_tables_and_writes_the_format(images, tmp_path):
    paths, _ = images
    dst = tmp_path / "cameras.txt"
    code, out, err = run(
        "calibrate", *paths, "--target", SPEC, "--model", "opencv4", "-o", dst, "--workers", "1"
    )
    assert code == 0, err
    assert "worst views" in out and "worst corners" in out and "rms" in out
    assert camcal.io.load_camera_file(dst).format == "colmap"


# --- undistort ---
def test_undistort_writes_images_of_the_same_size(demo, images, tmp_path):
    _, out = demo
    paths, _ = images
    dst = tmp_path / "und"
    code, text, err = run(
        "undistort",
        out / "camera.yaml",
        *paths[:2],
        "-o",
        dst,
        "--alpha",
        "1",
        "--camera-out",
        tmp_path / "pinhole.yaml",
    )
    assert code == 0, err
    for p in paths[:2]:
        img = cv2.imread(str(dst / p.name), cv2.IMREAD_UNCHANGED)
        assert img is not None and img.shape == (480, 640)
    assert camcal.load_camera(tmp_path / "pinhole.yaml").model == "pinhole"


def test_undistort_refuses_to_overwrite_its_input(demo, images):
    _, out = demo
    paths, _ = images
    before = paths[0].read_bytes()
    code, _, err = run("undistort", out / "camera.yaml", paths[0], "-o", paths[0].parent)
    assert code == 2 and "overwrite" in err
    assert paths[0].read_bytes() == before


# --- exit codes and bad input ---
def _bad_cases(demo, images, tmp):
    _, out = demo
    paths, blank = images
    corners = out / "corners.json"
    cam = out / "camera.yaml"
    bad_cam = tmp / "bad.yaml"
    bad_cam.write_text("format_version: 1\nmodel: opencv5\n")
    o = tmp / "out.yaml"
    return [
        (["calibrate", tmp / "missing.jpg", "--target", SPEC, "-o", o], "missing.jpg", o),
        (["calibrate", *paths, "--target", "chessboard:9x", "-o", o], "chessboard", o),
        (["calibrate", blank, "--target", SPEC, "-o", o], "no target found", o),
        (
            ["detect", blank, "--target", SPEC, "-o", tmp / "c.json"],
            "no target found",
            tmp / "c.json",
        ),
        (["calibrate", "--corners", corners, "--model", "nosuch", "-o", o], "nosuch", o),
        (["calibrate", "--corners", corners, "--fix", "k9", "-o", o], "k9", o),
        (["calibrate", "--corners", corners, "-o", o, "--format", "cahvor"], "cahvor", o),
        (["convert", cam, "--to", "cahvor", "-o", o], "cahvor", o),
        (
            ["calibrate", "--corners", corners, "-o", tmp / "no" / "dir" / "c.yaml"],
            "does not exist",
            tmp / "no" / "dir" / "c.yaml",
        ),
        (
            ["calibrate", "--corners", corners, "-o", "/sys/camcal_cli_test.yaml"],
            "/sys",
            Path("/sys/camcal_cli_test.yaml"),
        ),
        (["calibrate", "--corners", tmp / "nocorners.json", "-o", o], "nocorners.json", o),
        (["show", tmp / "missing.yaml"], "missing.yaml", None),
        (["show", corners], "corners file, not a camera file", None),
        (
            ["detect", *paths[:1], "--target", SPEC, "-o", "/sys/camcal_cli_test.json"],
            "/sys",
            Path("/sys/camcal_cli_test.json"),
        ),
        (["show", bad_cam], "bad.yaml", None),
        (["undistort", bad_cam, paths[0], "-o", tmp / "und"], "bad.yaml", tmp / "und"),
        (["undistort", cam, paths[0], "-o", tmp / "und", "--alpha", "3"], "alpha", tmp / "und"),
        (["calibrate", "--corners", corners, "--bogus-option"], "bogus", None),
        ([], "", None),
    ]


def test_bad_input_exits_2_with_one_line_and_no_output(demo, images, tmp_path):
    for args, needle, output in _bad_cases(demo, images, tmp_path):
        code, out, err = run(*args)
        assert code == 2, (args, err)
        if args:
            lines = err.strip().splitlines()
            assert len(lines) == 1, (args, err)
            assert needle in lines[0], (args, needle, err)
            assert "Traceback" not in err
        if output is not None:
            assert not output.exists(), (args, output)


def test_calibration_failure_exits_1(demo, monkeypatch, tmp_path):
    # camcal.calibrate is the function; the command line calls camcal.calibration's
    import camcal.calibration as calmod

    def fail(*a, **k):
        raise DegenerateError("all views show the board from the same direction; tilt it")

    monkeypatch.setattr(calmod, "calibrate", fail)
    _, out = demo
    o = tmp_path / "c.yaml"
    code, _, err = run("calibrate", "--corners", out / "corners.json", "-o", o)
    assert code == 1 and "calibration failed" in err and "tilt it" in err
    assert len(err.strip().splitlines()) == 1 and not o.exists()


def test_console_script_gives_one_line_not_a_traceback(tmp_path):
    exe = Path(sys.executable).with_name("camcal")
    cmd = [str(exe)] if exe.exists() else [sys.executable, "-m", "camcal.cli"]
    r = subprocess.run(
        [*cmd, "show", str(tmp_path / "nope.yaml")], capture_output=True, text=True, timeout=60
    )
    assert r.returncode == 2 and "Traceback" not in r.stderr
    assert r.stderr.strip().count("\n") == 0 and "nope.yaml" in r.stderr


@pytest.mark.parametrize("cmd", ["", "demo", "detect", "calibrate", "undistort", "convert", "show"])
def test_help_has_examples(cmd, capsys):
    with pytest.raises(SystemExit) as e:
        cli.main([cmd, "--help"] if cmd else ["--help"])
    assert e.value.code == 0
    text = capsys.readouterr().out
    assert "examples:" in text and "camcal" in text


def test_fisheye_calibrate_and_undistort_to_a_pinhole_view(tmp_path):
    from camcal.detection import detect
    from camcal.synth import random_poses, render
    from camcal.targets import parse

    truth = camcal.Camera(
        "fisheye",
        K=[[280, 0, 322], [0, 281, 241], [0, 0, 1]],
        dist=[0.05, -0.02, 0.004, -0.001],
        image_size=(640, 480),
    )
    target = parse(SPEC)
    paths = []
    for i, pose in enumerate(random_poses(truth, target, 8, seed=3)):
        paths.append(tmp_path / f"fe{i}.png")
        cv2.imwrite(str(paths[-1]), render(truth, target, pose, blur_px=0.7, seed=i).image)
    cam_file = tmp_path / "cameras.txt"
    code, out, err = run(
        "calibrate",
        *paths,
        "--target",
        SPEC,
        "--model",
        "fisheye",
        "-o",
        cam_file,
        "--workers",
        "1",
        "--json",
    )
    assert code == 0, err
    d = json.loads(out)
    for name, s in d["camera"]["sigma"].items():
        assert abs(d["camera"]["parameters"][name] - truth[name]) <= 3 * s + 1e-9, name
    assert "OPENCV_FISHEYE" in cam_file.read_text()
    code, _, err = run("undistort", cam_file, *paths, "-o", tmp_path / "und", "--fov", "140")
    assert code == 0, err
    src = detect([str(p) for p in paths], SPEC, workers=1)
    und = detect([str(tmp_path / "und" / p.name) for p in paths], SPEC, workers=1)
    both = [(a, b) for a, b in zip(src, und, strict=True) if a.ok and b.ok]
    assert len(both) >= 4

    def bow(d):
        g = d.pixels.reshape(6, 9, 2)
        dev = []
        for line in list(g) + list(g.transpose(1, 0, 2)):
            c = line - line.mean(axis=0)
            dev.append(c @ np.linalg.svd(c)[2][1])
        return np.sqrt(np.mean(np.concatenate(dev) ** 2))

    for a, b in both:
        assert bow(a) > 1.0 and bow(b) < 0.1, (a.source, bow(a), bow(b))


@pytest.mark.parametrize("columns", [60, 100, 200])
def test_help_is_wrapped_to_the_terminal_without_shutil(columns, monkeypatch):
    """The parsers are told the terminal's width as argparse's own default takes it
    (``COLUMNS``): help wraps the same as with argparse's formatter, and building the
    parsers does not import shutil."""
    import argparse
    import os

    code = (
        "import sys\n"
        "from camcal.cli import build_parser\n"
        "p = build_parser('calibrate')\n"
        "assert 'shutil' not in sys.modules, 'shutil imported'\n"
        "sub = next(a for a in p._actions if a.choices)\n"
        "print(sub.choices['calibrate'].format_help(), end='')\n"
    )
    env = {**os.environ, "COLUMNS": str(columns)}
    got = subprocess.run([sys.executable, "-c", code], env=env, capture_output=True,
                         text=True, check=True).stdout
    monkeypatch.setenv("COLUMNS", str(columns))  # what argparse's own formatter reads
    parser = next(a for a in cli.build_parser("calibrate")._actions if a.choices)
    own = parser.choices["calibrate"]
    own.formatter_class = argparse.RawDescriptionHelpFormatter
    assert got == own.format_help()
    assert max(len(line) for line in got.splitlines()[:3]) <= max(columns, 80)


def test_calibrate_help_says_detection_runs_on_threads():
    """``--workers`` sets the detection's threads (camcal.detect runs a thread pool), not
    processes."""
    out = _io.StringIO()
    with contextlib.redirect_stdout(out), pytest.raises(SystemExit) as stop:
        cli.main(["calibrate", "--help"])
    assert stop.value.code == 0
    text = " ".join(out.getvalue().split())
    assert "detection threads" in text and "processes" not in text


def test_calibrate_json_holds_the_whole_result(images, tmp_path):
    """``camcal calibrate --json``: the keys users read, and the whole result
    (``RigResult.to_dict``) that ``camcal report`` reads back."""
    paths, _ = images
    code, out, err = run("calibrate", *paths, "--target", SPEC, "--model", "opencv4",
                         "--workers", "1", "--json")
    assert code == 0, err
    d = json.loads(out)
    for key in ("camera", "rms", "rms_all_corners", "status", "std", "std_views", "noise_sigma",
                "model_error", "rejected_regions", "validity", "cross_validation",
                "profile_interval", "profile_interval_views", "model_ranking", "views",
                "outliers", "warnings", "output", "details", "command"):
        assert key in d, key
    res = camcal.CalibrationResult.from_dict(d["result"])
    assert res.rms == d["rms"] and res.std == d["std"] and res.std_views == d["std_views"]
    assert [v["rms"] for v in d["views"]] == [None if not np.isfinite(v) else v
                                              for v in res.per_view_rms]
