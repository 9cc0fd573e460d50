"""The ideal pinhole camera: no distortion."""

from __future__ import annotations

import numpy as np

from camcal.models.base import PerspectiveModel, register


@register
class Pinhole(PerspectiveModel):
    """The lecture's ideal camera ``lambda p = K [R | t] X``: distorted = ideal coordinates."""

    name = "pinhole"
    dist_names = ()
    description = "ideal pinhole camera, no distortion"

    def distort(self, xy, dist, jacobian=False):
        m = np.array(xy, dtype=np.float64, copy=True)
        if not jacobian:
            return m
        J = np.zeros(m.shape[:-1] + (2, 2))
        J[..., 0, 0] = 1.0
        J[..., 1, 1] = 1.0
        return m, J, np.zeros(m.shape[:-1] + (2, 0))

    def undistort(self, m, dist):
        xy = np.array(m, dtype=np.float64, copy=True)
        return xy, np.all(np.isfinite(xy), axis=-1)
