"""The report's figures, drawn with matplotlib's object-oriented API into PNG bytes.

The only module of camcal that imports matplotlib, and only when a figure is drawn (the import
costs about half a second and the maths never needs it). Figures are made with
``matplotlib.figure.Figure`` and the Agg canvas directly, never ``pyplot``: no global state, no
GUI backend, nothing to close. Image axes follow the pixel convention: ``(0, 0)`` is the centre
of the top-left pixel, ``v`` grows downwards, the image spans ``[-0.5, w - 0.5]``.

Each function returns a :class:`Figure` record (PNG bytes, pixel size, a caption); the page
inlines the bytes as a data URI.
"""

from __future__ import annotations

import io as _io
from typing import NamedTuple

import numpy as np

from camcal.report import metrics

__all__ = [
    "Figure",
    "residual_field",
    "regional_map",
    "radial_plot",
    "coverage_map",
    "distortion_map",
    "uncertainty_maps",
    "board_poses",
    "rectified_pair",
    "thumbnail_jpeg",
]

DPI = 110
_KEPT = "#1f5fa8"
_REJECTED = "#d62728"
_WARN = "#ff7f0e"
_GREY = "#9a9a9a"


class Figure(NamedTuple):
    """A drawn figure: ``png`` bytes, ``width`` and ``height`` in pixels."""

    png: bytes
    width: int
    height: int


def _mpl():
    import matplotlib

    matplotlib.rcParams.update({
        "font.size": 9, "axes.titlesize": 10, "axes.labelsize": 9, "legend.fontsize": 8,
        "xtick.labelsize": 8, "ytick.labelsize": 8, "axes.grid": False,
        "figure.facecolor": "white", "savefig.facecolor": "white",
        "image.cmap": "viridis", "axes.spines.top": False, "axes.spines.right": False,
        # a fixed title position: matplotlib otherwise measures every tick label of the
        # axes to place the title, which cost a quarter of the report's drawing time
        "axes.titley": 1.0,
    })
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure as MplFigure

    return MplFigure, FigureCanvasAgg


def _new(w_in: float, h_in: float, margins=(0.75, 0.2, 0.55, 0.35), wspace=None,
         hspace=None):
    """A figure ``w_in`` x ``h_in`` inches with fixed margins (left, right, bottom, top) in
    inches: a layout engine would draw every figure twice to place it, doubling the cost."""
    MplFigure, Canvas = _mpl()
    fig = MplFigure(figsize=(w_in, h_in), dpi=DPI)
    Canvas(fig)
    l, r, b, t = margins
    fig.subplots_adjust(left=l / w_in, right=1 - r / w_in, bottom=b / h_in, top=1 - t / h_in,
                        wspace=wspace, hspace=hspace)
    return fig


def _done(fig) -> Figure:
    buf = _io.BytesIO()
    # zlib level 3 instead of 6: a third less encoding time for about 10 % more bytes (the
    # page stays far below its size goal); the picture is the same, PNG is lossless
    fig.savefig(buf, format="png", dpi=DPI, pil_kwargs={"compress_level": 3})
    w, h = fig.canvas.get_width_height()
    return Figure(buf.getvalue(), int(w), int(h))


def _image_axes(ax, image_size, title: str = "") -> None:
    from matplotlib.ticker import MaxNLocator

    w, h = image_size
    ax.set_xlim(-0.5, w - 0.5)
    ax.set_ylim(h - 0.5, -0.5)
    ax.set_aspect("equal")
    # six pixel ticks are plenty on an image, and every tick is an artist matplotlib builds
    ax.xaxis.set_major_locator(MaxNLocator(6))
    ax.yaxis.set_major_locator(MaxNLocator(5))
    ax.set_xlabel("u (px)")
    ax.set_ylabel("v (px)")
    for s in ("top", "right"):
        ax.spines[s].set_visible(True)
    if title:
        ax.set_title(title)


def _image_fig(image_size, width_in: float = 7.4, cols: int = 1, cbar: bool = False,
               left: float = 0.6, top: float = 0.35, bottom: float = 0.5):
    """A figure of ``cols`` image-shaped axes side by side (and a colour bar right of each
    when ``cbar``), sized so that the images fill it: returns ``fig, axes, cbar_axes``."""
    w, h = image_size
    cb_w, cb_gap, cb_lab = (0.12, 0.08, 0.75) if cbar else (0.0, 0.0, 0.0)
    gap = 0.55
    right = 0.15
    col_w = (width_in - right - cols * (left + cb_w + cb_gap + cb_lab) - (cols - 1) * gap
             + (cols - 1) * 0.0) / cols
    ax_h = col_w * h / w
    H = ax_h + top + bottom
    MplFigure, Canvas = _mpl()
    fig = MplFigure(figsize=(width_in, H), dpi=DPI)
    Canvas(fig)
    axes, cbs = [], []
    x = 0.0
    for _ in range(cols):
        x += left
        axes.append(fig.add_axes((x / width_in, bottom / H, col_w / width_in, ax_h / H)))
        x += col_w
        if cbar:
            cbs.append(fig.add_axes(((x + cb_gap) / width_in, bottom / H + 0.1 * ax_h / H,
                                     cb_w / width_in, 0.8 * ax_h / H)))
            x += cb_gap + cb_w + cb_lab
        x += gap
    return fig, axes, cbs


# --- residuals ------------------------------------------------------------------------------
def _arrow_gain(norm: np.ndarray, image_size) -> float:
    """Arrow length gain: the 95th percentile residual drawn as 4 % of the image diagonal."""
    p = float(np.percentile(norm, 95)) if norm.size else 0.0
    diag = float(np.hypot(*image_size))
    return 0.04 * diag / p if p > 0 else 1.0


def _nice(x: float) -> float:
    """1, 2 or 5 times a power of ten, at most ``x``."""
    if not np.isfinite(x) or x <= 0:
        return 1.0
    e = np.floor(np.log10(x))
    m = x / 10**e
    return float((5 if m >= 5 else 2 if m >= 2 else 1) * 10**e)


def residual_field(cd) -> Figure:
    """Every residual as an arrow at its observed pixel (all views), magnified; rejected
    corners in red. Structure in the arrows (swirls, radial patterns, one region pointing one
    way) means the model does not fit; random directions are noise."""
    size = cd.camera.image_size
    fig, (ax,), _ = _image_fig(size, 7.4)
    ok = np.all(np.isfinite(cd.r), axis=1) & np.all(np.isfinite(cd.uv), axis=1)
    kept = ok & cd.kept
    rej = ok & ~cd.kept
    norm = np.linalg.norm(cd.r[kept], axis=1)
    gain = _arrow_gain(norm, size)
    lw = 0.0022 if kept.sum() < 5000 else 0.0014
    if kept.any():
        ax.quiver(cd.uv[kept, 0], cd.uv[kept, 1], gain * cd.r[kept, 0], gain * cd.r[kept, 1],
                  angles="xy", scale_units="xy", scale=1.0, color=_KEPT, width=lw,
                  headwidth=3, headlength=4, headaxislength=3.5)
    if rej.any():
        # rejected corners are far larger than the rest: their arrows are capped at 8 % of the
        # diagonal (the direction stays true) and the corner is marked
        d = gain * cd.r[rej]
        cap = 0.08 * float(np.hypot(*size))
        ln = np.linalg.norm(d, axis=1, keepdims=True)
        d = np.where(ln > cap, d * cap / np.maximum(ln, 1e-12), d)
        ax.quiver(cd.uv[rej, 0], cd.uv[rej, 1], d[:, 0], d[:, 1], angles="xy",
                  scale_units="xy", scale=1.0, color=_REJECTED, width=1.5 * lw, headwidth=3,
                  headlength=4, headaxislength=3.5)
        ax.scatter(cd.uv[rej, 0], cd.uv[rej, 1], marker="x", s=22, color=_REJECTED, lw=1.0)
    key = _nice(float(np.percentile(norm, 95)) if norm.size else 1.0)
    w, h = size
    ax.quiver([0.03 * w], [0.05 * h], [gain * key], [0.0], angles="xy", scale_units="xy",
              scale=1.0, color="k", width=0.004)
    ax.text(0.03 * w + gain * key + 0.01 * w, 0.05 * h, f"{key:g} px", va="center", fontsize=8)
    _image_axes(ax, size, f"Residual vectors, all views, magnified {gain:.0f}x "
                f"({int(kept.sum())} kept; {int(rej.sum())} rejected, red, capped)")
    return _done(fig)


def regional_map(reg: metrics.Regional, image_size) -> Figure:
    """Left: the mean residual per cell (arrows, colour = its size in standard errors: above
    about 3 the cell's bias is beyond noise). Right: the spread per cell (noise)."""
    fig, (a1, a2), (c1, c2) = _image_fig(image_size, 9.6, cols=2, cbar=True, left=0.5)
    ext = (reg.x_edges[0], reg.x_edges[-1], reg.y_edges[-1], reg.y_edges[0])
    z = np.ma.masked_invalid(reg.bias_z)
    im1 = a1.imshow(z, extent=ext, origin="upper", cmap="YlOrRd", vmin=0,
                    vmax=max(4.0, float(np.nanpercentile(reg.bias_z, 98)) if
                             np.isfinite(reg.bias_z).any() else 4.0), interpolation="nearest")
    xc = 0.5 * (reg.x_edges[1:] + reg.x_edges[:-1])
    yc = 0.5 * (reg.y_edges[1:] + reg.y_edges[:-1])
    X, Y = np.meshgrid(xc, yc)
    m = np.isfinite(reg.mean[..., 0])
    mag = np.linalg.norm(reg.mean[m], axis=1)
    cell = reg.x_edges[1] - reg.x_edges[0]
    top = float(np.percentile(mag, 95)) if mag.size else 0.0
    gain = 0.45 * cell / top if top > 0 else 1.0
    if m.any():
        a1.quiver(X[m], Y[m], gain * reg.mean[m][:, 0], gain * reg.mean[m][:, 1], angles="xy",
                  scale_units="xy", scale=1.0, color="k", width=0.005, pivot="middle")
    fig.colorbar(im1, cax=c1, label="|mean| / standard error")
    _image_axes(a1, image_size, f"Mean residual per cell (arrow {gain:.0f}x)")
    sp = np.ma.masked_invalid(reg.spread)
    im2 = a2.imshow(sp, extent=ext, origin="upper", cmap="viridis", interpolation="nearest")
    fig.colorbar(im2, cax=c2, label="spread per coordinate (px)")
    _image_axes(a2, image_size, "Residual spread per cell")
    for a in (a1, a2):
        a.set_facecolor("#e6e6e6")
    return _done(fig)


def radial_plot(rad: metrics.Radial) -> Figure:
    """Residual size (top) and its radial component (bottom) against the distance from the
    principal point, with the binned RMS / mean."""
    fig = _new(7.4, 4.2, margins=(0.85, 0.15, 0.5, 0.3), hspace=0.12)
    a1, a2 = fig.subplots(2, 1, sharex=True)
    n = rad.radius.size
    s = 3 if n < 5000 else 1
    al = 0.35 if n < 5000 else 0.15
    a1.scatter(rad.radius, rad.norm, s=s, color=_KEPT, alpha=al, linewidths=0)
    good = rad.count > 0
    a1.plot(rad.centres[good], rad.rms[good], "k-o", ms=3, lw=1.2, label="RMS per ring")
    a1.set_ylabel("|residual| (px)")
    a1.set_title("Residuals against radius from the principal point")
    a1.legend(frameon=False, loc="upper left")
    a1.set_ylim(0, max(float(np.percentile(rad.norm, 99.5)) * 1.2 if n else 1.0, 1e-6))
    a2.scatter(rad.radius, rad.radial, s=s, color=_KEPT, alpha=al, linewidths=0)
    a2.plot(rad.centres[good], rad.mean_radial[good], "k-o", ms=3, lw=1.2,
            label="mean per ring")
    a2.axhline(0, color=_GREY, lw=0.8)
    lim = float(np.percentile(np.abs(rad.radial), 99.5)) * 1.2 if n else 1.0
    a2.set_ylim(-max(lim, 1e-6), max(lim, 1e-6))
    a2.set_xlabel("radius (px)")
    a2.set_ylabel("radial component (px)\n+ = projected outward")
    a2.legend(frameon=False, loc="upper left")
    return _done(fig)


def coverage_map(cov: metrics.Coverage, uv: np.ndarray, image_size) -> Figure:
    """Corners per cell over the image with every observed corner as a dot; cells no corner
    reached are hatched in red: the calibration extrapolates there."""
    fig, (ax,), (cax,) = _image_fig(image_size, 7.4, cbar=True)
    ext = (cov.x_edges[0], cov.x_edges[-1], cov.y_edges[-1], cov.y_edges[0])
    cnt = np.ma.masked_equal(cov.count, 0)
    im = ax.imshow(cnt, extent=ext, origin="upper", cmap="Blues", interpolation="nearest",
                   vmin=0)
    fig.colorbar(im, cax=cax, label="corners per cell")
    rows, cols = np.nonzero(cov.empty)
    if rows.size:
        # one compound path for all empty cells: one hatched artist instead of hundreds
        from matplotlib.patches import PathPatch
        from matplotlib.path import Path

        x0, x1 = cov.x_edges[cols], cov.x_edges[cols + 1]
        y0, y1 = cov.y_edges[rows], cov.y_edges[rows + 1]
        verts = np.stack([np.stack(p, axis=-1) for p in
                          ((x0, y0), (x1, y0), (x1, y1), (x0, y1), (x0, y0))], axis=1)
        codes = np.tile([Path.MOVETO, Path.LINETO, Path.LINETO, Path.LINETO, Path.CLOSEPOLY],
                        rows.size)
        ax.add_patch(PathPatch(Path(verts.reshape(-1, 2), codes), fill=False, hatch="xx",
                               edgecolor=_REJECTED, lw=0.0, alpha=0.7))
    ok = np.all(np.isfinite(uv), axis=1)
    ax.scatter(uv[ok, 0], uv[ok, 1], s=1.5 if ok.sum() < 20000 else 0.5, color="#08306b",
               alpha=0.6, linewidths=0)
    _image_axes(ax, image_size, f"Coverage: {cov.covered:.0%} of the {cov.count.size} cells "
                f"hold corners; hatched cells hold none")
    return _done(fig)


# --- lens -----------------------------------------------------------------------------------
def _valid_outline(ax, region, image_size) -> bool:
    """Draw a result's valid region: an ``(N, 2)`` polygon or an ``(h, w)`` bool mask."""
    try:
        a = np.asarray(getattr(region, "polygon", region), float)
    except (TypeError, ValueError):
        return False
    if a.ndim == 2 and a.shape[1] == 2 and a.shape[0] >= 3:
        ax.plot(np.r_[a[:, 0], a[0, 0]], np.r_[a[:, 1], a[0, 1]], color="w", lw=2.0)
        ax.plot(np.r_[a[:, 0], a[0, 0]], np.r_[a[:, 1], a[0, 1]], color="k", lw=1.0, ls="--")
        return True
    if a.ndim == 2 and a.shape[0] > 2 and a.shape[1] > 2:
        h, w = a.shape
        W, H = image_size
        ax.contour(np.linspace(-0.5, W - 0.5, w), np.linspace(-0.5, H - 0.5, h), a,
                   levels=[0.5], colors="k", linewidths=1.2, linestyles="--")
        return True
    return False


def distortion_map(df: metrics.DistortionField, image_size, valid_region=None,
                   title: str = "Lens distortion: pixels moved against the pinhole model",
                   ) -> Figure:
    """Pixels moved by the lens against a pinhole camera of the same focal length and principal
    point, with labelled contours and arrows of the displacement; hatched where camcal cannot
    invert the model; the result's valid region (when it has one) as a dashed line."""
    fig, (ax,), (cax,) = _image_fig(image_size, 7.4, cbar=True)
    ext = (df.x[0], df.x[-1], df.y[-1], df.y[0])
    mag = np.ma.masked_invalid(df.magnitude)
    finite = df.magnitude[np.isfinite(df.magnitude)]
    vmax = float(np.percentile(finite, 99)) if finite.size else 1.0
    im = ax.imshow(mag, extent=ext, origin="upper", cmap="cividis", vmin=0,
                   vmax=vmax if vmax > 0 else 1.0, interpolation="bilinear")
    fig.colorbar(im, cax=cax, label="pixels moved")
    if finite.size and vmax > 0:
        levels = np.unique([_nice(v) for v in np.geomspace(max(vmax / 200, 1e-3), vmax, 7)])
        cs = ax.contour(df.x, df.y, df.magnitude, levels=levels, colors="w", linewidths=0.7)
        ax.clabel(cs, fmt="%g px", fontsize=7)
        step = max(1, df.x.size // 15)
        s = (slice(step // 2, None, step), slice(step // 2, None, step))
        X, Y = np.meshgrid(df.x, df.y)
        sh = df.shift[s]
        good = np.isfinite(sh[..., 0])
        gain = 0.6 * (df.x[1] - df.x[0]) * step / vmax
        ax.quiver(X[s][good], Y[s][good], gain * sh[..., 0][good], gain * sh[..., 1][good],
                  angles="xy", scale_units="xy", scale=1.0, color="#ff5a5f", width=0.003,
                  pivot="tail")
    if not df.invertible.all():
        ax.contourf(df.x, df.y, (~df.invertible).astype(float), levels=[0.5, 1.5],
                    colors="none", hatches=["////"])
        ax.contour(df.x, df.y, df.invertible.astype(float), levels=[0.5], colors=_REJECTED,
                   linewidths=1.2)
    has_valid = valid_region is not None and _valid_outline(ax, valid_region, image_size)
    if has_valid:
        title += " (dashed: valid region)"
    _image_axes(ax, image_size, title)
    return _done(fig)


def uncertainty_maps(fields: list, image_size, unit: str = "") -> Figure:
    """One panel per :class:`metrics.UncertaintyField` (working distance, infinity): the 1-sigma
    of projection over the image with labelled contours."""
    fig, axes, cbs = _image_fig(image_size, 7.4 if len(fields) == 1 else 9.6,
                                cols=len(fields), cbar=True, left=0.5)
    top = max(float(np.nanpercentile(f.sigma, 99)) for f in fields)
    for ax, f in zip(axes, fields, strict=True):
        ext = (f.x[0], f.x[-1], f.y[-1], f.y[0])
        im = ax.imshow(np.ma.masked_invalid(f.sigma), extent=ext, origin="upper",
                       cmap="inferno", vmin=0, vmax=top if top > 0 else 1.0,
                       interpolation="bilinear")
        finite = f.sigma[np.isfinite(f.sigma)]
        if finite.size and finite.max() > finite.min():
            levels = np.unique([_nice(v) for v in np.geomspace(max(finite.min(), top / 100),
                                                               finite.max(), 6)])
            cs = ax.contour(f.x, f.y, f.sigma, levels=levels, colors="w", linewidths=0.7)
            ax.clabel(cs, fmt="%g px", fontsize=7)
        where = "at infinity" if f.distance is None else f"at {f.distance:.3g} {unit}".rstrip()
        _image_axes(ax, image_size, f"1-sigma projection uncertainty {where}")
        fig.colorbar(im, cax=cbs[axes.index(ax)], label="pixels (1 sigma)")
    return _done(fig)


# --- geometry -------------------------------------------------------------------------------
def _frustum(pose, size: float, image_size, camera):
    """Camera centre and the four image-corner rays (length ``size``) in the plotting frame
    ``world_from_cam``-mapped: returns (5, 3) points in the world frame of ``pose``
    (``cam_from_world``)."""
    w, h = image_size
    uv = np.array([[-0.5, -0.5], [w - 0.5, -0.5], [w - 0.5, h - 0.5], [-0.5, h - 0.5]])
    try:
        rays = camera.unproject(uv)
    except Exception:  # noqa: BLE001 - a model that cannot invert its corners: a plain box
        rays = np.array([[-1, -1, 1], [1, -1, 1], [1, 1, 1], [-1, 1, 1]], float)
    rays = np.where(np.isfinite(rays), rays, 0.0)
    rays = rays / np.maximum(rays[:, 2:3], 0.2) * size
    pts = np.vstack([np.zeros(3), rays])
    inv = pose.inverse()
    return pts @ inv.R.T + inv.t


def _to_plot(P: np.ndarray) -> np.ndarray:
    """Camera frame (x right, y down, z forward) to matplotlib 3D (x right, y depth, z up)."""
    P = np.asarray(P, float)
    return np.stack([P[..., 0], P[..., 2], -P[..., 1]], axis=-1)


def board_poses(outlines: list, cameras: list, unit: str = "", title: str = "") -> Figure:
    """Every board of a used view in the reference camera's frame (camera-centric, as MATLAB's
    extrinsics view), with the camera(s) as frusta; left in 3D, right seen from above.

    Parameters
    ----------
    outlines : list of (4, 3) arrays or None, in the reference frame
    cameras : list of (name, Pose cam_from_ref, Camera)
    """
    from mpl_toolkits.mplot3d.art3d import Poly3DCollection

    fig = _new(7.4, 3.8, margins=(0.1, 0.15, 0.5, 0.3))
    ax = fig.add_axes((0.0, 0.04, 0.52, 0.9), projection="3d")
    top = fig.add_axes((0.63, 0.13, 0.35, 0.78))
    boards = [(i, o) for i, o in enumerate(outlines) if o is not None]
    pts = [o for _, o in boards] + [np.zeros((1, 3))]
    allp = np.vstack(pts)
    span = float(np.ptp(allp, axis=0).max()) or 1.0
    import matplotlib

    cmap = matplotlib.colormaps["viridis"]
    n = max(len(outlines) - 1, 1)
    polys = [_to_plot(o) for _, o in boards]
    colors = [cmap(i / n) for i, _ in boards]
    if polys:
        ax.add_collection3d(Poly3DCollection(polys, facecolors=colors, edgecolors="k",
                                             linewidths=0.3, alpha=0.55))
    for i, o in boards:
        c = o.mean(axis=0)
        top.fill(o[:, 0], o[:, 2], color=cmap(i / n), alpha=0.5, lw=0.4, ec="k")
        if len(boards) <= 40:
            top.text(c[0], c[2], str(i), fontsize=6, ha="center", va="center")
    fr = 0.15 * span
    for name, pose, cam in cameras:
        f = _frustum(pose, fr, cam.image_size, cam)
        fp = _to_plot(f)
        for k in range(1, 5):
            ax.plot(*zip(fp[0], fp[k], strict=True), color=_REJECTED, lw=1.0)
            top.plot([f[0, 0], f[k, 0]], [f[0, 2], f[k, 2]], color=_REJECTED, lw=0.8)
        ring = fp[[1, 2, 3, 4, 1]]
        ax.plot(ring[:, 0], ring[:, 1], ring[:, 2], color=_REJECTED, lw=1.0)
        if name:
            ax.text(*fp[0], f" {name}", color=_REJECTED, fontsize=8)
            top.text(f[0, 0], f[0, 2], f" {name}", color=_REJECTED, fontsize=8, va="top")
    allv = np.vstack([allp] + [_frustum(p, fr, c.image_size, c) for _, p, c in cameras])
    lo, hi = allv.min(axis=0), allv.max(axis=0)
    mid, half = 0.5 * (lo + hi), 0.5 * float((hi - lo).max()) * 1.05 or 1.0
    pm = _to_plot(mid)
    ax.set_xlim(pm[0] - half, pm[0] + half)
    ax.set_ylim(pm[1] - half, pm[1] + half)
    ax.set_zlim(pm[2] - half, pm[2] + half)
    u = f" ({unit})" if unit else ""
    ax.set_xlabel("x right" + u, labelpad=-4)
    ax.set_ylabel("z forward" + u, labelpad=-4)
    ax.set_zlabel("y up" + u, labelpad=-4)
    ax.tick_params(labelsize=6, pad=-2)
    ax.view_init(elev=18, azim=-62)
    ax.set_title(title or "Board poses, camera frame")
    top.set_aspect("equal", adjustable="datalim")
    top.set_xlabel("x" + u)
    top.set_ylabel("z (forward)" + u)
    top.set_title("Seen from above (numbers: view)")
    return _done(fig)


def rectified_pair(img1: np.ndarray, img2: np.ndarray, names, n_lines: int = 12,
                   vertical: bool = False) -> Figure:
    """A rectified pair side by side with epipolar lines (horizontal, or vertical for a
    vertical rig): matching features must lie on the same line."""
    h = max(img1.shape[0], img2.shape[0])
    w = img1.shape[1] + img2.shape[1]
    fig = _new(7.4, 7.4 * h / w + 0.4, margins=(0.05, 0.05, 0.05, 0.3), wspace=0.03)
    axes = fig.subplots(1, 2)
    for ax, img, name in zip(axes, (img1, img2), names, strict=True):
        ax.imshow(img, cmap="gray", interpolation="bilinear")
        n = img.shape[1 if vertical else 0]
        for y in np.linspace(0, n - 1, n_lines + 2)[1:-1]:
            (ax.axvline if vertical else ax.axhline)(y, color="#39ff14", lw=0.6)
        ax.set_title(f"{name}, rectified")
        ax.set_xticks([])
        ax.set_yticks([])
    return _done(fig)


# --- thumbnails -----------------------------------------------------------------------------
def thumbnail_jpeg(gray: np.ndarray, width: int = 320, quality: int = 72) -> tuple[bytes, float]:
    """A grey image shrunk by an integer factor (block mean) to about ``width`` pixels, as
    JPEG bytes, and the scale factor applied (thumbnail pixel = image pixel / factor)."""
    from matplotlib import image as mimage

    _mpl()
    g = np.asarray(gray)
    if g.ndim == 3:
        g = g[..., :3].mean(axis=2)
    k = max(1, int(round(g.shape[1] / width)))
    H, W = (g.shape[0] // k) * k, (g.shape[1] // k) * k
    # block mean as k * k strided sums (a mean over a 4-D reshape is several times slower)
    small = np.zeros((H // k, W // k))
    for dy in range(k):
        for dx in range(k):
            small += g[dy:H:k, dx:W:k]
    small /= k * k
    buf = _io.BytesIO()
    # grey bytes repeated into RGB: imsave then skips its colour map (a float RGBA image)
    g8 = np.clip(small * (255.0 if small.max() <= 1.5 else 1.0) + 0.5, 0, 255).astype(np.uint8)
    mimage.imsave(buf, np.repeat(g8[..., None], 3, axis=2), format="jpeg",
                  pil_kwargs={"quality": quality})
    return buf.getvalue(), float(k)

