"""Synthetic videos of a hand-held board, with exact per-frame truth.

:func:`board_video` renders what a person calibrating a camera records: the board carried
between random poses (smooth motion), long stretches where it is held still, fronto-parallel,
in the middle of the image (as people do), stretches where it is out of view, and motion blur
on part of the moving frames. Every frame is rendered by :func:`camcal.synth.render` (exact
area integration) at its pose; a blurred frame is then convolved with a line of ``L`` pixels
along the board's image motion at that frame, centred on it, so that the truth (the corners
projected at the frame's pose) is the centre of each streak. The video is written with
OpenCV's ``VideoWriter``: FFV1 (lossless) by default, so a test can compare corners exactly;
``"mp4v"`` or ``"MJPG"`` for a lossy capture.

:func:`images_to_video` turns a list of images into a video holding each for ``hold`` frames,
as a hand-held capture of those views would.
"""

from __future__ import annotations

import math
import os
from typing import NamedTuple

import cv2
import numpy as np

from camcal.camera import Camera
from camcal.errors import InputError
from camcal.geometry.pose import Pose
from camcal.geometry.so3 import matrix_to_rotvec, rotvec_to_matrix
from camcal.synth.render import render
from camcal.synth.scene import in_image, random_poses
from camcal.targets import parse

__all__ = ["VideoTruth", "board_video", "images_to_video", "motion_kernel"]


class VideoTruth(NamedTuple):
    """The truth of a synthetic video, per frame.

    Attributes
    ----------
    camera : Camera
    target : str
        Spec of the board.
    poses : list of Pose or None
        ``cam_from_board`` of each frame (None where the board is out of view).
    pixels : (n_frames, n_points, 2) array
        True pixel of every board point (NaN where the board is out of view).
    present : (n_frames,) bool array
        The board is in view.
    full : (n_frames,) bool array
        Every board point is inside the image, 10 px from its border.
    blur : (n_frames,) array
        Length of the motion streak, pixels (0: sharp).
    held : (n_frames,) bool array
        Frames of a held, fronto-parallel, central stretch.
    fps : float
    path : str
        The video written.
    """

    camera: Camera
    target: str
    poses: list
    pixels: np.ndarray
    present: np.ndarray
    full: np.ndarray
    blur: np.ndarray
    held: np.ndarray
    fps: float
    path: str


def motion_kernel(length: float, angle_deg: float) -> np.ndarray:
    """A normalised line kernel: ``length`` pixels along ``angle_deg`` (image x right, y
    down), centred, drawn with bilinear weights (so its centroid is exactly the centre)."""
    half = int(math.ceil(length / 2.0)) + 2
    k = np.zeros((2 * half + 1, 2 * half + 1), np.float64)
    n = max(8, int(math.ceil(8 * length)))
    s = (np.arange(n) + 0.5) / n * length - length / 2.0
    a = math.radians(angle_deg)
    u, v = half + s * math.cos(a), half + s * math.sin(a)
    u0, v0 = np.floor(u).astype(int), np.floor(v).astype(int)
    fu, fv = u - u0, v - v0
    for du, dv, wgt in ((0, 0, (1 - fu) * (1 - fv)), (1, 0, fu * (1 - fv)),
                        (0, 1, (1 - fu) * fv), (1, 1, fu * fv)):
        np.add.at(k, (v0 + dv, u0 + du), wgt)
    return (k / k.sum()).astype(np.float32)


def _slerp(a: Pose, b: Pose, s: float) -> Pose:
    """Pose between ``a`` (s = 0) and ``b`` (s = 1): rotation along the geodesic, translation
    along the line."""
    rel = matrix_to_rotvec(b.R @ a.R.T)
    return Pose(rotvec_to_matrix(s * rel) @ a.R, (1 - s) * a.t + s * b.t)


def _ease(s: np.ndarray) -> np.ndarray:
    return 0.5 - 0.5 * np.cos(np.pi * s)  # a hand starts and stops smoothly


def _held_pose(camera: Camera, t, fill: float = 0.5) -> Pose:
    """The board fronto-parallel with its centre on the optical axis, spanning ``fill`` of
    the image width."""
    w, _ = camera.image_size
    fx = camera.K[0, 0]
    x0, y0, x1, y1 = t.outline
    z = fx * (x1 - x0) / (fill * w)
    c = np.array([(x0 + x1) / 2, (y0 + y1) / 2, 0.0])
    R = np.asarray(t.front_view, dtype=np.float64)
    return Pose(R, np.array([0.0, 0.0, z]) - R @ c)


def _script(n: int, rng, empty_fraction: float, held_fraction: float) -> list[tuple[str, int]]:
    """Segments ``(kind, length)``: ``move``, ``held`` and ``empty``, adding up to ``n``."""
    n_empty = int(round(empty_fraction * n))
    n_held = int(round(held_fraction * n))
    n_move = n - n_empty - n_held
    if 0 < n_move < 4 or n_move < 0:
        raise InputError(f"{n} frames leave {n_move} moving frames; lower empty_fraction or "
                         "held_fraction")
    parts = []
    held = [n_held // 2, n_held - n_held // 2] if n_held >= 8 else [n_held]
    empty = [n_empty // 2, n_empty - n_empty // 2] if n_empty >= 8 else [n_empty]
    moves = np.diff(np.linspace(0, n_move, 5).round().astype(int))
    order = [("move", moves[0]), ("empty", empty[0]), ("move", moves[1]), ("held", held[0]),
             ("move", moves[2]), ("empty", empty[-1] if len(empty) > 1 else 0),
             ("move", moves[3]), ("held", held[-1] if len(held) > 1 else 0)]
    for kind, m in order:
        if m > 0:
            parts.append((kind, int(m)))
    return parts


def board_video(path, camera: Camera, target="chessboard:9x6:0.03", n_frames: int = 120,
                seed: int = 0, blur_fraction: float = 0.15, blur_px=(7.0, 12.0),
                empty_fraction: float = 0.1, held_fraction: float = 0.3,
                fps: float = 30.0, fourcc: str = "FFV1", noise: float = 2.0,
                supersample: int = 2, frames_per_move: int = 12) -> VideoTruth:
    """Render and write a video of a hand-held board with exact truth.

    Parameters
    ----------
    path : str or PathLike
        Output video (``.mkv`` or ``.avi`` for FFV1).
    camera : Camera
        With an ``image_size``.
    target : Target or spec string
    n_frames : int
    seed : int
        Poses, blurred frames, noise and clutter all follow from it.
    blur_fraction : float
        Fraction of all frames blurred (taken from the moving frames).
    blur_px : (low, high)
        Range of the motion streak of a blurred frame, pixels.
    empty_fraction : float
        Fraction of frames without the board (two stretches, with a little clutter).
    held_fraction : float
        Fraction of frames in held, fronto-parallel, central stretches (the board trembles
        by a few tenths of a millimetre).
    fps : float
    fourcc : str
        ``"FFV1"`` (lossless), ``"mp4v"``, ``"MJPG"``.
    noise : float
        Sensor noise, grey levels.
    supersample : int
        See :func:`camcal.synth.render`.
    frames_per_move : int
        Frames between two random key poses.

    Returns
    -------
    VideoTruth
    """
    from camcal.frames.writer import VideoWriter

    t = parse(target)
    if not isinstance(camera, Camera) or camera.image_size is None:
        raise InputError("board_video needs a camcal.Camera with an image_size")
    rng = np.random.default_rng(seed)
    script = _script(int(n_frames), rng, empty_fraction, held_fraction)
    held_pose = _held_pose(camera, t)
    n_keys = sum(m for k, m in script if k == "move") // max(1, frames_per_move) + 2
    keys = iter(random_poses(camera, t, n_keys, seed=seed, fill=(0.4, 0.7))
                if any(k == "move" for k, _ in script) else [])
    poses: list[Pose | None] = []
    held: list[bool] = []
    last = held_pose
    for i, (kind, m) in enumerate(script):
        if kind == "empty":
            poses += [None] * m
            held += [False] * m
        elif kind == "held":
            for _ in range(m):
                jitter = Pose(rotvec_to_matrix(rng.normal(0, 2e-4, 3)), rng.normal(0, 2e-4, 3))
                poses.append(jitter @ held_pose)
            held += [True] * m
            last = held_pose
        else:  # carried from the last pose to random ones, and into the next held pose
            into_held = i + 1 < len(script) and script[i + 1][0] == "held"
            done = 0
            while done < m:
                step = min(frames_per_move, m - done)
                b = held_pose if into_held and done + step >= m else next(keys)
                s = _ease(np.arange(1, step + 1) / step)
                poses += [_slerp(last, b, float(x)) for x in s]
                last = b
                done += step
            held += [False] * m
    n = len(poses)
    pts = t.object_points
    pixels = np.full((n, pts.shape[0], 2), np.nan)
    for k, p in enumerate(poses):
        if p is not None:
            pixels[k] = camera.project(pts, p)
    present = np.array([p is not None for p in poses])
    full = present & np.array([bool(in_image(px, camera.image_size, 10.0).all())
                               if p is not None else False for p, px in zip(poses, pixels,
                                                                           strict=True)])
    blur = np.zeros(n)
    moving = np.flatnonzero(present & ~np.array(held))
    n_blur = min(int(round(blur_fraction * n)), moving.size)
    chosen = rng.choice(moving, n_blur, replace=False) if n_blur else np.zeros(0, int)
    blur[chosen] = rng.uniform(blur_px[0], blur_px[1], n_blur)
    w, h = camera.image_size
    with VideoWriter(path, fps, (w, h), colour=False, fourcc=fourcc) as out:
        for k, p in enumerate(poses):
            out.write(_frame(camera, t, p, k, pixels, blur[k], (noise, seed, supersample), rng))
    return VideoTruth(camera, t.spec, poses, pixels, present, full, blur, np.array(held),
                      float(fps), os.fspath(path))


def _frame(camera, t, pose, k, pixels, blur, look, rng) -> np.ndarray:
    """Frame ``k``: the board at ``pose`` (None: clutter without it) rendered with ``look`` =
    ``(noise, seed, supersample)``, motion-blurred by ``blur`` px along its image motion."""
    noise, seed, supersample = look
    w, h = camera.image_size
    if pose is None:
        img = np.full((h, w), 110.0, np.float32)
        for _ in range(6):  # clutter: dark and light blobs
            c = (int(rng.integers(0, w)), int(rng.integers(0, h)))
            cv2.circle(img, c, int(rng.integers(5, max(6, h // 6))),
                       float(rng.choice([40.0, 200.0])), -1)
        img = cv2.GaussianBlur(img, (0, 0), 1.0)
        img += np.random.default_rng(seed * 100003 + k).normal(0, noise, img.shape).astype(
            np.float32)
        return np.clip(np.rint(img), 0, 255).astype(np.uint8)
    if blur <= 0:
        return render(camera, t, pose, noise=noise, seed=seed * 100003 + k,
                      supersample=supersample).image
    r = render(camera, t, pose, bit_depth=None, supersample=supersample)
    angle = _motion_angle(pixels, k)
    img = cv2.filter2D(r.image * np.float32(255.0), -1, motion_kernel(blur, angle),
                       borderType=cv2.BORDER_REPLICATE)
    img += np.random.default_rng(seed * 100003 + k).normal(0, noise, img.shape).astype(
        np.float32)
    return np.clip(np.rint(img), 0, 255).astype(np.uint8)


def _motion_angle(pixels: np.ndarray, k: int) -> float:
    """Direction of the board's image motion at frame ``k``, degrees (central difference of
    the corners, one-sided next to a frame without the board; 0 when it does not move)."""
    n = len(pixels)
    a, b = max(0, k - 1), min(n - 1, k + 1)
    if not np.isfinite(pixels[a]).all():
        a = k
    if not np.isfinite(pixels[b]).all():
        b = k
    d = (pixels[b] - pixels[a]).mean(axis=0)
    return math.degrees(math.atan2(d[1], d[0])) if np.all(np.isfinite(d)) and np.any(d) else 0.0


def images_to_video(images, path, hold: int = 5, fps: float = 30.0,
                    fourcc: str | None = None) -> int:
    """Write images (paths or arrays, all of one size) as a video, each held ``hold`` frames:
    image ``k`` is frames ``k hold .. k hold + hold - 1``.

    Returns
    -------
    int
        Frames written.

    Raises
    ------
    InputError
        No images, an unreadable image, images of different sizes, no encoder.
    """
    from camcal.frames.writer import VideoWriter

    items = list(images)
    if not items:
        raise InputError("images_to_video needs at least one image")
    if isinstance(hold, bool) or int(hold) != hold or hold < 1:
        raise InputError(f"hold must be a positive integer, got {hold!r}")

    def load(x):
        if isinstance(x, str | os.PathLike):
            img = cv2.imread(os.fspath(x), cv2.IMREAD_UNCHANGED)
            if img is None:
                raise InputError(f"cannot read image {x}")
            return img
        return np.asarray(x)

    first = load(items[0])
    size = (first.shape[1], first.shape[0])
    with VideoWriter(path, fps, size, colour=first.ndim == 3, fourcc=fourcc) as out:
        for x in items:
            img = first if x is items[0] else load(x)
            for _ in range(int(hold)):
                out.write(img)
    return len(items) * int(hold)
