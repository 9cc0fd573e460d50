"""One lock for the Python part of detection, released around OpenCV's long native calls.

``camcal.detect`` runs images on threads. OpenCV's detectors release the GIL, so two threads
searching overlap well; but the numpy part of a detection (sub-pixel refinement, checks) is
many short operations, each releasing and retaking the GIL, and two threads interleaving them
hand the GIL back and forth at every one of them: on 1280x960 images with two threads each
image took twice as long as on one (``python bench/detect.py``), the two threads no faster
than one. So the Python part of every detection runs under :func:`serial`, one image at a
time, and each long native call that does not need the GIL (detectors, resizes) runs under
:func:`native`, which lets another thread's Python part run meanwhile. The result of a
detection does not depend on this (only on its image); a thread that is not inside
:func:`serial` (a direct call of a finder) is not affected.
"""

from __future__ import annotations

import threading
from contextlib import contextmanager

__all__ = ["serial", "native"]

_LOCK = threading.Lock()
_STATE = threading.local()  # .held: whether this thread holds _LOCK inside serial()


@contextmanager
def serial():
    """Run the block holding the detection lock (re-entrant within a thread)."""
    if getattr(_STATE, "held", False):
        yield
        return
    _LOCK.acquire()
    _STATE.held = True
    try:
        yield
    finally:
        _STATE.held = False
        _LOCK.release()


@contextmanager
def native():
    """Run a native call that needs neither the GIL nor the lock: the lock is released for
    the call when this thread holds it (inside :func:`serial`), else nothing happens."""
    if not getattr(_STATE, "held", False):
        yield
        return
    _STATE.held = False
    _LOCK.release()
    try:
        yield
    finally:
        _LOCK.acquire()
        _STATE.held = True
