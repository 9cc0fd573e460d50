"""Benchmark of the linear calibration methods (issue 3): prints tables.

1. Synthetic data with 0.5 px Gaussian noise: DLT with and without Hartley normalisation, Zhang's
   closed form (and OpenCV's initCameraMatrix2D for reference), Tsai coplanar / non-coplanar.
2. VGG model house: DLT per view against the published P matrices.
3. Willson's Tsai data: camcal.tsai next to Willson's calibrated models.
4. Zhang 1998: closed form against Zhang's published values.

Run: ``python bench/linear.py [--trials N]`` (the data-set sections are skipped when
``../shared/datasets`` is absent).
"""

from __future__ import annotations

import argparse
import time
from pathlib import Path

import cv2
import numpy as np

from camcal.geometry.pose import Pose
from camcal.linear.dlt import decompose_projection, dlt
from camcal.linear.homography import homography
from camcal.linear.pose import pose_from_homography
from camcal.linear.tsai import TsaiSensor, _sensor_coords, _sensor_residual, tsai, tsai_parameters
from camcal.linear.zhang import zhang_distortion, zhang_intrinsics

DATASETS = Path(__file__).resolve().parents[2] / "shared" / "datasets"
NOISE = 0.5
K_TRUE = np.array([[820.0, 1.5, 330.0], [0.0, 790.0, 245.0], [0.0, 0.0, 1.0]])
IMAGE = (640, 480)


def project_pinhole(K, pose, X):
    Xc = pose.apply(X)
    return (Xc[:, :2] / Xc[:, 2:]) @ K[:2, :2].T + K[:2, 2]


def rot_err_deg(Ra, Rb):
    c = (np.trace(Ra @ Rb.T) - 1) / 2
    return np.degrees(np.arccos(np.clip(c, -1, 1)))


def table(title, header, rows):
    print(f"\n## {title}\n")
    widths = [max(len(str(h)), *(len(str(r[i])) for r in rows)) for i, h in enumerate(header)]
    print("| " + " | ".join(str(h).ljust(w) for h, w in zip(header, widths, strict=True)) + " |")
    print("|" + "|".join("-" * (w + 2) for w in widths) + "|")
    for r in rows:
        print("| " + " | ".join(str(c).ljust(w) for c, w in zip(r, widths, strict=True)) + " |")


def summarise(errs):
    """Median and 90th percentile of absolute errors, as a string."""
    e = np.abs(np.asarray(errs))
    return f"{np.median(e):.3g} / {np.percentile(e, 90):.3g}"


# --- 1. synthetic ---------------------------------------------------------------------------


def bench_dlt(rng, trials):
    offset = np.array([3000.0, -2000.0, 1000.0])  # world origin far from the points (mm)
    base = Pose.from_rvec([0.3, -0.2, 0.1], [100.0, -50.0, 2000.0])
    pose = Pose(base.R, base.t - base.R @ offset)
    rows = []
    for normalize in (True, False):
        e = {k: [] for k in ("fx", "fy", "cx", "cy", "skew", "rot", "t", "rms")}
        t0 = time.perf_counter()
        for _ in range(trials):
            X = rng.uniform(-500, 500, (50, 3)) + offset
            uv_true = project_pinhole(K_TRUE, pose, X)
            uv = uv_true + rng.normal(0, NOISE, uv_true.shape)
            Me = dlt(X, uv, normalize=normalize)
            K, est = decompose_projection(Me)
            for i, k in enumerate(("fx", "fy")):
                e[k].append(K[i, i] - K_TRUE[i, i])
            e["cx"].append(K[0, 2] - K_TRUE[0, 2])
            e["cy"].append(K[1, 2] - K_TRUE[1, 2])
            e["skew"].append(K[0, 1] - K_TRUE[0, 1])
            e["rot"].append(rot_err_deg(est.R, pose.R))
            e["t"].append(np.linalg.norm(est.t - pose.t) / np.linalg.norm(pose.t))
            q = np.c_[X, np.ones(len(X))] @ Me.T
            e["rms"].append(np.sqrt(np.mean(np.sum((q[:, :2] / q[:, 2:] - uv_true) ** 2, 1))))
        dt = (time.perf_counter() - t0) / trials * 1e3
        name = "DLT, Hartley-normalised" if normalize else "DLT, plain (lecture)"
        rows.append([name] + [summarise(e[k]) for k in e] + [f"{dt:.2f}"])
    return rows


def board_points():
    g = np.stack(np.meshgrid(np.arange(9.0), np.arange(6.0)), -1).reshape(-1, 2) * 30.0
    return g - g.mean(axis=0)


def board_poses(rng, n):
    poses = []
    for _ in range(n):
        axis = rng.normal(size=3)
        axis[2] *= 0.2
        rvec = axis / np.linalg.norm(axis) * np.radians(rng.uniform(20, 45))
        poses.append(Pose.from_rvec(rvec, [rng.uniform(-40, 40), rng.uniform(-30, 30), 400.0]))
    return poses


def bench_zhang(rng, trials):
    g = board_points()
    g3 = np.c_[g, np.zeros(len(g))]
    k_true = np.array([-0.25, 0.08])
    rows = []
    for label, n_views, with_dist in (
        ("Zhang closed form, 5 views", 5, False),
        ("Zhang closed form, 10 views", 10, False),
        ("Zhang closed form, 10 views, distorted data (k1 -0.25, k2 0.08)", 10, True),
    ):
        e = {k: [] for k in ("fx", "fy", "cx", "cy", "skew", "rot", "t", "rms")}
        ek, e_cv = [], []
        t0 = time.perf_counter()
        for _ in range(trials):
            poses = board_poses(rng, n_views)
            obs, ideal = [], []
            for p in poses:
                Xc = p.apply(g3)
                x = Xc[:, :2] / Xc[:, 2:]
                u_id = x @ K_TRUE[:2, :2].T + K_TRUE[:2, 2]
                if with_dist:
                    r2 = np.sum(x**2, 1)[:, None]
                    x = x * (1 + k_true[0] * r2 + k_true[1] * r2**2)
                u = x @ K_TRUE[:2, :2].T + K_TRUE[:2, 2] + rng.normal(0, NOISE, (len(x), 2))
                obs.append(u)
                ideal.append(u_id)
            Hs = [homography(g, u) for u in obs]
            K = zhang_intrinsics(Hs)
            est = [pose_from_homography(K, H) for H in Hs]
            for i, k in enumerate(("fx", "fy")):
                e[k].append(K[i, i] - K_TRUE[i, i])
            e["cx"].append(K[0, 2] - K_TRUE[0, 2])
            e["cy"].append(K[1, 2] - K_TRUE[1, 2])
            e["skew"].append(K[0, 1] - K_TRUE[0, 1])
            e["rot"].append(
                np.mean([rot_err_deg(a.R, b.R) for a, b in zip(est, poses, strict=True)])
            )
            e["t"].append(
                np.mean(
                    [
                        np.linalg.norm(a.t - b.t) / np.linalg.norm(b.t)
                        for a, b in zip(est, poses, strict=True)
                    ]
                )
            )
            e["rms"].append(
                np.sqrt(
                    np.mean(
                        [
                            np.mean(np.sum((project_pinhole(K, a, g3) - u) ** 2, 1))
                            for a, u in zip(est, ideal, strict=True)
                        ]
                    )
                )
            )
            if with_dist:
                k1 = zhang_distortion(K, est, [g] * n_views, obs)
                k0 = zhang_distortion(K_TRUE, poses, [g] * n_views, obs)
                ek.append(np.r_[k0 - k_true, k1 - k_true])
            else:
                Kcv = cv2.initCameraMatrix2D(
                    [g3.astype(np.float32)] * n_views, [u.astype(np.float32) for u in obs], IMAGE
                )
                e_cv.append([Kcv[0, 0] - K_TRUE[0, 0], Kcv[1, 1] - K_TRUE[1, 1]])
        dt = (time.perf_counter() - t0) / trials * 1e3
        rows.append([label] + [summarise(e[k]) for k in e] + [f"{dt:.2f}"])
        if with_dist:
            ek = np.array(ek)
            for label2, c in (
                ("given the true K and poses", 0),
                ("from the closed-form K, poses", 2),
            ):
                rows.append(
                    [f"  k1, k2 by eq. (13) {label2}: k1 err / k2 err"]
                    + [summarise(ek[:, c]), summarise(ek[:, c + 1])]
                    + ["-"] * 7
                )
        else:
            e_cv = np.array(e_cv)
            rows.append(
                [
                    f"  OpenCV initCameraMatrix2D, {n_views} views (pp = centre)",
                    summarise(e_cv[:, 0]),
                    summarise(e_cv[:, 1]),
                ]
                + ["-"] * 7
            )
    return rows


def tsai_project(X, pose, f, kappa1, cx, cy, sx, sensor):
    Xc = pose.apply(X)
    Xu, Yu = f * Xc[:, 0] / Xc[:, 2], f * Xc[:, 1] / Xc[:, 2]
    ru = np.hypot(Xu, Yu)
    rd = ru.copy()
    for _ in range(50):
        rd -= (rd * (1 + kappa1 * rd**2) - ru) / (1 + 3 * kappa1 * rd**2)
    s = rd / ru
    return np.c_[sx * Xu * s / sensor.dpx + cx, Yu * s / sensor.dpy + cy]


def bench_tsai(rng, trials):
    sensor = TsaiSensor(dx=0.0084, dy=0.0098, ncx=768, nfx=512)
    truth = dict(f=8.0, kappa1=-2.5e-3, cx=261.3, cy=247.8, sx=1.02)
    g = np.stack(np.meshgrid(np.arange(10.0), np.arange(10.0)), -1).reshape(-1, 2) * 20 + 10
    rows = []
    for label, coplanar in (
        ("Tsai non-coplanar (3 planes, 300 pts)", False),
        ("Tsai coplanar (100 pts, sx fixed)", True),
    ):
        if coplanar:
            X = np.c_[g, np.zeros(len(g))]
            pose = Pose.from_rvec([0.55, -0.3, 1.4], [70.0, -80.0, 300.0])
            tr = dict(truth, sx=1.0)
        else:
            X = np.vstack([np.c_[g * 0.8, np.full(len(g), z)] for z in (0.0, 40.0, 80.0)])
            pose = Pose.from_rvec([0.5, 0.05, 0.04], [-70.0, -60.0, 330.0])
            tr = truth
        uv_true = tsai_project(X, pose, sensor=sensor, **tr)
        fx_t = tr["f"] * tr["sx"] / sensor.dpx
        fy_t = tr["f"] / sensor.dpy
        e = {k: [] for k in ("fx", "fy", "cx", "cy", "a1", "rot", "t", "rms")}
        t0 = time.perf_counter()
        for _ in range(trials):
            uv = uv_true + rng.normal(0, NOISE, uv_true.shape)
            cam, est = tsai(X, uv, (512, 480), sensor=sensor)
            e["fx"].append(cam["fx"] - fx_t)
            e["fy"].append(cam["fy"] - fy_t)
            e["cx"].append(cam["cx"] - tr["cx"])
            e["cy"].append(cam["cy"] - tr["cy"])
            e["a1"].append(cam["a1"] / (tr["kappa1"] * tr["f"] ** 2) - 1)
            e["rot"].append(rot_err_deg(est.R, pose.R))
            e["t"].append(np.linalg.norm(est.t - pose.t) / np.linalg.norm(pose.t))
            e["rms"].append(np.sqrt(np.mean(np.sum((cam.project(X, est) - uv_true) ** 2, 1))))
        dt = (time.perf_counter() - t0) / trials * 1e3
        rows.append([label] + [summarise(e[k]) for k in e] + [f"{dt:.2f}"])
    return rows


# --- 2. VGG model house ---------------------------------------------------------------------


def bench_vgg():
    root = DATASETS / "vgg_model_house"
    if not root.is_dir():
        print("\n(vgg_model_house not available: skipped)")
        return
    X_all = np.loadtxt(root / "3D" / "house.p3d")
    nview = [
        line.split() for line in (root / "2D" / "house.nview-corners").read_text().splitlines()
    ]
    rows = []

    def proj(M, X):
        q = np.c_[X, np.ones(len(X))] @ M.T
        return q[:, :2] / q[:, 2:]

    for v in range(10):
        corners = np.loadtxt(root / "2D" / f"house.{v:03d}.corners")
        pairs = np.array([(i, int(r[v])) for i, r in enumerate(nview) if r[v] != "*"])
        X, uv = X_all[pairs[:, 0]], corners[pairs[:, 1]]
        P = np.loadtxt(root / "3D" / f"house.{v:03d}.P")
        M = dlt(X, uv)
        Mp = dlt(X, uv, normalize=False)
        Pn = P / np.linalg.norm(P) * np.sign(np.sum(P * M))
        res = np.linalg.norm(proj(M, X) - uv, axis=1)
        rows.append(
            [
                v,
                len(X),
                f"{np.sqrt(np.mean(res**2)):.3f}",
                f"{np.sqrt(np.mean(np.sum((proj(Mp, X) - uv) ** 2, 1))):.3f}",
                f"{np.sqrt(np.mean(np.sum((proj(P, X) - uv) ** 2, 1))):.3f}",
                f"{res.max():.2f}",
                f"{np.linalg.norm(M - Pn):.2e}",
                f"{np.abs(proj(M, X) - proj(P, X)).max():.3f}",
            ]
        )
    table(
        "VGG model house: DLT per view vs published P (pixels)",
        [
            "view",
            "points",
            "RMS DLT (norm.)",
            "RMS DLT (plain)",
            "RMS published P",
            "max resid. DLT",
            "|M - P| (unit norm)",
            "max |proj M - proj P|",
        ],
        rows,
    )


# --- 3. Willson ---------------------------------------------------------------------------


def rpy(R):
    return np.array(
        [np.arctan2(R[2, 1], R[2, 2]), np.arcsin(-R[2, 0]), np.arctan2(R[1, 0], R[0, 0])]
    )


def rpy_matrix(rx, ry, rz):
    sa, ca, sb, cb, sg, cg = np.sin(rx), np.cos(rx), np.sin(ry), np.cos(ry), np.sin(rz), np.cos(rz)
    return np.array(
        [
            [cb * cg, cg * sa * sb - ca * sg, sa * sg + ca * cg * sb],
            [cb * sg, sa * sb * sg + ca * cg, ca * sb * sg - cg * sa],
            [-sb, cb * sa, ca * cb],
        ]
    )


def willson_vector(f, k, cx, cy, sx, R, t):
    return np.concatenate([[f, k, cx, cy, sx], rpy(R), t])


def willson_cost_and_sigma(vec, X, uv, sensor, coplanar):
    """Willson's objective at ``vec`` and 1-sigma of each parameter (Gauss-Newton covariance)."""

    def res(v):
        Xd, Yd = _sensor_coords(uv, v[2], v[3], v[4], sensor)
        return _sensor_residual(v[0], v[1], Xd, Yd, X @ rpy_matrix(*v[5:8]).T + v[8:])

    free = [i for i in range(11) if not (coplanar and i == 4)]
    r0 = res(vec)
    J = np.empty((r0.size, len(free)))
    for j, i in enumerate(free):
        h = 1e-6 * max(abs(vec[i]), 1e-3)
        a, b = vec.copy(), vec.copy()
        a[i] += h
        b[i] -= h
        J[:, j] = (res(a) - res(b)) / (2 * h)
    s2 = r0 @ r0 / (r0.size - len(free))
    sig = np.full(11, np.nan)
    sig[free] = np.sqrt(np.diag(np.linalg.inv(J.T @ J)) * s2)
    return r0 @ r0, sig


def bench_willson():
    root = DATASETS / "tsai_willson_v3.0b3"
    if not root.is_dir():
        print("\n(tsai_willson_v3.0b3 not available: skipped)")
        return
    sensor = TsaiSensor(dx=0.023, dy=0.023, ncx=576, nfx=576)
    names = [
        "f (mm)",
        "kappa1 (1/mm^2)",
        "Cx (px)",
        "Cy (px)",
        "sx",
        "Rx (rad)",
        "Ry (rad)",
        "Rz (rad)",
        "Tx (mm)",
        "Ty (mm)",
        "Tz (mm)",
    ]
    cols, extra = {}, {}
    for name in ("cc", "ncc"):
        d = np.loadtxt(root / f"{name}_cd.dat")
        ref = np.loadtxt(root / "reference" / f"{name}_cpcc.dat")
        X, uv = d[:, :3], d[:, 3:]
        vref = np.concatenate([[ref[9], ref[10], ref[6], ref[7], ref[8]], ref[14:17], ref[11:14]])
        out = {}
        for objective in ("undistorted-sensor", "image"):
            t0 = time.perf_counter()
            cam, pose = tsai(
                X, uv, (576, 384), sensor=sensor, principal_point=(258, 204), objective=objective
            )
            dt = time.perf_counter() - t0
            p = tsai_parameters(cam, sensor)
            v = willson_vector(p.f, p.kappa1, p.cx, p.cy, p.sx, pose.R, pose.t)
            rms = np.sqrt(np.mean(np.sum((cam.project(X, pose) - uv) ** 2, 1)))
            out[objective] = (v, rms, dt)
        cost_ref, _ = willson_cost_and_sigma(vref, X, uv, sensor, name == "cc")
        cost, sig = willson_cost_and_sigma(
            out["undistorted-sensor"][0], X, uv, sensor, name == "cc"
        )
        cols[name] = (vref, out, sig)
        extra[name] = (cost_ref, cost)
    rows = []
    for i, n in enumerate(names):
        row = [n]
        for name in ("cc", "ncc"):
            vref, out, sig = cols[name]
            v = out["undistorted-sensor"][0]
            dev = (v[i] - vref[i]) / sig[i] if np.isfinite(sig[i]) and sig[i] > 0 else np.nan
            row += [
                f"{vref[i]:.8g}",
                f"{v[i]:.8g}",
                "fixed" if np.isnan(sig[i]) else f"{sig[i]:.2g}",
                "-" if np.isnan(dev) else f"{dev:+.2f}",
                f"{out['image'][0][i]:.8g}",
            ]
        rows.append(row)
    rows.append(
        ["RMS reproj. (px)"]
        + sum(
            (
                [
                    f"{_ref_rms(root, n, sensor):.4f}",
                    f"{cols[n][1]['undistorted-sensor'][1]:.4f}",
                    "",
                    "",
                    f"{cols[n][1]['image'][1]:.4f}",
                ]
                for n in ("cc", "ncc")
            ),
            [],
        )
    )
    rows.append(
        ["Willson objective (mm^2)"]
        + sum(([f"{extra[n][0]:.7g}", f"{extra[n][1]:.7g}", "", "", ""] for n in ("cc", "ncc")), [])
    )
    table(
        "Tsai on Willson's data: camcal.tsai vs Willson v3.0b3 (ccal_fo / nccal_fo)",
        [
            "parameter",
            "Willson cc",
            "camcal cc",
            "sigma",
            "dev/sigma",
            "camcal cc (image obj.)",
            "Willson ncc",
            "camcal ncc",
            "sigma",
            "dev/sigma",
            "camcal ncc (image obj.)",
        ],
        rows,
    )
    print(
        "\ncamcal columns: objective='undistorted-sensor' (Willson's error), start Cx, Cy = 258, "
        "204 as in Willson's programs; sigma: 1-sigma from the Gauss-Newton covariance of that "
        "objective at camcal's optimum; generator truth (PROVENANCE): ncc f 70, kappa1 -6e-4, "
        "Cx 262, Cy 212, sx 1, T (-100, -85, 2000), R (30, 1, 2) deg."
    )
    print(
        "times: "
        + ", ".join(
            f"{n} {o}: {cols[n][1][o][2] * 1e3:.0f} ms"
            for n in ("cc", "ncc")
            for o in ("undistorted-sensor", "image")
        )
    )


def _ref_rms(root, name, sensor):
    """RMS of Willson's reference model over the data (Tsai forward model)."""
    d = np.loadtxt(root / f"{name}_cd.dat")
    r = np.loadtxt(root / "reference" / f"{name}_cpcc.dat")
    pose = Pose(rpy_matrix(*r[14:17]), r[11:14])
    uv = tsai_project(d[:, :3], pose, r[9], r[10], r[6], r[7], r[8], sensor)
    return np.sqrt(np.mean(np.sum((uv - d[:, 3:]) ** 2, 1)))


# --- 4. Zhang 1998 --------------------------------------------------------------------------


def bench_zhang1998():
    root = DATASETS / "zhang1998"
    if not root.is_dir():
        print("\n(zhang1998 not available: skipped)")
        return
    board = np.loadtxt(root / "Model.txt").reshape(-1, 2)
    obs = [np.loadtxt(root / f"data{i}.txt").reshape(-1, 2) for i in range(1, 6)]
    Hs = [homography(board, u) for u in obs]
    K = zhang_intrinsics(Hs)
    est = [pose_from_homography(K, H) for H in Hs]
    k = zhang_distortion(K, est, [board] * 5, obs)
    pub_nodist = [867.307, 867.194, 0.05411, 299.159, 218.676, np.nan, np.nan]
    pub_dist = [832.5, 832.53, 0.204494, 303.959, 206.585, -0.228601, 0.190353]
    mine = [K[0, 0], K[1, 1], K[0, 1], K[0, 2], K[1, 2], k[0], k[1]]
    rows = [
        [
            n,
            f"{m:.4f}",
            f"{a:.4f}",
            f"{100 * (m / a - 1):+.2f} %"
            if n in ("fx", "fy")
            else f"{m - a:+.3f}"
            if np.isfinite(a)
            else "-",
            f"{b:.4f}",
        ]
        for n, m, a, b in zip(
            ["fx (alpha)", "fy (beta)", "skew (gamma)", "cx (u0)", "cy (v0)", "k1", "k2"],
            mine,
            pub_nodist,
            pub_dist,
            strict=True,
        )
    ]
    for r in rows[:2]:
        r[3] = f"{100 * (float(r[1]) / float(r[2]) - 1):+.2f} %"
    table(
        "Zhang 1998 data: closed form (5 views, before refinement) vs published",
        [
            "parameter",
            "camcal closed form",
            "Zhang pinhole (no dist.)",
            "diff",
            "Zhang with k1, k2 (refined)",
        ],
        rows,
    )


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--trials", type=int, default=100)
    ap.add_argument("--seed", type=int, default=0)
    args = ap.parse_args()
    rng = np.random.default_rng(args.seed)
    hdr = [
        "method",
        "fx err",
        "fy err",
        "cx err",
        "cy err",
        "skew err",
        "rot err (deg)",
        "t rel. err",
        "RMS vs truth (px)",
        "ms/call",
    ]
    print(
        f"# camcal linear calibration benchmark ({args.trials} trials, noise sigma {NOISE} px; "
        "cells: median / 90th percentile of |error|, pixels unless noted)"
    )
    table(
        "Synthetic DLT: K with skew 1.5, 50 points in a 1 m cube 2 m away, world origin 3.7 m off",
        hdr,
        bench_dlt(rng, args.trials),
    )
    table(
        "Synthetic Zhang: 9x6 board (240 x 150 mm) at 400 mm, 20-45 deg tilts",
        hdr,
        bench_zhang(rng, args.trials),
    )
    hdr_t = hdr.copy()
    hdr_t[5] = "a1 rel. err"
    table(
        "Synthetic Tsai (full refinement, image objective; skew 0 by model)",
        hdr_t,
        bench_tsai(rng, max(1, args.trials // 5)),
    )
    bench_vgg()
    bench_willson()
    bench_zhang1998()


if __name__ == "__main__":
    main()
