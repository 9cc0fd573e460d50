"""Every file reader, fuzzed (issue 13, item 4): truncated files, wrong types, huge or NaN
numbers, deep nesting, wrong versions. A reader either returns a camera (rig, detections) or
raises a camcal error whose message names the file - and, for a damaged field, the field -
never another exception. Cases are drawn by hypothesis from real files of every format."""

from __future__ import annotations

import json
import math
import re
from pathlib import Path

import numpy as np
import pytest
import yaml
from hypothesis import HealthCheck, assume, given, settings
from hypothesis import strategies as st

import camcal
from camcal import io
from camcal.errors import CalibrationError
from camcal.io import rig as rig_io

SETTINGS = settings(max_examples=120, deadline=None, derandomize=True,
                    suppress_health_check=[HealthCheck.function_scoped_fixture,
                                           HealthCheck.too_slow])
#: The message of the readers' last-resort guard: a fuzz case must be caught before it.
NET = "malformed content ("

CAM5 = camcal.Camera("opencv5", K=[[812.5, 0, 321.25], [0, 798.75, 243.5], [0, 0, 1]],
                     dist=[-0.21, 0.043, 0.0012, -0.0007, 0.0], image_size=(640, 480))
FISHEYE = camcal.Camera("fisheye", K=[[300.0, 0, 320], [0, 301.0, 240], [0, 0, 1]],
                        dist=[0.03, -0.006, 0.0008, -0.0001], image_size=(640, 480))


def _files(tmp: Path) -> dict[str, Path]:
    cf = io.CameraFile(CAM5, std={"fx": 0.4, "k1": 0.002}, rms=0.21, n_views=13,
                       target="chessboard:9x6:0.03")
    out = {
        "native": io.save_camera(cf, tmp / "native.yaml"),
        "json": io.save_camera(cf, tmp / "native.json"),
        "opencv": io.save_camera(cf, tmp / "opencv.yaml", "opencv"),
        "opencv_fisheye": io.save_camera(FISHEYE, tmp / "fe_opencv.yaml", "opencv"),
        "ros": io.save_camera(cf, tmp / "camera_info.yaml"),
        "kalibr": io.save_camera(cf, tmp / "camchain.yaml"),
        "colmap": io.save_camera(cf, tmp / "cameras.txt"),
    }
    return out


@pytest.fixture(scope="module")
def files(tmp_path_factory):
    return _files(tmp_path_factory.mktemp("fuzz_sources"))


def _check(path: Path, load, field: str | None = None):
    """``load(path)`` returns or raises a camcal error naming ``path`` (and ``field``)."""
    try:
        load(path)
    except CalibrationError as exc:
        msg = str(exc)
        assert str(path) in msg or path.name in msg, msg
        assert NET not in msg, msg  # caught by a specific check, not the last-resort guard
        if field is not None:
            assert field in msg, (field, msg)
        return exc
    return None


# --- values to put where a field was ----------------------------------------------------------
def _nested(depth: int):
    v = 1.0
    for _ in range(depth):
        v = [v]
    return v


JUNK = st.one_of(
    st.none(),
    st.booleans(),
    st.integers(min_value=-(10**30), max_value=10**30),
    st.just(10**400),
    st.floats(allow_nan=True, allow_infinity=True),
    st.just(float("nan")),
    st.just(1e308),
    st.text(max_size=12),
    st.lists(st.floats(allow_nan=True), max_size=20),
    st.lists(st.text(max_size=3), max_size=5),
    st.dictionaries(st.text(max_size=5), st.integers(), max_size=3),
    st.integers(min_value=20, max_value=200).map(_nested),
)


def _paths(d, prefix=()):
    """Every key path of a nested mapping/list."""
    if isinstance(d, dict):
        for k, v in d.items():
            yield (*prefix, k)
            yield from _paths(v, (*prefix, k))
    elif isinstance(d, list):
        for i, v in enumerate(d):
            yield (*prefix, i)
            yield from _paths(v, (*prefix, i))


def _set(d, path, value):
    for k in path[:-1]:
        d = d[k]
    d[path[-1]] = value


def _delete(d, path):
    for k in path[:-1]:
        d = d[k]
    del d[path[-1]]


def _field_names(path) -> list[str]:
    """Names a message may use for the field at ``path`` (its keys, innermost first)."""
    names = [str(k) for k in reversed(path) if isinstance(k, str)]
    return names or ["file"]


def _mutated_mapping(data, draw, source_keys):
    d = json.loads(json.dumps(data))  # a deep copy of plain types
    paths = list(_paths(d))
    path = draw(st.sampled_from(paths))
    action = draw(st.sampled_from(["junk", "junk", "delete"]))
    if action == "delete":
        _delete(d, path)
    else:
        _set(d, path, draw(JUNK))
    return d, path, action


# --- YAML formats: mutate the parsed tree, write it back with PyYAML -------------------------
YAML_FORMATS = ["native", "opencv", "opencv_fisheye", "ros", "kalibr"]


def _yaml_tree(path: Path) -> dict:
    text = path.read_text()
    if text.startswith("%YAML:"):
        text = text.split("\n", 1)[1]
    return yaml.safe_load(text.replace("!!opencv-matrix", ""))


@pytest.mark.parametrize("fmt", YAML_FORMATS)
@SETTINGS
@given(data=st.data())
def test_yaml_readers_on_damaged_fields(files, tmp_path, fmt, data):
    src = files[fmt]
    tree = _yaml_tree(src)
    d, path, action = _mutated_mapping(tree, data.draw, None)
    head = "%YAML:1.0\n---\n" if src.read_text().startswith("%YAML:") else ""
    bad = tmp_path / f"bad_{fmt}.yaml"
    try:
        text = head + yaml.safe_dump(d, sort_keys=False)
    except (yaml.YAMLError, RecursionError, OverflowError):
        assume(False)
    bad.write_text(text)
    exc = _check(bad, io.load_camera_file)
    if exc is not None and action == "junk" and "not a camera file in any known" not in str(exc):
        msg = str(exc)
        assert any(n in msg for n in _field_names(path)) or "image size" in msg, (path, msg)


def _damaged_json(good, tmp_path, data, reader):
    """``reader`` on a JSON file ``good`` with one field damaged: ``(exception or None, the
    damaged field's path, the kind of damage)``."""
    d, path, action = _mutated_mapping(json.loads(good.read_text()), data.draw, None)
    bad = tmp_path / "bad.json"
    try:
        bad.write_text(json.dumps(d))
    except (ValueError, RecursionError):
        assume(False)
    return _check(bad, reader), path, action


@pytest.mark.parametrize("fmt", ["json"])
@SETTINGS
@given(data=st.data())
def test_json_reader_on_damaged_fields(files, tmp_path, fmt, data):
    exc, path, action = _damaged_json(files[fmt], tmp_path, data, io.load_camera_file)
    if exc is not None and action == "junk":
        msg = str(exc)
        assert any(n in msg for n in _field_names(path)) or "image size" in msg, (path, msg)


# --- raw text: truncation, insertions, binary garbage -----------------------------------------
ALL_FORMATS = [*YAML_FORMATS, "json", "colmap"]


@pytest.mark.parametrize("fmt", ALL_FORMATS)
@SETTINGS
@given(data=st.data())
def test_readers_on_truncated_and_garbled_text(files, tmp_path, fmt, data):
    text = files[fmt].read_text()
    kind = data.draw(st.sampled_from(["truncate", "insert", "replace"]))
    i = data.draw(st.integers(0, len(text)))
    if kind == "truncate":
        text = text[:i]
    else:
        piece = data.draw(st.sampled_from(
            ["nan", ".inf", "1e999", "-", ":", "{", "[", "]", "'", '"', "#", "!!python/object",
             "\t", "&a", "*a", "? ", "\x00", "1" * 5000, "[" * 100, "NaN", "true", "~"]))
        j = i if kind == "insert" else min(len(text), i + data.draw(st.integers(1, 12)))
        text = text[:i] + piece + text[j:]
    bad = tmp_path / ("cameras.txt" if fmt == "colmap" else f"bad_{fmt}.yaml")
    bad.write_text(text)
    _check(bad, io.load_camera_file)


def test_deep_nesting_and_aliases(tmp_path):
    for text in ["[" * 5000 + "]" * 5000, "a: " + "[" * 3000 + "1" + "]" * 3000,
                 '{"a": ' * 5000 + "1" + "}" * 5000,
                 "a: &x [1, 2]\nb: [*x, *x, *x]\nformat_version: 1\n",
                 "format_version: 1\nmodel: " + "[" * 200 + "]" * 200 + "\n"]:
        p = tmp_path / "deep.yaml"
        p.write_text(text)
        exc = _check(p, io.load_camera_file)
        assert exc is not None


@pytest.mark.parametrize("version", [0, -1, 2, 99, 1.5, "1", True, None, [1], 10**400])
def test_wrong_versions(files, tmp_path, version):
    tree = _yaml_tree(files["native"])
    tree["format_version"] = version
    p = tmp_path / "v.yaml"
    p.write_text(yaml.safe_dump(tree, sort_keys=False))
    exc = _check(p, io.load_camera_file, "format_version")
    assert exc is not None


def test_unsafe_yaml_tags_are_refused(tmp_path):
    p = tmp_path / "evil.yaml"
    p.write_text("format_version: !!python/object/apply:os.system ['echo hacked']\n")
    exc = _check(p, io.load_camera_file)
    assert exc is not None and "not valid YAML" in str(exc)


# --- COLMAP: damaged tokens ------------------------------------------------------------------
@SETTINGS
@given(data=st.data())
def test_colmap_reader_on_damaged_tokens(files, tmp_path, data):
    lines = files["colmap"].read_text().splitlines()
    k = next(i for i, ln in enumerate(lines) if ln and not ln.startswith("#"))
    tokens = lines[k].split()
    j = data.draw(st.integers(0, len(tokens) - 1))
    tokens[j] = data.draw(st.sampled_from(["nan", "inf", "-1", "0", "1e999", "x", "OPENCV",
                                           "WEIRD", "3.5", "99999999999", "", "-0"]))
    if data.draw(st.booleans()):
        tokens = tokens[: data.draw(st.integers(0, len(tokens)))]
    lines[k] = " ".join(tokens)
    p = tmp_path / "cameras.txt"
    p.write_text("\n".join(lines) + "\n")
    _check(p, io.load_camera_file)


# --- rig files ---------------------------------------------------------------------------------
def _rig():
    right = CAM5.with_params(np.r_[830.0, 829.0, 318.0, 236.0, 0.0, -0.2, 0.05, 0.0, 0.0, 0.0])
    pose = camcal.Pose.from_rvec([0.01, -0.02, 0.003], [-0.1, 0.001, 0.002])
    return camcal.Rig({"left": CAM5, "right": right},
                      {"left": camcal.Pose.identity(), "right": pose})


@pytest.fixture(scope="module")
def rig_files(tmp_path_factory):
    tmp = tmp_path_factory.mktemp("fuzz_rigs")
    rig = _rig()
    std = {"left": {"fx": 0.3}, "right": {"fx": 0.4, "rx": 0.01, "tx": 0.0002}}
    return {
        "native": rig_io.save_rig(rig, tmp / "rig.yaml", std=std)[0],
        "opencv": rig_io.save_rig(rig, tmp / "stereo.yml", "opencv")[0],
        "kalibr": rig_io.save_rig(rig, tmp / "camchain.yaml")[0],
    }


@pytest.mark.parametrize("fmt", ["native", "opencv", "kalibr"])
@SETTINGS
@given(data=st.data())
def test_rig_readers_on_damaged_fields(rig_files, tmp_path, fmt, data):
    src = rig_files[fmt]
    tree = _yaml_tree(src)
    d, path, action = _mutated_mapping(tree, data.draw, None)
    head = "%YAML:1.0\n---\n" if src.read_text().startswith("%YAML:") else ""
    bad = tmp_path / f"bad_{fmt}.yaml"
    try:
        bad.write_text(head + yaml.safe_dump(d, sort_keys=False))
    except (yaml.YAMLError, RecursionError, OverflowError):
        assume(False)
    _check(bad, rig_io.load_rig_file)


@pytest.mark.parametrize("fmt", ["native", "opencv", "kalibr"])
@SETTINGS
@given(data=st.data())
def test_rig_readers_on_truncated_text(rig_files, tmp_path, fmt, data):
    text = rig_files[fmt].read_text()
    text = text[: data.draw(st.integers(0, len(text)))]
    bad = tmp_path / f"cut_{fmt}.yaml"
    bad.write_text(text)
    _check(bad, rig_io.load_rig_file)


# --- the corners file --------------------------------------------------------------------------
@pytest.fixture(scope="module")
def corners_file(tmp_path_factory):
    from camcal.synth import observe, random_poses
    from camcal.targets import parse

    target = parse("chessboard:5x4:0.03")
    ids = np.arange(target.n_points)
    obj = target.points(ids)
    poses = random_poses(CAM5, obj, 2, seed=1)
    uvs = observe(CAM5, obj, poses, 0.1, seed=2)
    dets = [camcal.Detection(f"img{i}.png", (640, 480), ids=ids, pixels=uv, object_points=obj,
                             ok=True, target=target.spec, sharpness=0.3)
            for i, uv in enumerate(uvs)]
    p = tmp_path_factory.mktemp("fuzz_corners") / "corners.json"
    camcal.save_corners(dets, p)
    return p


@SETTINGS
@given(data=st.data())
def test_corners_reader_on_damaged_fields(corners_file, tmp_path, data):
    exc, path, action = _damaged_json(corners_file, tmp_path, data, camcal.load_corners)
    if exc is not None and action == "junk":
        msg = str(exc)
        assert any(n in msg for n in _field_names(path)) or "format" in msg, (path, msg)


@SETTINGS
@given(data=st.data())
def test_corners_reader_on_truncated_text(corners_file, tmp_path, data):
    text = corners_file.read_text()
    bad = tmp_path / "cut.json"
    bad.write_text(text[: data.draw(st.integers(0, len(text)))])
    _check(bad, camcal.load_corners)


# --- what a successful read gives ------------------------------------------------------------
@pytest.mark.parametrize("fmt", ALL_FORMATS)
def test_undamaged_files_read_back(files, fmt):
    cam = io.load_camera(files[fmt])
    assert np.all(np.isfinite(cam.params)) and cam.image_size == (640, 480)
    assert all(math.isfinite(v) for v in cam.project(np.array([[0.1, 0.05, 1.0]])).ravel())


_TEXT = st.text(st.characters(blacklist_categories=("Cs",)), max_size=30)
_LEAF = st.one_of(_TEXT, st.integers(-10**12, 10**12), st.booleans(), st.none(),
                  st.floats(allow_nan=False, allow_infinity=False))
_DOC = st.recursive(
    _LEAF,
    lambda inner: st.one_of(st.lists(inner, max_size=4),
                            st.dictionaries(_TEXT, inner, max_size=4)),
    max_leaves=20,
)


@settings(max_examples=300, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(st.dictionaries(_TEXT, _DOC, min_size=1, max_size=5))
def test_the_yaml_writer_reads_back_any_mapping(doc):
    """camcal's YAML writer (LibYAML's emitter where PyYAML has one): any mapping (keys and
    strings with ':', '#', quotes, unicode, empty; nesting) reads back unchanged."""
    import importlib

    common = importlib.import_module("camcal.io._common")
    assert yaml.safe_load(common.dump_yaml(doc)) == doc


def test_the_yaml_writer_writes_camera_files_as_pure_python_pyyaml_does(monkeypatch):
    """The YAML camera files camcal writes (through camcal.io._yaml_text, else LibYAML's
    emitter) are the text PyYAML's own pure-Python emitter writes with the same
    representers: files written before either was used are written alike."""
    import importlib

    common = importlib.import_module("camcal.io._common")
    yaml_text = importlib.import_module("camcal.io._yaml_text")
    if yaml.__with_libyaml__:
        assert issubclass(common._dumper(), yaml.CSafeDumper)

    class PurePython(yaml.SafeDumper):
        pass

    for kind, rep in common._dumper().yaml_representers.items():
        PurePython.add_representer(kind, rep)

    def undated(text):  # the native file's date may fall in the next second
        return re.sub(r"(?m)^date: .*$", "", text)

    cf = io.CameraFile(CAM5, std={"fx": 0.4, "k1": 0.002}, rms=0.21, n_views=13,
                       target="chessboard:9x6:0.03")
    cases = [(cf, fmt) for fmt in ("native", "opencv", "ros", "kalibr")]
    cases += [(FISHEYE, fmt) for fmt in ("native", "opencv")]
    fast = [io.dumps_camera(*case) for case in cases]
    with monkeypatch.context() as m:
        m.setattr(yaml_text, "dump", lambda *args: None)  # every file through PyYAML ...
        m.setattr(common, "_dumper", lambda: PurePython)  # ... and its Python emitter
        for case, text in zip(cases, fast, strict=True):
            assert undated(text) == undated(io.dumps_camera(*case)), case[1]


_WORDY = st.one_of(
    st.sampled_from(["yes", "No", "TRUE", "off", "null", "Null", "y", "n", "opencv5", "0.1.0",
                     "1.0", "1e5", "1.0e+5", ".inf", "0x1F", "1:20", "2026-12-15", "a:b", "a:",
                     "a: b", "#x", "a #b", "- a", "-a", "a,b", "[a]", "it's", " a", "a ", "",
                     "~", "=", "<<", "a\tb", "a\nb", "é", "\u2028", "\x85", "chessboard:9x6:0.03",
                     "k1", "left01.jpg", "/tmp/x.yaml", "C:\\x", "'q'", '"q"', "%", "@", "`"]),
    st.text(st.sampled_from("ab019:._-/+# ,'\"[]{}é\t\n?!&*|>%@`~="), max_size=8),
    _TEXT,
)
_YDOC = st.recursive(
    st.one_of(_WORDY, st.integers(-10**20, 10**20), st.booleans(), st.none(),
              st.floats(allow_nan=False, allow_infinity=False)),
    lambda inner: st.one_of(st.lists(inner, max_size=4),
                            st.dictionaries(_WORDY, inner, max_size=4)),
    max_leaves=16,
)


@settings(max_examples=1500, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(st.dictionaries(_WORDY, _YDOC, max_size=5))
def test_the_yaml_text_without_pyyaml_is_pyyamls_text(doc):
    """camcal.io._yaml_text writes the mappings it accepts exactly as PyYAML does with
    camcal's representers (and declines the rest, which PyYAML then writes)."""
    import importlib

    common = importlib.import_module("camcal.io._common")
    text = importlib.import_module("camcal.io._yaml_text").dump(
        doc, common.yaml_float, (float, np.float64), (list, common.FlowList))
    if text is None:
        return
    pure = yaml.dump(doc, Dumper=common._dumper(), sort_keys=False, width=1 << 30,
                     allow_unicode=True, default_flow_style=False)
    assert text == pure
    assert yaml.safe_load(text) == doc


def test_camera_files_are_written_without_pyyaml(files, tmp_path):
    """The usual camera and rig files take the path without PyYAML: a command writing one
    does not import it."""
    import subprocess
    import sys

    code = (
        "import sys, camcal\n"
        "from camcal import io\n"
        f"cam = io.load_camera({str(files['json'])!r})\n"
        f"io.save_camera(cam, {str(tmp_path / 'a.yaml')!r})\n"
        f"io.save_camera(cam, {str(tmp_path / 'camera_info.yaml')!r})\n"
        "print('yaml' in sys.modules)\n"
    )
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                         check=True).stdout
    assert out.strip() == "False"


# --- mrcal, Basalt, MATLAB (issue 24): the same fuzzing -------------------------------------
DS = camcal.Camera("ds", params=[190.0, 189.0, 321.3, 238.7, 0.0, 0.2, 0.55],
                   image_size=(640, 480))
NEW_FORMATS = ["mrcal", "basalt", "basalt_rig", "matlab"]


@pytest.fixture(scope="module")
def new_files(tmp_path_factory):
    tmp = tmp_path_factory.mktemp("fuzz_new")
    region = ((12.0, 10.0), (620.0, 11.5), (628.0, 470.0), (9.0, 466.0))
    rig = camcal.Rig({"a": DS, "b": DS.with_params(DS.params + np.r_[0.5, 0.5, 1, 1, 0, 0.01, 0])},
                     {"a": camcal.Pose.identity(),
                      "b": camcal.Pose.from_rvec([0.01, 0.2, -0.03], [-0.1, 0.002, 0.01])})
    return {
        "mrcal": io.save_camera(io.CameraFile(CAM5, valid_region=region),
                                tmp / "cam.cameramodel"),
        "basalt": io.save_camera(DS, tmp / "calib_basalt.json"),
        "basalt_rig": rig_io.save_rig(rig, tmp / "calibration.json")[0],
        "matlab": io.save_camera(CAM5.with_params([*CAM5.params[:4], 0.3, *CAM5.params[5:]]),
                                 tmp / "cam_matlab.json"),
    }


@pytest.mark.parametrize("fmt", ["basalt", "basalt_rig", "matlab"])
@SETTINGS
@given(data=st.data())
def test_basalt_and_matlab_readers_on_damaged_fields(new_files, tmp_path, fmt, data):
    exc, path, action = _damaged_json(new_files[fmt], tmp_path, data, io.load_camera_file)
    if exc is not None and action == "junk":
        msg = str(exc)
        assert any(n in msg for n in _field_names(path)) or "image size" in msg or \
            "one entry per camera" in msg, (path, msg)


@SETTINGS
@given(data=st.data())
def test_basalt_rig_reader_on_damaged_fields(new_files, tmp_path, data):
    _damaged_json(new_files["basalt_rig"], tmp_path, data, rig_io.load_rig_file)


@SETTINGS
@given(data=st.data())
def test_mrcal_reader_on_damaged_fields(new_files, tmp_path, data):
    from camcal.io import mrcal

    src = new_files["mrcal"]
    tree = mrcal.parse(src.read_text(), str(src))
    d, path, action = _mutated_mapping(json.loads(json.dumps(tree)), data.draw, None)
    bad = tmp_path / "bad.cameramodel"
    try:
        bad.write_text(repr(d))  # a Python literal again (NaN and inf are not: refused)
    except (ValueError, RecursionError):
        assume(False)
    exc = _check(bad, io.load_camera_file)
    if exc is not None and action == "junk":
        msg = str(exc)
        assert any(n in msg for n in _field_names(path)) or "image size" in msg or \
            "not a valid mrcal" in msg, (path, msg)
    _check(bad, rig_io.load_rig_file)


@pytest.mark.parametrize("fmt", NEW_FORMATS)
@SETTINGS
@given(data=st.data())
def test_new_readers_on_truncated_and_garbled_text(new_files, tmp_path, fmt, data):
    text = new_files[fmt].read_text()
    kind = data.draw(st.sampled_from(["truncate", "insert", "replace"]))
    i = data.draw(st.integers(0, len(text)))
    if kind == "truncate":
        text = text[:i]
    else:
        piece = data.draw(st.sampled_from(
            ["nan", "NaN", "Infinity", "1e999", "-", ":", "{", "[", "]", "'", '"', "#", "\\",
             "__import__('os')", "b'x'", "{1, 2}", "1j", "None", "True", "\x00", "1" * 5000,
             "[" * 100, "(" * 300, "~"]))
        j = i if kind == "insert" else min(len(text), i + data.draw(st.integers(1, 12)))
        text = text[:i] + piece + text[j:]
    bad = tmp_path / new_files[fmt].name
    bad.write_text(text)
    _check(bad, io.load_camera_file)
    _check(bad, rig_io.load_rig_file)


@pytest.mark.parametrize("fmt", NEW_FORMATS)
def test_new_undamaged_files_read_back(new_files, fmt):
    cam = io.load_camera(new_files[fmt])
    assert np.all(np.isfinite(cam.params)) and cam.image_size == (640, 480)


def test_new_readers_exit_2_on_the_command_line(new_files, tmp_path, capsys):
    from camcal import cli

    for fmt, good in new_files.items():
        bad = tmp_path / good.name
        bad.write_text(good.read_text()[: len(good.read_text()) // 2])
        assert cli.main(["show", str(bad)]) == 2, fmt
        err = capsys.readouterr().err.strip()
        assert str(bad) in err and "\n" not in err and "Traceback" not in err, (fmt, err)
