"""Calibrations that cannot be right are refused or fail loudly (issue: hardening, items on
exit codes, single views and local minima)."""

from __future__ import annotations

import warnings

import numpy as np
import pytest

import camcal
from camcal.calibration.summary import implausible
from camcal.errors import InputError
from camcal.synth import board_points, observe, random_poses

SIZE = (1280, 960)
TRUE = camcal.Camera("opencv5", K=[[1000, 0, 640], [0, 1000, 480], [0, 0, 1]],
                     dist=[-0.2, 0.08, 0.001, -0.0005, -0.01], image_size=SIZE)


def scene(n, seed=0, **kw):
    obj = board_points()
    poses = random_poses(TRUE, obj, n, seed=seed, **kw)
    return [obj] * n, observe(TRUE, obj, poses, 0.3, seed=seed + 1)


def test_one_view_is_refused_unless_the_undetermined_intrinsics_are_fixed():
    objs, uvs = scene(1)
    with pytest.raises(InputError, match="at least 2 views"):
        camcal.calibrate(objs, uvs, SIZE)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        res = camcal.calibrate(objs, uvs, SIZE, model="pinhole",
                               fix=("skew", "principal_point"))
    assert res.success


def test_a_result_with_the_principal_point_outside_the_image_is_implausible():
    objs, uvs = scene(12)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        res = camcal.calibrate(objs, uvs, SIZE)
    assert implausible(res) == []
    bad = res.camera.with_params(np.r_[res.camera.params[:2], -40.0, res.camera.params[3:]])
    msgs = implausible(res.replace(camera=bad, rms=27.0))
    assert any("principal point" in m for m in msgs) and any("RMS" in m for m in msgs)


def test_cli_exits_1_on_an_implausible_result(tmp_path, monkeypatch):
    from camcal import cli
    from camcal.detection import Detection, save_corners

    objs, uvs = scene(8)
    # every view's corners in a scrambled order: converges to nonsense
    rng = np.random.default_rng(0)
    dets = [Detection(f"v{i:02d}.png", SIZE, ids=np.arange(len(o)),
                      pixels=rng.uniform([0, 0], [SIZE[0] - 1, SIZE[1] - 1], (len(o), 2)),
                      object_points=o, ok=True, target="chessboard:10x7:0.03")
            for i, o in enumerate(objs)]
    path = tmp_path / "c.json"
    save_corners(dets, path)
    out = tmp_path / "cam.yaml"
    code = cli.main(["calibrate", "--corners", str(path), "-o", str(out), "--no-reject"])
    assert code == 1
    assert not out.exists()


def test_nearly_fronto_parallel_captures_reach_the_lower_minimum():
    """Six views within 10 degrees of facing the camera: the extra starts keep the lowest
    cost, at least as low as OpenCV's."""
    import cv2

    worse = 0
    for seed in range(6):
        objs, uvs = scene(6, seed=100 + seed, tilt_deg=(2.0, 10.0))
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            res = camcal.calibrate(objs, uvs, SIZE, reject=False)
        rms_cv, *_ = cv2.calibrateCamera([o.astype(np.float32) for o in objs],
                                         [u.astype(np.float32) for u in uvs], SIZE, None, None)
        worse += res.rms > rms_cv * (1 + 1e-6)
    assert worse == 0


def test_a_view_of_noise_stays_dropped_though_it_reaches_the_periphery():
    """A view whose every corner is off by 3 px of independent noise (a blurred or misdetected
    view) is dropped whole. Its corners crowd the periphery of a 640x480 image, where the
    peripheral-cluster test gives rejected corners back as lens-model evidence: this view must
    not come back with them, whole or in part (its corners were rejected all over the board)."""
    from camcal.targets import parse

    truth = camcal.Camera("opencv5", K=[[620.0, 0, 322.0], [0, 618.0, 241.0], [0, 0, 1]],
                          dist=[-0.28, 0.09, 0.0012, -0.0008, -0.01], image_size=(640, 480))
    target = parse("chessboard:9x6:0.025")
    poses = random_poses(truth, target, 25, seed=1)
    uvs = observe(truth, target.object_points, poses, noise_px=0.2, seed=1)
    uvs[-1] = uvs[-1] + np.random.default_rng(0).normal(0, 3.0, uvs[-1].shape)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        res = camcal.calibrate([target.object_points] * 25, uvs, truth.image_size)
    assert any(o.view == 24 and o.index is None for o in res.outliers), res.outliers
    assert not np.isfinite(res.per_view_rms[24])
    assert res.rms < 0.35
    assert abs(res.camera["fx"] - 620.0) < 4 * res.std["fx"]
