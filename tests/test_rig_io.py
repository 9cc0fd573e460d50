"""Rig files (issue 9, build item 6): native YAML/JSON, OpenCV's stereo sample, a ROS
camera_info pair, Kalibr's camchain - each read back losslessly, each checked against the tool
that defines it (cv2.FileStorage, cv2.stereoRectify), and a rig a format cannot hold refused
with the formats that can."""

from __future__ import annotations

import warnings

import cv2
import numpy as np
import pytest
import yaml

import camcal
from camcal.errors import FormatError, InputError
from camcal.io import rig as rig_io
from camcal.io.rig import RigFile, load_rig, load_rig_file, save_rig

LEFT = camcal.Camera("opencv5", K=[[812.5, 0, 321.25], [0, 810.75, 243.5], [0, 0, 1]],
                     dist=[-0.21, 0.043, 0.0012, -0.0007, 0.011], image_size=(640, 480))
RIGHT = camcal.Camera("opencv5", K=[[808.0, 0, 318.5], [0, 806.0, 238.0], [0, 0, 1]],
                      dist=[-0.2, 0.05, 0.0, 0.0004, 0.0], image_size=(640, 480))
RIGHT_FROM_LEFT = camcal.Pose.from_rvec([0.0067, 0.0045, -0.0035], [-0.0998, 0.0011, 0.0005])
STD = {"left": {"fx": 0.41, "fy": 0.39, "k1": 0.002},
       "right": {"fx": 0.44, "rx": 0.15, "ry": 0.17, "rz": 0.017, "tx": 0.00014,
                 "ty": 0.00011, "tz": 0.0005}}


def stereo_rig() -> camcal.Rig:
    return camcal.Rig({"left": LEFT, "right": RIGHT},
                      {"left": camcal.Pose.identity(), "right": RIGHT_FROM_LEFT})


def cv_rectification(rig=None):
    """cv2.stereoRectify of the pair: the reference the files are checked against."""
    rig = rig or stereo_rig()
    a, b = rig.names
    pose = rig.pose(a, b)
    R1, R2, P1, P2, Q, _, _ = cv2.stereoRectify(
        rig.camera(a).K, rig.camera(a).dist, rig.camera(b).K, rig.camera(b).dist, (640, 480),
        np.array(pose.R), np.array(pose.t).reshape(3, 1), alpha=0)

    class Rect:
        names = (a, b)

    r = Rect()
    r.R1, r.R2, r.P1, r.P2, r.Q = R1, R2, P1, P2, Q
    return r


def assert_same_rig(a: camcal.Rig, b: camcal.Rig, tol: float = 0.0):
    assert a.names == b.names
    for n in a.names:
        assert b.camera(n) == a.camera(n), n
        np.testing.assert_allclose(b.cam_from_rig[n].matrix, a.cam_from_rig[n].matrix,
                                   rtol=0, atol=tol)


# --- native --------------------------------------------------------------------------------
@pytest.mark.parametrize("name", ["rig.yaml", "rig.json"])
def test_native_round_trip_is_bit_exact_with_everything(tmp_path, name):
    rect = rig_io.as_rectification(stereo_rig(), cv_rectification())
    rf = RigFile(stereo_rig(), std=STD, rms=0.2134, per_camera_rms={"left": 0.21, "right": 0.22},
                 n_frames=13, target="chessboard:9x6:0.03", rectification=rect,
                 overlaps={"left": ("right",), "right": ("left",)})
    (p,) = save_rig(rf, tmp_path / name)
    back = load_rig_file(p)
    assert back.format == ("json" if name.endswith("json") else "native")
    assert back == RigFile(**{**rf.__dict__, "format": back.format})
    assert back.rig == stereo_rig() and back.std == STD
    assert back.camcal_version == camcal.__version__ and back.date.endswith("Z")
    assert load_rig(p) == stereo_rig()
    if name.endswith("yaml"):
        d = yaml.safe_load(p.read_text())
        assert d["format"] == "camcal-rig" and d["format_version"] == 1
        assert list(d["cameras"]) == ["left", "right"]  # the first defines the rig frame
        assert d["cam_from_rig"]["left"]["R"] == np.eye(3).tolist()


def test_three_cameras_with_odd_names_and_mixed_models(tmp_path):
    fe = camcal.Camera("fisheye", K=[[300.0, 0, 320], [0, 301, 240], [0, 0, 1]],
                       dist=[0.03, -0.006, 0.0008, -0.0001], image_size=(640, 480))
    names = ["cam: 1 #a", "yes", "right"]
    rig = camcal.Rig({names[0]: LEFT, names[1]: fe, names[2]: RIGHT},
                     {names[0]: camcal.Pose.identity(),
                      names[1]: camcal.Pose.from_rvec([0.1, 0.2, 0.3], [0.5, 0.1, 0.0]),
                      names[2]: RIGHT_FROM_LEFT})
    (p,) = save_rig(rig, tmp_path / "rig.yaml")
    assert load_rig(p) == rig


def test_a_rig_result_gives_its_sigmas_and_rms(tmp_path):
    from camcal.synth import observe, random_poses
    from camcal.targets import parse

    target = parse("chessboard:9x6:0.03")
    rig = stereo_rig()
    obj = target.points(np.arange(target.n_points))
    poses = random_poses(LEFT, obj, 8, seed=4)
    views = {"left": [], "right": []}
    for k, pose in enumerate(poses):
        for n in rig.names:
            cam_from_board = rig.cam_from_rig[n] @ pose
            uv = observe(rig.camera(n), obj, [cam_from_board], 0.2, seed=10 * k + len(n),
                         allow_outside=True)[0]
            w, h = rig.camera(n).image_size
            inside = np.all(np.isfinite(uv)) and np.all((uv > 0) & (uv < [w - 1, h - 1]))
            ok = inside and not (n == "right" and k == 0)
            views[n].append((obj, uv) if ok else None)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        res = camcal.calibrate_rig(views, (640, 480), models="opencv5", fix=("k3", "skew"))
    (p,) = save_rig(res, tmp_path / "rig.yaml", target=target.spec)
    back = load_rig_file(p)
    assert back.rig == res.rig
    assert back.rms == res.rms and back.per_camera_rms == res.per_camera_rms
    assert back.n_frames == 8 and back.target == target.spec
    for n in rig.names:
        for k, v in res.std[n].items():
            assert back.std[n][k] == v
    assert {"rx", "ry", "rz", "tx", "ty", "tz"} <= set(back.std["right"])
    assert back.overlaps == {"left": ("right",), "right": ("left",)}


# --- OpenCV's stereo sample -------------------------------------------------------------------
def test_opencv_one_file_reads_in_cv2_as_the_sample_writes_it(tmp_path):
    rig = stereo_rig()
    (p,) = save_rig(rig, tmp_path / "stereo.yml", rectification=cv_rectification())
    fs = cv2.FileStorage(str(p), cv2.FILE_STORAGE_READ)
    assert fs.isOpened()
    np.testing.assert_array_equal(fs.getNode("M1").mat(), LEFT.K)
    np.testing.assert_array_equal(fs.getNode("D2").mat().ravel(), RIGHT.dist)
    np.testing.assert_array_equal(fs.getNode("R").mat(), RIGHT_FROM_LEFT.R)
    np.testing.assert_array_equal(fs.getNode("T").mat().ravel(), RIGHT_FROM_LEFT.t)
    rect = cv_rectification()
    for k in ("R1", "R2", "P1", "P2", "Q"):
        np.testing.assert_array_equal(fs.getNode(k).mat(), getattr(rect, k))
    E, F = fs.getNode("E").mat(), fs.getNode("F").mat()
    fs.release()
    # E and F as cv2.stereoCalibrate defines them: x2^T F x1 = 0 for ideal pixels
    X = np.random.default_rng(0).uniform([-0.5, -0.4, 1.5], [0.5, 0.4, 3.0], (30, 3))
    pin = [camcal.Camera("pinhole", K=c.K) for c in (LEFT, RIGHT)]
    x1 = np.c_[pin[0].project(X), np.ones(30)]
    x2 = np.c_[pin[1].project(RIGHT_FROM_LEFT.apply(X)), np.ones(30)]
    assert np.abs(np.einsum("ni,ij,nj->n", x2, F, x1)).max() < 1e-9
    n1 = x1 @ np.linalg.inv(LEFT.K).T
    n2 = x2 @ np.linalg.inv(RIGHT.K).T
    assert np.abs(np.einsum("ni,ij,nj->n", n2, E, n1)).max() < 1e-12
    back = load_rig_file(p)
    assert back.format == "opencv" and back.rig == rig
    assert back.rectification == rig_io.as_rectification(rig, rect)


def test_opencv_two_files_as_the_sample(tmp_path):
    rig = stereo_rig()
    paths = save_rig(rig, tmp_path / "calib", "opencv", rectification=cv_rectification())
    assert [p.name for p in paths] == ["intrinsics.yml", "extrinsics.yml"]
    for p, keys in zip(paths, (("M1", "D1", "M2", "D2"), ("R", "T", "E", "F", "R1", "R2", "P1",
                                                         "P2", "Q")), strict=True):
        fs = cv2.FileStorage(str(p), cv2.FILE_STORAGE_READ)
        assert all(not fs.getNode(k).empty() for k in keys)
        fs.release()
    for what in (paths[0], paths[1], tmp_path / "calib", paths):
        assert load_rig(what) == rig


def test_reads_the_files_cv2_writes_like_stereo_calib_cpp(tmp_path):
    # samples/cpp/stereo_calib.cpp: intrinsics.yml (M1 D1 M2 D2) and extrinsics.yml
    # (R T R1 R2 P1 P2 Q), no image size, no names
    rect = cv_rectification()
    fs = cv2.FileStorage(str(tmp_path / "intrinsics.yml"), cv2.FILE_STORAGE_WRITE)
    for k, v in (("M1", LEFT.K), ("D1", LEFT.dist.reshape(1, -1)), ("M2", RIGHT.K),
                 ("D2", RIGHT.dist.reshape(1, -1))):
        fs.write(k, v)
    fs.release()
    fs = cv2.FileStorage(str(tmp_path / "extrinsics.yml"), cv2.FILE_STORAGE_WRITE)
    fs.write("R", np.array(RIGHT_FROM_LEFT.R))
    fs.write("T", np.array(RIGHT_FROM_LEFT.t).reshape(3, 1))
    for k in ("R1", "R2", "P1", "P2", "Q"):
        fs.write(k, getattr(rect, k))
    fs.release()
    rf = load_rig_file(tmp_path / "intrinsics.yml")
    assert rf.rig.names == ("left", "right")
    for n, cam in (("left", LEFT), ("right", RIGHT)):
        got = rf.rig.camera(n)
        assert got.model == "opencv5" and got.image_size is None
        np.testing.assert_array_equal(got.params, cam.params)
    np.testing.assert_allclose(rf.rig.pose("left", "right").matrix, RIGHT_FROM_LEFT.matrix,
                               rtol=0, atol=1e-15)
    np.testing.assert_allclose(rf.rectification.P2, rect.P2, rtol=1e-15)


def test_opencv_rectification_is_computed_when_camcal_has_it(tmp_path):
    (p,) = save_rig(stereo_rig(), tmp_path / "stereo.yml")
    back = load_rig_file(p)
    ours = camcal.stereo_rectify(stereo_rig(), "left", "right")
    np.testing.assert_allclose(back.rectification.R1, ours.R1, rtol=0, atol=0)
    np.testing.assert_allclose(back.rectification.P2, ours.P2, rtol=0, atol=0)


# --- ROS --------------------------------------------------------------------------------------
def test_ros_pair_holds_the_pose_in_r_and_p(tmp_path):
    rig = stereo_rig()
    rect = cv_rectification()
    paths = save_rig(rig, tmp_path / "ros", "ros", rectification=rect)
    assert [p.name for p in paths] == ["left.yaml", "right.yaml"]
    left, right = (yaml.safe_load(p.read_text()) for p in paths)
    assert left["camera_name"] == "left" and left["distortion_model"] == "plumb_bob"
    np.testing.assert_array_equal(np.reshape(right["rectification_matrix"]["data"], (3, 3)),
                                  rect.R2)
    P2 = np.reshape(right["projection_matrix"]["data"], (3, 4))
    np.testing.assert_array_equal(P2, rect.P2)
    assert P2[0, 3] < 0  # -f B for the right camera of a horizontal pair
    for what in (paths[0], paths[1], tmp_path / "ros", paths):
        back = load_rig_file(what)
        assert back.format == "ros"
        assert_same_rig(rig, back.rig, tol=1e-13)  # the pose goes through R2^T R1
    # each file alone is a plain camera file
    assert camcal.load_camera(paths[1]) == RIGHT


def test_ros_without_rectification_uses_camcal_stereo_rectify(tmp_path):
    paths = save_rig(stereo_rig(), tmp_path / "{camera}_info.yaml", "ros")
    assert [p.name for p in paths] == ["left_info.yaml", "right_info.yaml"]
    assert_same_rig(stereo_rig(), load_rig(paths), tol=1e-12)


def test_ros_refuses_a_rectification_of_another_rig(tmp_path):
    other = camcal.Rig({"left": LEFT, "right": RIGHT},
                       {"left": camcal.Pose.identity(),
                        "right": camcal.Pose.from_rvec([0, 0.1, 0], [-0.2, 0, 0])})
    with pytest.raises(InputError, match="does not belong to this rig"):
        save_rig(stereo_rig(), tmp_path / "ros", "ros", rectification=cv_rectification(other))
    with pytest.raises(InputError, match="one camera_info file per camera"):
        save_rig(stereo_rig(), tmp_path / "pair.yaml", "ros")


# --- Kalibr -----------------------------------------------------------------------------------
KALIBR_CHAIN = """\
cam0:
  cam_overlaps: [1]
  camera_model: pinhole
  distortion_coeffs: [-0.28340811, 0.07395907, 0.00019359, 1.76187114e-05]
  distortion_model: radtan
  intrinsics: [458.654, 457.296, 367.215, 248.375]
  resolution: [752, 480]
  rostopic: /cam0/image_raw
cam1:
  T_cn_cnm1:
  - [0.9999972564778, 0.0023153, 0.0003439, -0.110073808]
  - [-0.0023161, 0.9999691, 0.0076196, 0.000399121]
  - [-0.0003263, -0.0076204, 0.9999710, -0.000853702]
  - [0.0, 0.0, 0.0, 1.0]
  cam_overlaps: [0]
  camera_model: pinhole
  distortion_coeffs: [-0.28368365, 0.07451284, -0.00010473, -3.55590700e-05]
  distortion_model: radtan
  intrinsics: [457.587, 456.134, 379.999, 255.238]
  resolution: [752, 480]
  rostopic: /cam1/image_raw
"""


def test_reads_a_kalibr_camchain(tmp_path):
    p = tmp_path / "camchain-imucam.yaml"
    T = np.array(yaml.safe_load(KALIBR_CHAIN)["cam1"]["T_cn_cnm1"])
    # EuRoC's rotation has 1e-7 of non-orthogonality: orthonormalise it for camcal.Pose
    U, _, Vt = np.linalg.svd(T[:3, :3])
    text = KALIBR_CHAIN
    rows = [f"  - [{', '.join(repr(float(v)) for v in row)}]"
            for row in np.c_[U @ Vt, T[:3, 3]]]
    old = KALIBR_CHAIN.split("  T_cn_cnm1:\n")[1].split("  cam_overlaps")[0].splitlines()[:3]
    for o, n in zip(old, rows, strict=True):
        text = text.replace(o, n)
    p.write_text(text)
    rf = load_rig_file(p)
    assert rf.format == "kalibr" and rf.rig.names == ("cam0", "cam1")
    assert rf.rig.camera("cam1").model == "opencv4"
    assert rf.rig.baseline("cam0", "cam1") == pytest.approx(0.110077, abs=1e-5)
    assert rf.overlaps == {"cam0": ("cam1",), "cam1": ("cam0",)}
    # as one camera, the chain is its cam0
    assert camcal.load_camera(p) == rf.rig.camera("cam0")


def _k3_free(cam):
    return cam.with_params(np.r_[cam.params[:9], 0.0])


def test_kalibr_chain_of_three_cameras_and_a_plugged_in_model(tmp_path):
    names = ["left", "right", "top"]
    models_ok = [m for m in ("ucm", "eucm", "ds") if m in camcal.models.names()]
    third = (camcal.Camera("ucm", params=[300.0, 300.0, 320.0, 240.0, 0.0, 0.6],
                           image_size=(640, 480)) if models_ok else _k3_free(RIGHT))
    poses = {"left": camcal.Pose.identity(), "right": RIGHT_FROM_LEFT,
             "top": camcal.Pose.from_rvec([0.2, -0.1, 0.05], [0.01, -0.12, 0.003])}
    rig = camcal.Rig({"left": _k3_free(LEFT), "right": _k3_free(RIGHT), "top": third}, poses)
    (p,) = save_rig(rig, tmp_path / "camchain.yaml")
    d = yaml.safe_load(p.read_text())
    assert list(d) == ["cam0", "cam1", "cam2"] and "T_cn_cnm1" not in d["cam0"]
    np.testing.assert_allclose(d["cam2"]["T_cn_cnm1"], rig.pose("right", "top").matrix,
                               rtol=0, atol=1e-15)
    assert d["cam1"]["rostopic"] == "/right/image_raw"
    back = load_rig_file(p)
    assert back.rig.names == tuple(names)
    for n in names:
        np.testing.assert_allclose(back.rig.camera(n).params, rig.camera(n).params,
                                   rtol=1e-14, atol=1e-15)
        np.testing.assert_allclose(back.rig.cam_from_rig[n].matrix, rig.cam_from_rig[n].matrix,
                                   rtol=0, atol=1e-14)


# --- what a format cannot hold -----------------------------------------------------------------
def test_fisheye_in_opencvs_stereo_file_names_the_formats_that_can(tmp_path):
    fe = camcal.Camera("fisheye", K=[[300.0, 0, 320], [0, 301, 240], [0, 0, 1]],
                       dist=[0.03, -0.006, 0.0008, -0.0001], image_size=(640, 480))
    rig = camcal.Rig({"left": _k3_free(LEFT), "right": fe},
                     {"left": camcal.Pose.identity(), "right": RIGHT_FROM_LEFT})
    with pytest.raises(FormatError) as e:
        save_rig(rig, tmp_path / "stereo.yml")
    msg = str(e.value)
    assert "fisheye" in msg and "formats that hold it: native, json" in msg and "kalibr" in msg
    assert "opencv" not in msg.split("formats that hold it:")[1]
    assert not (tmp_path / "stereo.yml").exists()


def test_more_than_two_cameras_in_a_stereo_format(tmp_path):
    rig = camcal.Rig({"a": _k3_free(LEFT), "b": _k3_free(RIGHT), "c": _k3_free(LEFT)},
                     {"a": camcal.Pose.identity(), "b": RIGHT_FROM_LEFT,
                      "c": camcal.Pose.from_rvec([0, 0, 0.1], [0.2, 0, 0])})
    for fmt, path in (("opencv", "stereo.yml"), ("ros", "ros")):
        with pytest.raises(FormatError) as e:
            save_rig(rig, tmp_path / path, fmt)
        assert "3" in str(e.value) and "formats that hold it: native, json, kalibr" in str(e.value)
    assert sorted(x.name for x in tmp_path.iterdir()) == []
    assert rig_io.rig_formats_holding(rig) == ["native", "json", "kalibr", "mrcal"]


def test_kalibr_refuses_k3_with_the_formats_that_can(tmp_path):
    with pytest.raises(FormatError) as e:
        save_rig(stereo_rig(), tmp_path / "camchain.yaml")
    msg = str(e.value)
    assert "k3 = 0.011" in msg and "formats that hold it: native, json, opencv, ros" in msg


# --- names, standard output, bad input -------------------------------------------------------
@pytest.mark.parametrize("name, fmt", [("rig.yaml", "native"), ("rig.json", "json"),
                                       ("camchain.yaml", "kalibr"), ("stereo.yml", "opencv"),
                                       ("intrinsics.yml", "opencv"), ("{camera}.yaml", "ros"),
                                       ("-", "native")])
def test_rig_format_from_path(name, fmt):
    assert rig_io.rig_format_from_path(name) == fmt


@pytest.mark.parametrize("name", ["rig.txt", "folder", "ros_stereo.yaml"])
def test_rig_names_that_do_not_tell(name):
    with pytest.raises(InputError) as e:
        rig_io.rig_format_from_path(name)
    assert all(f in str(e.value) for f in rig_io.RIG_FORMATS)


def test_save_rig_to_standard_output(capfd):
    save_rig(stereo_rig(), "-")
    out = capfd.readouterr().out
    assert out.startswith("# camcal rig file") and "cam_from_rig:" in out


def test_save_rig_bad_input(tmp_path):
    with pytest.raises(InputError, match="camcal.Rig"):
        save_rig(LEFT, tmp_path / "rig.yaml")
    with pytest.raises(InputError, match="std names camera"):
        save_rig(stereo_rig(), tmp_path / "rig.yaml", std={"middle": {"fx": 1.0}})
    with pytest.raises(InputError, match="unknown parameters"):
        save_rig(stereo_rig(), tmp_path / "rig.yaml", std={"left": {"k9": 1.0}})
    with pytest.raises(InputError, match="unknown rig file format"):
        save_rig(stereo_rig(), tmp_path / "rig.yaml", "matlab")
    with pytest.raises(InputError, match="does not exist"):
        load_rig(tmp_path / "nope.yaml")
    cam_file = camcal.save_camera(LEFT, tmp_path / "cam.yaml")
    with pytest.raises(FormatError, match="camera file, not a rig"):
        load_rig(cam_file)
    with pytest.raises(FormatError, match="rig file"):
        camcal.load_camera(save_rig(stereo_rig(), tmp_path / "rig.yaml")[0])


def test_public_names():
    assert camcal.save_rig is save_rig and camcal.load_rig is load_rig
    assert camcal.io.save_rig is save_rig and camcal.io.load_rig is load_rig


# --- the command line -------------------------------------------------------------------------
def test_show_and_convert_a_rig(tmp_path, capsys):
    from camcal import cli

    (p,) = save_rig(RigFile(stereo_rig(), std=STD, rms=0.21), tmp_path / "rig.yaml")
    assert cli.main(["show", str(p)]) == 0
    out = capsys.readouterr().out
    assert "camera left" in out and "camera right" in out and "right relative to left" in out
    assert f"baseline {stereo_rig().baseline('left', 'right'):.6g}" in out
    assert "0.15" in out and "rms 0.2100 px" in out  # a pose sigma (rx, degrees)
    assert cli.main(["convert", str(p), "--to", "opencv", "-o", str(tmp_path / "stereo.yml")]) \
        == 0
    assert load_rig(tmp_path / "stereo.yml") == stereo_rig()
    assert "wrote" in capsys.readouterr().out
    assert cli.main(["show", str(tmp_path / "stereo.yml"), "--json"]) == 0
    import json

    d = json.loads(capsys.readouterr().out)
    assert d["source_format"] == "opencv" and list(d["cameras"]) == ["left", "right"]
