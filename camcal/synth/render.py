"""Render calibration targets through any camera model, with exact ground truth.

Each pixel is the box-filtered (area-averaged) brightness of the printed pattern over the
pixel's footprint: the pixel square ``[u - 0.5, u + 0.5] x [v - 0.5, v + 0.5]`` (OpenCV's
convention, ``(0, 0)`` is the centre of the top-left pixel) is sampled on an ``S x S`` grid, each
sample is turned into a ray with the lens model's exact inverse (``Camera.unproject``), the ray
is intersected with the board plane, and the pattern is evaluated there exactly. Only pixels
whose neighbourhood holds a colour change are supersampled (the others are uniform), which
keeps 4000x3000 renders to seconds. The corner truth is ``Camera.project`` of the target's
object points: the same forward model, so the image and the truth agree to the accuracy of
the supersampled area integral. Optional Gaussian blur (optics) and additive Gaussian noise
(sensor) follow, then quantisation to the requested bit depth (8 by default; 9-16 bits in a
uint16 array; or float in ``[0, 1]``), so that one scene can be rendered at several depths.

Optionally the grey image is the sum of spectral bands (:class:`Band`): a grey sensor
integrates every wavelength its filter passes, and a lens that is sharp and placed right for
the main band images the others magnified about the optical axis (lateral chromatic
aberration, which grows linearly with the distance from the axis) and out of focus
(longitudinal chromatic aberration). The sum has a point-spread function that is not
point-symmetric off the axis: a sharp core with a faint, broad flare on its outer side (a
monochrome camera without an infrared-cut filter sees its near infrared that way). The truth
stays the main band's (magnification 0): the geometric image the lens model describes. Real
lenses with this flare show it in the edges' line-spread functions (see
:mod:`camcal.detection.refine`: on OpenCV's sample images, edges facing the axis at 200-300 px
from it have 9 % of their spread beyond 2 px outwards against 3.5 % inwards).
"""

from __future__ import annotations

from functools import lru_cache
from typing import NamedTuple

import cv2
import numpy as np

from camcal.camera import Camera
from camcal.errors import InputError
from camcal.geometry.pose import Pose
from camcal.synth.scene import in_image
from camcal.targets import AprilGrid, Charuco, Chessboard, CircleGrid, Target, parse

__all__ = ["Band", "Rendering", "render", "pattern_labels"]

BLACK, WHITE, BACKGROUND = 0, 1, 2


class Rendering(NamedTuple):
    """A rendered view and its ground truth.

    Attributes
    ----------
    image : (h, w) array
        uint8 (``bit_depth=8``), uint16 holding ``bit_depth`` bits, or float32 in ``[0, 1]``
        (``bit_depth=None``).
    pixels : (n, 2) array
        True pixel of every target point (``Camera.project``), NaN outside the model's domain.
    visible : (n,) bool array
        Points inside the image (``in_image``) and on the side of the board facing the camera.
    ids : (n,) int array
        The target's point ids.
    """

    image: np.ndarray
    pixels: np.ndarray
    visible: np.ndarray
    ids: np.ndarray


class Band(NamedTuple):
    """One spectral band of the light a grey sensor integrates (see the module docstring).

    Attributes
    ----------
    weight : float
        Share of the grey level (the weights of a render's bands are normalised to sum 1).
    magnification : float
        The band's image is the main band's scaled by ``1 + magnification`` about the optical
        axis (e.g. 0.008: 2.4 px further out at 300 px from the axis); 0 for the main band.
    blur_px : float
        Gaussian blur of the band's defocus, pixels; added in quadrature to the render's
        ``blur_px``.
    """

    weight: float
    magnification: float = 0.0
    blur_px: float = 0.0


# --- the printed patterns: board-frame (x, y) -> BLACK / WHITE / BACKGROUND ----------------


def _default_margin(t: Target) -> float:
    if isinstance(t, Chessboard):
        return t.square
    if isinstance(t, Charuco):
        return 0.5 * t.square
    if isinstance(t, CircleGrid):
        return t.spacing
    if isinstance(t, AprilGrid):
        return 0.5 * t.tag_size
    raise InputError(f"no renderer for target kind {t.kind!r}")


@lru_cache(maxsize=16)
def _marker_bits(dictionary: str, n: int, border_bits: int) -> np.ndarray:
    """``(n, m, m)`` bool, True where black: markers 0..n-1 of an OpenCV dictionary, one
    element per module (row 0 at the marker's top), border included."""
    d = cv2.aruco.getPredefinedDictionary(getattr(cv2.aruco, dictionary))
    m = d.markerSize + 2 * border_bits
    out = np.empty((n, m, m), dtype=bool)
    for k in range(n):
        img = cv2.aruco.generateImageMarker(d, k, m, borderBits=border_bits)
        out[k] = np.asarray(img).reshape(m, m) < 128
    return out


def _chessboard(t: Chessboard, x, y, lab):
    a = np.floor(x / t.square).astype(np.int64) + 1
    b = np.floor(y / t.square).astype(np.int64) + 1
    inside = (a >= 0) & (a <= t.cols) & (b >= 0) & (b <= t.rows)
    black = inside & ((a + b) % 2 == 0)
    lab[black] = BLACK


def _charuco(t: Charuco, x, y, lab):
    s = t.square
    a = np.floor(x / s).astype(np.int64)
    b = np.floor(y / s).astype(np.int64)
    inside = (a >= 0) & (a < t.squares_x) & (b >= 0) & (b < t.squares_y)
    table = np.full((t.squares_y, t.squares_x), -1, dtype=np.int64)
    sq = t.marker_squares()
    table[sq[:, 1], sq[:, 0]] = np.arange(sq.shape[0])
    mid = np.full(x.shape, -1, dtype=np.int64)
    mid[inside] = table[b[inside], a[inside]]
    lab[inside & (mid < 0)] = BLACK
    bits = _marker_bits(t.dictionary, t.n_markers, 1)
    m = bits.shape[1]
    off = 0.5 * (s - t.marker)
    ui = np.floor((x - a * s - off) / t.marker * m).astype(np.int64)
    vi = np.floor((y - b * s - off) / t.marker * m).astype(np.int64)
    inm = (mid >= 0) & (ui >= 0) & (ui < m) & (vi >= 0) & (vi < m)
    black = np.zeros(x.shape, dtype=bool)
    black[inm] = bits[mid[inm], vi[inm], ui[inm]]
    lab[black] = BLACK


def _circles(t: CircleGrid, x, y, lab):
    s = t.spacing
    r2 = (0.5 * t.diameter) ** 2
    j0 = np.floor(y / s).astype(np.int64)
    black = np.zeros(x.shape, dtype=bool)
    for j in (j0, j0 + 1):
        jc = np.clip(j, 0, t.rows - 1)
        shift = (jc % 2) if t.asymmetric else 0
        step = 2 if t.asymmetric else 1
        i = np.clip(np.rint((x / s - shift) / step), 0, t.cols - 1)
        cx = (step * i + shift) * s
        cy = jc * s
        black |= (x - cx) ** 2 + (y - cy) ** 2 < r2
    lab[black] = BLACK


def _aprilgrid(t: AprilGrid, x, y, lab):
    size = t.tag_size
    pitch = (1.0 + t.spacing_ratio) * size
    j = np.floor(x / pitch).astype(np.int64)
    i = np.floor(y / pitch).astype(np.int64)
    u = x - j * pitch
    v = y - i * pitch
    in_x, in_y = u < size, v < size
    # Kalibr's corner squares fill the gap crossings (also around the outside).
    gap_x = ~in_x & (j >= -1) & (j < t.cols)
    gap_y = ~in_y & (i >= -1) & (i < t.rows)
    lab[gap_x & gap_y] = BLACK
    tag = in_x & in_y & (j >= 0) & (j < t.cols) & (i >= 0) & (i < t.rows)
    bits = _marker_bits("DICT_APRILTAG_36h11", t.n_tags, 2)
    m = bits.shape[1]
    k = i * t.cols + j
    col = np.floor(u / size * m).astype(np.int64)
    # The board's y runs up, the marker image's rows run down from its top edge.
    row = m - 1 - np.floor(v / size * m).astype(np.int64)
    black = np.zeros(x.shape, dtype=bool)
    sel = tag & (col >= 0) & (col < m) & (row >= 0) & (row < m)
    black[sel] = bits[k[sel], row[sel], col[sel]]
    lab[black] = BLACK


_PATTERNS = {
    Chessboard: _chessboard,
    Charuco: _charuco,
    CircleGrid: _circles,
    AprilGrid: _aprilgrid,
}


def pattern_labels(target: Target, x: np.ndarray, y: np.ndarray, margin: float | None = None):
    """The printed pattern at board-frame points: ``BLACK`` (0), ``WHITE`` (1) or
    ``BACKGROUND`` (2, beyond the white margin of width ``margin`` around the pattern).

    Parameters
    ----------
    target : Target
    x, y : arrays of the same shape
        Board-frame coordinates, target units; NaN gives ``BACKGROUND``.
    margin : float, optional
        White quiet zone around :attr:`Target.outline`; defaults to one square (chessboard),
        half a square (charuco), one spacing (circles), half a tag (aprilgrid).

    Returns
    -------
    uint8 array, shape of ``x``
    """
    t = parse(target)
    if margin is None:
        margin = _default_margin(t)
    x0, y0, x1, y1 = t.outline
    with np.errstate(invalid="ignore"):
        on = (x >= x0 - margin) & (x < x1 + margin) & (y >= y0 - margin) & (y < y1 + margin)
    lab = np.full(x.shape, BACKGROUND, dtype=np.uint8)
    lab[on] = WHITE
    xs, ys = x[on], y[on]
    sub = np.full(xs.shape, WHITE, dtype=np.uint8)
    _PATTERNS[type(t)](t, xs, ys, sub)
    lab[on] = sub
    return lab


def _quantise(img: np.ndarray, bit_depth: int | None) -> np.ndarray:
    """Grey levels on the 0-255 scale to the output type (see ``render``'s ``bit_depth``)."""
    if bit_depth is None:
        return np.clip(img / np.float32(255.0), 0.0, 1.0).astype(np.float32)
    top = 2 ** int(bit_depth) - 1
    q = np.clip(np.rint(img.astype(np.float64) * (top / 255.0)), 0, top)
    return q.astype(np.uint8 if bit_depth == 8 else np.uint16)


# --- geometry: pixels -> board-frame points -------------------------------------------------


def _board_points(camera: Camera, pose: Pose, uv: np.ndarray):
    """Intersect the rays of pixels ``(..., 2)`` with the board plane ``z = 0``.

    Returns board ``x, y`` (NaN where the ray misses the plane or the inverse failed)."""
    rays = camera.unproject(uv)
    Rt = pose.R.T
    c = -Rt @ pose.t  # camera centre in the board frame
    d = rays @ pose.R  # ray directions in the board frame (R^T d for each row)
    with np.errstate(invalid="ignore", divide="ignore"):
        lam = -c[2] / d[..., 2]
        hit = np.isfinite(lam) & (lam > 0)
        lam = np.where(hit, lam, np.nan)
    return c[0] + lam * d[..., 0], c[1] + lam * d[..., 1]


def _labels_at(camera, pose, target, margin, uv):
    x, y = _board_points(camera, pose, uv)
    return pattern_labels(target, x, y, margin)


def _dilate_edges(lab: np.ndarray) -> np.ndarray:
    """Pixels whose 3x3 neighbourhood holds more than one label."""
    lo = cv2.erode(lab, np.ones((3, 3), np.uint8), borderType=cv2.BORDER_REPLICATE)
    hi = cv2.dilate(lab, np.ones((3, 3), np.uint8), borderType=cv2.BORDER_REPLICATE)
    return lo != hi


def _board_box(camera, pose, t, margin, w, h):
    """Pixel columns ``[c0, c1)`` and rows ``[b0, b1)`` that can see the board: the bounding
    box (plus 2 px) of its projected outline, sampled densely so that a distorted lens that
    bows the edges is covered too. The whole image when the board reaches behind the camera
    (its projection is then unbounded)."""
    whole = (0, w, 0, h)
    m = _default_margin(t) if margin is None else margin
    x0, y0, x1, y1 = t.outline
    x0, y0, x1, y1 = x0 - m, y0 - m, x1 + m, y1 + m
    s = np.linspace(0.0, 1.0, 257)
    edge = np.concatenate([
        np.stack([x0 + (x1 - x0) * s, np.full_like(s, y0)], -1),
        np.stack([x0 + (x1 - x0) * s, np.full_like(s, y1)], -1),
        np.stack([np.full_like(s, x0), y0 + (y1 - y0) * s], -1),
        np.stack([np.full_like(s, x1), y0 + (y1 - y0) * s], -1),
    ])
    X = np.concatenate([edge, np.zeros((edge.shape[0], 1))], axis=-1)
    if np.any(pose.apply(X)[:, 2] <= 0):
        return whole
    uv = camera.project(X, pose)
    if not np.all(np.isfinite(uv)):
        return whole
    c0 = int(np.clip(np.floor(uv[:, 0].min()) - 2, 0, w))
    c1 = int(np.clip(np.ceil(uv[:, 0].max()) + 3, 0, w))
    b0 = int(np.clip(np.floor(uv[:, 1].min()) - 2, 0, h))
    b1 = int(np.clip(np.ceil(uv[:, 1].max()) + 3, 0, h))
    return c0, c1, b0, b1


def _bands(bands) -> tuple:
    """The render's bands, weights normalised to sum 1 (one sharp band by default)."""
    if bands is None:
        return (Band(1.0),)
    try:
        out = tuple(b if isinstance(b, Band) else Band(*b) for b in bands)
        vals = np.array([[b.weight, b.magnification, b.blur_px] for b in out], dtype=np.float64)
    except (TypeError, ValueError):
        raise InputError("bands must be a sequence of camcal.synth.render.Band "
                         "(weight, magnification, blur_px)") from None
    if (not out or not np.all(np.isfinite(vals)) or np.any(vals[:, 0] < 0)
            or vals[:, 0].sum() <= 0 or np.any(vals[:, 2] < 0) or np.any(vals[:, 1] <= -0.5)):
        raise InputError("bands need weights >= 0 with a positive sum, blur_px >= 0 and a "
                         f"magnification above -0.5, got {list(out)}")
    total = float(vals[:, 0].sum())
    return tuple(Band(w / total, m, b) for w, m, b in vals.tolist())


def _optical_axis(camera: Camera) -> np.ndarray:
    """The pixel the optical axis meets (any lens model)."""
    return camera.project(np.array([0.0, 0.0, 1.0]))


def _scaled_box(box, axis, scale, w, h):
    """The pixel box ``box`` scaled by ``scale`` about ``axis`` (plus 2 px), in the image."""
    c0, c1, b0, b1 = box
    xs = axis[0] + (np.array([c0, c1]) - axis[0]) * scale
    ys = axis[1] + (np.array([b0, b1]) - axis[1]) * scale
    return (int(np.clip(np.floor(xs.min()) - 2, 0, w)), int(np.clip(np.ceil(xs.max()) + 2, 0, w)),
            int(np.clip(np.floor(ys.min()) - 2, 0, h)), int(np.clip(np.ceil(ys.max()) + 2, 0, h)))


def _area_image(scene, S, lv, size, box, chunk_rows, warp):
    """The box-filtered (area-averaged) pattern over every pixel, float32 on the 0-255 scale,
    of ``scene`` = ``(camera, pose, target, margin)`` (what :func:`_labels_at` takes);
    ``warp`` = ``(axis, s)`` shows at pixel ``u`` what the camera sees at ``axis + s (u -
    axis)`` (a band's magnification), None for none."""
    camera, pose, t, margin = scene
    w, h = size
    # Overlap of one row between chunks so the edge test sees across chunk borders.
    offs = ((np.arange(S) + 0.5) / S - 0.5).astype(np.float64)
    ou, ov = np.meshgrid(offs, offs)
    sub = np.stack([ou.ravel(), ov.ravel()], axis=-1)  # (S^2, 2)
    img = np.empty((h, w), dtype=np.float32)
    img[:] = lv[BACKGROUND]
    c0, c1, b0, b1 = box

    def labels(uv):
        if warp is not None:
            uv = warp[0] + (uv - warp[0]) * warp[1]
        return _labels_at(camera, pose, t, margin, uv)

    us = np.arange(c0, c1, dtype=np.float64)
    for r0 in range(b0, b1 if c1 > c0 else b0, chunk_rows):
        r1 = min(b1, r0 + chunk_rows)
        a0, a1 = max(0, r0 - 1), min(h, r1 + 1)
        vv, uu = np.meshgrid(np.arange(a0, a1, dtype=np.float64), us, indexing="ij")
        uv = np.stack([uu, vv], axis=-1)
        lab = labels(uv)
        edge = _dilate_edges(lab)
        val = lv[lab]
        if S > 1 and np.any(edge):
            pe = uv[edge]  # (k, 2)
            samples = (pe[:, None, :] + sub[None, :, :]).reshape(-1, 2)
            sl = labels(samples).reshape(-1, S * S)
            val[edge] = lv[sl].mean(axis=1)
        img[r0:r1, c0:c1] = val[r0 - a0 : r0 - a0 + (r1 - r0)]
    return img


def render(
    camera: Camera,
    target,
    pose: Pose,
    blur_px: float = 0.0,
    noise: float = 0.0,
    seed: int = 0,
    supersample: int = 4,
    levels: tuple[float, float, float] = (25.0, 230.0, 110.0),
    margin: float | None = None,
    chunk_rows: int = 256,
    bit_depth: int | None = 8,
    bands=None,
) -> Rendering:
    """Render a target seen by a camera at ``pose``.

    Parameters
    ----------
    camera : Camera
        Any registered lens model; must have an ``image_size``.
    target : Target or spec string
    pose : Pose
        ``cam_from_board``.
    blur_px : float
        Standard deviation of a Gaussian blur applied to the ideal image, pixels (0: none).
    noise : float
        Standard deviation of additive Gaussian noise, grey levels (0: none).
    seed : int
        Seed of the noise.
    supersample : int
        Samples per pixel side at colour edges (``S x S`` per pixel; the box-filter area
        integral is exact to about ``1 / (2 S^2)`` of the contrast per edge pixel).
    levels : (black, white, background)
        Grey levels of the ink, the paper and the world beyond the board's margin.
    margin : float, optional
        Width of the white quiet zone around the pattern (see :func:`pattern_labels`).
    chunk_rows : int
        Image rows processed at once (bounds memory on large images).
    bit_depth : int or None
        8 for a uint8 image; 9 to 16 for a uint16 image whose full scale is
        ``2**bit_depth - 1`` (``levels`` and ``noise`` stay in 8-bit grey levels and are scaled
        by ``(2**bit_depth - 1) / 255``); None for a float32 image in ``[0, 1]`` (not
        quantised).
    bands : sequence of Band, optional
        The spectral bands whose images add up to the grey image (lateral and longitudinal
        chromatic aberration); by default one band, sharp and in place. ``levels`` and
        ``noise`` apply to the sum.

    Returns
    -------
    Rendering
        The truth is the main band's geometry (``Camera.project``), whatever the bands.

    Raises
    ------
    InputError
        No image size, bad target, non-positive supersampling, bad bands.
    """
    if not isinstance(camera, Camera) or camera.image_size is None:
        raise InputError("render needs a camcal.Camera with an image_size (width, height)")
    if not isinstance(pose, Pose):
        raise InputError("pose must be a camcal.Pose (cam_from_board)")
    t = parse(target)
    if int(supersample) < 1:
        raise InputError(f"supersample must be a positive integer, got {supersample}")
    if blur_px < 0 or noise < 0:
        raise InputError(f"blur_px and noise must be non-negative, got {blur_px}, {noise}")
    if bit_depth is not None and (int(bit_depth) != bit_depth or not 8 <= bit_depth <= 16):
        raise InputError(f"bit_depth must be 8 to 16 or None (float), got {bit_depth!r}")
    spectrum = _bands(bands)
    S = int(supersample)
    w, h = camera.image_size
    lv = np.asarray(levels, dtype=np.float32)
    box = _board_box(camera, pose, t, margin, w, h)
    axis = None
    img = None
    for band in spectrum:
        warp = None
        part_box = box
        if band.magnification != 0.0:
            if axis is None:
                axis = _optical_axis(camera)
            warp = (axis, 1.0 / (1.0 + band.magnification))
            part_box = _scaled_box(box, axis, 1.0 + band.magnification, w, h)
        part = _area_image((camera, pose, t, margin), S, lv, (w, h), part_box, chunk_rows, warp)
        sigma = float(np.hypot(blur_px, band.blur_px))
        if sigma > 0:
            part = cv2.GaussianBlur(part, (0, 0), sigmaX=sigma, sigmaY=sigma,
                                    borderType=cv2.BORDER_REPLICATE)
        part *= np.float32(band.weight)
        img = part if img is None else img + part
    if noise > 0:
        rng = np.random.default_rng(seed)
        img = img + rng.normal(0.0, noise, img.shape).astype(np.float32)
    image = _quantise(img, bit_depth)
    pixels = camera.project(t.object_points, pose)
    facing = (pose.R[:, 2] @ pose.t) != 0  # the plane does not pass through the centre
    visible = in_image(pixels, (w, h)) & facing
    return Rendering(image, pixels, visible, t.ids.copy())
