"""Calibrating the splined model: knot-sparse normal equations, mrcal's regularisation, the
seeded stages, and what it gives on a lens no parametric model fits."""

from __future__ import annotations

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
from camcal.optimize.normal import per_view_normal_equations
from camcal.optimize.sparse import KnotJacobian
from camcal.synth import board_points, observe, random_poses
from camcal.synth.lenses import bumped_lens

SPLINED = "splined:order=3:nx=16:ny=12:fov=120"
MRCAL = "/work/mrcal-venv/bin/python"
OBJ = board_points(10, 7, 0.02)


@pytest.fixture(scope="module")
def capture():
    truth = bumped_lens()
    poses = random_poses(truth, OBJ, 50, seed=1, fill=(0.3, 0.6))
    return truth, poses, observe(truth, OBJ, poses, 0.2, seed=2)


@pytest.fixture(scope="module")
def fits(capture):
    truth, _, uvs = capture
    out = {}
    for model in ("opencv8", SPLINED):
        with warnings.catch_warnings(record=True) as caught:
            warnings.simplefilter("always")
            res = camcal.calibrate([OBJ] * 50, uvs, truth.image_size, model=model)
        out[model] = (res, [str(w.message) for w in caught])
    return out


def _problem(capture, n_views=6, free=None):
    truth, poses, uvs = capture
    lens = camcal.models.get(SPLINED)
    params = lens.seed_from(truth)
    obs = observations([Views([OBJ] * n_views, uvs[:n_views], truth.image_size)],
                       [list(range(n_views))])
    free = free or (("fx", "fy", "cx", "cy") + lens.dist_names)
    block = CameraBlock("c", lens, params, free, False, truth.image_size)
    prob = RigProblem([block], np.eye(3)[None], np.zeros((1, 3)), obs)
    R = np.stack([p.R for p in poses[:n_views]])
    t = np.stack([p.t for p in poses[:n_views]])
    return prob, R, t


def test_the_knot_jacobian_is_the_derivative_and_its_normal_equations_the_dense_ones(capture):
    prob, R, t = _problem(capture)
    rng = np.random.default_rng(0)
    z = rng.normal(0, 1e-3, prob.n_shared)
    r, _, J = prob.linearize_local(z, R, t)
    assert isinstance(J, KnotJacobian)
    Jd = J.to_dense()
    for k in (0, 3, 10, 101, 250, prob.n_shared - 1):
        e = np.zeros_like(z)
        e[k] = 1e-6
        num = (prob.residuals(z + e, R, t)[0] - prob.residuals(z - e, R, t)[0]) / 2e-6
        np.testing.assert_allclose(Jd[:, :, k], num, atol=1e-6 * max(1.0, np.abs(num).max()))
    sparse = prob.block_normal_equations(r, J, None)
    dense = per_view_normal_equations(prob, r, Jd, None)
    for name in ("U", "W", "V", "g_shared", "g_pose"):
        a, b = getattr(sparse, name), getattr(dense, name)
        np.testing.assert_allclose(a, b, rtol=1e-10, atol=1e-9 * np.abs(b).max(), err_msg=name)
    w = rng.uniform(0.2, 1.0, r.shape[0])
    np.testing.assert_allclose(prob.block_normal_equations(r, J, w).U,
                               per_view_normal_equations(prob, r, Jd, w).U, rtol=1e-10,
                               atol=1e-9 * np.abs(dense.U).max())


def test_the_regularisation_is_a_prior_of_the_problem(capture):
    prob, R, t = _problem(capture)
    z = np.zeros(prob.n_shared)
    r, J = prob.prior(z)
    assert r.size == 2 * 16 * 12 + 2 and J.shape == (r.size, prob.n_shared)
    e = np.zeros_like(z)
    e[77] = 1e-3
    np.testing.assert_allclose(prob.prior(z + e)[0] - r, J[:, 77] * 1e-3, atol=1e-12)
    assert prob.prior_cost(z) == pytest.approx(0.5 * r @ r)


def test_a_lens_no_parametric_model_fits(fits, capture):
    truth = capture[0]
    lean, lean_msgs = fits["opencv8"]
    rich, rich_msgs = fits[SPLINED]
    # residuals at the noise (0.2 px per coordinate) where opencv8 leaves structure
    assert 0.18 < rich.sigma < 0.22 and lean.sigma > 0.24
    assert any("structured" in m for m in lean.model_error)
    assert not rich.model_error, rich.model_error
    # the projection against the truth, after the fitted rotation: at most a third of opencv8's
    e_rich = camcal.compare(rich.camera, truth).rms
    e_lean = camcal.compare(lean.camera, truth).rms
    assert e_rich < e_lean / 3, (e_rich, e_lean)
    assert 0 < rich.regularization_share < 0.02
    assert [s.name for s in rich.stages][-2:] == ["core held", "full"]
    assert rich.stages[-2].free == rich.camera.lens.dist_names  # the core held first
    assert rich.stages[0].name.startswith("opencv8 seed")


def test_a_splined_result_projects_its_uncertainty_and_round_trips(fits):
    rich, _ = fits[SPLINED]
    sig = rich.projection_uncertainty([[320.0, 240.0], [100.0, 100.0]])
    assert np.all(np.isfinite(sig)) and np.all(sig > 0)
    back = camcal.CalibrationResult.from_dict(json.loads(json.dumps(rich.to_dict())))
    np.testing.assert_array_equal(back.camera.params, rich.camera.params)
    np.testing.assert_allclose(back.projection_uncertainty([[320.0, 240.0]]),
                               rich.projection_uncertainty([[320.0, 240.0]]))
    assert back.regularization_share == rich.regularization_share


_MRCAL_FINAL = r"""
import json, sys
import numpy as np
import mrcal
d = json.load(open(sys.argv[1]))
p = np.array(d["params"])
intr = np.array([np.r_[p[:4], p[5:]]])
frames = np.array(d["frames"], dtype=float)
uvs = np.array(d["uvs"])
obs = np.concatenate([uvs.reshape(len(uvs), 7, 10, 2), np.ones((len(uvs), 7, 10, 1))], axis=3)
idx = np.array([[i, 0, -1] for i in range(len(frames))], dtype=np.int32)
mrcal.optimize(intrinsics=intr, rt_cam_ref=np.zeros((0, 6)), rt_ref_frame=frames, points=None,
               observations_board=obs, indices_frame_camintrinsics_camextrinsics=idx,
               observations_point=None, indices_point_camintrinsics_camextrinsics=None,
               lensmodel=d["lensmodel"], imagersizes=np.array([d["size"]], dtype=np.int32),
               calibration_object_spacing=0.02, do_optimize_calobject_warp=False,
               do_apply_outlier_rejection=False, do_apply_regularization=True, verbose=False)
print(json.dumps({"intrinsics": intr[0].tolist(), "frames": frames.tolist()}))
"""


@pytest.mark.skipif(not os.path.exists(MRCAL), reason="needs mrcal (a Python 3.12 venv at "
                    "/work/mrcal-venv with mrcal 2.5.2); CI has none")
def test_the_same_optimum_as_mrcals_splined_solve(fits, capture, tmp_path):
    """From the same start (camcal's seed), mrcal's regularised solve and camcal's end at the
    same cost of camcal's problem (reprojection plus regularisation) to 1e-8."""
    truth, poses, uvs = capture
    rich, _ = fits[SPLINED]
    lens = rich.camera.lens
    seed = lens.seed_from(truth)
    job = {"params": seed.tolist(), "frames": [list(p.rvec) + list(p.t) for p in poses],
           "uvs": [u.tolist() for u in uvs], "size": list(truth.image_size),
           "lensmodel": lens.mrcal_lensmodel}
    (tmp_path / "job.json").write_text(json.dumps(job))
    (tmp_path / "solve.py").write_text(_MRCAL_FINAL)
    out = subprocess.run([MRCAL, str(tmp_path / "solve.py"), str(tmp_path / "job.json")],
                         capture_output=True, text=True, check=True)
    m = json.loads(out.stdout.strip().splitlines()[-1])
    pm = np.r_[m["intrinsics"][:4], 0.0, m["intrinsics"][4:]]
    free = ("fx", "fy", "cx", "cy") + lens.dist_names
    obs = observations([Views([OBJ] * 50, uvs, truth.image_size)], [list(range(50))])

    def cost(params, frames_R, frames_t):
        prob = RigProblem([CameraBlock("c", lens, params, free, False, truth.image_size)],
                          np.eye(3)[None], np.zeros((1, 3)), obs)
        z = np.zeros(prob.n_shared)
        r, _ = prob.residuals(z, frames_R, frames_t)
        return 0.5 * float(np.sum(r**2)) + prob.prior_cost(z)

    Rm = np.stack([camcal.Pose.from_rvec(f[:3], f[3:]).R for f in m["frames"]])
    tm = np.array([f[3:] for f in m["frames"]])
    Rc = np.stack([p.R for p in rich.cam_from_board])
    tc = np.stack([p.t for p in rich.cam_from_board])
    c_mrcal, c_camcal = cost(pm, Rm, tm), cost(rich.camera.params, Rc, tc)
    assert c_camcal == pytest.approx(c_mrcal, rel=1e-8)


def test_the_report_draws_the_correction_field_and_says_why_the_sigma_wiggles(fits, tmp_path):
    rich, _ = fits[SPLINED]
    html = rich.report(tmp_path / "r.html").read_text()
    assert 'id="correction-camera"' in html and "the model's own core" in html
    assert "uncertainty wiggles" in html
    assert "regularisation" in html and "% of the cost" in html
    lean, _ = fits["opencv8"]
    other = (tmp_path / "o.html")
    lean.report(other)
    assert 'id="correction-camera"' not in other.read_text()
