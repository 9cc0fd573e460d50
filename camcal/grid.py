"""Regular grids of pixels over an image, and the image's central region.

Maps over the image (projection differences, the valid region, uncertainty maps) are evaluated
on the same kind of grid, so that they can be overlaid and compared: ``nx`` by ``ny`` pixel
centres spaced evenly from the first to the last pixel of each axis (the image corners are
sampled; pixel ``(0, 0)`` is the centre of the top-left pixel, see ``docs/conventions.md``).
"""

from __future__ import annotations

import numpy as np

from camcal.errors import InputError

__all__ = ["DEFAULT_GRID", "check_image_size", "image_grid", "central_mask"]

#: ``(nx, ny)``: the default map resolution (mrcal's differencing and uncertainty maps use a
#: grid of this size too).
DEFAULT_GRID: tuple[int, int] = (60, 40)


def check_image_size(image_size, name: str = "image_size", minimum: int = 1) -> tuple[int, int]:
    """``image_size`` as ``(width, height)`` ints of at least ``minimum`` pixels each.

    Raises
    ------
    InputError
        Not two integers of at least ``minimum``.
    """
    try:
        w, h = (int(s) for s in image_size)
    except (TypeError, ValueError):
        raise InputError(f"{name} must be (width, height) in pixels, got {image_size!r}") from None
    if w < minimum or h < minimum:
        least = "positive" if minimum <= 1 else f"at least {minimum}x{minimum} pixels"
        raise InputError(f"{name} must be {least} (width, height), got {image_size!r}")
    return w, h


def image_grid(image_size, shape=DEFAULT_GRID) -> np.ndarray:
    """Pixel centres of an ``nx`` by ``ny`` grid covering the image.

    Parameters
    ----------
    image_size : (width, height)
        Pixels.
    shape : (nx, ny), default (60, 40)
        Grid points along u and along v (at least 2 each).

    Returns
    -------
    (ny, nx, 2) array
        ``[j, i] = (u_i, v_j)`` with ``u_i`` evenly spaced over ``[0, width - 1]`` and ``v_j``
        over ``[0, height - 1]``: row-major like an image, so ``plt.imshow(field)`` shows it
        the right way up.

    Raises
    ------
    InputError
        Bad ``image_size`` or ``shape``.
    """
    w, h = check_image_size(image_size)
    try:
        nx, ny = (int(s) for s in shape)
    except (TypeError, ValueError):
        raise InputError(f"grid shape must be (nx, ny), got {shape!r}") from None
    if nx < 2 or ny < 2:
        raise InputError(f"grid shape must have at least 2 points per axis, got {shape!r}")
    u = np.linspace(0.0, w - 1.0, nx)
    v = np.linspace(0.0, h - 1.0, ny)
    grid = np.empty((ny, nx, 2))
    grid[..., 0] = u[None, :]
    grid[..., 1] = v[:, None]
    return grid


def central_mask(pixels, image_size, fraction: float = 0.8) -> np.ndarray:
    """Which pixels lie in the central ``fraction`` of the image.

    The central region is the box centred on the image centre ``((w - 1) / 2, (h - 1) / 2)``
    whose width and height are ``fraction`` of the image's (``fraction = 0.8`` leaves a 10 %
    margin on every side). It is centred on the image, not on the principal point, so two
    cameras of the same image agree on it.

    Parameters
    ----------
    pixels : (..., 2) array
    image_size : (width, height)
    fraction : float in (0, 1]

    Returns
    -------
    (...,) bool array

    Raises
    ------
    InputError
        ``fraction`` outside ``(0, 1]``.
    """
    w, h = check_image_size(image_size)
    fraction = float(fraction)
    if not 0.0 < fraction <= 1.0:
        raise InputError(f"the central fraction must lie in (0, 1], got {fraction}")
    p = np.asarray(pixels, dtype=np.float64)
    # Half-extents measured on the image's full extent [-0.5, w - 0.5]; a tiny tolerance keeps
    # grid points that sit exactly on the border (fraction = 1) inside despite rounding.
    hu = 0.5 * fraction * w + 1e-9
    hv = 0.5 * fraction * h + 1e-9
    return (np.abs(p[..., 0] - 0.5 * (w - 1)) <= hu) & (np.abs(p[..., 1] - 0.5 * (h - 1)) <= hv)
