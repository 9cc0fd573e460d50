"""The fast paths of detection give the values of the plain computations they replace.

Each shortcut taken for speed (whole-batch sampling passes, the all-inside window mask, the
integer sharpness, the cached homography design, the one-gather bilinear lookup) is checked
here against a direct, independent computation of the same quantity, including the edge
cases (image borders, masks cut by a steep view, non-contiguous images).
"""

import numpy as np
import pytest

from camcal.detection import finders as fd
from camcal.detection import refine as rf
from camcal.detection.finders import _chessboard_window, sharpness
from camcal.targets import parse


def _image(seed=0, shape=(120, 160)):
    rng = np.random.default_rng(seed)
    return rng.integers(0, 256, shape).astype(np.uint8)


def _bilinear_reference(img, pts):
    """Bilinear interpolation one point at a time, in float64 (pixel centres at integers)."""
    out = np.empty(len(pts))
    for k, (x, y) in enumerate(pts):
        x0, y0 = int(np.floor(x)), int(np.floor(y))
        fx, fy = x - x0, y - y0
        a = img[y0, x0] * (1 - fx) + img[y0, x0 + 1] * fx
        b = img[y0 + 1, x0] * (1 - fx) + img[y0 + 1, x0 + 1] * fx
        out[k] = a * (1 - fy) + b * fy
    return out


@pytest.mark.parametrize("dtype", [np.uint8, np.float32])
def test_samples_are_bilinear_values_on_the_whole_pixel_grid(dtype):
    img = _image(1).astype(dtype)
    rng = np.random.default_rng(2)
    R = 4
    c = rng.uniform(10, 100, (7, 2))
    v, valid = rf._samples(img, c, R)
    assert v.shape == (7, 2 * R + 1, 2 * R + 1) and v.dtype == np.float32 and valid is None
    d = np.arange(-R, R + 1)
    for k in range(7):
        pts = np.stack(np.meshgrid(c[k, 0] + d, c[k, 1] + d), -1).reshape(-1, 2)
        ref = _bilinear_reference(img.astype(np.float64), pts).reshape(2 * R + 1, 2 * R + 1)
        np.testing.assert_allclose(v[k], ref, atol=2e-3)


def test_samples_near_the_border_mark_the_samples_outside_invalid():
    img = _image(3)
    R = 3
    c = np.array([[1.3, 50.2], [80.5, 118.6], [60.0, 60.0]])
    v, valid = rf._samples(img, c, R)
    assert valid is not None and valid.shape == v.shape
    h, w = img.shape
    d = np.arange(-R, R + 1)
    for k in range(3):
        xs = np.floor(c[k, 0]) + d
        ys = np.floor(c[k, 1]) + d
        inside = ((ys[:, None] >= 0) & (ys[:, None] + 1 < h)
                  & (xs[None, :] >= 0) & (xs[None, :] + 1 < w))
        np.testing.assert_array_equal(valid[k], inside)
        pts = np.stack(np.meshgrid(c[k, 0] + d, c[k, 1] + d), -1)
        ref = _bilinear_reference(img.astype(np.float64), pts[inside])
        np.testing.assert_allclose(v[k][inside], ref, atol=2e-3)


def _frames_with(J):
    m = J.shape[0]
    det = J[:, 0, 0] * J[:, 1, 1] - J[:, 0, 1] * J[:, 1, 0]
    return rf.LocalFrames(np.zeros((m, 3, 3)), J, np.sqrt(np.abs(det)), np.ones(m, bool))


def test_window_mask_shortcut_equals_the_test_of_every_offset():
    """The all-inside shortcut (a window holding its grid's four corners holds the grid) gives
    the mask of the per-offset test, for frames from frontal to steep, and on the boundary."""
    rng = np.random.default_rng(4)
    win = _chessboard_window(parse("chessboard:9x6:0.025"))
    R = 6
    m = 400
    scale = rng.uniform(5, 80, m) / win.pitch
    ang = rng.uniform(0, np.pi, m)
    tilt = rng.uniform(0.15, 1.0, m)  # foreshortening along one axis
    shear = rng.uniform(-0.4, 0.4, m)
    c, s = np.cos(ang), np.sin(ang)
    Rm = np.stack([np.stack([c, -s], -1), np.stack([s, c], -1)], 1)
    D = np.zeros((m, 2, 2))
    D[:, 0, 0] = 1.0
    D[:, 0, 1] = shear
    D[:, 1, 1] = tilt
    J = scale[:, None, None] * (Rm @ D)
    # a few frames sized so that the grid's corners sit on the window's edge
    edge = np.abs(np.linalg.inv(J[:20])).sum(axis=2).max(axis=1) * R
    J[:20] *= (edge / (win.half - 1.0 / scale[:20]))[:, None, None]
    frames = _frames_with(J)
    sel = np.arange(m)
    got = rf._window_mask(frames, win, R, 1.0, sel)
    inv = np.linalg.inv(J).astype(np.float32)
    g = np.arange(-R, R + 1, dtype=np.float32)
    half = win.half - 1.0 / np.maximum(frames.scale, 1e-9)
    for k in range(m):
        sx = inv[k, 0, 0] * g[None, :] + inv[k, 0, 1] * g[:, None]
        sy = inv[k, 1, 0] * g[None, :] + inv[k, 1, 1] * g[:, None]
        ref = (np.abs(sx) <= half[k]) & (np.abs(sy) <= half[k])
        np.testing.assert_array_equal(got[k], ref, err_msg=f"frame {k}")
    assert 0 < got.all(axis=(1, 2)).sum() < m  # both paths were taken


def _sharpness_reference(gray, pixels, r=4):
    """The definition: np.gradient on each float patch, np.hypot, max / (max - min)."""
    h, w = gray.shape
    c = np.rint(pixels).astype(int)
    ratios = []
    for x, y in c:
        ys = np.clip(np.arange(y - r, y + r + 1), 0, h - 1)
        xs = np.clip(np.arange(x - r, x + r + 1), 0, w - 1)
        p = gray[np.ix_(ys, xs)].astype(np.float64)
        gy, gx = np.gradient(p)
        contrast = p.max() - p.min()
        if contrast > 8:
            ratios.append(np.hypot(gx, gy).max() / contrast)
    return float(np.median(ratios)) if ratios else float("nan")


@pytest.mark.parametrize("r", [1, 2, 4, 6])
def test_integer_sharpness_equals_the_float_definition(r):
    rng = np.random.default_rng(r)
    for trial in range(20):
        g = _image(trial, (50, 70))
        if trial % 2:
            g = (g // 64 * 64).astype(np.uint8)  # flat areas and steps
        px = rng.uniform(-2, 72, (25, 2))
        px[:, 1] = np.clip(px[:, 1], -2, 52)
        ref = _sharpness_reference(g, px, r)
        got = sharpness(g, px, r)
        # the integer path takes one correctly rounded square root where np.hypot may be a
        # unit in the last place off: equal to within that
        np.testing.assert_allclose(got, ref, rtol=4e-16, err_msg=f"trial {trial}")
        as_float = sharpness(g.astype(np.float32), px, r)  # the float path
        np.testing.assert_allclose(as_float, got, rtol=4e-16)


def test_homography_fit_with_a_cached_design_equals_the_plain_fit():
    rng = np.random.default_rng(5)
    m, k = 6, 12
    src = rng.uniform(-3, 3, (m, k, 2))
    valid = rng.random((m, k)) > 0.2
    H0 = np.array([[40.0, 3.0, 300.0], [-2.0, 38.0, 200.0], [1e-3, -2e-3, 1.0]])
    dst = src @ H0[:2, :2].T + H0[:2, 2]
    dst /= (src @ H0[2, :2] + 1.0)[..., None]
    dst += rng.normal(0, 0.05, dst.shape)
    dst = np.where(valid[..., None], dst, 0.0)
    plain = rf._fit_homographies(src, dst, valid, check=False)
    cached = rf._fit_homographies(src, dst, valid, check=False,
                                  design=rf.homography_design(src, valid))
    np.testing.assert_array_equal(plain, cached)
    np.testing.assert_allclose(plain[0], H0, rtol=0.05, atol=0.05)


def test_bilinear_lookup_is_the_same_on_contiguous_and_strided_images():
    img = _image(6, (90, 130))
    strided = np.asfortranarray(img)
    assert not strided.flags.c_contiguous
    rng = np.random.default_rng(7)
    p = rng.uniform(-5, 135, (300, 2))  # some outside: clamped into the image
    a = fd._bilinear(img, p)
    b = fd._bilinear(strided, p)
    np.testing.assert_array_equal(a, b)
    inside = (p[:, 0] > 0) & (p[:, 0] < 128) & (p[:, 1] > 0) & (p[:, 1] < 88)
    np.testing.assert_allclose(a[inside], _bilinear_reference(img, p[inside]), atol=1e-9)


def test_patch_windows_view_is_the_same_for_contiguous_and_strided_images():
    img = _image(8, (40, 50))
    for src in (img, np.asfortranarray(img), img[:, ::2]):
        v = rf._windows(src, 5)
        assert v.shape == (src.shape[0] - 4, src.shape[1] - 4, 5, 5)
        assert not v.flags.writeable
        np.testing.assert_array_equal(v[7, 9], src[7:12, 9:14])


def _probe_errors(cam, big, pose, i0, j0):
    """Errors (squares) of grid_continues' probes around the 9x6 sub-grid at (i0, j0) of a
    10x7 board against their true projections: the biquadratic map and the homography."""
    small = parse("chessboard:9x6:0.025")
    geo = fd._beyond_geometry(small.cols, small.rows)
    sq = big.square
    j, i = np.mgrid[0:6, 0:9]
    board = np.stack([(i + i0) * sq, (j + j0) * sq, np.zeros(i.shape)], -1).reshape(-1, 3)
    px = cam.project(board, pose)
    lin = (geo.weights @ px).reshape(4, 9, 4, 2)
    dst = np.where(geo.valid[..., None], px[geo.sel], 0.0)
    H = rf._fit_homographies(geo.src, dst, geo.valid, check=False, design=geo.design)
    hom = rf._apply(H, geo.probes).reshape(4, 9, 4, 2)
    pb = geo.probes.reshape(4, 9, 4, 2)  # board positions of the probes, squares
    truth = cam.project(np.concatenate([(pb + (i0, j0)) * sq, np.zeros(pb.shape[:-1] + (1,))],
                                       -1), pose)
    step = np.median(np.linalg.norm(np.diff(px.reshape(6, 9, 2), axis=1), axis=-1))
    have = geo.have[..., None]
    err = lambda q: np.linalg.norm(q - truth, axis=-1)[np.broadcast_to(have, q.shape[:-1])]  # noqa: E731
    return err(lin) / step, err(hom) / step


@pytest.mark.parametrize("model, dist", [("opencv5", [-0.35, 0.12, 0.0, 0.0, -0.02]),
                                         ("fisheye", [0.05, -0.01, 0.002, 0.0])])
def test_wrong_size_probes_follow_perspective_and_distortion(model, dist):
    """The probes of the wrong-size check, extrapolated by the biquadratic of the nearest 3 x 3
    corners, land where the board's next line really is (nine in ten within a tenth of a
    square) on steep views through strongly distorting lenses, and closer, typically and at
    worst, than one homography of the three outer lines puts them (measured: median 0.01-0.02
    against 0.05-0.07 squares, worst 0.3-0.7 against 0.7-1.7)."""
    import camcal
    from camcal.synth import random_poses

    f = 330.0 if model == "fisheye" else 560.0
    K = np.array([[f, 0, 399.5], [0, f, 299.5], [0, 0, 1]])
    cam = camcal.Camera(model, K=K, dist=dist, image_size=(800, 600))
    big = parse("chessboard:10x7:0.025")
    lin, hom = [], []
    for pose in random_poses(cam, big, 6, seed=3, tilt_deg=(45.0, 65.0), fill=(0.5, 0.8)):
        for i0, j0 in ((0, 0), (1, 1)):
            a, b = _probe_errors(cam, big, pose, i0, j0)
            lin.append(a)
            hom.append(b)
    lin, hom = np.concatenate(lin), np.concatenate(hom)
    assert np.percentile(lin, 90) < 0.1, np.percentile(lin, 90)
    assert np.median(lin) < 0.5 * np.median(hom), (np.median(lin), np.median(hom))
    assert lin.max() < 0.6 * hom.max(), (lin.max(), hom.max())


@pytest.mark.parametrize("cols, rows", [(9, 6), (3, 3), (10, 7), (17, 3), (4, 2)])
def test_probe_weights_reproduce_every_biquadratic(cols, rows):
    """The wrong-size check's probe weights are a biquadratic extrapolation: applied to the
    values of any polynomial of degree <= 2 in each board coordinate at the corners they give
    its value at each probe (degree <= 1 across a side with only two lines)."""
    geo = fd._beyond_geometry(cols, rows)
    j, i = np.mgrid[0:rows, 0:cols]
    corners = np.stack([i.ravel(), j.ravel()], -1).astype(float)
    probes = geo.probes.reshape(-1, 2)
    used = np.repeat(geo.have.reshape(-1), 4)  # (4 n 4,)
    rng = np.random.default_rng(3)
    dx, dy = min(2, cols - 1), min(2, rows - 1)
    for _ in range(3):
        a = rng.normal(size=(dx + 1, dy + 1))

        def g(p, a=a):
            return sum(a[m, n] * p[:, 0] ** m * p[:, 1] ** n
                       for m in range(dx + 1) for n in range(dy + 1))

        got = geo.weights @ g(corners)
        np.testing.assert_allclose(got[used], g(probes)[used], atol=1e-9 * np.abs(a).sum())
    assert not geo.weights[~used].any()
