"""Detection of a long video spread over the workers: its frames in chunks.

Where a job's detection is one independent detection per frame - with ``all_frames``, one
camera's video or a rig of videos paired by frame index (each camera's every frame) - the
frames are cut into chunks of ``chunk_frames`` and each chunk is a task of its own, so that one
100-camera capture is not one worker's work. A chunk decodes its video from the start (the
frames before it are read, not detected: decoding is cheap beside detection, and reading in
order gives exactly the frames an unsplit run reads, where seeking in a compressed video need
not), detects its frames with :func:`camcal.detection.video.detect_frames` (what
``camcal.detect`` and :func:`camcal.capture.detect_rig` run on each frame), and writes them to
``RESULTS/.work/NAME/``; the job then calibrates from all of them, with the detections an
unsplit run would have found. A chunk already written (a batch killed mid-job) is not detected
again.

A video triaged (the default, for one camera and for a rig) is not split: triage judges a
frame against the frames kept before it, and runs at video speed. Pairing by timestamp is not
split either.
"""

from __future__ import annotations

import hashlib
import math
import os
import pickle
import shutil
from pathlib import Path

from camcal._dataclass import dataclass
from camcal.errors import InputError
from camcal.fleet import resume

__all__ = ["Chunk", "discard", "load", "plan", "run_chunk"]

_FORMAT = "camcal-batch-chunk-1"


@dataclass(frozen=True)
class Chunk:
    """Frames ``start`` to ``stop`` (counted after ``every``) of one camera's video."""

    job: str
    camera: str
    video: str
    target: str
    every: int
    max_frames: int | None
    start: int
    stop: int
    path: str  # where its detections are written

    @property
    def key(self) -> str:
        """Its name among the running tasks."""
        return f"{self.job}@{self.camera}.{self.start}"


def _videos(req) -> dict | None:
    """Camera -> video of a job whose detection is one per frame, else None."""
    from camcal.frames.address import is_video

    if req.is_rig:
        if req.max_offset is not None or not req.all_frames:
            return None
        if all(len(s) == 1 and is_video(s[0]) for _, s in req.cameras):
            return {n: s[0] for n, s in req.cameras}
        return None
    if req.all_frames and len(req.images) == 1 and is_video(req.images[0]):
        return {"camera": req.images[0]}
    return None


def plan(job, spec: str, root, chunk_frames: int | None) -> list[Chunk] | None:
    """The chunks of ``job``'s frames, or None when its detection is not split (not a job of
    one detection per frame, shorter than ``chunk_frames``, or videos that cannot be read
    or differ in length here: the job itself then reports them)."""
    if not chunk_frames:
        return None
    videos = _videos(job.request)
    if not videos:
        return None
    from camcal.frames import video_info

    req = job.request
    try:
        infos = {n: (v, os.stat(v), video_info(v)) for n, v in videos.items()}
    except (InputError, OSError):
        return None
    counts = {_kept(i.frames, req.every, req.max_frames) for _, _, i in infos.values()}
    if len(counts) != 1:
        return None
    n = counts.pop()
    if n <= chunk_frames:
        return None
    out = []
    folder = Path(root) / resume.WORK / job.name
    for cam, (video, st, _) in infos.items():
        for a in range(0, n, chunk_frames):
            b = min(n, a + chunk_frames)
            stop = b if b < n else math.inf  # the last chunk reads to the end (a cut video)
            key = hashlib.sha256(repr((spec, video, st.st_size, st.st_mtime_ns, req.every,
                                       req.max_frames, a, b)).encode()).hexdigest()[:16]
            out.append(Chunk(job.name, cam, video, req.target, req.every, req.max_frames, a,
                             stop, str(folder / f"{cam}.{a}.{key}.pkl")))
    return out


def _kept(frames: int, every: int, max_frames: int | None) -> int:
    n = -(-frames // every) if frames else 0
    return n if max_frames is None else min(n, max_frames)


def run_chunk(chunk: Chunk, threads: int | None = None, attempt: int = 0) -> str:
    """Detect the target in a chunk's frames and write them to ``chunk.path`` (a bad video's
    error is written instead, for the job to report); returns the path."""
    del attempt  # a retry is a new call (see camcal.fleet.job.run_job)

    path = Path(chunk.path)
    if path.is_file():  # done before the batch was stopped
        return chunk.path
    mark = resume.running_mark(path.parents[2], chunk.key)
    try:
        doc = {"format": _FORMAT}
        try:
            doc["detections"] = _detect(chunk, threads)
        except InputError as exc:
            doc["error"] = str(exc)
        from camcal.io.atomic import atomic_write_bytes

        path.parent.mkdir(parents=True, exist_ok=True)
        atomic_write_bytes(path, pickle.dumps(doc, protocol=pickle.HIGHEST_PROTOCOL))
        return chunk.path
    finally:
        resume.unmark(mark)


def _detect(chunk: Chunk, threads: int | None) -> list:
    from camcal.detection.video import detect_frames
    from camcal.fleet._span import Span
    from camcal.frames import open_source
    from camcal.targets import parse

    src = open_source(chunk.video, every=chunk.every, max_frames=chunk.max_frames)
    return detect_frames(Span(src, chunk.start, chunk.stop), parse(chunk.target),
                         workers=threads)


def load(files) -> list:
    """The detections of a camera's chunks, in frame order.

    Raises
    ------
    InputError
        A chunk's video could not be read (its message: the file and the frame).
    """
    out = []
    for f in files:
        with open(f, "rb") as fh:
            doc = pickle.load(fh)  # noqa: S301 - the batch's own file, written by run_chunk
        if doc.get("format") != _FORMAT:
            raise InputError(f"{f} is not a chunk of detections; remove it and run again")
        if "error" in doc:
            raise InputError(doc["error"])
        out += doc["detections"]
    return out


def discard(root, name: str) -> None:
    """Remove a finished job's chunks."""
    shutil.rmtree(Path(root) / resume.WORK / name, ignore_errors=True)
