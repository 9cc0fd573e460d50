"""One image: the target's corners found and refined in an image (a path or an array), as a
:class:`~camcal.detection.Detection` that carries its failure instead of raising. The set of
images (:mod:`camcal.detection.pipeline`) and the frames of a video
(:mod:`camcal.detection.video`) are both made of it."""

from __future__ import annotations

import os
import time

import cv2
import numpy as np

from camcal._stats import median
from camcal.detection._serial import hold, scope
from camcal.detection.detection import Detection
from camcal.detection.finders import FinderOptions, find, sharpness
from camcal.detection.images import as_detection_image, read_detection_image
from camcal.targets import CircleGrid, parse

__all__ = ["detect_one"]


def detect_one(image, target, source=0, options: FinderOptions | None = None, *,
               bit_depth: int | None = None) -> Detection:
    """Detect ``target`` in one image (path or array); never raises for a bad image.

    Parameters
    ----------
    image : str, os.PathLike or array
    target : Target or spec string
    source : str or int
        Recorded as ``Detection.source`` for arrays (a path records itself).
    options : FinderOptions, optional
    bit_depth : int, optional
        Bits per sample of the image (e.g. 12); by default read from the values (see
        :mod:`camcal.detection.images`).

    Returns
    -------
    Detection
    """
    t = parse(target)
    t0 = time.perf_counter()
    if isinstance(image, (str, os.PathLike)):
        source = os.fspath(image)
        img, reason = read_detection_image(image, bit_depth)
    else:
        img, reason = as_detection_image(image, bit_depth)
    if img is None:
        return Detection(source, None, ok=False, reason=reason, target=t.spec,
                         seconds=time.perf_counter() - t0)
    with scope():  # see camcal.detection._serial: one image's numpy part at a time
        return _detect_grey(img, t, source, options, t0)


def _detect_grey(img, t, source, options, t0) -> Detection:
    size = (int(img.u8.shape[1]), int(img.u8.shape[0]))
    try:
        r = find(img, t, options)
    except cv2.error as exc:  # a detector rejecting an odd image is a per-image failure
        reason = f"OpenCV error while detecting: {str(exc).strip().splitlines()[-1]}"
        return Detection(source, size, ok=False, reason=reason, target=t.spec,
                         seconds=time.perf_counter() - t0)
    if r.ids is None:
        return Detection(source, size, ok=False, reason=r.reason, target=t.spec,
                         seconds=time.perf_counter() - t0)
    hold()  # held since the finder's numpy part began, in the usual case
    return Detection(
        source,
        size,
        ids=r.ids,
        pixels=r.pixels,
        object_points=t.object_points[r.ids],  # a new array (fancy indexing)
        ok=True,
        target=t.spec,
        sharpness=_sharpness(img.u8, r.pixels, t),
        ambiguous=bool(r.ambiguous),
        seconds=time.perf_counter() - t0,
        warnings=tuple(r.warnings),
        continues=tuple(r.continues),
    )


def _sharpness(gray, pixels, t) -> float:
    if isinstance(t, CircleGrid) and pixels.shape[0] > 1:
        # A circle's centre is flat; the patch must reach its rim (radius ~ 0.25-0.35 of the
        # distance to the nearest circle).
        d = np.linalg.norm(pixels[:, None] - pixels[None], axis=-1)
        np.fill_diagonal(d, np.inf)
        r = int(np.clip(round(0.45 * median(d.min(axis=1))), 3, 40))
        return sharpness(gray, pixels, r)
    return sharpness(gray, pixels)
