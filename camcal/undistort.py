"""Undistortion: a pinhole view of a calibrated camera's image.

The remap tables are computed from camcal's own lens model: every pixel of the output pinhole
camera is a ray, projected through the calibrated camera to the source pixel it samples
(``camera.project``); the output camera's extent is found by unprojecting the source image's
border (``camera.unproject``). ``cv2.remap`` only does the resampling (imported when an image
is remapped; the maps themselves are pure numpy).

``alpha`` follows OpenCV's ``getOptimalNewCameraMatrix``: 0 keeps only valid pixels (the largest
axis-aligned rectangle inside the undistorted image), 1 keeps every source pixel (the smallest
rectangle around it), values between interpolate the intrinsics linearly. A fisheye lens can see
beyond 90 degrees, which no pinhole view can hold, so its extent is clipped at
:data:`MAX_ANGLE_DEG` from the axis, or chosen directly with a field of view (``fov``).
"""

from __future__ import annotations

import numpy as np

from camcal._checks import as_points
from camcal._dataclass import dataclass
from camcal.camera import Camera
from camcal.errors import InputError
from camcal.grid import check_image_size

__all__ = [
    "MAX_ANGLE_DEG",
    "UndistortMaps",
    "new_camera_matrix",
    "pinhole_view",
    "undistort_image",
    "undistort_maps",
    "undistort_points",
]

#: Rays further than this from the optical axis are left out of a pinhole view's extent.
MAX_ANGLE_DEG = 85.0
_BORDER_SAMPLES = 400  # per image side; sub-pixel extent on images up to ~4000 px
_CHUNK = 1 << 20  # output pixels per projection batch, bounds peak memory on large images


@dataclass(frozen=True)
class UndistortMaps:
    """Remap tables for ``cv2.remap`` and the pinhole camera of the output image.

    Attributes
    ----------
    map_x, map_y : (H', W') float32 arrays
        Source pixel (x, y) sampled by each output pixel; -1 where the ray has no image.
    camera : Camera
        The ``pinhole`` camera of the output image (size ``(W', H')``).
    """

    map_x: np.ndarray
    map_y: np.ndarray
    camera: Camera


def _size(camera: Camera, image_size) -> tuple[int, int]:
    size = image_size if image_size is not None else camera.image_size
    if size is None:
        raise InputError(
            "the camera has no image_size; pass image_size=(width, height) of the images"
        )
    return check_image_size(size, minimum=2)


def check_fov(fov) -> float:
    """A pinhole view's horizontal field of view ``fov`` in degrees, as a float.

    Raises
    ------
    InputError
        Not a number in (0, 180).
    """
    try:
        fov = float(fov)
    except (TypeError, ValueError):
        raise InputError(f"fov must be a number of degrees, got {fov!r}") from None
    if not 0.0 < fov < 180.0:
        raise InputError(f"fov must be in (0, 180) degrees for a pinhole view, got {fov}")
    return fov


def _border_rays(camera: Camera) -> dict[str, np.ndarray]:
    """Normalised ideal coordinates ``(n, 2)`` of each side of the source image (NaN dropped)."""
    w, h = _size(camera, None)
    s = np.linspace(0.0, 1.0, _BORDER_SAMPLES)
    # pixel centres of the outermost rows and columns
    sides = {
        "left": np.column_stack([np.zeros_like(s), s * (h - 1)]),
        "right": np.column_stack([np.full_like(s, w - 1), s * (h - 1)]),
        "top": np.column_stack([s * (w - 1), np.zeros_like(s)]),
        "bottom": np.column_stack([s * (w - 1), np.full_like(s, h - 1)]),
    }
    cos_max = np.cos(np.radians(MAX_ANGLE_DEG))
    out = {}
    for name, uv in sides.items():
        rays, ok = camera.unproject(uv, return_ok=True)
        ok &= rays[:, 2] > cos_max  # unit rays: z is the cosine of the angle off the axis
        out[name] = rays[ok, :2] / rays[ok, 2:]
    return out


def new_camera_matrix(camera: Camera, alpha: float = 0.0, image_size=None) -> Camera:
    """The pinhole camera of the undistorted image (OpenCV's ``getOptimalNewCameraMatrix``).

    Parameters
    ----------
    camera : Camera
        The calibrated camera, with ``image_size``.
    alpha : float in [0, 1]
        0: every output pixel sees the source image (no black border); 1: every source pixel
        within :data:`MAX_ANGLE_DEG` of the axis appears in the output.
    image_size : (width, height), optional
        Output size; the source size by default.

    Returns
    -------
    Camera
        A ``pinhole`` camera, skew 0, focal lengths and principal point fitted to the extent.

    Raises
    ------
    InputError
        ``alpha`` outside [0, 1], no image size, or the border could not be unprojected.
    """
    try:
        alpha = float(alpha)
    except (TypeError, ValueError):
        raise InputError(f"alpha must be a number in [0, 1], got {alpha!r}") from None
    if not 0.0 <= alpha <= 1.0:
        raise InputError(f"alpha must be in [0, 1] (0: only valid pixels, 1: all), got {alpha}")
    _size(camera, None)
    w2, h2 = _size(camera, image_size)
    b = _border_rays(camera)
    if any(v.shape[0] < 2 for v in b.values()):
        raise InputError(
            f"the {camera.model} camera's image border does not unproject to rays within "
            f"{MAX_ANGLE_DEG:g} degrees of the axis; give a field of view instead (fov=...)"
        )
    allpts = np.concatenate(list(b.values()))
    outer = (allpts[:, 0].min(), allpts[:, 0].max(), allpts[:, 1].min(), allpts[:, 1].max())
    inner = (
        b["left"][:, 0].max(),
        b["right"][:, 0].min(),
        b["top"][:, 1].max(),
        b["bottom"][:, 1].min(),
    )
    if inner[1] <= inner[0] or inner[3] <= inner[2]:
        raise InputError(
            "the undistorted image has no valid inner rectangle (distortion folds over); "
            "use alpha=1 or a field of view"
        )

    def fit(r):
        x0, x1, y0, y1 = r
        fx, fy = (w2 - 1) / (x1 - x0), (h2 - 1) / (y1 - y0)
        return np.array([fx, fy, -fx * x0, -fy * y0])

    p = (1.0 - alpha) * fit(inner) + alpha * fit(outer)
    return Camera("pinhole", params=[p[0], p[1], p[2], p[3], 0.0], image_size=(w2, h2))


def pinhole_view(camera: Camera, fov: float, image_size=None) -> Camera:
    """A centred, square-pixel pinhole camera with horizontal field of view ``fov`` degrees.

    Raises
    ------
    InputError
        ``fov`` not in (0, 180) or no image size.
    """
    fov = check_fov(fov)
    w, h = _size(camera, image_size)
    # the horizontal field spans the outer edges of the outermost pixels: w pixels wide
    f = 0.5 * w / np.tan(np.radians(fov) / 2.0)
    return Camera("pinhole", params=[f, f, (w - 1) / 2.0, (h - 1) / 2.0, 0.0], image_size=(w, h))


def _one_output_choice(new_camera, alpha, fov) -> None:
    """``new_camera``, ``alpha`` and ``fov`` each choose the output camera: at most one."""
    given = [n for n, v in (("new_camera", new_camera), ("alpha", alpha), ("fov", fov))
             if v is not None]
    if len(given) > 1:
        raise InputError(
            f"{' and '.join(given)} each choose the output camera; give one of them "
            "(new_camera: a pinhole camera; alpha: 0 only valid pixels .. 1 every pixel; fov: "
            "a field of view in degrees)"
        )


def undistort_maps(
    camera: Camera,
    new_camera: Camera | None = None,
    alpha: float | None = None,
    fov: float | None = None,
) -> UndistortMaps:
    """Remap tables from the pinhole view ``new_camera`` to ``camera``'s image.

    Parameters
    ----------
    camera : Camera
        The calibrated camera (any model), with ``image_size``.
    new_camera : Camera, optional
        The output pinhole camera.
    alpha : float in [0, 1], optional
        The output camera by :func:`new_camera_matrix` (the default, with ``alpha = 0``).
    fov : float, optional
        The output camera by :func:`pinhole_view`: horizontal field of view, degrees.

    Returns
    -------
    UndistortMaps

    Raises
    ------
    InputError
        More than one of ``new_camera``, ``alpha``, ``fov``; see also
        :func:`new_camera_matrix` and :func:`pinhole_view`.
    """
    _one_output_choice(new_camera, alpha, fov)
    if new_camera is None:
        new_camera = (
            pinhole_view(camera, fov)
            if fov is not None
            else new_camera_matrix(camera, 0.0 if alpha is None else alpha)
        )
    if not isinstance(new_camera, Camera):
        raise InputError(f"new_camera must be a camcal.Camera, got {type(new_camera).__name__}")
    if new_camera.model != "pinhole":
        raise InputError(f"new_camera must be a pinhole camera, got {new_camera.model!r}")
    w, h = _size(new_camera, None)
    fx, fy, cx, cy, skew = new_camera.params
    ys, xs = np.mgrid[0:h, 0:w]
    yn = ((ys - cy) / fy).reshape(-1)
    xn = ((xs - cx - skew * (ys - cy) / fy) / fx).reshape(-1)
    src = np.empty((xn.size, 2))
    for i in range(0, xn.size, _CHUNK):
        rays = np.column_stack(
            [xn[i : i + _CHUNK], yn[i : i + _CHUNK], np.ones(len(xn[i : i + _CHUNK]))]
        )
        src[i : i + _CHUNK] = camera.project(rays)
    src[~np.all(np.isfinite(src), axis=1)] = -1.0
    map_x = src[:, 0].reshape(h, w).astype(np.float32)
    map_y = src[:, 1].reshape(h, w).astype(np.float32)
    return UndistortMaps(map_x, map_y, new_camera)


def undistort_image(
    image: np.ndarray,
    camera: Camera,
    new_camera: Camera | None = None,
    alpha: float | None = None,
    fov: float | None = None,
    maps: UndistortMaps | None = None,
) -> tuple[np.ndarray, Camera]:
    """Undistort one image (bilinear resampling by ``cv2.remap``, black outside the source).

    Parameters
    ----------
    image : (H, W) or (H, W, C) array
        Must match ``camera.image_size``.
    camera, new_camera, alpha, fov
        See :func:`undistort_maps` (at most one of ``new_camera``, ``alpha``, ``fov``).
    maps : UndistortMaps, optional
        Precomputed maps (of ``camera``, from :func:`undistort_maps`), to undistort many images
        with one computation. They already fix the output camera, so ``alpha`` and ``fov``
        cannot be given with them, and ``new_camera`` only if it is ``maps.camera``.

    Returns
    -------
    image : (H', W'[, C]) array, same dtype
    new_camera : Camera
        The pinhole camera of the returned image.

    Raises
    ------
    InputError
        The image is not an array or its size differs from the camera's; ``maps`` together
        with ``alpha``, ``fov`` or another ``new_camera``; more than one output choice.
    """
    import cv2  # resampling only; the geometry above is camcal's

    img = np.asarray(image)
    if img.ndim not in (2, 3) or img.size == 0:
        raise InputError(f"image must be a (H, W) or (H, W, C) array, got shape {img.shape}")
    w, h = _size(camera, None)
    if img.shape[:2] != (h, w):
        raise InputError(
            f"image is {img.shape[1]}x{img.shape[0]} but the camera was calibrated at {w}x{h}; "
            "undistort images of the calibrated size"
        )
    if maps is None:
        maps = undistort_maps(camera, new_camera, alpha, fov)
    else:
        _check_maps(maps, new_camera, alpha, fov)
    out = cv2.remap(
        img,
        maps.map_x,
        maps.map_y,
        interpolation=cv2.INTER_LINEAR,
        borderMode=cv2.BORDER_CONSTANT,
        borderValue=0,
    )
    return out, maps.camera


def _check_maps(maps, new_camera, alpha, fov) -> None:
    if not isinstance(maps, UndistortMaps):
        raise InputError(
            f"maps must be an UndistortMaps from undistort_maps(), got {type(maps).__name__}"
        )
    dropped = [n for n, v in (("alpha", alpha), ("fov", fov)) if v is not None]
    if new_camera is not None and new_camera != maps.camera:
        dropped.append("new_camera (a different camera than maps.camera)")
    if dropped:
        raise InputError(
            f"maps already fix the output camera, so {' and '.join(dropped)} would be ignored; "
            "pass them to undistort_maps() instead, or drop maps"
        )
    w, h = _size(maps.camera, None)
    if maps.map_x.shape != (h, w) or maps.map_y.shape != (h, w):
        raise InputError(
            f"maps are {maps.map_x.shape[1]}x{maps.map_x.shape[0]} but their camera is "
            f"{w}x{h}; build them with undistort_maps()"
        )


def undistort_points(pixels, camera: Camera, new_camera: Camera) -> np.ndarray:
    """Pixels of ``camera`` to pixels of the pinhole camera ``new_camera``.

    Parameters
    ----------
    pixels : (..., 2) array
    camera : Camera
    new_camera : Camera

    Returns
    -------
    (..., 2) array
        NaN where the pixel cannot be unprojected or its ray is behind ``new_camera``.
    """
    uv = as_points(pixels, 2, "pixels")
    rays = camera.unproject(uv)
    ok = np.all(np.isfinite(rays), axis=-1) & (np.nan_to_num(rays[..., 2]) > 0)
    rays = np.where(ok[..., None], rays, np.array([0.0, 0.0, 1.0]))
    out = new_camera.project(rays)
    out[~ok] = np.nan
    return out
