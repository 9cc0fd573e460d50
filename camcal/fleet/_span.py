"""Some frames of a frame source, read from its start (:mod:`camcal.fleet.chunks`)."""

from __future__ import annotations

import math
from collections.abc import Iterator

from camcal.frames import Frame, FrameSource

__all__ = ["Span"]


class Span(FrameSource):
    """Frames ``start`` to ``stop`` (not included; ``math.inf``: to the end) of ``src``,
    counted as ``src`` yields them. The frames before ``start`` are read and dropped; reading
    stops after ``stop - 1``, or at the end of ``src`` (where a video announcing more frames
    than it holds raises, as it does when read whole)."""

    def __init__(self, src: FrameSource, start: int, stop: float = math.inf):
        self.src, self.start, self.stop = src, int(start), stop
        self.name = src.name

    def __len__(self) -> int:
        return int(max(0, min(self.stop, len(self.src)) - self.start))

    def __iter__(self) -> Iterator[Frame]:
        it = iter(self.src)
        try:
            for i, f in enumerate(it):
                if i >= self.start:
                    yield f
                if i + 1 >= self.stop:
                    return
        finally:
            close = getattr(it, "close", None)
            if close is not None:
                close()
