"""Warnings attributed to the user's line: the one mechanism every camcal warning goes through.

A library warning is only useful when it points at the call that caused it. Threading a
``stacklevel`` through the layers of a pipeline gets it wrong as soon as one layer is added or a
function is called from elsewhere (a warning pointing at ``camcal/calibration/...`` or at
``sys:1``). :func:`warn` instead counts the frames from its caller out to the first frame whose
code lies outside the camcal package - the user's call of the public function - and passes that
as ``stacklevel``, so the warning's file and line are the user's whatever path led to it.
"""

from __future__ import annotations

import os
import sys
import warnings

__all__ = ["warn", "warn_all"]

_PACKAGE = os.path.dirname(os.path.abspath(__file__)) + os.sep


def _outside_level() -> int:
    """``stacklevel`` of the first frame outside camcal, as seen from :func:`warn`'s caller."""
    frame = sys._getframe(2)  # warn's caller
    level = 2
    while frame is not None and frame.f_code.co_filename.startswith(_PACKAGE):
        frame = frame.f_back
        level += 1
    # no frame outside camcal (the package's own entry point, ``python -m camcal``): the
    # outermost frame is as good as any
    return level if frame is not None else level - 1


def warn(message: str, category: type[Warning] = UserWarning) -> None:
    """Issue ``message`` as a ``category`` warning attributed to the user's call.

    Parameters
    ----------
    message : str
    category : Warning subclass
    """
    warnings.warn(message, category, stacklevel=_outside_level())


def warn_all(messages, category: type[Warning] = UserWarning) -> None:
    """:func:`warn` each of ``messages`` (an iterable of str) in order."""
    level = _outside_level()
    for m in messages:
        warnings.warn(m, category, stacklevel=level)
