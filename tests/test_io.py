"""Camera files: round trips, the model-name table, OpenCV/COLMAP conventions, bad files."""

from __future__ import annotations

import json
import os
from pathlib import Path

import cv2
import numpy as np
import pytest

import camcal
from camcal import io, models
from camcal.errors import FormatError, InputError
from camcal.io import colmap
from camcal.io._table import model_table

TABLE_MODELS = list(models.names())
FOREIGN = ["opencv", "ros", "kalibr", "colmap", "ocam", "mrcal", "basalt", "matlab"]


def make_cam(model: str, skew: float = 0.0, seed: int = 0) -> camcal.Camera:
    rng = np.random.default_rng(seed)
    lens = models.get(model)
    dist = rng.uniform(-0.05, 0.05, lens.n_dist)
    for i, n in enumerate(lens.dist_names):
        lo, hi = lens.bounds.get(n, (-np.inf, np.inf))
        dist[i] = min(lo + abs(dist[i] - lo), hi) if dist[i] < lo else dist[i]  # reflect inside
    return camcal.Camera(
        model,
        params=np.concatenate([[812.3456789, 798.7654321, 321.123456, 243.987654, skew], dist]),
        image_size=(640, 480),
    )


def _own_layout(lens, fmt: str) -> bool:
    """Whether the model declares its own layout of its parameters in ``fmt`` (an order, or a
    conversion by overriding ``to_format``)."""
    return fmt in lens.format_layouts or type(lens).to_format is not models.Model.to_format


def world_points(n: int = 50, seed: int = 1) -> np.ndarray:
    rng = np.random.default_rng(seed)
    return np.column_stack([rng.uniform(-0.5, 0.5, (n, 2)), rng.uniform(1.0, 3.0, n)])


def path_for(tmp_path: Path, fmt: str) -> Path:
    return tmp_path / ("cameras.txt" if fmt == "colmap" else f"cam_{fmt}.yaml")


# --- the table ---
def test_table_rows_come_from_the_models_declarations():
    rows = model_table()
    assert rows, "no model declares a file format"
    for row in rows:
        assert row.format in io.FORMATS
        assert models.get(row.model).formats[row.format] == row.name
    # one name per model within a format, so a reader can map it back
    for fmt in io.FORMATS:
        names = [r.name for r in rows if r.format == fmt]
        assert len(names) == len(set(names)), fmt


@pytest.mark.parametrize("fmt", ["native", "json", *FOREIGN])
@pytest.mark.parametrize("model", TABLE_MODELS)
def test_round_trip_every_model_every_format_that_holds_it(tmp_path, model, fmt):
    cam = make_cam(model)
    path = path_for(tmp_path, fmt)
    if fmt not in io.formats_holding(model):
        with pytest.raises(FormatError, match="formats that hold"):
            io.save_camera(cam, path, fmt)
        assert not path.exists()
        return
    io.save_camera(cam, path, fmt)
    cf = io.load_camera_file(path)
    assert cf.format == fmt
    back = cf.camera
    assert back.image_size == cam.image_size
    if fmt in ("native", "json", "opencv"):
        # these hold every table model under its own name: bit-exact
        assert back == cam
    elif _own_layout(cam.lens, fmt) or fmt == "ocam":
        # the format lays the parameters out its own way (Kalibr's omni xi = alpha / (1 -
        # alpha), OCamCalib's affine terms): the same camera to rounding
        np.testing.assert_allclose(back.params, cam.params, rtol=1e-14, atol=1e-15)
    else:
        # the format's model may be a longer member of the family: same numbers, zeros padded
        assert np.array_equal(back.params[:5], cam.params[:5])
        n = cam.lens.n_dist
        assert np.array_equal(back.dist[:n], cam.dist)
        assert np.all(back.dist[n:] == 0.0)
        X = world_points()
        np.testing.assert_allclose(back.project(X), cam.project(X), rtol=0, atol=1e-9)


def test_native_keeps_metadata_exactly(tmp_path):
    cam = make_cam("opencv5")
    std = {n: 0.1 * (i + 1) / 3 for i, n in enumerate(cam.param_names) if n != "skew"}
    for name in ("cam.yaml", "cam.json"):
        p = io.save_camera(
            cam,
            tmp_path / name,
            std=std,
            rms=0.123456789,
            n_views=25,
            target="chessboard:9x6:0.025",
        )
        cf = io.load_camera_file(p)
        assert cf.camera == cam
        assert cf.std == std
        assert cf.rms == 0.123456789 and cf.n_views == 25
        assert cf.target == "chessboard:9x6:0.025"
        assert cf.camcal_version == camcal.__version__ and cf.date.endswith("Z")
    d = json.loads((tmp_path / "cam.json").read_text())
    assert d["format_version"] == 1 and d["model"] == "opencv5"
    assert list(d["parameters"]) == list(cam.param_names)


def test_save_camera_takes_a_calibration_result(tmp_path):
    cam = make_cam("opencv4")

    class Result:  # the attributes camcal.calibrate's result has
        camera = cam
        std = np.linspace(0.1, 1.0, cam.lens.n_params)
        rms = 0.25
        per_view_rms = np.ones(7)

    cf = io.load_camera_file(io.save_camera(Result(), tmp_path / "c.yaml"))
    assert cf.camera == cam and cf.rms == 0.25 and cf.n_views == 7
    assert cf.std == dict(zip(cam.param_names, Result.std.tolist(), strict=True))


# --- what a format cannot hold ---
def test_unholdable_model_error_names_the_formats_that_can(tmp_path):
    cam = make_cam("opencv12")
    with pytest.raises(FormatError) as e:
        io.save_camera(cam, tmp_path / "camchain.yaml")
    msg = str(e.value)
    assert "kalibr" in msg and "native, json, opencv" in msg and "s1 = " in msg
    assert not (tmp_path / "camchain.yaml").exists()


def test_coefficients_a_format_lacks_may_be_exactly_zero():
    # opencv5 calibrated with fix=("k3",) is an opencv4 camera: Kalibr's pinhole-radtan holds it
    cam = make_cam("opencv5")
    cam0 = cam.with_params(np.concatenate([cam.params[:9], [0.0]]))
    text = io.dumps_camera(cam0, "kalibr")
    assert "distortion_model: radtan" in text
    with pytest.raises(FormatError, match=r"k3 = "):
        io.dumps_camera(cam, "kalibr")


def test_skew_is_refused_by_formats_without_skew():
    cam = make_cam("opencv4", skew=0.7)
    for fmt in ("kalibr", "colmap"):
        with pytest.raises(FormatError, match="skew") as e:
            io.dumps_camera(cam, fmt)
        assert "kalibr" not in str(e.value).split("formats that hold")[1]
    assert io.dumps_camera(cam, "ros")  # ROS' K holds skew


def test_radial_model_is_native_only():
    cam = camcal.Camera("radial", K=np.diag([800.0, 800.0, 1.0]), image_size=(640, 480))
    assert io.formats_holding("radial") == ["native", "json"]
    with pytest.raises(FormatError, match="native, json"):
        io.dumps_camera(cam, "opencv")


# --- OpenCV ---
@pytest.mark.parametrize("model", [m for m in TABLE_MODELS if models.get(m).family == "opencv"])
def test_opencv_file_reads_in_cv2_and_projects_the_same(tmp_path, model):
    cam = make_cam(model)
    p = io.save_camera(cam, tmp_path / "cam.yaml", "opencv", rms=0.3, n_views=12)
    fs = cv2.FileStorage(str(p), cv2.FILE_STORAGE_READ)
    assert fs.isOpened()
    K = fs.getNode("camera_matrix").mat()
    D = fs.getNode("distortion_coefficients").mat().reshape(-1)
    assert int(fs.getNode("image_width").real()) == 640
    assert int(fs.getNode("image_height").real()) == 480
    assert fs.getNode("avg_reprojection_error").real() == 0.3
    fs.release()
    assert np.array_equal(K, cam.K)
    X = world_points()
    uv_cv, _ = cv2.projectPoints(X, np.zeros(3), np.zeros(3), K, D)
    np.testing.assert_allclose(uv_cv.reshape(-1, 2), cam.project(X), rtol=0, atol=1e-8)


def test_opencv_file_written_by_cv2_is_read_by_vector_length(tmp_path):
    cam = make_cam("opencv8")
    p = tmp_path / "from_cv2.yaml"
    fs = cv2.FileStorage(str(p), cv2.FILE_STORAGE_WRITE)
    fs.write("image_width", 640)
    fs.write("image_height", 480)
    fs.write("camera_matrix", cam.K)
    fs.write("distortion_coefficients", cam.dist.reshape(-1, 1))
    fs.release()
    back = io.load_camera(p)
    assert back.model == "opencv8"
    np.testing.assert_allclose(back.params, cam.params, rtol=1e-15)


def test_fisheye_opencv_file_projects_like_cv2_fisheye(tmp_path):
    cam = make_cam("fisheye")
    p = io.save_camera(cam, tmp_path / "cam.yaml", "opencv")
    fs = cv2.FileStorage(str(p), cv2.FILE_STORAGE_READ)
    K = fs.getNode("camera_matrix").mat()
    D = fs.getNode("distortion_coefficients").mat().reshape(-1)
    assert fs.getNode("distortion_model").string() == "fisheye"
    X = world_points()
    uv, _ = cv2.fisheye.projectPoints(X.reshape(-1, 1, 3), np.zeros(3), np.zeros(3), K, D)
    np.testing.assert_allclose(uv.reshape(-1, 2), cam.project(X), rtol=0, atol=1e-8)


# --- COLMAP's half-pixel shift ---
def test_colmap_principal_point_shift_is_half_a_pixel_in_one_place():
    assert colmap.PIXEL_CENTER_OFFSET == 0.5
    assert colmap.colmap_from_camcal_pp(320.0, 240.0) == (320.5, 240.5)
    assert colmap.colmap_from_camcal_pp(320.5, 240.5, inverse=True) == (320.0, 240.0)
    cam = make_cam("opencv4")
    line = io.dumps_camera(cam, "colmap").splitlines()[-1].split()
    assert line[1] == "OPENCV" and line[2:4] == ["640", "480"]
    vals = [float(v) for v in line[4:]]
    assert vals[2] == cam.params[2] + 0.5 and vals[3] == cam.params[3] + 0.5
    # COLMAP's pinhole formula on its own parameters gives camcal's pixel + 0.5 (pixel
    # centres at half-integers): the shift has the right sign.
    X = world_points()
    xn = X[:, :2] / X[:, 2:]
    pin = camcal.Camera("pinhole", K=cam.K, image_size=cam.image_size)
    colmap_uv = np.column_stack([vals[0] * xn[:, 0] + vals[2], vals[1] * xn[:, 1] + vals[3]])
    np.testing.assert_allclose(colmap_uv, pin.project(X) + 0.5, atol=1e-9)


def test_colmap_reads_single_focal_models(tmp_path):
    p = tmp_path / "cameras.txt"
    p.write_text("# comment\n3 SIMPLE_RADIAL 1000 800 900.0 500.5 400.5 -0.1\n")
    cam = io.load_camera(p)
    assert cam.model == "opencv4" and cam.image_size == (1000, 800)
    np.testing.assert_array_equal(cam.params, [900, 900, 500, 400, 0, -0.1, 0, 0, 0])


# --- ROS and Kalibr files as those tools write them ---
ROS_SAMPLE = """\
image_width: 640
image_height: 480
camera_name: narrow_stereo
camera_matrix:
  rows: 3
  cols: 3
  data: [430.15433, 0, 311.71938, 0, 430.48898, 221.06904, 0, 0, 1]
distortion_model: plumb_bob
distortion_coefficients:
  rows: 1
  cols: 5
  data: [-0.337032, 0.108594, 0.000402, -0.000348, 0]
rectification_matrix:
  rows: 3
  cols: 3
  data: [1, 0, 0, 0, 1, 0, 0, 0, 1]
projection_matrix:
  rows: 3
  cols: 4
  data: [337.38, 0, 313.23, 0, 0, 382.62, 219.87, 0, 0, 0, 1, 0]
"""

KALIBR_SAMPLE = """\
cam0:
  cam_overlaps: [1]
  camera_model: pinhole
  distortion_coeffs: [-0.0016170019, 0.0176011734, -0.0354604419, 0.0226101024]
  distortion_model: equidistant
  intrinsics: [461.487246, 460.1113635, 356.77221, 247.43012]
  resolution: [752, 480]
  rostopic: /cam0/image_raw
cam1:
  camera_model: pinhole
  distortion_coeffs: [0.0, 0.0, 0.0, 0.0]
  distortion_model: radtan
  intrinsics: [460.0, 460.0, 370.0, 240.0]
  resolution: [752, 480]
"""


def test_reads_ros_sample(tmp_path):
    p = tmp_path / "left.yaml"
    p.write_text(ROS_SAMPLE)
    cf = io.load_camera_file(p)
    assert cf.format == "ros" and cf.camera.model == "opencv5"
    assert cf.camera.image_size == (640, 480)
    np.testing.assert_array_equal(
        cf.camera.params[:4], [430.15433, 430.48898, 311.71938, 221.06904]
    )
    np.testing.assert_array_equal(cf.camera.dist, [-0.337032, 0.108594, 0.000402, -0.000348, 0])


def test_reads_ros_file_without_distortion_model_as_plumb_bob(tmp_path):
    p = tmp_path / "pg.yml"
    p.write_text(ROS_SAMPLE.replace("distortion_model: plumb_bob\n", ""))
    cf = io.load_camera_file(p)
    assert cf.format == "ros" and cf.camera.model == "opencv5"
    assert cf.camera["k1"] == -0.337032


def test_reads_kalibr_sample(tmp_path):
    p = tmp_path / "camchain.yaml"
    p.write_text(KALIBR_SAMPLE)
    cf = io.load_camera_file(p)
    assert cf.format == "kalibr" and cf.camera.model == "fisheye"
    assert cf.camera.image_size == (752, 480) and cf.camera["k4"] == 0.0226101024


# --- file names, bad files, atomic writes ---
@pytest.mark.parametrize(
    "name, fmt",
    [
        ("camera.yaml", "native"),
        ("c.json", "json"),
        ("cameras.txt", "colmap"),
        ("camchain-imucam.yaml", "kalibr"),
        ("camera_info.yaml", "ros"),
        ("left_ros.yml", "ros"),
        ("calib_opencv.yaml", "opencv"),
        ("across.yaml", "native"),
    ],
)
def test_format_from_path(name, fmt):
    assert io.format_from_path(name) == fmt


def test_format_from_unknown_extension_and_unknown_format_name():
    with pytest.raises(InputError, match="pass the format"):
        io.format_from_path("cam.xml")
    with pytest.raises(InputError, match="valid formats are: native, json, opencv"):
        io.dumps_camera(make_cam("opencv4"), "cahvor")


@pytest.mark.parametrize(
    "text, problem",
    [
        ("format_version: 1\nmodel: opencv5\nparameters: {fx: 1\n", "not valid YAML"),
        ("format_version: 1\nmodel: opencv5\nparameters: {fx: 1}\n", "missing fy, cx, cy"),
        ("format_version: 1\nmodel: nosuch\nparameters: {fx: 1}\n", "unknown lens model"),
        ("format_version: 7\nmodel: pinhole\nparameters: {}\n", "upgrade camcal"),
        ("- 1\n- 2\n", "mapping at the top level"),
        ("hello: world\n", "not a camera file in any known format"),
        (ROS_SAMPLE.replace("plumb_bob", "pinhole_fancy"), "unknown ros camera model"),
        (ROS_SAMPLE.replace("cols: 5", "cols: 4"), "says 1x4 but holds 5"),
        (ROS_SAMPLE.replace("image_width: 640", "image_width: -640"), "positive"),
        (KALIBR_SAMPLE.replace("461.487246, ", ""), "must have 4 values"),
        ("1 OPENCV 640 480 1 2 3\n", "OPENCV takes 8 parameters"),
        ("1 WEIRD 640 480 1 2 3\n", "unknown colmap camera model"),
        ('{"format_version": 1, "model"', "not valid JSON"),
    ],
)
def test_malformed_files_raise_format_error_naming_file_and_problem(tmp_path, text, problem):
    p = tmp_path / "bad.yaml"
    p.write_text(text)
    with pytest.raises(FormatError) as e:
        io.load_camera(p)
    assert str(p) in str(e.value) and problem in str(e.value)


def test_missing_and_binary_files(tmp_path):
    with pytest.raises(InputError, match="does not exist"):
        io.load_camera(tmp_path / "nope.yaml")
    (tmp_path / "bin.yaml").write_bytes(b"\xff\xfe\x00\x81")
    with pytest.raises(FormatError, match="not a text file"):
        io.load_camera(tmp_path / "bin.yaml")


def test_failed_writes_leave_nothing(tmp_path):
    cam = make_cam("opencv5")
    with pytest.raises(InputError, match="does not exist"):
        io.save_camera(cam, tmp_path / "no" / "such" / "cam.yaml")
    ro = tmp_path / "ro"
    ro.mkdir()
    os.chmod(ro, 0o500)
    try:
        # root writes anywhere on a normal file system, but not into sysfs
        target = ro if not os.access(ro, os.W_OK) else Path("/sys")
        if not target.is_dir():
            pytest.skip("no unwritable folder available")
        with pytest.raises(InputError, match="writable"):
            io.save_camera(cam, target / "camcal_test_cam.yaml")
        assert not (target / "camcal_test_cam.yaml").exists()
    finally:
        os.chmod(ro, 0o700)
    assert list(ro.iterdir()) == []
    # an existing file is replaced whole, never truncated by a failing write
    good = io.save_camera(cam, tmp_path / "cam.yaml")
    before = good.read_bytes()
    with pytest.raises(FormatError):
        io.save_camera(make_cam("opencv12"), good, "kalibr")
    assert good.read_bytes() == before
    assert sorted(f.name for f in tmp_path.iterdir()) == ["cam.yaml", "ro"]


def test_public_names():
    assert camcal.load_camera is io.load_camera and camcal.save_camera is io.save_camera


def test_native_file_records_what_the_calibration_found(tmp_path):
    import warnings

    from camcal.synth import observe, random_poses

    truth = make_cam("opencv5")
    g = np.stack(np.meshgrid(np.arange(8), np.arange(6)), -1).reshape(-1, 2) * 0.03
    obj = np.c_[g, np.zeros(len(g))]
    poses = random_poses(truth, obj, 10, seed=2)
    uvs = observe(truth, obj, poses, 0.2, seed=3)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        res = camcal.calibrate([obj] * 10, uvs, (640, 480), fix=("skew", "k3"))
    cf = io.load_camera_file(io.save_camera(res, tmp_path / "cam.yaml"))
    cal = cf.calibration
    assert cal["fixed"] == ["skew", "k3"]
    assert cal["sigma_view_robust"]["fx"] == pytest.approx(res.std_views["fx"], rel=1e-12)
    assert cal["covariance"]["names"] == list(res.covariance_names)
    np.testing.assert_allclose(cal["covariance"]["matrix"], res.covariance, rtol=1e-12)
    assert cal["noise_sigma"] == pytest.approx(res.sigma)


def test_native_file_of_a_result_records_the_view_poses_exactly(tmp_path):
    """``camcal calibrate -o camera.yaml``: the file records each view's pose (R by rows, then
    t), the outliers and the dof, read back to the same bits; the text is camcal's own YAML
    writer's (PyYAML is not needed to write it) and the one PyYAML writes."""
    import importlib
    import warnings

    import yaml

    from camcal.synth import observe, random_poses

    truth = make_cam("opencv5")
    g = np.stack(np.meshgrid(np.arange(8), np.arange(6)), -1).reshape(-1, 2) * 0.03
    obj = np.c_[g, np.zeros(len(g))]
    uvs = observe(truth, obj, random_poses(truth, obj, 10, seed=2), 0.2, seed=3)
    uvs[3][7] += [5.0, -4.0]  # an outlier, so the file has one to record
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        res = camcal.calibrate([obj] * 10, uvs, (640, 480), fix=("skew", "k3"))
    assert res.outliers
    path = io.save_camera(res, tmp_path / "cam.yaml")
    cf = io.load_camera_file(path)
    poses = io.native.board_poses(cf)
    assert len(poses) == 10
    for p, q in zip(poses, res.cam_from_board, strict=True):
        assert (p is None) == (q is None)
        assert p is None or (np.array_equal(p.R, q.R) and np.array_equal(p.t, q.t))
    outliers = io.native.calibration_outliers(cf.calibration["outliers"], str(path), "o", "view")
    assert outliers == [(o.view, o.index, o.reason) for o in res.outliers]
    assert cf.calibration["dof"] == res.dof
    common = importlib.import_module("camcal.io._common")
    mapping = io.native.to_mapping(io._as_camera_file(res, None, None, None, None))
    own = importlib.import_module("camcal.io._yaml_text").dump(
        mapping, common.yaml_float, (float, np.float64), (list, common.FlowList))
    assert own is not None
    assert own == yaml.dump(mapping, Dumper=common._dumper(), sort_keys=False, width=1 << 30,
                            allow_unicode=True, default_flow_style=False)
    # a file without them (a bare camera) is written as before: no calibration block
    text = io.dumps_camera(res.camera, "native")
    assert "calibration" not in text and "board_poses" not in text
    assert io.native.board_poses(io.native.loads(text, "x")) is None
