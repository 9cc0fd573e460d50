"""An ordered, bounded parallel map over a stream: frames are decoded in one thread, judged
in ``workers`` threads, and handed back in order, with at most ``depth`` frames alive.

Threads, as in :mod:`camcal.detection.pipeline`: OpenCV releases the GIL while it decodes and
searches, so the decoder and the workers overlap on two cores. The decoder takes a slot of a
semaphore before it reads a frame and the consumer gives it back when it has taken the
frame's result: a slow consumer stops the decoding instead of piling frames up, so memory is
bounded by ``depth`` frames whatever the length of the video.
"""

from __future__ import annotations

import threading
from collections.abc import Callable, Iterable, Iterator

__all__ = ["ordered_map"]

_END = object()


class _Failed:
    """An exception raised by the source, re-raised in the consumer at its place."""

    def __init__(self, exc: BaseException):
        self.exc = exc


def ordered_map(func: Callable, items: Iterable, workers: int = 2,
                depth: int | None = None) -> Iterator:
    """Yield ``func(item)`` for each item of ``items``, in order.

    ``func`` runs in ``workers`` threads (in the calling thread when ``workers`` is 1) and
    must not raise; an exception raised by the iteration of ``items`` (a truncated video) is
    raised here after the results of the items before it. At most ``depth`` (default
    ``2 workers + 2``) items are read and not yet consumed. Closing the generator early stops
    the reading and the threads.
    """
    if workers <= 1:
        for it in items:
            yield func(it)
        return
    depth = depth or 2 * workers + 2
    slots = threading.Semaphore(depth)
    lock = threading.Condition()
    todo: list = []  # (k, item) waiting for a worker
    done: dict = {}  # k -> result
    state = {"stop": False, "read": None}  # read: number of items once the source ended

    def feed() -> None:
        k = 0
        try:
            for it in items:
                while not slots.acquire(timeout=0.1):
                    if state["stop"]:
                        return
                if state["stop"]:
                    return
                with lock:
                    todo.append((k, it))
                    lock.notify_all()
                k += 1
        except BaseException as exc:  # noqa: BLE001 - handed to the consumer, in order
            with lock:
                done[k] = _Failed(exc)
                k += 1
        with lock:
            state["read"] = k
            lock.notify_all()

    def work() -> None:
        while True:
            with lock:
                while not todo and state["read"] is None and not state["stop"]:
                    lock.wait()
                if state["stop"] or not todo:
                    return
                k, it = todo.pop(0)
            r = func(it)
            with lock:
                done[k] = r
                lock.notify_all()

    threads = [threading.Thread(target=feed, name="camcal-decode", daemon=True)]
    threads += [threading.Thread(target=work, name=f"camcal-frame-{i}", daemon=True)
                for i in range(workers)]
    for th in threads:
        th.start()
    try:
        k = 0
        while True:
            with lock:
                while k not in done and not (state["read"] is not None and k >= state["read"]):
                    lock.wait()
                if k not in done:
                    return
                r = done.pop(k)
            slots.release()
            if isinstance(r, _Failed):
                raise r.exc
            yield r
            k += 1
    finally:
        with lock:
            state["stop"] = True
            lock.notify_all()
        for th in threads:
            th.join()
