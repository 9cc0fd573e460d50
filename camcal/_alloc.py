"""The C allocator's thresholds, raised once for numpy's short-lived temporaries (Linux, glibc).

glibc's ``malloc`` gives the top of its heap back to the system whenever more than
``M_TRIM_THRESHOLD`` of it is free, and serves each block above ``M_MMAP_THRESHOLD`` by a fresh
``mmap`` that is unmapped when freed. Both thresholds start at 128 KiB and only grow with the
largest mmapped block freed so far. A calibration's linearisation creates and frees tens of
temporaries the size of its observations at every iteration (100 views: 56 KiB each, several
MiB together), so under the default thresholds their pages went back to the system at every
iteration and were faulted in, zero-filled, at the next: about 800 page faults per calibration
of 100 views and 1,300 per 400 views, 10-15 % of the calibration's time (``perf stat``).

:func:`keep_freed_memory` sets the thresholds glibc's own dynamic rule ends at, its ceiling of
32 MiB for ``mmap`` and twice that for the trim: the freed temporaries are then reused from the
heap, and at most 64 MiB of freed memory is kept by the process for reuse (blocks of 32 MiB and
more, as large images, are still mapped and unmapped on their own). It runs once per process,
at the first calibration, and is left in place: setting the thresholds ends glibc's dynamic
adjustment, and its 128 KiB defaults would then be worse for any numpy code than either.

Nothing is changed when the environment already sets one of glibc's ``MALLOC_*_`` tunables
(the user chose), when ``CAMCAL_MALLOC=default`` asks for the system's behaviour, or on a
platform without glibc.
"""

from __future__ import annotations

import os
import platform

__all__ = ["keep_freed_memory"]

# glibc's mallopt parameters (malloc.h)
_M_TRIM_THRESHOLD = -1
_M_MMAP_THRESHOLD = -3
_MMAP_THRESHOLD = 32 << 20  # glibc's DEFAULT_MMAP_THRESHOLD_MAX on 64-bit systems
_TRIM_THRESHOLD = 2 * _MMAP_THRESHOLD  # as its dynamic rule pairs them

_USER_TUNABLES = ("MALLOC_TRIM_THRESHOLD_", "MALLOC_MMAP_THRESHOLD_", "MALLOC_TOP_PAD_",
                  "MALLOC_MMAP_MAX_")

_state: bool | None = None  # None: not decided yet


def keep_freed_memory() -> bool:
    """Raise glibc's trim and mmap thresholds once per process (see the module docstring);
    whether camcal's thresholds are in place (False: the allocator was left as it was)."""
    global _state
    if _state is None:
        _state = _wanted() and _set()
    return _state


def _wanted() -> bool:
    if os.environ.get("CAMCAL_MALLOC", "").strip().lower() == "default":
        return False
    if any(v in os.environ for v in _USER_TUNABLES) or (
            "glibc.malloc." in os.environ.get("GLIBC_TUNABLES", "")):
        return False
    return platform.system() == "Linux" and platform.libc_ver()[0] == "glibc"


def _set() -> bool:
    import ctypes

    try:
        mallopt = ctypes.CDLL(None).mallopt
    except (OSError, AttributeError):
        return False
    mallopt.argtypes = (ctypes.c_int, ctypes.c_int)
    mallopt.restype = ctypes.c_int
    # mallopt returns 1 on success
    return bool(mallopt(_M_MMAP_THRESHOLD, _MMAP_THRESHOLD)) and bool(
        mallopt(_M_TRIM_THRESHOLD, _TRIM_THRESHOLD))
