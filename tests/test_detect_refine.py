"""Sub-pixel refinement (camcal.detection.refine) against rendered truth, and its checks."""

import numpy as np
import pytest

import camcal
from camcal.detection import FinderOptions
from camcal.detection import refine as rf
from camcal.detection.finders import _april_window, _charuco_window, _chessboard_window
from camcal.synth import random_poses, render
from camcal.synth.flare import flare_set, radial_error
from camcal.targets import parse


@pytest.fixture(scope="module")
def cam():
    K = np.array([[900.0, 0, 479.5], [0, 900.0, 359.5], [0, 0, 1]])
    return camcal.Camera("opencv5", K=K, dist=[-0.15, 0.06, 0.0004, -0.0003, 0.0],
                         image_size=(960, 720))


def _views(cam, spec, n, seed, **kw):
    t = parse(spec)
    poses = random_poses(cam, t, n, seed=seed, fill=(0.45, 0.7), **kw)
    return t, [render(cam, t, p, blur_px=0.7, noise=2.0, seed=k) for k, p in enumerate(poses)]


def _window(t, ids):
    if t.kind == "chessboard":
        return _chessboard_window(t)
    if t.kind == "charuco":
        return _charuco_window(t, ids)
    return _april_window(t)


def _errors(t, rs, method, jitter=0.6, seed=0):
    """Refine from the truth moved by up to ``jitter`` px; errors against the truth."""
    rng = np.random.default_rng(seed)
    out = []
    for r in rs:
        ids = np.flatnonzero(r.visible)
        start = r.pixels[ids] + rng.uniform(-jitter, jitter, (ids.size, 2))
        got, notes = rf.refine(r.image, start, t.object_points[ids], _window(t, ids), method)
        e = np.linalg.norm(got - r.pixels[ids], axis=1)
        out.append(e[np.isfinite(e)])
    return np.concatenate(out)


@pytest.mark.parametrize("spec", ["chessboard:9x6:0.025",
                                  "charuco:8x6:0.03:0.022:DICT_4X4_50",
                                  "aprilgrid:5x4:0.04:0.3"])
def test_symmetry_refinement_beats_cornersubpix_on_every_board_type(cam, spec):
    """The default (symmetry) is the more accurate refinement by rendered truth, per board type
    (the finders' REFINEMENT table), and accurate to a few hundredths of a pixel."""
    t, rs = _views(cam, spec, 3, seed=4)
    sym = _errors(t, rs, "symmetry")
    sub = _errors(t, rs, "subpix")
    rms = lambda e: float(np.sqrt(np.mean(e**2)))  # noqa: E731
    assert sym.size >= 0.95 * sub.size
    assert rms(sym) < 0.03, rms(sym)
    assert rms(sym) < rms(sub), (rms(sym), rms(sub))
    assert sym.max() < 0.15


def test_symmetry_refinement_is_unbiased_at_low_contrast(cam):
    """35 grey levels of contrast under noise of 2.5: the estimating equation uses the symmetric
    part's gradient, so the corners show no pull towards pixel centres (mean error ~ 0)."""
    t = parse("chessboard:9x6:0.025")
    poses = random_poses(cam, t, 3, seed=9, fill=(0.45, 0.7))
    rs = [render(cam, t, p, blur_px=0.8, noise=2.5, seed=k, levels=(110, 145, 125))
          for k, p in enumerate(poses)]
    rng = np.random.default_rng(1)
    d = []
    for r in rs:
        start = r.pixels + rng.uniform(-0.5, 0.5, r.pixels.shape)
        got, _ = rf.refine(r.image, start, t.object_points, _chessboard_window(t))
        frac = r.pixels - np.floor(r.pixels)  # phase of the true corner within its pixel
        d.append(np.sign(frac - 0.5) * (got - r.pixels))  # > 0: pulled towards x.5
    d = np.concatenate(d)
    assert np.sqrt(np.mean(d**2)) < 0.08
    assert abs(np.mean(d)) < 0.01, np.mean(d)


def test_a_corner_that_runs_off_is_restarted_from_its_neighbours(cam):
    t, rs = _views(cam, "chessboard:9x6:0.025", 1, seed=2)
    r = rs[0]
    start = r.pixels.copy()
    # One corner starts half a square away: its own refinement climbs onto a neighbour's
    # edge or beyond the accepted move, so it must restart where its neighbours put it.
    fr = rf.local_frames(r.pixels, t.object_points, rf.neighbours(t.object_points, 1.5 * t.square))
    start[22] += fr.J[22] @ np.array([0.5 * t.square, 0.45 * t.square])
    got, notes = rf.refine(r.image, start, t.object_points, _chessboard_window(t))
    assert notes == []
    assert np.linalg.norm(got[22] - r.pixels[22]) < 0.1


def test_a_corner_on_a_blank_patch_is_dropped_with_a_reason(cam):
    t, rs = _views(cam, "chessboard:9x6:0.025", 1, seed=3)
    r = rs[0]
    img = r.image.copy()
    u, v = np.rint(r.pixels[30]).astype(int)
    img[v - 14 : v + 15, u - 14 : u + 15] = 128  # the corner is covered (a smudge, a glare)
    got, notes = rf.refine(img, r.pixels, t.object_points, _chessboard_window(t))
    assert [k for k, _ in notes] == [30]
    assert "corner 30 dropped" in notes[0][1] and "refinement" in notes[0][1]
    assert np.all(np.isnan(got[30]))
    keep = np.arange(t.n_points) != 30
    assert np.linalg.norm(got[keep] - r.pixels[keep], axis=1).max() < 0.15


def test_windows_follow_the_board_and_stay_inside_its_outer_squares(cam):
    """Under foreshortening the window shrinks along the compressed axis: every sample offset
    of every corner maps to within h of the corner in board units (never past the outer ring
    of squares, which is a whole square wide)."""
    t = parse("chessboard:9x6:0.025")
    pose = random_poses(cam, t, 1, seed=5, tilt_deg=(60.0, 65.0), fill=(0.4, 0.5))[0]
    r = render(cam, t, pose, blur_px=0.7)
    win = _chessboard_window(t)
    fr = rf.local_frames(r.pixels, t.object_points, rf.neighbours(t.object_points, win.radius))
    sel = np.arange(t.n_points)
    R = 8
    mask = rf._window_mask(fr, win, R, 1.0, sel)
    g = np.arange(-R, R + 1)
    dy, dx = np.meshgrid(g, g, indexing="ij")
    for k in sel:
        d = np.stack([dx[mask[k]], dy[mask[k]]], -1).astype(float)
        # the true board position of each used sample, from the exact camera model
        rays = cam.unproject(r.pixels[k] + d)
        Rb, tb = pose.R, pose.t
        c = -Rb.T @ tb
        dirs = rays @ Rb
        lam = -c[2] / dirs[:, 2]
        xy = c[:2] + lam[:, None] * dirs[:, :2] - t.object_points[k, :2]
        assert np.abs(xy).max() < 0.6 * t.square, (k, np.abs(xy).max() / t.square)
    # and the window is anisotropic where the board is foreshortened
    J = fr.J
    sv = np.linalg.svd(J, compute_uv=False)
    assert np.max(sv[:, 0] / sv[:, 1]) > 1.8


def test_refine_rejects_an_unknown_method():
    t = parse("chessboard:4x3:0.03")
    with pytest.raises(ValueError, match="symmetry"):
        rf.refine(np.zeros((50, 50), np.uint8), np.zeros((12, 2)), t.object_points,
                  _chessboard_window(t), method="magic")


def test_the_default_is_unbiased_under_an_off_axis_flare():
    """Lateral and longitudinal colour mixed into grey (camcal.synth.render's bands: a fifth
    of the light magnified by 0.8 % and defocused, a faint flare on the outer side of every
    edge, growing with the distance from the axis, as OpenCV's sample images show): the
    point-symmetry of the image itself is pulled outwards by 0.15-0.3 px beyond 200 px from
    the axis; the default, corrected by the symmetry of the high-passed image, stays within
    0.05 px there and within 0.05 px RMS overall."""
    hs = flare_set("moderate", 6)
    rs, t = hs.renderings, hs.target

    def radial(method):
        dets = camcal.detect([r.image for r in rs], t, workers=1,
                             options=FinderOptions(refine=method))
        assert all(d.ok and d.n == t.n_points for d in dets)
        found = np.concatenate([d.pixels for d in dets])
        truth = np.concatenate([r.pixels for r in rs])
        return (*radial_error(found, truth, hs.camera.K[:2, 2]),
                np.linalg.norm(found - truth, axis=1))

    plain, dist, _ = radial("symmetry-plain")
    far = dist > 200
    assert far.sum() >= 30
    assert plain[far].mean() > 0.15, plain[far].mean()  # the flare does pull
    ours, _, err = radial("symmetry")
    assert abs(ours[far].mean()) < 0.05, ours[far].mean()
    assert abs(ours[~far].mean()) < 0.05, ours[~far].mean()
    assert np.sqrt(np.mean(err**2)) < 0.05, np.sqrt(np.mean(err**2))


def test_the_flare_correction_holds_where_the_flare_is_strong():
    """Under a strong flare the high-passed corners far from the axis start 0.6 px from their
    fixed point; two damped steps did not settle them, so they were left out and the outer
    corners kept the whole flare (+0.61 px at 300-400 px, as the plain symmetry) while the
    inner ones were corrected: a trend that bent k1. They are now followed to convergence."""
    hs = flare_set("strong", 20, views=[1])
    t, r = hs.target, hs.renderings[0]
    for method, lo, hi in (("symmetry-plain", 0.4, 1.0), ("symmetry", -0.08, 0.08)):
        d = camcal.detect([r.image], t, workers=1, options=FinderOptions(refine=method))[0]
        assert d.ok and d.n == t.n_points
        radial, dist = radial_error(d.pixels, r.pixels, hs.camera.K[:2, 2])
        far = dist > 250
        assert far.sum() >= 30
        assert lo < radial[far].mean() < hi, (method, radial[far].mean())


def test_corners_on_the_edge_are_checked_when_their_neighbours_are_rejected():
    """On the bottom row of this view (the board cut by the image's border) the coarse starts
    are 6-9 px off; three corners side by side ended 10 px off the truth and were kept: the
    middle one, its two neighbours on the row rejected, had only three known neighbours, all
    on the row above, so nothing could check it, and the other two were restarted from a
    prediction that used it. Predicted from the points within three squares it is rejected
    like the others, and all three are recovered."""
    hs = flare_set("strong", 20, views=[9])
    t, r = hs.target, hs.renderings[0]
    for method in ("symmetry", "symmetry-plain"):
        d = camcal.detect([r.image], t, workers=1, options=FinderOptions(refine=method))[0]
        assert d.ok
        err = np.linalg.norm(d.pixels - r.pixels[d.ids], axis=1)
        assert err.max() < 1.0, (method, np.flatnonzero(err > 1.0))
        assert d.n == t.n_points


def test_the_flare_correction_ignores_a_corner_that_settled_elsewhere():
    """The pooled offsets follow a smooth field over the board; one high-passed corner that
    settled 2 px away (another feature) moves neither its own correction nor its
    neighbours'."""
    t = parse("chessboard:9x6:0.025")
    xy = t.object_points[:, :2] / t.square
    field = np.stack([0.05 + 0.02 * xy[:, 0], -0.03 + 0.01 * xy[:, 1]], -1)
    good = np.ones(t.n_points, bool)
    fit, lever, used = rf._robust_pool(field, good, t.object_points, t.square)
    np.testing.assert_allclose(fit, field, atol=1e-12)
    assert used.all() and np.all((lever > 0) & (lever < 1))
    bad = field.copy()
    bad[45] += [-0.2, 2.0]
    fit, lever, used = rf._robust_pool(bad, good, t.object_points, t.square)
    assert np.abs(fit - field).max() < 1e-9
    assert np.flatnonzero(~used).tolist() == [45]
    # the leverages of the fits without point 45: each fit's response to its own offset, as
    # the explicit least-squares fits give it
    for i in np.flatnonzero(used)[::7]:
        unit = np.zeros_like(field)
        unit[i, 0] = 1.0
        assert lever[i] == pytest.approx(
            _explicit_pooled_fit(unit, used, t.object_points, t.square)[i, 0], abs=1e-12)


def _explicit_pooled_fit(d, good, obj, pitch):
    """The pooled fit point by point: each point's good neighbours within _POOL squares (itself
    included), an affine least-squares fit by numpy.linalg.lstsq evaluated at the point; their
    mean where fewer than three or collinear, zero where none."""
    xy = obj[:, :2] / pitch
    out = np.zeros_like(d)
    for i in range(len(d)):
        near = good & (np.linalg.norm(xy - xy[i], axis=1) <= rf._POOL * (1 + 1e-9))
        if not near.any():
            continue
        s = xy[near] - xy[i]
        A = np.column_stack([np.ones(len(s)), s])
        if near.sum() >= 3 and np.linalg.matrix_rank(A) == 3:
            out[i] = np.linalg.lstsq(A, d[near], rcond=None)[0][0]
        else:
            out[i] = d[near].mean(axis=0)
    return out


@pytest.mark.parametrize("spec", ["chessboard:9x6:0.025", "chessboard:13x12:0.02",
                                  "charuco:5x4:0.03:0.022:DICT_4X4_50"])
def test_the_pooled_flare_offsets_are_the_explicit_affine_fits(spec):
    """The closed-form pool weights (every point at once) against one least-squares fit per
    point, for a whole board, boards with most or few corners good (fits that fall back to
    the mean) and a partial board (a subset of the points, as ChArUco detections are)."""
    t = parse(spec)
    obj, pitch = t.object_points, t.square
    rng = np.random.default_rng(7)
    m = obj.shape[0]
    d = rng.normal(0.0, 0.1, (m, 2))
    W = rf._pool_weights(obj, pitch)
    np.testing.assert_allclose(W @ d, _explicit_pooled_fit(d, np.ones(m, bool), obj, pitch),
                               atol=1e-12)
    for frac in (0.9, 0.3, 0.08):
        good = rng.random(m) < frac
        fit, lever = rf._pooled(d, good, obj, pitch)
        np.testing.assert_allclose(fit, _explicit_pooled_fit(d, good, obj, pitch), atol=1e-12)
        # the leverage: the fit's response to the point's own offset
        unit = np.zeros((m, 2))
        for i in np.flatnonzero(good)[:5]:
            unit[:] = 0.0
            unit[i, 0] = 1.0
            assert lever[i] == pytest.approx(_explicit_pooled_fit(unit, good, obj, pitch)[i, 0],
                                             abs=1e-12)
    keep = rng.random(m) < 0.6
    sub = obj[keep]
    np.testing.assert_allclose(rf._pool_weights(sub, pitch) @ d[keep],
                               _explicit_pooled_fit(d[keep], np.ones(sub.shape[0], bool), sub,
                                                    pitch), atol=1e-12)


def test_the_flare_correction_shrinks_what_is_noise():
    """Offsets that are pure noise (no flare) are shrunk to almost nothing; offsets far above
    their noise are kept."""
    t = parse("chessboard:9x6:0.025")
    rng = np.random.default_rng(0)
    noise = rng.normal(0.0, 0.03, (t.n_points, 2))
    good = np.ones(t.n_points, bool)
    fit, lever, used = rf._robust_pool(noise, good, t.object_points, t.square)
    assert np.abs(rf._shrunk(fit, lever, used, noise)).max() < 0.3 * np.abs(fit).max()
    xy = t.object_points[:, :2] / t.square
    flare = np.stack([0.1 + 0.02 * xy[:, 0], 0.05 + 0.02 * xy[:, 1]], -1) + noise
    fit, lever, used = rf._robust_pool(flare, good, t.object_points, t.square)
    kept = rf._shrunk(fit, lever, used, flare)
    np.testing.assert_allclose(kept, fit, rtol=0.05)
