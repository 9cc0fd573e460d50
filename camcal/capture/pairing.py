"""Pairing the frames of a rig's cameras: by frame number, or by timestamp within a tolerance.

Cameras of a rig recorded side by side give one video each. When they are triggered together
(or the recordings were cut to start together), frame ``k`` of each video is one moment:
pairing is by number, and videos of different lengths are an error (one camera dropped or
added frames, and every pair after the first such frame would mix moments). Free-running
cameras are paired by presentation time: each frame of the first camera takes, in each other
video, the frame nearest in time, when it is within ``max_offset`` seconds; the frames
without a partner are left out.
"""

from __future__ import annotations

import math
import os
from collections.abc import Iterator

from camcal.detection.detection import Detection
from camcal.errors import InputError
from camcal.frames._stream import ordered_map
from camcal.frames.sources import Frame, FrameSource, open_source

__all__ = ["pair_sources", "pair_frames", "detect_rig"]


def _sources(sources) -> dict[str, FrameSource]:
    if not isinstance(sources, dict) or len(sources) < 1:
        raise InputError("sources must be a dict camera name -> video (or frame source)")
    return {str(k): open_source(v) for k, v in sources.items()}


def _check_offset(max_offset):
    if max_offset is None:
        return None
    if isinstance(max_offset, bool) or not isinstance(max_offset, int | float) or not (
            math.isfinite(max_offset) and max_offset >= 0):
        raise InputError(f"max_offset must be a non-negative number of seconds, got "
                         f"{max_offset!r}")
    return float(max_offset)


def pair_sources(sources: dict, max_offset: float | None = None) -> Iterator[dict[str, Frame]]:
    """Yield ``{camera: Frame}`` for each moment all cameras saw, in order.

    Parameters
    ----------
    sources : dict name -> video path, folder, list of images or FrameSource
        The first camera leads (its frames are the moments, when pairing by time).
    max_offset : float, optional
        Pair by timestamp: frames at most this many seconds apart (videos only). By default
        frames are paired by number.

    Raises
    ------
    InputError
        Pairing by number: the sources announce different frame counts (raised before any
        frame is read) or one ends before the others (raised when it does, naming the frame
        without a partner). Pairing by time: a source without timestamps (images).
    """
    srcs = _sources(sources)
    max_offset = _check_offset(max_offset)
    if max_offset is None:
        yield from _by_number(srcs)
    else:
        yield from _by_time(srcs, max_offset)


def _length_error(srcs: dict, counts: dict, extra: str = "") -> InputError:
    listed = ", ".join(f"{srcs[n].name} ({n}) {c}" for n, c in counts.items())
    return InputError(
        f"the cameras' captures have different lengths: {listed} frames{extra}; frames are "
        "paired by number, so trim them to the same frames, or pair free-running cameras by "
        "time (max_offset / --max-offset SECONDS)"
    )


def _by_number(srcs: dict[str, FrameSource]) -> Iterator[dict[str, Frame]]:
    counts = {n: len(s) for n, s in srcs.items()}
    if all(counts.values()) and len(set(counts.values())) > 1:
        raise _length_error(srcs, counts)
    its = {n: iter(s) for n, s in srcs.items()}
    k = 0
    while True:
        got = {n: next(it, None) for n, it in its.items()}
        ended = [n for n, f in got.items() if f is None]
        if len(ended) == len(got):
            return
        if ended:
            going = next(f for f in got.values() if f is not None)
            raise _length_error(srcs, {n: (k if n in ended else f"more than {k}")
                                       for n in got},
                                f" ({going.source} has no partner)")
        yield got
        k += 1


def _by_time(srcs: dict[str, FrameSource], max_offset: float) -> Iterator[dict[str, Frame]]:
    names = list(srcs)
    lead, others = names[0], names[1:]
    its = {n: iter(srcs[n]) for n in others}
    cur: dict[str, Frame | None] = {n: _timed(next(its[n], None), srcs[n]) for n in others}
    nxt: dict[str, Frame | None] = {n: _timed(next(its[n], None), srcs[n]) for n in others}
    for f in srcs[lead]:
        _timed(f, srcs[lead])
        group = {lead: f}
        for n in others:
            # advance while the next frame is at least as near to the lead's time
            while nxt[n] is not None and cur[n] is not None and abs(
                    nxt[n].timestamp - f.timestamp) <= abs(cur[n].timestamp - f.timestamp):
                cur[n], nxt[n] = nxt[n], _timed(next(its[n], None), srcs[n])
            if cur[n] is not None and abs(cur[n].timestamp - f.timestamp) <= max_offset:
                group[n] = cur[n]
        if len(group) == len(names):
            yield group


def _timed(f: Frame | None, src: FrameSource) -> Frame | None:
    if f is not None and f.timestamp is None:
        raise InputError(f"{src.name} has no timestamps (images, not a video); pair image "
                         "captures by number (no max_offset)")
    return f


def pair_frames(detections: dict) -> dict[str, list]:
    """Align each camera's detections by frame number, for :func:`camcal.calibrate_rig`.

    Parameters
    ----------
    detections : dict name -> list of Detection
        Each camera's detections of its video (``camcal.detect("left.mp4", target)``), or of
        its images (the list index is the frame then).

    Returns
    -------
    dict name -> list of Detection
        One entry per frame number, the same frames for every camera, in frame order.

    Raises
    ------
    InputError
        Frames present for some cameras only (naming the first such frame of each camera).
    """
    if not isinstance(detections, dict) or not detections:
        raise InputError("detections must be a dict camera name -> list of Detection")
    by: dict[str, dict[int, Detection]] = {}
    for name, dets in detections.items():
        m = {}
        for k, d in enumerate(dets):
            if not isinstance(d, Detection):
                raise InputError(f"detections[{name!r}][{k}] is not a Detection")
            m[d.frame if d.frame is not None else k] = d
        by[name] = m
    frames = [set(m) for m in by.values()]
    common = set.intersection(*frames)
    if any(f != common for f in frames):
        lone = []
        for name, m in by.items():
            extra = sorted(set(m) - common)
            if extra:
                lone.append(f"{_src(m[extra[0]])} ({name}) and {len(extra) - 1} more")
        counts = ", ".join(f"{name} {len(m)}" for name, m in by.items())
        raise InputError(
            f"the cameras' captures have different frames ({counts}): {'; '.join(lone)} have "
            "no partner in the other cameras; trim the videos to the same frames, or pair by "
            "time (camcal.capture.detect_rig with max_offset)"
        )
    order = sorted(common)
    return {name: [m[k] for k in order] for name, m in by.items()}


def _src(d: Detection) -> str:
    return os.path.basename(d.source) if isinstance(d.source, str) else f"image {d.source}"


def detect_rig(sources: dict, target, max_offset: float | None = None, *,
               workers: int | None = None, options=None,
               bit_depth: int | None = None) -> dict[str, list]:
    """Detect a target in the paired frames of a rig's captures, streamed.

    Returns ``{camera: [Detection, ...]}`` with one entry per paired moment (index ``k`` of
    every list is the same moment), ready for :func:`camcal.calibrate_rig`. See
    :func:`pair_sources` for the pairing and its errors.
    """
    from camcal.detection.video import _one
    from camcal.targets import parse

    t = parse(target)
    if workers is None:
        workers = os.cpu_count() or 1
    names = list(sources)
    out: dict[str, list] = {str(n): [] for n in names}

    def job(group: dict[str, Frame]):
        return {n: _one(f, t, options, bit_depth) for n, f in group.items()}

    for dets in ordered_map(job, pair_sources(sources, max_offset), int(workers)):
        for n, d in dets.items():
            out[n].append(d)
    return out
