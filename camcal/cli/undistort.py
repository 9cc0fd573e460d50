"""``camcal undistort``."""

from __future__ import annotations

from pathlib import Path

from camcal import io
from camcal.cli._common import (
    RAW,
    _check_output,
    _each_image_job,
    _encode_image,
    _exit_after,
    _expand_images,
    _make_folder,
    _read_image,
)
from camcal.errors import InputError


def run(args) -> int:
    from camcal.undistort import undistort_image, undistort_maps

    cam = io.load_camera(args.camera)
    images = _expand_images(args.images)
    _check_output(args.camera_out, "--camera-out")
    out_dir = Path(args.output)
    if out_dir.exists() and not out_dir.is_dir():
        raise InputError(f"output {out_dir} is a file; -o takes a folder")
    if args.alpha is not None and args.fov is not None:
        raise InputError(
            "--alpha and --fov both choose the output view; give one: --alpha for a pinhole "
            "view fitted to the image (0 only valid pixels .. 1 every pixel), --fov for a "
            "centred view of that field of view (fisheye lenses)"
        )
    if args.alpha is not None and not (0.0 <= args.alpha <= 1.0):
        raise InputError(
            f"--alpha must be in [0, 1] (0: only valid pixels, 1: all), got {args.alpha}"
        )
    outs = [out_dir / _video_name(p) for p in images]
    for src, dst in zip(images, outs, strict=True):
        if dst.exists() and dst.resolve() == src.resolve():
            raise InputError(f"-o {out_dir} would overwrite the input {src}; choose another folder")
    by_name: dict[str, list[Path]] = {}
    for src in images:
        by_name.setdefault(src.name, []).append(src)
    dup = {n: ps for n, ps in by_name.items() if len(ps) > 1}
    if dup:
        shown = "; ".join(f"{', '.join(str(p) for p in ps)}" for ps in list(dup.values())[:3])
        raise InputError(
            f"input images with the same file name would overwrite each other in {out_dir} "
            f"({shown}); undistort them into separate folders"
        )
    if cam.image_size is None:
        raise InputError(f"{args.camera} has no image size; it is needed to undistort")
    maps = undistort_maps(cam, alpha=args.alpha, fov=args.fov)
    _make_folder(out_dir)

    def work(job):
        src, dst = job
        if is_video(src):
            _check_video_size(src, cam)
            write_video(src, dst, lambda f: undistort_image(f, cam, maps=maps)[0])
            return
        res, _ = undistort_image(_read_image(src), cam, maps=maps)
        io.atomic_write_bytes(dst, _encode_image(dst, res))

    failed = _each_image_job(list(zip(images, outs, strict=True)), "undistorting", work,
                             lambda job: job[0].name)
    new = maps.camera
    what = "video(s) and image(s)" if any(is_video(p) for p in images) else "image(s)"
    print(
        f"wrote {len(images) - len(failed)} {what} to {out_dir}; pinhole camera of the "
        f"undistorted images: fx={new['fx']:.6g} fy={new['fy']:.6g} cx={new['cx']:.6g} "
        f"cy={new['cy']:.6g}"
    )
    if args.camera_out:
        io.save_camera(new, args.camera_out)
        print(f"wrote {args.camera_out}")
    return _exit_after("undistort", failed)


def _video_name(path: Path) -> str:
    """The output name of an input: its own, except a video in a container camcal cannot
    write, which becomes .mkv (FFV1)."""
    from camcal.frames.writer import DEFAULT_FOURCC

    if is_video(path) and path.suffix.lower() not in DEFAULT_FOURCC:
        return path.stem + ".mkv"
    return path.name


def _check_video_size(path: Path, cam) -> None:
    from camcal.capture import video_info

    size = video_info(path).size
    if tuple(size) != tuple(cam.image_size):
        w, h = cam.image_size
        raise InputError(f"{path} is {size[0]}x{size[1]} but the camera was calibrated at "
                         f"{w}x{h}; undistort videos of that camera")


def write_video(src: Path, dst: Path, transform) -> int:
    """Write ``transform(frame)`` of every frame of video ``src`` (BGR) to ``dst``, at the
    source's frame rate, atomically (a failure leaves nothing). Returns the frames written."""
    from camcal.capture import open_source, video_info
    from camcal.frames.writer import VideoWriter

    info = video_info(src)
    writer = None
    try:
        for f in open_source(src, grey=False):
            out = transform(f.image)
            if writer is None:
                writer = VideoWriter(dst, info.fps, (out.shape[1], out.shape[0]),
                                     colour=out.ndim == 3)
            writer.write(out)
    except BaseException:
        if writer is not None:
            writer._discard()
        raise
    if writer is None:
        raise InputError(f"{src} has no frame")
    writer.close()
    return writer.frames


def is_video(path) -> bool:
    from camcal.frames.address import is_video as video  # on use: --help imports no cv2

    return video(path)


def add_parser(sub) -> None:
    """Declare the ``undistort`` command."""
    raw = RAW
    d = sub.add_parser(
        "undistort",
        formatter_class=raw,
        help="undistort images with a camera file",
        description="Remap images to a distortion-free pinhole view (maps from camcal's lens "
        "model, resampling by cv2.remap). Fisheye cameras go to a pinhole view of --fov. A "
        "video gives a video of the same name (every frame, at its frame rate; MPEG-4 in "
        ".mp4 and .mov, MJPEG in .avi, lossless FFV1 in .mkv).",
        epilog="examples:\n  camcal undistort left.yaml left*.jpg -o undistorted/\n"
        "  camcal undistort left.yaml capture.mp4 -o undistorted/\n"
        "  camcal undistort fisheye.yaml img.png -o out/ --fov 100",
    )
    d.add_argument("camera", help="camera file (any supported format)")
    d.add_argument("images", nargs="+", metavar="INPUT", help="images or videos")
    d.add_argument("-o", "--output", required=True, help="output folder (created if needed)")
    d.add_argument(
        "--alpha",
        type=float,
        default=None,
        help="0: only valid pixels (the default), 1: keep every source pixel",
    )
    d.add_argument(
        "--fov",
        type=float,
        default=None,
        help="horizontal field of view of the output pinhole view, degrees (instead of "
        "--alpha)",
    )
    d.add_argument("--camera-out", help="also write the pinhole camera of the output images")
    d.set_defaults(func=run)
