"""mrcal's .cameramodel, Basalt's calibration.json, MATLAB's cameraParameters (JSON) and ROS 2's
camera_info: each checked against the other tool's own definitions - mrcal itself where it is
installed, Basalt's and MATLAB's projection formulas written out here from their
documentation otherwise."""

from __future__ import annotations

import json
import subprocess
from pathlib import Path

import numpy as np
import pytest
import yaml

import camcal
from camcal import io, models
from camcal.errors import FormatError
from camcal.io import mrcal
from camcal.io import rig as rig_io

MRCAL_PYTHON = Path("/work/mrcal-venv/bin/python")


def _has_mrcal() -> bool:
    if not MRCAL_PYTHON.exists():
        return False
    r = subprocess.run([str(MRCAL_PYTHON), "-c", "import mrcal"], capture_output=True)
    return r.returncode == 0


HAS_MRCAL = _has_mrcal()
needs_mrcal = pytest.mark.skipif(
    not HAS_MRCAL, reason=f"mrcal is not installed ({MRCAL_PYTHON} with mrcal): the comparison "
    "with mrcal's own reader and projection cannot run; camcal's side is tested below")


def example_camera(model: str, seed: int = 0) -> camcal.Camera:
    """The model's example lens without skew (no file format here but MATLAB has skew),
    slightly perturbed so that no coefficient is a round number."""
    lens = models.get(model)
    p = np.array(lens.example, dtype=np.float64)
    p[4] = 0.0
    p[:4] += np.random.default_rng(seed).uniform(-0.5, 0.5, 4)
    return camcal.Camera(model, params=p, image_size=(640, 480))


def rays(n: int = 200, seed: int = 3, max_angle: float = 1.2) -> np.ndarray:
    """Points in front of the camera up to ``max_angle`` radians off the axis, at 0.5..3 m."""
    rng = np.random.default_rng(seed)
    theta = rng.uniform(0.0, max_angle, n)
    phi = rng.uniform(-np.pi, np.pi, n)
    d = np.column_stack([np.sin(theta) * np.cos(phi), np.sin(theta) * np.sin(phi),
                         np.cos(theta)])
    return d * rng.uniform(0.5, 3.0, (n, 1))


MRCAL_MODELS = [m for m in models.names() if models.get(m).format_name("mrcal")]


def _mrcal_run(code: str, *args) -> str:
    r = subprocess.run([str(MRCAL_PYTHON), "-c", code, *map(str, args)], capture_output=True,
                       text=True, timeout=120)
    assert r.returncode == 0, r.stderr
    return r.stdout


# --- mrcal -----------------------------------------------------------------------------------
def test_every_model_declaring_an_mrcal_name_is_tested():
    assert {"pinhole", "opencv4", "opencv5", "opencv8", "opencv12"} <= set(MRCAL_MODELS)
    for m in MRCAL_MODELS:
        assert models.get(m).format_name("mrcal").startswith("LENSMODEL_")
        assert "mrcal" in io.formats_holding(m)


@needs_mrcal
def test_cameramodels_written_by_camcal_load_in_mrcal_and_project_the_same(tmp_path):
    cams = {m: example_camera(m) for m in MRCAL_MODELS}
    # ucm with alpha = 1/2 is mrcal's stereographic model
    cams["stereographic"] = camcal.Camera("ucm", params=[300.2, 301.1, 320.4, 239.6, 0, 0.5],
                                          image_size=(640, 480))
    X = rays(max_angle=0.9)
    np.save(tmp_path / "points.npy", X)
    for k, cam in cams.items():
        io.save_camera(cam, tmp_path / f"{k}.cameramodel")
    code = (
        "import sys, numpy as np, mrcal\n"
        "X = np.load(sys.argv[1] + '/points.npy')\n"
        "for k in sys.argv[2:]:\n"
        "    m = mrcal.cameramodel(sys.argv[1] + f'/{k}.cameramodel')\n"
        "    np.save(sys.argv[1] + f'/{k}.q.npy', mrcal.project(X, *m.intrinsics()))\n"
        "    print(k, m.intrinsics()[0], m.imagersize().tolist(), m.rt_cam_ref().tolist())\n"
    )
    out = _mrcal_run(code, tmp_path, *cams).splitlines()
    for line, (k, cam) in zip(out, cams.items(), strict=True):
        name, lensmodel, *_ = line.split()
        assert name == k and lensmodel == (cam.lens.format_name("mrcal")
                                           or "LENSMODEL_STEREOGRAPHIC")
        assert "[640, 480]" in line and "[0.0, 0.0, 0.0, 0.0, 0.0, 0.0]" in line
        q = np.load(tmp_path / f"{k}.q.npy")
        np.testing.assert_allclose(q, cam.project(X), rtol=0, atol=1e-9)


@needs_mrcal
def test_cameramodels_written_by_mrcal_load_in_camcal_and_project_the_same(tmp_path):
    X = rays(max_angle=0.9)
    np.save(tmp_path / "points.npy", X)
    cams = {m: example_camera(m, seed=5) for m in MRCAL_MODELS}
    cams["stereographic"] = camcal.Camera("ucm", params=[300.2, 301.1, 320.4, 239.6, 0, 0.5],
                                          image_size=(640, 480))
    spec = {k: (c.lens.format_name("mrcal") or "LENSMODEL_STEREOGRAPHIC",
                [*c.params[:4], *c.params[5:]] if c.model != "ucm" else list(c.params[:4]))
            for k, c in cams.items()}
    (tmp_path / "spec.json").write_text(json.dumps(spec))
    code = (
        "import sys, json, numpy as np, mrcal\n"
        "d = sys.argv[1]; X = np.load(d + '/points.npy')\n"
        "rt = np.array([0.01, -0.02, 0.03, 0.1, -0.2, 0.3])\n"
        "for k, (lm, p) in json.load(open(d + '/spec.json')).items():\n"
        "    m = mrcal.cameramodel(intrinsics=(lm, np.array(p)), imagersize=(640, 480),\n"
        "                          rt_cam_ref=rt)\n"
        "    m.write(d + f'/{k}.cameramodel')\n"
        "    m = mrcal.cameramodel(d + f'/{k}.cameramodel')  # as written (10 digits)\n"
        "    np.save(d + f'/{k}.q.npy', mrcal.project(X, *m.intrinsics()))\n"
    )
    _mrcal_run(code, tmp_path)
    for k, cam in cams.items():
        cf = io.load_camera_file(tmp_path / f"{k}.cameramodel")
        assert cf.format == "mrcal" and cf.camera.model == cam.model
        np.testing.assert_allclose(cf.camera.params, cam.params, rtol=1e-9, atol=1e-12)
        np.testing.assert_allclose(cf.camera.project(X), np.load(tmp_path / f"{k}.q.npy"),
                                   rtol=0, atol=1e-9)
    # as a rig of one, the pose is the file's rt_cam_ref re-referenced to the camera itself
    assert rig_io.load_rig(tmp_path / "opencv8.cameramodel").names == ("opencv8",)


@needs_mrcal
def test_a_rig_as_one_cameramodel_per_camera_reads_in_mrcal(tmp_path):
    left, right = example_camera("opencv8", 1), example_camera("opencv5", 2)
    pose = camcal.Pose.from_rvec([0.02, -0.05, 0.01], [-0.12, 0.004, 0.002])
    rig = camcal.Rig({"left": left, "right": right}, {"left": camcal.Pose.identity(),
                                                      "right": pose})
    paths = io.save_rig(rig, tmp_path / "rig", "mrcal")
    assert sorted(p.name for p in paths) == ["left.cameramodel", "right.cameramodel"]
    code = (
        "import sys, numpy as np, mrcal\n"
        "for p in sys.argv[1:]:\n"
        "    print(*mrcal.cameramodel(p).rt_cam_ref())\n"
    )
    out = _mrcal_run(code, *paths).splitlines()
    rts = {p.stem: np.array(line.split(), dtype=float) for p, line in zip(paths, out,
                                                                        strict=True)}
    np.testing.assert_allclose(rts["left"], 0.0, atol=0)
    np.testing.assert_allclose(rts["right"], np.r_[pose.rvec, pose.t], rtol=0, atol=1e-15)


def test_rig_of_cameramodels_round_trip_and_reference_to_the_first(tmp_path):
    left, right, top = (example_camera(m, i) for i, m in enumerate(("opencv8", "opencv5",
                                                                     "pinhole")))
    poses = {"left": camcal.Pose.identity(),
             "right": camcal.Pose.from_rvec([0.02, -0.05, 0.01], [-0.12, 0.004, 0.002]),
             "top": camcal.Pose.from_rvec([0.3, 0.1, -0.2], [0.01, -0.2, 0.03])}
    rig = camcal.Rig({"left": left, "right": right, "top": top}, poses)
    paths = io.save_rig(rig, tmp_path / "cams", "mrcal")
    back = rig_io.load_rig_file(tmp_path / "cams")
    assert back.format == "mrcal" and set(back.rig.names) == {"left", "right", "top"}
    for n in rig.names:
        assert back.rig.camera(n) == rig.camera(n)
        np.testing.assert_allclose(back.rig.pose("left", n).matrix, rig.pose("left", n).matrix,
                                   rtol=0, atol=1e-14)
    # files whose reference frame is not the first camera (mrcal's board or world frame):
    # the rig is re-referenced to the first file's camera
    world = camcal.Pose.from_rvec([0.5, -0.3, 0.2], [1.0, 2.0, -0.5])
    for p in paths:
        name = p.stem
        cf = io.load_camera_file(p)
        p.write_text(mrcal.dumps(cf, rig.cam_from_rig[name] @ world))
    again = rig_io.load_rig([tmp_path / "cams" / f"{n}.cameramodel" for n in ("top", "left",
                                                                            "right")])
    assert again.names == ("top", "left", "right")
    assert np.array_equal(again.cam_from_rig["top"].matrix, np.eye(4))
    np.testing.assert_allclose(again.pose("right", "top").matrix, rig.pose("right", "top").matrix,
                               rtol=0, atol=1e-13)
    with pytest.raises(camcal.errors.InputError, match="folder"):
        io.save_rig(rig, tmp_path / "rig.cameramodel", "mrcal")


def test_cameramodel_keys_old_and_new(tmp_path):
    cam = example_camera("opencv4")
    text = io.dumps_camera(cam, "mrcal")
    d = mrcal.parse(text, "x")
    assert list(d) == ["lensmodel", "intrinsics", "rt_cam_ref", "extrinsics", "imagersize"]
    assert d["intrinsics"] == [*cam.params[:4], *cam.params[5:]]
    # mrcal < 2.5 (extrinsics, DISTORTION_ prefix, distortion_model), with the solver's state
    old = ("{\n 'distortion_model': 'DISTORTION_OPENCV4',\n"
           f" 'intrinsics': {d['intrinsics']!r},\n 'extrinsics': [0, 0, 0, 0, 0, 0],\n"
           " 'imagersize': [640, 480],\n 'optimization_inputs': b'abc',\n"
           " 'icam_intrinsics': 0,\n}\n")
    p = tmp_path / "old.cameramodel"
    p.write_text(old)
    assert io.load_camera(p) == cam
    # the valid region travels through the file (closed, as mrcal keeps it)
    region = ((10.0, 10.0), (600.0, 12.5), (630.0, 470.0), (15.0, 460.0))
    p2 = io.save_camera(io.CameraFile(cam, valid_region=region), tmp_path / "v.cameramodel")
    back = io.load_camera_file(p2)
    assert back.valid_region == (*region, region[0])
    assert mrcal.parse(p2.read_text(), "x")["valid_intrinsics_region"][-1] == [10.0, 10.0]


def test_cameramodel_model_hint_and_what_mrcal_cannot_hold(tmp_path):
    tilt = camcal.Camera("opencv14", params=[*example_camera("opencv12").params, 0.0, 0.0],
                         image_size=(640, 480))
    p = io.save_camera(tilt, tmp_path / "t.cameramodel")
    assert "'LENSMODEL_OPENCV12'" in p.read_text()
    assert io.load_camera(p) == tilt  # the comment names the model
    p.write_text("\n".join(ln for ln in p.read_text().splitlines() if "camcal model" not in ln))
    assert io.load_camera(p).model == "opencv12"
    for bad, why in ((example_camera("fisheye"), "no such model"),
                     (camcal.Camera("ucm", params=[300, 300, 320, 240, 0, 0.6],
                                    image_size=(640, 480)), "STEREOGRAPHIC is ucm with alpha"),
                     (camcal.Camera("opencv5", params=[500, 500, 320, 240, 0.3, 0, 0, 0, 0, 0],
                                    image_size=(640, 480)), "skew")):
        with pytest.raises(FormatError, match=why):
            io.save_camera(bad, tmp_path / "no.cameramodel")
    assert not (tmp_path / "no.cameramodel").exists()


def test_cameramodel_is_parsed_as_literals_only(tmp_path):
    p = tmp_path / "evil.cameramodel"
    p.write_text("{'lensmodel': __import__('os').system('echo hacked'), 'intrinsics': []}")
    with pytest.raises(FormatError, match="not a valid mrcal .cameramodel"):
        io.load_camera(p)


# --- Basalt ----------------------------------------------------------------------------------
def basalt_project(camera_type: str, i: dict, X: np.ndarray) -> np.ndarray:
    """Basalt's projection functions as its documentation states them (basalt-headers camera
    models; Usenko et al. 2018 for ds, eucm and ucm)."""
    x, y, z = X.T
    if camera_type == "pinhole":
        mx, my = x / z, y / z
    elif camera_type == "kb4":
        r = np.hypot(x, y)
        th = np.arctan2(r, z)
        d = th * (1 + i["k1"] * th**2 + i["k2"] * th**4 + i["k3"] * th**6 + i["k4"] * th**8)
        mx, my = d * x / r, d * y / r
    elif camera_type == "ucm":
        a = i["alpha"]
        den = a * np.sqrt(x * x + y * y + z * z) + (1 - a) * z
        mx, my = x / den, y / den
    elif camera_type == "eucm":
        a, b = i["alpha"], i["beta"]
        den = a * np.sqrt(b * (x * x + y * y) + z * z) + (1 - a) * z
        mx, my = x / den, y / den
    elif camera_type == "ds":
        xi, a = i["xi"], i["alpha"]
        d1 = np.sqrt(x * x + y * y + z * z)
        d2 = np.sqrt(x * x + y * y + (xi * d1 + z) ** 2)
        den = a * d2 + (1 - a) * (xi * d1 + z)
        mx, my = x / den, y / den
    else:
        raise AssertionError(camera_type)
    return np.column_stack([i["fx"] * mx + i["cx"], i["fy"] * my + i["cy"]])


BASALT_MODELS = [m for m in models.names() if models.get(m).format_name("basalt")]


@pytest.mark.parametrize("model", BASALT_MODELS)
def test_basalt_file_projects_as_basalt_defines_its_models(tmp_path, model):
    cam = example_camera(model, 4)
    p = io.save_camera(cam, tmp_path / "calib_basalt.json")
    v0 = json.loads(p.read_text())["value0"]
    (entry,) = v0["intrinsics"]
    assert entry["camera_type"] == models.get(model).format_name("basalt")
    assert v0["resolution"] == [[640, 480]]
    assert v0["T_imu_cam"] == [{"px": 0.0, "py": 0.0, "pz": 0.0, "qx": 0.0, "qy": 0.0,
                                "qz": 0.0, "qw": 1.0}]
    for key in ("calib_accel_bias", "calib_gyro_bias", "imu_update_rate", "accel_noise_std",
                "gyro_noise_std", "accel_bias_std", "gyro_bias_std", "cam_time_offset_ns",
                "vignette"):
        assert key in v0  # Basalt's reader requires every field of basalt::Calibration
    X = rays(max_angle=1.0 if model != "pinhole" else 0.8)
    np.testing.assert_allclose(basalt_project(entry["camera_type"], entry["intrinsics"], X),
                               cam.project(X), rtol=0, atol=1e-9)
    back = io.load_camera_file(p)
    assert back.format == "basalt" and back.camera == cam


def test_basalt_ucm_is_the_alpha_form_not_meis_xi(tmp_path):
    # Basalt's UCM (fx, fy, cx, cy, alpha): u = fx x / (alpha d + (1 - alpha) z) + cx; Kalibr's
    # omni lists xi = alpha / (1 - alpha) and focal lengths scaled by 1 + xi.
    text = json.dumps({"value0": {
        "T_imu_cam": [{"px": 0, "py": 0, "pz": 0, "qx": 0, "qy": 0, "qz": 0, "qw": 1}],
        "intrinsics": [{"camera_type": "ucm", "intrinsics": {
            "fx": 460.76484651566468, "fy": 459.4051018049483, "cx": 365.8937161309615,
            "cy": 249.33499869752445, "alpha": 0.5903365915227143}}],
        "resolution": [[752, 480]]}})
    p = tmp_path / "calibration.json"
    p.write_text(text)
    cam = io.load_camera(p)
    assert cam.model == "ucm" and cam["alpha"] == 0.5903365915227143
    X = rays(max_angle=1.1)
    i = json.loads(text)["value0"]["intrinsics"][0]["intrinsics"]
    np.testing.assert_allclose(cam.project(X), basalt_project("ucm", i, X), rtol=0, atol=1e-9)
    kalibr = yaml.safe_load(io.dumps_camera(cam, "kalibr"))["cam0"]["intrinsics"]
    xi = 0.5903365915227143 / (1 - 0.5903365915227143)
    np.testing.assert_allclose(kalibr[:2], [xi, 460.76484651566468 * (1 + xi)], rtol=1e-14)


def test_basalt_rig_poses_are_t_imu_cam(tmp_path):
    cams = {"cam0": example_camera("ds", 1), "cam1": example_camera("ds", 2),
            "cam2": example_camera("kb4" if "kb4" in models.names() else "fisheye", 3)}
    poses = {"cam0": camcal.Pose.identity(),
             "cam1": camcal.Pose.from_rvec([0.01, 0.02, -0.01], [-0.11, 0.0, 0.001]),
             "cam2": camcal.Pose.from_rvec([0.0, 1.5, 0.0], [0.05, 0.0, -0.05])}
    rig = camcal.Rig(cams, poses)
    (p,) = io.save_rig(rig, tmp_path / "calibration.json")
    v0 = json.loads(p.read_text())["value0"]
    assert [e["camera_type"] for e in v0["intrinsics"]] == ["ds", "ds", "kb4"]
    for T, n in zip(v0["T_imu_cam"], rig.names, strict=True):
        imu_from_cam = rig.cam_from_rig[n].inverse()  # the IMU frame is the rig's, cam0's
        q = [T["qw"], T["qx"], T["qy"], T["qz"]]
        np.testing.assert_allclose(camcal.so3.quaternion_to_matrix(q), imu_from_cam.R,
                                   rtol=0, atol=1e-15)
        np.testing.assert_allclose([T["px"], T["py"], T["pz"]], imu_from_cam.t, rtol=0,
                                   atol=1e-16)
    back = rig_io.load_rig_file(p)
    assert back.format == "basalt" and back.rig.names == ("cam0", "cam1", "cam2")
    for n in rig.names:
        assert back.rig.camera(n) == rig.camera(n)
        np.testing.assert_allclose(back.rig.cam_from_rig[n].matrix, rig.cam_from_rig[n].matrix,
                                   rtol=0, atol=1e-14)
    assert rig_io.is_rig_file(p) and io.load_camera(p) == rig.camera("cam0")
    # a file whose IMU is elsewhere (Basalt's own): the cameras relative to cam0
    imu_from_cam0 = camcal.Pose.from_rvec([1.2, -1.2, 1.2], [0.05, -0.07, -0.02])
    for T, n in zip(v0["T_imu_cam"], rig.names, strict=True):
        P = imu_from_cam0 @ rig.cam_from_rig[n].inverse()
        w, x, y, z = camcal.so3.matrix_to_quaternion(P.R)
        T.update(px=P.t[0], py=P.t[1], pz=P.t[2], qx=x, qy=y, qz=z, qw=w)
    p.write_text(json.dumps({"value0": v0}))
    moved = rig_io.load_rig(p)
    np.testing.assert_allclose(moved.pose("cam0", "cam2").matrix, rig.pose("cam0", "cam2").matrix,
                               rtol=0, atol=1e-13)


def test_basalt_cannot_hold_what_basalt_lacks(tmp_path):
    with pytest.raises(FormatError, match="formats that hold 'opencv5'"):
        io.save_camera(example_camera("opencv5"), tmp_path / "c_basalt.json")
    bad = json.loads(io.dumps_camera(example_camera("ds"), "basalt"))
    bad["value0"]["intrinsics"][0]["camera_type"] = "pinhole-radtan8"
    p = tmp_path / "calibration.json"
    p.write_text(json.dumps(bad))
    with pytest.raises(FormatError, match="camera_type: unknown basalt camera model"):
        io.load_camera(p)
    bad["value0"]["intrinsics"][0]["camera_type"] = "ds"
    bad["value0"]["T_imu_cam"][0]["qw"] = 0.5
    p.write_text(json.dumps(bad))
    with pytest.raises(FormatError, match="unit quaternion"):
        io.load_camera(p)


# --- MATLAB ----------------------------------------------------------------------------------
def matlab_project(s: dict, X: np.ndarray) -> np.ndarray:
    """MATLAB's worldToImage for cameraParameters (Computer Vision Toolbox documentation,
    "What Is Camera Calibration?": radial k1 k2 k3, tangential p1 p2, skew, 1-based pixels)."""
    K = np.array(s["K"])
    k = list(s["RadialDistortion"]) + [0.0] * (3 - len(s["RadialDistortion"]))
    p1, p2 = s["TangentialDistortion"]
    x, y = X[:, 0] / X[:, 2], X[:, 1] / X[:, 2]
    r2 = x * x + y * y
    radial = 1 + k[0] * r2 + k[1] * r2**2 + k[2] * r2**3
    xd = x * radial + 2 * p1 * x * y + p2 * (r2 + 2 * x * x)
    yd = y * radial + p1 * (r2 + 2 * y * y) + 2 * p2 * x * y
    return np.column_stack([K[0, 0] * xd + K[0, 1] * yd + K[0, 2], K[1, 1] * yd + K[1, 2]])


@pytest.mark.parametrize("model", ["opencv4", "opencv5"])
def test_matlab_struct_projects_as_matlab_with_one_based_pixels(tmp_path, model):
    lens = models.get(model)
    cam = camcal.Camera(model, params=[*lens.example[:4], 0.37, *lens.example[5:]],
                        image_size=(640, 480))
    p = io.save_camera(cam, tmp_path / "cam_matlab.json")
    s = json.loads(p.read_text())
    assert s["ImageSize"] == [480, 640]  # rows, columns
    assert s["K"][0][2] == cam["cx"] + 1 and s["K"][1][2] == cam["cy"] + 1
    assert s["K"][0][1] == 0.37 and s["EstimateSkew"] is True
    assert s["NumRadialDistortionCoefficients"] == lens.n_dist - 2
    X = rays(max_angle=0.7)
    np.testing.assert_allclose(matlab_project(s, X), cam.project(X) + 1.0, rtol=0, atol=1e-9)
    back = io.load_camera_file(p)
    assert back.format == "matlab" and back.camera.model == model
    np.testing.assert_allclose(back.camera.params, cam.params, rtol=1e-15, atol=1e-13)
    notes = io.format_notes(back, "opencv")
    assert any("-1 px from MATLAB's 1-based" in n for n in notes), notes
    assert any("+1 px to MATLAB's" in n for n in io.format_notes(cam, "matlab"))


def test_matlab_older_intrinsic_matrix_and_checks(tmp_path):
    s = {"IntrinsicMatrix": [[800.0, 0, 0], [0.5, 790.0, 0], [320.5, 240.5, 1]],
         "RadialDistortion": [-0.2, 0.05], "TangentialDistortion": [0.001, -0.002],
         "ImageSize": [480, 640], "WorldPoints": [[0, 0], [1, 0]], "WorldUnits": "mm"}
    p = tmp_path / "params.json"
    p.write_text(json.dumps(s))
    cam = io.load_camera(p)
    assert cam.model == "opencv4" and cam.image_size == (640, 480)
    np.testing.assert_array_equal(cam.params, [800, 790, 319.5, 239.5, 0.5, -0.2, 0.05, 0.001,
                                               -0.002])
    s["NumRadialDistortionCoefficients"] = 3
    p.write_text(json.dumps(s))
    with pytest.raises(FormatError, match="NumRadialDistortionCoefficients is 3 but"):
        io.load_camera(p)
    s.pop("NumRadialDistortionCoefficients")
    s["RadialDistortion"] = [0.1]
    p.write_text(json.dumps(s))
    with pytest.raises(FormatError, match="RadialDistortion: unknown matlab camera model"):
        io.load_camera(p)
    with pytest.raises(FormatError, match="formats that hold 'fisheye'"):
        io.dumps_camera(example_camera("fisheye"), "matlab")


# --- ROS 2 -----------------------------------------------------------------------------------
ROS2_SAMPLE = """\
image_width: 1280
image_height: 720
camera_name: narrow_stereo/left
camera_matrix:
  rows: 3
  cols: 3
  data: [912.2437, 0., 640.9216, 0., 913.4025, 362.2145, 0., 0., 1.]
distortion_model: rational_polynomial
distortion_coefficients:
  rows: 1
  cols: 8
  data: [0.1201, -0.2402, 0.00031, -0.00012, 0.0803, 0.0502, -0.1103, 0.0401]
rectification_matrix:
  rows: 3
  cols: 3
  data: [1., 0., 0., 0., 1., 0., 0., 0., 1.]
projection_matrix:
  rows: 3
  cols: 4
  data: [912.2437, 0., 640.9216, 0., 0., 913.4025, 362.2145, 0., 0., 0., 1., 0.]
"""
ROS_KEYS = ["image_width", "image_height", "camera_name", "camera_matrix", "distortion_model",
            "distortion_coefficients", "rectification_matrix", "projection_matrix"]


def test_ros2_camera_info_reads_and_writes_as_ros1(tmp_path):
    # ROS 2's camera_calibration / camera_calibration_parsers write the same keys as ROS 1's
    p = tmp_path / "left.yaml"
    p.write_text(ROS2_SAMPLE)
    cf = io.load_camera_file(p)
    assert cf.format == "ros" and cf.camera.model == "opencv8"
    assert cf.camera.image_size == (1280, 720) and cf.camera["k6"] == 0.0401
    out = io.save_camera(cf, tmp_path / "camera_info.yaml")
    d = yaml.safe_load(out.read_text())
    assert list(d) == ROS_KEYS
    ref = yaml.safe_load(ROS2_SAMPLE)
    for k in ROS_KEYS:
        if k != "camera_name":
            assert d[k] == ref[k], k
    assert io.load_camera(out) == cf.camera


# --- names, notes, the command line -----------------------------------------------------------
@pytest.mark.parametrize("name, fmt", [("cam.cameramodel", "mrcal"),
                                       ("calib_basalt.json", "basalt"),
                                       ("cam_matlab.json", "matlab"),
                                       ("calibration.json", "json")])
def test_format_from_path_new_formats(name, fmt):
    assert io.format_from_path(name) == fmt


def test_convert_command_between_the_new_formats(tmp_path, capsys):
    from camcal import cli

    cam = example_camera("opencv5")
    src = io.save_camera(cam, tmp_path / "cam.yaml")
    assert cli.main(["convert", str(src), "--to", "mrcal",
                     "-o", str(tmp_path / "c.cameramodel")]) == 0
    assert cli.main(["convert", str(tmp_path / "c.cameramodel"), "--to", "matlab",
                     "-o", str(tmp_path / "c.json")]) == 0
    out = capsys.readouterr().out
    assert "+1 px to MATLAB's" in out
    back = io.load_camera(tmp_path / "c.json")
    np.testing.assert_allclose(back.params, cam.params, rtol=1e-15, atol=1e-12)
    assert cli.main(["convert", str(src), "--to", "basalt", "-o", str(tmp_path / "b.json")]) == 2
    assert "formats that hold" in capsys.readouterr().err
    assert not (tmp_path / "b.json").exists()


def test_a_result_whose_valid_region_misses_part_of_the_image_writes_it_to_mrcal(tmp_path):
    cam = example_camera("opencv5")
    outline = [[5.0, 5.0], [630.0, 8.0], [600.0, 470.0], [12.0, 440.0]]

    class Result:  # what camcal.calibrate returns, as far as a camera file is concerned
        camera = cam
        std = None
        rms = 0.2
        per_view_rms = [0.2, 0.2]
        validity = {"fraction": 0.9, "covers_image": False, "polygon": outline}

    text = io.dumps_camera(Result(), "mrcal")
    assert mrcal.parse(text, "x")["valid_intrinsics_region"] == [*outline, outline[0]]
    Result.validity = {"fraction": 1.0, "covers_image": True, "polygon": outline}
    assert "valid_intrinsics_region" not in mrcal.parse(io.dumps_camera(Result(), "mrcal"), "x")
