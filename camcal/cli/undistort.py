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
    outs = [out_dir / p.name for p in images]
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
        res, _ = undistort_image(_read_image(src), cam, maps=maps)
        io.atomic_write_bytes(dst, _encode_image(dst, res))

    failed = _each_image_job(list(zip(images, outs, strict=True)), "undistorting", work,
                             lambda job: job[0].name)
    new = maps.camera
    print(
        f"wrote {len(images) - len(failed)} image(s) to {out_dir}; pinhole camera of the "
        f"undistorted images: fx={new['fx']:.6g} fy={new['fy']:.6g} cx={new['cx']:.6g} "
        f"cy={new['cy']:.6g}"
    )
    if args.camera_out:
        io.save_camera(new, args.camera_out)
        print(f"wrote {args.camera_out}")
    return _exit_after("undistort", failed)


def add_parser(sub) -> None:
    """Declare the ``undistort`` command."""
    raw = RAW
    d = sub.add_parser(
        "undistort",
        formatter_class=raw,
        help="undistort images with a camera file",
        description="Remap images to a distortion-free pinhole view (maps from camcal's lens "
        "model, resampling by cv2.remap). Fisheye cameras go to a pinhole view of --fov.",
        epilog="examples:\n  camcal undistort left.yaml left*.jpg -o undistorted/\n"
        "  camcal undistort fisheye.yaml img.png -o out/ --fov 100",
    )
    d.add_argument("camera", help="camera file (any supported format)")
    d.add_argument("images", nargs="+", metavar="IMAGE")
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
