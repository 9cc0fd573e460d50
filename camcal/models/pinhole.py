"""The ideal pinhole camera: no distortion."""

from __future__ import annotations

import numpy as np

from camcal.models.base import FILE_CORE, FormatAlias, PerspectiveModel, register


@register
class Pinhole(PerspectiveModel):
    """The lecture's ideal camera ``lambda p = K [R | t] X``: distorted = ideal coordinates."""

    name = "pinhole"
    dist_names = ()
    groups = {}
    description = "ideal pinhole camera, no distortion"
    example = (520.0, 515.0, 321.3, 238.7, 0.4)
    # the empty member of the OpenCV family: an opencv camera with every coefficient zero
    family = "opencv"
    formats = {"opencv": "pinhole", "colmap": "PINHOLE", "mrcal": "LENSMODEL_PINHOLE",
               "basalt": "pinhole"}
    # COLMAP's single-focal pinhole, read as fx = fy
    format_aliases = {"colmap": {"SIMPLE_PINHOLE": FormatAlias((("fx", "fy"),) + FILE_CORE[2:])}}
    opencv_api = "calib3d"

    def _distort_xy(self, x, y, dist, jacobian):
        if not jacobian:
            return x, y
        one = np.ones_like(x)
        zero = np.zeros_like(x)
        return x, y, (one, zero, zero, one), np.zeros((2, 0) + x.shape)

    def undistort(self, m, dist):
        xy = np.array(m, dtype=np.float64, copy=True)
        return xy, np.all(np.isfinite(xy), axis=-1)
