"""Videos end to end: triage against the exact truth of camcal.synth.board_video, detect() of a
video against its frames as arrays, corners files and read_gray with "clip.mkv#N", the real
sample images as a video, and the detect / undistort / rectify commands on videos."""

from __future__ import annotations

import json

import cv2
import numpy as np
import pytest
from _helpers import run
from _helpers import video_camera as _camera
from _shared_data import dataset

import camcal
from camcal.capture import TriageOptions, open_source, triage
from camcal.detection import load_corners, save_corners
from camcal.detection.images import read_gray
from camcal.synth import board_video, images_to_video

TARGET = "chessboard:9x6:0.03"


@pytest.fixture(scope="module")
def clip(tmp_path_factory):
    """80 frames at 320x240, lossless: moving, held, empty and blurred stretches."""
    path = tmp_path_factory.mktemp("video") / "clip.mkv"
    return board_video(path, _camera(), TARGET, n_frames=80, seed=1)


def test_the_clip_has_every_kind_of_frame(clip):
    assert (~clip.present).sum() >= 6 and clip.held.sum() >= 20
    assert (clip.blur > 0).sum() >= 8 and (clip.full & (clip.blur == 0) & ~clip.held).sum() >= 20


def test_triage_against_the_truth(clip):
    res = triage(clip.path, TARGET, workers=2)
    st = [v.status for v in res.verdicts]
    assert len(st) == 80 and res.stats.frames == 80
    for k, v in enumerate(res.verdicts):
        assert v.number == k and v.source == f"{clip.path}#{k}"
        if not clip.present[k]:
            assert v.status == "no board" and "chessboard" in v.reason, (k, v)
        elif clip.blur[k] > 0:  # 7-12 px streaks: rejected, by the blur or by the search
            assert v.status in ("blurred", "no board") and v.reason, (k, v)
        elif clip.full[k]:  # sharp, the whole board in view: never lost
            assert v.status in ("kept", "duplicate"), (k, v)
        if v.status == "blurred":
            assert "motion blur" in v.reason and v.blur > 3.0
    # at 320x240 a 10 px streak often hides the board from the search itself; the blur
    # measure must still have rejected some (at 640x480, bench/capture.py: 87 of 90)
    assert st.count("blurred") >= 3
    # a duplicate names a kept frame whose true corners are within the displacement limit
    kept = {v.source: k for k, v in enumerate(res.verdicts) if v.kept}
    limit = 0.05 * np.hypot(320, 240)
    for k, v in enumerate(res.verdicts):
        if v.status == "duplicate":
            j = kept[v.duplicate_of]
            assert j < k
            d = np.sqrt(((clip.pixels[k] - clip.pixels[j]) ** 2).sum(-1).mean())
            assert d < limit + 1.0, (k, j, d)
    held = [v.status for v, h in zip(res.verdicts, clip.held, strict=True) if h]
    assert held.count("kept") <= 2  # the held stretches give one view each, not 24
    # kept frames are full detections, exactly as camcal.detect gives them
    assert res.detections and all(d.ok and d.frame is not None for d in res.detections)
    frames = {f.number: f.image for f in open_source(clip.path)}
    for d in res.detections[:3]:
        ref = camcal.detect([frames[d.frame]], TARGET)[0]
        np.testing.assert_array_equal(d.pixels, ref.pixels)
    err = np.stack([d.pixels for d in res.detections]) - clip.pixels[
        [d.frame for d in res.detections]]
    # against the exact truth (small 320x240 renders of 2 x 2 samples per pixel, noise of 2
    # grey levels: 0.11 px rms measured)
    assert np.sqrt((err**2).sum(-1).mean()) < 0.15 and np.abs(err).max() < 0.4


def test_triage_is_the_same_for_any_worker_count(clip):
    a = triage(clip.path, TARGET, workers=1)
    b = triage(clip.path, TARGET, workers=2)
    assert [(v.status, v.reason) for v in a.verdicts] == [(v.status, v.reason) for v in b.verdicts]


def test_triage_options_every_and_progress(clip):
    seen = []
    res = triage(clip.path, TARGET, TriageOptions(max_blur=100.0, min_move=0.0), every=4,
                 max_frames=10, progress=lambda s: seen.append((s.frames, s.kept)))
    assert [v.number for v in res.verdicts] == list(range(0, 40, 4))
    assert seen[-1][0] == 10 and "frames/s" not in res.stats.line() and "fps" in res.stats.line()
    assert not any(v.status in ("blurred", "duplicate") for v in res.verdicts)


def test_triage_of_a_video_without_a_board(tmp_path):
    tr = board_video(tmp_path / "empty.mkv", _camera(), TARGET, n_frames=12, seed=2,
                     empty_fraction=1.0, held_fraction=0.0, blur_fraction=0.0)
    res = triage(tr.path, TARGET)
    assert res.detections == [] and res.stats.rejected == {"no board": 12}


def test_detect_of_a_video_equals_its_frames_as_arrays(clip, tmp_path):
    dets = camcal.detect(clip.path, TARGET, workers=2, max_frames=30)
    frames = [f.image for f in open_source(clip.path, max_frames=30)]
    ref = camcal.detect(frames, TARGET, workers=1)
    assert len(dets) == 30
    for k, (d, r) in enumerate(zip(dets, ref, strict=True)):
        assert d.source == f"{clip.path}#{k}" and d.frame == k
        assert d.ok == r.ok and d.reason == r.reason
        np.testing.assert_array_equal(d.pixels, r.pixels)
        np.testing.assert_array_equal(d.ids, r.ids)
    every = camcal.detect([clip.path], TARGET, every=5, max_frames=3)
    assert [d.frame for d in every] == [0, 5, 10]
    # the corners file keeps "#N" and the frame; read_gray reads the frame back
    path = tmp_path / "c.json"
    save_corners(dets, path)
    back = load_corners(path)
    assert [(d.source, d.frame) for d in back] == [(d.source, d.frame) for d in dets]
    np.testing.assert_array_equal(back[7].pixels, dets[7].pixels)
    g, why = read_gray(f"{clip.path}#7")
    assert why == "" and np.array_equal(g, frames[7])
    g, why = read_gray(f"{clip.path}#999")
    assert g is None and "no such frame" in why


def test_real_images_as_a_video(tmp_path):
    """The 13 left OpenCV samples, each held 3 frames: detection in the lossless video gives
    the corners of the images exactly; in MPEG-4 (lossy) within a tenth of a pixel."""
    left = sorted((dataset("opencv_stereo_left_right") / "images").glob("left*.jpg"))
    grey = [cv2.imread(str(p), cv2.IMREAD_GRAYSCALE) for p in left]
    ref = camcal.detect(grey, "chessboard:9x6:0.025")
    for fourcc, ext, tol in (("FFV1", "mkv", 0.0), ("mp4v", "mp4", 0.1)):
        path = tmp_path / f"left.{ext}"
        assert images_to_video(grey, path, hold=3, fourcc=fourcc) == 39
        dets = camcal.detect(path, "chessboard:9x6:0.025")
        assert len(dets) == 39
        for k, d in enumerate(dets):
            r = ref[k // 3]
            assert d.ok == r.ok, (fourcc, k)
            if r.ok:
                err = np.abs(d.pixels - r.pixels).max()
                assert err <= tol, (fourcc, k, err)


# --- the command line --------------------------------------------------------------------------


def test_cli_detect_video_triages_and_writes_frames(clip, tmp_path):
    out = tmp_path / "c.json"
    code, so, se = run("detect", clip.path, "--target", TARGET, "-o", out, "--workers", "2")
    assert code == 0, se
    doc = json.loads(out.read_text())
    srcs = [e["source"] for e in doc["detections"]]
    assert srcs and all(s.startswith(f"{clip.path}#") for s in srcs)
    assert all(e["frame"] == int(e["source"].rsplit("#", 1)[1]) for e in doc["detections"])
    assert "kept" in so and "judged 80 frame(s)" in se
    code, so, se = run("detect", clip.path, "--target", TARGET, "-o", out, "--all-frames",
                       "--every", "10")
    assert code == 0, se
    assert len(json.loads(out.read_text())["detections"]) == 8


def test_cli_bad_videos_exit_2_and_write_nothing(clip, tmp_path):
    data = open(clip.path, "rb").read()
    cut = tmp_path / "cut.mkv"
    cut.write_bytes(data[: len(data) // 2])
    junk = tmp_path / "junk.mp4"
    junk.write_bytes(b"\0junk" * 100)
    empty = board_video(tmp_path / "empty.mkv", _camera(), TARGET, n_frames=10, seed=2,
                        empty_fraction=1.0, held_fraction=0.0, blur_fraction=0.0).path
    for bad, words in ((cut, "cut.mkv#"), (junk, "junk.mp4"), (empty, "no frame to keep"),
                       (tmp_path / "none.mp4", "none.mp4 does not exist")):
        out = tmp_path / "c.json"
        for extra in ((), ("--all-frames",)):
            code, so, se = run("detect", bad, "--target", TARGET, "-o", out, *extra)
            assert code == 2, (bad, extra, se)
            lines = se.strip().splitlines()
            assert len(lines) == 1 and words in lines[0] or (
                extra and bad == empty and "no target found" in se), (bad, se)
            assert not out.exists()


def _rig_file(tmp_path, cam):
    rig = camcal.Rig({"left": cam, "right": cam},
                     {"left": camcal.Pose(np.eye(3), np.zeros(3)),
                      "right": camcal.Pose(np.eye(3), np.array([-0.1, 0.0, 0.0]))})
    path = tmp_path / "rig.yaml"
    camcal.save_rig(rig, path)
    return path


def test_cli_undistort_and_rectify_write_videos(tmp_path):
    cam = _camera(160, 120)
    src = board_video(tmp_path / "in.mkv", cam, TARGET, n_frames=9, seed=4, blur_fraction=0.0,
                      empty_fraction=0.0, held_fraction=0.0, frames_per_move=3, supersample=1)
    cam_file = tmp_path / "cam.yaml"
    camcal.save_camera(cam, cam_file)
    code, so, se = run("undistort", cam_file, src.path, "-o", tmp_path / "und")
    assert code == 0, se
    info = camcal.capture.video_info(tmp_path / "und" / "in.mkv")
    assert info.frames == 9 and info.size == (160, 120)
    other = board_video(tmp_path / "right.mkv", cam, TARGET, n_frames=9, seed=5,
                        blur_fraction=0.0, empty_fraction=0.0, held_fraction=0.0,
                        frames_per_move=3, supersample=1)
    rig = _rig_file(tmp_path, cam)
    code, so, se = run("rectify", rig, src.path, "--right", other.path, "-o", tmp_path / "rect")
    assert code == 0, se
    for name in ("in.mkv", "right.mkv"):
        info = camcal.capture.video_info(tmp_path / "rect" / name)
        assert info.frames == 9 and info.size == (160, 120)
    short = board_video(tmp_path / "short.mkv", cam, TARGET, n_frames=8, seed=6,
                        blur_fraction=0.0, empty_fraction=0.0, held_fraction=0.0,
                        frames_per_move=3, supersample=1)
    code, so, se = run("rectify", rig, src.path, "--right", short.path, "-o", tmp_path / "bad")
    assert code == 2 and "different lengths" in se and len(se.strip().splitlines()) == 1
    assert not (tmp_path / "bad").exists() or not any((tmp_path / "bad").iterdir())
