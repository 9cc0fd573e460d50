"""Informative view selection (camcal.capture.selection) and its engine, the per-view information
of camcal.capture.information: checked against the calibration's own covariance and projection
uncertainty, and on synthetic views whose truth is known."""

import warnings

import numpy as np
import pytest

import camcal
from camcal.calibration.views import resolve_fix
from camcal.capture import ViewSelection, select_views
from camcal.capture.information import (
    Linearisation,
    ProjectionGrid,
    Totals,
    cell_centres,
    log_det,
    worst_sigma,
)
from camcal.capture.selection import view_weights
from camcal.errors import InputError
from camcal.synth import in_image, observe, random_poses

T = camcal.targets.parse("chessboard:9x6:0.03")
SIZE = (640, 480)
K = np.array([[500.0, 0, 319.5], [0, 500.0, 239.5], [0, 0, 1]])


def _cam(k1=-0.2, k2=0.05, scale=1.0):
    return camcal.Camera("opencv5", K=K * np.array([[scale], [scale], [1]]),
                         dist=[k1, k2, 0.0, 0.0, 0.0], image_size=SIZE)


def _calibrate(views, **kw):
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        return camcal.calibrate([v[0] for v in views], [v[1] for v in views], SIZE, **kw)


def _lin(res_cameras, names, cam_from_rig, sigma, fix=("skew",)):
    parts = []
    for n in names:
        cam = res_cameras[n]
        fixed, aspect = resolve_fix(cam.lens, fix)
        parts.append((n, cam, tuple(p for p in cam.param_names if p not in fixed), aspect,
                      cam_from_rig[n]))
    return Linearisation(parts, sigma)


@pytest.fixture(scope="module")
def single():
    cam = _cam()
    poses = random_poses(cam, T, 12, seed=1)
    uv = observe(cam, T.object_points, poses, noise_px=0.3, seed=2)
    views = [(T.object_points, u) for u in uv]
    return cam, views, _calibrate(views, reject=False)


def test_information_is_the_calibrations_covariance_and_projection_uncertainty(single):
    _, views, res = single
    lin = _lin({"camera": res.camera}, ["camera"], {"camera": camcal.Pose.identity()},
               res.sigma)
    blocks = lin.blocks([views], res.cam_from_board)
    tot = Totals.empty(blocks).without_prior().add(blocks, np.arange(blocks.n))
    C = res.sigma ** 2 * np.linalg.inv(tot.info)
    scale = np.sqrt(np.outer(np.diag(C), np.diag(C)))
    assert np.max(np.abs(C - res.covariance) / scale) < 1e-4
    d = 0.6
    w = worst_sigma(ProjectionGrid(lin, d), tot, per_pixel=True)
    px = cell_centres(SIZE)
    expect = np.concatenate([res.projection_uncertainty(px, d)[:, 0],
                             res.projection_uncertainty(px, None)[:, 0]])
    np.testing.assert_allclose(w, expect, rtol=1e-4)
    # the candidate form (the set plus one more view) is the set's value computed afresh
    part = Totals.empty(blocks).without_prior().add(blocks, np.arange(blocks.n - 1))
    one = worst_sigma(ProjectionGrid(lin, d), part, blocks.take([blocks.n - 1]))
    assert one[0] == pytest.approx(float(w.max()), rel=1e-9)
    assert log_det(part, blocks.take([blocks.n - 1]))[0] == pytest.approx(
        float(log_det(tot)), rel=1e-12)


@pytest.fixture(scope="module")
def rig():
    left = _cam()
    right = _cam(-0.15, 0.03, 1.02)
    right_from_left = camcal.Pose.from_rvec([0, 0.05, 0], [-0.12, 0, 0])
    poses = random_poses(left, T, 24, seed=3, fill=(0.3, 0.5))
    rng = np.random.default_rng(0)
    vl, vr = [], []
    for p in poses:
        ul = left.project(T.object_points, p)
        ur = right.project(T.object_points, right_from_left @ p)
        vl.append((T.object_points, ul + rng.normal(0, 0.2, ul.shape))
                  if in_image(ul, SIZE, 5).all() else None)
        vr.append((T.object_points, ur + rng.normal(0, 0.2, ur.shape))
                  if in_image(ur, SIZE, 5).all() else None)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        res = camcal.calibrate_rig({"left": vl, "right": vr}, SIZE, reject=False)
    return vl, vr, res


def test_rig_information_counts_the_extrinsics(rig):
    vl, vr, res = rig
    lin = _lin(res.cameras, ["left", "right"], res.cam_from_rig, res.sigma)
    frames = [f for f, p in enumerate(res.rig_from_board) if p is not None]
    views = [[vl[f] for f in frames], [vr[f] for f in frames]]
    blocks = lin.blocks(views, [res.rig_from_board[f] for f in frames])
    tot = Totals.empty(blocks).without_prior().add(blocks, np.arange(blocks.n))
    C = res.sigma ** 2 * np.linalg.inv(tot.info)
    n_intr = lin.parts[1].ext_cols[0]
    Ci, Ri = C[:n_intr, :n_intr], res.covariance[:n_intr, :n_intr]
    assert np.max(np.abs(Ci - Ri) / np.sqrt(np.outer(np.diag(Ci), np.diag(Ci)))) < 1e-4
    px = cell_centres(SIZE)
    w = worst_sigma(ProjectionGrid(lin, 0.6), tot, per_pixel=True)
    expect = np.concatenate([res.projection_uncertainty(px, d, camera=c)[:, 0]
                             for c in ("left", "right") for d in (0.6, None)])
    np.testing.assert_allclose(w, expect, rtol=1e-3)
    # a frame seen by one camera tells nothing about the baseline; one seen by both does
    ext = lin.parts[1].ext_cols
    both = [k for k in range(blocks.n) if views[0][k] is not None and views[1][k] is not None]
    alone = [k for k in range(blocks.n) if views[1][k] is None]
    assert both and alone
    on_ext = [np.trace(blocks.info[k][np.ix_(ext, ext)]) for k in range(blocks.n)]
    assert max(on_ext[k] for k in alone) < 1e-9 * min(on_ext[k] for k in both)


def test_rig_selection_returns_frames(rig):
    vl, vr, _ = rig
    sel = select_views({"left": vl, "right": vr}, SIZE, max_views=8)
    assert len(sel) == 8 and len(set(sel)) == 8
    assert all(vl[f] is not None or vr[f] is not None for f in sel)
    # a pair seen by both cameras comes first: it is the only kind that fixes the baseline
    assert vl[sel[0]] is not None and vr[sel[0]] is not None


@pytest.fixture(scope="module")
def redundant():
    """60 candidates: 30 near-repeats of one central fronto-parallel pose (a board held still)
    and 30 spread, tilted views."""
    cam = _cam()
    held = random_poses(cam, T, 1, seed=5, tilt_deg=(3.0, 5.0), fill=(0.5, 0.5))[0]
    rng = np.random.default_rng(1)
    poses = [camcal.Pose.from_rvec(held.rvec + rng.normal(0, 1e-3, 3),
                                   held.t + rng.normal(0, 1e-3, 3)) for _ in range(30)]
    spread = random_poses(cam, T, 30, seed=6)
    poses = [p for pair in zip(poses, spread, strict=True) for p in pair]  # interleaved
    uv = observe(cam, T.object_points, poses, noise_px=0.2, seed=7)
    held_idx = set(range(0, 60, 2))
    return cam, [(T.object_points, u) for u in uv], held_idx, poses


def test_selection_skips_repeats_and_predicts_its_calibration(redundant):
    cam, views, held_idx, _ = redundant
    sel = select_views(views, SIZE, max_views=12)
    assert isinstance(sel, ViewSelection) and len(sel) == 12
    assert list(np.asarray(sel)) == list(sel) == sel[:]
    assert sum(i in held_idx for i in sel) <= 1  # one held view at most
    assert np.all(np.diff(sel.predicted[np.isfinite(sel.predicted)]) <= 1e-12)
    assert sel.stopped.startswith("max_views")
    assert sel.n_candidates == 60 and sel.sources == [str(i) for i in sel]
    # the prediction is the selected views' own calibration's worst case (another solution,
    # so not to the digit)
    res = _calibrate([views[i] for i in sel], reject=False)
    px = cell_centres(SIZE)
    worst = max(np.max(res.projection_uncertainty(px, d)[:, 0]) for d in (sel.distance, None))
    assert sel.predicted[-1] == pytest.approx(worst, rel=0.1)
    text = "\n".join(sel.lines())
    assert "kept 12 of 60" in text and "max_views=12" in text
    d = sel.to_dict()
    assert d["indices"] == list(sel) and d["criterion"] == "projection"


def test_selected_views_beat_uniform_and_random_subsets(redundant):
    """A small version of the bench's claim: at the same number of views, the selection's
    true projection error is at most 2/3 of uniform subsampling's and of the median of random
    subsets' (medians over noise draws; the candidates alternate held and spread views)."""
    truth, views, _, poses = redundant
    k = 10
    out = []
    for seed in range(4):
        rng = np.random.default_rng(seed)
        noisy = [(X, truth.project(X, p) + rng.normal(0, 0.2, (len(X), 2)))
                 for (X, _), p in zip(views, poses, strict=True)]

        def err(idx, noisy=noisy):
            return camcal.compare(_calibrate([noisy[i] for i in idx]).camera, truth).rms

        sel = err(list(select_views(noisy, SIZE, max_views=k)))
        uniform = err(np.linspace(0, len(views) - 1, k).round().astype(int))
        rand = np.median([err(rng.choice(len(views), k, replace=False)) for _ in range(5)])
        out.append((sel, uniform, rand))
    sel, uniform, rand = np.median(np.array(out), axis=0)
    assert sel <= 2 / 3 * uniform
    assert sel <= 2 / 3 * rand


def test_default_stops_when_a_view_adds_little(redundant):
    _, views, _, _ = redundant
    sel = select_views(views, SIZE)
    assert 5 < len(sel) < 60
    assert "would improve the criterion by" in sel.stopped
    assert np.nanmin(sel.gains) >= sel.min_gain  # every kept view added at least that
    everything = select_views(views, SIZE, min_gain=0)
    assert len(everything) == 60 and everything.predicted[-1] == pytest.approx(
        everything.predicted_all, rel=1e-9)


def test_d_optimal(redundant):
    _, views, held_idx, _ = redundant
    sel = select_views(views, SIZE, max_views=10, criterion="d-optimal")
    assert len(set(sel)) == 10 and sum(i in held_idx for i in sel) <= 1
    assert sel.criterion == "d-optimal" and np.all(np.isfinite(sel.predicted[-3:]))


def test_detections_of_a_video():
    cam = _cam()
    poses = random_poses(cam, T, 10, seed=8)
    uv = observe(cam, T.object_points, poses, noise_px=0.2, seed=9)
    dets = [camcal.Detection(source=f"capture.mp4#{3 * k}", image_size=SIZE,
                             ids=np.arange(T.n_points), pixels=u, object_points=T.object_points,
                             ok=True, target=T.spec, frame=3 * k) for k, u in enumerate(uv)]
    dets.insert(4, camcal.Detection(source="capture.mp4#100", image_size=SIZE, ok=False,
                                    reason="no board"))
    sel = select_views(dets, max_views=5)
    assert 4 not in sel and len(sel) == 5
    assert sel.sources == [dets[i].source for i in sel]
    assert sel.left_out == {4: "not seen"}
    # a blunder (a row of corners 30 px off) is left out, with the reason
    bad = list(dets)
    off = uv[0].copy()
    off[:9, 0] += 30.0
    bad[0] = camcal.Detection(source="capture.mp4#0", image_size=SIZE,
                              ids=np.arange(T.n_points), pixels=off,
                              object_points=T.object_points, ok=True, target=T.spec, frame=0)
    sel = select_views(bad, max_views=5)
    assert 0 not in sel and "off the reference" in sel.left_out[0]


def test_noisy_views_count_less():
    """The same 20 poses seen twice, once with corners five times noisier: the selection takes
    the clean copies (the weights of :func:`view_weights`)."""
    cam = _cam()
    poses = random_poses(cam, T, 20, seed=11)
    clean = observe(cam, T.object_points, poses, noise_px=0.1, seed=12)
    noisy = observe(cam, T.object_points, poses, noise_px=0.5, seed=13)
    # the noisy copies first: without the weights, ties would go to them
    views = [(T.object_points, u) for u in noisy + clean]
    sel = select_views(views, SIZE, max_views=10)
    assert sum(i < 20 for i in sel) <= 1
    w = view_weights(np.array([[0.1], [0.2], [0.5], [np.nan]]), 0.1)
    np.testing.assert_allclose(w, [1.0, 1.0, 0.16, 1.0])


@pytest.mark.parametrize("kw, match", [
    ({"criterion": "a-optimal"}, "criterion"),
    ({"max_views": 0}, "max_views"),
    ({"max_views": 2.5}, "max_views"),
    ({"min_gain": -0.1}, "min_gain"),
])
def test_bad_arguments(redundant, kw, match):
    _, views, _, _ = redundant
    with pytest.raises(InputError, match=match):
        select_views(views, SIZE, **kw)


def test_too_few_views(redundant):
    _, views, _, _ = redundant
    with pytest.raises(InputError, match="at least two"):
        select_views(views[:1], SIZE)
    with pytest.raises(InputError, match="list of views"):
        select_views("capture.mp4", SIZE)
