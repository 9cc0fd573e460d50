"""``fleet.html``: one self-contained page over a batch's results.

What failed and why; the cameras outside the fleet's own spread by more than their own
uncertainty explains (:mod:`camcal.fleet.outliers`); and, for each kind of camera (model and
image size) and each parameter, its distribution over the fleet: every camera's value with its
one-sigma bar, sorted, over the fleet's centre and its spread beyond the cameras' sigmas
(a histogram beyond 300 cameras). Inline SVG (no script, no request: the page opens from a
file, prints, and fits a phone's width); each mark's tooltip names its camera.
"""

from __future__ import annotations

import html as _html
import math
from pathlib import Path

import numpy as np

__all__ = ["write_fleet_page"]

_CSS = """
:root{--fg:#1b1f24;--muted:#5b6470;--line:#d8dde3;--soft:#f4f6f8;--accent:#1f5fa8;
--bad:#b3261e;--badbg:#fdecea}
*{box-sizing:border-box}
body{margin:0;font:15px/1.5 system-ui,-apple-system,"Segoe UI",Roboto,Arial,sans-serif;
color:var(--fg);background:#fff}
main{max-width:1120px;margin:0 auto;padding:12px 18px 48px}
h1{font-size:1.6em;margin:.4em 0 .1em;border-bottom:3px solid var(--accent)}
h2{font-size:1.3em;margin:1.6em 0 .4em;padding-top:.4em;border-top:1px solid var(--line)}
h3{font-size:1.05em;margin:1.1em 0 .3em}
p{margin:.4em 0}
.sub{color:var(--muted)}
nav a{margin-right:.9em;color:var(--accent);text-decoration:none;white-space:nowrap}
.scroll{overflow-x:auto;max-width:100%}
table{border-collapse:collapse;margin:.4em 0;font-size:.9em}
th,td{padding:.22em .6em;border-bottom:1px solid var(--line);text-align:right;
white-space:nowrap}
th{background:var(--soft);font-weight:600}
td.l,th.l{text-align:left}
td.why{white-space:normal;text-align:left;min-width:18em}
.box{border-radius:6px;padding:.5em .8em;margin:.6em 0;background:var(--soft)}
.bad{background:var(--badbg);border-left:4px solid var(--bad)}
.grid{display:grid;grid-template-columns:repeat(auto-fill,minmax(340px,1fr));gap:.4em 1em}
figure{margin:.4em 0 .8em;break-inside:avoid}
figure svg{display:block;max-width:100%;height:auto}
figcaption{color:var(--muted);font-size:.85em}
@media print{nav{display:none}}
"""

_DOT, _FLAG, _BAND = "#1f5fa8", "#d62728", "#dbe6f3"
_FONT = 'font-family="DejaVu Sans,Helvetica,Arial,sans-serif" font-size="11"'
#: More cameras than this: a histogram instead of one mark per camera.
_MARKS = 300


def _e(x) -> str:
    return _html.escape(str(x), quote=True)


def _f(v, digits: int = 6) -> str:
    try:
        v = float(v)
    except (TypeError, ValueError):
        return ""
    return f"{v:.{digits}g}" if math.isfinite(v) else ""


def _table(head: list[str], rows: list[list[str]], left: int = 1, why: int | None = None) -> str:
    th = "".join(f'<th class="l">{h}</th>' if k < left or k == why else f"<th>{h}</th>"
                 for k, h in enumerate(head))
    body = "".join(
        "<tr>" + "".join(f'<td class="why">{v}</td>' if k == why else
                         f'<td class="l">{v}</td>' if k < left else f"<td>{v}</td>"
                         for k, v in enumerate(r)) + "</tr>" for r in rows)
    return (f'<div class="scroll"><table><thead><tr>{th}</tr></thead><tbody>{body}</tbody>'
            "</table></div>")


def _who(row: dict) -> str:
    return row["name"] + (f" / {row['camera']}" if row.get("camera") else "")


def _failures(summary) -> str:
    rows = [r for r in summary.records if r.get("status") != "ok"]
    if not rows:
        return "<p>Every job passed.</p>"
    return _table(["job", "exit status", "reason"],
                  [[_e(r["name"]), _e(r.get("exit_status")), _e(r.get("reason") or "")]
                   for r in rows], why=2)


def _flags(summary) -> str:
    if not summary.flags:
        return ("<p>No camera lies outside its peers' spread by more than its own "
                "uncertainty explains.</p>")
    rows = []
    for f in summary.flags:
        r = summary.rows[f.row]
        rows.append([_e(_who(r)), _e(f.parameter), _f(f.value), _f(f.centre), _f(f.tau, 3),
                     _f(f.sigma, 3), f"{f.z:+.1f}", f"{f.p:.1e}"])
    return _table(["camera", "parameter", "value", "fleet", "fleet spread", "its sigma",
                   "z", "p"], rows, left=2)


def _ticks(lo: float, hi: float, n: int = 5) -> np.ndarray:
    span = hi - lo
    if not (math.isfinite(span) and span > 0):
        return np.array([lo])
    raw = span / n
    e = 10.0 ** math.floor(math.log10(raw))
    step = next(s * e for s in (1, 2, 2.5, 5, 10) if s * e >= raw)
    return np.arange(math.ceil(lo / step) * step, hi + 1e-9 * span, step)


class _Axis:
    """Values ``lo .. hi`` onto ``left .. left + width`` pixels."""

    def __init__(self, values, left: float, width: float):
        v = np.asarray(values, float)
        v = v[np.isfinite(v)]
        lo, hi = (float(v.min()), float(v.max())) if v.size else (0.0, 1.0)
        pad = 0.05 * (hi - lo) if hi > lo else max(abs(lo) * 0.01, 1e-9)
        self.lo, self.hi, self.left, self.width = lo - pad, hi + pad, left, width

    def __call__(self, v) -> float:
        return self.left + (v - self.lo) / (self.hi - self.lo) * self.width

    def svg(self, y: float) -> list[str]:
        out = [f'<line x1="{self.left}" y1="{y}" x2="{self.left + self.width}" y2="{y}" '
               'stroke="#888"/>']
        for t in _ticks(self.lo, self.hi):
            x = self(t)
            out.append(f'<line x1="{x:.1f}" y1="{y}" x2="{x:.1f}" y2="{y + 4}" stroke="#888"/>'
                       f'<text x="{x:.1f}" y="{y + 15}" text-anchor="middle" {_FONT}>'
                       f"{_f(t, 5)}</text>")
        return out


def _marks(name: str, idx: list[int], rows: list, sp, flagged: set) -> str:
    """One camera per line, sorted by value, with its one-sigma bar, over the fleet's band."""
    x = np.array([_num(rows[i].get(name)) for i in idx])
    s = np.array([_num(rows[i].get(f"std_{name}")) for i in idx])
    order = [k for k in np.argsort(x, kind="stable") if np.isfinite(x[k])]
    step = max(2.0, min(12.0, 240.0 / max(1, len(order))))
    W, top = 340, 8
    H = int(top + step * len(order) + 30)
    lo_hi = np.concatenate([x - np.nan_to_num(s), x + np.nan_to_num(s)])
    ax = _Axis(np.append(lo_hi, [sp.centre - 2 * sp.tau, sp.centre + 2 * sp.tau]), 12, W - 24)
    out = [f'<svg xmlns="http://www.w3.org/2000/svg" viewBox="0 0 {W} {H}" width="{W}" '
           f'height="{H}" role="img"><title>{_e(name)} over the fleet</title>']
    if math.isfinite(sp.tau):
        a, b = ax(sp.centre - sp.tau), ax(sp.centre + sp.tau)
        out.append(f'<rect x="{a:.1f}" y="{top}" width="{max(b - a, 1):.1f}" '
                   f'height="{step * len(order):.1f}" fill="{_BAND}"/>')
    if math.isfinite(sp.centre):
        c = ax(sp.centre)
        out.append(f'<line x1="{c:.1f}" y1="{top}" x2="{c:.1f}" y2="{top + step * len(order)}"'
                   ' stroke="#555" stroke-dasharray="3,2"/>')
    for line, k in enumerate(order):
        y = top + step * (line + 0.5)
        colour = _FLAG if idx[k] in flagged else _DOT
        tip = _e(f"{_who(rows[idx[k]])}: {_f(x[k])} +- {_f(s[k], 3)}")
        if np.isfinite(s[k]):
            out.append(f'<line x1="{ax(x[k] - s[k]):.1f}" y1="{y:.1f}" '
                       f'x2="{ax(x[k] + s[k]):.1f}" y2="{y:.1f}" stroke="{colour}"/>')
        out.append(f'<circle cx="{ax(x[k]):.1f}" cy="{y:.1f}" r="{min(3.0, step / 2):.1f}" '
                   f'fill="{colour}"><title>{tip}</title></circle>')
    out += ax.svg(top + step * len(order) + 4)
    out.append("</svg>")
    return "".join(out)


def _histogram(name: str, idx: list[int], rows: list, sp, flagged: set) -> str:
    """Counts of the fleet's values (many cameras), the flagged ones as red ticks."""
    x = np.array([_num(rows[i].get(name)) for i in idx])
    fin = np.isfinite(x)
    W, H, top, base = 340, 150, 8, 120
    ax = _Axis(x[fin], 12, W - 24)
    counts, edges = np.histogram(x[fin], bins=40, range=(ax.lo, ax.hi))
    peak = max(1, int(counts.max()))
    out = [f'<svg xmlns="http://www.w3.org/2000/svg" viewBox="0 0 {W} {H}" width="{W}" '
           f'height="{H}" role="img"><title>{_e(name)} over the fleet</title>']
    for c, a, b in zip(counts, edges[:-1], edges[1:], strict=True):
        if c:
            h = (base - top) * c / peak
            out.append(f'<rect x="{ax(a):.1f}" y="{base - h:.1f}" '
                       f'width="{max(ax(b) - ax(a) - 0.5, 0.5):.1f}" height="{h:.1f}" '
                       f'fill="{_DOT}"><title>{c} camera(s) from {_f(a)} to {_f(b)}</title>'
                       "</rect>")
    for k, i in enumerate(idx):
        if i in flagged and fin[k]:
            out.append(f'<line x1="{ax(x[k]):.1f}" y1="{top}" x2="{ax(x[k]):.1f}" y2="{base}" '
                       f'stroke="{_FLAG}"><title>{_e(_who(rows[i]))}: {_f(x[k])}</title>'
                       "</line>")
    out += ax.svg(base + 2)
    out.append("</svg>")
    return "".join(out)


def _distributions(summary) -> str:
    parts = []
    flagged: dict[str, set] = {}
    for f in summary.flags:
        flagged.setdefault(f.parameter, set()).add(f.row)
    for (model, w, h), (idx, spreads) in summary.groups.items():
        parts.append(f"<h3>{_e(model)}, {_e(w)}x{_e(h)}: {len(idx)} cameras</h3>"
                     '<div class="grid">')
        draw = _marks if len(idx) <= _MARKS else _histogram
        for name, sp in spreads.items():
            svg = draw(name, idx, summary.rows, sp, flagged.get(name, set()))
            cap = (f"{_e(name)}: fleet {_f(sp.centre)}, spread {_f(sp.tau, 3)} beyond the "
                   f"cameras' sigmas")
            parts.append(f'<figure class="plot">{svg}<figcaption>{cap}</figcaption></figure>')
        parts.append("</div>")
    small = sorted({(r["model"], r["width"], r["height"]) for r in summary.rows
                    if r.get("model")} - set(summary.groups))
    if small:
        parts.append('<p class="sub">Too few cameras to compare (fewer than 5 of a kind): '
                     + ", ".join(f"{_e(m)} {_e(w)}x{_e(h)}" for m, w, h in small) + ".</p>")
    return "".join(parts) or "<p>No camera was calibrated.</p>"


def _num(v) -> float:
    try:
        return float(v)
    except (TypeError, ValueError):
        return math.nan


def render(summary) -> str:
    """The page's HTML."""
    n_ok, n_bad = len(summary.ok), len(summary.failed)
    cams = sum(1 for r in summary.rows if r.get("model"))
    body = [
        f"<h1>camcal fleet: {len(summary.records)} jobs</h1>",
        f'<p class="sub">{n_ok} passed, {n_bad} failed; {cams} camera(s) calibrated; '
        f"{len(summary.flags)} parameter value(s) outside the fleet's spread.</p>",
        '<nav><a href="#failed">Failed jobs</a><a href="#outside">Outside the fleet</a>'
        '<a href="#distributions">Distributions</a></nav>',
        '<h2 id="failed">Failed jobs</h2>',
        f'<div class="{"box bad" if n_bad else "box"}">{_failures(summary)}</div>',
        '<h2 id="outside">Cameras outside the fleet\'s spread</h2>',
        "<p>Each camera's parameter against its peers (the same model and image size): the "
        "fleet's centre and spread are estimated robustly, the spread as what is left beyond "
        "the cameras' own sigmas, and a camera is listed where its deviation is more than "
        "that spread and its own sigma explain at the level chance reaches once in twenty "
        "fleets. A lens glued off-centre shows in cx, cy; a wrong lens in fx, fy and the "
        "distortion - what a camera's own calibration cannot see.</p>",
        _flags(summary),
        '<h2 id="distributions">Distributions over the fleet</h2>',
        "<p>Each camera's value (dot) and one sigma (bar), sorted; the dashed line is the "
        "fleet's centre, the band its spread beyond the cameras' sigmas; red: outside.</p>",
        _distributions(summary),
    ]
    return ("<!DOCTYPE html>\n<html lang=\"en\"><head><meta charset=\"utf-8\">"
            "<meta name=\"viewport\" content=\"width=device-width, initial-scale=1\">"
            f"<title>camcal fleet</title><style>{_CSS}</style></head>\n<body><main>\n"
            + "\n".join(body) + "\n</main></body></html>\n")


def write_fleet_page(path: Path, summary) -> Path:
    """Write :func:`render` of ``summary`` to ``path`` (atomically)."""
    from camcal.io.atomic import atomic_write_text

    return atomic_write_text(path, render(summary))
