"""Stereo rectification of a camera pair: Bouguet's method as OpenCV's ``stereoRectify`` applies it.

Both cameras are rotated about their optical centres so that their image rows (columns, for a
vertical rig) become the epipolar lines; the rectified images are pinhole views with a common
focal length, so a scene point appears on the same row in both and its disparity gives depth.

The steps (Bouguet's ``rectify_stereo_pair.m``; Bradski & Kaehler, *Learning OpenCV*, ch. 12;
the facts of ``cv::stereoRectify``, with ``CALIB_ZERO_DISPARITY``):

1. Split the relative rotation ``b_from_a = exp([om])`` between the cameras: ``r_r = exp(-om/2)``
   turns camera ``b`` half way back and camera ``a`` half way forward, so both look the same way.
2. Rotate both by ``wR``, the smallest rotation taking the half-rotated baseline ``t = r_r T`` to
   the new x axis (y axis when ``|t_y| >= |t_x|``: a vertical rig), keeping its sign:
   ``R1 = wR r_r^T``, ``R2 = wR r_r``. Then ``R2 (b_from_a) R1^T = I`` and ``R2 T`` lies on
   the axis.
3. A common focal length, the mean of the two cameras' ``fy`` (``fx`` for a vertical rig), and a
   common principal point that centres the mean of the four rectified image corners (zero
   disparity at infinity: the same principal point in both views).
4. ``alpha`` scales the focal length between ``s0`` (every output pixel sees both source images;
   alpha = 0) and ``s1`` (every source pixel is in the output; alpha = 1), from the inner and
   outer rectangles of each image's border mapped through the rectification (OpenCV's
   ``getUndistortRectangles``, which samples a 9 x 9 grid; camcal samples each side densely, so
   a distorted side that bulges between OpenCV's samples is bounded too).

Where OpenCV inverts the lens with five fixed-point iterations on float32 corners, camcal uses
each model's exact :meth:`camcal.Camera.unproject`, so it works for every registered model and
agrees with ``cv2.stereoRectify`` to the accuracy of OpenCV's own approximations: rotations to
1e-15, projections to ~5e-9 relative without distortion and ~2e-4 with strong distortion, where
camcal's alpha = 1 keeps every source pixel exactly and OpenCV's loses a fraction of a pixel
(``tests/test_stereo.py``, ``bench/stereo.py``). A fisheye pair whose images reach 90 degrees
off the rectified axis has no finite pinhole view; give it a field of view (``fov``) instead:
square pixels, the principal point at the image centre, the same view for both cameras.

The remap tables are built from ``Camera.project`` of the rays of the rectified pixels
(vectorised over the pixel grid); ``cv2.remap`` only resamples (imported when images are
rectified).
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import field

import numpy as np

from camcal._checks import as_points
from camcal._dataclass import dataclass
from camcal.camera import Camera
from camcal.errors import DegenerateError, InputError
from camcal.geometry import so3
from camcal.grid import check_image_size
from camcal.rig import Rig
from camcal.undistort import check_fov

__all__ = [
    "RectificationErrors",
    "StereoRectification",
    "rectification_errors",
    "rectify_images",
    "stereo_rectify",
]

# Samples per side of the source image whose images bound the rectified view. OpenCV takes 9
# (its getUndistortRectangles grid); a pinhole image's sides stay straight, so its corners
# decide and any count agrees with OpenCV, but a distorted side bulges between samples.
_BORDER_SAMPLES = 257
_CHUNK = 1 << 18  # output pixels per projection batch: bounds peak memory on large images
# A rectified ray must point this far in front of the rectified image plane (z / |ray|) to have
# a finite pixel; beyond, the view would need an unbounded image.
_MIN_COS = 1e-6


# --- step 1-2: rotations ----------------------------------------------------------------------
def _bouguet_rotations(R: np.ndarray, T: np.ndarray):
    """Rectifying rotations of a pair with ``X_b = R X_a + T``.

    Returns ``R1, R2, axis, t`` where ``axis`` is 0 for a horizontal rig and 1 for a vertical
    one and ``t = R2 T`` is the baseline in the rectified frame (non-zero only along ``axis``).
    """
    r_r = so3.rotvec_to_matrix(-0.5 * so3.matrix_to_rotvec(R))
    t = r_r @ T
    axis = 0 if abs(t[0]) > abs(t[1]) else 1
    c, nt = t[axis], float(np.linalg.norm(t))
    if not nt > 0.0:
        raise DegenerateError(
            "the two cameras are at the same position (zero baseline), so they have no epipolar "
            "geometry to rectify; check the rig's cam_from_rig translations"
        )
    target = np.zeros(3)
    target[axis] = 1.0 if c > 0 else -1.0
    w = np.cross(t, target)
    nw = float(np.linalg.norm(w))
    if nw > 0.0:
        # the angle between t and the axis; acos of |c|/|t| keeps the baseline's sign
        w *= math.acos(min(1.0, abs(c) / nt)) / nw
    wR = so3.rotvec_to_matrix(w)
    R1 = wR @ r_r.T
    R2 = wR @ r_r
    return R1, R2, axis, R2 @ T


# --- geometry of a camera seen through a rectifying rotation -----------------------------------
def _image_size(cam: Camera, name: str) -> tuple[int, int]:
    if cam.image_size is None:
        raise InputError(
            f"camera {name!r} has no image_size; rectification needs the size of its images "
            "(give image_size=(width, height) when building the Camera)"
        )
    return cam.image_size


def _rectified_xy(cam: Camera, pixels: np.ndarray, R: np.ndarray):
    """Source pixels ``(n, 2)`` to normalised coordinates of the rectified view ``(n, 2)`` and a
    flag: False where the lens cannot be inverted or the ray is not in front of the view."""
    rays, ok = cam.unproject(pixels, return_ok=True)
    r = np.empty_like(rays)
    for i in range(3):  # R rays per component: an (n, 3) x (3, 3) matmul is far slower
        r[:, i] = R[i, 0] * rays[:, 0] + R[i, 1] * rays[:, 1] + R[i, 2] * rays[:, 2]
    with np.errstate(invalid="ignore"):
        ok = ok & (r[:, 2] > _MIN_COS * np.linalg.norm(r, axis=1))
    z = np.where(ok, r[:, 2], 1.0)
    return r[:, :2] / z[:, None], ok


def _too_wide(name: str, cam: Camera) -> InputError:
    return InputError(
        f"camera {name!r} ({cam.model}) sees rays at or beyond 90 degrees from the rectified "
        "axis, which no pinhole view can hold; give a field of view for the rectified images "
        "instead (fov=degrees, e.g. fov=90)"
    )


def _corner_offset(cam: Camera, R: np.ndarray, f: float, name: str) -> np.ndarray:
    """OpenCV's principal point: the image centre minus the mean of the rectified corners."""
    w, h = cam.image_size
    corners = np.array([[0.0, 0.0], [w - 1.0, 0.0], [0.0, h - 1.0], [w - 1.0, h - 1.0]])
    xy, ok = _rectified_xy(cam, corners, R)
    if not ok.all():
        raise _too_wide(name, cam)
    return np.array([(w - 1) / 2.0, (h - 1) / 2.0]) - f * xy.mean(axis=0)


def _border(w: int, h: int):
    """Pixels along the four sides of the image, corners included, and which side each lies on
    (``left, right, top, bottom`` boolean masks)."""
    s = np.linspace(0.0, 1.0, _BORDER_SAMPLES)
    zero, one = np.zeros_like(s), np.ones_like(s)
    sides = [(zero, s), (one, s), (s, zero), (s, one)]  # left, right, top, bottom
    pixels = np.concatenate([np.column_stack([fx * (w - 1), fy * (h - 1)]) for fx, fy in sides])
    side = np.repeat(np.arange(4), _BORDER_SAMPLES)
    return pixels, tuple(side == k for k in range(4))


def _rectangles(cam: Camera, R: np.ndarray, f: float, c: np.ndarray, name: str):
    """Inner and outer rectangles ``(x0, y0, x1, y1)`` of the source image in the rectified view
    with focal ``f`` and principal point ``c`` (OpenCV's ``getUndistortRectangles``)."""
    pixels, (left, right, top, bottom) = _border(*cam.image_size)
    xy, ok = _rectified_xy(cam, pixels, R)
    if not ok.all():
        raise _too_wide(name, cam)
    p = f * xy + c
    inner = (p[left, 0].max(), p[top, 1].max(), p[right, 0].min(), p[bottom, 1].min())
    outer = (p[:, 0].min(), p[:, 1].min(), p[:, 0].max(), p[:, 1].max())
    return inner, outer


def _scale(alpha: float, c0: Sequence[np.ndarray], c: Sequence[np.ndarray], rects, size):
    """OpenCV's zoom: ``s0`` fills the output with valid pixels, ``s1`` keeps every source pixel;
    ``alpha`` interpolates. ``c0`` are the principal points before, ``c`` after resizing."""
    W, H = size
    s0, s1 = -math.inf, math.inf
    for (cx0, cy0), (cx, cy), (inner, outer) in zip(c0, c, rects, strict=True):
        s0 = max(s0, cx / (cx0 - inner[0]), cy / (cy0 - inner[1]),
                 (W - 1 - cx) / (inner[2] - cx0), (H - 1 - cy) / (inner[3] - cy0))
        s1 = min(s1, cx / (cx0 - outer[0]), cy / (cy0 - outer[1]),
                 (W - 1 - cx) / (outer[2] - cx0), (H - 1 - cy) / (outer[3] - cy0))
    return s0 * (1.0 - alpha) + s1 * alpha


def _roi(inner, c0, c, s, size) -> tuple[int, int, int, int]:
    """The inner rectangle scaled into the output, in whole pixels, clipped to the image
    (``x, y, w, h``; all zero when empty), as ``cv::stereoRectify``'s ``validPixROI``."""
    x = math.ceil((inner[0] - c0[0]) * s + c[0])
    y = math.ceil((inner[1] - c0[1]) * s + c[1])
    w = math.floor((inner[2] - inner[0]) * s)
    h = math.floor((inner[3] - inner[1]) * s)
    return _clip_rect(x, y, w, h, size)


def _clip_rect(x, y, w, h, size) -> tuple[int, int, int, int]:
    x0, y0 = max(x, 0), max(y, 0)
    x1, y1 = min(x + w, size[0]), min(y + h, size[1])
    if x1 <= x0 or y1 <= y0:
        return (0, 0, 0, 0)
    return (int(x0), int(y0), int(x1 - x0), int(y1 - y0))


# --- the result --------------------------------------------------------------------------------
def _source_pixels(cam: Camera, R: np.ndarray, P: np.ndarray, uv: np.ndarray) -> np.ndarray:
    """Rectified pixels ``(n, 2)`` to the source pixels they sample ``(n, 2)`` (NaN: none)."""
    return _project_rectified(cam, R, P, uv[:, 0], uv[:, 1])


def _project_rectified(cam: Camera, R: np.ndarray, P: np.ndarray, u, v) -> np.ndarray:
    """Source pixels ``(..., 2)`` of the rectified pixels ``(u, v)`` (arrays that broadcast)."""
    f, cx, cy = P[0, 0], P[0, 2], P[1, 2]
    x, y = (np.asarray(u, dtype=np.float64) - cx) / f, (np.asarray(v, dtype=np.float64) - cy) / f
    # R maps the camera frame to the rectified one, so the camera ray of the rectified ray
    # (x, y, 1) is R^T (x, y, 1); written per component, which broadcasts a grid's rows and
    # columns without forming the (n, 3) x (3, 3) product
    shape = np.broadcast_shapes(x.shape, y.shape)
    rays = np.empty(shape + (3,))
    for j in range(3):
        rays[..., j] = R[0, j] * x + R[1, j] * y + R[2, j]
    return cam.project(rays)


@dataclass(eq=False)  # arrays: no field-wise ==
class StereoRectification:
    """Rectifying rotations, new projections and remap tables of a camera pair.

    Built by :func:`stereo_rectify`; the attributes follow ``cv2.stereoRectify``.

    Attributes
    ----------
    R1, R2 : (3, 3) arrays
        Rotations from each camera's frame to its rectified frame (``X_rect = R1 X_cam``).
    P1, P2 : (3, 4) arrays
        Projections of the rectified views, in the rectified frame of the first camera:
        ``P2[axis, 3] = f * baseline`` (``axis`` 0 horizontal, 1 vertical), same principal point.
    Q : (4, 4) array
        Disparity-to-depth matrix: ``Q @ (u, v, d, 1)`` is the homogeneous point in the first
        rectified frame for disparity ``d = u1 - u2`` (``v1 - v2`` for a vertical rig).
    valid1, valid2 : (x, y, w, h) int tuples
        Rectangles of the rectified images where every pixel samples its source image: with
        ``alpha``, OpenCV's ``validPixROI`` (the inner rectangle of the mapped border); with
        ``fov``, the full image shrunk side by side until every border pixel has a source.
    image_size : (width, height)
        Size of the rectified images.
    names : (str, str)
        The two cameras of the rig.
    vertical : bool
        True when the baseline is along the y axis (images rectified column-wise).

    Methods
    -------
    maps(fixed_point=False)
        Remap tables for ``cv2.remap``; :func:`rectify_images` uses them.
    rectify_points(pixels, which), source_points(pixels, which)
        Source pixels to rectified ones and back, exact (no tables).
    """

    cameras: tuple[Camera, Camera]
    names: tuple[str, str]
    R1: np.ndarray
    R2: np.ndarray
    P1: np.ndarray
    P2: np.ndarray
    Q: np.ndarray
    valid1: tuple[int, int, int, int]
    valid2: tuple[int, int, int, int]
    image_size: tuple[int, int]
    vertical: bool
    _maps: dict = field(default_factory=dict, repr=False)

    @property
    def axis(self) -> int:
        """0 for a horizontal rig (disparity along x), 1 for a vertical one."""
        return 1 if self.vertical else 0

    @property
    def baseline(self) -> float:
        """Signed baseline along the rectified axis (``P2[axis, 3] / f``), the rig's unit."""
        return float(self.P2[self.axis, 3] / self.P2[0, 0])

    @property
    def camera1(self) -> Camera:
        """The ``pinhole`` camera of the first rectified image."""
        return Camera("pinhole", K=self.P1[:, :3], image_size=self.image_size)

    @property
    def camera2(self) -> Camera:
        """The ``pinhole`` camera of the second rectified image."""
        return Camera("pinhole", K=self.P2[:, :3], image_size=self.image_size)

    def _pick(self, which):
        if which in (0, self.names[0]):
            return self.cameras[0], self.R1, self.P1
        if which in (1, self.names[1]):
            return self.cameras[1], self.R2, self.P2
        raise InputError(f"which must be 0, 1 or a camera name {self.names}, got {which!r}")

    def rectify_points(self, pixels, which=0) -> np.ndarray:
        """Pixels of one source camera to pixels of its rectified image.

        Parameters
        ----------
        pixels : (..., 2) array
        which : 0, 1 or a camera name

        Returns
        -------
        (..., 2) array
            NaN where the lens cannot be inverted or the ray is not in front of the view.
        """
        cam, R, P = self._pick(which)
        uv = as_points(pixels, 2, "pixels")
        xy, ok = _rectified_xy(cam, uv.reshape(-1, 2), R)
        out = xy * P[0, 0] + P[:2, 2]
        out[~ok] = np.nan
        return out.reshape(uv.shape)

    def source_points(self, pixels, which=0) -> np.ndarray:
        """Pixels of a rectified image to the source pixels they sample (the inverse map).

        Returns
        -------
        (..., 2) array
            NaN where the ray has no image in the source camera.
        """
        cam, R, P = self._pick(which)
        uv = as_points(pixels, 2, "pixels")
        return _source_pixels(cam, R, P, uv.reshape(-1, 2)).reshape(uv.shape)

    def maps(self, fixed_point: bool = False):
        """Remap tables for ``cv2.remap``, one pair per camera.

        Parameters
        ----------
        fixed_point : bool
            False: float32 ``map_x, map_y`` of shape ``(H, W)`` (``CV_32FC1``, exact to float32).
            True: OpenCV's fixed-point ``(H, W, 2)`` int16 and ``(H, W)`` uint16 tables
            (``CV_16SC2``, 1/32 px; about twice as fast to remap), made by ``cv2.convertMaps``.

        Returns
        -------
        ((map1, map2), (map1, map2))
            For the first and the second camera: ``cv2.remap(img, map1, map2, cv2.INTER_LINEAR)``.
            Rectified pixels whose ray has no image in the source map to -1 (outside).
            The arrays are cached and read-only.
        """
        fixed_point = bool(fixed_point)
        if fixed_point not in self._maps:
            tables = tuple(self._float_maps(k) for k in (0, 1))
            if fixed_point:
                import cv2  # the fixed-point encoding is OpenCV's own

                tables = tuple(cv2.convertMaps(mx, my, cv2.CV_16SC2) for mx, my in tables)
            for pair in tables:
                for m in pair:
                    m.setflags(write=False)
            self._maps[fixed_point] = tables
        return self._maps[fixed_point]

    def _float_maps(self, k: int):
        cam, R, P = self._pick(k)
        W, H = self.image_size
        mx = np.empty((H, W), np.float32)
        my = np.empty((H, W), np.float32)
        rows = max(1, _CHUNK // W)
        us = np.arange(W, dtype=np.float64)[None, :]
        for r0 in range(0, H, rows):  # blocks of rows, vectorised within
            vs = np.arange(r0, min(H, r0 + rows), dtype=np.float64)[:, None]
            src = _project_rectified(cam, R, P, us, vs)
            src[~np.isfinite(src).all(axis=-1)] = -1.0
            mx[r0:r0 + vs.shape[0]] = src[..., 0]
            my[r0:r0 + vs.shape[0]] = src[..., 1]
        return mx, my

    def __repr__(self) -> str:
        kind = "vertical" if self.vertical else "horizontal"
        return (f"<StereoRectification {self.names[0]}-{self.names[1]} ({kind}) "
                f"f={self.P1[0, 0]:.6g} baseline={self.baseline:.6g} "
                f"size={self.image_size[0]}x{self.image_size[1]}>")


def _check_alpha_fov(alpha, fov):
    if fov is not None:
        if alpha not in (None, 0, 0.0):
            raise InputError(
                f"give either alpha (a zoom between valid pixels and all pixels) or fov (a fixed "
                f"field of view), not both; got alpha={alpha!r} and fov={fov!r}"
            )
        return None, check_fov(fov)
    if alpha is None:
        return None, None
    try:
        alpha = float(alpha)
    except (TypeError, ValueError):
        raise InputError(f"alpha must be a number in [0, 1], got {alpha!r}") from None
    if not 0.0 <= alpha <= 1.0:
        raise InputError(
            f"alpha must be in [0, 1] (0: only valid pixels, 1: every source pixel), got {alpha}"
        )
    return alpha, None


def _check_size(image_size, default) -> tuple[int, int]:
    if image_size is None:
        return default
    return check_image_size(image_size, minimum=2)


def _projections(f, c1, c2, axis, t_axis):
    P1 = np.zeros((3, 4))
    P1[0, 0] = P1[1, 1] = f
    P1[:2, 2] = c1
    P1[2, 2] = 1.0
    P2 = P1.copy()
    P2[:2, 2] = c2
    P2[axis, 3] = t_axis * f
    Q = np.zeros((4, 4))
    Q[0, 0] = Q[1, 1] = 1.0
    Q[:2, 3] = -c1
    Q[2, 3] = f
    Q[3, 2] = -1.0 / t_axis
    Q[3, 3] = (c1[axis] - c2[axis]) / t_axis
    return P1, P2, Q


def stereo_rectify(
    rig: Rig,
    a: str,
    b: str,
    alpha: float | None = 0.0,
    fov: float | None = None,
    image_size=None,
) -> StereoRectification:
    """Rectify the camera pair ``a``, ``b`` of a rig (Bouguet's method, as ``cv2.stereoRectify``).

    Parameters
    ----------
    rig : Rig
        Both cameras need their ``image_size``; any lens models.
    a, b : str
        The first (its rectified frame is the reference of ``P1, P2, Q``) and second camera.
    alpha : float in [0, 1] or None
        0: the rectified images hold only valid pixels (no black border); 1: they hold every
        source pixel; between: OpenCV's linear blend of the two zooms. None: no zoom (the mean
        focal length; OpenCV's ``alpha=-1``).
    fov : float, optional
        Horizontal field of view of the rectified images, degrees in (0, 180), centred on the
        rectified axis: a fixed pinhole view (for fisheye pairs). Excludes ``alpha``.
    image_size : (width, height), optional
        Size of the rectified images; the first camera's by default.

    Returns
    -------
    StereoRectification

    Raises
    ------
    InputError
        An unknown camera name, ``a == b``, no image size, ``alpha`` outside [0, 1], ``fov``
        outside (0, 180) or given with ``alpha``, or (without ``fov``) a lens that sees at or
        beyond 90 degrees from the rectified axis.
    DegenerateError
        The two cameras are at the same position.

    Notes
    -----
    Bouguet, *Camera Calibration Toolbox for Matlab*, ``rectify_stereo_pair.m``; Bradski &
    Kaehler, *Learning OpenCV* (2008), ch. 12, "Calibrated stereo rectification: Bouguet's
    algorithm". Zero disparity at infinity (OpenCV's ``CALIB_ZERO_DISPARITY``).
    """
    if not isinstance(rig, Rig):
        raise InputError(f"rig must be a camcal.Rig, got {type(rig).__name__}")
    cam1, cam2 = rig.camera(a), rig.camera(b)
    if a == b:
        raise InputError(f"rectification needs two different cameras, got {a!r} twice")
    size1 = _image_size(cam1, a)
    _image_size(cam2, b)  # each camera's own size bounds its image; the first sets the output
    alpha, fov = _check_alpha_fov(alpha, fov)
    out_size = _check_size(image_size, size1)
    pose = rig.pose(a, b)
    R1, R2, axis, t = _bouguet_rotations(pose.R, pose.t)
    Rs, cams, names = (R1, R2), (cam1, cam2), (a, b)

    if fov is not None:
        f = 0.5 * out_size[0] / math.tan(math.radians(fov) / 2.0)
        c = np.array([(out_size[0] - 1) / 2.0, (out_size[1] - 1) / 2.0])
        P1, P2, Q = _projections(f, c, c, axis, t[axis])
        rect = StereoRectification(cams, names, R1, R2, P1, P2, Q, (0, 0, 0, 0), (0, 0, 0, 0),
                                   out_size, axis == 1)
        rect.valid1, rect.valid2 = (_valid_by_shrinking(rect, k) for k in (0, 1))
        return rect

    # OpenCV's focal: the mean of the focal lengths across the baseline, scaled to the new size
    ratio = (out_size[1] / size1[1]) if axis == 0 else (out_size[0] / size1[0])
    f = 0.5 * (cam1.params[1 - axis] + cam2.params[1 - axis]) * ratio
    c0 = [_corner_offset(cam, R, f, n) for cam, R, n in zip(cams, Rs, names, strict=True)]
    c_mean = 0.5 * (c0[0] + c0[1])  # zero disparity at infinity
    c0 = [c_mean, c_mean.copy()]
    rects = [_rectangles(cam, R, f, c, n) for cam, R, c, n in zip(cams, Rs, c0, names, strict=True)]
    sx, sy = out_size[0] / size1[0], out_size[1] / size1[1]
    c = [np.array([cc[0] * sx, cc[1] * sy]) for cc in c0]
    s = 1.0 if alpha is None else _scale(alpha, c0, c, rects, out_size)
    P1, P2, Q = _projections(f * s, c[0], c[1], axis, t[axis])
    valid = [_roi(r[0], cc0, cc, s, out_size) for r, cc0, cc in zip(rects, c0, c, strict=True)]
    return StereoRectification(cams, names, R1, R2, P1, P2, Q, valid[0], valid[1], out_size,
                               axis == 1)


def _valid_by_shrinking(rect: StereoRectification, k: int) -> tuple[int, int, int, int]:
    """The rectangle of rectified pixels that all sample the source image, found by moving each
    side of the full image inward while it holds a pixel without a source (a loop per step,
    vectorised along the sides). For views whose valid region is star-shaped about the centre,
    as a pinhole view of any lens is."""
    cam = rect.cameras[k]
    w, h = cam.image_size
    W, H = rect.image_size
    x0, y0, x1, y1 = 0, 0, W - 1, H - 1
    _, R, P = rect._pick(k)

    def bad(uv):
        src = _source_pixels(cam, R, P, uv)
        with np.errstate(invalid="ignore"):
            inside = (src[:, 0] >= 0) & (src[:, 0] <= w - 1)
            inside &= (src[:, 1] >= 0) & (src[:, 1] <= h - 1)
        return not inside.all()

    while x0 <= x1 and y0 <= y1:
        xs = np.arange(x0, x1 + 1, dtype=np.float64)
        ys = np.arange(y0, y1 + 1, dtype=np.float64)
        sides = {
            "left": np.column_stack([np.full_like(ys, x0), ys]),
            "right": np.column_stack([np.full_like(ys, x1), ys]),
            "top": np.column_stack([xs, np.full_like(xs, y0)]),
            "bottom": np.column_stack([xs, np.full_like(xs, y1)]),
        }
        move = {name: bad(uv) for name, uv in sides.items()}
        if not any(move.values()):
            return (x0, y0, x1 - x0 + 1, y1 - y0 + 1)
        x0 += move["left"]
        x1 -= move["right"]
        y0 += move["top"]
        y1 -= move["bottom"]
    return (0, 0, 0, 0)


# --- images ------------------------------------------------------------------------------------
def _as_image(img, cam: Camera, name: str, i=None) -> np.ndarray:
    arr = np.asarray(img)
    where = f"{name} image" + ("" if i is None else f" [{i}]")
    if arr.ndim not in (2, 3) or arr.size == 0:
        raise InputError(f"{where} must be a (H, W) or (H, W, C) array, got shape {arr.shape}")
    w, h = cam.image_size
    if arr.shape[:2] != (h, w):
        raise InputError(
            f"{where} is {arr.shape[1]}x{arr.shape[0]} but camera {name!r} was calibrated at "
            f"{w}x{h}; rectify images of the calibrated size"
        )
    return arr


def rectify_images(rect: StereoRectification, images1, images2, fixed_point: bool = False):
    """Rectify an image pair, or lists of pairs (bilinear ``cv2.remap``, black outside).

    Parameters
    ----------
    rect : StereoRectification
        From :func:`stereo_rectify`; its maps are computed once and reused.
    images1, images2 : array or sequence of arrays
        ``(H, W)`` or ``(H, W, C)`` images of the first and second camera (their calibrated
        size), one each or two sequences of the same length.
    fixed_point : bool
        Remap with OpenCV's fixed-point tables (faster, 1/32 px) instead of float32 ones.

    Returns
    -------
    (image1, image2) or (list, list)
        The rectified images, of ``rect.image_size``, same dtype; lists when lists were given.

    Raises
    ------
    InputError
        Not images, sizes other than the cameras', or sequences of different lengths.
    """
    import cv2  # resampling only; the geometry is camcal's

    if not isinstance(rect, StereoRectification):
        raise InputError(
            f"rect must be a StereoRectification from camcal.stereo_rectify, got "
            f"{type(rect).__name__}"
        )
    single = isinstance(images1, np.ndarray) and isinstance(images2, np.ndarray)
    if single:
        images1, images2 = [images1], [images2]
    elif isinstance(images1, np.ndarray) or isinstance(images2, np.ndarray):
        raise InputError("give one image for each camera, or two sequences of images")
    images1, images2 = list(images1), list(images2)
    if len(images1) != len(images2):
        raise InputError(
            f"{len(images1)} image(s) of {rect.names[0]!r} but {len(images2)} of "
            f"{rect.names[1]!r}; rectification needs pairs"
        )
    where = (lambda i: None) if single else (lambda i: i)
    a = [_as_image(im, rect.cameras[0], rect.names[0], where(i)) for i, im in enumerate(images1)]
    b = [_as_image(im, rect.cameras[1], rect.names[1], where(i)) for i, im in enumerate(images2)]
    (m11, m12), (m21, m22) = rect.maps(fixed_point)

    def remap(img, m1, m2):
        return cv2.remap(img, m1, m2, interpolation=cv2.INTER_LINEAR,
                         borderMode=cv2.BORDER_CONSTANT, borderValue=0)

    out1 = [remap(im, m11, m12) for im in a]
    out2 = [remap(im, m21, m22) for im in b]
    if single:
        return out1[0], out2[0]
    return out1, out2


# --- quality of a rectification on matched points ----------------------------------------------
@dataclass(frozen=True)
class RectificationErrors:
    """How well a rectification aligns matched points of the two cameras.

    Attributes
    ----------
    vertical : (n,) array
        Disparity across the epipolar lines after rectification, pixels of the rectified images:
        ``v1 - v2`` for a horizontal rig, ``u1 - u2`` for a vertical one (0 when perfect).
    vertical_rms : float
        Its root mean square.
    epipolar : (n,) array
        OpenCV's ``stereo_calib.cpp`` check: both points undistorted to pixels of their own
        camera matrix, then the distance of each from the epipolar line of the other (through
        ``F = K2^-T [T]x R K1^-1``), summed, pixels.
    epipolar_mean : float
        Its mean: ``stereo_calib.cpp``'s "average epipolar err".
    """

    vertical: np.ndarray
    vertical_rms: float
    epipolar: np.ndarray
    epipolar_mean: float


def _matched(pixels, name: str) -> np.ndarray:
    """``(n, 2)`` pixels from an array or from one array per frame."""
    if isinstance(pixels, list | tuple) and pixels and all(np.ndim(p) >= 2 for p in pixels):
        return np.concatenate(
            [as_points(p, 2, f"{name}[{i}]").reshape(-1, 2) for i, p in enumerate(pixels)]
        )
    return as_points(pixels, 2, name).reshape(-1, 2)


def fundamental_matrix(rig: Rig, a: str, b: str) -> np.ndarray:
    """``F`` with ``x_b^T F x_a = 0`` for pixels undistorted to each camera's own ``K``.

    ``F = K_b^-T [t]x R K_a^-1`` from ``b_from_a = (R, t)`` (Hartley & Zisserman, eq. 9.12),
    scaled to ``F[2, 2] = 1`` when that is not zero, as ``cv2.stereoCalibrate`` returns it.
    """
    pose = rig.pose(a, b)
    E = so3.hat(pose.t) @ pose.R
    F = np.linalg.inv(rig.camera(b).K).T @ E @ np.linalg.inv(rig.camera(a).K)
    return F / F[2, 2] if abs(F[2, 2]) > 0 else F


def _pinhole_pixels(cam: Camera, uv: np.ndarray) -> np.ndarray:
    """Pixels undistorted to the camera's own ``K`` (NaN where the ray is not in front)."""
    rays, ok = cam.unproject(uv, return_ok=True)
    ok &= rays[:, 2] > 0
    z = np.where(ok, rays[:, 2], 1.0)
    m = rays[:, :2] / z[:, None]
    out = m @ cam.K[:2, :2].T + cam.K[:2, 2]
    out[~ok] = np.nan
    return out


def rectification_errors(rig: Rig, rect: StereoRectification, pixels1, pixels2
                         ) -> RectificationErrors:
    """Vertical disparity and epipolar error of matched points (e.g. board corners of a pair).

    Parameters
    ----------
    rig : Rig
        The calibrated rig (for the epipolar error; ``rect`` must come from its cameras).
    rect : StereoRectification
    pixels1, pixels2 : (..., 2) arrays, or sequences of (n_i, 2) arrays (one per frame)
        Matching pixels of ``rect.names[0]`` and ``rect.names[1]``, in the same order.

    Returns
    -------
    RectificationErrors
        Points whose lens cannot be inverted give NaN and are left out of the summaries.

    Raises
    ------
    InputError
        Different numbers of points, or arrays that are not pixels.
    """
    if not isinstance(rect, StereoRectification):
        raise InputError("rect must be a StereoRectification from camcal.stereo_rectify")
    p1, p2 = _matched(pixels1, "pixels1"), _matched(pixels2, "pixels2")
    if p1.shape != p2.shape:
        raise InputError(
            f"pixels1 has {p1.shape[0]} points but pixels2 has {p2.shape[0]}; give matching points"
        )
    a, b = rect.names
    r1, r2 = rect.rectify_points(p1, 0), rect.rectify_points(p2, 1)
    vertical = r1[:, 1 - rect.axis] - r2[:, 1 - rect.axis]
    u1 = _pinhole_pixels(rig.camera(a), p1)
    u2 = _pinhole_pixels(rig.camera(b), p2)
    F = fundamental_matrix(rig, a, b)
    h1 = np.column_stack([u1, np.ones(len(u1))])
    h2 = np.column_stack([u2, np.ones(len(u2))])
    lines2 = h1 @ F.T  # epipolar lines in image b of the points of a
    lines1 = h2 @ F  # and in image a of the points of b
    d1 = np.abs(np.sum(h1 * lines1, axis=1)) / np.hypot(lines1[:, 0], lines1[:, 1])
    d2 = np.abs(np.sum(h2 * lines2, axis=1)) / np.hypot(lines2[:, 0], lines2[:, 1])
    epi = d1 + d2
    return RectificationErrors(
        vertical=vertical,
        vertical_rms=float(np.sqrt(np.nanmean(vertical**2))) if vertical.size else float("nan"),
        epipolar=epi,
        epipolar_mean=float(np.nanmean(epi)) if epi.size else float("nan"),
    )
