"""Lens-model registry: ``camcal.models.names()``, ``camcal.models.get(name)``.

Importing this package registers every built-in model.
"""

from camcal.models import pinhole  # noqa: F401  (registers)
from camcal.models.base import CORE_NAMES, Model, PerspectiveModel, get, names, register

__all__ = ["CORE_NAMES", "Model", "PerspectiveModel", "get", "names", "register"]
