"""camcal.capture: frame addresses, sources (videos, folders, globs), bad videos, rig pairing,
the ordered bounded map, and the blur measure against exact ramps and kernels."""

from __future__ import annotations

import threading

import cv2
import numpy as np
import pytest

import camcal
from camcal.capture import (
    frame_address,
    is_video,
    open_source,
    pair_frames,
    pair_sources,
    parse_address,
    read_frame,
    video_info,
)
from camcal.capture.blur import blur_beyond, board_edge_width, grid_edges, profile_widths
from camcal.detection import Detection
from camcal.errors import InputError
from camcal.frames._stream import ordered_map
from camcal.frames.writer import VideoWriter
from camcal.synth import motion_kernel


def _frames(n, w=64, h=48, seed=0):
    rng = np.random.default_rng(seed)
    return [(rng.random((h, w)) * 255).astype(np.uint8) for _ in range(n)]


def _write(path, frames, fps=30.0, fourcc="FFV1"):
    with VideoWriter(path, fps, frames[0].shape[1::-1], fourcc=fourcc) as w:
        for f in frames:
            w.write(f)
    return path


# --- addresses ---------------------------------------------------------------------------------


@pytest.mark.parametrize("text, want", [
    ("capture.mp4#123", ("capture.mp4", 123)),
    ("a/b#c/clip.MKV#0", ("a/b#c/clip.MKV", 0)),
    ("left#7.png", ("left#7.png", None)),  # an image may hold a '#'
    ("clip.mp4#-1", ("clip.mp4#-1", None)),
    ("clip.mp4#1a", ("clip.mp4#1a", None)),
    ("clip.mp4", ("clip.mp4", None)),
])
def test_parse_address(text, want):
    assert parse_address(text) == want


def test_frame_address_round_trip():
    assert parse_address(frame_address("dir/x.avi", 42)) == ("dir/x.avi", 42)
    assert is_video("X.MOV") and not is_video("x.png") and not is_video(3)


# --- sources -----------------------------------------------------------------------------------


def test_video_frames_numbers_timestamps_and_exact_ffv1(tmp_path):
    frames = _frames(7)
    path = _write(tmp_path / "v.mkv", frames, fps=25.0)
    src = open_source(path)
    assert len(src) == 7 and video_info(path).size == (64, 48)
    got = list(src)
    assert [f.number for f in got] == list(range(7))
    assert [f.source for f in got] == [f"{path}#{k}" for k in range(7)]
    np.testing.assert_allclose([f.timestamp for f in got], np.arange(7) / 25.0, atol=1e-6)
    for f, ref in zip(got, frames, strict=True):  # FFV1 is lossless, grey in, grey out
        assert f.image.dtype == np.uint8 and np.array_equal(f.image, ref)
    for k in (0, 3, 6):  # seeking gives the frame that iterating gives
        assert np.array_equal(read_frame(f"{path}#{k}"), frames[k])


def test_every_and_max_frames(tmp_path):
    path = _write(tmp_path / "v.mkv", _frames(10))
    src = open_source(path, every=3, max_frames=3)
    assert len(src) == 3 and [f.number for f in src] == [0, 3, 6]
    assert [f.number for f in open_source(path, every=4)] == [0, 4, 8]
    with pytest.raises(InputError, match="every must be a positive integer"):
        open_source(path, every=0)
    with pytest.raises(InputError, match="max_frames"):
        open_source(path, max_frames=0)


def test_folder_and_glob_natural_order(tmp_path):
    for k in (10, 2, 1):
        cv2.imwrite(str(tmp_path / f"f{k}.png"), _frames(1, seed=k)[0])
    (tmp_path / "notes.txt").write_text("not an image")
    names = [f.source.rsplit("/", 1)[-1] for f in open_source(tmp_path)]
    assert names == ["f1.png", "f2.png", "f10.png"]
    names = [f.source.rsplit("/", 1)[-1] for f in open_source(str(tmp_path / "f*.png"))]
    assert names == ["f1.png", "f2.png", "f10.png"]
    with pytest.raises(InputError, match="no file matches"):
        open_source(str(tmp_path / "g*.png"))
    empty = tmp_path / "empty"
    empty.mkdir()
    with pytest.raises(InputError, match="holds no image or video"):
        open_source(empty)


def test_frames_are_not_held(tmp_path):
    """Iterating a video keeps no frame: the arrays handed out are freed once dropped."""
    import weakref

    path = _write(tmp_path / "v.mkv", _frames(20))
    refs = []
    for f in open_source(path):
        refs.append(weakref.ref(f.image))
        del f
    assert sum(r() is not None for r in refs) <= 1


# --- bad videos --------------------------------------------------------------------------------


def test_bad_videos_name_the_file_and_frame(tmp_path):
    with pytest.raises(InputError, match="does not exist"):
        open_source(tmp_path / "none.mp4")
    (tmp_path / "empty.mp4").write_bytes(b"")
    with pytest.raises(InputError, match="empty"):
        open_source(tmp_path / "empty.mp4")
    (tmp_path / "junk.mp4").write_bytes(b"not a video at all" * 50)
    with pytest.raises(InputError, match="junk.mp4: not a video FFmpeg can open"):
        open_source(tmp_path / "junk.mp4")
    # a truncated MP4 loses its index (moov atom at the end): it does not open
    mp4 = _write(tmp_path / "v.mp4", _frames(30), fourcc="mp4v")
    data = mp4.read_bytes()
    (tmp_path / "cut.mp4").write_bytes(data[: len(data) // 2])
    with pytest.raises(InputError, match="cut.mp4"):
        list(open_source(tmp_path / "cut.mp4"))
    # a truncated MKV opens and ends early: the error names the first missing frame
    mkv = _write(tmp_path / "v.mkv", _frames(30))
    data = mkv.read_bytes()
    (tmp_path / "cut.mkv").write_bytes(data[: len(data) // 2])
    with pytest.raises(InputError, match=r"cut\.mkv#\d+: the video ends after \d+ of the 30"):
        list(open_source(tmp_path / "cut.mkv"))
    with pytest.raises(InputError, match=r"v\.mkv#30: no such frame"):
        read_frame(f"{mkv}#30")


def test_detect_of_a_truncated_video_raises(tmp_path):
    mkv = _write(tmp_path / "v.mkv", _frames(30))
    data = mkv.read_bytes()
    (tmp_path / "cut.mkv").write_bytes(data[: len(data) // 2])
    with pytest.raises(InputError, match="cut.mkv#"):
        camcal.detect(tmp_path / "cut.mkv", "chessboard:9x6:0.03", workers=2)


# --- pairing -----------------------------------------------------------------------------------


def test_pair_by_number_and_different_lengths(tmp_path):
    a = _write(tmp_path / "a.mkv", _frames(5, seed=1))
    b = _write(tmp_path / "b.mkv", _frames(5, seed=2))
    c = _write(tmp_path / "c.mkv", _frames(6, seed=3))
    pairs = list(pair_sources({"l": a, "r": b}))
    assert [(g["l"].number, g["r"].number) for g in pairs] == [(k, k) for k in range(5)]
    with pytest.raises(InputError, match=r"different lengths: .*a\.mkv \(l\) 5, .*c\.mkv \(r\) 6"):
        next(pair_sources({"l": a, "r": c}))


def test_pair_by_time_within_max_offset(tmp_path):
    """30 fps against 15 fps: each 15 fps frame k is at 2k/30 s, so every other 30 fps frame
    has a partner at 0 s offset and the others are 1/30 s from the nearest."""
    a = _write(tmp_path / "a.mkv", _frames(10, seed=1), fps=30.0)
    b = _write(tmp_path / "b.mkv", _frames(5, seed=2), fps=15.0)
    pairs = list(pair_sources({"a": a, "b": b}, max_offset=0.01))
    assert [(g["a"].number, g["b"].number) for g in pairs] == [(0, 0), (2, 1), (4, 2), (6, 3),
                                                                 (8, 4)]
    loose = list(pair_sources({"a": a, "b": b}, max_offset=0.04))
    assert len(loose) == 10
    with pytest.raises(InputError, match="max_offset"):
        list(pair_sources({"a": a, "b": b}, max_offset=-1))


def test_pair_frames_aligns_detections():
    def d(k, src):
        return Detection(f"{src}.mp4#{k}", (4, 4), frame=k)

    out = pair_frames({"l": [d(k, "l") for k in (0, 1, 2)], "r": [d(k, "r") for k in (2, 0, 1)]})
    assert [x.frame for x in out["r"]] == [0, 1, 2]
    with pytest.raises(InputError, match=r"l\.mp4#3 \(l\)"):
        pair_frames({"l": [d(k, "l") for k in range(4)], "r": [d(k, "r") for k in range(3)]})


# --- the ordered, bounded map ------------------------------------------------------------------


def test_ordered_map_order_bound_and_errors():
    alive = {"now": 0, "max": 0}
    lock = threading.Lock()

    def items():
        for k in range(200):
            with lock:
                alive["now"] += 1
                alive["max"] = max(alive["max"], alive["now"])
            yield k

    def slow(k):
        if k % 7 == 0:
            threading.Event().wait(0.001)
        return k * k

    out = []
    for r in ordered_map(slow, items(), workers=2, depth=6):
        out.append(r)
        with lock:
            alive["now"] -= 1
    assert out == [k * k for k in range(200)]
    assert alive["max"] <= 7  # depth frames in flight, plus the one being read

    def failing():
        yield 1
        yield 2
        raise InputError("clip.mp4#2: truncated")

    got = []
    with pytest.raises(InputError, match="truncated"):
        for r in ordered_map(lambda x: x, failing(), workers=2):
            got.append(r)
    assert got == [1, 2]
    gen = ordered_map(lambda x: x, iter(range(10**9)), workers=2)
    assert next(gen) == 0
    gen.close()  # stops the threads instead of reading forever


# --- blur --------------------------------------------------------------------------------------


def _ramp_board(L: float, size=(200, 160), square=20.0):
    """An ideal axis-aligned chessboard whose vertical edges are linear ramps ``L`` px wide
    (as a motion of ``L`` px along x makes them) and horizontal edges sharp (box-filtered)."""
    w, h = size
    x = np.arange(w) + 0.5 - w / 2.0
    y = np.arange(h) + 0.5 - h / 2.0
    # area-exact square wave: the integral of the sign over a pixel, then the ramp in x

    def wave(c, width):
        xs = c[:, None] + np.linspace(-0.5, 0.5, 65)[None]
        if width > 0:
            xs = xs[..., None] + np.linspace(-width / 2, width / 2, 65)
        sign = np.where(np.floor(xs / square) % 2 == 0, 1.0, -1.0)
        return sign.mean(axis=tuple(range(1, xs.ndim)))
    img = 127.5 + 100.0 * wave(y, 0)[:, None] * wave(x, L)[None, :]
    cols = np.arange(-3, 4) * square + w / 2.0 - 0.5
    rows = np.arange(-2, 3) * square + h / 2.0 - 0.5
    px = np.stack(np.meshgrid(cols, rows), axis=-1).reshape(-1, 2)
    return img.astype(np.float32), px, (rows.size, cols.size)


@pytest.mark.parametrize("L", [3.0, 5.0, 8.0])
def test_edge_width_of_exact_ramps(L):
    img, px, (rows, cols) = _ramp_board(L)
    along_rows, along_cols = grid_edges(rows, cols)
    # the edge between two neighbours in a row is a horizontal line: sharp, as motion along x
    # leaves it; between two neighbours in a column, a vertical one: a ramp of L
    w_rows = np.nanmedian(profile_widths(img, px, along_rows))
    w_cols = np.nanmedian(profile_widths(img, px, along_cols))
    assert w_rows == pytest.approx(1.0, abs=0.05)
    assert w_cols == pytest.approx(L, rel=0.03)
    hi, lo = board_edge_width(img, px, (along_rows, along_cols))
    assert hi == pytest.approx(L, rel=0.03) and lo == pytest.approx(1.0, abs=0.05)
    assert blur_beyond(hi, 1.0) == pytest.approx(np.sqrt(L * L - 1.0), rel=0.05)


@pytest.mark.parametrize("length, angle", [(5.0, 0.0), (7.3, 30.0), (10.0, 135.0)])
def test_motion_kernel_is_a_centred_line(length, angle):
    k = motion_kernel(length, angle).astype(np.float64)
    c = (k.shape[0] - 1) / 2.0
    yy, xx = np.mgrid[: k.shape[0], : k.shape[1]] - c
    assert k.sum() == pytest.approx(1.0)
    assert (k * xx).sum() == pytest.approx(0.0, abs=1e-9)
    assert (k * yy).sum() == pytest.approx(0.0, abs=1e-9)
    a = np.radians(angle)
    along = xx * np.cos(a) + yy * np.sin(a)
    # a uniform line of this length has variance length^2 / 12 along it (and the bilinear
    # splat adds at most 1/6 px^2)
    assert (k * along**2).sum() == pytest.approx(length**2 / 12, abs=0.2)
