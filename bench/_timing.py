"""Timing helper shared by the benchmarks (run as ``python bench/NAME.py``, so this folder is on
the import path)."""

from __future__ import annotations

import time

import numpy as np


def median_time(fn, repeat: int, warm_up: bool = True) -> float:
    """Median wall time of ``repeat`` calls of ``fn()``, seconds; after one untimed call (page
    faults, caches, lazy imports) unless ``warm_up`` is False."""
    if warm_up:
        fn()
    times = []
    for _ in range(max(1, int(repeat))):
        t0 = time.perf_counter()
        fn()
        times.append(time.perf_counter() - t0)
    return float(np.median(times))
