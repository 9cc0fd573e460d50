"""Synthetic lenses that no parametric model fits, for checks of rich models.

:func:`bumped_lens` makes a ground-truth camera whose distortion is a smooth barrel, a decentred
element (the tangential terms a tilted lens group leaves) and a local bump (a small displacement
confined to one region of the image, as a flaw in an element or a glued filter leaves). The
camera is a splined camera on a grid finer than the bump, so its projection is exact and fast and
it works wherever a camera does (``render``, ``observe``, ``random_poses``); a lean model such as
``opencv8`` cannot follow the bump, while a splined model with knots at the bump's scale can.
"""

from __future__ import annotations

import math

import numpy as np

from camcal.camera import Camera
from camcal.errors import InputError
from camcal.models.splined import model as splined_model

__all__ = ["bumped_lens"]


def bumped_lens(
    image_size: tuple[int, int] = (640, 480),
    fov_deg: float = 100.0,
    bump_px: float = 2.0,
    bump_at: tuple[float, float] = (0.72, 0.3),
    bump_radius: float = 0.08,
    decentre_px: float = 1.0,
    k1: float = -0.05,
    grid: tuple[int, int] = (40, 30),
) -> Camera:
    """A splined camera with a barrel, a decentred element and a local bump.

    Parameters
    ----------
    image_size : (width, height)
        Pixels.
    fov_deg : float
        Horizontal field of view of the undistorted stereographic core, degrees (0, 180).
    bump_px : float
        Largest displacement of the bump, pixels (pointing away from the image centre).
    bump_at : (float, float)
        Centre of the bump as fractions of the image width and height.
    bump_radius : float
        Gaussian radius of the bump as a fraction of the image width.
    decentre_px : float
        Tangential (decentring) displacement at the image's horizontal edge, pixels.
    k1 : float
        Barrel coefficient of ``m = u (1 + k1 |u|^2 / u_edge^2)``: the relative shrink at the
        horizontal edge.
    grid : (nx, ny)
        Knots of the splined ground truth (cubic); fine enough for the bump.

    Returns
    -------
    Camera
        Model ``splined:order=3:nx=..:ny=..:fov=..`` with ``image_size``; its knots reproduce
        the distortion above to ~1e-3 px over the image (a least-squares fit, then exact: the
        returned camera *is* the ground truth).

    Raises
    ------
    InputError
        A field of view outside (0, 180) degrees or a bad image size.
    """
    w, h = (int(v) for v in image_size)
    if w <= 0 or h <= 0:
        raise InputError(f"image_size must be positive (width, height), got {image_size!r}")
    if not 0.0 < fov_deg < 180.0:
        raise InputError(f"fov_deg must be in (0, 180) degrees, got {fov_deg}")
    u_img = 2.0 * math.tan(math.radians(fov_deg) / 4.0)  # stereographic u at the image edge
    f = (w / 2.0) / u_img
    # The grid's field of view covers the image's with a margin (the corners, the barrel).
    lens = splined_model(3, grid[0], grid[1], min(359, int(math.ceil(1.3 * fov_deg))))
    ex, ey = lens.knot_extent()
    g = np.linspace(-1.0, 1.0, 4 * max(grid))
    u = np.stack(np.meshgrid(g * ex, g * ey), axis=-1).reshape(-1, 2)
    r2 = (u * u).sum(-1) / (u_img * u_img)
    m = u * (1.0 + k1 * r2)[:, None]
    # decentring: OpenCV's p1, p2 shape, scaled to decentre_px at the horizontal edge
    p = decentre_px / f / u_img**2 / 3.0
    x, y = u[:, 0], u[:, 1]
    rr = x * x + y * y
    m[:, 0] += p * (rr + 2 * x * x) + 2 * p * x * y
    m[:, 1] += p * (rr + 2 * y * y) + 2 * p * x * y
    # the bump, in normalised units: centre and radius from the image, direction outwards
    cx, cy = (w - 1) / 2.0, (h - 1) / 2.0
    c = np.array([(bump_at[0] * w - cx) / f, (bump_at[1] * h - cy) / f])
    sigma = bump_radius * w / f
    amp = np.exp(-((u - c) ** 2).sum(-1) / (2 * sigma * sigma)) * (bump_px / f)
    out = c / max(float(np.hypot(*c)), 1e-12)
    m += amp[:, None] * out
    dist = lens.fit_knots(u, m)
    return Camera(lens, params=np.concatenate([[f, f, cx, cy, 0.0], dist]),
                  image_size=(w, h))
