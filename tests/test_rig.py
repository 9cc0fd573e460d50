"""camcal.calibrate_rig: synthetic rigs against ground truth and cv2.stereoCalibrate, real pairs
against Bouguet's published joint result, and the errors a user meets."""

from __future__ import annotations

import warnings

import cv2
import numpy as np
import pytest
from _shared_data import dataset

import camcal
from camcal.errors import DegenerateError, InputError
from camcal.synth import board_points, random_poses
from camcal.synth.scene import in_image

SIZE = (1280, 960)


def rig_scene(cams: dict, cam_from_rig: dict, n_frames=20, noise=0.3, seed=0, drop=None):
    """Board poses chosen for the first camera; every camera sees a frame when the whole
    board is inside its image. ``drop``: (camera, frame) pairs to hide."""
    names = list(cams)
    obj = board_points()
    poses = random_poses(cams[names[0]], obj, n_frames, seed=seed)
    rng = np.random.default_rng(seed + 1)
    views = {n: [] for n in names}
    for f, rig_from_board in enumerate(poses):
        for n in names:
            pose = cam_from_rig[n] @ rig_from_board
            uv = cams[n].project(obj, pose)
            ok = np.all(in_image(uv, cams[n].image_size)) and not (drop and (n, f) in drop)
            views[n].append((obj, uv + rng.normal(0, noise, uv.shape)) if ok else None)
    return views, poses


LEFT = camcal.Camera("opencv5", K=[[1000, 0, 640], [0, 1000, 480], [0, 0, 1]],
                     dist=[-0.2, 0.08, 0.001, -0.0005, 0.0], image_size=SIZE)
RIGHT = camcal.Camera("opencv5", K=[[1010, 0, 630], [0, 1008, 470], [0, 0, 1]],
                      dist=[-0.18, 0.06, -0.0008, 0.0004, 0.0], image_size=SIZE)
RIGHT_FROM_LEFT = camcal.Pose.from_rvec([0.01, -0.03, 0.005], [-0.12, 0.002, 0.001])


@pytest.fixture(scope="module")
def stereo():
    cams = {"left": LEFT, "right": RIGHT}
    views, _ = rig_scene(cams, {"left": camcal.Pose.identity(), "right": RIGHT_FROM_LEFT},
                         n_frames=25, seed=4)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        res = camcal.calibrate_rig(views, SIZE, models="opencv5", fix=("skew", "k3"))
    return views, res


def test_stereo_pair_recovers_the_truth_within_its_sigma(stereo):
    _, res = stereo
    assert res.success
    assert res.rms == pytest.approx(0.3 * np.sqrt(2), rel=0.15)
    for name, truth in (("left", LEFT), ("right", RIGHT)):
        cam, std = res.cameras[name], res.std[name]
        for p in ("fx", "fy", "cx", "cy", "k1", "k2", "p1", "p2"):
            assert abs(cam[p] - truth[p]) < 4 * std[p], (name, p, cam[p], truth[p], std[p])
    pose = res.rig.pose("left", "right")
    s = res.std["right"]
    dr = np.degrees((pose @ RIGHT_FROM_LEFT.inverse()).rvec)
    assert np.all(np.abs(dr) < 4 * np.array([s["rx"], s["ry"], s["rz"]]))
    assert np.all(np.abs(pose.t - RIGHT_FROM_LEFT.t) < 4 * np.array([s["tx"], s["ty"], s["tz"]]))
    assert res.rig.baseline("left", "right") == pytest.approx(
        np.linalg.norm(RIGHT_FROM_LEFT.t), abs=4 * max(s["tx"], s["ty"], s["tz"]))
    assert res.per_frame_rms.shape == (25, 2)
    assert set(res.std_views) == {"left", "right"} and "rx" in res.std_views["right"]


def test_same_optimum_as_cv2_stereo_calibrate(stereo):
    views, res = stereo
    both = [f for f in range(len(views["left"]))
            if views["left"][f] is not None and views["right"][f] is not None]
    # camcal's own joint solution only on the frames both see, as stereoCalibrate needs
    sub = {n: [views[n][f] for f in both] for n in views}
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        ours = camcal.calibrate_rig(sub, SIZE, models="opencv5", fix=("skew", "k3"),
                                    reject=False)
        single = {n: camcal.calibrate([v[0] for v in sub[n]], [v[1] for v in sub[n]], SIZE,
                                      fix=("skew", "k3"), reject=False) for n in sub}
    obj = [sub["left"][k][0].astype(np.float32) for k in range(len(both))]
    p1 = [sub["left"][k][1].astype(np.float32) for k in range(len(both))]
    p2 = [sub["right"][k][1].astype(np.float32) for k in range(len(both))]
    K1, D1 = single["left"].camera.K.copy(), single["left"].camera.dist.copy()
    K2, D2 = single["right"].camera.K.copy(), single["right"].camera.dist.copy()
    flags = cv2.CALIB_USE_INTRINSIC_GUESS | cv2.CALIB_FIX_K3
    crit = (cv2.TERM_CRITERIA_COUNT + cv2.TERM_CRITERIA_EPS, 500, 1e-15)
    rms, K1c, D1c, K2c, D2c, R, T, *_ = cv2.stereoCalibrate(
        obj, p1, p2, K1, D1, K2, D2, SIZE, flags=flags, criteria=crit)
    # OpenCV's figure: sqrt(sum |r|^2 / (number of points of both cameras))
    n = 2 * sum(len(o) for o in obj)
    ss = sum(np.nansum(r**2) for name in ours.residuals for r in ours.residuals[name]
             if r is not None)
    assert rms == pytest.approx(np.sqrt(ss / n), rel=1e-6)
    pose = ours.rig.pose("left", "right")
    np.testing.assert_allclose(pose.R, R, atol=1e-6)
    np.testing.assert_allclose(pose.t, T.ravel(), rtol=1e-6, atol=1e-7)
    np.testing.assert_allclose(ours.cameras["left"].K, K1c, rtol=1e-6)
    np.testing.assert_allclose(ours.cameras["right"].K, K2c, rtol=1e-6)


def test_known_intrinsics_are_held_and_extrinsics_estimated(stereo):
    views, _ = stereo
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        res = camcal.calibrate_rig(views, SIZE, cameras={"left": LEFT},
                                   fix={"left": ("skew",), "right": ("skew", "k3")})
    assert res.cameras["left"] == LEFT
    assert "fx" not in res.std["left"] and "fx" in res.std["right"]
    assert res.rig.baseline("left", "right") == pytest.approx(0.12, rel=0.02)


def test_mixed_models_partial_visibility_through_a_chain():
    """Two opencv5 cameras, a fisheye of about 180 degrees and a wide-angle opencv8 camera that
    never sees the board in a frame camera a sees (joined through b and c): every estimated
    intrinsic (distortion included) and every extrinsic within 3 sigma of the truth."""
    fish = camcal.Camera("fisheye", K=[[330, 0, 640], [0, 330, 480], [0, 0, 1]],
                         dist=[0.02, -0.005, 0.001, -0.0002], image_size=SIZE)
    # strong barrel distortion, as the rational model is for: 20 views determine it
    c8 = camcal.Camera("opencv8", K=[[600, 0, 640], [0, 600, 480], [0, 0, 1]],
                       dist=[-0.4, 0.15, 0.0005, 0.0003, 0.0, -0.1, 0.2, 0.0], image_size=SIZE)
    cams = {"a": LEFT, "b": RIGHT, "c": fish, "d": c8}
    cfr = {"a": camcal.Pose.identity(), "b": RIGHT_FROM_LEFT,
           "c": camcal.Pose.from_rvec([0.0, 0.02, 0.0], [-0.08, 0.0, 0.0]),
           "d": camcal.Pose.from_rvec([0.0, -0.01, 0.01], [-0.05, 0.01, 0.0])}
    n_frames, seed = 40, 7
    # even frames placed for camera a, odd ones for camera d; d never sees a frame a sees
    obj = board_points()
    for_a = random_poses(cams["a"], obj, n_frames // 2, seed=seed)
    for_d = random_poses(cams["d"], obj, n_frames // 2, seed=seed + 1)
    poses = [p for pa, pd in zip(for_a, for_d, strict=True)
             for p in (pa, cfr["d"].inverse() @ pd)]
    drop = {("d", f) for f in range(0, n_frames, 2)} | {("a", f) for f in range(1, n_frames, 2)}
    rng = np.random.default_rng(seed + 1)
    views = {n: [] for n in cams}
    for f, rig_from_board in enumerate(poses):
        for n in cams:
            uv = cams[n].project(obj, cfr[n] @ rig_from_board)
            ok = np.all(in_image(uv, SIZE)) and (n, f) not in drop
            views[n].append((obj, uv + rng.normal(0, 0.3, uv.shape)) if ok else None)
    assert not any(views["a"][f] is not None and views["d"][f] is not None
                   for f in range(n_frames))
    assert sum(v is not None for v in views["d"]) == n_frames // 2
    models = {"a": "opencv5", "b": "opencv5", "c": "fisheye", "d": "opencv8"}
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        res = camcal.calibrate_rig(views, SIZE, models=models,
                                   fix={"a": ("skew", "k3"), "b": ("skew", "k3"),
                                        "c": ("skew",), "d": ("skew", "k3")})
    assert res.success
    checked = 0
    for n in cams:
        s = res.std[n]
        for p, v in zip(res.cameras[n].param_names, res.cameras[n].params, strict=True):
            if p in s:
                assert abs(v - cams[n][p]) < 3 * s[p], (n, p, (v - cams[n][p]) / s[p])
                checked += 1
        if n != "a":
            pose = res.rig.pose("a", n)
            err = np.concatenate([np.degrees((pose @ cfr[n].inverse()).rvec),
                                  pose.t - cfr[n].t])
            for p, e in zip(("rx", "ry", "rz", "tx", "ty", "tz"), err, strict=True):
                assert abs(e) < 3 * s[p], (n, p, e / s[p])
                checked += 1
    assert checked == 8 + 8 + 8 + 11 + 18  # free intrinsics of a, b, c, d; extrinsics of b, c, d


def test_disconnected_camera_is_named():
    cams = {"left": LEFT, "right": RIGHT}
    n = 12
    drop = {("right", f) for f in range(0, n, 2)} | {("left", f) for f in range(1, n, 2)}
    views, _ = rig_scene(cams, {"left": camcal.Pose.identity(), "right": RIGHT_FROM_LEFT},
                         n_frames=n, seed=2, drop=drop)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        with pytest.raises(DegenerateError, match=r"cameras \['right'\] are not connected"):
            camcal.calibrate_rig(views, SIZE)


def test_bad_rig_input():
    with pytest.raises(InputError, match="one entry per frame"):
        camcal.calibrate_rig({"a": [None, None], "b": [None]}, SIZE)
    with pytest.raises(InputError, match="sees the board in none"):
        camcal.calibrate_rig({"a": [None, None], "b": [None, None]}, SIZE)
    with pytest.raises(InputError, match="must name every camera"):
        camcal.calibrate_rig({"a": [None], "b": [None]}, {"a": SIZE})


# --- real pairs: Bouguet's joint stereo result (PROVENANCE of the data set) ------------------
BOUGUET = {
    "om": ([0.00669, 0.00452, -0.00350], [0.00270, 0.00308, 0.00029]),
    "T": ([-99.80198, 1.12443, 0.05041], [0.14200, 0.11352, 0.49773]),
    "left": {"fc": ([533.52331, 533.52699], [0.83147, 0.84055]),
             "cc": ([341.60376, 235.19287], [1.23937, 1.20470]),
             "kc": ([-0.28838, 0.09714], [0.00621, 0.02155])},
    "right": {"fc": ([536.81377, 536.47649], [0.87631, 0.86541]),
              "cc": ([326.28657, 250.10121], [1.31444, 1.16609]),
              "kc": ([-0.28943, 0.10690], [0.00486, 0.00883])},
}


def test_opencv_stereo_samples_agree_with_bouguet():
    root = dataset("opencv_stereo_left_right") / "images"
    left = sorted(root.glob("left*.jpg"))
    right = [root / p.name.replace("left", "right") for p in left]
    dets = camcal.detect([str(p) for p in left + right], "chessboard:9x6:30", workers=1)
    n = len(left)
    views = {"left": dets[:n], "right": dets[n:]}
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        res = camcal.calibrate_rig(views, models="opencv5", fix=("skew", "k3"))
    pose = res.rig.pose("left", "right")
    om, om_band = BOUGUET["om"]
    T, T_band = BOUGUET["T"]
    assert np.all(np.abs(pose.rvec - om) <= 1.5 * np.array(om_band)), pose.rvec
    assert np.all(np.abs(pose.t - T) <= 1.5 * np.array(T_band)), pose.t
    for name in ("left", "right"):
        cam = res.cameras[name]
        ref = BOUGUET[name]
        got = {"fc": [cam["fx"], cam["fy"]], "cc": [cam["cx"], cam["cy"]],
               "kc": [cam["k1"], cam["k2"]]}
        for key, (value, band) in ref.items():
            assert np.all(np.abs(np.array(got[key]) - value) <= 1.5 * np.array(band)), (
                name, key, got[key], value)


def test_a_rig_of_one_with_a_frame_it_did_not_see_keeps_the_frames_in_place():
    """One camera, a None frame: every pose, RMS and residual stays on its own frame (the
    camera's own fit numbers its views by frame), and the halves, jackknife and advice run."""
    import warnings

    from camcal.synth import board_points, observe, random_poses

    size = (1280, 960)
    cam = camcal.Camera("opencv5", K=[[1000, 0, 640], [0, 999, 480], [0, 0, 1]],
                        dist=[-0.2, 0.08, 8e-4, -4e-4, 0], image_size=size)
    obj = board_points()
    poses = random_poses(cam, obj, 10, seed=3)
    uvs = observe(cam, obj, poses, 0.3, seed=4)
    views = [(obj, u) for u in uvs]
    views.insert(4, None)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        res = camcal.calibrate_rig({"c": views}, size, cross_validate=True, jackknife=True)
        single = camcal.calibrate([obj] * 10, uvs, size)
    assert res.rig_from_board[4] is None and res.residuals["c"][4] is None
    assert np.isnan(res.per_frame_rms[4, 0])
    for k in range(len(poses)):
        f = k if k < 4 else k + 1
        np.testing.assert_allclose(res.rig_from_board[f].t, single.cam_from_board[k].t,
                                   rtol=1e-9)
    np.testing.assert_array_equal(res.cameras["c"].params, single.camera.params)
    assert res.camera_results["c"].cross_validation is not None
