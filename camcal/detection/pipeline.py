"""``detect``: find a target in many images, in parallel, one :class:`Detection` per image.

Parallelism is by threads, not processes. OpenCV releases the GIL in its detectors and numpy
in its array loops, so threads share the work; a process pool forked from a parent whose
OpenCV and BLAS thread pools are running can deadlock (fork copies locks held by threads that
do not exist in the child), and the safe start methods pay for an interpreter per worker,
re-importing camcal and cv2 and pickling every image array into it. Measured on 20 images of
1280x960 with two workers (``python bench/detect.py --pools``, a shared two-core machine):
threads 0.08-0.09 s per call, fork 0.11-0.13 s, forkserver 1.1-1.2 s and spawn 1.4 s (a fresh
pool per call, as ``detect`` would need). A detection depends on its image only (see the
seeding in :mod:`camcal.detection.finders`), so the result is the same for any worker count; a
hard crash inside OpenCV ends the whole process, as in any script calling OpenCV.

The numpy part of each detection runs under one lock, released around OpenCV's detectors and
resizes (:mod:`camcal.detection._serial`): two threads interleaving many short numpy operations
pass the GIL back and forth at each of them, which made each image of 1280x960 take about
twice as long on two threads as on one. An image takes the lock only when its finder has
found a board and its refinement begins, and keeps it to the end of the image, so that one
image's detectors run while the other's numpy part does.
"""

from __future__ import annotations

import os
import threading
from collections import deque
from collections.abc import Callable, Iterable

import numpy as np

from camcal.detection.detection import Detection
from camcal.detection.finders import FinderOptions
from camcal.detection.single import detect_one
from camcal.errors import InputError
from camcal.targets import parse

__all__ = ["detect", "detect_one"]


def _job(k, image, t, options, bit_depth):
    # The parsed target, not its spec: parsing builds the board's points again for each image.
    try:
        return k, detect_one(image, t, k, options, bit_depth=bit_depth)
    except Exception as exc:  # noqa: BLE001 - one odd image must not cost the others' results
        src = os.fspath(image) if isinstance(image, (str, os.PathLike)) else k
        return k, Detection(src, None, ok=False, target=t.spec,
                            reason=f"internal error on this image: {type(exc).__name__}: {exc}")


def detect(
    images: Iterable,
    target,
    workers: int | None = None,
    progress: Callable[[int, int, Detection], None] | None = None,
    options: FinderOptions | None = None,
    *,
    bit_depth: int | None = None,
    every: int = 1,
    max_frames: int | None = None,
) -> list[Detection]:
    """Find a calibration target in each image.

    Each image is first searched on a copy reduced to about 640 pixels (bounded time on
    empty, dark or huge images), with slower searches only where that fails, then its points
    are refined at full resolution (see :mod:`camcal.detection.finders` and
    :mod:`camcal.detection.refine`). A failure on one image (missing file, not an image, no
    board) becomes ``ok=False`` with a ``reason``; the other images still finish. The result
    depends on the images only: the same for any ``workers`` and any run.

    Parameters
    ----------
    images : iterable of paths or arrays, or a video, folder or glob pattern
        Paths (str / PathLike) or image arrays (grey, BGR or BGRA; uint8, uint16 or any
        integer type, float). A video (``"capture.mp4"``, alone or in the list) gives one
        Detection per frame, with ``source`` ``"capture.mp4#123"`` and ``frame`` 123 (see
        :mod:`camcal.frames`); a folder or a pattern (``"frames/*.png"``) its images in
        natural order.
    target : Target or spec string
        e.g. ``"chessboard:9x6:0.025"`` (see :mod:`camcal.targets`).
    workers : int, optional
        Threads to use; default one per core. 1 runs in the calling thread.
    progress : callable, optional
        ``progress(done, total, detection)``, called in the calling thread as each image
        finishes (in completion order).
    options : FinderOptions, optional
    bit_depth : int, optional
        Bits per sample of every image (e.g. 12 for a 12-bit sensor stored in uint16); by
        default each image's depth is read from its values.
    every : int
        Detect only every ``every``-th image or frame (1: all).
    max_frames : int, optional
        Detect at most this many images or frames.

    Returns
    -------
    list of Detection
        One per image, in input order.

    Raises
    ------
    InputError
        Malformed target spec, ``images`` a single image path or not iterable, bad ``workers``
        or ``bit_depth``; a missing, unreadable or truncated video (naming the frame).
    """
    t = parse(target)
    images = _frames_input(images, every, max_frames, t, workers, progress, options, bit_depth)
    if isinstance(images, _Done):
        return images.detections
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
    if bit_depth is not None and (
        isinstance(bit_depth, bool) or not isinstance(bit_depth, (int, np.integer))
        or not 1 <= bit_depth <= 32
    ):
        raise InputError(f"bit_depth must be an integer from 1 to 32 (e.g. 12), got {bit_depth!r}")
    n = len(items)
    if workers is None:
        workers = os.cpu_count() or 1
    if isinstance(workers, bool) or int(workers) != workers or workers < 1:
        raise InputError(f"workers must be a positive integer, got {workers!r}")
    workers = min(int(workers), max(1, n))
    out: list[Detection | None] = [None] * n
    if workers == 1:
        for done, (k, im) in enumerate(enumerate(items), start=1):
            out[k] = _job(k, im, t, options, bit_depth)[1]
            if progress is not None:
                progress(done, n, out[k])
        return out
    results = _threaded(items, workers, lambda k, im: _job(k, im, t, options, bit_depth))
    try:  # closed at once on an exception, which stops the threads (see _threaded)
        for done, (k, d) in enumerate(results, start=1):
            out[k] = d
            if progress is not None:
                progress(done, n, d)
    finally:
        results.close()
    return out


class _Done:
    def __init__(self, detections):
        self.detections = detections


def _frames_input(images, every, max_frames, t, workers, progress, options, bit_depth):
    """Videos, folders and patterns go through :mod:`camcal.frames` (a video is streamed,
    never held in memory); a list of images comes back as it is (sliced by ``every`` and
    ``max_frames``)."""
    single = isinstance(images, str | os.PathLike)
    listed = isinstance(images, list | tuple)
    if every == 1 and max_frames is None and not single and not (
            listed and any(isinstance(x, str | os.PathLike) for x in images)):
        return images  # arrays or an iterator: as before
    from camcal.frames import address, sources

    if single:
        p = os.fspath(images)
        if not (address.is_video(p) or os.path.isdir(p)
                or (not os.path.exists(p) and any(c in p for c in "*?["))):
            raise InputError("images must be a list of paths or arrays; wrap a single image in "
                             "[ ] (a video, a folder or a pattern such as 'frames/*.png' is "
                             "read as a whole)")
        items = sources.expand_paths(p)
    else:
        items = [x for it in images for x in (
            sources.expand_paths(it) if isinstance(it, str | os.PathLike) and os.path.isdir(it)
            else [it])]
    if any(address.is_video(x) for x in items):
        from camcal.detection.video import detect_frames

        return _Done(detect_frames(items, t, workers, progress, options, bit_depth=bit_depth,
                                   every=every, max_frames=max_frames))
    every, max_frames = sources._check_every(every, max_frames)
    items = items[::every]
    return items if max_frames is None else items[:max_frames]


def _threaded(items: list, workers: int, job: Callable):
    """Yield ``job(k, items[k])`` (a ``(k, result)`` pair) for every item, in completion order,
    from ``workers`` threads that take the items in order.

    Plain threads rather than ``concurrent.futures``: a pool is not needed for one batch, and
    that package (with the ``logging`` it imports) cost a command line about 3 ms to import.
    When the consumer stops early (an exception, Ctrl-C in the calling thread), no thread
    starts another item; the running ones finish before the exception goes on.
    """
    done: deque = deque()  # appends and pops are atomic: no lock needed around them
    ready = threading.Semaphore(0)
    take = threading.Lock()
    state = {"next": 0, "stop": False}

    def work() -> None:
        while True:
            with take:
                k = state["next"]
                if state["stop"] or k >= len(items):
                    return
                state["next"] = k + 1
            done.append(job(k, items[k]))  # job never raises (see _job)
            ready.release()

    threads = [threading.Thread(target=work, name=f"camcal-detect-{i}", daemon=True)
               for i in range(workers)]
    for th in threads:
        th.start()
    try:
        for _ in range(len(items)):
            ready.acquire()
            yield done.popleft()
    finally:
        with take:
            state["stop"] = True
        for th in threads:
            th.join()
