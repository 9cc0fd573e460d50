"""One lock for the Python part of detection, released around OpenCV's long native calls.

``camcal.detect`` runs images on threads. OpenCV's detectors release the GIL, so two threads
searching overlap well; but the numpy part of a detection (sub-pixel refinement, checks) is
many short operations, each releasing and retaking the GIL, and two threads interleaving them
hand the GIL back and forth at every one of them: on 1280x960 images with two threads each
image took twice as long as on one (``python bench/detect.py``), the two threads no faster
than one. So the Python part of every detection runs under this lock, one image at a time,
and each long native call that does not need the GIL (detectors, resizes) runs under
:func:`native`, which lets another thread's Python part run meanwhile.

Where the lock is taken matters as much: an image that took it at its start waited for the
other thread's whole Python part before it could even start its first detector. So an image
runs inside :func:`scope` without the lock, and a finder calls :func:`hold` once its fast
detectors have found a board, when the numpy part begins; the lock then stays with the image
(released around native calls) until its scope ends, so that the refinement, the checks and
the sharpness of one image run in one stretch. An image without a board never takes it. On
20 renders of 1280x960 with two threads (a shared two-core machine, the same code otherwise,
runs interleaved) this cut the time an image waits for the lock from 0.8-1.1 ms to 0.3-0.5
ms, and raised the throughput from the median time per image from 430 to 560 images/s.
With the numpy part later cut to about 1 ms per 1280x960 image, no lock at all was measured
again (interleaved runs, fastest of 3 per image as bench/detect.py takes them): the lock
still won, 685 against 603 images/s on 5 renders of 1280x960, 750 against 722 on 20 (wall
clock 500 against 439), 328 against 322 on 5 of 4000x3000.

The result of a detection does not depend on this (only on its image); a thread outside any
:func:`scope` and :func:`serial` (a direct call of a finder) is not affected.
"""

from __future__ import annotations

import threading
from contextlib import contextmanager

__all__ = ["serial", "native", "scope", "hold"]

_LOCK = threading.Lock()
# Per thread: .held, whether it holds _LOCK; .scoped, whether it is inside scope(); .sticky,
# whether hold() asked for the lock until the end of the scope.
_STATE = threading.local()


def _held() -> bool:
    return getattr(_STATE, "held", False)


def _acquire() -> None:
    _LOCK.acquire()
    _STATE.held = True


def _release() -> None:
    _STATE.held = False
    _LOCK.release()


@contextmanager
def serial():
    """Run the block holding the detection lock (re-entrant within a thread)."""
    if _held():
        yield
        return
    _acquire()
    try:
        yield
    finally:
        if _held() and not getattr(_STATE, "sticky", False):
            _release()


@contextmanager
def native():
    """Run a native call that needs neither the GIL nor the lock: the lock is released for
    the call when this thread holds it, else nothing happens."""
    if not _held():
        yield
        return
    _release()
    try:
        yield
    finally:
        _acquire()


@contextmanager
def scope():
    """One unit of work (an image): the lock :func:`hold` takes inside is released at its end
    (nested scopes are part of the outer one)."""
    if getattr(_STATE, "scoped", False):
        yield
        return
    _STATE.scoped = True
    try:
        yield
    finally:
        _STATE.scoped = False
        _STATE.sticky = False
        if _held():
            _release()


def hold() -> None:
    """Take the lock for the rest of the enclosing :func:`scope` (released around
    :func:`native` calls); outside a scope, nothing happens."""
    if not getattr(_STATE, "scoped", False):
        return
    _STATE.sticky = True
    if not _held():
        _acquire()
