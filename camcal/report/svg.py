"""Figures simple enough to write as inline SVG without matplotlib: the per-view RMS bars, the
residual histogram and a rig's observation graph.

A bar chart is a few hundred rectangles and a handful of labels. matplotlib spends about a
tenth of a second per figure building its axes, ticks and text before it draws anything; the
SVG text here costs milliseconds, stays sharp at any zoom and in print, and each bar carries a
tooltip (``<title>``) with its view and value, without any script.
"""

from __future__ import annotations

import html as _html

import numpy as np

from camcal.report import metrics

__all__ = ["observation_graph", "per_view_rms", "residual_histogram"]

_KEPT = "#1f5fa8"
_REJECTED = "#d62728"
_WARN = "#ff7f0e"
_FONT = 'font-family="DejaVu Sans,Helvetica,Arial,sans-serif"'


def _e(x) -> str:
    return _html.escape(str(x), quote=True)


def _ticks(top: float, n: int = 5) -> np.ndarray:
    """Round tick values from 0 to at least ``top``: steps of 1, 2, 2.5 or 5 times a power of
    ten, about ``n`` of them."""
    if not np.isfinite(top) or top <= 0:
        return np.array([0.0, 0.5, 1.0])
    raw = top / n
    e = 10.0 ** np.floor(np.log10(raw))
    step = next(s * e for s in (1, 2, 2.5, 5, 10) if s * e >= raw)
    return np.arange(0.0, top + 0.5 * step, step)


class _Frame:
    """The plot area of a bar chart of ``n`` bars: ``x(i)`` of bar ``i``, ``y(v)`` of value
    ``v`` in ``[0, ymax]``."""

    def __init__(self, width: int, height: int, n: int, ymax: float):
        self.L, self.R, self.T, self.B = 70, 14, 34, 50
        self.pw, self.ph = width - self.L - self.R, height - self.T - self.B
        self.n, self.ymax = n, ymax

    def x(self, i) -> float:
        return self.L + (i + 0.5) * self.pw / max(self.n, 1)

    def y(self, v) -> float:
        return self.T + self.ph * (1.0 - v / self.ymax)


def per_view_rms(cd, width: int = 814, height: int = 330) -> tuple[str, int, int]:
    """Bar per view (its RMS over the corners it kept): orange where the view has rejected
    corners, red crosses for dropped views, the median (dashed) and three times the median
    (dotted red, when in range).

    Returns
    -------
    svg : str
        An ``<svg>`` element, ``width`` x ``height`` user units (pixels at 100 %).
    width, height : int
    """
    V = cd.n_views
    vr = np.asarray(cd.per_view_rms, float)
    if vr.size != V:
        vr = np.full(V, np.nan)
    finite = vr[np.isfinite(vr)]
    top = float(finite.max()) if finite.size else 1.0
    ymax = 1.3 * top if top > 0 else 1.0  # room for the legend above the bars
    ticks = _ticks(ymax)
    fr = _Frame(width, height, V, max(ymax, float(ticks[-1])))
    out = [f'<svg xmlns="http://www.w3.org/2000/svg" viewBox="0 0 {width} {height}" '
           f'width="{width}" height="{height}" role="img" aria-label="per-view RMS" {_FONT} '
           'font-size="12"><rect width="100%" height="100%" fill="#fff"/>']
    for v in ticks:
        y = fr.y(v)
        out.append(f'<line x1="{fr.L}" x2="{fr.L + fr.pw}" y1="{y:.1f}" y2="{y:.1f}" '
                   f'stroke="#e3e6ea"/><text x="{fr.L - 6}" y="{y + 4:.1f}" '
                   f'text-anchor="end">{v:g}</text>')
    rej_views = {v for v, _, _ in cd.rejected}
    out += _bars(cd, vr, rej_views, fr)
    # a frame a rig's camera did not see is no view of it: no bar, and no cross either
    dropped = sorted(i for i, why in cd.drop_reasons.items()
                     if 0 <= i < V and why != metrics.NOT_SEEN)
    s = 5
    y0 = fr.y(0.03 * top) if top > 0 else fr.T + fr.ph - 4
    for i in dropped:
        x = fr.x(i)
        out.append(f'<path d="M{x - s:.1f} {y0 - s:.1f}l{2 * s} {2 * s}m0 {-2 * s}l{-2 * s} '
                   f'{2 * s}" stroke="{_REJECTED}" stroke-width="2"><title>view {i} dropped: '
                   f"{_e(cd.drop_reasons[i])}</title></path>")
    legend = _reference_lines(out, finite, top, fr)
    if dropped:
        legend.append(("cross", _REJECTED, f"dropped view ({len(dropped)})"))
    if rej_views:
        legend.append(("box", _WARN, "view with rejected corners"))
    out += _axes(fr, width, height)
    out += _bar_legend(legend, fr)
    out.append("</svg>")
    return "".join(out), width, height


def _bars(cd, vr: np.ndarray, rej_views: set, fr: _Frame) -> list[str]:
    """One bar per view with an RMS, its tooltip the view, its image and the value."""
    V = fr.n
    bw = max(fr.pw / max(V, 1) * (0.8 if V < 200 else 1.0), 0.5)
    out = []
    for i in range(V):
        v = vr[i]
        if not np.isfinite(v):
            continue
        c = _WARN if i in rej_views else _KEPT
        y = fr.y(v)
        src = cd.sources[i] if i < len(cd.sources) else None
        tip = f"view {i}" + (f" ({src})" if src else "") + f": {v:.4f} px"
        out.append(f'<rect x="{fr.x(i) - bw / 2:.2f}" y="{y:.2f}" width="{bw:.2f}" '
                   f'height="{fr.T + fr.ph - y:.2f}" fill="{c}"><title>{_e(tip)}</title></rect>')
    return out


def _reference_lines(out: list, finite: np.ndarray, top: float, fr: _Frame) -> list:
    """The median (dashed) and three times it (dotted, when in range) drawn into ``out``;
    their legend entries."""
    legend: list = []
    if not finite.size:
        return legend
    L, pw = fr.L, fr.pw
    med = float(np.median(finite))
    out.append(f'<line x1="{L}" x2="{L + pw}" y1="{fr.y(med):.1f}" y2="{fr.y(med):.1f}" '
               'stroke="#000" stroke-dasharray="6 4"/>')
    legend.append(("dash", "#000", f"median {med:.3f} px"))
    if 3 * med < 1.15 * top:
        out.append(f'<line x1="{L}" x2="{L + pw}" y1="{fr.y(3 * med):.1f}" '
                   f'y2="{fr.y(3 * med):.1f}" stroke="{_REJECTED}" stroke-dasharray="2 3"/>')
        legend.append(("dot", _REJECTED, "3 x median"))
    return legend


def _axes(fr: _Frame, width: int, height: int) -> list[str]:
    """The axes, the view numbers (every one up to 40 views, else round steps), the labels
    and the title."""
    L, T, pw, ph, V = fr.L, fr.T, fr.pw, fr.ph, fr.n
    out = [f'<path d="M{L} {T}V{T + ph}H{L + pw}" fill="none" stroke="#000"/>']
    if V <= 40:
        xt = list(range(V))
    else:
        step = int(_ticks(V, 8)[1]) or 1
        xt = list(range(0, V, step))
    for i in xt:
        out.append(f'<line x1="{fr.x(i):.1f}" x2="{fr.x(i):.1f}" y1="{T + ph}" '
                   f'y2="{T + ph + 4}" stroke="#000"/><text x="{fr.x(i):.1f}" '
                   f'y="{T + ph + 17}" text-anchor="middle" '
                   f'font-size="{10 if V > 25 else 11}">{i}</text>')
    out.append(f'<text x="{L + pw / 2:.0f}" y="{height - 10}" text-anchor="middle">view</text>')
    out.append(f'<text transform="translate(16 {T + ph / 2:.0f}) rotate(-90)" '
               'text-anchor="middle">RMS reprojection error (px)</text>')
    out.append(f'<text x="{L + pw / 2:.0f}" y="20" text-anchor="middle" font-size="13">'
               "Per-view RMS over the corners each view kept</text>")
    return out


def _bar_legend(legend: list, fr: _Frame) -> list[str]:
    """The legend, two columns, top right."""
    out = []
    col_w = 200
    for k, (kind, c, label) in enumerate(legend):
        x = fr.L + fr.pw - col_w * (2 - k % 2) + 10
        y = fr.T + 12 + 18 * (k // 2)
        if kind == "box":
            out.append(f'<rect x="{x}" y="{y - 8}" width="18" height="10" fill="{c}"/>')
        elif kind == "cross":
            out.append(f'<path d="M{x + 4} {y - 8}l10 10m0 -10l-10 10" stroke="{c}" '
                       'stroke-width="2"/>')
        else:
            dash = "6 4" if kind == "dash" else "2 3"
            out.append(f'<line x1="{x}" x2="{x + 22}" y1="{y - 3}" y2="{y - 3}" stroke="{c}" '
                       f'stroke-dasharray="{dash}"/>')
        out.append(f'<text x="{x + 28}" y="{y + 1}" font-size="11">{_e(label)}</text>')
    return out


def _density(x: np.ndarray, bins: np.ndarray, n: int | None = None) -> np.ndarray:
    """Histogram of ``x`` as a density over ``n`` samples (default ``x.size``)."""
    c, _ = np.histogram(x, bins)
    return c / (max(n or x.size, 1) * np.diff(bins))


class _Panel:
    """One plot area of an SVG figure: data limits to user units, axes with ticks."""

    def __init__(self, x0, y0, w, h, xlim, ylim, log_y: bool = False):
        self.x0, self.y0, self.w, self.h = x0, y0, w, h
        self.xlim, self.log = xlim, log_y
        self.ylim = tuple(np.log10(ylim)) if log_y else ylim

    def X(self, v):
        a, b = self.xlim
        return self.x0 + (np.asarray(v, float) - a) / (b - a) * self.w

    def Y(self, v):
        v = np.asarray(v, float)
        if self.log:
            v = np.log10(np.maximum(v, 10.0 ** (self.ylim[0] - 1)))
        a, b = self.ylim
        return self.y0 + self.h * (1.0 - (v - a) / (b - a))

    def clip_y(self, y):
        return np.clip(y, self.y0, self.y0 + self.h)

    def stairs(self, dens, bins, color, opacity=0.75) -> str:
        """Filled histogram bars (zero bars left out; on a log axis they have no height)."""
        base = self.y0 + self.h
        xs, ys = self.X(bins), self.clip_y(self.Y(dens))
        d = "".join(f"M{xs[i]:.1f} {base:.1f}V{ys[i]:.1f}H{xs[i + 1]:.1f}V{base:.1f}Z"
                    for i in range(dens.size) if dens[i] > 0)
        return f'<path d="{d}" fill="{color}" fill-opacity="{opacity}"/>' if d else ""

    def line(self, x, y, color="#000", width=1.4) -> str:
        X, Y = self.X(x), self.Y(y)
        ok = (Y >= self.y0 - 0.5) & (Y <= self.y0 + self.h + 0.5)
        d, pen = [], "M"
        for xv, yv, k in zip(X, Y, ok, strict=True):
            if k:
                d.append(f"{pen}{xv:.1f} {yv:.1f}")
                pen = "L"
            else:
                pen = "M"
        return (f'<path d="{"".join(d)}" fill="none" stroke="{color}" '
                f'stroke-width="{width}"/>')

    def axes(self, xticks, yticks, xlabel: str, ylabel: str, title: str) -> str:
        x0, y0, w, h = self.x0, self.y0, self.w, self.h
        out = [f'<path d="M{x0} {y0}V{y0 + h}H{x0 + w}" fill="none" stroke="#000"/>']
        for v in xticks:
            x = float(self.X(v))
            out.append(f'<line x1="{x:.1f}" x2="{x:.1f}" y1="{y0 + h}" y2="{y0 + h + 4}" '
                       f'stroke="#000"/><text x="{x:.1f}" y="{y0 + h + 16}" '
                       f'text-anchor="middle" font-size="11">{v:g}</text>')
        for v in yticks:
            y = float(self.Y(v))
            if self.log:
                e = int(round(np.log10(v)))
                label = f'10<tspan dy="-5" font-size="8">{e}</tspan>'
            else:
                label = f"{v:g}"
            out.append(f'<line x1="{x0 - 4}" x2="{x0}" y1="{y:.1f}" y2="{y:.1f}" '
                       f'stroke="#000"/><text x="{x0 - 6}" y="{y + 4:.1f}" text-anchor="end" '
                       f'font-size="11">{label}</text>')
        out.append(f'<text x="{x0 + w / 2:.0f}" y="{y0 + h + 34}" text-anchor="middle">'
                   f"{_e(xlabel)}</text>")
        if ylabel:
            out.append(f'<text transform="translate({x0 - 44} {y0 + h / 2:.0f}) rotate(-90)" '
                       f'text-anchor="middle">{_e(ylabel)}</text>')
        out.append(f'<text x="{x0 + w / 2:.0f}" y="{y0 - 10}" text-anchor="middle" '
                   f'font-size="13">{_e(title)}</text>')
        return "".join(out)


def _legend(x, y, items) -> str:
    out = []
    for k, (kind, c, label) in enumerate(items):
        yy = y + 17 * k
        if kind == "box":
            out.append(f'<rect x="{x}" y="{yy - 8}" width="18" height="10" fill="{c}" '
                       'fill-opacity="0.75"/>')
        else:
            out.append(f'<line x1="{x}" x2="{x + 18}" y1="{yy - 3}" y2="{yy - 3}" '
                       f'stroke="{c}" stroke-width="1.4"/>')
        out.append(f'<text x="{x + 24}" y="{yy + 1}" font-size="11">{label}</text>')
    return "".join(out)


def residual_histogram(cd, width: int = 814, height: int = 320) -> tuple[str, int, int]:
    """Histogram of the residual coordinates (u and v pooled, kept corners) against the
    Gaussian of the estimated noise (left); the same on a log scale over every residual, the
    rejected corners in red (right): the tails, where outliers and model error live.

    Returns ``(svg, width, height)`` as :func:`per_view_rms`.
    """
    r = cd.r[cd.kept].reshape(-1)
    r = r[np.isfinite(r)]
    sigma = cd.sigma if cd.sigma else metrics.robust_sigma(r)
    if not (sigma and np.isfinite(sigma) and sigma > 0):
        sigma = 1.0
    lim = max(4.5 * sigma, float(np.percentile(np.abs(r), 99.9)) if r.size else 1.0)
    all_r = cd.r[np.all(np.isfinite(cd.r), axis=1)].reshape(-1)
    lim_all = max(lim, float(np.abs(all_r).max()) if all_r.size else lim)
    bins = np.linspace(-lim, lim, 61)
    bins2 = np.linspace(-lim_all, lim_all, 81)
    x = np.linspace(-lim_all, lim_all, 400)
    g = metrics.gaussian_pdf(x, sigma)
    peak = float(metrics.gaussian_pdf(np.array([0.0]), sigma)[0])
    d1 = _density(r, bins)
    top = 1.08 * max(float(d1.max()) if d1.size else 0.0, peak)
    T, B, gap, L, R = 34, 46, 70, 62, 14
    pw = (width - L - R - gap) / 2
    ph = height - T - B
    p1 = _Panel(L, T, pw, ph, (-lim, lim), (0.0, top))
    p2 = _Panel(L + pw + gap, T, pw, ph, (-lim_all, lim_all), (peak * 1e-5, peak * 3), True)
    out = [f'<svg xmlns="http://www.w3.org/2000/svg" viewBox="0 0 {width} {height}" '
           f'width="{width}" height="{height}" role="img" aria-label="residual histogram" '
           f'{_FONT} font-size="12"><rect width="100%" height="100%" fill="#fff"/>']
    out.append(p1.stairs(d1, bins, _KEPT))
    inside = np.abs(x) <= lim
    out.append(p1.line(x[inside], g[inside]))
    out.append(p1.axes(_sym_ticks(lim), _ticks(top, 4)[:-1] if _ticks(top, 4)[-1] > top
                       else _ticks(top, 4), "residual coordinate (px)", "density",
                       "Residuals against the estimated noise"))
    out.append(_legend(L + 10, T + 14, [("box", _KEPT, "residuals (u and v)"),
                                         ("line", "#000", f"N(0, {sigma:.3g}&#178;)")]))
    out.append(p2.stairs(_density(r, bins2), bins2, _KEPT))
    rej = cd.r[~cd.kept & np.all(np.isfinite(cd.r), axis=1)].reshape(-1)
    if rej.size:
        # on the kept corners' density scale, so that each rejected corner is one count
        out.append(p2.stairs(_density(rej, bins2, r.size), bins2, _REJECTED, 0.8))
        out.append(_legend(p2.x0 + pw - 150, T + 14,
                           [("box", _REJECTED, f"rejected ({rej.size // 2} corners)")]))
    out.append(p2.line(x, g))
    e0, e1 = int(np.ceil(np.log10(peak * 1e-5))), int(np.floor(np.log10(peak * 3)))
    out.append(p2.axes(_sym_ticks(lim_all), [10.0**e for e in range(e0, e1 + 1)],
                       "residual coordinate (px)", "", "The same, log scale (tails)"))
    out.append("</svg>")
    return "".join(out), width, height


def _sym_ticks(lim: float) -> list:
    """Ticks symmetric about 0 within ``[-lim, lim]``."""
    t = _ticks(lim, 3)
    t = t[t <= lim * 1.0001]
    return sorted({-float(v) for v in t if v > 0} | {float(v) for v in t})


# matplotlib's "Blues" at 0, 0.5 and 1
_BLUES = np.array([[247, 251, 255], [107, 174, 214], [8, 48, 107]], float)


def _blue(a: float) -> str:
    a = float(np.clip(a, 0.0, 1.0))
    k = 0 if a < 0.5 else 1
    w = (a - 0.5 * k) / 0.5
    c = (1 - w) * _BLUES[k] + w * _BLUES[k + 1]
    return "#" + "".join(f"{int(round(v)):02x}" for v in c)


def observation_graph(obs: np.ndarray, names, width: int = 814) -> tuple[str, int, int]:
    """Corners seen by each camera (row) in each frame (column), shaded by the count (the count
    written in each cell up to 40 frames); white: not seen. Cameras are joined through the
    frames they share.

    Returns ``(svg, width, height)`` as :func:`per_view_rms`.
    """
    obs = np.asarray(obs, int)
    C, F = obs.shape
    L, R, T, B = 80, 120, 34, 46
    row = 34
    height = T + B + row * C
    pw = width - L - R
    cw = pw / max(F, 1)
    top = max(int(obs.max()), 1)
    shared = int(np.sum(np.count_nonzero(obs, axis=0) >= 2))
    out = [f'<svg xmlns="http://www.w3.org/2000/svg" viewBox="0 0 {width} {height}" '
           f'width="{width}" height="{height}" role="img" aria-label="observation graph" '
           f'{_FONT} font-size="12"><rect width="100%" height="100%" fill="#fff"/>']
    for c in range(C):
        y = T + row * c
        out.append(f'<text x="{L - 8}" y="{y + row / 2 + 4:.1f}" text-anchor="end">'
                   f"{_e(names[c])}</text>")
        for f in range(F):
            n = int(obs[c, f])
            if not n:
                continue
            x = L + f * cw
            out.append(f'<rect x="{x:.2f}" y="{y}" width="{cw:.2f}" height="{row}" '
                       f'fill="{_blue(0.15 + 0.85 * n / top)}"><title>{_e(names[c])}, frame '
                       f"{f}: {n} corners</title></rect>")
            if F <= 40:
                fg = "#fff" if n > 0.6 * top else "#000"
                out.append(f'<text x="{x + cw / 2:.1f}" y="{y + row / 2 + 4:.1f}" '
                           f'text-anchor="middle" font-size="10" fill="{fg}">{n}</text>')
    out.append(f'<rect x="{L}" y="{T}" width="{pw}" height="{row * C}" fill="none" '
               'stroke="#000"/>')
    step = 1 if F <= 40 else max(1, int(_ticks(F, 8)[1]))
    for f in range(0, F, step):
        x = L + (f + 0.5) * cw
        out.append(f'<text x="{x:.1f}" y="{T + row * C + 15}" text-anchor="middle" '
                   f'font-size="{10 if F > 25 else 11}">{f}</text>')
    out.append(f'<text x="{L + pw / 2:.0f}" y="{height - 10}" text-anchor="middle">frame'
               "</text>")
    out.append(f'<text x="{L + pw / 2:.0f}" y="20" text-anchor="middle" font-size="13">'
               f"Corners per camera and frame: {shared} of {F} frames seen by 2+ cameras"
               "</text>")
    # the colour scale: five swatches from one corner to the most seen in a view
    x0 = L + pw + 18
    for k, v in enumerate(np.linspace(top, 1, 5)):
        y = T + k * 15
        out.append(f'<rect x="{x0}" y="{y}" width="16" height="14" '
                   f'fill="{_blue(0.15 + 0.85 * v / top)}" stroke="#ccc"/>'
                   f'<text x="{x0 + 22}" y="{y + 11}" font-size="11">{int(round(v))}</text>')
    out.append(f'<text x="{x0}" y="{T + 5 * 15 + 14}" font-size="11">corners</text>')
    out.append("</svg>")
    return "".join(out), width, height
