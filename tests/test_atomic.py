"""Every file camcal writes is whole or absent: for each public writer (camera, corners, rig,
report, video, the guidance's picture) a failure at each step of the one atomic writer (the
bytes themselves half written, the flush to disk, the rename, an interrupt) leaves the old file
byte for byte and no temporary file beside it, and raises camcal's own error (the interrupt
passes through unchanged)."""

from __future__ import annotations

import errno
import os

import numpy as np
import pytest
from test_report import make_rig, make_scene

import camcal
from camcal import io
from camcal.errors import InputError
from camcal.frames.writer import VideoWriter

CAM = camcal.Camera("opencv5", K=[[800.0, 0, 320], [0, 805.0, 240], [0, 0, 1]],
                    dist=[-0.2, 0.05, 0.001, -0.002, 0.01], image_size=(640, 480))


@pytest.fixture(scope="module")
def scene():
    result, dets, _ = make_scene(n_views=8, bad_corners=0, bad_view=False)
    rig, _ = make_rig(n_frames=8)
    return result, dets, rig


def _writers(scene):
    result, dets, rig = scene
    return {
        "camera": lambda p: io.save_camera(CAM, p),
        "corners": lambda p: camcal.save_corners(dets, p),
        "rig": lambda p: io.save_rig(rig.rig, p),
        "report": lambda p: camcal.report.write_report(result, p),
    }


def _undated(text: bytes) -> bytes:
    """A file without its ``date:`` stamp (to the second: two writes a second apart differ
    there and nowhere else)."""
    return b"".join(ln for ln in text.splitlines(keepends=True) if not ln.startswith(b"date: "))


_NAMES = {"camera": "cam.yaml", "corners": "corners.json", "rig": "rig.yaml",
          "report": "report.html"}


class _HalfWriter:
    """A file object whose ``write`` puts half the bytes on disk, then fails as a full disk
    (or is interrupted)."""

    def __init__(self, fh, exc):
        self._fh, self._exc = fh, exc

    def write(self, data):
        self._fh.write(bytes(data)[: len(data) // 2])
        self._fh.flush()
        raise self._exc

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self._fh.close()

    def __getattr__(self, name):
        return getattr(self._fh, name)


def _break(monkeypatch, step):
    real_fdopen = os.fdopen
    if step == "write":
        monkeypatch.setattr(os, "fdopen", lambda *a, **k: _HalfWriter(
            real_fdopen(*a, **k), OSError(errno.ENOSPC, "No space left on device")))
    elif step == "interrupt":
        monkeypatch.setattr(os, "fdopen", lambda *a, **k: _HalfWriter(
            real_fdopen(*a, **k), KeyboardInterrupt()))
    elif step == "fsync":
        def fsync(fd):
            raise OSError(errno.EIO, "Input/output error")

        monkeypatch.setattr(os, "fsync", fsync)
    elif step == "rename":
        def replace(a, b):
            raise OSError(errno.EXDEV, "Invalid cross-device link")

        monkeypatch.setattr(os, "replace", replace)


@pytest.mark.parametrize("step", ["write", "fsync", "rename", "interrupt"])
@pytest.mark.parametrize("writer", ["camera", "corners", "rig", "report"])
def test_a_failed_write_keeps_the_old_file_and_leaves_no_temporary(scene, tmp_path,
                                                                   monkeypatch, writer, step):
    write = _writers(scene)[writer]
    p = tmp_path / _NAMES[writer]
    write(p)
    before = p.read_bytes()
    assert before  # the writer wrote something to compare with
    p.write_bytes(b"the old file\n")
    with monkeypatch.context() as m:
        _break(m, step)
        expected = KeyboardInterrupt if step == "interrupt" else InputError
        with pytest.raises(expected) as e:
            write(p)
    if step != "interrupt":
        assert str(p) in str(e.value) and "cannot write" in str(e.value)
    assert p.read_bytes() == b"the old file\n"
    assert sorted(x.name for x in tmp_path.iterdir()) == [p.name]
    write(p)  # and the writer works again once the disk does (a report carries its time)
    after = p.read_bytes()
    assert _undated(after) == _undated(before) if writer != "report" else (
        after[:1000] == before[:1000] and abs(len(after) - len(before)) < 100)


@pytest.mark.parametrize("writer", ["camera", "corners", "rig", "report"])
def test_a_failed_first_write_leaves_nothing(scene, tmp_path, monkeypatch, writer):
    p = tmp_path / _NAMES[writer]
    with monkeypatch.context() as m:
        _break(m, "write")
        with pytest.raises(InputError):
            _writers(scene)[writer](p)
    assert list(tmp_path.iterdir()) == []


def _frames(n=5):
    rng = np.random.default_rng(0)
    return [rng.integers(0, 255, (48, 64), dtype=np.uint8) for _ in range(n)]


def test_video_writer_failing_midway_leaves_the_old_video(tmp_path):
    p = tmp_path / "out.avi"
    p.write_bytes(b"old video")
    with pytest.raises(RuntimeError, match="decoder died"), VideoWriter(p, 10, (64, 48)) as w:
        for k, f in enumerate(_frames()):
            if k == 3:
                raise RuntimeError("decoder died")
            w.write(f)
    assert p.read_bytes() == b"old video"
    assert sorted(x.name for x in tmp_path.iterdir()) == ["out.avi"]


def test_video_writer_failing_rename_leaves_no_temporary(tmp_path, monkeypatch):
    p = tmp_path / "out.avi"
    p.write_bytes(b"old video")
    w = VideoWriter(p, 10, (64, 48))
    for f in _frames():
        w.write(f)

    def replace(a, b):
        raise OSError(errno.EXDEV, "Invalid cross-device link")

    monkeypatch.setattr(os, "replace", replace)
    with pytest.raises(InputError, match="cannot write .*out.avi"):
        w.close()
    monkeypatch.undo()
    assert p.read_bytes() == b"old video"
    assert sorted(x.name for x in tmp_path.iterdir()) == ["out.avi"]


def test_video_writer_wrong_frame_leaves_nothing(tmp_path):
    p = tmp_path / "out.mkv"
    with pytest.raises(InputError, match="frame 2 is 32x48"), VideoWriter(p, 10, (64, 48)) as w:
        for f in _frames(2) + [np.zeros((48, 32), np.uint8)]:
            w.write(f)
    assert list(tmp_path.iterdir()) == []


def test_guidance_picture_is_written_atomically(tmp_path, monkeypatch):
    result, dets, _ = make_scene(n_views=8, bad_corners=0, bad_view=False)
    g = camcal.guide(result, dets[0].target)
    p = tmp_path / "next.png"
    p.write_bytes(b"old picture")
    with monkeypatch.context() as m:
        _break(m, "rename")
        with pytest.raises(InputError, match="cannot write"):
            g.picture(p)
    assert p.read_bytes() == b"old picture"
    assert sorted(x.name for x in tmp_path.iterdir()) == ["next.png"]
    g.picture(p)
    assert p.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
