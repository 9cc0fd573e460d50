"""``camcal.detect`` of a video: one :class:`~camcal.detection.Detection` per frame, streamed.

A video's frames are decoded one at a time and detected in worker threads (the ordered,
bounded map of :mod:`camcal.frames._stream`), each with :func:`camcal.detection.detect_one`
on the frame's array: the detections are exactly those of the frames given as arrays, with
``source`` the frame's address (``"capture.mp4#123"``) and ``frame`` its number. Only the
detections are kept, never the frames.
"""

from __future__ import annotations

import os
from collections.abc import Callable

from camcal.detection.detection import Detection
from camcal.detection.single import detect_one
from camcal.errors import InputError
from camcal.frames._stream import ordered_map
from camcal.frames.sources import Frame, open_source

__all__ = ["detect_frames"]


def _one(frame: Frame, t, options, bit_depth) -> Detection:
    if frame.image is None:
        return Detection(frame.source, None, ok=False, reason=frame.reason, target=t.spec,
                         frame=frame.frame)
    try:
        d = detect_one(frame.image, t, frame.source, options, bit_depth=bit_depth)
    except Exception as exc:  # noqa: BLE001 - one odd frame must not cost the others' results
        d = Detection(frame.source, None, ok=False, target=t.spec,
                      reason=f"internal error on this frame: {type(exc).__name__}: {exc}")
    d.frame = frame.frame
    return d


def detect_frames(source, t, workers: int | None = None,
                  progress: Callable[[int, int, Detection], None] | None = None,
                  options=None, *, bit_depth: int | None = None, every: int = 1,
                  max_frames: int | None = None) -> list[Detection]:
    """Detect a parsed target ``t`` in every frame of ``source`` (see
    :func:`camcal.frames.sources.open_source`), in frame order.

    ``progress(done, total, detection)`` as in :func:`camcal.detect` (``total`` is the
    container's frame count, which some containers only estimate).

    Raises
    ------
    InputError
        A missing, unreadable or truncated video (naming the file and the frame), bad
        ``every`` / ``max_frames`` / ``workers``.
    """
    src = open_source(source, every=every, max_frames=max_frames)
    if workers is None:
        workers = os.cpu_count() or 1
    if isinstance(workers, bool) or int(workers) != workers or workers < 1:
        raise InputError(f"workers must be a positive integer, got {workers!r}")
    total = len(src)
    out = []
    for d in ordered_map(lambda f: _one(f, t, options, bit_depth), src, int(workers)):
        out.append(d)
        if progress is not None:
            progress(len(out), max(total, len(out)), d)
    return out
