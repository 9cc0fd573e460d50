"""Every warning camcal emits points at the user's line (camcal._warn), whatever path led to it.

Each scenario below provokes one kind of warning from a public call made in this file; every
warning raised must then name this file and the line of that call, not a line inside camcal
(nor ``sys:1``). A static check keeps every warning on that one mechanism.
"""

from __future__ import annotations

import ast
import inspect
import pathlib
import warnings

import numpy as np
import pytest

import camcal
from camcal.errors import ModelErrorWarning
from camcal.synth import board_points, observe, random_poses, wide_angle_views

SIZE = (1280, 960)
OBJ = board_points()
CAM = camcal.Camera("opencv5", K=[[1000, 0, 645], [0, 1000, 480], [0, 0, 1]],
                    dist=[-0.2, 0.08, 0.001, -0.0005, -0.01], image_size=SIZE)
RATIONAL = camcal.Camera("opencv8", K=[[1000, 0, 645], [0, 1000, 480], [0, 0, 1]],
                         dist=[-0.28, 0.09, 1e-3, -5e-4, 0.0, 0.5, -0.2, 0.1], image_size=SIZE)


def _scene(cam=CAM, n=12, seed=3, **kw):
    poses = random_poses(cam, OBJ, n, seed=seed, **kw)
    return [OBJ] * n, observe(cam, OBJ, poses, 0.3, seed=seed + 100)


def _line() -> int:
    """The line number of the caller's next line (where the public call is)."""
    return inspect.currentframe().f_back.f_lineno + 1


def dropped_view():
    objs, uvs = _scene()
    objs, uvs = list(objs), list(uvs)
    objs[3], uvs[3] = objs[3][:3], uvs[3][:3]
    line = _line()
    camcal.calibrate(objs, uvs, SIZE)
    return line, "view 3 dropped"


def closed_form_and_undetermined():
    objs, uvs = _scene(n=8, tilt_deg=(0.0, 0.0), roll_deg=20)
    line = _line()
    camcal.calibrate(objs, uvs, SIZE)
    return line, "closed form could not determine"


def lean_model():
    objs, uvs = _scene(RATIONAL, n=20, fill=(0.6, 0.95))
    line = _line()
    camcal.calibrate(objs, uvs, SIZE, model="pinhole", fix=())
    return line, "lens model is too lean"


def profile_notes():
    poses = random_poses(RATIONAL, OBJ, 25, seed=36, tilt_deg=(0, 45), fill=(0.5, 0.9))
    uvs = observe(RATIONAL, OBJ, poses, 0.3, seed=7016)
    line = _line()
    camcal.calibrate([OBJ] * 25, uvs, SIZE, model="opencv8", profile=True)
    return line, "profile-likelihood"


def halves_disagree():
    objs, uvs = _scene(RATIONAL, n=20, fill=(0.6, 0.95))
    line = _line()
    camcal.calibrate(objs, uvs, SIZE, model="opencv4", cross_validate=True)
    return line, "two halves"


def not_invertible():
    cam = camcal.Camera("fisheye", K=[[330, 0, 640], [0, 330, 480], [0, 0, 1]],
                        dist=[0.02, -0.01, 0.004, -0.001], image_size=SIZE)
    objs, uvs = wide_angle_views(cam, 190.0, n_views=14, seed=1)
    line = _line()
    camcal.calibrate(objs, uvs, SIZE, model="opencv5", reject=False)
    return line, None


def rig_of_two():
    poses = random_poses(CAM, OBJ, 10, seed=5, fill=(0.3, 0.45), margin_px=150.0)
    right = camcal.Pose.from_rvec([0.0, 0.02, 0.0], [-0.05, 0.0, 0.0])
    left_uv = observe(CAM, OBJ, poses, 0.3, seed=1)
    right_uv = observe(CAM, OBJ, [right @ p for p in poses], 0.3, seed=2)
    left_uv[2] = left_uv[2][:3]
    views = {"left": [(OBJ if k != 2 else OBJ[:3], u) for k, u in enumerate(left_uv)],
             "right": [(OBJ, u) for u in right_uv]}
    line = _line()
    camcal.calibrate_rig(views, SIZE)
    return line, "dropped"


SCENARIOS = [dropped_view, closed_form_and_undetermined, lean_model, profile_notes,
             halves_disagree, not_invertible, rig_of_two]


@pytest.mark.parametrize("scenario", SCENARIOS, ids=lambda f: f.__name__)
def test_every_warning_points_at_the_callers_line(scenario):
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        line, expected = scenario()
    ours = [w for w in caught if issubclass(w.category, (UserWarning, ModelErrorWarning))
            and not str(w.filename).endswith(("numpy", "scipy"))]
    assert ours, f"{scenario.__name__} raised no warning"
    for w in ours:
        assert w.filename == __file__, (str(w.message)[:80], w.filename, w.lineno)
        assert w.lineno == line, (str(w.message)[:80], w.lineno, line)
    if expected is not None:
        assert any(expected in str(w.message) for w in ours), [str(w.message) for w in ours]


def test_model_error_warnings_have_their_category():
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        lean_model()
    assert any(w.category is ModelErrorWarning for w in caught)


def test_warnings_are_recorded_in_the_result():
    objs, uvs = _scene(RATIONAL, n=20, fill=(0.6, 0.95))
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        res = camcal.calibrate(objs, uvs, SIZE, model="pinhole", fix=())
    issued = [str(w.message) for w in caught]
    assert issued and all(m in res.warnings for m in issued)
    assert res.model_error and all(m in issued for m in res.model_error)


def _calls_to_warn(path: pathlib.Path) -> list[int]:
    tree = ast.parse(path.read_text())
    out = []
    for node in ast.walk(tree):
        if isinstance(node, ast.Call) and isinstance(node.func, ast.Attribute) \
                and node.func.attr == "warn" and isinstance(node.func.value, ast.Name) \
                and node.func.value.id == "warnings":
            out.append(node.lineno)
    return out


def test_every_warning_goes_through_the_one_mechanism():
    root = pathlib.Path(camcal.__file__).parent
    offenders = {str(p.relative_to(root)): lines for p in root.rglob("*.py")
                 if p.name != "_warn.py" and (lines := _calls_to_warn(p))}
    assert not offenders, f"warnings.warn outside camcal/_warn.py: {offenders}"


def test_the_mechanism_counts_frames_out_of_the_package():
    from camcal import _warn

    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        _warn.warn("direct")
    assert caught[0].filename == __file__
    assert np.isfinite(caught[0].lineno)
