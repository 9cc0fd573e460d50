"""camcal live without a browser: the session keeps and calibrates what the offline pipeline
does on the same video, frames are dropped (never queued) for triage and for slow pages, one
calibration at a time, the corners file survives a stop, and every way to fail is one line
with exit code 2. The page in a real browser is tests/test_live_browser.py."""

from __future__ import annotations

import asyncio
import json
import os
import signal
import socket
import struct
import subprocess
import sys
import threading
import time
import urllib.request
import warnings

import cv2
import numpy as np
import pytest

pytest.importorskip("aiohttp", reason="camcal live's server needs the live extra (aiohttp)")

from _helpers import run
from _helpers import video_camera as _camera

import camcal  # noqa: E402
from camcal.capture import Frame, select_views, triage  # noqa: E402
from camcal.detection import load_corners  # noqa: E402
from camcal.live import open_replay  # noqa: E402
from camcal.live.server import LiveServer  # noqa: E402
from camcal.live.session import TRIAGE_QUEUE, Session, _Feed  # noqa: E402
from camcal.synth import board_video  # noqa: E402

TARGET = "chessboard:9x6:0.03"


def make_clip(folder):
    """100 frames at 320x240, 15 frames/s (6.7 s), lossless."""
    return board_video(folder / "clip.mkv", _camera(), TARGET, n_frames=100, seed=2, fps=15.0)


def library_pipeline(path):
    """The library pipeline on the file: triage, select_views, calibrate (the chosen views in
    the order chosen)."""
    r = triage(path, TARGET)
    sel = select_views(r.detections)
    d = [r.detections[i] for i in sel]
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")  # the model-error advice on these renders: not tested
        res = camcal.calibrate([x.object_points for x in d], [x.pixels for x in d],
                               r.image_size)
    return r, res


@pytest.fixture(scope="module")
def clip(tmp_path_factory):
    return make_clip(tmp_path_factory.mktemp("live"))


@pytest.fixture(scope="module")
def offline(clip):
    return library_pipeline(clip.path)


def _wait(pred, timeout=60.0, step=0.05):
    t0 = time.monotonic()
    while time.monotonic() - t0 < timeout:
        if pred():
            return True
        time.sleep(step)
    return False


def _why(s) -> str:
    """What a session that did not finish shows: whether it ended, how far it got, its
    threads' errors."""
    st = s.state()
    keys = ("judged", "seen", "boards", "kept", "fps", "error", "errors", "calibration_error")
    return f"ended={s.ended} " + ", ".join(f"{k}={st[k]!r}" for k in keys if k in st)


@pytest.fixture(scope="module")
def replayed(clip, tmp_path_factory):
    """A session over the clip as fast as triage takes it, run to the end of the stream."""
    out = tmp_path_factory.mktemp("live-out")
    s = Session(open_replay(clip.path, realtime=False), TARGET, output=out / "camera.yaml",
                report=out / "camera.html", save_corners=out / "corners.json",
                analysis_interval=0.2)
    s.start()
    assert _wait(lambda: s.ended and s.state()["judged"] == 100, 180), _why(s)
    yield s, out
    s.stop()


def test_session_keeps_what_triage_keeps(replayed, offline):
    s, _ = replayed
    r, _ = offline
    st = s.state()
    assert st["frames"] == 100 and st["judged"] == 100 and st["triage_skipped"] == 0
    assert st["ended"] == "the stream ended after 100 frames"
    dets = s.detections()
    assert [d.source for d in dets] == [d.source for d in r.detections]
    for a, b in zip(dets, r.detections, strict=True):
        np.testing.assert_array_equal(a.pixels, b.pixels)
    assert st["boards"] == r.stats.boards and st["candidates"] == r.stats.kept


def test_guidance_runs_as_views_arrive(replayed):
    s, _ = replayed
    assert _wait(lambda: (s.state()["progress"] or {}).get("n_candidates") == 8 or
                 (s.state()["progress"] or {}).get("n_candidates") == len(s.detections()))
    p = s.state()["progress"]
    assert p["message"] == "" and p["worst_px"] > 0 and p["rms_px"] < 0.2
    assert len(p["suggestions"]) == 3
    w, h = s.image_size
    for sg in p["suggestions"]:
        o = np.array(sg["outline"])
        assert o.shape[1] == 2 and (o[:, 0] > 0).all() and (o[:, 0] < w).all()
        assert (o[:, 1] > 0).all() and (o[:, 1] < h).all() and sg["description"]
    assert set(p["chosen"]) <= set(range(len(s.detections())))


def test_calibrate_equals_the_library_pipeline(replayed, offline):
    s, out = replayed
    _, ref = offline
    summ = s.calibrate()
    cam = camcal.load_camera(out / "camera.yaml")
    std = ref.std
    for name, v, a in zip(cam.param_names, cam.params, ref.camera.params, strict=True):
        if name in std:
            assert abs(v - a) <= 0.1 * std[name], (name, v, a, std[name])
    d = summ.to_dict()
    assert d["rms_px"] == pytest.approx(ref.rms, rel=1e-6)
    assert (out / "camera.html").stat().st_size > 10_000
    assert {p["name"] for p in d["params"]} == set(cam.param_names)


def test_corners_file_holds_the_kept_views(replayed):
    s, out = replayed
    s._write_corners(force=True)
    back = load_corners(out / "corners.json")
    assert [d.source for d in back] == [d.source for d in s.detections()]


def test_keep_by_hand(replayed):
    s, _ = replayed
    kept = {d.source for d in s.detections()}
    recent = [c.frame for c in s.cameras["camera"].recent]
    a = next(f for f in reversed(recent) if f.source in kept) if any(
        f.source in kept for f in recent) else None
    if a is not None:
        assert s.keep(a.number) == f"frame {a.number} is kept already"
    n = len(s.detections())
    for f in reversed(recent):
        if f.source not in kept:
            msg = s.keep(f.number)
            if msg.startswith("kept"):
                assert msg == f"kept frame {f.number} by hand"
                assert len(s.detections()) == n + 1 and s.state()["manual"] == 1
                break
            assert "not kept" in msg
    else:
        pytest.fail("no recent frame with a board to keep by hand")


def test_the_pictures_corners_against_the_truth():
    from camcal.live import preview
    from camcal.synth import random_poses, render
    from camcal.targets import parse

    cam, t = _camera(640, 480), parse(TARGET)
    for pose in random_poses(cam, t.object_points, 4, seed=5):
        r = render(cam, t, pose, noise=2.0)
        found = preview.corners(r.image, t)
        assert found is not None and found.shape == (54, 2)
        # the coarse corners, in either of the grid's orders: each within a pixel of the truth
        d = np.sqrt(((found[:, None] - r.pixels[None]) ** 2).sum(-1)).min(axis=1)
        assert d.max() < 1.0, d.max()
    empty = np.full((480, 640), 128, np.uint8)
    assert preview.corners(empty, t) is None


def test_near_the_suggested_pose():
    from camcal.live import preview
    from camcal.targets import parse

    cam, t = _camera(640, 480), parse(TARGET)
    pose = camcal.Pose.from_rvec(np.array([0.2, -0.3, 0.05]), np.array([-0.12, -0.08, 0.5]))
    at = cam.project(t.object_points, pose)
    assert preview.distance_to(at, at) == 0.0
    # the board seen upside down at the same pose: no correspondence needed
    assert preview.nearness(at[::-1], at, (640, 480)) == {"px": 0.0, "near": True, "score": 1.0}
    # moved by one square (about 30 px here): the centroids say so, the corners alone would not
    step = at[1] - at[0]
    moved = preview.nearness(at + 3 * step, at, (640, 480))
    assert not moved["near"] and moved["px"] > 0.06 * 800
    near = preview.nearness(at + 0.5 * step, at, (640, 480))
    assert near["near"] and 0 < near["score"] < 1
    assert preview.nearness(None, at, (640, 480)) is None
    assert preview.nearness(at, None, (640, 480)) is None
    # part of the board: still measured against the whole suggestion
    part = preview.nearness(at[:20], at, (640, 480))
    assert part is not None and part["px"] > 0


def test_a_camera_through_videocapture(clip):
    """open_camera takes what VideoCapture opens: here the clip's path, which it reads as it
    reads a stream (colour frames, no pacing by the session): the session sees the frames in
    colour, judges those triage can take and ends with the stream."""
    from camcal.live import open_camera

    src = open_camera(str(clip.path))
    assert src.name == f"camera {clip.path}" and src.image_size == (320, 240)
    first = next(iter(src))
    assert first.colour is not None and first.colour.shape == (240, 320, 3)
    assert first.frame.image.shape == (240, 320) and first.frame.source == "clip.mkv#0"
    src.close()
    s = Session(open_camera(str(clip.path)), TARGET)
    s.start()
    try:
        assert _wait(lambda: s.ended and s.state()["judged"] + s.state()["triage_skipped"]
                     == 100, 60), s.state()
        st = s.state()
        assert st["ended"] == "the stream ended after 100 frames" and st["candidates"] >= 3
    finally:
        s.stop()


class _MjpegCamera:
    """An HTTP camera on this machine: ``n`` JPEG frames as multipart/x-mixed-replace (what
    IP cameras and mjpg-streamer serve), then the stream ends."""

    def __init__(self, n: int = 30):
        from aiohttp import web

        async def stream(request):
            resp = web.StreamResponse(headers={
                "Content-Type": "multipart/x-mixed-replace; boundary=frame"})
            await resp.prepare(request)
            for k in range(n):
                img = np.full((240, 320, 3), 40 + 5 * k, np.uint8)
                img[100:140, 10 + 5 * k:50 + 5 * k] = (0, 0, 255)
                jpeg = cv2.imencode(".jpg", img)[1].tobytes()
                await resp.write(b"--frame\r\nContent-Type: image/jpeg\r\nContent-Length: "
                                 + str(len(jpeg)).encode() + b"\r\n\r\n" + jpeg + b"\r\n")
                await asyncio.sleep(0.02)
            return resp

        async def main():
            app = web.Application()
            app.router.add_get("/stream.mjpg", stream)
            runner = web.AppRunner(app)
            await runner.setup()
            await web.TCPSite(runner, "127.0.0.1", 0).start()
            self.url = f"http://127.0.0.1:{runner.addresses[0][1]}/stream.mjpg"
            self.stop = asyncio.Event()
            self.loop = asyncio.get_running_loop()
            ready.set()
            await self.stop.wait()
            await runner.cleanup()

        ready = threading.Event()
        self.thread = threading.Thread(target=lambda: asyncio.run(main()), daemon=True)
        self.thread.start()
        assert ready.wait(20)

    def close(self):
        self.loop.call_soon_threadsafe(self.stop.set)
        self.thread.join(10)


def test_a_stream_url(tmp_path):
    """A camera streaming over HTTP, opened by its URL; it ends after 30 frames: the session
    keeps the page's state and says so."""
    from camcal.live import open_camera

    cam = _MjpegCamera(30)
    try:
        src = open_camera(cam.url)
        assert src.image_size == (320, 240) and src.name == f"camera {cam.url}"
        s = Session(src, TARGET)
        s.start()
        assert _wait(lambda: s.ended, 30)
        st = s.state()
        assert st["ended"] == "the stream ended after 30 frames" and st["frames"] == 30
        assert st["boards"] == 0 and st["judged"] + st["triage_skipped"] == 30
        assert s.cameras["camera"].latest.colour[120, 175, 2] > 200  # red
        s.stop()
    finally:
        cam.close()


#: The rig of the tests: right = 5 cm to the right of left, turned by 2 degrees.
RIGHT_FROM_LEFT = camcal.Pose.from_rvec(np.radians([0.0, 2.0, 0.0]), np.array([-0.05, 0, 0]))


def make_rig_clips(folder, n_poses: int = 14, hold: int = 5):
    """Two lossless videos of one board seen by a rig (left and right), in step: each pose
    held ``hold`` frames, 15 frames/s."""
    from camcal.synth import images_to_video, random_poses, render
    from camcal.targets import parse

    cam, t = _camera(), parse(TARGET)
    poses = random_poses(cam, t.object_points, n_poses, seed=11, fill=(0.35, 0.5))
    left = [render(cam, t, p, noise=1.0, seed=k).image for k, p in enumerate(poses)]
    right = [render(cam, t, RIGHT_FROM_LEFT @ p, noise=1.0, seed=50 + k).image
             for k, p in enumerate(poses)]
    paths = {"left": folder / "left.mkv", "right": folder / "right.mkv"}
    for name, imgs in (("left", left), ("right", right)):
        images_to_video(imgs, paths[name], hold=hold, fps=15.0, fourcc="FFV1")
    return paths, cam


@pytest.fixture(scope="module")
def rig_clips(tmp_path_factory):
    return make_rig_clips(tmp_path_factory.mktemp("live-rig"))


def test_a_rig(rig_clips, tmp_path):
    """Two cameras replayed in step: a view of the rig per pose, each camera's detection of
    that moment (both cameras' frames of one moment), calibrate_rig's extrinsics near the
    truth, a rig file and one corners file per camera."""
    paths, cam = rig_clips
    srcs = {n: open_replay(p, realtime=False) for n, p in paths.items()}
    s = Session(srcs, TARGET, output=tmp_path / "rig.yaml", report=tmp_path / "rig.html",
                save_corners=tmp_path / "corners.json", analysis_interval=0.2)
    s.start()
    try:
        assert _wait(lambda: s.ended and s.state()["judged"] == 70, 180), _why(s)
        dets = s.detections()
        assert set(dets) == {"left", "right"} and len(dets["left"]) == len(dets["right"])
        n = len(dets["left"])
        assert 12 <= n <= 14  # one view per pose held still
        for a, b in zip(dets["left"], dets["right"], strict=True):
            assert a is not None or b is not None
            if a is not None and b is not None:
                assert a.frame == b.frame and a.source.startswith(str(paths["left"]))
                assert b.source == f"{paths['right']}#{b.frame}"
        both = sum(a is not None and b is not None for a, b in zip(*dets.values(),
                                                                    strict=True))
        assert both >= 10
        st = s.state()
        assert [c["name"] for c in st["cameras"]] == ["left", "right"] and st["rig"]
        summ = s.calibrate().to_dict()
        assert [c["name"] for c in summ["cameras"]] == ["left", "right"]
        rig = camcal.load_rig(tmp_path / "rig.yaml")
        pose = rig.pose("left", "right")  # right_from_left
        assert np.allclose(pose.t, RIGHT_FROM_LEFT.t, atol=2e-3), pose.t
        assert np.allclose(pose.R, RIGHT_FROM_LEFT.R, atol=2e-3)
        tx = next(p for p in summ["cameras"][1]["params"] if p["name"] == "tx")
        assert tx["value"] == pytest.approx(-0.05, abs=2e-3) and tx["std"] > 0
        assert (tmp_path / "rig.html").stat().st_size > 10_000
        s._write_corners(force=True)
        for name in ("left", "right"):
            back = load_corners(tmp_path / f"corners.{name}.json")
            assert len(back) == sum(d is not None for d in dets[name])
        p = s.state()["progress"]
        assert p["suggestions"] and set(p["suggestions"][0]["outlines"]) <= {"left", "right"}
    finally:
        s.stop()


def test_a_paced_source_drops_frames_for_triage():
    stop = threading.Event()
    feed = _Feed(TRIAGE_QUEUE, block=False, stop=stop)
    for k in range(100):
        feed.put(Frame(k, k / 30, None, k))
    assert feed.q.qsize() == TRIAGE_QUEUE and feed.dropped == 100 - TRIAGE_QUEUE
    feed.end()
    got = [f.number for f in feed]
    assert got == list(range(100 - TRIAGE_QUEUE + 1, 100))  # the oldest made room for the end
    assert feed.dropped == 100 - TRIAGE_QUEUE + 1


def test_a_replay_as_fast_as_possible_loses_no_frame_at_its_end():
    """The end of a blocking feed waits behind the last frame when triage is behind (it used
    to drop the oldest frame to make room, so a loaded machine judged 99 of 100 frames)."""
    stop = threading.Event()
    feed = _Feed(TRIAGE_QUEUE, block=True, stop=stop)
    got = []

    def producer():
        for k in range(3 * TRIAGE_QUEUE):
            feed.put(Frame(k, k / 30, None, k))
        feed.end()

    t = threading.Thread(target=producer)
    t.start()
    _wait(lambda: feed.q.full(), 10)
    time.sleep(0.2)  # the producer now waits with the queue full, the end still to come
    for f in feed:
        got.append(f.number)
        time.sleep(0.002)  # a slow triage
    t.join(10)
    assert got == list(range(3 * TRIAGE_QUEUE)) and feed.dropped == 0
    # stopping: the end marker does not wait for a triage that has stopped reading
    stop2 = threading.Event()
    full = _Feed(TRIAGE_QUEUE, block=True, stop=stop2)
    for k in range(TRIAGE_QUEUE):
        full.put(Frame(k, k / 30, None, k))
    stop2.set()
    full.end()
    assert [f.number for f in full] == list(range(1, TRIAGE_QUEUE))


# --- the server, in a thread of this process ------------------------------------------------
class _Running:
    """A LiveServer on a free port, its loop in a thread."""

    def __init__(self, session: Session):
        self.session = session
        self.ready = threading.Event()
        self.thread = threading.Thread(target=lambda: asyncio.run(self._main()), daemon=True)
        self.thread.start()
        assert self.ready.wait(30)
        self.url = self.server.url

    async def _main(self):
        self.loop = asyncio.get_running_loop()
        self.stop_event = asyncio.Event()
        self.server = LiveServer(self.session, "127.0.0.1", 0)
        await self.server.start()
        self.session.start()
        self.ready.set()
        await self.stop_event.wait()
        await self.server.close()

    def close(self):
        self.loop.call_soon_threadsafe(self.stop_event.set)
        self.thread.join(20)
        self.session.stop()


def _get(url):
    with urllib.request.urlopen(url, timeout=10) as r:
        return r.status, r.read()


def _post(url, body=b"{}"):
    req = urllib.request.Request(url, data=body, method="POST",
                                 headers={"Content-Type": "application/json"})
    try:
        with urllib.request.urlopen(req, timeout=30) as r:
            return r.status, json.loads(r.read())
    except urllib.error.HTTPError as e:
        return e.code, json.loads(e.read())


@pytest.fixture
def served(clip, tmp_path):
    s = Session(open_replay(clip.path, realtime=True), TARGET, output=tmp_path / "camera.yaml",
                report=tmp_path / "camera.html", analysis_interval=0.5)
    r = _Running(s)
    yield r
    r.close()


async def _client(url, pause, seconds, out):
    import aiohttp

    async with aiohttp.ClientSession() as http, http.ws_connect(url + "ws") as ws:
        t0 = time.monotonic()
        while time.monotonic() - t0 < seconds:
            try:
                msg = await ws.receive(timeout=0.5)
            except TimeoutError:
                continue
            if msg.type == aiohttp.WSMsgType.BINARY:
                n = struct.unpack(">I", msg.data[:4])[0]
                head = json.loads(msg.data[4:4 + n])
                assert msg.data[4 + n:4 + n + 2] == b"\xff\xd8"  # a JPEG
                out["frames"].append(head["number"])
                await asyncio.sleep(pause)
                await ws.send_str(json.dumps({"ack": head["seq"]}))
            elif msg.type == aiohttp.WSMsgType.TEXT:
                m = json.loads(msg.data)
                if m["type"] == "state":
                    out["states"] += 1
                    out.setdefault("you", m.get("you"))


def test_a_slow_page_gets_fewer_frames_not_late_ones(served):
    """A page that acknowledges a frame a third of a second late gets three frames a second,
    each the latest; a socket that never reads gets one frame and holds at most that one on
    the server; a quick page meanwhile gets every frame the preview prepares."""
    url = served.url
    stalled = socket.create_connection(("127.0.0.1", served.server.port))
    stalled.setsockopt(socket.SOL_SOCKET, socket.SO_RCVBUF, 4096)
    stalled.sendall(b"GET /ws HTTP/1.1\r\nHost: x\r\nUpgrade: websocket\r\nConnection: Upgrade"
                    b"\r\nSec-WebSocket-Key: dGhlIHNhbXBsZSBub25jZQ==\r\nSec-WebSocket-Version:"
                    b" 13\r\n\r\n")
    fast, slow = {"frames": [], "states": 0}, {"frames": [], "states": 0}

    async def both():
        await asyncio.gather(_client(url, 0.0, 3.0, fast), _client(url, 0.33, 3.0, slow))

    asyncio.run(both())
    st = json.loads(_get(url + "state.json")[1])
    stalled.close()
    assert len(slow["frames"]) <= 3.0 / 0.33 + 2
    assert len(fast["frames"]) >= 2 * len(slow["frames"])
    # the slow page's frames are the latest ones: the source moved on between two of them
    gaps = np.diff(slow["frames"])
    assert (gaps >= 2).all(), slow["frames"]
    assert fast["states"] >= 3 and slow["states"] >= 3
    stalled_c = [c for c in st["clients"] if c["frames"] <= 1]
    assert stalled_c, st["clients"]
    biggest = max(len(served.session.shown().jpeg), 1)
    for c in st["clients"]:
        assert c["buffered_bytes"] <= 64 * 1024 + 2 * biggest, c


def test_one_calibration_at_a_time(served):
    url = served.url
    s = served.session
    assert _wait(lambda: s.state()["candidates"] >= 4, 30)
    results = []
    ths = [threading.Thread(target=lambda: results.append(_post(url + "calibrate")))
           for _ in range(2)]
    for t in ths:
        t.start()
    for t in ths:
        t.join()
    codes = sorted(code for code, _ in results)
    assert codes == [202, 409], results
    assert "already running" in next(b for c, b in results if c == 409)["error"]
    assert _wait(lambda: s.state()["summary"] is not None or s.state()["calibration_error"], 180)
    assert s.state()["summary"] is not None, s.state()["calibration_error"]
    code, body = _get(url + "camera")
    assert code == 200 and b"fx" in body
    code, body = _get(url + "report")
    assert code == 200 and b"<html" in body[:2000].lower()


def test_the_stream_ends_and_the_page_stays(served):
    s = served.session
    assert _wait(lambda: s.ended, 30)
    code, body = _get(served.url)
    assert code == 200 and b"camcal live" in body
    st = json.loads(_get(served.url + "state.json")[1])
    assert st["ended"].startswith("the stream ended after") and st["candidates"] >= 3
    code, body = _post(served.url + "keep", json.dumps({"frame": 99}).encode())
    assert code == 200 and body["message"]


def test_the_page_and_its_files_come_from_the_package(served):
    for name, kind in (("", b"text/html"), ("static/live.js", b"javascript"),
                       ("static/live.css", b"text/css")):
        with urllib.request.urlopen(served.url + name, timeout=10) as r:
            body = r.read()
            assert kind in r.headers["Content-Type"].encode() and len(body) > 500
            assert b"http://" not in body and b"https://" not in body  # nothing from elsewhere
    with pytest.raises(urllib.error.HTTPError):
        _get(served.url + "static/../session.py")


# --- the command line -----------------------------------------------------------------------


def _one_line(err: str) -> str:
    lines = [x for x in err.splitlines() if x.strip()]
    assert len(lines) == 1, err
    return lines[0]


@pytest.mark.parametrize("device", ["97", "/dev/video97", "http://127.0.0.1:{port}/stream.mjpg"])
def test_a_device_that_cannot_be_opened(device, tmp_path):
    with socket.socket() as s:  # a port nobody listens on
        s.bind(("127.0.0.1", 0))
        device = device.format(port=s.getsockname()[1])
    code, _, err = run("live", "--device", device, "--target", TARGET, "-o", tmp_path / "c.yaml")
    assert code == 2
    line = _one_line(err)
    assert line.startswith(f"camcal live: error: cannot open camera {device}: ")
    assert ("check the URL" if device.startswith("http") else "no such device") in line


def test_a_stream_that_gives_nothing(tmp_path):
    bad = tmp_path / "broken.mp4"
    bad.write_bytes(b"not a video at all" * 10)
    code, _, err = run("live", "--source", bad, "--target", TARGET, "-o", tmp_path / "c.yaml")
    assert code == 2 and "cannot read video" in _one_line(err)


def test_a_port_in_use(clip, tmp_path):
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        s.listen()
        port = s.getsockname()[1]
        code, _, err = run("live", "--source", clip.path, "--target", TARGET, "-o",
                           tmp_path / "c.yaml", "--port", port)
    assert code == 2
    assert _one_line(err) == (f"camcal live: error: port {port} on 127.0.0.1 is in use "
                              "(another camcal live?); stop it or give another --port")
    assert not (tmp_path / "c.corners.json").exists()


def test_not_a_loopback_address_is_warned(tmp_path):
    code, _, err = run("live", "--device", "97", "--host", "0.0.0.0", "--target", TARGET, "-o",
                       tmp_path / "c.yaml")
    lines = err.splitlines()
    assert code == 2 and len(lines) == 2
    assert lines[0].startswith("camcal live: warning: serving on 0.0.0.0, not a loopback")
    from camcal.cli.live import _is_loopback

    assert _is_loopback("127.0.0.1") and _is_loopback("::1") and _is_loopback("localhost")
    assert not _is_loopback("192.168.1.5") and not _is_loopback("robot.local")


def test_bad_options(clip, tmp_path):
    o = tmp_path / "c.yaml"
    for args, words in (((), "give the camera"),
                        (("--device", "0", "--source", clip.path), "give the camera"),
                        (("--device", "0", "--as-fast-as-possible"), "goes with --source"),
                        (("--device", "0", "--device", "1"), "a rig's cameras need names"),
                        (("--device", "a=0", "--device", "a=1"), "the same name"),
                        (("--device", "a=0", "--source", clip.path), "give the camera"),
                        (("--source", clip.path, "--model", "nope"), "unknown lens model")):
        code, _, err = run("live", *args, "--target", TARGET, "-o", o)
        assert code == 2 and words in _one_line(err), (args, err)


def test_without_the_extra(monkeypatch, tmp_path):
    monkeypatch.setitem(sys.modules, "aiohttp", None)
    code, _, err = run("live", "--device", "0", "--target", TARGET, "-o", tmp_path / "c.yaml")
    assert code == 2 and "pip install 'camcal[live]'" in _one_line(err)


def test_ctrl_c_ends_cleanly_and_keeps_the_views(clip, tmp_path):
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        port = s.getsockname()[1]
    env = {**os.environ, "PYTHONUNBUFFERED": "1"}
    p = subprocess.Popen([sys.executable, "-m", "camcal.cli", "live", "--source", clip.path,
                          "--target", TARGET, "-o", tmp_path / "cam.yaml", "--port", str(port)],
                         stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, env=env)
    try:
        first = p.stdout.readline()
        assert f"http://127.0.0.1:{port}/" in first, (first, p.stderr.read())
        url = f"http://127.0.0.1:{port}/state.json"
        assert _wait(lambda: json.loads(_get(url)[1])["candidates"] >= 3, 60, 0.2)
        n = json.loads(_get(url)[1])["candidates"]
        # a second camcal live on the same port: one line, exit 2, the first one unharmed
        code, _, err = run("live", "--source", clip.path, "--target", TARGET, "-o",
                           tmp_path / "other.yaml", "--port", port)
        assert code == 2 and f"port {port} on 127.0.0.1 is in use" in _one_line(err)
        assert json.loads(_get(url)[1])["frames"] > 0
        p.send_signal(signal.SIGINT)
        out, err = p.communicate(timeout=30)
    finally:
        if p.poll() is None:
            p.kill()
    assert p.returncode == 0, err
    assert err == ""
    assert "views kept, in" in out and str(tmp_path / "cam.corners.json") in out
    back = load_corners(tmp_path / "cam.corners.json")
    assert len(back) >= n and all(d.source.startswith(str(clip.path) + "#") for d in back)
