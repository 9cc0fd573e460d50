"""Lens-model registry: ``camcal.models.names()``, ``camcal.models.get(name)``.

Importing this package registers every built-in model; ``names()`` lists them in the order
below (simplest first). A configured family is named with its configuration
(``splined:order=3:nx=16:ny=12:fov=120``): ``get`` parses any configuration of it, ``names()``
lists its default one.
"""

# isort: off
from camcal.models import pinhole  # noqa: F401  (registers)
from camcal.models import radial  # noqa: F401
from camcal.models import opencv  # noqa: F401
from camcal.models import fisheye  # noqa: F401
from camcal.models import ucm  # noqa: F401
from camcal.models import eucm  # noqa: F401
from camcal.models import ds  # noqa: F401
from camcal.models import ocam  # noqa: F401
from camcal.models import splined  # noqa: F401
# isort: on
from camcal.models.base import (
    CORE_GROUPS,
    CORE_NAMES,
    Model,
    PerspectiveModel,
    get,
    names,
    register,
)
from camcal.models.splined import Splined

__all__ = [
    "CORE_GROUPS", "CORE_NAMES", "Model", "PerspectiveModel", "Splined", "get", "names", "register",
]
