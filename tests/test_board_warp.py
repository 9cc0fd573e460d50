"""The board's flex (``board_warp=True``): mrcal's two-parameter ``calobject_warp``, its
Jacobian, recovery from synthetic bent boards, rigs, files, and agreement with mrcal."""

from __future__ import annotations

import glob
import json
import os
import subprocess
import warnings

import numpy as np
import pytest

import camcal
from camcal.calibration.problem import CameraBlock, RigProblem
from camcal.calibration.start import observations
from camcal.calibration.views import Views
from camcal.calibration.warp import BoardWarp
from camcal.errors import InputError
from camcal.optimize import ReprojectionProblem
from camcal.synth import board_points, observe, random_poses

SIZE = (1280, 960)
CAM = camcal.Camera("opencv5", K=[[1000, 0, 645], [0, 1000, 478], [0, 0, 1]],
                    dist=[-0.2, 0.08, 1e-3, -5e-4, -0.01], image_size=SIZE)
OBJ = board_points(10, 7, 0.03)
WARP = np.array([0.0015, -0.0008])
MRCAL = "/work/mrcal-venv/bin/python"


def bent_views(n=20, seed=2, noise=0.2, warp=WARP):
    bent = BoardWarp.of_points([OBJ]).apply(OBJ, warp)
    poses = random_poses(CAM, OBJ, n, seed=seed)
    return poses, observe(CAM, bent, poses, noise, seed=seed + 3)


def quiet(fn, *a, **k):
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        out = fn(*a, **k)
    return out, [str(w.message) for w in caught]


def test_the_shape_is_mrcals_parabolas():
    w = BoardWarp.of_points([OBJ])
    s = w.shape(OBJ)
    # 4 xr (1 - xr): zero at the edges, one in the middle of the board
    edge = (OBJ[:, 0] == 0) | (OBJ[:, 0] == OBJ[:, 0].max())
    assert np.allclose(s[edge, 0], 0)
    xr = OBJ[:, 0] / OBJ[:, 0].max()
    np.testing.assert_allclose(s[:, 0], 4 * xr * (1 - xr))
    moved = w.apply(OBJ, WARP)
    np.testing.assert_array_equal(moved[:, :2], OBJ[:, :2])
    np.testing.assert_allclose(moved[:, 2], s @ WARP)


def _numeric(prob, z, R, t, k, h=1e-7):
    e = np.zeros_like(z)
    e[k] = h
    return (prob.residuals(z + e, R, t)[0] - prob.residuals(z - e, R, t)[0]) / (2 * h)


def test_the_warp_columns_of_one_camera_are_the_derivative():
    poses, uvs = bent_views(n=4)
    X = np.concatenate([OBJ] * 4)
    view = np.repeat(np.arange(4), len(OBJ))
    w = BoardWarp.of_points([OBJ])
    P = CAM.params.size
    B = np.eye(P)[:, [0, 1, 2, 3, 5, 6]]
    prob = ReprojectionProblem(CAM.lens, CAM.params, B, X, np.concatenate(uvs), view, 4,
                               (w.shape(X), np.array([1e-3, 2e-4])))
    R = np.stack([p.R for p in poses])
    t = np.stack([p.t for p in poses])
    z = np.array([1.0, -2.0, 0.5, 0.3, 0.01, -0.003, 2e-4, -1e-4])
    _, _, J = prob.linearize_local(z, R, t)
    S = prob.n_shared
    assert S == 8
    for k in (6, 7, 0, 4):
        np.testing.assert_allclose(J[:, :, k], _numeric(prob, z, R, t, k), rtol=1e-5, atol=1e-6)
    assert np.all(J[..., S:].shape[-1] == 6)


def test_the_warp_columns_of_a_rig_are_the_derivative():
    poses, uvs = bent_views(n=3, seed=4)
    right = camcal.Pose.from_rvec([0.0, 0.03, 0.0], [-0.1, 0.0, 0.0])
    uvr = observe(CAM, OBJ, [right @ p for p in poses], 0.2, seed=9, allow_outside=True)
    per = [Views([OBJ] * 3, list(uvs), SIZE), Views([OBJ] * 3, list(uvr), SIZE)]
    obs = observations(per, [[0, 1, 2], [0, 1, 2]])
    blocks = [CameraBlock("l", CAM.lens, CAM.params, ("fx", "fy", "k1"), False, SIZE),
              CameraBlock("r", CAM.lens, CAM.params, ("fx", "cx", "k2"), False, SIZE)]
    w = BoardWarp.of_points([OBJ]).at(np.array([5e-4, -3e-4]))
    prob = RigProblem(blocks, np.stack([np.eye(3), right.R]), np.stack([np.zeros(3), right.t]),
                      obs, w)
    R = np.stack([p.R for p in poses])
    t = np.stack([p.t for p in poses])
    S = prob.n_shared
    assert S == 3 + 3 + 6 + 2 and prob.warp_offset == 12
    z = np.linspace(-0.01, 0.01, S)
    _, _, J = prob.linearize_local(z, R, t)
    for k in (12, 13, 6, 0, 9):
        np.testing.assert_allclose(J[:, :, k], _numeric(prob, z, R, t, k), rtol=1e-5, atol=1e-6)


def test_a_bent_board_is_recovered_and_explains_the_residuals():
    _, uvs = bent_views()
    flat, _ = quiet(camcal.calibrate, [OBJ] * 20, uvs, SIZE)
    bent, msgs = quiet(camcal.calibrate, [OBJ] * 20, uvs, SIZE, board_warp=True)
    std = bent.board_warp_std
    for v, n, truth in zip(bent.board_warp, ("warp_x", "warp_y"), WARP, strict=True):
        assert abs(v - truth) < 3 * std[n], (n, v, truth, std[n])
    assert bent.rms < 0.35 * flat.rms  # 0.2 px noise: the flex was the whole misfit
    assert 0.18 < bent.sigma < 0.22
    for n in ("fx", "fy", "cx", "cy", "k1", "k2"):
        assert abs(bent.camera[n] - CAM[n]) < 3.5 * bent.std[n], n
    assert bent.stages[-1].free[-2:] == ("warp_x", "warp_y")
    assert "board warp" in str(bent)
    assert flat.board_warp is None and flat.board_warp_std == {}


def test_a_flat_board_gives_no_warp():
    _, uvs = bent_views(warp=np.zeros(2), seed=7)
    res, _ = quiet(camcal.calibrate, [OBJ] * 20, uvs, SIZE, board_warp=True)
    for v, n in zip(res.board_warp, ("warp_x", "warp_y"), strict=True):
        assert abs(v) < 3 * res.board_warp_std[n]


def test_a_rig_shares_one_warp_and_a_rig_of_one_agrees_with_calibrate():
    poses, uvs = bent_views()
    right = camcal.Pose.from_rvec([0.0, 0.03, 0.0], [-0.1, 0.0, 0.0])
    bent = BoardWarp.of_points([OBJ]).apply(OBJ, WARP)
    uvr = observe(CAM, bent, [right @ p for p in poses], 0.2, seed=6, allow_outside=True)
    inside = [np.all((u >= 0) & (u <= np.array(SIZE) - 1), axis=1) for u in uvr]
    views = {"l": [(OBJ, u) for u in uvs],
             "r": [(OBJ[m], u[m]) if m.sum() > 10 else None for u, m in zip(uvr, inside,
                                                                           strict=True)]}
    rig, _ = quiet(camcal.calibrate_rig, views, SIZE, board_warp=True)
    for v, n, truth in zip(rig.board_warp, ("warp_x", "warp_y"), WARP, strict=True):
        assert abs(v - truth) < 3 * rig.board_warp_std[n]
    single, _ = quiet(camcal.calibrate, [OBJ] * 20, uvs, SIZE, board_warp=True)
    one, _ = quiet(camcal.calibrate_rig, {"camera": views["l"]}, SIZE, board_warp=True)
    np.testing.assert_array_equal(single.board_warp, one.board_warp)
    np.testing.assert_array_equal(single.camera.params, one.cameras["camera"].params)


def test_the_warp_round_trips_through_the_result_dict():
    _, uvs = bent_views(n=10)
    res, _ = quiet(camcal.calibrate, [OBJ] * 10, uvs, SIZE, board_warp=True)
    back = camcal.CalibrationResult.from_dict(json.loads(json.dumps(res.to_dict())))
    assert back.board_warp == res.board_warp and back.board_warp_std == res.board_warp_std


def test_a_target_that_is_not_flat_is_refused():
    cube = np.random.default_rng(0).uniform(-0.1, 0.1, (40, 3))
    poses = [camcal.Pose.from_rvec([0.1 * k, 0.2, 0], [0, 0, 1.0]) for k in range(4)]
    uvs = observe(CAM, cube, poses, 0.2, seed=1)
    with pytest.raises(InputError, match="planar target"):
        camcal.calibrate([cube] * 4, uvs, SIZE, board_warp=True)


SHARED = "/work/shared/datasets/opencv_stereo_left_right/images"


@pytest.mark.skipif(not os.path.isdir(SHARED), reason="needs ../shared/datasets (absent)")
def test_left_and_right_see_the_same_bend_and_it_lowers_the_rms():
    warp, std = {}, {}
    for side in ("left", "right"):
        dets = [d for d in camcal.detect(sorted(glob.glob(f"{SHARED}/{side}*.jpg")),
                                         "chessboard:9x6:0.025") if d.ok]
        args = ([d.object_points for d in dets], [d.pixels for d in dets], dets[0].image_size)
        flat, _ = quiet(camcal.calibrate, *args, fix=("skew", "k3"))
        bent, _ = quiet(camcal.calibrate, *args, fix=("skew", "k3"), board_warp=True)
        assert bent.rms < 0.97 * flat.rms
        warp[side], std[side] = np.array(bent.board_warp), bent.board_warp_std_views
    for k, n in enumerate(("warp_x", "warp_y")):
        combined = np.hypot(std["left"][n], std["right"][n])
        assert abs(warp["left"][k] - warp["right"][k]) < 2 * combined, n
    assert abs(warp["left"][1]) > 3e-5  # about 0.17 mm, a real bend seen by both cameras


_MRCAL_SOLVE = r"""
import json, sys
import numpy as np
import mrcal
d = json.load(open(sys.argv[1]))
intr = np.array([d["intrinsics"]], dtype=float)
frames = np.array(d["rt_ref_frame"], dtype=float)
obs = np.array(d["observations"], dtype=float)   # (N, H, W, 3)
idx = np.array([[i, 0, -1] for i in range(len(frames))], dtype=np.int32)
warp = np.zeros(2)
stats = mrcal.optimize(intrinsics=intr, rt_cam_ref=np.zeros((0, 6)), rt_ref_frame=frames,
                       points=None, observations_board=obs,
                       indices_frame_camintrinsics_camextrinsics=idx, observations_point=None,
                       indices_point_camintrinsics_camextrinsics=None,
                       lensmodel="LENSMODEL_OPENCV5",
                       imagersizes=np.array([d["size"]], dtype=np.int32),
                       calobject_warp=warp, do_optimize_calobject_warp=True,
                       calibration_object_spacing=d["spacing"], do_apply_regularization=False,
                       do_apply_outlier_rejection=False, verbose=False)
print(json.dumps({"intrinsics": intr[0].tolist(), "rt_ref_frame": frames.tolist(),
                  "warp": warp.tolist()}))
"""


@pytest.mark.skipif(not os.path.exists(MRCAL), reason="needs mrcal (a Python 3.12 venv at "
                    "/work/mrcal-venv with mrcal 2.5.2); CI has none")
def test_the_same_warp_and_rms_as_mrcals_calobject_warp(tmp_path):
    poses, uvs = bent_views(n=15, seed=11)
    res, _ = quiet(camcal.calibrate, [OBJ] * 15, uvs, SIZE, board_warp=True, reject=False)
    # mrcal from the truth's neighbourhood (not from camcal's answer): intrinsics rounded,
    # poses from the synthetic truth, the board flat
    intr = [round(v, 0) for v in CAM.params[[0, 1, 2, 3]]] + [0.0] * 5
    obs = np.concatenate([np.stack(uvs).reshape(15, 7, 10, 2), np.ones((15, 7, 10, 1))], axis=3)
    job = {"intrinsics": intr, "rt_ref_frame": [list(p.rvec) + list(p.t) for p in poses],
           "observations": obs.tolist(), "size": list(SIZE), "spacing": 0.03}
    (tmp_path / "job.json").write_text(json.dumps(job))
    (tmp_path / "solve.py").write_text(_MRCAL_SOLVE)
    out = subprocess.run([MRCAL, str(tmp_path / "solve.py"), str(tmp_path / "job.json")],
                         capture_output=True, text=True, check=True)
    m = json.loads(out.stdout.strip().splitlines()[-1])
    np.testing.assert_allclose(m["warp"], res.board_warp, atol=1e-5)  # 0.01 mm
    # mrcal's solution evaluated with camcal's own projection: the same cost
    cam = camcal.Camera("opencv5", K=[[m["intrinsics"][0], 0, m["intrinsics"][2]],
                                      [0, m["intrinsics"][1], m["intrinsics"][3]], [0, 0, 1]],
                        dist=m["intrinsics"][4:], image_size=SIZE)
    bent = BoardWarp.of_points([OBJ]).apply(OBJ, np.array(m["warp"]))
    r = np.concatenate([cam.project(bent, camcal.Pose.from_rvec(f[:3], f[3:])) - u
                        for f, u in zip(m["rt_ref_frame"], uvs, strict=True)])
    rms = float(np.sqrt(np.mean(np.sum(r**2, axis=1))))
    assert rms == pytest.approx(res.rms, rel=1e-4)
    np.testing.assert_allclose(cam.params[[0, 1, 2, 3]], res.camera.params[[0, 1, 2, 3]],
                               atol=0.05)


# --- the model-error advice is tried before it is given ------------------------------------
def test_a_bent_board_gets_advice_to_fit_its_flex():
    _, uvs = bent_views(noise=0.3)
    res, msgs = quiet(camcal.calibrate, [OBJ] * 20, uvs, SIZE)
    assert res.model_error
    for m in res.model_error:
        assert "tried" in m and "board_warp=True" in m, m
        assert "model 'opencv8'" in m  # tried too, and named with its figure


def test_a_lean_model_gets_advice_to_use_the_richer_one():
    rational = camcal.Camera("opencv8", K=CAM.K, dist=[-0.28, 0.09, 1e-3, -5e-4, 0.0, 0.5, -0.2,
                                                       0.1], image_size=SIZE)
    poses = random_poses(rational, OBJ, 20, seed=5, fill=(0.6, 0.95))
    uvs = observe(rational, OBJ, poses, 0.3, seed=6)
    res, _ = quiet(camcal.calibrate, [OBJ] * 20, uvs, SIZE, model="opencv5")
    assert res.model_error
    assert all("use model 'opencv8'" in m for m in res.model_error), res.model_error


def test_without_advice_the_next_model_is_proposed_untried():
    from camcal.calibration.options import CalibrationOptions

    _, uvs = bent_views(noise=0.3)
    res, _ = quiet(camcal.calibrate, [OBJ] * 20, uvs, SIZE,
                   options=CalibrationOptions(advise=False))
    assert res.model_error and all(m.endswith("try model 'opencv8'") for m in res.model_error)


def test_the_warp_is_in_the_camera_file_and_on_the_report(tmp_path):
    import yaml

    _, uvs = bent_views(n=10)
    res, _ = quiet(camcal.calibrate, [OBJ] * 10, uvs, SIZE, board_warp=True)
    path = tmp_path / "cam.yaml"
    camcal.save_camera(res, path)
    cal = yaml.safe_load(path.read_text())["calibration"]
    assert cal["board_warp"] == list(res.board_warp)
    assert set(cal["board_warp_sigma"]) == {"warp_x", "warp_y"}
    text = res.report(tmp_path / "r.html").read_text()
    assert "board flex" in text and f"{res.board_warp[0]:.4g}"[:5] in text


def _corners_file(path, uvs, name="v"):
    """A corners file of the views (the corners inside the image; views with fewer than 10
    of them left out)."""
    from camcal.detection import Detection, save_corners

    dets = []
    for k, uv in enumerate(uvs):
        m = np.all((uv >= 0) & (uv <= np.array(SIZE) - 1), axis=1)
        if m.sum() > 10:
            dets.append(Detection(source=f"{name}{k:02d}.png", image_size=SIZE,
                                  ids=np.flatnonzero(m), pixels=uv[m], object_points=OBJ[m],
                                  ok=True, target="chessboard:10x7:0.03"))
    save_corners(dets, path)
    return path


def test_the_command_line_fits_the_flex_of_a_camera_and_of_a_rig(tmp_path):
    """``--board-warp``: the library's warp (the same bits) in --json, the camera file and
    the table; for a rig, one warp shared by the cameras."""
    from _helpers import run

    poses, uvs = bent_views(n=12)
    corners = _corners_file(tmp_path / "c.json", uvs)
    ref, _ = quiet(camcal.calibrate, [OBJ] * 12, uvs, SIZE, board_warp=True)
    code, so, se = run("calibrate", "--corners", corners, "--board-warp", "--json",
                       "-o", tmp_path / "cam.yaml")
    assert code == 0, se
    got = json.loads(so)["result"]
    assert got["board_warp"] == list(ref.board_warp)
    import yaml

    cal = yaml.safe_load((tmp_path / "cam.yaml").read_text())["calibration"]
    assert cal["board_warp"] == list(ref.board_warp)
    code, so, se = run("calibrate", "--corners", corners, "--board-warp")
    assert code == 0 and "board flex" in so and f"{ref.board_warp[0]:.4g}" in so, so
    code, so, se = run("calibrate", "--corners", corners)  # without it: no flex
    assert code == 0 and "board flex" not in so
    # a rig of the same views seen twice (the second camera moved): one warp
    right = camcal.Pose.from_rvec([0.0, 0.03, 0.0], [-0.1, 0.0, 0.0])
    bent = BoardWarp.of_points([OBJ]).apply(OBJ, WARP)
    uvr = observe(CAM, bent, [right @ p for p in poses], 0.2, seed=11, allow_outside=True)
    rc = _corners_file(tmp_path / "r.json", uvr)
    code, so, se = run("calibrate", "--camera", "left", corners, "--camera", "right", rc,
                       "--board-warp", "--json")
    assert code == 0, se
    rig = json.loads(so)["result"]
    assert rig["board_warp"] is not None and len(rig["board_warp"]) == 2
    for v, truth in zip(rig["board_warp"], WARP, strict=True):
        assert abs(v - truth) < 0.25 * abs(truth)
    code, so, se = run("calibrate", "--camera", "left", corners, "--camera", "right", rc,
                       "--board-warp")
    assert code == 0 and "board flex" in so, so
