"""Linear calibration on published data sets (skipped when ../shared/datasets is absent).

- vgg_model_house: DLT per view against VGG's published P matrices.
- tsai_willson_v3.0b3: tsai() against Willson's calibrated models (coplanar and non-coplanar).
- zhang1998: Zhang's closed form against his published calibration.
Each data set's PROVENANCE.md documents the files and the reference values used here.
"""

from pathlib import Path

import numpy as np
import pytest
from _shared_data import dataset

from camcal.linear.dlt import compose_projection, decompose_projection, dlt
from camcal.linear.homography import homography
from camcal.linear.tsai import TsaiSensor, tsai, tsai_parameters
from camcal.linear.zhang import zhang_intrinsics


def project(M, X):
    p = np.c_[X, np.ones(len(X))] @ M.T
    return p[:, :2] / p[:, 2:]


def rms(a, b):
    return float(np.sqrt(np.mean(np.sum((a - b) ** 2, axis=1))))


# --- VGG model house ------------------------------------------------------------------------


def house_view(root: Path, v: int):
    X = np.loadtxt(root / "3D" / "house.p3d")
    corners = np.loadtxt(root / "2D" / f"house.{v:03d}.corners")
    rows = [line.split() for line in (root / "2D" / "house.nview-corners").read_text().splitlines()]
    pairs = [(i, int(r[v])) for i, r in enumerate(rows) if r[v] != "*"]
    i3, i2 = np.array(pairs).T
    return X[i3], corners[i2], np.loadtxt(root / "3D" / f"house.{v:03d}.P")


@pytest.mark.parametrize("view", range(10))
def test_vgg_house_dlt_matches_published_p(view):
    X, uv, P = house_view(dataset("vgg_model_house"), view)
    M = dlt(X, uv)
    Pn = P / np.linalg.norm(P)
    Pn *= np.sign(np.sum(Pn * M))
    # unit norm, same sign: the entries agree to ~1e-3 (the published P was refined further)
    assert np.linalg.norm(M - Pn) < 2.5e-3
    # per-point image distance between the two cameras, well below the measurement noise
    assert np.max(np.linalg.norm(project(M, X) - project(P, X), axis=1)) < 0.6
    r_dlt, r_pub = rms(project(M, X), uv), rms(project(P, X), uv)
    assert 0.35 < r_dlt < 0.9  # PROVENANCE: 0.39-0.84 px with a few 9-12 px outliers
    assert r_dlt < 1.01 * r_pub
    # VGG's world frame is left-handed relative to the camera's (det P[:, :3] < 0 with every
    # point at positive depth), so no K [R | t] with det R = +1 puts the house in front.
    # Mirroring the world (z -> -z) makes it right-handed; then the decomposition does.
    assert np.linalg.det(P[:, :3]) < 0 and np.all(np.c_[X, np.ones(len(X))] @ M[2] > 0)
    mirror = np.diag([1.0, 1.0, -1.0, 1.0])
    K, pose = decompose_projection(M @ mirror)
    assert K[0, 0] > 0 and K[1, 1] > 0
    assert np.all(pose.apply(X * [1.0, 1.0, -1.0])[:, 2] > 0)
    Mk = compose_projection(K, pose) @ mirror
    np.testing.assert_allclose(Mk / np.linalg.norm(Mk), M, atol=1e-12)


# --- Tsai / Willson -------------------------------------------------------------------------

WILLSON_SENSOR = TsaiSensor(dx=0.023, dy=0.023, ncx=576, nfx=576)  # Photometrics Star I
WILLSON_IMAGE = (576, 384)


def rpy(R):
    """Willson's angles for R = Rz(Rz) Ry(Ry) Rx(Rx)."""
    rx = np.arctan2(R[2, 1], R[2, 2])
    return np.array([rx, np.arcsin(-R[2, 0]), np.arctan2(R[1, 0], R[0, 0])])


def willson(name: str):
    root = dataset("tsai_willson_v3.0b3")
    data = np.loadtxt(root / f"{name}_cd.dat")
    ref = np.loadtxt(root / "reference" / f"{name}_cpcc.dat")
    # model file: Ncx Nfx dx dy dpx dpy Cx Cy sx f kappa1 Tx Ty Tz Rx Ry Rz p1 p2
    return data[:, :3], data[:, 3:], ref


@pytest.fixture(scope="module", params=["cc", "ncc"])
def willson_fit(request):
    X, uv, ref = willson(request.param)
    # Willson's programs start from Cx, Cy = 258, 204 for this camera
    cam, pose = tsai(X, uv, WILLSON_IMAGE, sensor=WILLSON_SENSOR, principal_point=(258, 204),
                     objective="undistorted-sensor")
    return request.param, X, uv, ref, cam, pose


def test_willson_reproduced(willson_fit):
    name, X, uv, ref, cam, pose = willson_fit
    p = tsai_parameters(cam, WILLSON_SENSOR)
    assert abs(p.kappa1 / ref[10] - 1) < 0.01
    assert abs(p.cx - ref[6]) < 0.6 and abs(p.cy - ref[7]) < 0.3
    assert np.abs(rpy(pose.R) - ref[14:17]).max() < 2e-4
    assert np.abs(pose.t[:2] - ref[11:13]).max() < 0.5  # mm
    if name == "ncc":
        assert abs(p.f / ref[9] - 1) < 2.5e-3  # f 69.97 mm
        assert abs(pose.t[2] / ref[13] - 1) < 2.5e-3  # Tz 1999.8 mm
        assert abs(p.sx - ref[8]) < 2e-5
    else:
        # coplanar: f and Tz are poorly separated at this noise level (PROVENANCE), their
        # ratio is well determined; sx is fixed at 1
        assert abs(p.f / ref[9] - 1) < 0.02
        assert abs((p.f / pose.t[2]) / (ref[9] / ref[13]) - 1) < 1e-4
        assert p.sx == 1.0
    # the reference models reproduce the data to 0.11 / 0.09 px RMS (PROVENANCE); so do we
    assert rms(cam.project(X, pose), uv) < (0.111 if name == "cc" else 0.090)


def test_willson_cost_not_above_reference(willson_fit):
    """Same objective as Willson's lmdif; our minimum must be at least as low as his."""
    from camcal.linear.tsai import _sensor_coords, _sensor_residual

    name, X, uv, ref, cam, pose = willson_fit
    sa, ca = np.sin(ref[14]), np.cos(ref[14])
    sb, cb = np.sin(ref[15]), np.cos(ref[15])
    sg, cg = np.sin(ref[16]), np.cos(ref[16])
    R = np.array([
        [cb * cg, cg * sa * sb - ca * sg, sa * sg + ca * cg * sb],
        [cb * sg, sa * sb * sg + ca * cg, ca * sb * sg - cg * sa],
        [-sb, cb * sa, ca * cb],
    ])
    Xd, Yd = _sensor_coords(uv, ref[6], ref[7], ref[8], WILLSON_SENSOR)
    cost_ref = np.sum(_sensor_residual(ref[9], ref[10], Xd, Yd, X @ R.T + ref[11:14]) ** 2)
    p = tsai_parameters(cam, WILLSON_SENSOR)
    Xd, Yd = _sensor_coords(uv, p.cx, p.cy, p.sx, WILLSON_SENSOR)
    cost = np.sum(_sensor_residual(p.f, p.kappa1, Xd, Yd, pose.apply(X)) ** 2)
    assert cost <= cost_ref * (1 + 1e-9)


# --- Zhang 1998 -----------------------------------------------------------------------------


def test_zhang1998_closed_form_near_published():
    root = dataset("zhang1998")
    board = np.loadtxt(root / "Model.txt").reshape(-1, 2)
    Hs = [homography(board, np.loadtxt(root / f"data{i}.txt").reshape(-1, 2)) for i in range(1, 6)]
    K = zhang_intrinsics(Hs)
    # Zhang's published pinhole calibration (reference/all-calibration-results.txt, no
    # distortion): alpha 867.307, beta 867.194, gamma 0.05411, u0 299.159, v0 218.676.
    assert abs(K[0, 0] / 867.307 - 1) < 0.01
    assert abs(K[1, 1] / 867.194 - 1) < 0.01
    assert abs(K[0, 2] - 299.159) < 5 and abs(K[1, 2] - 218.676) < 5
    assert abs(K[0, 1]) < 1.0
