"""Tests of the corners file: round trip at full precision, versioning, atomic write."""

import json
import os

import numpy as np
import pytest

import camcal
from camcal.detection import FORMAT_VERSION, Detection, load_corners, save_corners
from camcal.errors import FormatError, InputError
from camcal.targets import parse


def _dets():
    t = parse("charuco:5x4:0.04:0.03:DICT_4X4_50")
    rng = np.random.default_rng(0)
    ids = np.array([0, 3, 5, 11])
    good = Detection("img/a.png", (640, 480), ids=ids, pixels=rng.uniform(0, 600, (4, 2)),
                     object_points=t.points(ids), ok=True, target=t.spec,
                     sharpness=0.3141592653589793)
    bad = Detection(1, None, ok=False, reason="file not found: b.png", target=t.spec)
    return t, [good, bad]


def test_round_trip_is_bit_exact(tmp_path):
    t, dets = _dets()
    p = tmp_path / "corners.json"
    save_corners(dets, p)
    back = load_corners(p)
    assert len(back) == 2
    a, b = back
    assert a.source == "img/a.png" and a.image_size == (640, 480) and a.ok
    np.testing.assert_array_equal(a.ids, dets[0].ids)
    assert np.array_equal(a.pixels, dets[0].pixels)  # repr precision: bit-identical
    np.testing.assert_array_equal(a.object_points, t.points(a.ids))
    assert a.sharpness == dets[0].sharpness and a.target == t.spec
    assert b.source == 1 and not b.ok and b.image_size is None and b.reason.startswith("file")
    assert np.isnan(b.sharpness) and b.pixels.shape == (0, 2)
    doc = json.loads(p.read_text())
    assert doc["format"] == "camcal-corners" and doc["format_version"] == FORMAT_VERSION


def test_round_trip_of_real_detections(tmp_path):
    from camcal.synth import random_poses, render

    t = parse("chessboard:5x4:0.03")
    cam = camcal.Camera("pinhole", K=[[500, 0, 199.5], [0, 500, 149.5], [0, 0, 1]],
                        image_size=(400, 300))
    ims = [render(cam, t, p, blur_px=0.7).image for p in random_poses(cam, t, 2, seed=1)]
    dets = camcal.detect(ims, t, workers=1)
    camcal.save_corners(dets, tmp_path / "c.json")
    back = camcal.load_corners(tmp_path / "c.json")
    for d, e in zip(dets, back, strict=True):
        assert d.ok and e.ok and np.array_equal(d.pixels, e.pixels)


def test_write_is_atomic(tmp_path, monkeypatch):
    _, dets = _dets()
    p = tmp_path / "corners.json"
    save_corners(dets, p)
    before = p.read_bytes()

    def boom(*a, **k):
        raise OSError("disk full")

    monkeypatch.setattr(json, "dump", boom)
    with pytest.raises(OSError):
        save_corners(dets, p)
    assert p.read_bytes() == before  # old file untouched
    assert os.listdir(tmp_path) == ["corners.json"]  # no temporary left behind


def test_bad_files_raise_format_errors(tmp_path):
    _, dets = _dets()
    p = tmp_path / "c.json"
    save_corners(dets, p)
    doc = json.loads(p.read_text())
    doc["format_version"] = 99
    (tmp_path / "v.json").write_text(json.dumps(doc))
    with pytest.raises(FormatError, match="format_version 99"):
        load_corners(tmp_path / "v.json")
    (tmp_path / "x.json").write_text("{ not json")
    with pytest.raises(FormatError, match="invalid JSON"):
        load_corners(tmp_path / "x.json")
    doc = json.loads(p.read_text())
    doc["detections"][0]["pixels"] = doc["detections"][0]["pixels"][:2]
    (tmp_path / "m.json").write_text(json.dumps(doc))
    with pytest.raises(FormatError, match="detection 0"):
        load_corners(tmp_path / "m.json")
    with pytest.raises(FormatError, match="not found"):
        load_corners(tmp_path / "nope.json")
    with pytest.raises(InputError):
        save_corners([], p)
