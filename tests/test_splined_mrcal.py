"""camcal's splined model against mrcal itself: the same parameters give the same pixels, the
same gradients, the same knots and the same regularisation terms.

mrcal is not a camcal dependency: each check runs a small script in the interpreter of a
separate environment that has mrcal (``CAMCAL_MRCAL_PYTHON``, by default
``/work/mrcal-venv/bin/python``) and exchanges arrays through an ``.npz`` file. Without that
interpreter, or without mrcal in it, the tests skip and say why (CI has no mrcal).
"""

from __future__ import annotations

import functools
import os
import subprocess
import textwrap
from pathlib import Path

import numpy as np
import pytest

import camcal
from camcal.models import splined as sp

MRCAL_PYTHON = os.environ.get("CAMCAL_MRCAL_PYTHON", "/work/mrcal-venv/bin/python")

CONFIGS = [(3, 16, 12, 120), (2, 16, 12, 120), (3, 9, 7, 200), (2, 11, 8, 150)]


@functools.lru_cache(maxsize=1)
def _mrcal_missing() -> str | None:
    """Why mrcal cannot be run, or None when it can."""
    if not Path(MRCAL_PYTHON).is_file():
        return f"no mrcal interpreter at {MRCAL_PYTHON} (set CAMCAL_MRCAL_PYTHON)"
    try:
        out = subprocess.run([MRCAL_PYTHON, "-c", "import mrcal, numpy"], capture_output=True,
                             text=True, timeout=120)
    except (OSError, subprocess.TimeoutExpired) as exc:
        return f"{MRCAL_PYTHON} does not run: {exc}"
    if out.returncode != 0:
        return f"mrcal does not import in {MRCAL_PYTHON}: {out.stderr.strip()[-200:]}"
    return None


def run_mrcal(tmp_path: Path, script: str, **arrays) -> dict[str, np.ndarray]:
    """Run ``script`` in mrcal's interpreter with ``inp`` (the arrays) and return what it puts
    in the dict ``out``."""
    reason = _mrcal_missing()
    if reason:
        pytest.skip(reason)
    src, dst = tmp_path / "in.npz", tmp_path / "out.npz"
    np.savez(src, **arrays)
    code = (
        "import sys, numpy as np, mrcal\n"
        "inp = dict(np.load(sys.argv[1], allow_pickle=False))\nout = {}\n"
        + textwrap.dedent(script)
        + "\nnp.savez(sys.argv[2], **out)\n"
    )
    res = subprocess.run([MRCAL_PYTHON, "-c", code, str(src), str(dst)], capture_output=True,
                         text=True, timeout=300)
    assert res.returncode == 0, res.stderr
    with np.load(dst) as z:
        return {k: z[k] for k in z.files}


def mrcal_name(lens: sp.Splined) -> str:
    return lens.mrcal_lensmodel


def field_of_view_points(lens: sp.Splined, n: int, rng, beyond: float = 1.0) -> np.ndarray:
    """Points whose stereographic ``u`` fill the knot grid's whole extent (times ``beyond``),
    at random distances: every patch, the edge patches included."""
    ux, uy = lens.knots()
    u = rng.uniform(-1, 1, size=(n, 2)) * beyond * np.array([ux[-1], uy[-1]])
    rays = np.concatenate([u, 1.0 - 0.25 * (u * u).sum(-1, keepdims=True)], axis=-1)
    rays /= np.linalg.norm(rays, axis=-1, keepdims=True)
    return rays * rng.uniform(0.2, 20.0, size=(n, 1))


def random_params(lens: sp.Splined, rng, knot_sigma: float = 0.05) -> np.ndarray:
    core = [rng.uniform(250, 350), rng.uniform(250, 350), rng.uniform(300, 340),
            rng.uniform(220, 260), 0.0]
    return np.concatenate([core, rng.normal(0, knot_sigma, lens.n_dist)])


def to_mrcal(params: np.ndarray) -> np.ndarray:
    """camcal's parameter vector as mrcal's intrinsics (no skew)."""
    assert params[4] == 0.0
    return np.concatenate([params[:4], params[5:]])


@pytest.mark.parametrize("config", CONFIGS, ids=lambda c: "o{}_{}x{}_fov{}".format(*c))
def test_projection_equals_mrcal(tmp_path, config):
    """Random knots, points over the whole knot grid and 30 % past it: pixels to 1e-9 px inside
    the grid (mrcal's own arithmetic order), and the gradients too."""
    lens = sp.model(*config)
    rng = np.random.default_rng(sum(config))
    params = random_params(lens, rng)
    inside = field_of_view_points(lens, 3000, rng)
    outside = field_of_view_points(lens, 1000, rng, beyond=1.3)
    X = np.concatenate([inside, outside])
    cam = camcal.Camera(lens, params=params)
    res = cam.project_jacobians(X)
    assert res.valid.all()
    out = run_mrcal(tmp_path, """
        q, dq_dp, dq_di = mrcal.project(inp["X"], str(inp["model"]), inp["intrinsics"],
                                        get_gradients=True)
        out.update(q=q, dq_dp=dq_dp, dq_di=dq_di)
    """, X=X, model=mrcal_name(lens), intrinsics=to_mrcal(params))
    err = np.abs(res.uv - out["q"]).max(axis=-1)
    assert err[:3000].max() < 1e-9
    # past the grid the edge patches are extrapolated: same formula, values grow
    assert (err[3000:] / np.maximum(1.0, np.abs(out["q"][3000:]).max(-1))).max() < 1e-12
    np.testing.assert_allclose(res.d_points, out["dq_dp"], rtol=0,
                               atol=1e-9 * np.abs(out["dq_dp"]).max())
    d_mrcal = np.concatenate([out["dq_di"][..., :4], out["dq_di"][..., 4:]], axis=-1)
    d_ours = np.delete(res.d_params, 4, axis=-1)  # mrcal has no skew
    np.testing.assert_allclose(d_ours, d_mrcal, rtol=0, atol=1e-9 * np.abs(d_mrcal).max())


@pytest.mark.parametrize("config", CONFIGS[:3], ids=lambda c: "o{}_{}x{}_fov{}".format(*c))
def test_knots_and_metadata_equal_mrcal(tmp_path, config):
    lens = sp.model(*config)
    out = run_mrcal(tmp_path, """
        name = str(inp["model"])
        ux, uy = mrcal.knots_for_splined_models(name)
        meta = mrcal.lensmodel_metadata_and_config(name)
        out.update(ux=ux, uy=uy, n=mrcal.lensmodel_num_params(name),
                   behind=meta["can_project_behind_camera"])
    """, model=mrcal_name(lens))
    ux, uy = lens.knots()
    np.testing.assert_allclose(ux, out["ux"], rtol=0, atol=1e-15)
    np.testing.assert_allclose(uy, out["uy"], rtol=0, atol=1e-15)
    assert lens.n_params == int(out["n"]) + 1  # camcal adds skew
    assert bool(out["behind"])


def test_unprojection_equals_mrcal(tmp_path):
    lens = sp.model(3, 16, 12, 120)
    rng = np.random.default_rng(5)
    params = random_params(lens, rng, knot_sigma=0.01)
    cam = camcal.Camera(lens, params=params, image_size=(640, 480))
    uv = rng.uniform([0, 0], [639, 479], size=(500, 2))
    rays, ok = cam.unproject(uv, return_ok=True)
    assert ok.all()
    out = run_mrcal(tmp_path, """
        v = mrcal.unproject(inp["uv"], str(inp["model"]), inp["intrinsics"], normalize=True)
        out.update(v=v)
    """, uv=uv, model=mrcal_name(lens), intrinsics=to_mrcal(params))
    # mrcal's unprojection is an iterative solve to its own tolerance (the angle, in radians)
    assert np.linalg.norm(rays - out["v"], axis=-1).max() < 1e-9


_CALLBACK = """
    W, H = (int(v) for v in inp["imagersize"])
    inputs = dict(
        intrinsics=inp["intrinsics"][None], rt_cam_ref=np.zeros((0, 6)),
        rt_ref_frame=inp["frames"], points=None, observations_board=inp["obs"],
        indices_frame_camintrinsics_camextrinsics=inp["indices"], observations_point=None,
        indices_point_camintrinsics_camextrinsics=None, lensmodel=str(inp["model"]),
        imagersizes=inp["imagersize"][None].astype(np.int32),
        calibration_object_spacing=float(inp["spacing"]),
        do_optimize_intrinsics_core=bool(inp["core"]),
        do_optimize_intrinsics_distortions=bool(inp["knots"]),
        do_optimize_extrinsics=False, do_optimize_frames=True,
        do_optimize_calobject_warp=False, do_apply_regularization=True)
    b, x, J = mrcal.optimizer_callback(**inputs, no_factorization=True)[:3]
    i0 = mrcal.measurement_index_regularization(**inputs)
    nreg = mrcal.num_measurements_regularization(**inputs)
    Jd = J.toarray()
    mrcal.pack_state(Jd, **inputs)     # d x / d (unpacked state), in place
    iint = mrcal.state_index_intrinsics(0, **inputs)
    nint = mrcal.num_states_intrinsics(**inputs)
    out.update(x=x[i0:i0 + nreg], nboard=mrcal.num_measurements_boards(**inputs),
               J=Jd[i0:i0 + nreg, iint:iint + nint], ntotal=x.size)
"""


def _board_problem(lens: sp.Splined, params: np.ndarray, rng, n_frames: int = 6):
    """A few views of a 10 x 8 board in front of the camera, observed with noise."""
    nx_b, ny_b, spacing = 10, 8, 0.05
    gx, gy = np.meshgrid(np.arange(nx_b) * spacing, np.arange(ny_b) * spacing)
    board = np.stack([gx, gy, np.zeros_like(gx)], axis=-1)
    frames, obs = [], []
    cam = camcal.Camera(lens, params=params)
    for _ in range(n_frames):
        rvec = rng.normal(0, 0.3, 3)
        t = np.array([-0.22, -0.17, 0.6]) + rng.normal(0, 0.05, 3)
        pose = camcal.Pose.from_rvec(rvec, t)
        uv = cam.project(board.reshape(-1, 3), pose).reshape(ny_b, nx_b, 2)
        uv += rng.normal(0, 0.3, uv.shape)
        obs.append(np.concatenate([uv, np.ones((ny_b, nx_b, 1))], axis=-1))
        frames.append(np.concatenate([rvec, t]))
    idx = np.stack([np.arange(n_frames), np.zeros(n_frames), -np.ones(n_frames)], -1)
    return dict(frames=np.array(frames), obs=np.array(obs), indices=idx.astype(np.int32),
                spacing=spacing)


@pytest.mark.parametrize("core, knots", [(True, True), (True, False), (False, True)])
@pytest.mark.parametrize("config", [(3, 16, 12, 120), (3, 9, 7, 120)],
                         ids=lambda c: "o{}_{}x{}_fov{}".format(*c))
def test_regularization_equals_mrcal_optimizer_callback(tmp_path, config, core, knots):
    """The regularisation rows of mrcal's measurement vector and their Jacobian (unpacked to
    physical units) equal :meth:`Splined.regularization` exactly: the knot terms (radial,
    tangential x10, the isotropic centre knot of an odd grid) and the principal-point pull to
    ``((W - 1) / 2, (H - 1) / 2)``, with mrcal's scales from the measurement count."""
    lens = sp.model(*config)
    rng = np.random.default_rng(11)
    params = random_params(lens, rng, knot_sigma=0.02)
    image_size = np.array([640, 480])
    prob = _board_problem(lens, params, rng)
    out = run_mrcal(tmp_path, _CALLBACK, intrinsics=to_mrcal(params), imagersize=image_size,
                    model=mrcal_name(lens), core=core, knots=knots, **prob)
    reg = lens.regularization(params, tuple(image_size), int(out["nboard"]), free_core=core,
                              free_knots=knots)
    assert reg.residuals.size == out["x"].size
    np.testing.assert_allclose(reg.residuals, out["x"], rtol=1e-12, atol=1e-15)
    J = reg.jacobian(lens.n_params)
    # mrcal's state holds fx, fy, cx, cy only when the core is free, then the knots
    cols = ([0, 1, 2, 3] if core else []) + (list(range(5, lens.n_params)) if knots else [])
    np.testing.assert_allclose(J[:, cols], out["J"], rtol=1e-12, atol=1e-15)
