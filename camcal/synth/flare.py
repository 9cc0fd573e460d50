"""Rendered views under an off-axis flare, for the corner refinements' bias (issue 26).

Two scenes, each a 640x480 ``opencv5`` camera with barrel distortion and a chessboard rendered
with :class:`~camcal.synth.render.Band` s (part of the light magnified and defocused: lateral
and longitudinal colour mixed into grey, a faint flare on the outer side of every edge that
grows with the distance from the axis, as real lenses show):

* ``"moderate"``: a 9x6 board of 30 mm, a fifth of the light magnified 0.8 % and defocused
  1.8 px (the trend of OpenCV's sample images: the plain symmetry +0.15-0.3 px beyond 200 px);
* ``"strong"``: a 13x12 board of 20 mm, three tenths of the light magnified 1.5 % and
  defocused 2.5 px (the trend of a held-out real set of another lens: +0.4-0.6 px beyond
  250 px).
"""

from __future__ import annotations

import numpy as np

from camcal.camera import Camera
from camcal.errors import InputError
from camcal.synth.hard import HardSet
from camcal.synth.render import Band, render
from camcal.synth.scene import random_poses
from camcal.targets import parse

__all__ = ["FLARES", "flare_set"]

FLARES = ("moderate", "strong")


def _scene(strength: str, n_views: int):
    if strength == "moderate":
        K = [[535.0, 0, 342.0], [0, 535.0, 234.0], [0, 0, 1]]
        cam = Camera("opencv5", K=K, dist=[-0.28, 0.1, 0, 0, 0], image_size=(640, 480))
        t = parse("chessboard:9x6:0.03")
        poses = random_poses(cam, t, n_views, seed=7, tilt_deg=(10, 45), fill=(0.45, 0.75))
        return cam, t, poses, [Band(0.8), Band(0.2, 0.008, 1.8)]
    K = [[540.0, 0, 318.0], [0, 540.0, 242.0], [0, 0, 1]]
    cam = Camera("opencv5", K=K, dist=[-0.35, 0.15, 0, 0, 0], image_size=(640, 480))
    t = parse("chessboard:13x12:0.02")
    poses = random_poses(cam, t, n_views, seed=3, tilt_deg=(10, 40), fill=(0.5, 0.8))
    return cam, t, poses, [Band(0.7), Band(0.3, 0.015, 2.5)]


def flare_set(strength: str, n_views: int, views=None, flare: bool = True) -> HardSet:
    """Render a flare scene (see the module docstring): blur 0.8 px, noise 1.5 grey levels,
    view ``k`` rendered with seed ``k``.

    Parameters
    ----------
    strength : {"moderate", "strong"}
    n_views : int
        Poses drawn.
    views : sequence of int, optional
        Render only these of them (all by default); ``poses`` and ``renderings`` hold those.
    flare : bool
        False: the same views without the flare (one band).

    Raises
    ------
    InputError
        Unknown strength or bad count.
    """
    if strength not in FLARES:
        raise InputError(f"unknown flare {strength!r}; choose one of {', '.join(FLARES)}")
    if int(n_views) != n_views or n_views < 1:
        raise InputError(f"n_views must be a positive integer, got {n_views!r}")
    cam, t, poses, bands = _scene(strength, int(n_views))
    ks = range(len(poses)) if views is None else [int(k) for k in views]
    chosen = [poses[k] for k in ks]
    rs = [render(cam, t, poses[k], blur_px=0.8, noise=1.5, seed=k,
                 bands=bands if flare else None) for k in ks]
    return HardSet(f"{strength} flare" if flare else "clean", cam, t, chosen, rs)


def radial_error(found: np.ndarray, truth: np.ndarray, centre) -> tuple:
    """``(radial, distance)``, both ``(n,)``: the component of ``found - truth`` (``(n, 2)``
    pixels) along the direction from ``centre`` (``(2,)``, the principal point) to the true
    corner (positive: outwards), and the corner's distance from it."""
    out = np.asarray(truth, dtype=np.float64) - np.asarray(centre, dtype=np.float64)
    dist = np.linalg.norm(out, axis=1)
    return np.sum((np.asarray(found) - truth) * out, axis=1) / dist, dist
