"""camcal.detect on hard rendered views (camcal.synth.hard_set), any bit depth, the wrong board
size, determinism, and the coarse corners before refinement."""

import cv2
import numpy as np
import pytest

import camcal
from camcal.detection import FinderOptions, check_board_size, detect, detect_one
from camcal.detection.finders import coarse_chessboard, grid_continues
from camcal.synth import random_poses, render
from camcal.synth.hard import hard_set
from camcal.targets import parse


def _opencv_found(img, t) -> bool:
    """OpenCV's two detectors as a user calls them: classic (adaptive threshold, normalised)
    or SB (default flags); found if either finds the board."""
    size = (t.cols, t.rows)
    flags = cv2.CALIB_CB_ADAPTIVE_THRESH | cv2.CALIB_CB_NORMALIZE_IMAGE
    return bool(cv2.findChessboardCorners(img, size, flags=flags)[0]
                or cv2.findChessboardCornersSB(img, size)[0])


@pytest.mark.parametrize("kind, n", [("steep", 6), ("border", 4), ("low_contrast", 3),
                                     ("fisheye180", 3)])
def test_hard_views_are_found_at_least_as_often_as_by_opencv(kind, n):
    hs = hard_set(kind, n, seed=5)
    dets = detect([r.image for r in hs.renderings], hs.target, workers=2)
    ours = [d.ok for d in dets]
    theirs = [_opencv_found(r.image, hs.target) for r in hs.renderings]
    assert sum(ours) >= sum(theirs), (ours, theirs)
    assert all(a or not b for a, b in zip(ours, theirs, strict=True)), (ours, theirs)
    for d, r in zip(dets, hs.renderings, strict=True):
        if d.ok:
            assert d.n >= 0.95 * hs.target.n_points
            err = np.linalg.norm(d.pixels - r.pixels[d.ids], axis=1)
            assert err.max() < 0.5, (kind, err.max())
    if kind in ("border", "low_contrast", "fisheye180"):
        assert all(ours), ours


def test_clean_renders_reach_the_accuracy_goals():
    """1280x960, blur 0.7 px, noise 2 grey levels: RMS <= 0.025 px; at 35 grey levels of
    contrast (noise 2.5): <= 0.10 px."""
    K = np.array([[998.4, 0, 642.5], [0, 998.4, 477.5], [0, 0, 1]])
    cam = camcal.Camera("opencv5", K=K, dist=[-0.12, 0.05, 0.0005, -0.0003, 0.0],
                        image_size=(1280, 960))
    t = parse("chessboard:9x6:0.025")
    poses = random_poses(cam, t, 3, seed=1)
    rs = [render(cam, t, p, blur_px=0.7, noise=2.0, seed=k) for k, p in enumerate(poses)]
    dets = detect([r.image for r in rs], t, workers=2)
    e = np.concatenate([np.linalg.norm(d.pixels - r.pixels[d.ids], axis=1)
                        for d, r in zip(dets, rs, strict=True)])
    assert all(d.ok and d.n == t.n_points for d in dets)
    assert np.sqrt(np.mean(e**2)) <= 0.025, np.sqrt(np.mean(e**2))
    low = hard_set("low_contrast", 3, seed=2)
    dets = detect([r.image for r in low.renderings], low.target, workers=2)
    e = np.concatenate([np.linalg.norm(d.pixels - r.pixels[d.ids], axis=1)
                        for d, r in zip(dets, low.renderings, strict=True)])
    assert np.sqrt(np.mean(e**2)) <= 0.10, np.sqrt(np.mean(e**2))


@pytest.mark.parametrize("depth", [12, 16, None])
def test_any_bit_depth_gives_the_corners_of_the_8_bit_render(depth):
    """The same scene at 8 bits, in a uint16 array at 12 or 16 bits, and as float in [0, 1]
    (and scaled to [0, 4095]): found alike, the corners equal within the quantisation."""
    K = np.array([[700.0, 0, 399.5], [0, 700.0, 299.5], [0, 0, 1]])
    cam = camcal.Camera("opencv5", K=K, dist=[-0.1, 0.03, 0, 0, 0], image_size=(800, 600))
    t = parse("chessboard:9x6:0.025")
    poses = random_poses(cam, t, 2, seed=8)
    for k, p in enumerate(poses):
        r8 = render(cam, t, p, blur_px=0.8, noise=1.0, seed=k)
        rd = render(cam, t, p, blur_px=0.8, noise=1.0, seed=k, bit_depth=depth)
        assert rd.image.dtype == (np.float32 if depth is None else np.uint16)
        variants = [rd.image] + ([rd.image * np.float32(4095.0)] if depth is None else [])
        a = detect_one(r8.image, t)
        for im in variants:
            b = detect_one(im, t)
            assert a.ok and b.ok, b.reason
            np.testing.assert_array_equal(a.ids, b.ids)
            assert np.abs(a.pixels - b.pixels).max() < 0.01
            # the deeper image is at least as close to the truth
            ea = np.sqrt(np.mean(np.sum((a.pixels - r8.pixels[a.ids]) ** 2, axis=1)))
            eb = np.sqrt(np.mean(np.sum((b.pixels - r8.pixels[b.ids]) ** 2, axis=1)))
            assert eb < ea + 0.002


def test_a_stated_bit_depth_and_16_bit_files(tmp_path):
    """A 12-bit image stored in a 16-bit PNG (values up to 4095) reads at 12 bits, and a stated
    bit depth gives the same corners; a bad bit depth is an InputError."""
    K = np.array([[700.0, 0, 399.5], [0, 700.0, 299.5], [0, 0, 1]])
    cam = camcal.Camera("pinhole", K=K, image_size=(800, 600))
    t = parse("chessboard:9x6:0.025")
    p = random_poses(cam, t, 1, seed=3)[0]
    r = render(cam, t, p, blur_px=0.8, noise=1.0, bit_depth=12)
    path = tmp_path / "board12.png"
    cv2.imwrite(str(path), r.image)
    a = detect_one(str(path), t)
    b = detect([r.image], t, bit_depth=12, workers=1)[0]
    assert a.ok and b.ok
    np.testing.assert_array_equal(a.pixels, b.pixels)
    assert np.linalg.norm(a.pixels - r.pixels, axis=1).max() < 0.1
    with pytest.raises(camcal.errors.InputError, match="bit_depth"):
        detect([r.image], t, bit_depth=0)


@pytest.fixture(scope="module")
def wide():
    return _rng_sensitive_view()


def _rng_sensitive_view():
    """A 12x9 board seen through a wide lens over clutter, searched for as 9x6: OpenCV's SB
    detector returns a different sub-grid (or none) depending on the state of OpenCV's random
    generator left by earlier calls, unless reseeded (its FLANN k-d tree is randomised)."""
    W, H = 1280, 960
    K = np.array([[600.0, 0, 639.5], [0, 600.0, 479.5], [0, 0, 1]])
    cam = camcal.Camera("opencv5", K=K, dist=[-0.3, 0.09, 0, 0, -0.01], image_size=(W, H))
    t = parse("chessboard:12x9:0.025")
    pose = random_poses(cam, t, 2, seed=7, tilt_deg=(20, 65), fill=(0.4, 0.9))[1]
    a = render(cam, t, pose, blur_px=0.8, levels=(25, 230, 0)).image.astype(np.float32)
    b = render(cam, t, pose, blur_px=0.8, levels=(25, 230, 255)).image.astype(np.float32)
    r = np.random.default_rng(1)
    tex = np.full((H, W), 128, np.float32)
    for _ in range(400):
        x, y = r.integers(0, W), r.integers(0, H)
        s = r.integers(5, 80, 2)
        cv2.rectangle(tex, (int(x), int(y)), (int(x + s[0]), int(y + s[1])),
                      float(r.integers(0, 255)), -1)
    tex = cv2.GaussianBlur(tex, (0, 0), 1.0)
    img = a + (b - a) / 255.0 * tex + r.normal(0, 2, a.shape)
    return np.clip(img, 0, 255).astype(np.uint8)


def test_the_sb_detector_is_reseeded_before_every_call(wide):
    """The cause of corners 55-320 px apart between runs on wide-angle images: OpenCV's SB
    detector draws its randomised k-d tree from the calling thread's generator, whose state
    earlier calls advance. On this view a raw call returns different sub-grids for different
    generator states; camcal's call returns the same whatever the state."""
    from camcal.detection.finders import _sb, reduce

    small, _, _ = reduce(wide, 640)
    flags = cv2.CALIB_CB_NORMALIZE_IMAGE
    raw, ours = set(), set()
    for state in range(12):
        cv2.setRNGSeed(state)
        found, c = cv2.findChessboardCornersSB(small, (9, 6), flags=flags)
        raw.add(c.tobytes() if found else None)
        cv2.setRNGSeed(state)
        found, c = _sb(small, (9, 6), flags)
        ours.add(c.tobytes() if found else None)
    assert len(raw) > 1  # the view does exercise the generator
    assert len(ours) == 1


def test_results_are_identical_for_any_worker_count_run_and_history(wide):
    """Bit-identical results for workers 1, 2 and 4, two runs, and after another history of
    OpenCV's random generator."""
    hs = hard_set("steep", 3, seed=5)
    sets = [([wide], parse("chessboard:9x6:0.025")), ([r.image for r in hs.renderings], hs.target)]
    for ims, t in sets:
        runs = [detect(ims + ims[:1], t, workers=w)[: len(ims)] for w in (1, 2, 4, 2)]
        cv2.setRNGSeed(12345)
        runs.append([detect_one(im, t) for im in ims])
        ref = runs[0]
        for run in runs[1:]:
            for a, b in zip(ref, run, strict=True):
                assert a.ok == b.ok and a.reason == b.reason
                assert np.array_equal(a.ids, b.ids) and np.array_equal(a.pixels, b.pixels)
                assert a.warnings == b.warnings and a.continues == b.continues
    assert sum(d.ok for d in ref) == 2  # the steep set: two of its three views are found


def test_coarse_corners_follow_the_pixel_centre_convention():
    """Corners found on a copy reduced 4x map back as u_full = 4 (u_small + 0.5) - 0.5: their
    mean offset from the truth is a fraction of a pixel (dropping the 0.5 shift would move
    every coarse corner by -1.5 px in both axes, which refinement would hide)."""
    K = np.array([[998.4, 0, 642.5], [0, 998.4, 477.5], [0, 0, 1]])
    cam = camcal.Camera("opencv5", K=K, dist=[-0.12, 0.05, 0, 0, 0], image_size=(1280, 960))
    t = parse("chessboard:9x6:0.025")
    opt = FinderOptions(detect_side=320)  # a 4x reduction
    d = []
    for k, p in enumerate(random_poses(cam, t, 3, seed=2, fill=(0.6, 0.8))):
        r = render(cam, t, p, blur_px=1.0, noise=1.0, seed=k)
        coarse, rung = coarse_chessboard(r.image, t, opt)
        assert coarse is not None and rung == "classic"
        e = coarse - r.pixels
        if np.mean(np.linalg.norm(e, axis=1)) > 20:  # OpenCV's order may start at either end
            e = coarse[::-1] - r.pixels
        d.append(e)
    bias = np.mean(np.concatenate(d), axis=0)
    assert np.all(np.abs(bias) < 0.5), bias


def test_a_board_larger_than_the_spec_is_reported(tmp_path):
    """Corners of a 9x6 sub-grid of a 10x7 board: the pattern is seen to continue on the two
    sides where the board goes on and on no other; check_board_size finds 10x7 by detecting
    again; the whole board, or the right spec, gives no such warning."""
    K = np.array([[700.0, 0, 399.5], [0, 700.0, 299.5], [0, 0, 1]])
    cam = camcal.Camera("opencv5", K=K, dist=[-0.1, 0.02, 0, 0, 0], image_size=(800, 600))
    big = parse("chessboard:10x7:0.025")
    small = parse("chessboard:9x6:0.025")
    rs = [render(cam, big, p, blur_px=0.7, noise=1.5, seed=k)
          for k, p in enumerate(random_poses(cam, big, 3, seed=6, fill=(0.5, 0.7)))]
    P = [r.pixels.reshape(7, 10, 2) for r in rs]
    for i0, j0, want in ((0, 0, ("+x", "+y")), (1, 1, ("-x", "-y")), (1, 0, ("-x", "+y"))):
        sub = P[0][j0 : j0 + 6, i0 : i0 + 9].reshape(-1, 2)
        assert grid_continues(rs[0].image, sub, small) == want
    assert grid_continues(rs[0].image, rs[0].pixels, big) == ()
    dets = [camcal.Detection(k, (800, 600), ids=small.ids.copy(),
                             pixels=p[:6, :9].reshape(-1, 2), object_points=small.object_points,
                             ok=True, target=small.spec,
                             continues=grid_continues(r.image, p[:6, :9].reshape(-1, 2), small))
            for k, (p, r) in enumerate(zip(P, rs, strict=True))]
    check = check_board_size(dets, images=[r.image for r in rs])
    assert check.larger and check.n_larger == 3
    assert check.fits == "chessboard:10x7:0.025"
    assert "10x7" in check.message and small.spec in check.message
    right = detect([r.image for r in rs], big, workers=2)
    assert all(d.ok and not d.continues and not d.warnings for d in right)
    assert not check_board_size(right).larger
    camcal.save_corners(dets, tmp_path / "c.json")
    back = camcal.load_corners(tmp_path / "c.json")
    assert [d.continues for d in back] == [d.continues for d in dets]


def test_a_board_an_earlier_version_found_is_found():
    """Issue 26: detection must never lose a board it used to find. A steep view at
    1280x960 (view 4 of the steep set, seed 5, rendered at scale 2) that the version of
    0c5d60c found by the SB detector on the image itself, which the ladder later dropped for
    SB on a 1024 px copy, where it is missed: the last rung searches there again."""
    from camcal.synth.hard import _scaled, _scene

    cam, t, poses, levels, noise = _scene("steep", 5, 5)
    r = render(_scaled(cam, 2), t, poses[4], blur_px=1.6, noise=noise, seed=5004, levels=levels)
    coarse, rung = coarse_chessboard(r.image, t)
    assert rung == "sb-finer", rung
    d = detect_one(r.image, t)
    assert d.ok and d.n == t.n_points, d.reason
    assert np.linalg.norm(d.pixels - r.pixels[d.ids], axis=1).max() < 0.5
