"""Issue 13, hardening: outputs that never destroy anything, exit codes, library safety, options
that were accepted and ignored, and tests that can fail (each reproduces a reported problem)."""

from __future__ import annotations

import json
import os
import stat
import subprocess
import sys
import threading
from pathlib import Path

import numpy as np
import pytest

import camcal
from camcal import io, models
from camcal.errors import DegenerateError, FormatError, InputError
from camcal.io._atomic import atomic_write_text

CAM = camcal.Camera("opencv5", K=[[800.0, 0, 320], [0, 805.0, 240], [0, 0, 1]],
                    dist=[-0.2, 0.05, 0.001, -0.002, 0.01], image_size=(640, 480))


def _camcal(*args, **kw) -> subprocess.CompletedProcess:
    exe = Path(sys.executable).with_name("camcal")
    cmd = [str(exe)] if exe.exists() else [sys.executable, "-m", "camcal.cli"]
    kw.setdefault("stdout", subprocess.PIPE)
    return subprocess.run([*cmd, *map(str, args)], stderr=subprocess.PIPE, timeout=120, **kw)


def _umask() -> int:
    m = os.umask(0)
    os.umask(m)
    return m


# --- 1. write through symlinks, never replace a device or FIFO, "-" is standard output --------
def test_symlink_output_updates_the_target_and_stays_a_link(tmp_path):
    (tmp_path / "cfg").mkdir()
    target = tmp_path / "cfg" / "cam.yaml"
    target.write_text("old\n")
    link = tmp_path / "link.yaml"
    link.symlink_to(Path("cfg") / "cam.yaml")
    io.save_camera(CAM, link)
    assert link.is_symlink() and os.readlink(link) == str(Path("cfg") / "cam.yaml")
    assert io.load_camera(target) == CAM
    assert sorted(p.name for p in (tmp_path / "cfg").iterdir()) == ["cam.yaml"]  # no temporary


def test_dangling_symlink_creates_its_target(tmp_path):
    link = tmp_path / "link.yaml"
    link.symlink_to(tmp_path / "new.yaml")
    io.save_camera(CAM, link)
    assert link.is_symlink() and io.load_camera(tmp_path / "new.yaml") == CAM


def test_chain_of_symlinks_and_loop(tmp_path):
    (tmp_path / "real.yaml").write_text("x")
    (tmp_path / "b.yaml").symlink_to("real.yaml")
    (tmp_path / "a.yaml").symlink_to("b.yaml")
    io.save_camera(CAM, tmp_path / "a.yaml")
    assert (tmp_path / "a.yaml").is_symlink() and (tmp_path / "b.yaml").is_symlink()
    assert io.load_camera(tmp_path / "real.yaml") == CAM
    (tmp_path / "l1").symlink_to("l2")
    (tmp_path / "l2").symlink_to("l1")
    with pytest.raises(InputError, match="cannot write"):
        io.save_camera(CAM, tmp_path / "l1", "native")


def test_fifo_is_written_into_not_replaced(tmp_path):
    fifo = tmp_path / "pipe.yaml"
    os.mkfifo(fifo)
    got = {}

    def reader():
        with open(fifo, "rb") as f:
            got["data"] = f.read()

    t = threading.Thread(target=reader, daemon=True)  # never holds up the test run
    t.start()
    io.save_camera(CAM, fifo)
    t.join(10)
    assert stat.S_ISFIFO(os.lstat(fifo).st_mode)  # still the FIFO
    assert b"model: opencv5" in got["data"]
    assert sorted(p.name for p in tmp_path.iterdir()) == ["pipe.yaml"]


# These tests never touch the machine's /dev: a regression (the old writer, run as root)
# would replace /dev/null or the /dev/stdout link with a regular file. They use a device node
# and a link to /proc/self/fd/1 (what /dev/stdout is) in a temporary folder instead.
def test_character_device_is_written_into_not_replaced(tmp_path):
    dev = tmp_path / "null"
    try:
        os.mknod(dev, 0o666 | stat.S_IFCHR, os.makedev(1, 3))  # a second /dev/null
    except (PermissionError, OSError):
        pytest.skip("cannot create a device node here")
    before = os.lstat(dev)
    io.save_camera(CAM, dev, "native")
    after = os.lstat(dev)
    assert stat.S_ISCHR(after.st_mode) and after.st_ino == before.st_ino
    assert sorted(p.name for p in tmp_path.iterdir()) == ["null"]


def test_stdout_link_is_not_replaced_and_receives_the_file(tmp_path):
    # the reported case: convert ... -o /dev/stdout (run as root it replaced the symlink)
    src = io.save_camera(CAM, tmp_path / "cam.yaml")
    link = tmp_path / "stdout"
    link.symlink_to("/proc/self/fd/1")
    r = _camcal("convert", src, "--to", "opencv", "-o", link, cwd=tmp_path)
    assert r.returncode == 0, r.stderr
    assert link.is_symlink() and os.readlink(link) == "/proc/self/fd/1"
    assert b"camera_matrix" in r.stdout and b"%YAML:1.0" in r.stdout


def test_stdout_link_redirected_to_a_file_keeps_the_rest_of_the_output(tmp_path):
    src = io.save_camera(CAM, tmp_path / "cam.yaml")
    link = tmp_path / "stdout"
    link.symlink_to("/proc/self/fd/1")
    out = tmp_path / "out.txt"
    with open(out, "wb") as fh:
        r = _camcal("convert", src, "--to", "ros", "-o", link, stdout=fh, cwd=tmp_path)
    assert r.returncode == 0, r.stderr
    text = out.read_text()
    assert "camera_matrix" in text and text.count("image_width") == 1
    assert link.is_symlink()


def test_dash_writes_standard_output(tmp_path):
    src = io.save_camera(CAM, tmp_path / "cam.yaml")
    r = _camcal("convert", src, "--to", "ros", "-o", "-", cwd=tmp_path)
    assert r.returncode == 0, r.stderr
    assert r.stdout.decode().startswith("image_width: 640") and not (tmp_path / "-").exists()
    assert b"wrote standard output" in r.stderr  # messages stay off the data
    r = _camcal("convert", src, "-o", "-", cwd=tmp_path)  # no format: native
    assert r.returncode == 0 and b"format_version: 1" in r.stdout


def test_read_only_file_is_not_replaced(tmp_path):
    p = tmp_path / "ro.yaml"
    p.write_text("keep\n")
    p.chmod(0o444)
    if os.access(p, os.W_OK):
        pytest.skip("running with privileges that write read-only files")
    with pytest.raises(InputError, match="read-only"):
        io.save_camera(CAM, p)
    assert p.read_text() == "keep\n"


def test_replacing_keeps_mode_and_new_files_honour_the_umask(tmp_path):
    p = tmp_path / "cam.yaml"
    io.save_camera(CAM, p)
    assert stat.S_IMODE(p.stat().st_mode) == 0o666 & ~_umask()
    p.chmod(0o640)
    io.save_camera(CAM, p)
    assert stat.S_IMODE(p.stat().st_mode) == 0o640
    old = os.umask(0o077)
    try:
        q = io.save_camera(CAM, tmp_path / "private.yaml")
    finally:
        os.umask(old)
    assert stat.S_IMODE(q.stat().st_mode) == 0o600


# --- 2. one atomic writer: the corners file too ---------------------------------------------
def _dets():
    from camcal.synth import observe, random_poses
    from camcal.targets import parse

    target = parse("chessboard:5x4:0.03")
    ids = np.arange(target.n_points)
    obj = target.points(ids)
    poses = random_poses(CAM, obj, 2, seed=1)
    uvs = observe(CAM, obj, poses, 0.1, seed=2)
    return [camcal.Detection(f"img{i}.png", (640, 480), ids=ids, pixels=uv,
                             object_points=obj, ok=True, target=target.spec)
            for i, uv in enumerate(uvs)]


def test_corners_file_uses_the_one_writer(tmp_path):
    dets = _dets()
    # a missing folder was a raw FileNotFoundError
    with pytest.raises(InputError, match="does not exist"):
        camcal.save_corners(dets, tmp_path / "no" / "corners.json")
    p = tmp_path / "corners.json"
    camcal.save_corners(dets, p)
    # the corners file was left at 0600 by mkstemp; camera files are 0644 (umask 022)
    assert stat.S_IMODE(p.stat().st_mode) == 0o666 & ~_umask()
    link = tmp_path / "link.json"
    link.symlink_to("corners.json")
    camcal.save_corners(dets[:1], link)
    assert link.is_symlink() and len(camcal.load_corners(p)) == 1


def test_atomic_writer_is_the_one_writer():
    import importlib

    src = Path(importlib.import_module("camcal.detection.corners_file").__file__).read_text()
    assert "mkstemp" not in src and "os.replace" not in src and "atomic_write_text" in src


# --- 3. ROS and Kalibr through PyYAML ------------------------------------------------------
@pytest.mark.parametrize("name", ["cam: left #1", "a'b\"c", "- x", "{weird}", "yes", "1.5"])
def test_camera_names_with_yaml_syntax_survive(tmp_path, name):
    text = io.ros.dumps(io.CameraFile(CAM), camera_name=name)
    import yaml

    assert yaml.safe_load(text)["camera_name"] == name
    topic = f"/{name}/image_raw"
    text = io.kalibr.dumps(io.CameraFile(CAM.with_params(np.r_[CAM.params[:9], 0.0])), topic)
    assert yaml.safe_load(text)["cam0"]["rostopic"] == topic


def test_no_yaml_written_by_hand():
    for mod in (io.ros, io.kalibr, io.opencv):
        src = Path(mod.__file__).read_text()
        assert 'f"{name}: ' not in src and "yaml_float(v) for v in" not in src, mod.__name__


def test_yaml_safe_load_only():
    root = Path(camcal.__file__).parent
    for p in root.rglob("*.py"):
        text = p.read_text()
        assert "yaml.load(" not in text and "yaml.Loader" not in text, p
        assert "yaml.unsafe_load" not in text and "full_load" not in text, p


# --- 5. COLMAP keeps the model and says it shifted the principal point -----------------------
def test_colmap_keeps_opencv5(tmp_path):
    cam5 = CAM
    p = io.save_camera(cam5, tmp_path / "cameras.txt")
    assert "FULL_OPENCV" in p.read_text()
    assert io.load_camera(p) == cam5  # was read back as opencv8
    cam5_k3_0 = CAM.with_params(np.r_[CAM.params[:9], 0.0])
    p = io.save_camera(cam5_k3_0, tmp_path / "cameras.txt")
    assert " OPENCV " in p.read_text()  # OPENCV where the model fits it
    assert io.load_camera(p) == cam5_k3_0
    # a file COLMAP wrote (no camcal comment): the smallest model holding the values
    line = [ln for ln in p.read_text().splitlines() if not ln.startswith("#")][0]
    bare = tmp_path / "bare" / "cameras.txt"
    bare.parent.mkdir()
    bare.write_text(line.replace(" OPENCV ", " FULL_OPENCV ") + " 0.01 0 0 0\n")
    back = io.load_camera(bare)
    assert back.model == "opencv5" and back["k3"] == 0.01
    bare.write_text(line + "\n")
    assert io.load_camera(bare).model == "opencv4"


def test_colmap_shift_note_for_the_command_line(tmp_path):
    notes = io.format_notes(CAM, "colmap")
    assert any("+0.5 px" in n and "320.5" in n and "240.5" in n for n in notes)
    p = io.save_camera(CAM, tmp_path / "cameras.txt")
    cf = io.load_camera_file(p)
    back = io.format_notes(cf, "native")
    assert any("-0.5 px" in n and "(320.5, 240.5) -> (320, 240)" in n for n in back)
    r = _camcal("convert", tmp_path / "cameras.txt", "-o", tmp_path / "cam.yaml")
    assert r.returncode == 0 and b"-0.5 px" in r.stdout
    r = _camcal("convert", tmp_path / "cam.yaml", "--to", "colmap", "-o", tmp_path / "c2.txt")
    assert r.returncode == 0 and b"+0.5 px" in r.stdout


# --- 6. an unknown or ambiguous name is an error; Kalibr keeps the result -------------------
@pytest.mark.parametrize("name", ["out.txt", "cam.xml", "camera", "ros_opencv.yaml",
                                  "camchain_ros.yaml"])
def test_names_that_do_not_tell_the_format(tmp_path, name):
    with pytest.raises(InputError) as e:
        io.save_camera(CAM, tmp_path / name)
    msg = str(e.value)
    assert all(f in msg for f in io.FORMATS) and name in msg
    assert not (tmp_path / name).exists()
    r = _camcal("convert", io.save_camera(CAM, tmp_path / "c.yaml"), "-o", tmp_path / name)
    assert r.returncode == 2 and b"colmap" in r.stderr


def test_kalibr_with_k3_writes_the_native_file_beside(tmp_path):
    class Result:  # a finished calibration
        camera = CAM
        std = {"fx": 0.3, "k3": 0.001}
        rms = 0.2
        per_view_rms = np.ones(9)

    path, fmt, msg = io.save_camera_or_native(Result(), tmp_path / "camchain.yaml", "kalibr")
    assert fmt == "native" and path == tmp_path / "camchain.native.yaml"
    assert not (tmp_path / "camchain.yaml").exists()
    cf = io.load_camera_file(path)
    assert cf.camera == CAM and cf.std == Result.std and cf.n_views == 9
    assert "k3 = 0.01" in msg and "camcal convert" in msg and "--fix k3" in msg
    assert str(path) in msg
    # and when the format holds it, it is written as asked, without a message
    ok = CAM.with_params(np.r_[CAM.params[:9], 0.0])
    path, fmt, msg = io.save_camera_or_native(ok, tmp_path / "camchain.yaml")
    assert (path, fmt, msg) == (tmp_path / "camchain.yaml", "kalibr", None)


# --- 9. a closed pipe ends quietly ----------------------------------------------------------
def test_closed_pipe_is_quiet(tmp_path):
    rig_file = tmp_path / "cam.yaml"
    io.save_camera(CAM, rig_file)
    exe = Path(sys.executable).with_name("camcal")
    cmd = [str(exe)] if exe.exists() else [sys.executable, "-m", "camcal.cli"]
    # print a long output into a pipe whose reader has gone
    p = subprocess.Popen([*cmd, "show", str(rig_file)], stdout=subprocess.PIPE,
                         stderr=subprocess.PIPE)
    p.stdout.close()
    _, err = p.communicate(timeout=120)
    assert p.returncode == 141, err
    assert err == b"", err


def test_closed_pipe_in_a_shell_pipeline(tmp_path):
    src = io.save_camera(CAM, tmp_path / "cam.yaml")
    exe = Path(sys.executable).with_name("camcal")
    if not exe.exists():
        pytest.skip("no camcal console script")
    r = subprocess.run(
        ["bash", "-o", "pipefail", "-c", f"'{exe}' show --json '{src}' | head -c 1 >/dev/null; "
         "echo status ${PIPESTATUS[0]}"], capture_output=True, timeout=120)
    assert b"Traceback" not in r.stderr and b"error" not in r.stderr
    assert r.stdout.split()[-1] in (b"0", b"141")  # 0 when it all fitted in the pipe first


# --- 10. hints in the command line ----------------------------------------------------------
def test_fov_with_alpha_is_an_error(tmp_path):
    from camcal import cli
    from camcal.undistort import undistort_maps

    with pytest.raises(InputError, match="alpha and fov"):
        undistort_maps(CAM, alpha=0.5, fov=90)
    src = io.save_camera(CAM, tmp_path / "cam.yaml")
    img = tmp_path / "img.png"
    import cv2

    cv2.imwrite(str(img), np.zeros((480, 640), np.uint8))
    assert cli.main(["undistort", str(src), str(img), "-o", str(tmp_path / "o"), "--alpha",
                     "0.5", "--fov", "90"]) == 2
    assert not (tmp_path / "o").exists()


def test_mixed_sizes_and_duplicate_names_name_the_files(tmp_path, capsys):
    from camcal import cli
    from camcal.cli._common import _views

    dets = _dets()
    odd = camcal.Detection("odd.png", (800, 600), ids=dets[0].ids, pixels=dets[0].pixels,
                           object_points=dets[0].object_points, ok=True, target=dets[0].target)
    with pytest.raises(InputError) as e:
        _views([*dets, odd])
    assert "odd.png" in str(e.value) and "img0.png" in str(e.value) and "800x600" in str(e.value)
    with pytest.raises(InputError) as e:
        _views([])
    assert "0 image" not in str(e.value)
    import cv2

    (tmp_path / "a").mkdir()
    (tmp_path / "b").mkdir()
    for d in ("a", "b"):
        cv2.imwrite(str(tmp_path / d / "x.png"), np.zeros((480, 640), np.uint8))
    src = io.save_camera(CAM, tmp_path / "cam.yaml")
    code = cli.main(["undistort", str(src), str(tmp_path / "a" / "x.png"),
                     str(tmp_path / "b" / "x.png"), "-o", str(tmp_path / "o")])
    err = capsys.readouterr().err
    assert code == 2 and str(tmp_path / "a" / "x.png") in err and str(tmp_path / "b") in err


def test_every_intrinsic_fixed_shows_fixed(capsys):
    from camcal.cli._common import _console, _param_table

    _console().print(_param_table(CAM, {}))
    out = capsys.readouterr().out
    assert out.count("fixed") == len(CAM.param_names)


def test_corners_with_a_disagreeing_target(tmp_path):
    from camcal.cli._common import _load_corners

    p = tmp_path / "corners.json"
    camcal.save_corners(_dets(), p)
    assert len(_load_corners(str(p), "chessboard:5x4:0.03")) == 2
    with pytest.raises(InputError, match="disagrees"):
        _load_corners(str(p), "chessboard:9x6:0.03")


# --- 13. Camera and Pose copy, then freeze, the caller's arrays ------------------------------
def test_camera_does_not_share_the_callers_params():
    p = CAM.params.copy()
    cam = camcal.Camera("opencv5", params=p, image_size=(640, 480))
    p[0] = 1.0
    assert cam["fx"] == 800.0
    assert p.flags.writeable  # the caller's array is not frozen either
    with pytest.raises(ValueError):
        cam.params[0] = 2.0


def test_pose_does_not_share_the_callers_arrays():
    R, t = np.eye(3), np.array([1.0, 2.0, 3.0])
    pose = camcal.Pose(R, t)
    t[0] = 99.0
    R[0, 0] = -1.0
    assert pose.t[0] == 1.0 and pose.R[0, 0] == 1.0
    with pytest.raises(ValueError):
        pose.t[1] = 0.0
    with pytest.raises(ValueError):
        pose.R[1, 1] = 0.0
    assert (pose @ pose).t.flags.writeable is False


# --- 14. guards --------------------------------------------------------------------------
@pytest.mark.parametrize("size", [(640.7, 480.2), (640, 480.5), (True, 480), ("640", 480),
                                  (640,), (640, 480, 3), (np.nan, 480)])
def test_camera_image_size_is_never_truncated(size):
    with pytest.raises(InputError, match="image_size"):
        camcal.Camera("pinhole", K=np.eye(3), image_size=size)


def test_camera_image_size_accepts_whole_numbers():
    for size in [(640, 480), (640.0, 480.0), (np.int64(640), np.float32(480))]:
        assert camcal.Camera("pinhole", K=np.eye(3), image_size=size).image_size == (640, 480)


def test_apply_intrinsics_keeps_fractions_of_integer_input():
    from camcal.camera import apply_intrinsics, remove_intrinsics

    core = np.array([800.5, 805.25, 320.5, 240.5, 0.0])
    m = np.array([[1, 0], [0, 1]])
    np.testing.assert_array_equal(apply_intrinsics(core, m), [[1121.0, 240.5], [320.5, 1045.75]])
    uv = np.array([[321, 241]])
    np.testing.assert_allclose(remove_intrinsics(core, uv), [[0.5 / 800.5, 0.5 / 805.25]])
    assert camcal.Camera("pinhole", K=np.eye(3)).unproject(np.array([[1, 0]])).dtype == float


@pytest.mark.parametrize("q", [[0, 0, 0, 0], [np.nan, 0, 0, 1], [0, 0, 0, 1e-320]])
def test_zero_quaternion(q):
    with pytest.raises(InputError):
        camcal.Pose.from_quaternion(q, np.zeros(3))
    with pytest.raises(InputError, match="quaternion"):
        camcal.so3.quaternion_to_matrix(np.array([[1.0, 0, 0, 0], q]))
    with pytest.raises(InputError, match="quaternion"):
        camcal.so3.quaternion_to_rotvec(np.array(q, dtype=float))


def test_zhang_with_a_board_origin_in_the_focal_plane():
    # H[2, 2] = t_z = 0: the board origin lies in the camera's focal plane, the board itself
    # (tilted, in front) is seen; Zhang's constraints do not need H[2, 2] and must still solve.
    K = np.array([[900.0, 0.0, 330.0], [0.0, 880.0, 250.0], [0.0, 0.0, 1.0]])
    Hs = []
    for rvec, t in [([0.4, 0.1, 0.0], [-0.1, -0.1, 1.0]), ([-0.3, 0.3, 0.1], [0.0, -0.1, 1.2]),
                    ([0.1, -0.4, 0.2], [-0.1, 0.0, 0.9]), ([1.2, 0.0, 0.0], [0.0, -0.2, 0.0])]:
        R = camcal.so3.rotvec_to_matrix(np.array(rvec))
        Hs.append(K @ np.column_stack([R[:, 0], R[:, 1], t]))
    assert Hs[-1][2, 2] == 0.0
    with np.errstate(all="raise"):
        K_est = camcal.zhang_intrinsics(Hs, zero_skew=True)
    np.testing.assert_allclose(K_est, K, rtol=1e-9, atol=1e-7)
    with pytest.raises(DegenerateError, match="focal plane"):
        camcal.zhang_intrinsics([Hs[-1]] * 3)


def _tsai_grid(coplanar: bool):
    g = np.stack(np.meshgrid(np.arange(6), np.arange(5)), -1).reshape(-1, 2) * 20.0 + 30
    z = np.zeros(len(g)) if coplanar else (np.arange(len(g)) % 3) * 15.0
    return np.column_stack([g, z])


@pytest.mark.parametrize("coplanar", [True, False])
def test_tsai_pixels_without_x_information_are_degenerate(coplanar):
    X = _tsai_grid(coplanar)
    uv = np.column_stack([np.full(len(X), 319.5), 100 + np.arange(len(X)) * 7.0])
    with np.errstate(all="raise"), pytest.raises(DegenerateError):
        camcal.tsai(X, uv, (640, 480), refine=False)


def test_singular_pose_block_names_the_view():
    from camcal.optimize import ReprojectionProblem, marginal_covariance, solve
    from camcal.synth import observe, random_poses

    cam = camcal.Camera("pinhole", K=[[900, 0, 330], [0, 880, 250], [0, 0, 1]],
                        image_size=(640, 480))
    g = np.stack(np.meshgrid(np.arange(8), np.arange(6)), -1).reshape(-1, 2) * 0.03
    obj = np.c_[g, np.zeros(len(g))]
    poses = random_poses(cam, obj, 4, seed=3)
    uvs = observe(cam, obj, poses, 0.2, seed=4)
    prob = ReprojectionProblem(cam.lens, cam.params, np.eye(5)[:, :4], np.tile(obj, (4, 1)),
                               np.concatenate(uvs), np.repeat(np.arange(4), len(obj)), 4)
    res = solve(prob, np.zeros(4), np.stack([p.R for p in poses]), np.stack([p.t for p in poses]))
    assert np.all(np.isfinite(marginal_covariance(prob, res).covariance))
    # every corner of view 2 rejected (IRLS weight 0): its pose block is zero
    res.weights = np.where(prob.view == 2, 0.0, res.weights)
    res.normal_equations = None
    with pytest.raises(DegenerateError, match="view 2 "):
        marginal_covariance(prob, res)


# --- 16. options accepted and ignored ------------------------------------------------------
def test_undistort_image_refuses_options_its_maps_would_ignore():
    from camcal.undistort import undistort_image, undistort_maps

    img = np.zeros((480, 640), np.uint8)
    maps = undistort_maps(CAM, alpha=0.0)
    out, new = undistort_image(img, CAM, maps=maps)
    assert new == maps.camera
    undistort_image(img, CAM, new_camera=maps.camera, maps=maps)  # the same camera: fine
    for kw in ({"alpha": 1.0}, {"fov": 90.0},
               {"new_camera": camcal.Camera("pinhole", K=np.diag([500.0, 500.0, 1.0]),
                                            image_size=(640, 480))}):
        with pytest.raises(InputError, match="maps already fix"):
            undistort_image(img, CAM, maps=maps, **kw)
    with pytest.raises(InputError, match="choose the output"):
        undistort_maps(CAM, new_camera=maps.camera, alpha=0.5)


def test_tsai_full_refinement_takes_no_unused_image_size():
    import importlib
    import inspect

    tsai_mod = importlib.import_module("camcal.linear.tsai")
    assert "image_size" not in inspect.signature(tsai_mod._full_refinement).parameters


# --- 17. start-up: the command line does not import the heavy libraries ---------------------
@pytest.mark.parametrize("parser, modules", [
    ("build_parser(None)", ("numpy", "yaml", "scipy", "cv2")),  # camcal --help
    ("build_parser()", ("yaml", "scipy", "cv2", "rich", "matplotlib")),  # every command's help
])
def test_help_imports_no_heavy_library(parser, modules):
    code = (
        f"import sys; from camcal import cli; cli.{parser}.format_help(); "
        f"print(sorted(m for m in {modules!r} if m in sys.modules))"
    )
    r = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=60)
    assert r.returncode == 0, r.stderr
    assert r.stdout.strip() == "[]"


def test_lazy_command_list_matches_the_commands_own_help():
    import argparse

    from camcal import cli

    def lines(parser):
        sub = next(a for a in parser._actions if isinstance(a, argparse._SubParsersAction))
        return {a.dest: a.help for a in sub._choices_actions}

    assert lines(cli.build_parser()) == lines(cli.build_parser(None)) == cli.COMMANDS


def test_lazy_package_keeps_the_public_names():
    import camcal.calibration.driver  # noqa: F401  (binds the subpackage on camcal)
    import camcal.comparison  # noqa: F401
    import camcal.detection.pipeline  # noqa: F401

    # no public function shares its name with a subpackage, so importing one binds nothing
    # over the function
    assert callable(camcal.calibrate) and camcal.calibrate.__name__ == "calibrate"
    assert callable(camcal.detect) and camcal.detect.__name__ == "detect"
    assert callable(camcal.compare) and camcal.compare.__name__ == "compare"
    assert type(camcal) is type(np)  # a plain module: no class swapped in
    assert set(camcal.__all__) <= set(dir(camcal))
    for name in camcal.__all__:
        assert getattr(camcal, name) is not None
    with pytest.raises(AttributeError):
        camcal.no_such_name  # noqa: B018


# --- 18. a wrong coefficient in fisheye's small-angle series --------------------------------
def _fisheye_m_longdouble(P, dist):
    """Kannala-Brandt in extended precision (an independent evaluation of the model)."""
    X, Y, Z = (np.longdouble(v) for v in P)
    k = [np.longdouble(v) for v in dist]
    rho = np.sqrt(X * X + Y * Y)
    th = np.arctan2(rho, Z)
    t2 = th * th
    thd = th * (1 + t2 * (k[0] + t2 * (k[1] + t2 * (k[2] + t2 * k[3]))))
    return np.array([thd * X / rho, thd * Y / rho])


def test_fisheye_jacobian_near_the_axis_to_1e9():
    """Below 0.01 rad off-axis the closed form of d m / d X cancels and a Taylor series is used;
    checked against central differences in extended precision (19 digits), where a wrong
    coefficient of the series shows as a relative error far above 1e-9."""
    if np.finfo(np.longdouble).eps > 1e-18:
        pytest.skip("no extended precision long double on this platform")
    lens = models.get("fisheye")
    dist = np.array([0.03, -0.006, 0.0008, -0.0001])
    rng = np.random.default_rng(5)
    for angle in (0.002, 0.005, 0.008, 0.0099, 0.00999):
        phi = rng.uniform(0, 2 * np.pi)
        Z = 1.7
        P = np.array([np.tan(angle) * Z * np.cos(phi), np.tan(angle) * Z * np.sin(phi), Z])
        _, _, J, _ = lens.project(P, dist, jacobian=True)
        h = np.longdouble(1e-5)
        ref = np.empty((2, 3))
        for j in range(3):
            e = np.zeros(3, dtype=np.longdouble)
            e[j] = h
            Pl = P.astype(np.longdouble)
            # fourth-order central difference: truncation ~ h^4
            ref[:, j] = (
                -_fisheye_m_longdouble(Pl + 2 * e, dist) + 8 * _fisheye_m_longdouble(Pl + e, dist)
                - 8 * _fisheye_m_longdouble(Pl - e, dist) + _fisheye_m_longdouble(Pl - 2 * e, dist)
            ) / (12 * h)
        scale = np.abs(ref).max()
        np.testing.assert_allclose(J, ref, rtol=0, atol=1e-9 * scale,
                                   err_msg=f"angle {angle} rad")
        # the off-diagonal terms are the series' own (X Y A): relative to themselves they
        # show each coefficient up to the t^4 one (a wrong -6/7 moves them by ~2e-9)
        # (the t^6 term changes them by < 1e-12, below what double precision resolves)
        for i, j in ((0, 1), (1, 0)):
            np.testing.assert_allclose(J[i, j], ref[i, j], rtol=5e-10, atol=0,
                                       err_msg=f"J[{i}, {j}] at {angle} rad")


# --- 19. required real data ---------------------------------------------------------------
def test_require_data_turns_skips_into_failures(tmp_path):
    tests = Path(__file__).parent
    (tmp_path / "conftest.py").write_text(
        "import importlib.util, sys\n"
        f"sys.path.insert(0, {str(tests)!r})\n"
        f"spec = importlib.util.spec_from_file_location('camcal_conftest', "
        f"{str(tests / 'conftest.py')!r})\n"
        "mod = importlib.util.module_from_spec(spec)\n"
        "spec.loader.exec_module(mod)\n"
        "pytest_runtest_makereport = mod.pytest_runtest_makereport\n"
    )
    (tmp_path / "test_needs_data.py").write_text(
        "import pytest\n"
        "from _shared_data import DATASETS, dataset\n"
        "def test_by_helper():\n"
        "    dataset('no_such_data_set_here')\n"
        "@pytest.mark.skipif(True, reason=f'{DATASETS / \"nothing\"} not present')\n"
        "def test_by_own_skipif():\n"
        "    pass\n"
        "@pytest.mark.skip(reason='unrelated')\n"
        "def test_other_skip():\n"
        "    pass\n"
    )
    base = [sys.executable, "-m", "pytest", "-q", "-p", "no:cacheprovider", str(tmp_path)]
    env = {k: v for k, v in os.environ.items() if k != "CAMCAL_REQUIRE_DATA"}
    r = subprocess.run(base, capture_output=True, text=True, env=env, timeout=120,
                       cwd=tmp_path)
    assert r.returncode == 0 and "3 skipped" in r.stdout, r.stdout
    r = subprocess.run(base, capture_output=True, text=True, timeout=120, cwd=tmp_path,
                       env={**env, "CAMCAL_REQUIRE_DATA": "1"})
    # the helper fails the test, the skipif fails its set-up (an error); the unrelated skip stays
    assert r.returncode == 1 and "1 failed" in r.stdout and "1 error" in r.stdout, r.stdout
    assert "1 skipped" in r.stdout and r.stdout.count("CAMCAL_REQUIRE_DATA=1 requires") >= 2


def test_ci_sets_require_data_and_installs_the_browser():
    text = (Path(__file__).resolve().parents[1] / ".ci" / "run").read_text()
    assert "CAMCAL_REQUIRE_DATA=1" in text and "shared/datasets" in text
    assert "command -v chromium" in text and "apt-get update" in text
    assert "chromium-driver" in text


# --- the writer itself --------------------------------------------------------------------
def test_writer_refuses_a_folder_and_a_missing_folder(tmp_path):
    with pytest.raises(InputError, match="folder"):
        atomic_write_text(tmp_path, "x")
    with pytest.raises(InputError, match="does not exist"):
        atomic_write_text(tmp_path / "a" / "b.txt", "x")
    link = tmp_path / "dangling.yaml"
    link.symlink_to(tmp_path / "nowhere" / "x.yaml")
    with pytest.raises(InputError, match="nowhere"):
        atomic_write_text(link, "x")
    assert sorted(p.name for p in tmp_path.iterdir()) == ["dangling.yaml"]


def test_failed_write_keeps_the_old_file(tmp_path, monkeypatch):
    p = tmp_path / "cam.yaml"
    p.write_text("old\n")

    def boom(*a):
        raise OSError(28, "No space left on device")

    monkeypatch.setattr(os, "fsync", boom)
    with pytest.raises(InputError, match="No space left"):
        atomic_write_text(p, "new\n")
    assert p.read_text() == "old\n" and sorted(x.name for x in tmp_path.iterdir()) == ["cam.yaml"]


def test_json_written_files_are_strict(tmp_path):
    cf = io.CameraFile(CAM, std={"fx": float("nan")}, rms=0.5)
    text = io.dumps_camera(cf, "json")
    json.loads(text)  # NaN dropped, valid JSON
    with pytest.raises(FormatError, match="non-finite"):
        io.dumps_camera(io.CameraFile(CAM, rms=float("inf")), "json")


@pytest.mark.parametrize("how", ["script", "module"])
def test_the_command_ends_with_its_exit_code_and_all_of_its_output(tmp_path, how, capsys,
                                                                    monkeypatch):
    """The command leaves without the interpreter's teardown (camcal.cli.entry): what it
    buffered must still arrive whole, its files be complete, its exit code be the one main()
    returned."""
    from camcal.cli import main

    exe = Path(sys.executable).with_name("camcal")
    cmd = [str(exe)] if how == "script" and exe.exists() else [sys.executable, "-m",
                                                               "camcal.cli"]
    # buffered output, as on a user's machine (a sandbox may set PYTHONUNBUFFERED)
    env = {k: v for k, v in os.environ.items() if k != "PYTHONUNBUFFERED"}
    env["COLUMNS"] = "100"
    monkeypatch.setenv("COLUMNS", "100")
    cam = tmp_path / "cam.yaml"
    camcal.save_camera(CAM, cam)
    for args in (["show", str(cam)], ["show", str(cam), "--json"],
                 ["convert", str(cam), "--to", "opencv", "-o", "-"]):
        assert main(args) == 0
        expected = capsys.readouterr().out
        assert len(expected) > 200
        full = subprocess.run([*cmd, *args], capture_output=True, text=True, timeout=120,
                              env=env)
        assert full.returncode == 0
        assert full.stdout == expected
    bad = subprocess.run([*cmd, "calibrate", "--corners", str(tmp_path / "missing.json")],
                         capture_output=True, text=True, timeout=120)
    assert bad.returncode == 2 and "does not exist" in bad.stderr
    out = tmp_path / "cam.json"
    conv = subprocess.run([*cmd, "convert", str(cam), "--to", "native", "-o", str(out)],
                          capture_output=True, text=True, timeout=120)
    assert conv.returncode == 0, conv.stderr
    assert camcal.load_camera(out).params.tolist() == CAM.params.tolist()
