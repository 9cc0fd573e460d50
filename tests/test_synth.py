"""Tests of camcal.synth: scene generation and exact observations."""

import cv2
import numpy as np
import pytest

import camcal
from camcal.errors import InputError
from camcal.synth import in_image, observe, random_poses


def _board(cols=9, rows=6, square=0.025):
    g = np.mgrid[0:cols, 0:rows].T.reshape(-1, 2) * square
    return np.hstack([g, np.zeros((g.shape[0], 1))])


@pytest.fixture(scope="module")
def cam():
    K = np.array([[800.0, 0, 319.5], [0, 810.0, 239.5], [0, 0, 1]])
    return camcal.Camera("pinhole", K=K, image_size=(640, 480))


def test_random_poses_are_seeded_and_in_view(cam):
    X = _board()
    a = random_poses(cam, X, 12, seed=3)
    b = random_poses(cam, X, 12, seed=3)
    c = random_poses(cam, X, 12, seed=4)
    assert len(a) == 12
    assert all(np.allclose(p.matrix, q.matrix) for p, q in zip(a, b, strict=True))
    assert not np.allclose(a[0].matrix, c[0].matrix)
    for p in a:
        uv = cam.project(X, p)
        assert np.all(in_image(uv, cam.image_size, margin=10.0))
        # tilt = angle between the board normal and the optical axis
        tilt = np.degrees(np.arccos(p.R[2, 2]))
        assert 10.0 - 1e-9 <= tilt <= 50.0 + 1e-9
        assert np.all(p.apply(X)[:, 2] > 0)


def test_random_poses_cover_the_image(cam):
    X = _board()
    poses = random_poses(cam, X, 9, seed=0)
    uv = np.concatenate(observe(cam, X, poses))
    w, h = cam.image_size
    hist, _, _ = np.histogram2d(uv[:, 0], uv[:, 1], bins=3, range=[[0, w], [0, h]])
    assert np.all(hist > 0), hist  # every ninth of the image holds corners


def test_observe_matches_opencv_projection(cam):
    X = _board()
    poses = random_poses(cam, X, 4, seed=1)
    dist = np.zeros(5)
    for pose, uv in zip(poses, observe(cam, X, poses), strict=True):
        ref, _ = cv2.projectPoints(X, pose.rvec, pose.t, cam.K, dist)
        np.testing.assert_allclose(uv, ref.reshape(-1, 2), atol=1e-9)


def test_observe_noise_statistics(cam):
    X = _board(20, 20, 0.005)
    poses = random_poses(cam, X, 3, seed=2)
    exact = observe(cam, X, poses)
    noisy = observe(cam, X, poses, noise_px=0.5, seed=7)
    again = observe(cam, X, poses, noise_px=0.5, seed=7)
    d = np.concatenate(noisy) - np.concatenate(exact)
    assert abs(d.std() - 0.5) < 0.03
    assert abs(d.mean()) < 0.03
    assert np.array_equal(np.concatenate(noisy), np.concatenate(again))


def test_observe_outside_raises_unless_allowed(cam):
    X = _board()
    far_left = camcal.Pose.from_rvec([0, 0, 0], [-1.0, 0, 1.0])
    with pytest.raises(InputError, match="outside"):
        observe(cam, X, [far_left])
    uv = observe(cam, X, [far_left], allow_outside=True)[0]
    assert uv.shape == (54, 2) and np.all(uv[:, 0] < 0)


def test_random_poses_bad_input(cam):
    X = _board()
    with pytest.raises(InputError):
        random_poses(cam, X, 0)
    with pytest.raises(InputError):
        random_poses(camcal.Camera("pinhole", K=cam.K), X, 3)  # no image size
    with pytest.raises(InputError):
        random_poses(cam, np.zeros((5, 2)), 3)
    with pytest.raises(camcal.errors.DegenerateError):
        random_poses(cam, X * 1000, 2, fill=(5.0, 6.0), max_tries=20)


# --- renderer ------------------------------------------------------------------------------

from camcal.synth import pattern_labels, render  # noqa: E402
from camcal.targets import parse  # noqa: E402


def test_box_filter_is_exact_on_a_fronto_parallel_edge():
    """Squares of exactly 10 px with edges at 0.3 px inside a pixel: the edge pixels must be
    the exact 0.3 / 0.7 mix of black and white (area coverage)."""
    t = parse("chessboard:4x3:1.0")
    K = np.array([[10.0, 0, 20.0], [0, 10.0, 20.0], [0, 0, 1]])
    cam = camcal.Camera("pinhole", K=K, image_size=(80, 70))
    # board x = 0 at u = 20 + 10 * 0.02 + ..., put corner 0 at pixel (25.2, 25.2): pixel
    # 25 covers [24.5, 25.5], so 0.3 of it lies left of the edge.
    pose = camcal.Pose(np.eye(3), [0.52, 0.52, 1.0])
    r = render(cam, t, pose, supersample=10, levels=(0.0, 200.0, 100.0))
    np.testing.assert_allclose(r.pixels[0], [25.2, 25.2], atol=1e-12)
    row = r.image[30].astype(float)  # square row b = 1 (y in [25.2, 35.2] px)
    # Pixel 25 spans u in [24.5, 25.5]: 0.7 of it on square (0, 1) (white, a + b odd), 0.3 on
    # square (1, 1) (black); pixel 35: 0.7 on (1, 1) black, 0.3 on (2, 1) white.
    assert row[25] == round(0.7 * 200.0)
    assert row[35] == round(0.3 * 200.0)
    assert row[28] == 0 and row[38] == 200


@pytest.mark.parametrize(
    "model, dist",
    [("pinhole", None), ("opencv5", [-0.25, 0.08, 0.001, -0.0005, 0.0]),
     ("fisheye", [0.1, -0.02, 0.0, 0.0])],
)
def test_rendered_corners_agree_with_opencv_subpixel_through_distortion(model, dist):
    """Render through a lens (its exact inverse) and locate the corners with OpenCV's own
    detector + cornerSubPix: they must land on Camera.project of the object points, with no
    bias (cornerSubPix alone scatters by a few hundredths of a pixel on tilted views)."""
    import cv2

    t = parse("chessboard:9x6:0.03")
    K = np.array([[700.0, 0, 330.0], [0, 700.0, 245.0], [0, 0, 1]])
    cam = camcal.Camera(model, K=K, dist=dist, image_size=(640, 480))
    errs = []
    for pose in random_poses(cam, t, 3, seed=5):
        r = render(cam, t, pose, supersample=6, blur_px=1.0)
        ok, c = cv2.findChessboardCorners(r.image, (9, 6))
        assert ok
        c = cv2.cornerSubPix(r.image, c, (5, 5), (-1, -1),
                             (cv2.TERM_CRITERIA_EPS + cv2.TERM_CRITERIA_COUNT, 50, 1e-4))
        c = c.reshape(-1, 2)
        if np.abs(c - r.pixels).max() > np.abs(c[::-1] - r.pixels).max():
            c = c[::-1]  # OpenCV's ordering may start at either end
        errs.append(c - r.pixels)
    e = np.concatenate(errs)
    assert np.abs(e.mean(axis=0)).max() < 0.01
    assert np.sqrt((e**2).sum(axis=1).mean()) < 0.06
    assert np.linalg.norm(e, axis=1).max() < 0.2


def test_render_blur_noise_and_truth():
    t = parse("aprilgrid:3x2:0.05:0.3")
    K = np.array([[500.0, 0, 159.5], [0, 500.0, 119.5], [0, 0, 1]])
    cam = camcal.Camera("pinhole", K=K, image_size=(320, 240))
    pose = random_poses(cam, t, 1, seed=0)[0]
    a = render(cam, t, pose)
    b = render(cam, t, pose, noise=3.0, seed=1)
    c = render(cam, t, pose, blur_px=1.5)
    assert a.image.dtype == np.uint8 and a.image.shape == (240, 320)
    d = b.image.astype(float) - a.image
    assert 2.5 < d.std() < 3.5
    assert np.abs(np.diff(c.image.astype(float), axis=1)).max() < np.abs(
        np.diff(a.image.astype(float), axis=1)).max()
    np.testing.assert_allclose(a.pixels, cam.project(t.object_points, pose))
    assert a.visible.all() and np.array_equal(a.ids, t.ids)


def test_pattern_labels_match_the_board_layouts():
    t = parse("chessboard:3x2:1.0")
    x = np.array([-0.5, 0.5, -0.5, 3.5, -1.5, 10.0])
    y = np.array([-0.5, -0.5, 0.5, 2.5, 0.0, 0.0])
    # outer corner square black, its neighbours white, opposite corner (3,2) parity 5 -> white,
    # margin white, far away background
    np.testing.assert_array_equal(pattern_labels(t, x, y), [0, 1, 1, 1, 1, 2])
    ch = parse("charuco:5x4:1.0:0.6:DICT_4X4_50")
    # square (0,0) is black; square (1,0) holds marker 0 whose one-module border is black
    np.testing.assert_array_equal(pattern_labels(ch, np.array([0.5, 1.05, 1.25]),
                                                 np.array([0.5, 0.5, 0.25])), [0, 1, 0])


@pytest.mark.parametrize("depth", [8, 10, 12, 16, None])
def test_render_at_any_bit_depth_is_the_same_scene(depth):
    from camcal.synth import render
    from camcal.targets import parse

    K = np.array([[500.0, 0, 159.5], [0, 500.0, 119.5], [0, 0, 1]])
    cam = camcal.Camera("pinhole", K=K, image_size=(320, 240))
    t = parse("chessboard:5x4:0.03")
    pose = random_poses(cam, t, 1, seed=1)[0]
    r8 = render(cam, t, pose, blur_px=0.7, noise=1.0, seed=3)
    rd = render(cam, t, pose, blur_px=0.7, noise=1.0, seed=3, bit_depth=depth)
    np.testing.assert_array_equal(rd.pixels, r8.pixels)
    if depth is None:
        assert rd.image.dtype == np.float32 and rd.image.min() >= 0 and rd.image.max() <= 1
        scaled = rd.image * 255.0
    else:
        assert rd.image.dtype == (np.uint8 if depth == 8 else np.uint16)
        top = 2**depth - 1
        assert rd.image.max() <= top
        scaled = rd.image.astype(np.float64) * 255.0 / top
    # the same scene: within the 8-bit image's own rounding (half a grey level) and the
    # deeper quantisation
    assert np.abs(scaled - r8.image).max() <= 0.5 + 255.0 / 2 ** (depth or 24) + 1e-6


def test_render_rejects_a_bad_bit_depth():
    from camcal.synth import render

    cam = camcal.Camera("pinhole", K=np.eye(3) * [100, 100, 1], image_size=(40, 30))
    with pytest.raises(InputError, match="bit_depth"):
        render(cam, "chessboard:3x3:0.01", camcal.Pose(np.eye(3), [0, 0, 1.0]), bit_depth=7)


def test_hard_sets_have_the_stated_geometry():
    from camcal.synth import hard_set

    steep = hard_set("steep", 3, seed=2)
    assert steep.target.spec == "chessboard:13x12:0.02" and steep.camera.image_size == (640, 480)
    for p, r in zip(steep.poses, steep.renderings, strict=True):
        tilt = np.degrees(np.arccos(abs(p.R[2, 2])))
        assert 60.0 - 1e-9 <= tilt <= 75.0 + 1e-9
        span = (r.pixels.max(axis=0) - r.pixels.min(axis=0)) / [640, 480]
        assert span.max() >= 0.6 and np.all(r.visible)
    border = hard_set("border", 4, seed=2)
    for r in border.renderings:
        gap = np.min(np.concatenate([r.pixels + 0.5, [640 - 0.5, 480 - 0.5] - r.pixels]))
        assert 2.0 - 1e-6 <= gap <= 5.0 + 1e-6, gap
    fish = hard_set("fisheye180", 2, seed=2)
    ray = fish.camera.unproject(np.array([319.5, 479.4]))  # the bottom edge of the frame
    assert np.degrees(np.arccos(ray[2])) == pytest.approx(90.0, abs=0.1)
    low = hard_set("low_contrast", 1, seed=2).renderings[0].image
    assert 30 <= np.percentile(low, 99) - np.percentile(low, 1) <= 60
    with pytest.raises(InputError, match="steep"):
        hard_set("glare")


def test_board_points_are_the_chessboard_targets_corners():
    from camcal.synth import board_points
    from camcal.targets import parse

    P = board_points(10, 7, 0.03)
    np.testing.assert_array_equal(P, parse("chessboard:10x7:0.03").object_points)
    assert P.shape == (70, 3) and np.all(P[:, 2] == 0)
    np.testing.assert_allclose(P[1] - P[0], [0.03, 0, 0])  # x runs fastest
    np.testing.assert_allclose(P[10] - P[0], [0, 0.03, 0])


def test_spectral_bands_magnify_about_the_optical_axis_and_add_up():
    """One band magnified by 1 % puts every corner 1 % further from the optical axis (the
    truth stays the main band's); one sharp band, or the same band at another weight, is the
    default render; bands are checked."""
    from camcal.synth.render import Band

    K = np.array([[535.0, 0, 342.0], [0, 535.0, 234.0], [0, 0, 1]])
    cam = camcal.Camera("opencv5", K=K, dist=[-0.28, 0.1, 0, 0, 0], image_size=(640, 480))
    t = camcal.targets.parse("chessboard:9x6:0.03")
    pose = random_poses(cam, t, 1, seed=3)[0]
    plain = camcal.synth.render(cam, t, pose, blur_px=0.8, noise=1.5)
    for bands in ([Band(1.0)], [Band(3.0)], [(0.5,), (0.5, 0.0, 0.0)]):
        again = camcal.synth.render(cam, t, pose, blur_px=0.8, noise=1.5, bands=bands)
        np.testing.assert_array_equal(again.image, plain.image)
    big = camcal.synth.render(cam, t, pose, blur_px=0.8, bands=[Band(1.0, 0.01)])
    np.testing.assert_array_equal(big.pixels, plain.pixels)
    d = camcal.detect([big.image], t, workers=1)[0]
    axis = np.array([342.0, 234.0])
    moved = axis + (plain.pixels - axis) * 1.01
    assert np.abs(d.pixels - moved).max() < 0.1
    assert np.abs(d.pixels - plain.pixels).max() > 1.5  # the corners did move
    # a faint defocused band adds a flare: the image changes, the truth does not
    flare = camcal.synth.render(cam, t, pose, blur_px=0.8, noise=1.5,
                                bands=[Band(0.8), Band(0.2, 0.008, 1.8)])
    assert np.abs(flare.image.astype(int) - plain.image).max() > 20
    np.testing.assert_array_equal(flare.pixels, plain.pixels)
    for bad in ([], [Band(0.0)], [Band(1.0, 0.0, -1.0)], [Band(-1.0), Band(2.0)],
                [Band(1.0, -0.6)], ["x"]):
        with pytest.raises(InputError, match="bands"):
            camcal.synth.render(cam, t, pose, bands=bad)


@pytest.mark.parametrize("spec", ["aprilgrid:6x6:0.05:0.3", "charuco:11x8:0.02:0.015:DICT_5X5_100"])
def test_wide_field_poses_show_the_printed_face(spec):
    """The fisheye hard set's pose generator turns each target's printed face to the camera
    (an AprilGrid's z axis comes out of its face, a ChArUco board's goes into it): OpenCV
    decodes the markers of the render as it is, and none of its mirror image."""
    from camcal.synth.hard import _fisheye_poses

    t = parse(spec)
    f = 640 / (np.pi / 2)
    cam = camcal.Camera("fisheye", K=[[f, 0, 639.5], [0, f, 479.5], [0, 0, 1]],
                        dist=[0.0] * 4, image_size=(1280, 960))
    d = cv2.aruco.getPredefinedDictionary(cv2.aruco.DICT_APRILTAG_36h11 if t.kind == "aprilgrid"
                                          else cv2.aruco.DICT_5X5_100)
    p = cv2.aruco.DetectorParameters()
    p.markerBorderBits = 2 if t.kind == "aprilgrid" else 1
    det = cv2.aruco.ArucoDetector(d, p)
    for pose in _fisheye_poses(cam, t, 3, np.random.default_rng(4)):
        im = render(cam, t, pose, blur_px=0.8, noise=2.0, seed=0).image
        seen, mirrored = (0 if (ids := det.detectMarkers(x)[1]) is None else len(ids)
                          for x in (im, cv2.flip(im, 1)))
        assert seen >= 20 and mirrored == 0


def test_flare_sets_render_the_views_asked_for():
    """A flare set's chosen views are those of the whole set, image for image; without the
    flare the same poses render otherwise; an unknown strength is named."""
    from camcal.synth import flare_set

    whole = flare_set("strong", 4)
    part = flare_set("strong", 4, views=[2])
    assert part.poses[0] is not None and np.array_equal(part.renderings[0].image,
                                                        whole.renderings[2].image)
    clean = flare_set("strong", 4, views=[2], flare=False)
    np.testing.assert_allclose(clean.renderings[0].pixels, part.renderings[0].pixels)
    assert not np.array_equal(clean.renderings[0].image, part.renderings[0].image)
    with pytest.raises(InputError, match="moderate"):
        flare_set("huge", 3)
