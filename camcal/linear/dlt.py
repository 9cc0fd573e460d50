"""The 3x4 projection matrix: composition (and, later, DLT estimation and decomposition)."""

from __future__ import annotations

import numpy as np

from camcal._checks import as_matrix
from camcal.geometry.pose import Pose

__all__ = ["compose_projection"]


def compose_projection(K, cam_from_world: Pose) -> np.ndarray:
    """The lecture's projection matrix ``M = K [R | t]`` (3x4).

    Parameters
    ----------
    K : (3, 3) array
    cam_from_world : Pose

    Returns
    -------
    (3, 4) array
    """
    K = as_matrix(K, (3, 3), "K")
    return K @ np.hstack([cam_from_world.R, cam_from_world.t[:, None]])
