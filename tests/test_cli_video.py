"""``camcal calibrate`` on videos: one camera's capture triaged (the same camera as the library
gives from triage's detections), every frame with --all-frames, a rig's videos paired by frame
index and by timestamp (the same rig as from the frames as images), bad videos (exit 2, one line
naming the file and frame, nothing written), and the 13 real left images as a hand-held video
(the same camera as from the images, to 0.1 sigma)."""

from __future__ import annotations

import json
import warnings

import cv2
import numpy as np
import pytest
from _helpers import run
from _helpers import video_camera as _camera
from _shared_data import dataset

import camcal
from camcal.capture import TriageOptions, triage, triage_rig
from camcal.synth import board_video, images_to_video, random_poses, render

TARGET = "chessboard:9x6:0.03"


@pytest.fixture(scope="module")
def clip(tmp_path_factory):
    """60 frames at 320x240, lossless: moving, held, empty and blurred stretches."""
    path = tmp_path_factory.mktemp("video") / "clip.mkv"
    return board_video(path, _camera(), TARGET, n_frames=60, seed=3)


def _calibrate(dets, size):
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        return camcal.calibrate([d.object_points for d in dets], [d.pixels for d in dets], size,
                                model="opencv5", fix=("skew",))


def test_a_video_is_triaged_and_calibrated_as_the_library_does(clip, tmp_path):
    out = tmp_path / "cam.yaml"
    code, so, se = run("calibrate", clip.path, "--target", TARGET, "-o", out, "--json",
                       "--workers", "2")
    assert code == 0, se
    d = json.loads(so)
    kept = triage(clip.path, TARGET).detections
    # the informative view selection among triage's frames, in frame order
    sel = camcal.select_views(kept, (320, 240))
    chosen = [kept[i] for i in sorted(sel)]
    assert 2 < len(chosen) <= len(kept)
    assert [v["source"] for v in d["views"]] == [k.source for k in chosen]
    assert d["selection"]["sources"] == list(sel.sources)
    assert d["selection"]["n_candidates"] == len(kept) and d["selection_note"] is None
    assert all(v["source"].startswith(f"{clip.path}#") for v in d["views"])
    ref = _calibrate(chosen, (320, 240))
    cam = camcal.load_camera(out)
    np.testing.assert_array_equal(cam.params, ref.camera.params)
    truth = clip.camera
    for n, s in d["std"].items():  # and the truth within 4 sigma (the view-robust one)
        assert abs(cam[n] - truth[n]) < 4 * max(s, d["std_views"][n]), n
    # the text output says what triage did
    code, so, se = run("calibrate", clip.path, "--target", TARGET)
    assert code == 0, se
    assert "judged 60 frame(s)" in so and f"{len(kept)} kept" in so
    assert f"selection: kept {len(sel)} of {len(kept)} usable views" in so
    # --max-views caps the selection: its first views, most informative first
    code, so, se = run("calibrate", clip.path, "--target", TARGET, "--max-views", "4",
                       "--json")
    assert code == 0, se
    d = json.loads(so)
    four = camcal.select_views(kept, (320, 240), max_views=4)
    assert list(four) == list(sel)[:4]
    assert [v["source"] for v in d["views"]] == [kept[i].source for i in sorted(four)]


def test_triage_options_and_all_frames(clip, tmp_path):
    code, so, se = run("calibrate", clip.path, "--target", TARGET, "--min-move", "0",
                       "--max-blur", "100", "--json")
    assert code == 0, se
    loose = json.loads(so)["views"]
    strict = triage(clip.path, TARGET, TriageOptions(max_blur=100.0, min_move=0.0)).detections
    sel = camcal.select_views(strict, (320, 240))
    assert [v["source"] for v in loose] == [strict[i].source for i in sorted(sel)]
    code, so, se = run("calibrate", clip.path, "--target", TARGET, "--all-frames", "--every",
                       "4", "--json")
    assert code == 0, se
    views = [v["source"] for v in json.loads(so)["views"]]
    every = [d.source for d in camcal.detect(clip.path, TARGET, every=4) if d.ok]
    assert views == every and all(int(s.rsplit("#", 1)[1]) % 4 == 0 for s in views)
    assert json.loads(so)["selection"] is None
    code, so, se = run("calibrate", clip.path, "--target", TARGET, "--all-frames",
                       "--max-frames", "30", "--json")
    assert code == 0, se
    assert max(int(v["source"].rsplit("#", 1)[1]) for v in json.loads(so)["views"]) < 30


def test_frames_of_a_video_by_address(clip, tmp_path):
    """``clip.mkv#N`` as an input: those frames, read by seeking, calibrate as triage's."""
    kept = triage(clip.path, TARGET).detections
    out = tmp_path / "cam.yaml"
    code, so, se = run("calibrate", *(k.source for k in kept), "--target", TARGET, "-o", out)
    assert code == 0, se
    np.testing.assert_array_equal(camcal.load_camera(out).params,
                                  _calibrate(kept, (320, 240)).camera.params)
    code, so, se = run("calibrate", f"{clip.path}#999", "--target", TARGET)
    assert code == 2 and "no such frame" in se, se
    code, so, se = run("calibrate", str(tmp_path / "none.mkv#3"), "--target", TARGET)
    assert code == 2 and "video" in se and "does not exist" in se, se


def test_the_report_reads_a_video_calibration(clip, tmp_path):
    code, so, se = run("calibrate", clip.path, "--target", TARGET, "--json")
    assert code == 0, se
    (tmp_path / "result.json").write_text(so)
    code, so, se = run("report", tmp_path / "result.json", "-o", tmp_path / "r.html")
    assert code == 0, se
    text = (tmp_path / "r.html").read_text()
    assert "clip.mkv#" in text and 'id="kept"' in text  # the kept frames, from the JSON
    # calibrate --report: the kept frames, and where to add views next with its picture
    code, so, se = run("calibrate", clip.path, "--target", TARGET, "--report",
                       tmp_path / "c.html")
    assert code == 0, se
    text = (tmp_path / "c.html").read_text()
    assert 'id="kept"' in text and 'id="next"' in text and 'id="guidance"' in text
    sel = camcal.select_views(triage(clip.path, TARGET).detections, (320, 240))
    assert all(s.rsplit("/", 1)[-1] in text for s in sel.sources)


# --- rigs of videos --------------------------------------------------------------------------

RIGHT_FROM_LEFT = camcal.Pose.from_rvec(np.array([0.0, 0.03, 0.0]), np.array([-0.06, 0, 0]))


@pytest.fixture(scope="module")
def rig_frames(tmp_path_factory):
    """12 moments of a board seen by a stereo pair: each camera's frames as PNG images and as
    a lossless video (10 fps), and the right camera's video at 20 fps with a frame without
    the board between every two moments."""
    folder = tmp_path_factory.mktemp("rig")
    cam = _camera()
    t = camcal.targets.parse(TARGET)
    poses = random_poses(cam, t, 12, seed=11, fill=(0.4, 0.6))
    frames = {"left": [], "right": []}
    for k, pose in enumerate(poses):
        for name, p in (("left", pose), ("right", RIGHT_FROM_LEFT @ pose)):
            img = render(cam, t, p, noise=1.0, seed=100 * k + len(name), supersample=1).image
            frames[name].append(img)
            cv2.imwrite(str(folder / f"{name}{k:02d}.png"), img)
    videos = {}
    for name, imgs in frames.items():
        videos[name] = folder / f"{name}.mkv"
        images_to_video(imgs, videos[name], hold=1, fps=10.0)
    blank = np.full_like(frames["right"][0], 110)
    videos["right20"] = folder / "right20.mkv"
    images_to_video([x for img in frames["right"] for x in (img, blank)], videos["right20"],
                    hold=1, fps=20.0)
    return folder, videos


def _rig_params(d) -> dict:
    return {n: c["params"] | {"baseline": c["baseline"]} for n, c in d["cameras"].items()}


def test_a_rig_of_videos_paired_by_index_is_the_rig_of_its_frames(rig_frames, tmp_path):
    folder, v = rig_frames
    common = ("--target", TARGET, "--fix", "k3", "--json")
    code, so, se = run("calibrate", "--camera", "left", v["left"], "--camera", "right",
                       v["right"], "--all-frames", "-o", tmp_path / "rig.yaml", *common)
    assert code == 0, se
    by_video = json.loads(so)
    code, so, se = run("calibrate", "--camera", "left", folder / "left*.png", "--camera",
                       "right", folder / "right*.png", *common)
    assert code == 0, se
    by_images = json.loads(so)
    assert _rig_params(by_video) == _rig_params(by_images)  # the same bits
    assert [f["frame"] for f in by_video["frames"]] == list(range(12))
    assert by_video["cameras"]["right"]["baseline"] == pytest.approx(0.06, rel=0.02)
    assert by_video["selection"] is None  # --all-frames: every detection
    # the rig file names each frame by its address, and the corners files were written
    text = (tmp_path / "rig.yaml").read_text()
    assert "left.mkv#3" in text and (tmp_path / "rig.right.corners.json").is_file()


def test_a_rig_of_videos_is_triaged_and_its_frames_selected(rig_frames, tmp_path):
    """By default a rig's videos are triaged (triage_rig) and the kept moments selected
    (select_views, every camera's view of each): the frames, the rig file and the corners
    files hold the selection; --max-views caps it."""
    folder, v = rig_frames
    common = ("--target", TARGET, "--fix", "k3", "--json")
    kept = triage_rig({n: str(v[n]) for n in ("left", "right")}, TARGET).views
    numbers = [d.frame for d in kept["left"]]
    for cap in (None, 5):
        extra = () if cap is None else ("--max-views", str(cap))
        out = tmp_path / f"rig{cap}.yaml"
        code, so, se = run("calibrate", "--camera", "left", v["left"], "--camera", "right",
                           v["right"], *extra, "-o", out, *common)
        assert code == 0, se
        got = json.loads(so)
        sel = camcal.select_views(kept, model="opencv5", fix=("skew", "k3"), max_views=cap)
        assert got["selection"]["n_candidates"] == len(numbers)
        assert [f["frame"] for f in got["frames"]] == [numbers[i] for i in sorted(sel)]
        ref = camcal.calibrate_rig({n: [d[i] for i in sorted(sel)] for n, d in kept.items()},
                                   fix=("skew", "k3"))
        np.testing.assert_array_equal(camcal.load_rig(out).cameras["right"].params,
                                      ref.cameras["right"].params)
        assert len(camcal.load_corners(out.with_name(f"{out.stem}.right.corners.json"))) \
            == len(sel)
    code, so, se = run("calibrate", "--camera", "left", v["left"], "--camera", "right",
                       v["right"], "--target", TARGET, "--fix", "k3")
    assert code == 0 and "judged 12 frame(s)" in so and "selection: kept" in so, so


def test_triage_of_a_rig_leaves_out_blurred_views_and_repeated_moments(rig_frames, tmp_path):
    """A right camera's frame smeared by motion: its view of that moment is left out, the
    left one kept; the pair held still for three more frames: those moments are repeats."""
    folder, v = rig_frames
    imgs = {n: [cv2.imread(str(folder / f"{n}{k:02d}.png"), cv2.IMREAD_GRAYSCALE)
                for k in range(12)] for n in ("left", "right")}
    from camcal.synth import motion_kernel

    imgs["right"][5] = cv2.filter2D(imgs["right"][5], -1, motion_kernel(9.0, 30.0))
    for n in imgs:
        imgs[n] += [imgs[n][0]] * 3
    paths = {n: tmp_path / f"{n}.mkv" for n in imgs}
    for n in imgs:
        images_to_video(imgs[n], paths[n], hold=1, fps=10.0)
    r = triage_rig({n: str(p) for n, p in paths.items()}, TARGET)
    status = [{n: x.status for n, x in m.items()} for m in r.verdicts]
    assert status[5]["right"] == "blurred" and status[5]["left"] == "kept"
    assert "motion blur" in r.verdicts[5]["right"].reason
    assert all(status[k] == {"left": "duplicate", "right": "duplicate"} for k in (12, 13, 14))
    assert r.stats.rejected.get("duplicate") == 3 and r.stats.frames == 15
    numbers = [d.frame for d in r.views["left"]]
    k5 = numbers.index(5)
    assert r.views["left"][k5].ok and not r.views["right"][k5].ok
    assert "blur" in r.views["right"][k5].reason
    # the kept views are the full detections of their frames
    one = camcal.detect(str(paths["left"]), TARGET)
    for d in r.views["left"]:
        np.testing.assert_array_equal(d.pixels, one[d.frame].pixels)


def test_a_rig_of_videos_paired_by_timestamp(rig_frames, tmp_path):
    folder, v = rig_frames
    common = ("--target", TARGET, "--fix", "k3", "--json")
    code, so, se = run("calibrate", "--camera", "left", v["left"], "--camera", "right",
                       v["right20"], "--max-offset", "0.001", "--all-frames", *common)
    assert code == 0, se
    by_time = json.loads(so)
    code, so, se = run("calibrate", "--camera", "left", folder / "left*.png", "--camera",
                       "right", folder / "right*.png", *common)
    assert code == 0, se
    assert _rig_params(by_time) == _rig_params(json.loads(so))
    # frame k of the left video with frame 2k of the right one (None: the board not found)
    sources = [f["sources"]["right"] for f in by_time["rig_file"]["calibration"]["frames"]]
    assert len(sources) == 12 and sum(s is not None for s in sources) >= 9
    assert all(s in (None, f"{v['right20']}#{2 * k}") for k, s in enumerate(sources))


def _assert_bad(args, words, written, tmp_path):
    code, so, se = run(*args)
    lines = se.strip().splitlines()
    assert code == 2, (args, se)
    assert len(lines) == 1 and all(w in lines[0] for w in words), (words, se)
    for p in written:
        assert not p.exists(), p


def test_bad_videos_exit_2_name_the_file_and_write_nothing(clip, rig_frames, tmp_path):
    data = open(clip.path, "rb").read()
    cut = tmp_path / "cut.mkv"
    cut.write_bytes(data[: len(data) // 2])
    junk = tmp_path / "junk.mp4"
    junk.write_bytes(b"\0junk" * 100)
    empty = board_video(tmp_path / "empty.mkv", _camera(), TARGET, n_frames=10, seed=2,
                        empty_fraction=1.0, held_fraction=0.0, blur_fraction=0.0).path
    out, report = tmp_path / "cam.yaml", tmp_path / "r.html"
    files = ("-o", out, "--report", report)
    for bad, words in ((cut, ["cut.mkv#", "truncated"]), (junk, ["junk.mp4"]),
                       (empty, ["empty.mkv", "no frame to keep"]),
                       (tmp_path / "none.mp4", ["none.mp4 does not exist"])):
        _assert_bad(("calibrate", bad, "--target", TARGET, *files), words, (out, report),
                    tmp_path)
    _assert_bad(("calibrate", cut, "--target", TARGET, "--all-frames", *files),
                ["cut.mkv#", "truncated"], (out, report), tmp_path)
    _assert_bad(("calibrate", empty, "--target", TARGET, "--all-frames", *files),
                ["empty.mkv", "no target found"], (out, report), tmp_path)
    folder, v = rig_frames
    rig = tmp_path / "rig.yaml"
    _assert_bad(("calibrate", "--camera", "left", v["left"], "--camera", "right", v["right20"],
                 "--target", TARGET, "-o", rig, "--report", report),
                ["different lengths", "left.mkv", "right20.mkv"],
                (rig, report, tmp_path / "rig.left.corners.json"), tmp_path)
    _assert_bad(("calibrate", "--camera", "left", v["left"], "--camera", "right", cut,
                 "--target", TARGET, "-o", rig), ["cut.mkv"], (rig,), tmp_path)
    _assert_bad(("calibrate", "--camera", "left", v["left"], "--camera", "right",
                 folder / "right*.png", "--target", TARGET, "-o", rig),
                ["every camera of the rig a video"], (rig,), tmp_path)


@pytest.mark.parametrize("fourcc, ext, tolerance", [("MJPG", "avi", 0.1), ("FFV1", "mkv", 0.0)])
def test_the_real_images_as_a_hand_held_video(tmp_path, fourcc, ext, tolerance):
    """The 13 left OpenCV samples, each held 5 frames in a video: the same camera as from the
    images, every parameter within 0.1 of its sigma through a lossy codec (Motion JPEG), the
    same bits through a lossless one (FFV1). Triage keeps one frame per held image with
    --min-move 10; its default (5 % of the diagonal, 40 px here) also drops 4 of the 13 views,
    whose boards lie within 40 px of another's. (MPEG-4 part 2 at OpenCV's default bit rate
    moves fx by 0.21 sigma: its compression changes the corners, the pipeline does not.)"""
    left = sorted((dataset("opencv_stereo_left_right") / "images").glob("left*.jpg"))
    spec = "chessboard:9x6:0.025"
    video = tmp_path / f"left.{ext}"
    assert images_to_video(left, video, hold=5, fourcc=fourcc) == 65
    code, so, se = run("calibrate", *left, "--target", spec, "--json")
    assert code == 0, se
    ref = json.loads(so)
    code, so, se = run("calibrate", video, "--target", spec, "--min-move", "10", "--json")
    assert code == 0, se
    got = json.loads(so)
    assert [v["source"] for v in got["views"]] == [f"{video}#{5 * k}" for k in range(13)]
    for n, s in ref["std"].items():
        diff = got["camera"]["parameters"][n] - ref["camera"]["parameters"][n]
        assert abs(diff) <= tolerance * s, (n, diff / s)
