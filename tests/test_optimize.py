"""The block-sparse LM solver against dense references and finite differences."""

from __future__ import annotations

import numpy as np
import pytest

import camcal
from camcal.errors import InputError
from camcal.geometry import so3
from camcal.optimize import (
    Cauchy,
    Huber,
    ReprojectionProblem,
    get_loss,
    marginal_covariance,
    normal_equations,
    schur_reduce,
    solve,
    undetermined_combinations,
)
from camcal.optimize.lm import retract_poses
from camcal.synth import observe, random_poses


def _board(nx=8, ny=6, step=0.03):
    g = np.stack(np.meshgrid(np.arange(nx), np.arange(ny)), -1).reshape(-1, 2) * step
    return np.c_[g, np.zeros(len(g))]


def _scene(n_views=6, noise=0.0, seed=0, uneven=False):
    K = [[900, 0, 330], [0, 880, 250], [0, 0, 1]]
    cam = camcal.Camera("pinhole", K=K, image_size=(640, 480))
    obj = _board()
    poses = random_poses(cam, obj, n_views, seed=seed)
    uvs = observe(cam, obj, poses, noise, seed=seed + 1)
    Xs, us, vs = [], [], []
    rng = np.random.default_rng(seed)
    for v, uv in enumerate(uvs):
        keep = np.ones(len(obj), bool)
        if uneven:
            keep[rng.choice(len(obj), size=v * 3, replace=False)] = False
        Xs.append(obj[keep])
        us.append(uv[keep])
        vs.append(np.full(keep.sum(), v))
    R = np.stack([p.R for p in poses])
    t = np.stack([p.t for p in poses])
    basis = np.eye(5)[:, :4]  # skew fixed
    prob = ReprojectionProblem(cam.lens, cam.params, basis, np.concatenate(Xs),
                               np.concatenate(us), np.concatenate(vs), n_views)
    return cam, prob, R, t


@pytest.fixture(scope="module")
def scene():
    return _scene(uneven=True)


def _distorted_problem(tied: bool):
    """An opencv5 problem with skew free; ``tied`` makes fx, fy one column (fixed aspect)."""
    cam = camcal.Camera("opencv5", K=[[900, 0.5, 330], [0, 880, 250], [0, 0, 1]],
                        dist=[-0.2, 0.05, 0.001, -0.002, 0.01], image_size=(640, 480))
    obj = _board()
    poses = random_poses(cam, obj, 3, seed=2)
    uvs = observe(cam, obj, poses, 0.0)
    B = np.eye(10)
    if tied:
        B = np.column_stack([B[:, 0] * (900 / 880) + B[:, 1], B[:, 2:]])
    prob = ReprojectionProblem(cam.lens, cam.params, B, np.tile(obj, (3, 1)),
                               np.concatenate(uvs), np.repeat(np.arange(3), len(obj)), 3)
    return prob, np.stack([p.R for p in poses]), np.stack([p.t for p in poses])


@pytest.mark.parametrize("tied", [False, True])
def test_distortion_and_tied_columns_match_central_differences(tied):
    prob, R, t = _distorted_problem(tied)
    z = np.zeros(prob.n_shared)
    _, _, Js, _ = prob.linearize(z, R, t)
    for k in range(prob.n_shared):
        h = 1e-6 if k >= prob.n_shared - 5 else 1e-4
        dz = np.zeros(prob.n_shared)
        dz[k] = h
        num = (prob.residuals(z + dz, R, t)[0] - prob.residuals(z - dz, R, t)[0]) / (2 * h)
        np.testing.assert_allclose(Js[..., k], num, rtol=1e-6, atol=1e-5)


def test_jacobians_match_central_differences(scene):
    _, prob, R, t = scene
    rng = np.random.default_rng(3)
    z = rng.normal(0, [5, 5, 2, 2])
    R = so3.exp(rng.normal(0, 0.01, (prob.n_views, 3))) @ R
    r0, valid, Js, Jp = prob.linearize(z, R, t)
    assert valid.all()
    h = 1e-6
    for k in range(prob.n_shared):
        dz = np.zeros(prob.n_shared)
        dz[k] = h
        num = (prob.residuals(z + dz, R, t)[0] - prob.residuals(z - dz, R, t)[0]) / (2 * h)
        np.testing.assert_allclose(Js[..., k], num, atol=1e-6)
    for k in range(6):
        d = np.zeros((prob.n_views, 6))
        d[:, k] = h
        Rp, tp = retract_poses(R, t, d)
        Rm, tm = retract_poses(R, t, -d)
        num = (prob.residuals(z, Rp, tp)[0] - prob.residuals(z, Rm, tm)[0]) / (2 * h)
        np.testing.assert_allclose(Jp[..., k], num, rtol=1e-5, atol=1e-3)


def _dense(prob, r, Js, Jp, w):
    """The full (S + 6V) normal equations by explicit dense assembly."""
    M, S = Js.shape[0], Js.shape[2]
    J = np.zeros((2 * M, S + 6 * prob.n_views))
    J[:, :S] = Js.reshape(2 * M, S)
    for i in range(M):
        v = prob.view[i]
        J[2 * i:2 * i + 2, S + 6 * v:S + 6 * v + 6] = Jp[i]
    Wd = np.repeat(w, 2)
    return J.T @ (Wd[:, None] * J), -J.T @ (Wd * r.reshape(-1))


def test_schur_reduction_equals_the_dense_blocks(scene):
    _, prob, R, t = scene
    z = np.array([3.0, -2.0, 1.0, 0.5])
    r, _, Js, Jp = prob.linearize(z, R, t)
    w = np.random.default_rng(1).uniform(0.2, 1.0, prob.n_obs)
    ne = normal_equations(prob, r, Js, Jp, w)
    H, g = _dense(prob, r, Js, Jp, w)
    S = prob.n_shared
    np.testing.assert_allclose(ne.U, H[:S, :S], rtol=1e-10)
    # the reduced matrix is the Schur complement of the dense pose block
    mu_s = np.full(S, 0.3)
    mu_p = np.full((prob.n_views, 6), 0.7)
    Sred, rhs, _ = schur_reduce(ne, mu_s, mu_p)
    Hd = H + np.diag(np.concatenate([mu_s, mu_p.reshape(-1)]))
    ref = Hd[:S, :S] - Hd[:S, S:] @ np.linalg.solve(Hd[S:, S:], Hd[S:, :S])
    np.testing.assert_allclose(Sred, ref, rtol=1e-9)
    np.testing.assert_allclose(rhs, g[:S] - Hd[:S, S:] @ np.linalg.solve(Hd[S:, S:], g[S:]),
                               rtol=1e-9)


@pytest.mark.parametrize("loss", [None, Huber(0.5), Cauchy(0.8)])
def test_the_solvers_first_step_is_the_dense_damped_step(scene, loss):
    """``solve`` itself (not a copy of its back-substitution): one iteration from a perturbed
    start must be the Levenberg-Marquardt step of the dense, IRLS-weighted normal equations
    with Marquardt's diagonal damping, retracted on the manifold."""
    _, prob, R, t = scene
    rng = np.random.default_rng(11)
    noisy = ReprojectionProblem(prob.lens, prob.p0, prob.basis, prob.X,
                                prob.uv + rng.normal(0, 0.5, prob.uv.shape), prob.view,
                                prob.n_views)
    z0 = np.array([6.0, -4.0, 2.0, 1.5])
    R0 = so3.exp(rng.normal(0, 0.01, (prob.n_views, 3))) @ R
    t0 = t + rng.normal(0, 0.002, t.shape)
    mu0 = 1e-3
    res = solve(noisy, z0, R0, t0, loss=loss, max_iterations=1, mu0=mu0)
    assert res.iterations == 1 and res.n_evaluations == 2  # the first trial was accepted
    r, _, Js, Jp = noisy.linearize(z0, R0, t0)
    w = np.ones(noisy.n_obs) if loss is None else get_loss(loss).weight(np.sum(r * r, axis=1))
    H, g = _dense(noisy, r, Js, Jp, w)
    d = np.diag(H)
    d = np.maximum(d, 1e-9 * d.max())
    step = np.linalg.solve(H + mu0 * np.diag(d), g)
    S = noisy.n_shared
    dz, dv = step[:S], step[S:].reshape(-1, 6)
    np.testing.assert_allclose(res.z, z0 + dz, rtol=1e-8, atol=1e-9)
    np.testing.assert_allclose(res.R, so3.exp(dv[:, :3]) @ R0, rtol=0, atol=1e-11)
    np.testing.assert_allclose(res.t, t0 + dv[:, 3:], rtol=0, atol=1e-11)
    assert res.cost < res.initial_cost


def test_converges_to_truth_without_noise():
    cam, prob, R, t = _scene(n_views=5)
    rng = np.random.default_rng(7)
    z0 = np.array([40.0, -30.0, 12.0, -9.0])
    R0 = so3.exp(rng.normal(0, 0.05, (5, 3))) @ R
    t0 = t * 1.05
    res = solve(prob, z0, R0, t0)
    assert res.success, res.message
    np.testing.assert_allclose(prob.params(res.z), cam.params, atol=1e-6)
    np.testing.assert_allclose(res.R, R, atol=1e-9)
    np.testing.assert_allclose(res.t, t, atol=1e-9)
    assert res.cost < 1e-16
    assert res.initial_cost > 1e3


def test_matches_scipy_least_squares_with_noise():
    scipy_opt = pytest.importorskip("scipy.optimize")
    _, prob, R, t = _scene(n_views=4, noise=0.5, seed=4)
    res = solve(prob, np.zeros(4), R, t)
    assert res.success

    def fun(x):
        Rx = so3.exp(x[4:].reshape(-1, 6)[:, :3])
        tx = x[4:].reshape(-1, 6)[:, 3:]
        return prob.residuals(x[:4], Rx, tx)[0].reshape(-1)

    x0 = np.concatenate([np.zeros(4), np.hstack([so3.log(R), t]).reshape(-1)])
    ref = scipy_opt.least_squares(fun, x0, method="lm", xtol=1e-15, ftol=1e-15, gtol=1e-15)
    # the same minimum: ours is at least as low, and the parameters agree far below their sigma
    # (about 3 px here; the cost is flat to 1e-11 over 1e-3 px)
    assert res.cost <= ref.cost * (1 + 1e-12)
    np.testing.assert_allclose(res.cost, ref.cost, rtol=1e-10)
    np.testing.assert_allclose(res.z, ref.x[:4], atol=1e-3)


def test_covariance_is_the_dense_inverse_block(scene):
    _, prob, R, t = scene
    res = solve(prob, np.zeros(4), R, t)
    # zero-noise data: give it some residual to scale by
    prob2 = ReprojectionProblem(prob.lens, prob.p0, prob.basis, prob.X,
                                prob.uv + np.random.default_rng(2).normal(0, 0.2, prob.uv.shape),
                                prob.view, prob.n_views)
    res = solve(prob2, res.z, res.R, res.t)
    mc = marginal_covariance(prob2, res)
    r, _, Js, Jp = prob2.linearize(res.z, res.R, res.t)
    H, _ = _dense(prob2, r, Js, Jp, np.ones(prob2.n_obs))
    dof = 2 * prob2.n_obs - H.shape[0]
    sigma2 = np.sum(r**2) / dof
    ref = sigma2 * np.linalg.inv(H)[:4, :4]
    np.testing.assert_allclose(mc.covariance, ref, rtol=1e-6)
    assert mc.dof == dof
    assert 0.15 < mc.sigma < 0.25


def test_robust_weights_are_the_loss_derivative():
    s = np.linspace(0.01, 30, 50)
    for loss in (Huber(1.5), Cauchy(0.7)):
        h = 1e-6
        num = (loss.rho(s + h) - loss.rho(s - h)) / (2 * h)
        np.testing.assert_allclose(loss.weight(s), num, rtol=1e-6)
        np.testing.assert_allclose(loss.rho(np.array([1e-8])), 1e-8, rtol=1e-6)
    assert isinstance(get_loss(("cauchy", 2.0)), Cauchy)
    with pytest.raises(InputError, match="valid losses"):
        get_loss("tukey")
    with pytest.raises(InputError, match="positive"):
        get_loss("huber", -1)


def test_huber_resists_outliers():
    cam, prob, R, t = _scene(n_views=6, noise=0.2, seed=5)
    uv = prob.uv.copy()
    rng = np.random.default_rng(0)
    bad = rng.choice(prob.n_obs, size=prob.n_obs // 20, replace=False)
    uv[bad] += rng.uniform(10, 40, (bad.size, 2)) * rng.choice([-1, 1], (bad.size, 2))
    p = ReprojectionProblem(prob.lens, prob.p0, prob.basis, prob.X, uv, prob.view, prob.n_views)
    clean = solve(prob, np.zeros(4), R, t)
    sigma = np.sqrt(np.diag(marginal_covariance(prob, clean).covariance))
    plain = solve(p, np.zeros(4), R, t)
    err_plain = np.abs(plain.z - clean.z) / sigma
    assert err_plain.max() > 5
    for loss in (Cauchy(0.5), Huber(0.3)):
        robust = solve(p, np.zeros(4), R, t, loss=loss)
        assert robust.success
        assert np.max(np.abs(robust.z - clean.z) / sigma) < 0.5
        assert robust.weights[bad].max() < 0.1


def test_invalid_start_and_bad_shapes(scene):
    _, prob, R, t = scene
    with pytest.raises(InputError, match="shared parameters"):
        solve(prob, np.zeros(3), R, t)
    res = solve(prob, np.zeros(4), R, -t)  # every board behind the camera
    assert not res.success and res.status == "invalid_start"
    with pytest.raises(InputError, match="needs observations"):
        ReprojectionProblem(prob.lens, prob.p0, prob.basis, prob.X, prob.uv,
                            np.zeros(prob.n_obs, int), 2)


def test_undetermined_combination_is_named():
    S = np.array([[4.0, 2.0, 0.0], [2.0, 1.0, 0.0], [0.0, 0.0, 3.0]])
    out = undetermined_combinations(S, ["fx", "fy", "cx"])
    assert len(out) == 1
    assert "fx" in out[0][0] and "fy" in out[0][0] and "cx" not in out[0][0]
    assert undetermined_combinations(np.eye(3), ["a", "b", "c"]) == []


def test_pose_only_problem_with_every_intrinsic_fixed():
    cam, prob, R, t = _scene(n_views=3)
    p = ReprojectionProblem(prob.lens, cam.params, np.zeros((5, 0)), prob.X, prob.uv, prob.view,
                            prob.n_views)
    rng = np.random.default_rng(4)
    res = solve(p, np.zeros(0), so3.exp(rng.normal(0, 0.02, (3, 3))) @ R, t + 0.01)
    assert res.success and res.cost < 1e-16
    np.testing.assert_allclose(res.t, t, atol=1e-9)
    assert marginal_covariance(p, res).covariance.shape == (0, 0)


def test_robust_covariance_against_a_monte_carlo():
    """The IRLS covariance of a robust fit (Cauchy, 5 % of the corners thrown 30-80 px) against
    the spread of the estimates over 300 noise draws: within 12 %. Without the IRLS weights
    (every observation at weight 1) it is 60 % too large here, and a 3x covariance is 73 %
    too large: both fail."""
    cam = camcal.Camera("pinhole", K=[[900, 0, 330], [0, 880, 250], [0, 0, 1]],
                        image_size=(640, 480))
    obj = _board()
    poses = random_poses(cam, obj, 6, seed=3)
    uv0 = np.concatenate(observe(cam, obj, poses, 0.0))
    R = np.stack([p.R for p in poses])
    t = np.stack([p.t for p in poses])
    X = np.tile(obj, (6, 1))
    view = np.repeat(np.arange(6), len(obj))
    loss = Cauchy(1.0)
    est, sigma = [], []
    for seed in range(300):
        rng = np.random.default_rng(seed)
        e = rng.normal(0, 0.3, uv0.shape)
        bad = rng.random(len(uv0)) < 0.05
        angle = rng.uniform(0, 2 * np.pi, bad.sum())
        e[bad] += np.c_[np.cos(angle), np.sin(angle)] * rng.uniform(30, 80, bad.sum())[:, None]
        prob = ReprojectionProblem(cam.lens, cam.params, np.eye(5)[:, :4], X, uv0 + e, view, 6)
        res = solve(prob, np.zeros(4), R, t, loss=loss)
        assert res.success
        est.append(res.z)
        sigma.append(np.sqrt(np.diag(marginal_covariance(prob, res).covariance)))
    ratio = np.mean(sigma, axis=0) / np.std(est, axis=0)
    assert np.all(np.abs(ratio - 1.0) < 0.12), ratio


def test_the_last_step_by_residuals_alone_ends_where_a_full_evaluation_ends(monkeypatch):
    """The converged solve's last step is taken with its residuals only (no Jacobian): the
    solution is bit for bit the one a full evaluation of that step gives, and the covariance
    (from the normal equations one step before) agrees to far below its own precision."""
    import camcal.optimize.lm as lm

    _, prob, R, t = _scene(n_views=8, noise=0.3, seed=7)
    z0 = np.array([30.0, -25.0, 12.0, -9.0])
    calls = []
    linearize = prob.linearize_local
    monkeypatch.setattr(prob, "linearize_local", lambda *a, **k: calls.append(1) or
                        linearize(*a, **k))
    fast = solve(prob, z0, R, t)
    n_fast = len(calls)
    monkeypatch.setattr(lm._Solve, "_final_step", lambda *a, **k: False)
    full = solve(prob, z0, R, t)
    assert fast.status == full.status == "cost"
    assert fast.n_evaluations == full.n_evaluations
    assert n_fast == len(calls) - n_fast - 1  # the shortcut ran: one linearisation fewer
    np.testing.assert_array_equal(fast.z, full.z)
    np.testing.assert_array_equal(fast.R, full.R)
    np.testing.assert_array_equal(fast.t, full.t)
    np.testing.assert_allclose(fast.cost, full.cost, rtol=1e-14)
    np.testing.assert_allclose(fast.residuals, full.residuals, atol=1e-11)
    np.testing.assert_allclose(marginal_covariance(prob, fast).covariance,
                               marginal_covariance(prob, full).covariance, rtol=1e-6)


@pytest.mark.parametrize("loss", [None, Cauchy(0.8)])
def test_a_problem_solved_in_parts_matches_the_whole(monkeypatch, loss):
    """Above ``_PART_ROWS`` rows the solver linearises the problem view block by view block and
    never holds the whole Jacobian: every row's residual and Jacobian are those of the whole
    problem bit for bit; U and the shared gradient are summed part by part (and a part pads
    its views to its own longest), so the solution agrees to rounding; the view-robust scores
    come from the parts too."""
    import camcal.optimize.reprojection as rp
    from camcal.calibration.uncertainty import _frame_grams, _frame_scores

    _, whole, R, t = _scene(n_views=9, noise=0.3, seed=3, uneven=True)
    z0 = np.array([30.0, -25.0, 12.0, -9.0])
    assert whole.view_parts() is None  # small: linearised whole
    monkeypatch.setattr(rp, "_PART_ROWS", 100)
    _, parted, _, _ = _scene(n_views=9, noise=0.3, seed=3, uneven=True)
    parts = parted.view_parts()
    assert len(parts) > 2 and all(p.n_obs <= 100 for _, _, p in parts)
    assert [v.start for v, _, _ in parts] == sorted({v.start for v, _, _ in parts})
    r, valid, J = whole.linearize_local(z0, R, t)
    for views, rows, part in parts:
        rk, vk, Jk = part.linearize_local(z0, R[views], t[views], reuse=True)
        np.testing.assert_array_equal(rk, r[rows])
        np.testing.assert_array_equal(Jk, J[rows])
    a, b = solve(whole, z0, R, t, loss=loss), solve(parted, z0, R, t, loss=loss)
    assert b.jacobian is None  # never held whole
    assert a.iterations == b.iterations
    np.testing.assert_allclose(b.z, a.z, rtol=1e-12)
    np.testing.assert_allclose(b.t, a.t, rtol=1e-12, atol=1e-15)
    np.testing.assert_allclose(b.weights, a.weights, rtol=1e-12)
    np.testing.assert_allclose(b.normal_equations.U, a.normal_equations.U, rtol=1e-10)
    np.testing.assert_allclose(b.normal_equations.V, a.normal_equations.V, rtol=1e-10)
    np.testing.assert_allclose(marginal_covariance(parted, b).covariance,
                               marginal_covariance(whole, a).covariance, rtol=1e-8)
    S = marginal_covariance(whole, a).information
    np.testing.assert_allclose(_frame_scores(parted, b, S)[0], _frame_scores(whole, a, S)[0],
                               rtol=1e-5, atol=1e-9)
    # the per-frame Gram matrices of the parts are those of the whole at the same point
    r, valid, J = whole.linearize_local(b.z, b.R, b.t)
    U, gz = _frame_grams(whole, whole.n_shared, r, J, b.used, b.weights)
    for views, rows, part in parts:
        rk, vk, Jk = part.linearize_local(b.z, b.R[views], b.t[views])
        Uk, gk = _frame_grams(part, whole.n_shared, rk, Jk, b.used[rows], b.weights[rows])
        # (a part pads its views to its own longest: sums of other lengths, to rounding)
        np.testing.assert_allclose(Uk, U[views], rtol=1e-13, atol=1e-300)
        np.testing.assert_allclose(gk, gz[views], rtol=1e-13, atol=1e-18)
    r_whole, _ = whole.residuals(b.z, b.R, b.t)
    np.testing.assert_array_equal(parted.residuals(b.z, b.R, b.t)[0], r_whole)
