"""The detections a calibration starts from: images, folders, patterns, videos, corners files,
and a rig's cameras paired frame by frame.

One camera: images (detected), a corners file (read), or a video, which is triaged
(:func:`camcal.capture.triage`: frames without the board, blurred ones and near repeats of a
kept pose are rejected at video speed, the kept ones detected in full; ``all_frames`` detects
every frame instead). A rig: each camera's images are paired by the frame number in their file
names (:func:`match_frames`), its videos by frame index or, with ``max_offset``, by timestamp
(:func:`camcal.capture.detect_rig`). :func:`views_to_calibrate` is where the views of a video
are chosen among the kept frames.

Heavy modules (NumPy, OpenCV, camcal.detection) load inside the functions: the command line
imports this module at its start.
"""

from __future__ import annotations

import glob
import os
import re
from collections.abc import Callable, Sequence
from dataclasses import field
from pathlib import Path

from camcal._dataclass import dataclass
from camcal.errors import DetectionError, InputError

__all__ = ["Gathered", "expand_images", "found_views", "frame_number", "gather_camera",
           "gather_rig", "has_video", "load_corners", "match_frames", "parse_target",
           "views_to_calibrate"]

_DIGIT_RUNS = re.compile(r"(\d+)")
_NUMBER = re.compile(r"(\d+)(?!.*\d)")  # the last run of digits


def natural_key(text: str):
    """Sort key of natural order: ``f2.png`` before ``f10.png``."""
    return [int(s) if s.isdigit() else s for s in _DIGIT_RUNS.split(text)]


def expand_images(patterns: Sequence[str]) -> list[Path]:
    """Paths from the command line or a manifest: images and videos; a folder gives its images
    and videos (natural order: f2.png before f10.png); patterns the shell did not expand are
    globbed here; a frame of a video is its address, ``capture.mp4#123``.

    Raises
    ------
    InputError
        A pattern that matches nothing, a missing file, nothing given.
    """
    from camcal.frames.address import is_video, parse_address

    out: list[Path] = []
    frames: set[Path] = set()
    for p in patterns:
        video, frame = parse_address(p)
        if frame is not None and not Path(p).exists():
            if not Path(video).is_file():
                raise InputError(f"video {video} does not exist; check the path (frame "
                                 f"{frame} of it was asked for)")
            frames.add(Path(p))
            out.append(Path(p))
        elif not Path(p).exists() and any(c in p for c in "*?["):
            hits = sorted(glob.glob(p), key=natural_key)
            if not hits:
                raise InputError(f"no file matches {p!r}; check the pattern")
            out.extend(Path(h) for h in hits if not Path(h).is_dir())
        elif Path(p).is_dir():
            from camcal.frames.sources import expand_paths

            out.extend(Path(h) for h in expand_paths(p))
        elif _folder_given(p):
            raise InputError(f"folder {p} does not exist; check the path")
        else:
            out.append(Path(p))
    for p in out:
        if p not in frames and not p.exists():
            what = "video" if is_video(p) else "image"
            raise InputError(f"{what} {p} does not exist; check the path")
    if not out:
        raise InputError("no images given")
    return out


def _folder_given(p: str) -> bool:
    return p.endswith(("/", os.sep))


def has_video(paths) -> bool:
    """Whether any of ``paths`` is a video (by its extension)."""
    from camcal.frames.address import is_video

    return any(is_video(p) for p in paths)


def frame_number(path) -> int | None:
    """The frame number of an image: the last run of digits in its file name without the
    extension (``left07.jpg`` -> 7), None when it has none. Rigs of images pair cameras'
    images by it."""
    m = _NUMBER.search(Path(str(path)).stem)
    return int(m.group(1)) if m else None


def parse_target(spec: str):
    """The parsed target of a spec string (:func:`camcal.targets.parse`)."""
    from camcal.targets import parse

    return parse(spec)


def load_corners(path, target: str | None = None):
    """The detections of a corners file; with ``target`` (``--target``), an error when it is
    not the file's target (the file's object points follow from its own target)."""
    from camcal.detection import load_corners as load

    p = Path(path)
    if not p.exists():
        raise InputError(f"corners file {p} does not exist; check the path")
    dets = load(p)
    if target is not None:
        given = parse_target(target).spec
        in_file = {d.target for d in dets if d.target}
        if in_file and in_file != {given}:
            raise InputError(
                f"--target {target} disagrees with the corners file {p}, which was detected "
                f"with {', '.join(sorted(in_file))}; drop --target (the file's target is used) "
                "or detect again with the new target"
            )
    return dets


def source_name(src) -> str:
    """A detection's source as a message shows it: the file name, or ``image K``."""
    return Path(src).name if isinstance(src, str | os.PathLike) else f"image {src}"


def found_views(dets):
    """The detections that found the target and their one image size: ``(ok, (w, h))``.

    Raises
    ------
    InputError
        Nothing given, or images of different sizes (naming them).
    DetectionError
        The target was found in no image (with the detector's reasons).
    """
    dets = list(dets)
    if not dets:
        raise InputError(
            "there is nothing to calibrate from: no images were given and the corners file "
            "lists no detections; detect the target in the camera's images first"
        )
    ok = [d for d in dets if d.ok]
    if not ok:
        reasons = {d.reason for d in dets if d.reason}
        raise DetectionError(
            f"no target found in any of the {len(dets)} image(s)"
            + (f" ({'; '.join(sorted(reasons))[:200]})" if reasons else "")
            + "; check the --target spec (inner corners for a chessboard) and the images"
        )
    by_size: dict[tuple[int, int], list[str]] = {}
    for d in ok:
        by_size.setdefault(tuple(d.image_size), []).append(source_name(d.source))
    if len(by_size) > 1:
        groups = "; ".join(
            f"{w}x{h}: {', '.join(names[:4])}" + (f" and {len(names) - 4} more" if len(names) > 4
                                                 else "")
            for (w, h), names in sorted(by_size.items(), key=lambda kv: -len(kv[1]))
        )
        raise InputError(
            f"the images have {len(by_size)} different sizes ({groups}); they cannot come from "
            "one camera - calibrate one camera's images at a time"
        )
    return ok, next(iter(by_size))


def views_to_calibrate(ok: list, image_size, model: str, *, fix=None,
                       max_views: int | None = None):
    """The views of a video to calibrate from, among the frames triage kept: the informative
    view selection (:func:`camcal.select_views`, criterion ``"projection"``), in frame order.

    Images and corners files are calibrated from as given and do not pass here; nor does a
    video with ``all_frames``.

    Parameters
    ----------
    ok : list of Detection
        The kept frames that found the target. For a rig, a dict camera name -> list per
        frame (aligned), as :func:`camcal.calibrate_rig` takes them.
    image_size : (width, height), or None for a rig
    model : str or dict name -> str
        The calibration's model (``"auto"`` selects for ``opencv5``).
    fix : sequence of str, optional
        What the calibration holds.
    max_views : int, optional

    Returns
    -------
    views : list (or dict of lists, a rig)
        The selected views in frame order; every view of ``ok`` when the selection cannot be
        made (then ``note`` says why and the calibration judges the views).
    selection : ViewSelection or None
    note : str or None
    """
    from camcal.capture import select_views
    from camcal.errors import CalibrationError

    rig = isinstance(ok, dict)
    n = len(next(iter(ok.values()))) if rig else len(ok)

    def lens(m):  # "auto" chooses after the selection: select for the common model
        return "opencv5" if m == "auto" else m

    models = {c: lens(m) for c, m in model.items()} if isinstance(model, dict) else lens(model)
    try:
        sel = select_views(ok, None if rig else image_size, model=models, max_views=max_views,
                           fix=fix)
    except CalibrationError as exc:
        return ok, None, (f"no view selection ({exc}); calibrating from all {n} kept frames")
    keep = sorted(int(i) for i in sel)
    if rig:
        return {c: [dets[i] for i in keep] for c, dets in ok.items()}, sel, None
    return [ok[i] for i in keep], sel, None


def match_frames(per_camera: dict, allow_unpaired: bool = False):
    """Align each camera's detections by frame number.

    Parameters
    ----------
    per_camera : dict name -> list of Detection
    allow_unpaired : bool
        Skip frames that not every camera has instead of failing.

    Returns
    -------
    numbers : list of int
        The frame numbers, sorted.
    views : dict name -> list of Detection (or None where that camera has no such frame)

    Raises
    ------
    InputError
        A file without a number, two files with the same number, or (unless
        ``allow_unpaired``) frames that some camera lacks - listed in one message.
    """
    by_cam = {}
    for name, dets in per_camera.items():
        table = {}
        for d in dets:
            k = frame_number(d.source)
            if k is None:
                raise InputError(f"camera {name}: {d.source} has no frame number in its name; "
                                 "name the images like left07.jpg / right07.jpg")
            if k in table:
                raise InputError(f"camera {name}: {table[k].source} and {d.source} both have "
                                 f"frame number {k}; give each frame once")
            table[k] = d
        by_cam[name] = table
    every = sorted(set().union(*(set(t) for t in by_cam.values())))
    unpaired = {}
    for name, t in by_cam.items():
        for k in every:
            if k in t and any(k not in o for o in by_cam.values()):
                unpaired.setdefault(name, []).append(str(t[k].source))
    if unpaired and not allow_unpaired:
        parts = "; ".join(f"{name}: {', '.join(files)}" for name, files in unpaired.items())
        raise InputError(
            f"{sum(len(v) for v in unpaired.values())} file(s) have no partner with the same "
            f"frame number in every camera ({parts}); add the missing images, or pass "
            "--allow-unpaired to skip them")
    numbers = [k for k in every if all(k in t for t in by_cam.values())]
    return numbers, {name: [t[k] for k in numbers] for name, t in by_cam.items()}


@dataclass
class Gathered:
    """The detections a calibration starts from.

    Attributes
    ----------
    target : str or None
        The target spec (the corners file's, when none was given).
    detections : list of Detection, or dict name -> list of Detection
        Every detection as found (one camera: a list; a rig: per camera).
    views : dict name -> list of Detection or None
        A rig: each camera's detection of each frame, aligned (None where it has none).
    numbers : list of int or None
        A rig: the frame numbers of ``views``.
    files : dict name -> str or None
        A rig: each camera's corners file, where it was given one.
    triage : TriageResult or None
        One camera from a video: what triage judged.
    video : bool
        The detections came from videos.
    """

    target: str | None
    detections: object
    views: dict | None = None
    numbers: list | None = None
    files: dict = field(default_factory=dict)
    triage: object = None
    video: bool = False


#: ``detect(images, target, workers=, every=, max_frames=)``: :func:`camcal.detect`, or a
#: caller's wrapper of it (the command line's progress bar).
Detect = Callable[..., list]
#: ``triage(images, target, options=, workers=, every=, max_frames=)``:
#: :func:`camcal.capture.triage` or a wrapper of it.
Triage = Callable[..., object]


def _default_detect(images, target, workers=None, every=1, max_frames=None):
    from camcal.detection import detect

    return detect(images, target, workers=workers, every=every, max_frames=max_frames)


def _default_triage(images, target, options=None, workers=None, every=1, max_frames=None):
    from camcal.capture import triage

    return triage(images, target, options, workers=workers, every=every,
                  max_frames=max_frames)


def triage_options(req):
    """The :class:`camcal.capture.TriageOptions` of a request."""
    from camcal.capture import MAX_BLUR_PX, TriageOptions

    return TriageOptions(max_blur=MAX_BLUR_PX if req.max_blur is None else req.max_blur,
                         min_move=req.min_move)


def _video_names(images) -> str:
    from camcal.frames.address import is_video

    return ", ".join(str(p) for p in images if is_video(p))


def gather_camera(req, detect: Detect | None = None, triage: Triage | None = None,
                  detected: list | None = None) -> Gathered:
    """The detections of one camera's request ``req`` (:class:`camcal.workflow.Request`).

    ``detected``: the detections of every frame of its video, found elsewhere (a batch's
    chunks of frames, :mod:`camcal.fleet`), in place of detecting them here (``all_frames``).

    Raises
    ------
    InputError, FormatError, DetectionError
        Missing or unreadable inputs (a truncated video names the file and the frame), no
        target spec for images, no frame kept from a video.
    """
    if req.corners:
        dets = load_corners(req.corners, req.target)
        return Gathered(req.target or next((d.target for d in dets if d.target), None), dets)
    if not req.target:
        raise InputError("--target SPEC is needed with images, e.g. --target chessboard:9x6:0.025")
    parse_target(req.target)
    images = expand_images(req.images)
    video = has_video(images)
    if video and not req.all_frames and detected is None:
        res = (triage or _default_triage)([str(p) for p in images], req.target,
                                          options=triage_options(req),
                                          workers=req.workers, every=req.every,
                                          max_frames=req.max_frames)
        if not res.detections:
            s = res.stats
            why = ", ".join(f"{n} {k}" for k, n in sorted(s.rejected.items(),
                                                          key=lambda kv: -kv[1]))
            raise DetectionError(
                f"no frame to keep in {_video_names(images)}: {s.frames} frame(s) judged"
                + (f" ({why})" if why else "") + "; check the --target spec (inner corners "
                "for a chessboard)")
        return Gathered(req.target, list(res.detections), triage=res, video=True)
    if detected is not None:
        dets = list(detected)
    else:
        dets = (detect or _default_detect)([str(p) for p in images], req.target,
                                           workers=req.workers, every=req.every,
                                           max_frames=req.max_frames)
    if video and dets and not any(d.ok for d in dets):
        first = dets[0]
        raise DetectionError(f"no target found in any of the {len(dets)} frame(s) of "
                             f"{_video_names(images)} (first: {first.source}: {first.reason}); "
                             "check the --target spec (inner corners for a chessboard)")
    return Gathered(req.target, dets, video=video)


def _rig_sources(req) -> tuple[dict, bool]:
    """Each camera's sources, and whether the rig is one of videos (one video per camera)."""
    from camcal.frames.address import is_video

    kinds = {}
    for name, sources in req.cameras:
        vids = [is_video(s) for s in sources]
        if any(vids) and (len(sources) > 1 or not all(vids)):
            raise InputError(f"--camera {name}: give one video, or its images, or one corners "
                             "file (.json), not several videos or a mix")
        kinds[name] = bool(vids and vids[0])
    if any(kinds.values()) and not all(kinds.values()):
        raise InputError("give every camera of the rig a video, or every camera images or "
                         f"corners; got videos for {[n for n, v in kinds.items() if v]} only")
    if req.max_offset is not None and not all(kinds.values()):
        raise InputError("--max-offset pairs videos by time; images are paired by the frame "
                         "number in their names")
    return dict(req.cameras), bool(kinds) and all(kinds.values())


def gather_rig(req, detect: Detect | None = None, detected: dict | None = None) -> Gathered:
    """The detections of a rig's request ``req``, aligned frame by frame.

    ``detected``: each camera's detections of every frame of its video, found elsewhere (a
    batch's chunks of frames), in place of :func:`camcal.capture.detect_rig` here; paired by
    frame index (:func:`camcal.capture.pair_frames`).

    Raises
    ------
    InputError
        Unpaired frames, videos of different lengths (naming them), a mix of videos and
        images, a missing target spec for images.
    """
    sources, videos = _rig_sources(req)
    if videos:
        return _gather_videos(req, sources, detected)
    per, files = {}, {}
    target = req.target
    for name, srcs in sources.items():
        files[name] = None
        if len(srcs) == 1 and srcs[0].endswith(".json"):
            dets = load_corners(srcs[0])
            target = target or next((d.target for d in dets if d.target), None)
            files[name] = srcs[0]
        else:
            if any(s.endswith(".json") for s in srcs):
                raise InputError(f"--camera {name}: give its images or one corners file "
                                 "(.json), not both")
            if not req.target:
                raise InputError("--target SPEC is needed with images, e.g. "
                                 "--target chessboard:9x6:0.025")
            parse_target(req.target)
            images = expand_images(srcs)
            dets = (detect or _default_detect)([str(p) for p in images], req.target,
                                               workers=req.workers, every=req.every,
                                               max_frames=req.max_frames)
        per[name] = dets
    numbers, views = match_frames(per, req.allow_unpaired)
    if not numbers:
        raise InputError("no frame number is shared by every camera; name the images like "
                         "left07.jpg / right07.jpg")
    return Gathered(target, per, views, numbers, files)


def _gather_videos(req, sources: dict, detected: dict | None) -> Gathered:
    """A rig of videos: frames paired by index, or by timestamp within ``max_offset``, and
    triaged as one camera's video is (:func:`camcal.capture.triage_rig`) unless
    ``all_frames``."""
    if not req.target:
        raise InputError("--target SPEC is needed with videos, e.g. "
                         "--target chessboard:9x6:0.025")
    parse_target(req.target)
    triaged = None
    if detected is not None:
        from camcal.capture import pair_frames

        views = pair_frames({n: list(d) for n, d in detected.items()})
    else:
        from camcal.capture import detect_rig, open_source, triage_rig

        opened = {n: open_source(s[0], every=req.every, max_frames=req.max_frames)
                  for n, s in sources.items()}
        if req.all_frames:
            views = detect_rig(opened, req.target, req.max_offset, workers=req.workers)
        else:  # as one camera's video: blurred views and repeated moments are left out
            triaged = triage_rig(opened, req.target, triage_options(req), req.max_offset,
                                 workers=req.workers)
            views = triaged.views
            if not next(iter(views.values())):
                s = triaged.stats
                why = ", ".join(f"{n} {k}" for k, n in sorted(s.rejected.items(),
                                                              key=lambda kv: -kv[1]))
                raise DetectionError(
                    f"no moment to keep in {', '.join(x[0] for x in sources.values())}: "
                    f"{s.frames} paired frame(s) judged" + (f" ({why})" if why else "")
                    + "; check the --target spec (inner corners for a chessboard)")
    lead = next(iter(views.values()))
    if not lead:
        raise InputError(f"no frame is paired across the cameras' videos "
                         f"({', '.join(s[0] for s in sources.values())})"
                         + ("; raise --max-offset" if req.max_offset is not None else ""))
    if not any(d.ok for dets in views.values() for d in dets):
        raise DetectionError(f"no target found in any of the {len(lead)} paired frame(s) of "
                             f"{', '.join(s[0] for s in sources.values())}; check the --target "
                             "spec (inner corners for a chessboard)")
    numbers = [d.frame for d in lead]
    return Gathered(req.target, views, views, numbers, dict.fromkeys(views), triage=triaged,
                    video=True)
