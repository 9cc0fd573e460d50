"""``camcal convert``: a camera (or rig) file to another format, or its camera to another lens
model (``--model``, :func:`camcal.convert.convert_model`)."""

from __future__ import annotations

from camcal import io
from camcal.cli._common import EXIT_OK, RAW, _check_output, _info_console, _UsageError


def run(args) -> int:
    from camcal.io import rig as rig_io

    out = _check_output(args.output)
    report = _check_output(args.report, "report") if args.report is not None else None
    if args.model is None and (args.report is not None or args.tol is not None):
        raise _UsageError("camcal convert: --report and --tol go with --model (a conversion to "
                          "another lens model); see camcal convert --help")
    if rig_io.is_rig_file(args.camera):
        return _convert_rig(args, out, report)
    cf = io.load_camera_file(args.camera)
    fmt = args.to if args.to is not None else io.format_from_path(out)
    con = _info_console(out)
    if args.model is not None:
        conv = _convert_model(args, cf.camera)
        io.save_camera(conv.camera, out, fmt)
        con.print(f"converted {conv.summary()}")
        if report is not None:
            _write_report({"camera": conv}, report)
            con.print(f"wrote {_shown(report)} (the fit error over the image)")
        cf = io.CameraFile(conv.camera, format=cf.format)
    else:
        io.save_camera(cf, out, fmt)
    con.print(f"wrote {_shown(out)} ({io.FORMATS[fmt].split(' (')[0]}, model "
              f"{cf.camera.model})")
    for note in io.format_notes(cf, fmt):
        con.print(f"note: {note}")
    return EXIT_OK


def _convert_model(args, camera):
    from camcal.convert import DEFAULT_TOL, convert_model

    tol = DEFAULT_TOL if args.tol is None else (None if args.tol <= 0 else args.tol)
    return convert_model(camera, args.model, tol=tol)


def _convert_rig(args, out, report) -> int:
    from camcal.io import rig as rig_io
    from camcal.rig import Rig

    rf = rig_io.load_rig_file(args.camera)
    con = _info_console(out)
    if args.model is not None:
        convs = {n: _convert_model(args, rf.rig.camera(n)) for n in rf.rig.names}
        for n, conv in convs.items():
            con.print(f"converted {n}: {conv.summary()}")
        rig = Rig({n: c.camera for n, c in convs.items()}, dict(rf.rig.cam_from_rig))
        rf = rig_io.RigFile(rig=rig, format=rf.format, overlaps=rf.overlaps)
        if report is not None:
            _write_report(convs, report)
    fmt = args.to
    paths = rig_io.save_rig(rf, out, fmt)
    con.print(f"wrote {', '.join(_shown(p) for p in paths)} (rig of {len(rf.rig)} cameras: "
              f"{', '.join(rf.rig.names)})")
    if report is not None:
        con.print(f"wrote {_shown(report)} (the fit error over each image)")
    return EXIT_OK


def _write_report(convs: dict, path) -> None:
    """The fit error over each image: a PNG, or an HTML page (``*.html``) with the figures and
    the map inline. matplotlib is imported here, on use."""
    import base64
    import html
    import io as _bytes_io

    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    import numpy as np

    fig, axes = plt.subplots(1, len(convs), figsize=(6.4 * len(convs), 4.8), squeeze=False)
    for ax, (name, conv) in zip(axes[0], convs.items(), strict=True):
        w, h = conv.source.image_size
        g = conv.grid
        im = ax.imshow(conv.error_map, origin="upper", cmap="viridis", interpolation="nearest",
                       extent=(g[0, 0, 0], g[0, -1, 0], g[-1, 0, 1], g[0, 0, 1]),
                       vmin=0.0, vmax=max(conv.worst, 1e-12))
        ax.set_xlim(-0.5, w - 0.5)
        ax.set_ylim(h - 0.5, -0.5)
        ax.set_title(f"{name}: {conv.source.model} -> {conv.camera.model}\nrms "
                     f"{conv.rms:.3g} px, worst {conv.worst:.3g} px", fontsize=9)
        ax.set_xlabel("u (px)")
        ax.set_ylabel("v (px)")
        fig.colorbar(im, ax=ax, label="fit error (px); blank: outside the valid region")
    fig.tight_layout()
    buf = _bytes_io.BytesIO()
    fig.savefig(buf, format="png", dpi=100)
    plt.close(fig)
    png = buf.getvalue()
    if str(path).lower().endswith((".html", ".htm")):
        rows = "".join(
            f"<tr><td>{html.escape(n)}</td><td>{html.escape(c.source.model)}</td>"
            f"<td>{html.escape(c.camera.model)}</td><td>{c.rms:.4g}</td><td>{c.worst:.4g}</td>"
            f"<td>{c.errors.size}</td><td>{c.max_angle:.1f}</td>"
            f"<td>{'none' if c.tol is None else f'{c.tol:g}'}</td></tr>"
            for n, c in convs.items())
        params = "".join(
            f"<h2>{html.escape(n)}: {html.escape(c.camera.model)}</h2><p>"
            + ", ".join(f"{k} = {v:.10g}" for k, v in zip(c.camera.param_names,
                                                         np.asarray(c.camera.params),
                                                         strict=True))
            + "</p>" for n, c in convs.items())
        page = (
            "<!DOCTYPE html><html><head><meta charset='utf-8'><title>camcal convert</title>"
            "<style>body{font-family:sans-serif;margin:2em}td,th{padding:2px 8px;"
            "text-align:right}</style></head><body><h1>Lens model conversion</h1>"
            "<p>The converted model fitted to the source's projection over the source's valid "
            "region: the distance, in pixels, between where the two project each ray.</p>"
            "<table><tr><th>camera</th><th>from</th><th>to</th><th>rms (px)</th>"
            "<th>worst (px)</th><th>rays</th><th>max angle (deg)</th><th>tol (px)</th></tr>"
            f"{rows}</table><p><img alt='fit error map' src='data:image/png;base64,"
            f"{base64.b64encode(png).decode('ascii')}'></p>{params}</body></html>\n"
        )
        io.atomic_write_text(path, page)
    else:
        io.atomic_write_bytes(path, png)


def _shown(path) -> str:
    return "standard output" if io.is_stdout(path) else str(path)


def _tol(text: str) -> float:
    try:
        v = float(text)
    except ValueError:
        raise _UsageError(f"camcal convert: --tol must be a number of pixels, got {text!r}") \
            from None
    if v != v:
        raise _UsageError("camcal convert: --tol must be a number of pixels, got nan")
    return v


def add_parser(sub) -> None:
    """Declare the ``convert`` command."""
    from camcal.io.rig import RIG_FORMATS

    raw = RAW
    fmt_names = ", ".join(io.FORMATS)
    d = sub.add_parser(
        "convert",
        formatter_class=raw,
        help="convert a camera (or rig) file to another format",
        description=f"Read a camera file in any format and write it in another ({fmt_names}). "
        f"A rig file (several cameras) is converted between the rig formats "
        f"({', '.join(RIG_FORMATS)}). With --model, the camera is converted to another lens "
        "model: the model is fitted to the camera's projection over its valid region, the fit "
        "error is printed (and mapped with --report), and a model that cannot represent the "
        "camera there (a 190-degree fisheye as opencv5, or an error above --tol) is refused.",
        epilog="examples:\n  camcal convert cam.yaml --to opencv -o cam_opencv.yaml\n"
        "  camcal convert cam.yaml --to colmap -o cameras.txt\n"
        "  camcal convert cam.yaml --to mrcal -o cam.cameramodel\n"
        "  camcal convert cam.yaml --to ros -o -        (to standard output)\n"
        "  camcal convert rig.yaml --to kalibr -o camchain.yaml\n"
        "  camcal convert camera.yaml --model opencv8 -o camera_opencv8.yaml --report fit.html",
    )
    d.add_argument("camera", help="camera or rig file (any supported format)")
    d.add_argument(
        "--to",
        choices=list(io.FORMATS),
        default=None,
        help="output format (default: from the output file name)",
    )
    d.add_argument("--model", default=None,
                   help="convert to this lens model (camcal.models.names()) by fitting it to "
                   "the camera's projection")
    d.add_argument("--tol", type=_tol, default=None, metavar="PX",
                   help="with --model: the largest fit error accepted, pixels (default 0.1; "
                   "0 accepts any)")
    d.add_argument("--report", default=None, metavar="FILE",
                   help="with --model: write the fit error over the image (a .png, or a .html "
                   "page with the figures)")
    d.add_argument("-o", "--output", required=True,
                   help="file to write ('-' for standard output)")
    d.set_defaults(func=run)
