"""Synthetic calibration scenes: plausible board poses and exact (optionally noisy) observations.

The poses are ``cam_from_board`` (``X_cam = R X_board + t``), the same convention as
``cv2.calibrateCamera``'s ``rvecs``/``tvecs``. At ``R = I`` the board's x axis runs to the right
of the image and its y axis down, so the camera sees the board's front face, unmirrored.
"""

from __future__ import annotations

import numpy as np

from camcal._checks import as_points
from camcal.camera import Camera
from camcal.errors import DegenerateError, InputError
from camcal.geometry import so3
from camcal.geometry.pose import Pose
from camcal.targets import Target, parse

__all__ = ["board_points", "random_poses", "observe", "in_image", "wide_angle_views"]


def board_points(nx: int = 10, ny: int = 7, step: float = 0.03) -> np.ndarray:
    """The ``(nx * ny, 3)`` inner corners of a chessboard on the plane ``z = 0`` (the target's
    unit, ``x`` fastest), as ``camcal.targets.parse(f"chessboard:{nx}x{ny}:{step}")`` orders
    them: the board of the synthetic scenes in the tests and benchmarks.

    Raises
    ------
    InputError
        A board size or square size the target grammar refuses.
    """
    return parse(f"chessboard:{int(nx)}x{int(ny)}:{float(step)!r}").object_points.copy()


def in_image(uv: np.ndarray, image_size: tuple[int, int], margin: float = 0.0) -> np.ndarray:
    """Which pixels lie inside the image, ``margin`` pixels away from its border.

    Pixel ``(0, 0)`` is the centre of the top-left pixel, so the image covers
    ``[-0.5, w - 0.5] x [-0.5, h - 0.5]``.

    Parameters
    ----------
    uv : (..., 2) array
        Pixels; NaN counts as outside.
    image_size : (width, height)
    margin : float
        Pixels.

    Returns
    -------
    (...,) bool array
    """
    w, h = image_size
    u, v = uv[..., 0], uv[..., 1]
    with np.errstate(invalid="ignore"):
        return (
            (u >= -0.5 + margin)
            & (u <= w - 0.5 - margin)
            & (v >= -0.5 + margin)
            & (v <= h - 0.5 - margin)
        )


def _check_camera(camera) -> tuple[int, int]:
    if not isinstance(camera, Camera):
        raise InputError(f"camera must be a camcal.Camera, got {type(camera).__name__}")
    if camera.image_size is None:
        raise InputError("the camera needs an image_size (width, height) to place boards in view")
    return camera.image_size


def _tilt_rotation(rng: np.random.Generator, tilt_deg: tuple[float, float], roll_deg: float):
    """Rotation: tilt about a random in-plane axis, then a roll about the optical axis."""
    tilt = np.deg2rad(rng.uniform(*tilt_deg))
    phi = rng.uniform(0.0, 2.0 * np.pi)
    axis = np.array([np.cos(phi), np.sin(phi), 0.0])
    roll = np.deg2rad(rng.uniform(-roll_deg, roll_deg))
    R_tilt = so3.rotvec_to_matrix(axis * tilt)
    R_roll = so3.rotvec_to_matrix(np.array([0.0, 0.0, roll]))
    return R_roll @ R_tilt


def _cell_centres(n_views: int, rng: np.random.Generator, w: int, h: int, margin_frac: float):
    """Target image positions for the board centres, stratified over a 3x3 grid of cells so that
    the views together cover the whole image (corners too), jittered within each cell."""
    cells = [(i, j) for j in range(3) for i in range(3)]
    order = rng.permutation(len(cells))
    out = np.empty((n_views, 2))
    for k in range(n_views):
        i, j = cells[order[k % len(cells)]]
        fx = (i + rng.uniform(0.1, 0.9)) / 3.0
        fy = (j + rng.uniform(0.1, 0.9)) / 3.0
        fx = margin_frac + (1.0 - 2.0 * margin_frac) * fx
        fy = margin_frac + (1.0 - 2.0 * margin_frac) * fy
        out[k] = (fx * (w - 1), fy * (h - 1))
    return out


def random_poses(
    camera: Camera,
    object_points,
    n_views: int,
    seed: int = 0,
    tilt_deg: tuple[float, float] = (10.0, 50.0),
    roll_deg: float = 30.0,
    fill: tuple[float, float] = (0.35, 0.7),
    margin_px: float = 10.0,
    min_visible: float = 1.0,
    max_tries: int = 500,
) -> list[Pose]:
    """Random but plausible ``cam_from_board`` poses of a target that cover the image.

    Each view tilts the board by ``tilt_deg`` about a random axis in its plane, rolls it about
    the optical axis, and places its centre on the ray through a pixel drawn from a 3x3
    stratification of the image (so that a few views already reach every region, which the
    distortion estimate needs). The distance makes the board span ``fill`` of the image
    diagonal. A candidate pose is kept only when at least ``min_visible`` of the points project
    inside the image, ``margin_px`` from its border, and in front of the camera.

    Parameters
    ----------
    camera : Camera
        Must have an ``image_size``. Any lens model (placement uses ``camera.unproject``).
    object_points : (n, 3) array or Target
        Target points in the board frame (usually ``z = 0``), any unit. A :class:`Target`
        also sets the facing: poses are tilted away from ``target.front_view`` so the camera
        sees the printed side (Kalibr's AprilGrid has its z axis towards the viewer); with
        ``min_visible=1`` its whole printed outline must then be in the image too.
    n_views : int
        Number of poses.
    seed : int
        Seed of the random generator; equal seeds give equal poses.
    tilt_deg : (low, high)
        Range of the angle between the board normal and the optical axis, degrees.
    roll_deg : float
        The roll about the optical axis is uniform in ``[-roll_deg, roll_deg]``, degrees.
    fill : (low, high)
        Range of the board's apparent size as a fraction of the image diagonal.
    margin_px : float
        Minimum distance of a visible point from the image border, pixels.
    min_visible : float in (0, 1]
        Fraction of the points that must be in view (1.0: the whole board).
    max_tries : int
        Candidate poses per view before giving up.

    Returns
    -------
    list of Pose
        ``n_views`` poses ``cam_from_board``.

    Raises
    ------
    InputError
        Bad arguments.
    DegenerateError
        No pose satisfying the constraints was found for some view (board too big for the
        image at the requested ``fill``, or a field of view too narrow): relax ``fill``,
        ``margin_px`` or ``min_visible``.
    """
    w, h = _check_camera(camera)
    front = np.eye(3)
    outline = np.zeros((0, 3))
    if isinstance(object_points, Target):
        front = object_points.front_view
        if min_visible >= 1.0:
            x0, y0, x1, y1 = object_points.outline
            outline = np.array([[x0, y0, 0], [x1, y0, 0], [x1, y1, 0], [x0, y1, 0]], float)
        object_points = object_points.object_points
    X = as_points(object_points, 3, "object_points").reshape(-1, 3)
    if X.shape[0] < 1:
        raise InputError("object_points is empty; give the target's (n, 3) points")
    if int(n_views) != n_views or n_views < 1:
        raise InputError(f"n_views must be a positive integer, got {n_views!r}")
    if not (0.0 < min_visible <= 1.0):
        raise InputError(f"min_visible must be in (0, 1], got {min_visible}")
    if not (0.0 <= tilt_deg[0] <= tilt_deg[1] < 90.0):
        raise InputError(f"tilt_deg must be (low, high) with 0 <= low <= high < 90, got {tilt_deg}")
    if not (0.0 < fill[0] <= fill[1]):
        raise InputError(f"fill must be (low, high) with 0 < low <= high, got {fill}")
    n_views = int(n_views)
    rng = np.random.default_rng(seed)
    centre = 0.5 * (X.min(axis=0) + X.max(axis=0))
    size = float(np.linalg.norm(X.max(axis=0) - X.min(axis=0)))
    if size <= 0:
        raise InputError("object_points are all the same point; a target needs an extent")
    f = 0.5 * (camera.params[0] + camera.params[1])
    diag = float(np.hypot(w, h))
    targets = _cell_centres(n_views, rng, w, h, margin_frac=0.15)
    poses = []
    for k in range(n_views):
        pose = None
        frac_hi = fill[1]
        for attempt in range(max_tries):
            # After repeated failures drift the target pixel towards the centre and shrink the
            # board, so that narrow or strongly distorted cameras still get a pose.
            shrink = min(1.0, attempt / (0.5 * max_tries))
            px = (1.0 - shrink) * targets[k] + shrink * np.array([(w - 1) / 2.0, (h - 1) / 2.0])
            px = px + rng.normal(0.0, 0.02 * diag, 2) * (attempt > 0)
            lo = fill[0] * (1.0 - 0.5 * shrink)
            frac = rng.uniform(lo, max(lo, frac_hi * (1.0 - 0.5 * shrink)))
            ray = camera.unproject(px)
            if not np.all(np.isfinite(ray)) or ray[2] <= 0:
                continue
            R = _tilt_rotation(rng, tilt_deg, roll_deg) @ front
            dist = f * size / (frac * diag)
            P = ray / ray[2] * dist
            t = P - R @ centre
            cand = Pose(R, t)
            uv = camera.project(X, cand)
            ok = in_image(uv, (w, h), margin_px)
            if np.mean(ok) >= min_visible - 1e-12 and (
                outline.shape[0] == 0 or np.all(in_image(camera.project(outline, cand), (w, h)))
            ):
                pose = cand
                break
        if pose is None:
            raise DegenerateError(
                f"random_poses: no pose for view {k} kept {min_visible:.0%} of the {X.shape[0]} "
                f"points inside the {w}x{h} image after {max_tries} tries; lower fill={fill}, "
                f"margin_px={margin_px} or min_visible={min_visible}"
            )
        poses.append(pose)
    return poses


def observe(
    camera: Camera,
    object_points,
    poses,
    noise_px: float = 0.0,
    seed: int = 0,
    allow_outside: bool = False,
) -> list[np.ndarray]:
    """Project a target at each pose: the exact pixels plus optional Gaussian noise.

    Parameters
    ----------
    camera : Camera
    object_points : (n, 3) array
        Board-frame points.
    poses : Pose or sequence of Pose
        ``cam_from_board`` per view.
    noise_px : float
        Standard deviation of the isotropic Gaussian noise added to each coordinate, pixels.
    seed : int
        Seed of the noise generator.
    allow_outside : bool
        Keep points that project outside the image (or outside the model's domain, which give
        NaN). When False such a point raises.

    Returns
    -------
    list of (n, 2) arrays
        Pixels per view (OpenCV convention: ``(0, 0)`` is the centre of the top-left pixel).

    Raises
    ------
    InputError
        Bad arguments; a point outside the image when ``allow_outside`` is False.
    """
    if isinstance(object_points, Target):
        object_points = object_points.object_points
    X = as_points(object_points, 3, "object_points").reshape(-1, 3)
    if isinstance(poses, Pose):
        poses = [poses]
    poses = list(poses)
    if not all(isinstance(p, Pose) for p in poses):
        raise InputError("poses must be camcal.Pose objects (cam_from_board), one per view")
    if not (np.isfinite(noise_px) and noise_px >= 0):
        raise InputError(f"noise_px must be a finite non-negative number, got {noise_px}")
    if not allow_outside:
        size = _check_camera(camera)
    rng = np.random.default_rng(seed)
    out = []
    for k, pose in enumerate(poses):
        uv = camera.project(X, pose)
        if not allow_outside:
            inside = in_image(uv, size)
            if not np.all(inside):
                raise InputError(
                    f"view {k}: {int(np.count_nonzero(~inside))} of {X.shape[0]} points fall "
                    f"outside the {size[0]}x{size[1]} image or behind the camera; "
                    "choose other poses or pass allow_outside=True"
                )
        if noise_px > 0:
            uv = uv + rng.normal(0.0, noise_px, uv.shape)
        out.append(uv)
    return out


def wide_angle_views(camera: Camera, fov_deg: float, n_views: int = 20, seed: int = 0,
                     noise: float = 0.3, within_fov: bool = True):
    """Views of a 10x7 board of 4 cm squares all around a wide-angle lens, a third of them near
    the rim of its field of view (80-98 % of the half angle), each tilted 10-40 degrees and
    rolled at random, 0.35-0.6 target units away.

    Only the corners inside the image are observed (partial views), and with ``within_fov``
    only those within ``fov_deg / 2`` of the optical axis; a view needs 30 of them.

    Parameters
    ----------
    camera : Camera
        The truth (with an image size).
    fov_deg : float
        Full field of view the views fill, degrees.
    n_views, seed : int
    noise : float
        Gaussian pixel noise, pixels per coordinate.
    within_fov : bool

    Returns
    -------
    object_points : list of (n_i, 3) arrays
    pixels : list of (n_i, 2) arrays
    """
    size = np.array(_check_camera(camera))
    th = np.radians(fov_deg / 2)
    obj = board_points(10, 7, 0.04)
    obj[:, :2] -= obj[:, :2].mean(axis=0)
    rng = np.random.default_rng(seed)
    objs, uvs = [], []
    while len(objs) < n_views:
        rim = len(objs) % 3 == 0
        ang = th * (rng.uniform(0.8, 0.98) if rim else np.sqrt(rng.uniform()))
        az = rng.uniform(0, 2 * np.pi)
        d = np.array([np.sin(ang) * np.cos(az), np.sin(ang) * np.sin(az), np.cos(ang)])
        x = np.cross([0.0, 0.0, 1.0] if abs(d[2]) < 0.9 else [1.0, 0.0, 0.0], d)
        x /= np.linalg.norm(x)
        R = np.column_stack([x, np.cross(d, x), d])
        R = R @ so3.exp(rng.normal(0, 1, 3) * np.radians(rng.uniform(10, 40)) / np.sqrt(3))
        R = R @ so3.exp([0.0, 0.0, rng.uniform(-np.pi, np.pi)])
        pose = Pose(R, d * rng.uniform(0.35, 0.6))
        uv = camera.project(obj, pose)
        ok = np.isfinite(uv).all(1) & np.all((uv > 0) & (uv < size - 1), axis=1)
        if within_fov:
            Xc = pose.apply(obj)
            off = np.arccos(np.clip(Xc[:, 2] / np.linalg.norm(Xc, axis=1), -1, 1))
            ok &= off <= th
        if ok.sum() >= 30:
            objs.append(obj[ok])
            uvs.append(uv[ok] + rng.normal(0, noise, (ok.sum(), 2)))
    return objs, uvs
