"""``detect``: find a target in many images, in parallel, one :class:`Detection` per image."""

from __future__ import annotations

import multiprocessing as mp
import os
import time
from collections.abc import Callable, Iterable
from concurrent.futures import ProcessPoolExecutor, as_completed
from concurrent.futures.process import BrokenProcessPool

import cv2
import numpy as np

from camcal.detect.detection import Detection
from camcal.detect.finders import FinderOptions, find, sharpness
from camcal.detect.images import read_gray, to_gray
from camcal.errors import InputError
from camcal.targets import CircleGrid, parse

__all__ = ["detect", "detect_one"]


def detect_one(image, target, source=0, options: FinderOptions | None = None) -> Detection:
    """Detect ``target`` in one image (path or array); never raises for a bad image.

    Parameters
    ----------
    image : str, os.PathLike or array
    target : Target or spec string
    source : str or int
        Recorded as ``Detection.source`` for arrays (a path records itself).
    options : FinderOptions, optional

    Returns
    -------
    Detection
    """
    t = parse(target)
    t0 = time.perf_counter()
    if isinstance(image, (str, os.PathLike)):
        source = os.fspath(image)
        gray, reason = read_gray(image)
    else:
        gray, reason = to_gray(image)
    if gray is None:
        return Detection(source, None, ok=False, reason=reason, target=t.spec,
                         seconds=time.perf_counter() - t0)
    size = (int(gray.shape[1]), int(gray.shape[0]))
    try:
        ids, pixels, ambiguous, reason = find(gray, t, options)
    except cv2.error as exc:  # a detector rejecting an odd image is a per-image failure
        ids, reason = None, f"OpenCV error while detecting: {str(exc).strip().splitlines()[-1]}"
    if ids is None:
        return Detection(source, size, ok=False, reason=reason, target=t.spec,
                         seconds=time.perf_counter() - t0)
    return Detection(
        source,
        size,
        ids=ids,
        pixels=pixels,
        object_points=t.object_points[ids].copy(),
        ok=True,
        target=t.spec,
        sharpness=_sharpness(gray, pixels, t),
        ambiguous=bool(ambiguous),
        seconds=time.perf_counter() - t0,
    )


def _sharpness(gray, pixels, t) -> float:
    if isinstance(t, CircleGrid) and pixels.shape[0] > 1:
        # A circle's centre is flat; the patch must reach its rim (radius ~ 0.25-0.35 of the
        # distance to the nearest circle).
        d = np.linalg.norm(pixels[:, None] - pixels[None], axis=-1)
        np.fill_diagonal(d, np.inf)
        r = int(np.clip(round(0.45 * np.median(d.min(axis=1))), 3, 40))
        return sharpness(gray, pixels, r)
    return sharpness(gray, pixels)


def _pool_context():
    """Fork where available: workers start in milliseconds and callers' scripts need no
    ``if __name__ == "__main__"`` guard (spawn re-imports the main module)."""
    if "fork" in mp.get_all_start_methods():
        return mp.get_context("fork")
    return mp.get_context("spawn")


def _worker_init():
    # One process per core already, so OpenCV's own threads would only oversubscribe the
    # cores. 0 (sequential) and not 1: in a forked child, setNumThreads(1) waits for the
    # parent's pool threads, which do not exist there, and hangs.
    cv2.setNumThreads(0)


# Image lists handed to forked workers by inheritance (copy-on-write) instead of pickling
# megabytes per image through a pipe; keyed so that concurrent detect() calls do not mix.
_INHERITED: dict[int, list] = {}


def _job(args):
    k, image, spec, source, options, token = args
    if token is not None:
        image = _INHERITED[token][k]
    try:
        return k, detect_one(image, spec, source, options)
    except Exception as exc:  # noqa: BLE001 - one odd image must not cost the others' results
        src = os.fspath(image) if isinstance(image, (str, os.PathLike)) else source
        return k, Detection(src, None, ok=False, target=spec,
                            reason=f"internal error on this image: {type(exc).__name__}: {exc}")


def _isolated(job, image, ctx, spec) -> Detection:
    """Run one job in a fresh one-worker pool; a Detection with a reason if it dies too."""
    try:
        with ProcessPoolExecutor(max_workers=1, mp_context=ctx, initializer=_worker_init) as ex:
            return ex.submit(_job, job).result()[1]
    except BrokenProcessPool:
        src = os.fspath(image) if isinstance(image, (str, os.PathLike)) else job[0]
        return Detection(src, None, ok=False, target=spec,
                         reason="the detection worker process died on this image "
                                "(OpenCV crashed or the system ran out of memory)")


def detect(
    images: Iterable,
    target,
    workers: int | None = None,
    progress: Callable[[int, int, Detection], None] | None = None,
    options: FinderOptions | None = None,
) -> list[Detection]:
    """Find a calibration target in each image.

    Each image is first searched on a copy reduced to about 640 pixels (bounded time on
    empty, dark or huge images), then its points are refined with ``cv2.cornerSubPix`` at full
    resolution (see :mod:`camcal.detect.finders`). A failure on one image (missing file, not an
    image, no board) becomes ``ok=False`` with a ``reason``; the other images still finish.

    Parameters
    ----------
    images : iterable of paths or arrays
        Paths (str / PathLike) or image arrays (grey or BGR, uint8/uint16/float).
    target : Target or spec string
        e.g. ``"chessboard:9x6:0.025"`` (see :mod:`camcal.targets`).
    workers : int, optional
        Processes to use; default one per core. 1 runs in this process.
    progress : callable, optional
        ``progress(done, total, detection)``, called in this process as each image finishes
        (in completion order).
    options : FinderOptions, optional

    Returns
    -------
    list of Detection
        One per image, in input order.

    Raises
    ------
    InputError
        Malformed target spec, ``images`` a single string or not iterable, bad ``workers``.
    """
    t = parse(target)
    if isinstance(images, (str, os.PathLike)) or (
        isinstance(images, np.ndarray) and images.ndim == 2
    ):
        raise InputError("images must be a list of paths or arrays; wrap a single image in [ ]")
    try:
        items = list(images)
    except TypeError:
        raise InputError(
            f"images must be an iterable of paths or arrays, got {type(images).__name__}"
        ) from None
    n = len(items)
    if workers is None:
        workers = os.cpu_count() or 1
    if int(workers) != workers or workers < 1:
        raise InputError(f"workers must be a positive integer, got {workers!r}")
    workers = min(int(workers), max(1, n))
    out: list[Detection | None] = [None] * n
    jobs = [(k, im, t.spec, k, options, None) for k, im in enumerate(items)]
    if workers == 1:
        for done, job in enumerate(jobs, start=1):
            k, d = _job(job)
            out[k] = d
            if progress is not None:
                progress(done, n, d)
        return out
    ctx = _pool_context()
    token = None
    if ctx.get_start_method() == "fork":
        token = id(items)
        _INHERITED[token] = items
        jobs = [(k, None, t.spec, k, options, token) for k in range(n)]
    try:
        with ProcessPoolExecutor(max_workers=workers, mp_context=ctx,
                                 initializer=_worker_init) as ex:
            futures = {ex.submit(_job, job): job[0] for job in jobs}
            for done, fut in enumerate(as_completed(futures), start=1):
                try:
                    k, d = fut.result()
                except BrokenProcessPool:
                    # A worker died (OpenCV crashed, or the OS killed it) and took the pool
                    # with it: rerun this image alone, so only the culprit fails.
                    k = futures[fut]
                    d = _isolated(jobs[k], items[k], ctx, t.spec)
                out[k] = d
                if progress is not None:
                    progress(done, n, d)
    finally:
        _INHERITED.pop(token, None)
    return out
