"""What makes a batch resumable: each job's hash, its record on disk, whole result folders.

A job's result folder ``RESULTS/NAME/`` is written as a temporary folder and renamed into place
once every file in it is complete, so a batch killed at any moment leaves whole result folders
and temporary ones (removed by the next run), never a half-written file. Its record
(``job.json``, written last) holds the hash of the job's options (:func:`spec_hash`: the
request, the limits, camcal's version) and, for every input file, its size, modification time
and SHA-256. A rerun skips a job whose record has the same options hash and whose input files
have the same sizes and times; where the times changed, the job itself compares the contents
(:func:`input_digests`) before doing any work.
"""

from __future__ import annotations

import hashlib
import json
import os
import shutil
import socket
import time
import uuid
from pathlib import Path

from camcal.errors import InputError

__all__ = ["FORMAT", "FORMAT_VERSION", "input_files", "input_digests", "input_stats",
           "is_current", "read_record", "replace_folder", "spec_hash", "running_mark", "unmark"]

FORMAT = "camcal-batch-job"
FORMAT_VERSION = 1
RECORD = "job.json"
#: Folders of the results root that are the batch's own (not results): chunks of frames, the
#: running marks; and the infixes of a job's temporary and replaced result folders.
WORK, RUNNING = ".work", ".running"
_TMP, _OLD = ".tmp.", ".old."


def spec_hash(job) -> str:
    """SHA-256 of what a job is asked to do: its name, request (paths, target, model, options;
    not the detection threads, which do not change the result), limits, whether it writes a
    report, and camcal's version."""
    from camcal._version import __version__

    req = job.request
    spec = {f: getattr(req, f) for f in req.__dataclass_fields__ if f != "workers"}
    doc = {"format": FORMAT, "camcal": __version__, "name": job.name, "request": spec,
           "limits": job.limits.to_dict(), "report": job.report}
    text = json.dumps(doc, sort_keys=True, default=_plain, separators=(",", ":"))
    return hashlib.sha256(text.encode("utf-8")).hexdigest()


def _plain(x):
    if isinstance(x, tuple | list):
        return list(x)
    if isinstance(x, dict):
        return dict(x)
    raise TypeError(f"{type(x).__name__} is not part of a job's hash")


def input_files(job) -> list[str]:
    """Every file a job reads, once each, in order: its images and videos (patterns and
    folders expanded; a frame's video), corners files.

    Raises
    ------
    InputError
        A missing file or folder, a pattern that matches nothing.
    """
    from camcal.frames.address import parse_address
    from camcal.workflow.sources import expand_images

    req = job.request
    if req.corners:
        groups = [[req.corners]]
    elif req.cameras:
        groups = [srcs for _, srcs in req.cameras]
    else:
        groups = [req.images]
    out = []
    for srcs in groups:
        if len(srcs) == 1 and srcs[0].endswith(".json"):
            if not os.path.isfile(srcs[0]):
                raise InputError(f"corners file {srcs[0]} does not exist; check the path")
            out.append(str(srcs[0]))
        else:  # a frame's address (capture.mp4#12) reads its video
            out += [parse_address(str(p))[0] for p in expand_images(srcs)]
    return list(dict.fromkeys(out))


def input_stats(files) -> list[list]:
    """``[path, size, modification time ns]`` of each file."""
    out = []
    for f in files:
        st = os.stat(f)
        out.append([f, st.st_size, st.st_mtime_ns])
    return out


def input_digests(files) -> list[str]:
    """SHA-256 of each file's content."""
    out = []
    for f in files:
        h = hashlib.sha256()
        with open(f, "rb") as fh:
            for block in iter(lambda: fh.read(1 << 20), b""):
                h.update(block)
        out.append(h.hexdigest())
    return out


def read_record(folder: Path) -> dict | None:
    """The record of a job's result folder, None when there is none (or it is unreadable:
    the job runs again)."""
    try:
        d = json.loads((Path(folder) / RECORD).read_text(encoding="utf-8"))
    except (OSError, ValueError):
        return None
    if not isinstance(d, dict) or d.get("format") != FORMAT:
        return None
    return d


def is_current(record: dict | None, spec: str, stats: list | None) -> bool:
    """Whether ``record`` is the result of the job as it is now: the same options hash and
    the same input files with the same sizes and times."""
    if record is None or record.get("spec") != spec or stats is None:
        return False
    return [r[:3] for r in record.get("inputs") or []] == stats


def new_tmp(root: Path, name: str) -> Path:
    """A fresh temporary folder for job ``name``'s results, beside where they will be (so that
    the paths a rig file names relative to itself hold once it is renamed into place)."""
    tmp = Path(root) / f".{name}{_TMP}{uuid.uuid4().hex[:12]}"
    tmp.mkdir(parents=True)
    return tmp


def replace_folder(tmp: Path, dest: Path) -> None:
    """Put the complete folder ``tmp`` at ``dest``, replacing what was there.

    Two renames: the old folder out of the way, the new one in. A kill between them leaves no
    ``dest`` (the job runs again), never a mix of old and new files.
    """
    old = None
    if dest.exists():
        old = dest.parent / f".{dest.name}{_OLD}{uuid.uuid4().hex[:12]}"
        os.rename(dest, old)
    os.rename(tmp, dest)
    if old is not None:
        shutil.rmtree(old, ignore_errors=True)


def clean(root: Path) -> None:
    """Remove what a killed batch left: temporary result folders and running marks (chunks of
    frames already detected, in ``.work``, are kept for the rerun)."""
    root = Path(root)
    shutil.rmtree(root / RUNNING, ignore_errors=True)
    for p in root.glob(".*"):
        if p.is_dir() and (_TMP in p.name or _OLD in p.name):
            shutil.rmtree(p, ignore_errors=True)


def running_mark(root: Path, key: str) -> Path | None:
    """Say that ``key`` (a job, or ``job@chunk``) runs here: its start time, host and process,
    for the batch's progress (a file, so that any executor's workers can say it)."""
    folder = Path(root) / RUNNING
    try:
        folder.mkdir(parents=True, exist_ok=True)
        p = folder / key
        p.write_text(json.dumps({"start": time.time(), "host": socket.gethostname(),
                                 "pid": os.getpid()}))
        return p
    except OSError:  # progress only: never a reason to fail a job
        return None


def unmark(p: Path | None) -> None:
    """Remove the mark :func:`running_mark` wrote (None: nothing)."""
    if p is not None:
        try:
            p.unlink()
        except OSError:
            pass
