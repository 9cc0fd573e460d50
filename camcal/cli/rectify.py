"""``camcal rectify``: rectified image pairs of a stereo rig."""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path

from camcal import io
from camcal.cli._common import (
    RAW,
    _each_image_job,
    _encode_image,
    _exit_after,
    _expand_images,
    _make_folder,
    _read_image,
    frame_number,
)
from camcal.errors import InputError


def pair_by_number(first: Sequence[Path], second: Sequence[Path], names=("left", "right")):
    """Match two lists of images by the number in their file names.

    Returns
    -------
    list of (Path, Path)
        The pairs, in the order of the frame numbers.

    Raises
    ------
    InputError
        Listing, in one message, every file without a number, every number given twice for one
        camera and every file without a partner.
    """
    problems = []
    maps = []
    for name, paths in zip(names, (first, second), strict=True):
        by_number: dict[int, Path] = {}
        for p in paths:
            n = frame_number(p)
            if n is None:
                problems.append(f"{p} ({name}) has no frame number in its name")
            elif n in by_number:
                problems.append(f"{by_number[n]} and {p} ({name}) are both frame {n}")
            else:
                by_number[n] = p
        maps.append(by_number)
    a, b = maps
    for n in sorted(set(a) - set(b)):
        problems.append(f"{a[n]} ({names[0]}) has no {names[1]} image numbered {n}")
    for n in sorted(set(b) - set(a)):
        problems.append(f"{b[n]} ({names[1]}) has no {names[0]} image numbered {n}")
    if problems:
        raise InputError(
            f"cannot pair the images by the number in their names: {'; '.join(problems)}. "
            "Give one image of each camera per frame, numbered alike (left07.jpg with right07.jpg)"
        )
    return [(a[n], b[n]) for n in sorted(a)]


def _load_rig(path: str):
    try:
        from camcal.io import load_rig
    except ImportError:  # pragma: no cover - the rig reader ships with the rig files
        raise InputError(
            "this camcal cannot read rig files yet (camcal.io.load_rig is missing); update camcal"
        ) from None
    if not Path(path).exists():
        raise InputError(f"rig file {path} does not exist; check the path")
    return load_rig(path)


def _pick_cameras(rig, cameras) -> tuple[str, str]:
    names = rig.names
    if cameras is None:
        if len(names) < 2:
            raise InputError(
                f"the rig has {len(names)} camera(s) ({', '.join(names)}); rectification needs two"
            )
        return names[0], names[1]
    for n in cameras:
        if n not in names:
            raise InputError(f"--cameras: the rig has no camera {n!r}; its cameras are: "
                             f"{', '.join(names)}")
    return cameras[0], cameras[1]


def _outputs(pairs, out_dir: Path):
    outs = [(out_dir / a.name, out_dir / b.name) for a, b in pairs]
    flat = [p for pair in outs for p in pair]
    if len({p.name for p in flat}) != len(flat):
        raise InputError(
            "two input images have the same file name, so their rectified images would overwrite "
            "each other in -o; rename them (e.g. left07.png, right07.png)"
        )
    for (a, b), (oa, ob) in zip(pairs, outs, strict=True):
        for src, dst in ((a, oa), (b, ob)):
            if dst.exists() and dst.resolve() == src.resolve():
                raise InputError(f"-o {out_dir} would overwrite the input {src}; choose another "
                                 "folder")
    return outs


def run(args) -> int:
    from camcal.stereo import rectify_images, stereo_rectify

    if args.fov is not None and args.alpha is not None:
        raise InputError("give either --alpha or --fov, not both: --alpha zooms between valid "
                         "and all pixels, --fov fixes the field of view")
    if args.alpha is not None and not 0.0 <= args.alpha <= 1.0:
        raise InputError(
            f"--alpha must be in [0, 1] (0: only valid pixels, 1: all), got {args.alpha}"
        )
    out_dir = Path(args.output)
    if out_dir.exists() and not out_dir.is_dir():
        raise InputError(f"output {out_dir} is a file; -o takes a folder")
    first, second = _expand_images(args.images), _expand_images(args.right)
    rig = _load_rig(args.rig)
    a, b = _pick_cameras(rig, args.cameras)
    videos = [p for p in (*first, *second) if is_video(p)]
    if videos:
        return _run_videos(args, first, second, rig, (a, b), out_dir, alpha_of(args))
    if args.max_offset is not None:
        raise InputError("--max-offset pairs the frames of two videos by time; images are "
                         "paired by the number in their names")
    pairs = pair_by_number(first, second, (a, b))
    outs = _outputs(pairs, out_dir)
    alpha = 0.0 if args.alpha is None and args.fov is None else args.alpha
    rect = stereo_rectify(rig, a, b, alpha=alpha, fov=args.fov)
    _make_folder(out_dir)

    def work(job):
        (pa, pb), (oa, ob) = job
        ra, rb = rectify_images(rect, _read_image(pa), _read_image(pb))
        io.atomic_write_bytes(oa, _encode_image(oa, ra))
        io.atomic_write_bytes(ob, _encode_image(ob, rb))

    failed = _each_image_job(list(zip(pairs, outs, strict=True)), "rectifying", work,
                             lambda job: f"{job[0][0].name} / {job[0][1].name}")
    P1 = rect.P1
    kind = "vertical" if rect.vertical else "horizontal"
    print(
        f"wrote {len(pairs) - len(failed)} rectified pair(s) to {out_dir} ({a} / {b}, {kind} "
        f"rig): f={P1[0, 0]:.6g} cx={P1[0, 2]:.6g} cy={P1[1, 2]:.6g} "
        f"baseline={rect.baseline:.6g}; valid pixels {a} {_rect_text(rect.valid1)}, "
        f"{b} {_rect_text(rect.valid2)}"
    )
    return _exit_after("rectify", failed)


def alpha_of(args):
    return 0.0 if args.alpha is None and args.fov is None else args.alpha


def _run_videos(args, first, second, rig, names, out_dir: Path, alpha) -> int:
    """One video per camera: frames paired by number (or by time within --max-offset),
    rectified, written as two videos of the inputs' names; nothing is left on failure."""
    from camcal.capture import pair_sources, video_info
    from camcal.frames.writer import VideoWriter
    from camcal.stereo import rectify_images, stereo_rectify

    if len(first) != 1 or len(second) != 1 or not (is_video(first[0]) and is_video(second[0])):
        raise InputError("give one video per camera (left.mp4 --right right.mp4), or images "
                         "for both")
    src = first[0], second[0]
    outs = [out_dir / _out_name(p) for p in src]
    if outs[0].name == outs[1].name:
        raise InputError(f"both videos are named {src[0].name}; their rectified videos would "
                         "overwrite each other in -o: rename one")
    for p, o in zip(src, outs, strict=True):
        if o.exists() and o.resolve() == p.resolve():
            raise InputError(f"-o {out_dir} would overwrite the input {p}; choose another folder")
    infos = [video_info(p) for p in src]
    for p, info, name in zip(src, infos, names, strict=True):
        if tuple(info.size) != tuple(rig.camera(name).image_size):
            w, h = rig.camera(name).image_size
            raise InputError(f"{p} is {info.size[0]}x{info.size[1]} but camera {name} of the "
                             f"rig was calibrated at {w}x{h}")
    rect = stereo_rectify(rig, names[0], names[1], alpha=alpha, fov=args.fov)
    _make_folder(out_dir)
    size = tuple(int(v) for v in rect.image_size)
    pairs = pair_sources({names[0]: _colour(src[0]), names[1]: _colour(src[1])},
                         args.max_offset)
    n = 0
    with VideoWriter(outs[0], infos[0].fps, size, colour=True) as wa, \
            VideoWriter(outs[1], infos[1].fps, size, colour=True) as wb:
        for group in pairs:
            ra, rb = rectify_images(rect, group[names[0]].image, group[names[1]].image)
            wa.write(ra)
            wb.write(rb)
            n += 1
        if n == 0:
            raise InputError(f"no frame of {src[0]} has a partner in {src[1]} within "
                             f"--max-offset {args.max_offset} s")
    print(f"wrote {n} rectified frame pair(s) to {outs[0]} and {outs[1]} ({names[0]} / "
          f"{names[1]})")
    return 0


def _colour(path: Path):
    from camcal.capture import open_source

    return open_source(path, grey=False)


def _out_name(path: Path) -> str:
    from camcal.frames.writer import DEFAULT_FOURCC

    return path.name if path.suffix.lower() in DEFAULT_FOURCC else path.stem + ".mkv"


def _rect_text(r) -> str:
    x, y, w, h = r
    return f"x={x} y={y} {w}x{h}"


def is_video(path) -> bool:
    from camcal.frames.address import is_video as video  # on use: --help imports no cv2

    return video(path)


def add_parser(sub) -> None:
    """Declare the ``rectify`` command."""
    d = sub.add_parser(
        "rectify",
        formatter_class=RAW,
        help="rectify stereo image pairs with a rig file",
        description="Rotate both cameras of a stereo pair so that matching points lie on the "
        "same row (Bouguet's method, as OpenCV's stereoRectify), and remap the images to those "
        "pinhole views. Images are paired by the number in their file names (left07.jpg with "
        "right07.jpg); the rectified images keep their names in the output folder. Two videos "
        "(one per camera) are paired frame by frame, or by timestamp with --max-offset, and "
        "give two rectified videos. A fisheye pair goes to a pinhole view of --fov degrees.",
        epilog="examples:\n"
        "  camcal rectify rig.yaml left*.jpg --right right*.jpg -o rectified/\n"
        "  camcal rectify rig.yaml left*.png --right right*.png -o out/ --alpha 1\n"
        "  camcal rectify rig.yaml left.mp4 --right right.mp4 -o rectified/\n"
        "  camcal rectify fisheye_rig.yaml cam0_*.png --right cam1_*.png -o out/ --fov 100",
    )
    d.add_argument("rig", help="rig file (camcal.save_rig)")
    d.add_argument("images", nargs="+", metavar="IMAGE",
                   help="images of the first camera")
    d.add_argument("--right", nargs="+", required=True, metavar="IMAGE",
                   help="images of the second camera")
    d.add_argument("-o", "--output", required=True, help="output folder (created if needed)")
    d.add_argument(
        "--alpha",
        type=float,
        default=None,
        help="0: only valid pixels (default), 1: keep every source pixel",
    )
    d.add_argument(
        "--fov",
        type=float,
        default=None,
        help="horizontal field of view of the rectified views, degrees (for fisheye pairs; "
        "excludes --alpha)",
    )
    d.add_argument(
        "--max-offset",
        type=float,
        default=None,
        metavar="SECONDS",
        help="videos: pair frames by timestamp, at most this far apart (default: by frame "
        "number, and the videos must have the same length)",
    )
    d.add_argument(
        "--cameras",
        nargs=2,
        metavar=("FIRST", "SECOND"),
        default=None,
        help="the two cameras of the rig to rectify (default: its first two)",
    )
    d.set_defaults(func=run)
