"""Frames: where images come from, one at a time - image lists, folders, glob patterns and
videos (any container FFmpeg reads, through OpenCV's ``VideoCapture``) - a frame of a video
addressed ``"capture.mp4#123"`` (:mod:`camcal.frames.address`), and videos written atomically
(:mod:`camcal.frames.writer`). Below detection, which reads frames; :mod:`camcal.capture`
(triage, selection, guidance) re-exports the names users call.
"""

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

__all__ = ["VIDEO_EXTENSIONS", "Frame", "FrameSource", "ImageSource", "VideoInfo",
           "VideoSource", "expand_paths", "frame_address", "is_video", "open_source",
           "parse_address", "read_frame", "video_info"]
