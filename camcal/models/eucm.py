"""Extended unified camera model (EUCM), as Basalt and Kalibr (``eucm``) define it.

Khomenko, Enjalbert & Whitehead, "An enhanced unified camera model", IEEE RA-L 2016; in the form
of Usenko, Demmel & Cremers, "The double sphere camera model", 3DV 2018, section 3.3::

    rho = sqrt(beta (X^2 + Y^2) + Z^2)
    m   = (X, Y) / (alpha rho + (1 - alpha) Z)          0 <= alpha <= 1, beta > 0

The unit sphere of the unified model (:mod:`camcal.models.ucm`, ``beta = 1``) becomes an
ellipsoid of revolution. Domain ``Z > -w rho`` with ``w = alpha / (1 - alpha)`` for ``alpha <=
0.5``, ``(1 - alpha) / alpha`` beyond: on its boundary ``d |m| / d theta`` vanishes (for
``alpha > 0.5``) or the denominator does. Unprojection is closed form, defined for ``alpha <=
0.5`` everywhere and otherwise for ``beta |m|^2 < 1 / (2 alpha - 1)`` (strict: on the bound the
ray is on the domain's boundary).

Kalibr's camchain stores ``eucm-none`` intrinsics as ``[alpha, beta, fu, fv, pu, pv]``.
"""

from __future__ import annotations

import numpy as np

from camcal.models.base import Model, register
from camcal.models.ucm import _w, equidistant_fit, unified_project, unified_unproject

__all__ = ["ExtendedUnifiedCamera"]

#: Smallest ``beta`` kept during refinement (Basalt clamps at the same square root of the
#: machine epsilon): at ``beta = 0`` the ellipsoid degenerates into two planes.
BETA_MIN = float(np.sqrt(np.finfo(float).eps))


@register
class ExtendedUnifiedCamera(Model):
    """Extended unified camera model with coefficients ``(alpha, beta)``."""

    name = "eucm"
    dist_names = ("alpha", "beta")
    groups = {}
    description = "extended unified camera model (Khomenko 2016; Kalibr/Basalt eucm), closed form"
    # the 640x480 image reaches 109 degrees off-axis at its corners; the domain ends at
    # 148 degrees
    example = (200.0, 199.0, 321.3, 238.7, 0.2, 0.55, 1.3)
    family = "eucm"
    formats = {"kalibr": "eucm-none", "basalt": "eucm"}
    initialisation = "rays"
    start_free = ()
    bounds = {"alpha": (0.0, 1.0), "beta": (BETA_MIN, np.inf)}
    #: Kalibr's intrinsics order.
    kalibr_order = ("alpha", "beta", "fx", "fy", "cx", "cy")
    format_layouts = {"kalibr": kalibr_order}

    def default_dist(self) -> np.ndarray:
        """``alpha = 0, beta = 1``: the pinhole camera."""
        return np.array([0.0, 1.0])

    def initial_dist(self, max_angle: float) -> np.ndarray:
        """``(alpha, beta)`` closest to the equidistant projection up to ``max_angle`` radians
        (:func:`camcal.models.ucm.equidistant_fit`)."""
        return equidistant_fit(self, max_angle, [2.0 / 3.0, 1.0])

    def max_angle(self, dist) -> float:
        """End of the projection domain, radians off the axis."""
        alpha, beta = (float(v) for v in self.check_dist(dist))
        w = _w(alpha)
        # Z = -w sqrt(beta R^2 + Z^2) on the boundary: tan(theta) = -sqrt(1 - w^2) / (w sqrt(beta))
        return float(np.pi - np.arctan2(np.sqrt(max(1.0 - w * w, 0.0)), w * np.sqrt(beta)))

    def _project_xyz(self, X, Y, Z, dist, jacobian):
        return unified_project(X, Y, Z, float(dist[0]), float(dist[1]), jacobian)

    def unproject(self, m, dist):
        """Closed form (:func:`camcal.models.ucm.unified_unproject`)."""
        dist = self.check_dist(dist)
        return unified_unproject(m, float(dist[0]), float(dist[1]))
