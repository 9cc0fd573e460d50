"""Captures: rig pairing, triage, view selection and capture guidance, with the frame sources of
:mod:`camcal.frames` under the names users call.

``open_source(path)`` gives a :class:`FrameSource` for a video (any container FFmpeg reads),
a folder, a glob pattern or a list of images, read one frame at a time; a frame of a video is
addressed ``"capture.mp4#123"`` (:mod:`camcal.frames.address`). ``triage(source, target)``
judges every frame at video speed (no board, blurred, same pose as a kept frame) and detects
the target in full in the frames it keeps (:mod:`camcal.capture.triage`);
``pair_frames`` pairs the frames of a rig's videos by number or by timestamp.

``select_views(detections, image_size)`` chooses the views to calibrate from by what each adds
to the calibration's information (:mod:`camcal.capture.selection`); ``guide(result, target)``
gives the next board poses to capture (:mod:`camcal.capture.guidance`). Both are loaded on
first use: the triage does not pay for the calibration modules they need.
"""

import importlib

from camcal.capture.blur import MAX_BLUR_PX
from camcal.capture.pairing import detect_rig, pair_frames, pair_sources
from camcal.capture.triage import (
    RigTriageResult,
    TriageOptions,
    TriageResult,
    TriageStats,
    Verdict,
    triage,
    triage_rig,
    triage_stream,
)
from camcal.frames.address import VIDEO_EXTENSIONS, frame_address, is_video, parse_address
from camcal.frames.sources import (
    Frame,
    FrameSource,
    ImageSource,
    VideoInfo,
    VideoSource,
    expand_paths,
    open_source,
    read_frame,
    video_info,
)

#: Names loaded on first use (PEP 562) -> their module.
_LAZY = {
    "Guidance": "camcal.capture.guidance",
    "Suggestion": "camcal.capture.guidance",
    "candidate_poses": "camcal.capture.guidance",
    "guide": "camcal.capture.guidance",
    "ViewSelection": "camcal.capture.selection",
    "select_views": "camcal.capture.selection",
}


def __getattr__(name: str):
    if name in _LAZY:
        value = getattr(importlib.import_module(_LAZY[name]), name)
        globals()[name] = value
        return value
    raise AttributeError(f"module 'camcal.capture' has no attribute {name!r}")


__all__ = [
    "MAX_BLUR_PX",
    "RigTriageResult",
    "VIDEO_EXTENSIONS",
    "Frame",
    "FrameSource",
    "Guidance",
    "ImageSource",
    "Suggestion",
    "TriageOptions",
    "TriageResult",
    "TriageStats",
    "Verdict",
    "VideoInfo",
    "VideoSource",
    "ViewSelection",
    "candidate_poses",
    "detect_rig",
    "expand_paths",
    "frame_address",
    "guide",
    "triage_rig",
    "is_video",
    "open_source",
    "pair_frames",
    "pair_sources",
    "parse_address",
    "read_frame",
    "select_views",
    "triage",
    "triage_stream",
    "video_info",
]
