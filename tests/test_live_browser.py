"""camcal live in a real browser: Debian's headless Chromium driven by playwright.

A synthetic video (``camcal.synth.board_video``) is replayed as the camera. At the video's
own rate the page must show frames (the picture changes between two moments), the corners,
counts that rise, the next pose's outline and the coverage, with no console error and no
request outside the server; at a phone's and a laptop's width nothing overflows. Replayed as
fast as triage takes it, "Calibrate" must write the camera file that the library pipeline
(triage, select_views, calibrate) gives on the same video, to a tenth of a sigma, and the
page must show its RMS. Skips only when ``/usr/bin/chromium`` is absent (``apt-get install
-y chromium``); playwright's own browser download is not used.
"""

from __future__ import annotations

import json
import threading
import time

import cv2
import numpy as np
import pytest
from _browser import open_page as _open  # skips the module without Chromium

pytest.importorskip("aiohttp", reason="camcal live's server needs the live extra (aiohttp)")

from test_live import (  # noqa: E402
    TARGET,
    _camera,
    _Running,
    _wait,
    library_pipeline,
    make_clip,
    make_rig_clips,
)

import camcal  # noqa: E402
from camcal.capture import Frame  # noqa: E402
from camcal.live import Captured, LiveSource, open_replay  # noqa: E402
from camcal.live.session import Session  # noqa: E402


@pytest.fixture(scope="module")
def clip(tmp_path_factory):
    return make_clip(tmp_path_factory.mktemp("live"))


@pytest.fixture(scope="module")
def offline(clip):
    return library_pipeline(clip.path)


def _data(page, sel: str) -> dict:
    return page.eval_on_selector(sel, "e => Object.assign({}, e.dataset)")


def _count(page, name: str) -> int:
    return int(page.inner_text(f'[data-count="{name}"]'))


def _grab(page) -> np.ndarray:
    png = page.locator("#picture").screenshot()
    return cv2.imdecode(np.frombuffer(png, np.uint8), cv2.IMREAD_GRAYSCALE).astype(float)


def _until(page, js: str, timeout: float = 30.0) -> None:
    page.wait_for_function(js, timeout=timeout * 1000)


@pytest.fixture(scope="module")
def live(browser, clip, tmp_path_factory):
    """A session replaying the clip at its own rate (15 frames/s, 6.7 s), served."""
    out = tmp_path_factory.mktemp("live-browser")
    s = Session(open_replay(clip.path, realtime=True), TARGET, output=out / "camera.yaml",
                report=out / "camera.html", analysis_interval=0.3)
    r = _Running(s)
    yield r, out
    r.close()


def test_the_page_shows_the_live_picture(browser, live):
    r, out = live
    page, errors, requests = _open(browser, r.url, 1280, 800)
    _until(page, "document.getElementById('picture').dataset.frame !== undefined")
    a, fa, na = _grab(page), _data(page, "#picture")["frame"], _count(page, "frames")
    time.sleep(1.0)
    b, fb, nb = _grab(page), _data(page, "#picture")["frame"], _count(page, "frames")
    assert r.session.ended == "", "the replay ended before the second look; make it longer"
    assert int(fb) > int(fa) and nb > na  # frames shown, counts rising
    assert np.abs(a - b).mean() > 0.5  # the picture itself changed
    # the corners are drawn on a frame with the board (most of the clip)
    _until(page, "+document.getElementById('picture').dataset.corners === 54", 10)
    assert _count(page, "boards") > 0
    # space keeps the frame shown by hand (or says why not)
    page.keyboard.press("Space")
    _until(page, "document.getElementById('message').textContent.includes('frame')", 20)
    msg = page.inner_text("#message")
    assert msg.startswith(("kept frame", "frame")), msg
    # the next pose's outline, once a first calibration is made, and the coverage
    _until(page, "+document.getElementById('picture').dataset.outline > 0", 60)
    assert page.inner_text("#next").startswith("Next: board centre at")
    assert int(_data(page, "#coverage")["hulls"]) >= 3
    assert page.inner_text("#worst").endswith(" px")
    page.locator("#picture").screenshot(path=str(out / "picture.png"))
    origin = r.url.rstrip("/")
    assert [u for u in requests if not u.startswith((origin, "ws://127.0.0.1"))] == []
    assert errors == []
    page.close()


@pytest.mark.parametrize("width,height,name", [(390, 844, "phone"), (1280, 800, "laptop")])
def test_phone_and_laptop_widths(browser, live, width, height, name):
    r, out = live
    page, errors, _ = _open(browser, r.url, width, height)
    _until(page, "document.getElementById('picture').dataset.frame !== undefined")
    _until(page, "+document.getElementById('picture').dataset.outline > 0", 60)
    time.sleep(0.3)
    assert page.evaluate("document.documentElement.scrollWidth") <= width + 1
    box = page.locator("#picture").bounding_box()
    assert 0.8 * width <= box["width"] + 40 if name == "phone" else box["width"] >= 0.5 * width
    assert box["height"] == pytest.approx(box["width"] * 240 / 320, abs=2)
    button = page.locator("#calibrate").bounding_box()
    assert button["x"] >= 0 and button["x"] + button["width"] <= width
    if name == "laptop":  # side by side: the button is in view without scrolling
        assert button["y"] + button["height"] <= height
    page.screenshot(path=str(out / f"{name}.png"), full_page=True)
    assert errors == []
    page.close()


def test_calibrate_in_the_page_equals_the_library(browser, clip, offline, tmp_path):
    _, ref = offline
    s = Session(open_replay(clip.path, realtime=False), TARGET, output=tmp_path / "camera.yaml",
                report=tmp_path / "camera.html", analysis_interval=0.3)
    r = _Running(s)
    try:
        page, errors, _ = _open(browser, r.url, 1280, 800)
        other, _, _ = _open(browser, r.url, 390, 844)  # a second tab watching
        assert _wait(lambda: s.ended and s.state()["judged"] == 100, 180), s.state()
        _until(page, "document.getElementById('status').dataset.status === 'ended'")
        assert "the stream ended after 100 frames" in page.inner_text("#status")
        page.click("#calibrate")
        _until(page, "!document.getElementById('result').hidden", 120)
        cam = camcal.load_camera(tmp_path / "camera.yaml")
        for name, v, a in zip(cam.param_names, cam.params, ref.camera.params, strict=True):
            if name in ref.std:
                assert abs(v - a) <= 0.1 * ref.std[name], (name, v, a)
        rms = float(page.get_attribute("#rms", "data-value"))
        assert rms == pytest.approx(ref.rms, rel=1e-9)
        assert page.inner_text("#rms") == f"{ref.rms:.4f}"
        fx = page.inner_text('#params tr[data-param="fx"]').split()
        assert float(fx[1]) == pytest.approx(cam.params[0], rel=1e-6)
        assert float(fx[2]) == pytest.approx(ref.std["fx"], rel=0.05)  # 2 digits shown
        assert page.get_attribute("#report-link", "href") == "/report"
        # the other tab shows the same summary
        _until(other, "!document.getElementById('result').hidden", 30)
        assert other.inner_text("#rms") == f"{ref.rms:.4f}"
        page.screenshot(path=str(tmp_path / "calibrated.png"), full_page=True)
        with page.expect_popup() as pop:
            page.click("#report-link")
        rep = pop.value
        rep.wait_for_load_state()
        assert "camcal calibration report" in rep.inner_text("h1")
        st = json.loads(page.evaluate("fetch('/state.json').then(r => r.text())"))
        assert st["summary"]["camera_file"] == str(tmp_path / "camera.yaml")
        assert errors == []
    finally:
        r.close()


class _Still(LiveSource):
    """A camera looking at a board held still: the same rendered frame, 20 a second."""

    def __init__(self, image, seconds: float = 30.0):
        self.image, self.seconds = image, seconds
        self.name = "a still board"
        self.image_size = (image.shape[1], image.shape[0])
        self.fps, self.paced = 20.0, True
        self.closed = threading.Event()

    def __iter__(self):
        t0 = time.monotonic()
        for n in range(int(self.seconds * self.fps)):
            if self.closed.wait(max(0.0, t0 + n / self.fps - time.monotonic())):
                return
            yield Captured(Frame(n, n / self.fps, self.image, f"still#{n}"), None,
                           time.monotonic())

    def close(self):
        self.closed.set()


def test_the_cue_when_the_board_is_at_the_suggestion(browser, tmp_path):
    """The board held exactly where the suggestion asks: the page says so and the outline
    turns green; the suggestion moved elsewhere: no cue."""
    from camcal.live.analysis import Progress
    from camcal.synth import render
    from camcal.targets import parse

    cam, t = _camera(), parse(TARGET)
    pose = camcal.Pose.from_rvec(np.array([0.15, -0.2, 0.0]), np.array([-0.11, -0.07, 0.45]))
    r = render(cam, t, pose, noise=1.0)
    s = Session(_Still(r.image), TARGET, analysis_interval=0.1)
    srv = _Running(s)
    try:
        assert _wait(lambda: s._analysed == 1, 30)  # the one view, analysed: nothing more comes
        outline = cam.project(np.array([[-0.03, -0.03, 0], [0.27, -0.03, 0], [0.27, 0.18, 0],
                                        [-0.03, 0.18, 0]]), pose)
        at = {"outline": outline, "corners": {"camera": r.pixels}, "description": "here",
              "predicted": 0.1}
        s._progress = Progress(1, [0], 0.3, 0.1, False, [at], 0.05)
        s._notify("state")
        page, errors, _ = _open(browser, srv.url, 1280, 800)
        _until(page, "!document.getElementById('cue').hidden", 20)
        assert page.inner_text("#cue") == "Hold still: the board is at the suggested pose"
        assert "near" in page.get_attribute("#near", "class")
        page.locator("#picture").screenshot(path=str(tmp_path / "cue.png"))
        img = cv2.imread(str(tmp_path / "cue.png"))
        green = (img[..., 1] > 150) & (img[..., 0] < 120) & (img[..., 2] < 120)
        assert green.sum() > 200  # the outline, drawn green
        away = {**at, "corners": {"camera": r.pixels + np.array([120.0, 0.0])}}
        s._progress = Progress(1, [0], 0.3, 0.1, False, [away], 0.05)
        s._notify("state")
        _until(page, "document.getElementById('cue').hidden", 20)
        assert errors == []
    finally:
        srv.close()


def test_a_rig_in_the_page(browser, tmp_path):
    """Two cameras: two pictures with their corners, a coverage map each, and after
    "Calibrate" a table per camera (the right one with its pose)."""
    paths, _ = make_rig_clips(tmp_path)
    s = Session({n: open_replay(p, realtime=True) for n, p in paths.items()}, TARGET,
                output=tmp_path / "rig.yaml", report=tmp_path / "rig.html",
                analysis_interval=0.3)
    r = _Running(s)
    try:
        page, errors, _ = _open(browser, r.url, 1280, 800)
        _until(page, "document.querySelectorAll('#pictures canvas').length === 2")
        for sel in ("#picture", "#picture-1"):
            _until(page, f"+document.querySelector('{sel}').dataset.corners === 54", 20)
        assert _data(page, "#picture-1")["camera"] == "right"
        assert [e.inner_text() for e in page.query_selector_all(".stage .name")] == [
            "left", "right"]
        _until(page, "+document.getElementById('picture').dataset.outline > 0", 60)
        page.screenshot(path=str(tmp_path / "rig-live.png"), full_page=True)
        assert _wait(lambda: s.ended, 30)
        page.click("#calibrate")
        _until(page, "!document.getElementById('result').hidden", 120)
        cams = page.eval_on_selector_all("#tables table", "ts => ts.map(t => t.dataset.camera)")
        assert cams == ["left", "right"]
        tx = page.inner_text('#tables table[data-camera="right"] tr[data-param="tx"]').split()
        assert float(tx[1]) == pytest.approx(-0.05, abs=2e-3)
        assert int(_data(page, "#coverage-1")["hulls"]) >= 10
        page.screenshot(path=str(tmp_path / "rig-calibrated.png"), full_page=True)
        assert errors == []
    finally:
        r.close()
