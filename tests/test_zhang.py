"""Zhang (2000) closed form: intrinsics, board poses and radial distortion from homographies."""

import cv2
import numpy as np
import pytest

from camcal.errors import DegenerateError, InputError
from camcal.geometry.pose import Pose
from camcal.linear.homography import homography
from camcal.linear.pose import pose_from_homography
from camcal.linear.zhang import radial_from_views, zhang_distortion, zhang_intrinsics

K_TRUE = np.array([[820.0, 3.5, 330.0], [0.0, 790.0, 245.0], [0.0, 0.0, 1.0]])
K0_TRUE = np.array([[820.0, 0.0, 330.0], [0.0, 790.0, 245.0], [0.0, 0.0, 1.0]])
K1K2 = np.array([-0.21, 0.06])


def project(K, pose, X, k=(0.0, 0.0)):
    Xc = pose.apply(np.c_[X, np.zeros(len(X))])
    x = Xc[:, :2] / Xc[:, 2:]
    r2 = np.sum(x**2, axis=1)
    x = x * (1 + k[0] * r2 + k[1] * r2**2)[:, None]
    return x @ K[:2, :2].T + K[:2, 2]


@pytest.fixture(scope="module")
def scene():
    g = 0.03 * np.stack(np.meshgrid(np.arange(9.0), np.arange(6.0)), -1).reshape(-1, 2)
    g -= g.mean(axis=0)
    rvecs = [
        [0.5, 0.1, 0.05],
        [-0.4, 0.3, -0.1],
        [0.1, -0.5, 0.3],
        [0.35, 0.35, 1.2],
        [-0.2, -0.3, -0.6],
    ]
    ts = [[0.02, 0.01, 0.6], [-0.03, 0.02, 0.7], [0, -0.02, 0.55], [0.01, 0, 0.65], [0, 0.03, 0.8]]
    poses = [Pose.from_rvec(r, t) for r, t in zip(rvecs, ts, strict=True)]
    return g, poses


def homs(K, g, poses):
    return [homography(g, project(K, p, g)) for p in poses]


def test_general_with_skew_three_views(scene):
    g, poses = scene
    K = zhang_intrinsics(homs(K_TRUE, g, poses[:3]))
    np.testing.assert_allclose(K, K_TRUE, rtol=1e-9, atol=1e-9 * 820)


def test_five_views_skew_recovered(scene):
    g, poses = scene
    K = zhang_intrinsics(homs(K_TRUE, g, poses))
    assert abs(K[0, 1] - 3.5) < 1e-8


def test_zero_skew_forced(scene):
    g, poses = scene
    K = zhang_intrinsics(homs(K0_TRUE, g, poses[:3]), zero_skew=True)
    assert K[0, 1] == 0.0
    np.testing.assert_allclose(K, K0_TRUE, rtol=1e-9, atol=1e-9 * 820)


def test_two_views_assume_zero_skew(scene):
    g, poses = scene
    K = zhang_intrinsics(homs(K0_TRUE, g, poses[:2]))
    assert K[0, 1] == 0.0
    np.testing.assert_allclose(K, K0_TRUE, rtol=1e-9, atol=1e-9 * 820)


def test_two_views_with_principal_point_keep_skew(scene):
    g, poses = scene
    K = zhang_intrinsics(homs(K_TRUE, g, poses[:2]), principal_point=K_TRUE[:2, 2])
    np.testing.assert_allclose(K, K_TRUE, rtol=1e-9, atol=1e-9 * 820)


def test_one_view_needs_principal_point(scene):
    g, poses = scene
    Hs = homs(K0_TRUE, g, poses[:1])
    K = zhang_intrinsics(Hs, principal_point=(330.0, 245.0))
    np.testing.assert_allclose(K, K0_TRUE, rtol=1e-9, atol=1e-9 * 820)
    K = zhang_intrinsics(Hs, image_size=(661, 491))
    np.testing.assert_allclose(K, K0_TRUE, rtol=1e-9, atol=1e-9 * 820)
    with pytest.raises(InputError, match="principal_point"):
        zhang_intrinsics(Hs)


def test_parallel_boards_degenerate(scene):
    g, poses = scene
    R = poses[0].R
    # same plane orientation: translations and rotations about the board normal only
    spin = [Pose.from_rvec([0, 0, a], [0, 0, 0]) for a in (0.0, 0.7, -1.1, 2.0)]
    par = [Pose(R @ s.R, poses[0].t + [0.05 * i, -0.02 * i, 0.1 * i]) for i, s in enumerate(spin)]
    with pytest.raises(DegenerateError, match="tilt the board"):
        zhang_intrinsics(homs(K_TRUE, g, par))


def test_fronto_parallel_single_view_degenerate(scene):
    g, _ = scene
    H = homs(K0_TRUE, g, [Pose.from_rvec([0, 0, 0.3], [0, 0, 0.6])])
    with pytest.raises(DegenerateError):
        zhang_intrinsics(H, principal_point=(330.0, 245.0))


def test_bad_homographies():
    with pytest.raises(InputError):
        zhang_intrinsics([])
    with pytest.raises(InputError, match="homographies\\[1\\]"):
        zhang_intrinsics([np.eye(3), np.eye(2)])
    with pytest.raises(InputError, match="NaN"):
        zhang_intrinsics([np.full((3, 3), np.nan)])


def test_pose_from_homography_exact(scene):
    g, poses = scene
    for p, H in zip(poses, homs(K_TRUE, g, poses), strict=True):
        est = pose_from_homography(K_TRUE, -3.7 * H)  # any scale and sign
        np.testing.assert_allclose(est.R, p.R, atol=1e-10)
        np.testing.assert_allclose(est.t, p.t, atol=1e-10)
        assert np.isclose(np.linalg.det(est.R), 1.0)


def test_pose_from_homography_vs_opencv_noisy(scene):
    g, poses = scene
    rng = np.random.default_rng(1)
    uv = project(K0_TRUE, poses[1], g) + rng.normal(0, 0.3, (len(g), 2))
    est = pose_from_homography(K0_TRUE, homography(g, uv))
    ok, rvec, tvec = cv2.solvePnP(np.c_[g, np.zeros(len(g))], uv, K0_TRUE, None)
    assert ok
    R_cv = cv2.Rodrigues(rvec)[0]
    assert np.linalg.norm(est.R @ R_cv.T - np.eye(3)) < 0.02
    assert np.linalg.norm(est.t - tvec.reshape(3)) < 0.01 * np.linalg.norm(tvec)


def test_zhang_distortion_exact(scene):
    g, poses = scene
    img = [project(K_TRUE, p, g, K1K2) for p in poses]
    k = zhang_distortion(K_TRUE, poses, [g] * len(poses), img)
    np.testing.assert_allclose(k, K1K2, rtol=1e-9)
    # 3-column object points are accepted too
    g3 = np.c_[g, np.zeros(len(g))]
    np.testing.assert_allclose(zhang_distortion(K_TRUE, poses, [g3] * 5, img), K1K2, rtol=1e-9)


def test_zhang_distortion_matches_opencv_convention(scene):
    g, poses = scene
    dist = np.array([K1K2[0], K1K2[1], 0.0, 0.0, 0.0])
    img = []
    for p in poses:
        uv, _ = cv2.projectPoints(np.c_[g, np.zeros(len(g))], p.rvec, p.t, K0_TRUE, dist)
        img.append(uv.reshape(-1, 2))
    np.testing.assert_allclose(zhang_distortion(K0_TRUE, poses, [g] * 5, img), K1K2, rtol=1e-9)


def test_the_stacked_radial_least_squares_is_zhang_distortion(scene):
    """radial_from_views (the calibration's own start, on checked input) is the least squares
    of zhang_distortion; both refuse points without radial spread."""
    g, poses = scene
    img = [project(K_TRUE, p, g, K1K2) for p in poses]
    g3 = np.c_[g, np.zeros(len(g))]
    R = np.stack([p.R for p in poses])
    t = np.stack([p.t for p in poses])
    np.testing.assert_array_equal(radial_from_views(K_TRUE, R, t, [g3] * 5, img),
                                  zhang_distortion(K_TRUE, poses, [g] * 5, img))
    centre = [np.tile(K_TRUE[:2, 2], (len(g), 1))] * 5
    on_axis = [np.zeros_like(g3)] * 5  # every point on the optical axis: r = 0
    with pytest.raises(DegenerateError, match="spread radially"):
        radial_from_views(K_TRUE, np.tile(np.eye(3), (5, 1, 1)), np.tile([0.0, 0, 1], (5, 1)),
                          on_axis, centre)


def test_zhang_distortion_bad_input(scene):
    g, poses = scene
    img = [project(K_TRUE, p, g) for p in poses]
    with pytest.raises(InputError, match="one of each per view"):
        zhang_distortion(K_TRUE, poses[:2], [g] * 3, img[:3])
    with pytest.raises(InputError, match="image_points\\[0\\] has 53"):
        zhang_distortion(K_TRUE, poses[:1], [g], [img[0][:-1]])


@pytest.mark.parametrize("pose_seed", [3, 11])
def test_planar_calibration_sigma_matches_the_spread_over_many_seeds(pose_seed):
    """The sigmas of a planar (Zhang-initialised) calibration against the spread of the
    estimates over 200 noise draws of the same views: the mean reported sigma within 15 % of
    the spread and the RMS of (estimate - truth) / sigma within 15 % of 1, for every free
    parameter. One seed and a 4-sigma bound let a covariance 3x too large pass; this fails
    it (sigma 73 % too large) as it fails one 3x too small."""
    import warnings

    import camcal
    from camcal.synth import observe, random_poses

    size = (1280, 960)
    truth = camcal.Camera("opencv4", K=[[1000, 0, 640], [0, 1000, 480], [0, 0, 1]],
                          dist=[-0.2, 0.08, 0.001, -0.0005], image_size=size)
    g = 0.03 * np.stack(np.meshgrid(np.arange(8.0), np.arange(6.0)), -1).reshape(-1, 2)
    obj = np.c_[g, np.zeros(len(g))]
    poses = random_poses(truth, obj, 8, seed=pose_seed)
    est, sig = [], []
    for seed in range(200):
        uvs = observe(truth, obj, poses, 0.3, seed=1000 + seed)
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            res = camcal.calibrate([obj] * 8, uvs, size, model="opencv4", reject=False)
        names = list(res.std)
        est.append([res.camera[n] for n in names])
        sig.append([res.std[n] for n in names])
    assert names == ["fx", "fy", "cx", "cy", "k1", "k2", "p1", "p2"]
    est, sig = np.array(est), np.array(sig)
    ratio = sig.mean(axis=0) / est.std(axis=0)
    z = (est - np.array([truth[n] for n in names])) / sig
    rms_z = np.sqrt(np.mean(z**2, axis=0))
    assert np.all(np.abs(ratio - 1.0) < 0.15), dict(zip(names, ratio.round(3), strict=True))
    assert np.all(np.abs(rms_z - 1.0) < 0.15), dict(zip(names, rms_z.round(3), strict=True))
    assert np.abs(z).max() < 5.0
