"""Every public option over a matrix of scenes: nothing escapes but camcal's own errors and
warnings.

A numpy ``LinAlgError`` or ``RuntimeWarning``, a ``ValueError`` from deep inside, a NaN RMS:
each would be a defect (issue: ``cross_validate=True`` raised ``SVD did not converge`` on 7 of
20 captures of a lens that ``opencv5`` fits only roughly, which is exactly the data it is for).
"""

from __future__ import annotations

import warnings

import numpy as np
import pytest

import camcal
from camcal.errors import CalibrationError, ModelErrorWarning
from camcal.synth import board_points, observe, random_poses, wide_angle_views

SIZE = (640, 480)
OBJ = board_points(8, 6, 0.03)
K = [[520, 0, 321], [0, 518, 242], [0, 0, 1]]
CAMS = {
    "opencv5": camcal.Camera("opencv5", K=K, dist=[-0.25, 0.08, 1e-3, -5e-4, -0.01],
                             image_size=SIZE),
    "rational": camcal.Camera("opencv8", K=K, dist=[-0.28, 0.09, 1e-3, -5e-4, 0.0, 0.5, -0.2,
                                                    0.1], image_size=SIZE),
}


def _views(cam, n=12, seed=1, **kw):
    poses = random_poses(cam, OBJ, n, seed=seed, **kw)
    return [OBJ] * n, observe(cam, OBJ, poses, 0.3, seed=seed + 50)


def clean():
    return _views(CAMS["opencv5"])


def lean():
    return _views(CAMS["rational"], n=14, fill=(0.6, 0.95))


def outliers():
    objs, uvs = clean()
    rng = np.random.default_rng(7)
    for uv in uvs:
        hit = rng.random(uv.shape[0]) < 0.03
        uv[hit] += rng.uniform(-40, 40, (int(hit.sum()), 2))
        np.clip(uv, 0, [SIZE[0] - 1, SIZE[1] - 1], out=uv)
    return objs, uvs


def near_degenerate():
    return _views(CAMS["opencv5"], n=8, tilt_deg=(0.0, 3.0))


def few_views():
    return _views(CAMS["opencv5"], n=3)


def partial():
    """Boards partly outside the image: each view keeps only its corners inside."""
    cam = CAMS["opencv5"]
    poses = random_poses(cam, OBJ, 12, seed=4, min_visible=0.4, fill=(0.6, 0.9))
    objs, uvs = [], []
    for uv in observe(cam, OBJ, poses, 0.3, seed=9, allow_outside=True):
        inside = np.all(np.isfinite(uv), axis=1) & np.all(
            (uv >= 0) & (uv <= [SIZE[0] - 1, SIZE[1] - 1]), axis=1)
        objs.append(OBJ[inside])
        uvs.append(uv[inside])
    return objs, uvs


def fisheye190():
    cam = camcal.Camera("fisheye", K=[[160, 0, 320], [0, 160, 240], [0, 0, 1]],
                        dist=[0.02, -0.01, 0.004, -0.001], image_size=SIZE)
    return wide_angle_views(cam, 190.0, n_views=14, seed=2)


SCENES = [clean, lean, outliers, near_degenerate, few_views, partial, fisheye190]
OPTIONS = {
    "default": {},
    "cross_validate": {"cross_validate": True},
    "profile": {"profile": True, "fix": ("skew", "k3")},
    "auto": {"model": "auto"},
    "huber": {"robust": "huber"},
    "no_reject": {"reject": False},
    "fix": {"fix": ("skew", "principal_point", "tangential")},
    "fisheye": {"model": "fisheye", "cross_validate": True},
}


def _run(call):
    """``call()``'s result, or the camcal error it raised; fails on anything else, and on any
    warning that is not camcal's own."""
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        try:
            out = call()
        except CalibrationError as exc:  # InputError, DegenerateError, ... : a clear message
            out = exc
    foreign = [f"{w.category.__name__}: {w.message} ({w.filename}:{w.lineno})" for w in caught
               if not issubclass(w.category, (ModelErrorWarning, UserWarning))
               or issubclass(w.category, RuntimeWarning)]
    assert not foreign, foreign
    return out


def _check(res) -> None:
    if isinstance(res, CalibrationError):
        assert str(res)  # an error that says what is wrong
        return
    assert np.isfinite(res.rms) and res.rms >= 0
    assert all(np.isfinite(v) or np.isnan(v) for v in res.std.values())
    cv = getattr(res, "cross_validation", None)
    if cv is not None:
        assert cv["ratio"] > 0


@pytest.mark.parametrize("option", list(OPTIONS))
@pytest.mark.parametrize("scene", SCENES, ids=lambda f: f.__name__)
def test_single_camera(scene, option):
    objs, uvs = scene()
    _check(_run(lambda: camcal.calibrate(objs, uvs, SIZE, **OPTIONS[option])))


def _rig_views(scene):
    """The scene as the left camera of a stereo pair; the right camera 8 cm along x sees the
    same boards (where they project inside its image)."""
    objs, uvs = scene()
    cam = CAMS["opencv5"]
    right = camcal.Pose.from_rvec([0.0, 0.02, 0.0], [-0.08, 0.0, 0.0])
    left_views, right_views = [], []
    for X, uv in zip(objs, uvs, strict=True):
        left_views.append((X, uv))
        pose = _pose_of(cam, X, uv)
        if pose is None:
            right_views.append(None)
            continue
        ur = observe(cam, X, [right @ pose], 0.3, seed=len(right_views), allow_outside=True)[0]
        ok = np.all((ur >= 0) & (ur <= [SIZE[0] - 1, SIZE[1] - 1]), axis=1)
        right_views.append((X[ok], ur[ok]) if ok.sum() >= 8 else None)
    return {"left": left_views, "right": right_views}


def _pose_of(cam, X, uv):
    import cv2

    if len(X) < 6:
        return None
    ok, rv, t = cv2.solvePnP(X.astype(np.float64), uv.astype(np.float64), cam.K,
                             np.zeros(5))
    return camcal.Pose.from_rvec(rv.ravel(), t.ravel()) if ok else None


RIG_OPTIONS = {
    "default": {},
    "extras": {"cross_validate": True, "jackknife": True},
    "profile": {"profile": True, "fix": ("skew", "k3")},
    "auto": {"models": "auto"},
    "huber": {"robust": "huber", "reject": False},
}


@pytest.mark.parametrize("option", list(RIG_OPTIONS))
@pytest.mark.parametrize("scene", [clean, lean, outliers, few_views, partial],
                         ids=lambda f: f.__name__)
def test_rig(scene, option):
    views = _rig_views(scene)
    res = _run(lambda: camcal.calibrate_rig(views, SIZE, **RIG_OPTIONS[option]))
    if not isinstance(res, CalibrationError):
        assert np.isfinite(res.rms)
        assert set(res.std) == {"left", "right"}


# --- the scene of the report: cross-validation raised on 7 of its 20 seeds ------------------
ISSUE_SIZE = (1280, 960)
ISSUE_CAM = camcal.Camera("opencv8", K=[[1000, 0, 645], [0, 1002, 478], [0, 0, 1]],
                          dist=[-0.28, 0.09, 1e-3, -5e-4, 0.0, 0.5, -0.2, 0.1],
                          image_size=ISSUE_SIZE)
ISSUE_BOARD = board_points(10, 7, 0.03)


def _issue_views(seed: int):
    """25 views of a 10x7 board (30 mm): board centres drawn within +-0.6 and +-0.45 of the
    depth (so that views reach the image corners), tilted up to 45 degrees, 0.3 px noise; each
    view keeps its corners inside the image."""
    from camcal.geometry import so3

    rng = np.random.default_rng(seed)
    centre = ISSUE_BOARD.mean(axis=0)
    objs, uvs = [], []
    while len(objs) < 25:
        z = rng.uniform(0.45, 0.8)
        at = np.array([rng.uniform(-0.6, 0.6) * z, rng.uniform(-0.45, 0.45) * z, z])
        axis = np.array([*rng.normal(size=2), 0.0])
        R = so3.rotvec_to_matrix(np.radians(rng.uniform(0, 45)) * axis / np.linalg.norm(axis))
        R = R @ so3.rotvec_to_matrix(np.array([0, 0, rng.uniform(-0.5, 0.5)]))
        pose = camcal.Pose(R, at - R @ centre)
        uv = observe(ISSUE_CAM, ISSUE_BOARD, [pose], 0.3, seed=seed * 1000 + len(objs),
                     allow_outside=True)[0]
        inside = np.all(np.isfinite(uv), axis=1) & np.all(
            (uv >= 0) & (uv <= np.array(ISSUE_SIZE) - 1), axis=1)
        if inside.sum() >= 20:
            objs.append(ISSUE_BOARD[inside])
            uvs.append(uv[inside])
    return objs, uvs


@pytest.mark.parametrize("seed", range(20))
def test_cross_validation_on_the_reported_scene(seed):
    """An opencv8 lens fitted with opencv5, cross-validated: a result with its halves'
    ratio (the model error it is for shows), or camcal's own error; never LAPACK's."""
    objs, uvs = _issue_views(seed)
    res = _run(lambda: camcal.calibrate(objs, uvs, ISSUE_SIZE, model="opencv5",
                                        cross_validate=True))
    _check(res)
