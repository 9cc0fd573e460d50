"""Figures simple enough to write as inline SVG without matplotlib: the per-view RMS bars.

A bar chart is a few hundred rectangles and a handful of labels. matplotlib spends about a
tenth of a second per figure building its axes, ticks and text before it draws anything; the
SVG text here costs milliseconds, stays sharp at any zoom and in print, and each bar carries a
tooltip (``<title>``) with its view and value, without any script.
"""

from __future__ import annotations

import html as _html

import numpy as np

__all__ = ["per_view_rms"]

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
    ymax = max(ymax, float(ticks[-1]))
    L, R, T, B = 70, 14, 34, 50
    pw, ph = width - L - R, height - T - B

    def X(i):
        return L + (i + 0.5) * pw / max(V, 1)

    def Y(v):
        return T + ph * (1.0 - v / ymax)

    out = [f'<svg xmlns="http://www.w3.org/2000/svg" viewBox="0 0 {width} {height}" '
           f'width="{width}" height="{height}" role="img" aria-label="per-view RMS" {_FONT} '
           'font-size="12"><rect width="100%" height="100%" fill="#fff"/>']
    for v in ticks:
        y = Y(v)
        out.append(f'<line x1="{L}" x2="{L + pw}" y1="{y:.1f}" y2="{y:.1f}" stroke="#e3e6ea"/>'
                   f'<text x="{L - 6}" y="{y + 4:.1f}" text-anchor="end">{v:g}</text>')
    rej_views = {v for v, _, _ in cd.rejected}
    bw = max(pw / max(V, 1) * (0.8 if V < 200 else 1.0), 0.5)
    for i in range(V):
        v = vr[i]
        if not np.isfinite(v):
            continue
        c = _WARN if i in rej_views else _KEPT
        y = Y(v)
        src = cd.sources[i] if i < len(cd.sources) else None
        tip = f"view {i}" + (f" ({src})" if src else "") + f": {v:.4f} px"
        out.append(f'<rect x="{X(i) - bw / 2:.2f}" y="{y:.2f}" width="{bw:.2f}" '
                   f'height="{T + ph - y:.2f}" fill="{c}"><title>{_e(tip)}</title></rect>')
    dropped = sorted(i for i in cd.drop_reasons if 0 <= i < V)
    s = 5
    y0 = Y(0.03 * top) if top > 0 else T + ph - 4
    for i in dropped:
        x = X(i)
        out.append(f'<path d="M{x - s:.1f} {y0 - s:.1f}l{2 * s} {2 * s}m0 {-2 * s}l{-2 * s} '
                   f'{2 * s}" stroke="{_REJECTED}" stroke-width="2"><title>view {i} dropped: '
                   f"{_e(cd.drop_reasons[i])}</title></path>")
    legend = []
    if finite.size:
        med = float(np.median(finite))
        out.append(f'<line x1="{L}" x2="{L + pw}" y1="{Y(med):.1f}" y2="{Y(med):.1f}" '
                   'stroke="#000" stroke-dasharray="6 4"/>')
        legend.append(("dash", "#000", f"median {med:.3f} px"))
        if 3 * med < 1.15 * top:
            out.append(f'<line x1="{L}" x2="{L + pw}" y1="{Y(3 * med):.1f}" '
                       f'y2="{Y(3 * med):.1f}" stroke="{_REJECTED}" stroke-dasharray="2 3"/>')
            legend.append(("dot", _REJECTED, "3 x median"))
    if dropped:
        legend.append(("cross", _REJECTED, f"dropped view ({len(dropped)})"))
    if rej_views:
        legend.append(("box", _WARN, "view with rejected corners"))
    # axes, labels, title
    out.append(f'<path d="M{L} {T}V{T + ph}H{L + pw}" fill="none" stroke="#000"/>')
    if V <= 40:
        xt = list(range(V))
    else:
        step = int(_ticks(V, 8)[1]) or 1
        xt = list(range(0, V, step))
    for i in xt:
        out.append(f'<line x1="{X(i):.1f}" x2="{X(i):.1f}" y1="{T + ph}" y2="{T + ph + 4}" '
                   f'stroke="#000"/><text x="{X(i):.1f}" y="{T + ph + 17}" '
                   f'text-anchor="middle" font-size="{10 if V > 25 else 11}">{i}</text>')
    out.append(f'<text x="{L + pw / 2:.0f}" y="{height - 10}" text-anchor="middle">view</text>')
    out.append(f'<text transform="translate(16 {T + ph / 2:.0f}) rotate(-90)" '
               'text-anchor="middle">RMS reprojection error (px)</text>')
    out.append(f'<text x="{L + pw / 2:.0f}" y="20" text-anchor="middle" font-size="13">'
               "Per-view RMS over the corners each view kept</text>")
    # the legend, two columns, top right
    col_w = 200
    for k, (kind, c, label) in enumerate(legend):
        x = L + pw - col_w * (2 - k % 2) + 10
        y = T + 12 + 18 * (k // 2)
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
    out.append("</svg>")
    return "".join(out), width, height
