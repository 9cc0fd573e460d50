"""Executors for a batch: Dask's, when it is installed (``pip install camcal[dask]``).

camcal runs its jobs on any :class:`concurrent.futures.Executor` and never schedules them
itself; these only make Dask's: :func:`dask_executor` starts a ``LocalCluster`` of worker
processes on this machine, or connects to an existing cluster's scheduler, and yields
``client.get_executor()``.
"""

from __future__ import annotations

import contextlib
import logging
from collections.abc import Iterator

from camcal.errors import InputError

__all__ = ["dask_executor"]

_INSTALL = "pip install 'camcal[dask]' (or pip install 'dask[distributed]')"


def _distributed():
    try:
        import distributed
    except ImportError:
        raise InputError(f"--workers and --scheduler run the jobs on Dask, which is not "
                         f"installed: {_INSTALL}") from None
    return distributed


@contextlib.contextmanager
def dask_executor(workers: int | None = None, scheduler: str | None = None,
                  timeout: float = 30.0) -> Iterator:
    """A Dask executor: a local cluster of ``workers`` processes (one thread each), or the
    cluster whose scheduler is at ``scheduler`` (``tcp://host:8786``).

    Raises
    ------
    InputError
        Dask is not installed (the message says how to install it), both or neither of
        ``workers`` and ``scheduler`` given, no scheduler at the address.
    """
    if (workers is None) == (scheduler is None):
        raise InputError("give either workers (a local cluster) or scheduler (an existing "
                         "cluster)")
    distributed = _distributed()
    if scheduler is not None:
        try:
            client = distributed.Client(scheduler, timeout=timeout)
        except (OSError, TimeoutError) as exc:
            raise InputError(f"cannot reach the Dask scheduler at {scheduler}: {exc}; start it "
                             "(dask scheduler) or check the address") from None
        with client:
            yield client.get_executor()
        return
    if isinstance(workers, bool) or not isinstance(workers, int) or workers < 1:
        raise InputError(f"workers must be a positive integer, got {workers!r}")
    cluster = distributed.LocalCluster(n_workers=workers, threads_per_worker=1,
                                       processes=True, dashboard_address=None,
                                       silence_logs=logging.ERROR)
    with cluster, distributed.Client(cluster) as client:
        yield client.get_executor()
