"""Tests of camcal.detect on rendered images with exact ground truth, and on bad input."""

import numpy as np
import pytest

import camcal
from camcal.detection import detect, detect_one
from camcal.errors import InputError
from camcal.synth import random_poses, render
from camcal.targets import parse

SPECS = {
    "chessboard": "chessboard:9x6:0.025",
    "charuco": "charuco:11x8:0.015:0.011:DICT_5X5_100",
    "aprilgrid": "aprilgrid:6x6:0.088:0.3",
    "circles": "circles:4x11:0.02:asymmetric",
}


@pytest.fixture(scope="module")
def cam():
    K = np.array([[760.0, 0, 399.5], [0, 760.0, 299.5], [0, 0, 1]])
    return camcal.Camera("pinhole", K=K, image_size=(800, 600))


@pytest.fixture(scope="module")
def views(cam):
    """Three rendered views per target (blur 0.7 px, noise 2 grey levels)."""
    out = {}
    for name, spec in SPECS.items():
        t = parse(spec)
        poses = random_poses(cam, t, 3, seed=11, fill=(0.45, 0.7))
        out[name] = (t, [render(cam, t, p, blur_px=0.7, noise=2.0, seed=k)
                         for k, p in enumerate(poses)])
    return out


@pytest.mark.parametrize("name, rms_max", [("chessboard", 0.06), ("charuco", 0.15),
                                           ("aprilgrid", 0.1), ("circles", 0.05)])
def test_detected_points_match_the_truth(views, name, rms_max):
    t, rs = views[name]
    dets = detect([r.image for r in rs], t, workers=2)
    assert [d.source for d in dets] == [0, 1, 2]
    for r, d in zip(rs, dets, strict=True):
        assert d.ok, d.reason
        assert d.image_size == (800, 600) and d.target == t.spec
        assert d.pixels.shape == (d.n, 2) and d.object_points.shape == (d.n, 3)
        np.testing.assert_array_equal(d.object_points, t.object_points[d.ids])
        assert d.n >= 0.9 * t.n_points
        err = np.linalg.norm(d.pixels - r.pixels[d.ids], axis=1)
        assert np.sqrt(np.mean(err**2)) < rms_max, (name, err.max())
        assert 0.2 < d.sharpness < 0.6  # ~0.4 / 0.7 px blur
        assert not d.ambiguous


def test_chessboard_orientation_is_canonical_under_half_turns(cam):
    """The 9x6 board rolled by ~180 degrees must keep id 0 at its black outer corner."""
    t = parse(SPECS["chessboard"])
    base = random_poses(cam, t, 4, seed=3, roll_deg=10.0)
    flip = camcal.Pose.from_rvec([0, 0, np.pi], [0, 0, 0])
    c = 0.5 * (t.object_points.min(0) + t.object_points.max(0))
    ims, truth = [], []
    for k, p in enumerate(base):
        if k % 2:  # rotate the board half a turn about its own centre
            about = camcal.Pose(np.eye(3), c) @ flip @ camcal.Pose(np.eye(3), -c)
            p = p @ about
        r = render(cam, t, p, blur_px=0.5, noise=1.0)
        ims.append(r.image)
        truth.append(r.pixels)
    for d, px in zip(detect(ims, t, workers=1), truth, strict=True):
        assert d.ok
        assert np.linalg.norm(d.pixels - px[d.ids], axis=1).max() < 0.3


def test_symmetric_board_is_flagged_ambiguous(cam):
    t = parse("chessboard:8x6:0.025")
    r = render(cam, t, random_poses(cam, t, 1, seed=2)[0], blur_px=0.5)
    d = detect_one(r.image, t)
    assert d.ok and d.ambiguous


@pytest.mark.parametrize("name", ["charuco", "aprilgrid"])
def test_partial_views_give_the_right_ids(cam, name):
    """A third of the board outside the image: the visible corners are found with their ids."""
    t = parse(SPECS[name])
    x0, y0, x1, y1 = t.outline
    centre = np.array([0.5 * (x0 + x1), 0.5 * (y0 + y1), 0.0])
    width_px = 560.0
    depth = 760.0 * (x1 - x0) / width_px
    tilt = camcal.Pose.from_rvec([0.0, np.radians(20.0), 0.0], [0, 0, 0]).R
    R = tilt @ t.front_view
    # board centre at u = width / 6, so its left third lies beyond the image's left edge
    ray = np.array([(width_px / 6.0 - 0.5 - 399.5) / 760.0, 0.0, 1.0])
    pose = camcal.Pose(R, ray * depth - R @ centre)
    r = render(cam, t, pose, blur_px=0.6, noise=1.5)
    frac_visible = r.visible.mean()
    assert 0.5 < frac_visible < 0.8
    d = detect_one(r.image, t)
    assert d.ok, d.reason
    assert np.all(r.visible[d.ids])  # nothing reported outside the image
    assert d.n >= 0.8 * r.visible.sum()
    err = np.linalg.norm(d.pixels - r.pixels[d.ids], axis=1)
    assert err.max() < 0.5
    np.testing.assert_array_equal(d.object_points, t.object_points[d.ids])


def test_bad_images_fail_per_image_and_the_rest_finish(tmp_path, views):
    t, rs = views["chessboard"]
    good = tmp_path / "good.png"
    import cv2

    cv2.imwrite(str(good), rs[0].image)
    text = tmp_path / "notes.jpg"
    text.write_text("this is not a picture\n")
    empty = tmp_path / "empty.jpg"
    empty.write_bytes(b"")
    missing = tmp_path / "missing.png"
    blank = np.full((600, 800), 128, np.uint8)
    items = [str(missing), str(text), str(good), str(empty), np.zeros((0, 0), np.uint8), blank]
    seen = []
    dets = detect(items, t, workers=2, progress=lambda i, n, d: seen.append((i, n)))
    assert [d.ok for d in dets] == [False, False, True, False, False, False]
    assert "not found" in dets[0].reason
    assert "not a readable image" in dets[1].reason
    assert "empty file" in dets[3].reason
    assert "empty" in dets[4].reason
    assert "no 9x6 chessboard" in dets[5].reason
    assert dets[0].source == str(missing) and dets[4].source == 4
    assert sorted(seen) == [(i, 6) for i in range(1, 7)]
    assert all(d.seconds < 1.0 for d in dets)


def test_detect_rejects_bad_arguments(views):
    t, rs = views["chessboard"]
    with pytest.raises(InputError, match="fields"):
        detect([rs[0].image], "chessboard:9x6")
    with pytest.raises(InputError, match="list"):
        detect("left01.jpg", t)
    with pytest.raises(InputError, match="workers"):
        detect([rs[0].image], t, workers=0)


def test_camcal_detect_is_the_function():
    assert callable(camcal.detect) and camcal.detect is detect


@pytest.mark.parametrize("legacy", [False, True])
def test_charuco_legacy_pattern_is_detected_with_the_right_ids(cam, legacy):
    """An even number of rows is where OpenCV's legacy pattern differs from the current one."""
    t = parse("charuco:6x6:0.03:0.022:DICT_4X4_50" + (":legacy" if legacy else ""))
    pose = random_poses(cam, t, 1, seed=4, fill=(0.5, 0.6))[0]
    r = render(cam, t, pose, blur_px=0.6, noise=1.5)
    d = detect_one(r.image, t)
    assert d.ok, d.reason
    assert d.n >= 20
    assert np.linalg.norm(d.pixels - r.pixels[d.ids], axis=1).max() < 0.5
    # the other pattern's detector must not read this board as itself with the same ids
    other = parse("charuco:6x6:0.03:0.022:DICT_4X4_50" + ("" if legacy else ":legacy"))
    e = detect_one(r.image, other)
    if e.ok:
        assert np.linalg.norm(e.pixels - r.pixels[e.ids], axis=1).max() > 1.0


def test_detection_through_a_fisheye_lens():
    """Corners seen through a Kannala-Brandt fisheye land on the model's projection."""
    K = np.array([[300.0, 0, 399.5], [0, 300.0, 299.5], [0, 0, 1]])
    cam = camcal.Camera("fisheye", K=K, dist=[0.05, -0.01, 0.002, 0.0], image_size=(800, 600))
    t = parse(SPECS["chessboard"])
    rs = [render(cam, t, p, blur_px=0.7, noise=2.0) for p in random_poses(cam, t, 2, seed=1)]
    for r, d in zip(rs, detect([r.image for r in rs], t, workers=1), strict=True):
        assert d.ok, d.reason
        err = np.linalg.norm(d.pixels - r.pixels[d.ids], axis=1)
        assert np.sqrt(np.mean(err**2)) < 0.08 and err.max() < 0.3


def test_a_huge_empty_image_is_rejected_quickly():
    rng = np.random.default_rng(0)
    big = rng.integers(115, 126, (4000, 6000), dtype=np.uint8)
    for spec in (SPECS["chessboard"], SPECS["aprilgrid"]):
        d = detect_one(big, spec)
        assert not d.ok and d.image_size == (6000, 4000)
        assert d.seconds < 1.0, (spec, d.seconds)


def test_render_detect_calibrate_recovers_the_camera():
    """End to end: rendered views -> camcal.detect -> camcal.calibrate gives back the lens."""
    K = np.array([[820.0, 0, 402.3], [0, 818.0, 297.1], [0, 0, 1]])
    true = camcal.Camera("opencv5", K=K, dist=[-0.2, 0.08, 0.0005, -0.0004, 0.0],
                         image_size=(800, 600))
    t = parse(SPECS["chessboard"])
    rs = [render(true, t, p, blur_px=0.7, noise=2.0, seed=k)
          for k, p in enumerate(random_poses(true, t, 12, seed=7))]
    dets = detect([r.image for r in rs], t)
    assert all(d.ok for d in dets)
    res = camcal.calibrate([d.object_points for d in dets], [d.pixels for d in dets], (800, 600),
                           model="opencv5")
    assert res.rms < 0.08
    got = res.camera
    np.testing.assert_allclose(got.K[[0, 1], [0, 1]], [820.0, 818.0], rtol=3e-3)
    np.testing.assert_allclose(got.K[:2, 2], [402.3, 297.1], atol=0.5)
    np.testing.assert_allclose(got.dist[:2], [-0.2, 0.08], atol=0.02)


def test_an_error_on_one_image_costs_only_that_image(monkeypatch):
    """An exception while detecting one image fails that image only, in any worker count."""
    import sys

    pipeline = sys.modules["camcal.detection.pipeline"]
    real = pipeline.detect_one

    def flaky(image, spec, source=0, options=None, *, bit_depth=None):
        if source == 2:
            raise RuntimeError("kaboom")
        return real(image, spec, source, options, bit_depth=bit_depth)

    monkeypatch.setattr(pipeline, "detect_one", flaky)
    ims = [np.full((60, 80), 128, np.uint8)] * 5
    for workers in (1, 3):
        dets = detect(ims, SPECS["chessboard"], workers=workers)
        assert [d.source for d in dets] == [0, 1, 2, 3, 4]
        assert "RuntimeError: kaboom" in dets[2].reason
        assert all("no 9x6 chessboard" in dets[k].reason for k in (0, 1, 3, 4))


def test_images_of_any_bit_depth_are_scaled_by_their_range():
    """A 12-bit image in uint16 keeps its 12-bit levels (not shifted right by 8 bits to 1-14
    grey levels); a float image above 1 is scaled by its range (not clipped to white)."""
    from camcal.detection.images import as_detection_image as to_gray

    rng = np.random.default_rng(0)
    base = rng.integers(20, 236, (30, 40)).astype(np.uint8)
    ref, _ = to_gray(base)
    assert ref.u8 is ref.fine and ref.u8.dtype == np.uint8
    twelve = np.rint(base.astype(np.float64) * 4095 / 255).astype(np.uint16)
    for arr, depth in ((twelve, None), (twelve, 12), (twelve.astype(np.float32), 12),
                       (base.astype(np.float32) / 255, None),
                       (base.astype(np.float64) * 3.7, None), (twelve.astype(np.int32), None)):
        g, why = to_gray(arr, depth)
        assert g is not None, why
        assert g.fine.dtype == np.float32
        if depth or np.issubdtype(arr.dtype, np.integer):  # full scale from the bit depth
            assert np.abs(g.fine - base).max() < 0.07
        else:  # a float image: [0, 1] or its own range, [0, max]
            assert np.abs(g.fine / g.fine.max() * base.max() - base).max() < 0.01
        assert np.abs(g.u8.astype(int) - np.rint(g.fine)).max() == 0
    sixteen, _ = to_gray(twelve.astype(np.uint32) * 16)  # MSB-aligned: a 16-bit image
    assert np.abs(sixteen.fine - base * (65520 / 65535)).max() < 0.07
    bad, why = to_gray(twelve, 33)
    assert bad is None and "bit_depth" in why
    nan, why = to_gray(np.full((10, 10), np.nan))
    assert nan is None and "NaN" in why


def test_the_median_helper_equals_numpy_median():
    """camcal.detect's median (which avoids np.median's first-call import of numpy.ma) gives
    np.median's value, odd and even counts, float64 and float32."""
    from camcal._stats import median as _median

    rng = np.random.default_rng(3)
    for n in (1, 2, 3, 8, 27, 54):
        for dtype in (np.float64, np.float32):
            a = rng.normal(size=n).astype(dtype)
            assert _median(a) == float(np.median(a))
    assert np.isnan(_median(np.zeros(0)))


def test_a_first_detection_does_not_import_numpy_ma():
    """np.median and np.unique import numpy.ma on first use (tens of milliseconds on a cold
    call of camcal.detect); detection of every board type stays clear of them. Run in a fresh
    interpreter: other tests may have imported it already."""
    import subprocess
    import sys

    code = (
        "import sys\n"
        "import camcal\n"
        "from camcal.synth import random_poses, render\n"
        "from camcal.targets import parse\n"
        "assert 'numpy.ma' not in sys.modules\n"
        f"for spec in {list(SPECS.values())!r}:\n"
        "    t = parse(spec)\n"
        "    cam = camcal.Camera('pinhole', K=[[760, 0, 399.5], [0, 760, 299.5], [0, 0, 1]],\n"
        "                        image_size=(800, 600))\n"
        "    r = render(cam, t, random_poses(cam, t, 1, seed=11, fill=(0.45, 0.7))[0])\n"
        "    d = camcal.detect([r.image], t, workers=1)[0]\n"
        "    assert d.ok, d.reason\n"
        "assert 'numpy.ma' not in sys.modules, 'numpy.ma was imported by a detection'\n"
    )
    res = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                         timeout=120)
    assert res.returncode == 0, res.stderr[-2000:]


def _other_thread_enters(timeout: float = 0.2):
    """Start a thread that enters camcal.detection._serial.serial(); ``(whether it got in within
    timeout seconds, the thread)``."""
    import threading

    from camcal.detection._serial import serial

    entered = threading.Event()

    def run():
        with serial():
            entered.set()

    th = threading.Thread(target=run)
    th.start()
    return entered.wait(timeout), th


def test_the_detection_lock_is_released_around_native_calls_only():
    """camcal.detection._serial: inside serial() another thread cannot enter serial() except
    while this one is in native(); native() outside serial() does nothing; an error inside
    either leaves the lock free."""
    from camcal.detection._serial import native, serial

    with native():  # not holding the lock: a no-op
        pass
    with serial():
        ok, th = _other_thread_enters()
        assert not ok  # blocked while this thread holds the lock
        with native():
            th.join(5.0)  # ... and free to run while this thread is in a native call
            assert not th.is_alive()
        with serial():  # re-entrant within a thread
            pass
    with pytest.raises(RuntimeError):
        with serial():
            with native():
                raise RuntimeError("boom")
    ok, th = _other_thread_enters(5.0)
    th.join(5.0)
    assert ok


def test_an_image_takes_the_detection_lock_when_its_numpy_part_begins():
    """camcal.detection._serial: inside scope() the lock is free until hold(), then held (free
    around native() calls) until the scope ends, also through an error; hold() outside a
    scope does nothing; serial() inside a held scope keeps it held."""
    from camcal.detection._serial import hold, native, scope, serial

    hold()  # outside a scope: nothing
    ok, th = _other_thread_enters(5.0)
    th.join(5.0)
    assert ok
    with scope():
        ok, th = _other_thread_enters(5.0)  # the image's detectors run without the lock
        th.join(5.0)
        assert ok
        hold()
        with serial():  # already held: the block neither takes nor gives it back
            pass
        ok, th = _other_thread_enters(0.2)
        assert not ok
        with native():
            th.join(5.0)
            assert not th.is_alive()
        hold()  # idempotent
        ok, th = _other_thread_enters(0.2)
        assert not ok
    th.join(5.0)  # the scope's end gave it back
    assert not th.is_alive()
    with pytest.raises(RuntimeError):
        with scope():
            with serial():
                hold()  # asked inside a serial() block: kept until the scope ends
            ok, th = _other_thread_enters(0.2)
            assert not ok
            raise RuntimeError("boom")
    th.join(5.0)
    assert not th.is_alive()


def test_detect_on_threads_stops_taking_images_when_the_caller_stops():
    """An exception in the calling thread (here from the progress callback; Ctrl-C alike) ends
    detect at once: no thread takes another image, and none is left running."""
    import importlib
    import threading

    pipeline = importlib.import_module("camcal.detection.pipeline")
    started = []
    real = pipeline.detect_one
    go = threading.Event()

    def counting(*args, **kwargs):
        started.append(1)
        if len(started) > 1:  # later images wait until the caller has stopped
            go.wait(10.0)
        return real(*args, **kwargs)

    def stop(done, n, d):
        threading.Timer(0.2, go.set).start()
        raise KeyboardInterrupt

    images = [np.full((60, 80), 128, np.uint8)] * 40  # no board: quick failures
    pipeline.detect_one = counting
    try:
        with pytest.raises(KeyboardInterrupt):
            detect(images, "chessboard:9x6:0.03", workers=2, progress=stop)
    finally:
        pipeline.detect_one = real
    assert 1 <= len(started) <= 3  # the one reported, and at most one more per thread
    assert not [th for th in threading.enumerate() if th.name.startswith("camcal-detect")]
    # and a full run on threads reports every image once, in input order
    dets = detect(images[:7], "chessboard:9x6:0.03", workers=2)
    assert len(dets) == 7 and [d.source for d in dets] == list(range(7))
