"""Hard rendered views for stress tests of target detection, with exact ground truth.

Four kinds, each a situation where real detectors lose boards or corners:

* ``"steep"``: a 13x12 chessboard tilted 60-75 degrees, seen through a lens with strong barrel
  distortion (OpenCV ``k1 = -0.38``), filling most of a 640x480 frame;
* ``"border"``: a 9x6 chessboard whose outer row or column of corners lies 2-5 px from the
  image border (its outer squares and quiet zone are cut by the frame);
* ``"low_contrast"``: a 9x6 chessboard printed grey on grey (35 grey levels of contrast) with
  noise of 2.5 grey levels and blur;
* ``"fisheye180"``: a 9x6 chessboard seen through an equidistant fisheye whose 180-degree
  field of view fills the frame's height, up to 65 degrees off axis (the compressed
  periphery), facing the camera within 40 degrees and 45-75 degrees across.
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np

from camcal.camera import Camera
from camcal.errors import InputError
from camcal.geometry import so3
from camcal.geometry.pose import Pose
from camcal.synth.render import Rendering, render
from camcal.synth.scene import in_image, random_poses
from camcal.targets import Target, parse

__all__ = ["HardSet", "hard_set", "KINDS"]

KINDS = ("steep", "border", "low_contrast", "fisheye180")


class HardSet(NamedTuple):
    """Rendered views of one hard kind.

    Attributes
    ----------
    kind : str
    camera : Camera
    target : Target
    poses : list of Pose
        ``cam_from_board`` per view.
    renderings : list of Rendering
        Image and true pixels per view.
    """

    kind: str
    camera: Camera
    target: Target
    poses: list
    renderings: list


def _pinhole_like(w: int, h: int, f: float, dist) -> Camera:
    K = np.array([[f, 0.0, (w - 1) / 2.0 + 2.0], [0.0, f, (h - 1) / 2.0 - 1.5], [0.0, 0.0, 1.0]])
    return Camera("opencv5", K=K, dist=dist, image_size=(w, h))


def _rotation(rng, tilt_deg, roll_deg=180.0) -> np.ndarray:
    tilt = np.deg2rad(rng.uniform(*tilt_deg))
    phi = rng.uniform(0.0, 2.0 * np.pi)
    axis = np.array([np.cos(phi), np.sin(phi), 0.0])
    roll = np.deg2rad(rng.uniform(-roll_deg, roll_deg))
    return so3.rotvec_to_matrix(np.array([0.0, 0.0, roll])) @ so3.rotvec_to_matrix(axis * tilt)


def _fit_distance(camera, X, R, ray, margin, lo=1e-3, hi=1e3, iters=60):
    """The smallest distance along ``ray`` at which the board (rotation ``R``, centred on the
    ray) still projects inside the image with ``margin`` px to spare; None if never."""
    w, h = camera.image_size
    centre = 0.5 * (X.min(axis=0) + X.max(axis=0))

    def fits(d):
        pose = Pose(R, ray / ray[2] * d - R @ centre)
        if np.any(pose.apply(X)[:, 2] <= 0):
            return False, pose
        return bool(np.all(in_image(camera.project(X, pose), (w, h), margin))), pose

    ok, _ = fits(hi)
    if not ok:
        return None
    for _ in range(iters):  # geometric bisection: the distance spans decades
        mid = np.sqrt(lo * hi)
        if fits(mid)[0]:
            hi = mid
        else:
            lo = mid
    return fits(hi)[1]


def _steep_poses(camera, t, n, rng, tilt=(60.0, 75.0), fill_min=0.6):
    X = t.object_points
    w, h = camera.image_size
    poses = []
    for _ in range(200 * n):
        if len(poses) == n:
            break
        R = _rotation(rng, tilt, roll_deg=45.0)
        px = np.array([(w - 1) / 2.0, (h - 1) / 2.0]) + rng.normal(0.0, [0.08 * w, 0.08 * h])
        ray = camera.unproject(px)
        pose = _fit_distance(camera, X, R, ray, margin=8.0)
        if pose is None:
            continue
        uv = camera.project(X, pose)
        span = (uv.max(axis=0) - uv.min(axis=0)) / np.array([w, h])
        if span.max() >= fill_min:
            poses.append(pose)
    if len(poses) < n:
        raise InputError(f"could not place {n} steep views of {t.spec} in the {w}x{h} image")
    return poses


def _border_poses(camera, t, n, rng):
    """Moderate tilts, then the board slid sideways until its outermost corner in one
    direction lies 2-5 px inside the image border."""
    X = t.object_points
    w, h = camera.image_size
    base = random_poses(camera, t, n, seed=int(rng.integers(2**31)), tilt_deg=(10.0, 40.0),
                        fill=(0.45, 0.6), margin_px=20.0)
    out = []
    for k, pose in enumerate(base):
        side = k % 4  # left, right, top, bottom
        axis = 0 if side < 2 else 1
        out_dir = 1.0 if side in (1, 3) else -1.0  # towards the chosen border
        gap = rng.uniform(2.0, 5.0)
        border = -0.5 if out_dir < 0 else (w if axis == 0 else h) - 0.5
        step = np.zeros(3)
        step[axis] = out_dir

        def outwardness(s, pose=pose, axis=axis, out_dir=out_dir, border=border, gap=gap,
                        step=step):
            # > 0 once the extreme corner is closer than ``gap`` to the border (or gone)
            uv = camera.project(X, Pose(pose.R, pose.t + s * step))
            if not np.all(np.isfinite(uv)):
                return 1.0
            e = uv[:, axis].max() if out_dir > 0 else uv[:, axis].min()
            return out_dir * (e - border) + gap

        lo, hi = 0.0, float(pose.t[2])
        for _ in range(80):
            mid = 0.5 * (lo + hi)
            if outwardness(mid) > 0:
                hi = mid
            else:
                lo = mid
        out.append(Pose(pose.R, pose.t + lo * step))
    return out


def _fisheye_poses(camera, t, n, rng, off_axis=(0.0, 65.0), size_deg=(45.0, 75.0)):
    """Boards anywhere in a wide field of view: centred ``off_axis`` degrees from the optical
    axis, their printed face towards the camera within 40 degrees, subtending ``size_deg``
    across the diagonal."""
    X = t.object_points
    w, h = camera.image_size
    centre = 0.5 * (X.min(axis=0) + X.max(axis=0))
    half_diag = 0.5 * float(np.linalg.norm(X.max(axis=0) - X.min(axis=0)))
    front = np.asarray(t.front_view, dtype=np.float64)
    poses = []
    for _ in range(300 * n):
        if len(poses) == n:
            break
        th = np.deg2rad(rng.uniform(*off_axis))
        ph = rng.uniform(0.0, 2.0 * np.pi)
        d = np.array([np.sin(th) * np.cos(ph), np.sin(th) * np.sin(ph), np.cos(th)])
        z = so3.rotvec_to_matrix(_perpendicular(d, rng) * np.deg2rad(rng.uniform(0, 40))) @ d
        x = np.cross(_perpendicular(z, rng), z)
        x /= np.linalg.norm(x)
        # about the target's own front view (an AprilGrid's z axis comes out of its face)
        R = np.stack([x, np.cross(z, x), z], axis=1) @ front
        dist = half_diag / np.tan(0.5 * np.deg2rad(rng.uniform(*size_deg)))
        pose = Pose(R, d * dist - R @ centre)
        if np.any(pose.apply(X)[:, 2] <= 0.05 * dist):
            continue
        if np.all(in_image(camera.project(X, pose), (w, h), 4.0)):
            poses.append(pose)
    if len(poses) < n:
        raise InputError(f"could not place {n} fisheye views of {t.spec}")
    return poses


def _perpendicular(d, rng) -> np.ndarray:
    v = np.cross(d, rng.normal(size=3))
    return v / np.linalg.norm(v)


def hard_set(kind: str, n_views: int = 10, seed: int = 0, blur_px: float = 0.8,
             bit_depth: int | None = 8, scale: int = 1) -> HardSet:
    """Render ``n_views`` hard views of one kind (see the module docstring).

    Parameters
    ----------
    kind : {"steep", "border", "low_contrast", "fisheye180"}
    n_views : int
    seed : int
        Seeds the poses and the noise; equal seeds give equal images.
    blur_px : float
        Gaussian blur of the optics, pixels.
    bit_depth : int or None
        Passed to :func:`~camcal.synth.render`.
    scale : int
        The same views rendered ``scale`` times larger (1280x960 for 2): the camera's focal
        lengths and image scaled (pixel centres as ``u' = scale (u + 0.5) - 0.5``), the blur
        too, the poses those of the 640x480 set; the detectors' ladder differs above 640 px.

    Returns
    -------
    HardSet

    Raises
    ------
    InputError
        Unknown kind or bad count.
    """
    if kind not in KINDS:
        raise InputError(f"unknown hard set {kind!r}; choose one of {', '.join(KINDS)}")
    if int(n_views) != n_views or n_views < 1:
        raise InputError(f"n_views must be a positive integer, got {n_views!r}")
    if isinstance(scale, bool) or int(scale) != scale or scale < 1:
        raise InputError(f"scale must be a positive integer, got {scale!r}")
    cam, t, poses, levels, noise = _scene(kind, n_views, seed)
    if scale != 1:
        cam = _scaled(cam, int(scale))
    rs: list[Rendering] = [
        render(cam, t, p, blur_px=blur_px * scale, noise=noise, seed=seed * 1000 + k,
               levels=levels, bit_depth=bit_depth)
        for k, p in enumerate(poses)
    ]
    return HardSet(kind, cam, t, poses, rs)


def _scene(kind: str, n_views: int, seed: int):
    """The 640x480 camera, target, poses, grey levels and noise of a hard set (not
    rendered)."""
    rng = np.random.default_rng(seed)
    w, h = 640, 480
    levels, noise = (25.0, 230.0, 110.0), 2.0
    if kind == "steep":
        cam = _pinhole_like(w, h, 0.72 * w, [-0.38, 0.16, 0.0006, -0.0004, -0.03])
        t = parse("chessboard:13x12:0.02")
        poses = _steep_poses(cam, t, n_views, rng)
    elif kind == "border":
        cam = _pinhole_like(w, h, 0.9 * w, [-0.15, 0.06, 0.0, 0.0, 0.0])
        t = parse("chessboard:9x6:0.025")
        poses = _border_poses(cam, t, n_views, rng)
    elif kind == "low_contrast":
        cam = _pinhole_like(w, h, 0.9 * w, [-0.12, 0.05, 0.0, 0.0, 0.0])
        t = parse("chessboard:9x6:0.025")
        poses = random_poses(cam, t, n_views, seed=int(rng.integers(2**31)),
                             tilt_deg=(10.0, 50.0), fill=(0.45, 0.75))
        levels, noise = (110.0, 145.0, 125.0), 2.5
    else:
        f = 0.5 * h / (0.5 * np.pi)  # equidistant: 90 degrees off axis at half the height
        K = np.array([[f, 0.0, (w - 1) / 2.0], [0.0, f, (h - 1) / 2.0], [0.0, 0.0, 1.0]])
        cam = Camera("fisheye", K=K, dist=[0.0, 0.0, 0.0, 0.0], image_size=(w, h))
        t = parse("chessboard:9x6:0.025")
        poses = _fisheye_poses(cam, t, n_views, rng)
    return cam, t, poses, levels, noise


def _scaled(cam: Camera, s: int) -> Camera:
    """The camera with an image ``s`` times larger: pixel ``u`` becomes ``s (u + 0.5) - 0.5``
    (the hard sets' models keep their distortion in normalised coordinates)."""
    K = cam.K.copy()
    K[:2, :2] *= s
    K[:2, 2] = s * (K[:2, 2] + 0.5) - 0.5
    w, h = cam.image_size
    return Camera(cam.model, K=K, dist=cam.dist, image_size=(w * s, h * s))
