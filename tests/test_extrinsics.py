"""The rig's extrinsic start (camcal.calibration.extrinsics) against independent references."""

import numpy as np
from scipy.optimize import minimize
from scipy.spatial.transform import Rotation

from camcal.calibration.extrinsics import _rotation_median, connect_cameras


def _geodesic_sum(M: Rotation, Rs: Rotation) -> float:
    return float(np.sum((Rs * M.inv()).magnitude()))


def test_the_rotation_median_minimises_the_sum_of_geodesic_distances():
    """Nine rotations near one (0.02 rad) and two far off (1 rad): the median is the minimiser
    of the summed geodesic distances, as SciPy's optimiser over rotation vectors finds it from
    the same rotations, and the two outliers do not pull it."""
    rng = np.random.default_rng(4)
    base = Rotation.from_rotvec([0.3, -1.1, 0.7])
    near = Rotation.from_rotvec(rng.normal(scale=0.02, size=(9, 3))) * base
    far = Rotation.from_rotvec(rng.normal(size=(2, 3)) / np.sqrt(3)) * base
    Rs = Rotation.concatenate([near, far])
    M = Rotation.from_matrix(_rotation_median(Rs.as_matrix(), iterations=60))

    def cost(v):
        return _geodesic_sum(Rotation.from_rotvec(v) * M, Rs)

    best = minimize(cost, np.zeros(3), method="Nelder-Mead",
                    options={"xatol": 1e-10, "fatol": 1e-14, "maxiter": 4000})
    assert np.linalg.norm(best.x) < 1e-5, best.x
    assert cost(np.zeros(3)) <= best.fun + 1e-9
    assert (M * base.inv()).magnitude() < 0.02


def test_connect_cameras_recovers_the_relative_pose_from_noisy_frames():
    """Two cameras, 12 frames: each camera's board poses are the truth perturbed by 2 mrad and
    2 mm, one frame by 0.3 rad (a bad pose of one camera's own fit); the relative pose comes
    back within the noise."""
    rng = np.random.default_rng(7)
    right_R = Rotation.from_rotvec([0.01, -0.02, 0.004]).as_matrix()
    right_t = np.array([-0.1, 0.001, 0.002])
    poses = {"left": {}, "right": {}}
    for f in range(12):
        R = Rotation.from_rotvec(rng.normal(scale=0.4, size=3)).as_matrix()
        t = np.array([0.0, 0.0, 0.6]) + rng.normal(scale=0.05, size=3)
        for name, (Rc, tc) in (("left", (np.eye(3), np.zeros(3))), ("right", (right_R, right_t))):
            noise = 0.3 if (name == "right" and f == 5) else 0.002
            dR = Rotation.from_rotvec(rng.normal(scale=noise, size=3)).as_matrix()
            poses[name][f] = (dR @ Rc @ R, Rc @ t + tc + rng.normal(scale=0.002, size=3))
    out = connect_cameras(["left", "right"], poses)
    np.testing.assert_allclose(out["left"][0], np.eye(3), atol=1e-15)
    err = Rotation.from_matrix(out["right"][0] @ right_R.T).magnitude()
    assert err < 0.004, err
    assert np.linalg.norm(out["right"][1] - right_t) < 0.01


def test_the_geometric_median_is_the_minimiser_of_the_summed_distances():
    """Newton's method with Weiszfeld's step as its fallback finds the point that minimises
    the summed distances (SciPy's optimiser from the same points), for a cluster with two far
    outliers, for points on a line (a singular Hessian off the line's middle) and when the
    median is one of the points (five of seven points coincide)."""
    from camcal.calibration.extrinsics import _geometric_median

    rng = np.random.default_rng(11)
    cluster = np.vstack([rng.normal(scale=1e-3, size=(10, 3)) + [0.1, -0.02, 0.6],
                         [[0.5, 0.4, 0.1], [-0.3, 0.2, 0.9]]])
    line = np.outer(np.array([0.0, 0.1, 0.15, 0.4, 1.0]), [1.0, 2.0, -1.0])
    at_point = np.vstack([np.tile([0.2, 0.3, 0.4], (5, 1)), [[1.0, 0, 0], [0, 1.0, 0]]])
    for P in (cluster, line, at_point):
        def cost(x, P=P):
            return float(np.linalg.norm(P - x, axis=1).sum())

        m = _geometric_median(P)
        best = minimize(cost, P.mean(axis=0), method="Nelder-Mead",
                        options={"xatol": 1e-12, "fatol": 1e-15, "maxiter": 20000})
        assert cost(m) <= best.fun + 1e-12
        assert np.linalg.norm(m - best.x) < 1e-6
