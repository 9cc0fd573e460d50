"""BLAS threads limited inside camcal's solvers (threadpoolctl).

The calibration's dense linear algebra is on small matrices (tens of parameters, 6x6 pose
blocks): a second BLAS thread only adds synchronisation, and on a loaded machine a thread that
waits for a busy core makes each small call many times slower (measured: a 4-camera, 100-frame
rig took 2.0 s instead of 0.17 s with two OpenBLAS threads on a loaded 2-core machine;
``bench/threads.py``). threadpoolctl changes the limit of the BLAS libraries that are loaded,
whatever the environment asked for, and restores it on exit. Its controller inspects the loaded
libraries once per process (about 5 ms); where the environment already asks for one thread
(the command line sets ``OPENBLAS_NUM_THREADS=1``), nothing is inspected.
"""

from __future__ import annotations

import contextlib
import functools
import os

__all__ = ["blas_threads"]

_controller = None
_ENV = ("OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS", "OMP_NUM_THREADS")


def _already(limit: int) -> bool:
    """The environment already limits the BLAS to ``limit`` threads (read at its load)."""
    return limit == 1 and (_one_cpu() or any(os.environ.get(v) == "1" for v in _ENV))


@functools.lru_cache(maxsize=1)
def _one_cpu() -> bool:
    # os.cpu_count reads the system's CPU list each time (tens of microseconds, on every
    # calibration); the machine does not change within a process
    return os.cpu_count() == 1


@contextlib.contextmanager
def blas_threads(limit: int | None):
    """Within the block, the loaded BLAS libraries use at most ``limit`` threads (None: as they
    are)."""
    global _controller
    if limit is None or _already(limit):
        yield
        return
    if _controller is None:
        from threadpoolctl import ThreadpoolController

        _controller = ThreadpoolController()
    with _controller.limit(limits=limit, user_api="blas"):
        yield
