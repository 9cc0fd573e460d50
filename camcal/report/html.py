"""The calibration report: one self-contained HTML page.

Everything is inline: CSS in a ``<style>`` element, figures as PNG data URIs drawn by
:mod:`camcal.report.plots` (matplotlib) or as inline SVG written by :mod:`camcal.report.svg`
(the bar chart and the histogram, which matplotlib is slow to build), thumbnails as inline
SVG over a JPEG data URI (the corners and residuals stay sharp at any zoom), the
machine-readable appendix as a ``data:`` download link. The page loads nothing from the
network and runs no script, so it opens anywhere, offline, and prints as it shows. It is
built with Python's own string formatting and :func:`html.escape`: a dozen fixed sections do
not need a template engine, and camcal keeps its dependency list short.
"""

from __future__ import annotations

import base64
import datetime as _dt
import html as _html
import json
import os
import re
import time
import traceback
from pathlib import Path

import numpy as np

from camcal.report import metrics
from camcal.report.data import CameraData, ReportData, details_from_data, from_result

__all__ = ["write_report", "render", "MAX_THUMBNAILS"]

#: At most this many per-view thumbnails (the worst views first, then dropped ones).
MAX_THUMBNAILS = 36

_CSS = """
:root{--fg:#1b1f24;--muted:#5b6470;--line:#d8dde3;--bg:#fff;--soft:#f4f6f8;--accent:#1f5fa8;
--warn:#8a5a00;--warnbg:#fff5db;--bad:#b3261e;--badbg:#fdecea;--ok:#1e7b34}
*{box-sizing:border-box}
html{-webkit-text-size-adjust:100%}
body{margin:0;font:15px/1.5 system-ui,-apple-system,"Segoe UI",Roboto,"Helvetica Neue",Arial,
sans-serif;color:var(--fg);background:var(--bg)}
main{max-width:1120px;margin:0 auto;padding:12px 18px 48px}
header{border-bottom:3px solid var(--accent);margin-bottom:10px}
h1{font-size:1.6em;margin:.4em 0 .1em}
h2{font-size:1.3em;margin:1.6em 0 .4em;padding-top:.4em;border-top:1px solid var(--line)}
h3{font-size:1.08em;margin:1.2em 0 .3em}
p{margin:.4em 0}
.sub{color:var(--muted);margin:0 0 .6em}
nav{font-size:.92em;margin:.4em 0 1em}
nav a{margin-right:.9em;white-space:nowrap;color:var(--accent);text-decoration:none}
.box{border-radius:6px;padding:.5em .8em;margin:.6em 0}
.notes{background:var(--soft);border-left:4px solid var(--muted)}
.warnings{background:var(--warnbg);border-left:4px solid #e0a100}
.warnings li{color:var(--warn)}
.error{background:var(--badbg);border-left:4px solid var(--bad)}
.box ul{margin:.2em 0;padding-left:1.2em}
.kv{display:grid;grid-template-columns:repeat(auto-fill,minmax(230px,1fr));gap:.3em 1.2em;
margin:.5em 0}
.kv div{border-bottom:1px dotted var(--line);padding:.15em 0}
.kv b{display:block;font-weight:600;font-size:.8em;color:var(--muted);text-transform:uppercase;
letter-spacing:.03em}
.scroll{overflow-x:auto;-webkit-overflow-scrolling:touch;max-width:100%}
table{border-collapse:collapse;margin:.4em 0;font-size:.9em}
th,td{padding:.22em .6em;border-bottom:1px solid var(--line);text-align:right;
white-space:nowrap}
th{background:var(--soft);font-weight:600}
td.l,th.l{text-align:left}
table.guidance td:nth-child(2){white-space:normal;min-width:12em}
table.guidance th{white-space:normal}
tr.dropped td{color:var(--bad)}
tr.fixed td{color:var(--muted)}
code,.mono{font-family:ui-monospace,SFMono-Regular,Menlo,Consolas,monospace;font-size:.88em}
pre{white-space:pre-wrap;word-break:break-all;background:var(--soft);padding:.5em .7em;
border-radius:4px;margin:.3em 0}
figure{margin:.8em 0 1.2em;break-inside:avoid;page-break-inside:avoid}
figure img,figure svg{display:block;max-width:100%;height:auto}
figcaption{color:var(--muted);font-size:.88em;margin-top:.25em}
table.corr td{min-width:3.2em;text-align:center;font-size:.85em}
@media print{table.corr td{-webkit-print-color-adjust:exact;print-color-adjust:exact}}
.thumbs{display:grid;grid-template-columns:repeat(auto-fill,minmax(250px,1fr));gap:12px}
.thumbs figure{margin:0;border:1px solid var(--line);border-radius:4px;padding:4px}
.thumbs figcaption{font-size:.8em;word-break:break-all}
.thumbs .bad{border-color:var(--bad)}
a.download{display:inline-block;padding:.45em .9em;margin:.3em .6em .3em 0;border-radius:5px;
background:var(--accent);color:#fff;text-decoration:none;font-weight:600}
footer{margin-top:2em;color:var(--muted);font-size:.85em;border-top:1px solid var(--line);
padding-top:.6em}
@media (max-width:600px){body{font-size:14px}main{padding:8px 10px 32px}
h1{font-size:1.3em}.thumbs{grid-template-columns:repeat(auto-fill,minmax(150px,1fr))}}
@media print{nav,a.download{display:none}main{max-width:none;padding:0}
h2{break-before:auto;break-after:avoid}figure img{max-width:100%}
body{font-size:11pt}a{color:inherit}}
"""


def _e(x) -> str:
    return _html.escape(str(x), quote=True)


def _b64(data: bytes) -> str:
    return base64.b64encode(data).decode("ascii")


def _fmt(v, digits: int = 7) -> str:
    if v is None:
        return "-"
    try:
        f = float(v)
    except (TypeError, ValueError):
        return _e(v)
    if not np.isfinite(f):
        return "-"
    return f"{f:.{digits}g}"


def _px(v, digits: int = 4) -> str:
    return "-" if v is None or not np.isfinite(v) else f"{float(v):.{digits}f} px"


class _Page:
    """Accumulates the page's parts and the table of contents."""

    def __init__(self):
        self.parts: list[str] = []
        self.toc: list[tuple[str, str]] = []
        self.failures: list[str] = []
        self.n_figures = 0

    def h2(self, anchor: str, title: str) -> None:
        self.toc.append((anchor, title))
        self.parts.append(f'<h2 id="{_e(anchor)}">{_e(title)}</h2>')

    def add(self, s: str) -> None:
        self.parts.append(s)

    def p(self, text: str) -> None:
        self.parts.append(f"<p>{text}</p>")

    def note(self, text: str) -> None:
        self.parts.append(f'<div class="box notes">{text}</div>')

    def _drawn(self, make, alt: str, trace: bool):
        """``make()``, or None after a visible error box in its place: one broken figure must
        not lose the report."""
        try:
            return make()
        except Exception as exc:  # noqa: BLE001
            if os.environ.get("CAMCAL_DEBUG"):
                raise
            msg = f"{alt}: {type(exc).__name__}: {exc}"
            self.failures.append(msg)
            tb = f"<pre>{_e(traceback.format_exc(limit=3))}</pre>" if trace else ""
            self.parts.append(f'<div class="box error">figure could not be drawn - {_e(msg)}'
                              f"{tb}</div>")
            return None

    def figure(self, make, caption: str, alt: str, fid: str) -> None:
        """Draw a figure with ``make()``; a failure becomes a visible error box, never a
        broken page."""
        fig = self._drawn(make, alt, trace=True)
        if fig is None:
            return
        self.n_figures += 1
        self.parts.append(
            f'<figure id="{_e(fid)}" class="plot"><img src="data:image/png;base64,'
            f'{_b64(fig.png)}" width="{fig.width}" height="{fig.height}" alt="{_e(alt)}">'
            f"<figcaption>{caption}</figcaption></figure>")

    def svg_figure(self, make, caption: str, alt: str, fid: str) -> None:
        """An inline SVG figure: ``make()`` returns ``(svg text, width, height)``."""
        drawn = self._drawn(make, alt, trace=False)
        if drawn is None:
            return
        self.n_figures += 1
        self.parts.append(f'<figure id="{_e(fid)}" class="plot">{drawn[0]}'
                          f"<figcaption>{caption}</figcaption></figure>")

    def html(self, title: str) -> str:
        nav = " ".join(f'<a href="#{_e(a)}">{_e(t)}</a>' for a, t in self.toc)
        body = "\n".join(self.parts)
        return (
            "<!DOCTYPE html>\n<html lang=\"en\"><head><meta charset=\"utf-8\">"
            "<meta name=\"viewport\" content=\"width=device-width, initial-scale=1\">"
            "<meta name=\"color-scheme\" content=\"light\">"
            f"<title>{_e(title)}</title><style>{_CSS}</style></head>\n<body><main>\n"
            f"{body.replace('<!--NAV-->', f'<nav>{nav}</nav>', 1)}\n</main></body></html>\n")


def _table(head: list[str], rows: list[list[str]], left: int = 1, cls: list[str] | None = None,
           attrs: str = "") -> str:
    th = "".join(f'<th class="l">{h}</th>' if k < left else f"<th>{h}</th>"
                 for k, h in enumerate(head))
    body = []
    for i, r in enumerate(rows):
        c = f' class="{cls[i]}"' if cls and cls[i] else ""
        tds = "".join(f'<td class="l">{v}</td>' if k < left else f"<td>{v}</td>"
                      for k, v in enumerate(r))
        body.append(f"<tr{c}>{tds}</tr>")
    return (f'<div class="scroll"><table{attrs}><thead><tr>{th}</tr></thead>'
            f"<tbody>{''.join(body)}</tbody></table></div>")


def _name(src) -> str:
    return "-" if not src else Path(str(src)).name


def _unit(data: ReportData) -> str:
    """The target's length unit is the caller's; a spec's square size is usually metres."""
    return "board units"


# --- sections -------------------------------------------------------------------------------
# Every section is drawn per camera; the page asks once whether there are several
# (``data.is_rig``, in :func:`render`): then each camera's part gets its name as a heading or
# prefix (``who``), and the sections of several cameras (rig, baselines, the rig's geometry)
# are added. A single camera is the rig of one and shows none of them.
def _names_of(data: ReportData, several: bool) -> dict:
    """Camera name -> what its part of the page is titled by: its name when the result has
    several cameras, else nothing."""
    return {cd.name: (cd.name if several else "") for cd in data.cameras}


def _camera_items(cd: CameraData, s: dict, who: str) -> list[tuple[str, str]]:
    pre = f"{who}: " if who else ""
    items = []
    if not who:
        items.append(("model", _e(cd.camera.model)))
    size = cd.camera.image_size
    items.append((pre + "image size", f"{size[0]} x {size[1]} px"))
    if cd.n_views:
        items.append((pre + "views used", f"{s['views_used']} of {s['views']}"
                      + (f" ({s['views_dropped']} dropped)" if s["views_dropped"] else "")
                      + (f"; {s['frames_not_seen']} frame(s) not seen"
                         if s["frames_not_seen"] else "")))
    if s["corners"] is not None:
        items.append((pre + "corners kept", f"{s['corners_kept']} of {s['corners']} "
                      f"({s['corners_rejected']} rejected)"))
    items.append((pre + "RMS, kept corners", _px(s["rms_kept"])))
    if s["rms_all"] is not None:
        items.append((pre + "RMS, all corners", _px(s["rms_all"])))
    if cd.rejected_regions:
        items.append((pre + "rejected corners lie", _e(cd.rejected_regions)))
    if cd.sigma is not None:
        items.append((pre + "noise estimate", f"{cd.sigma:.4f} px per coordinate"
                      + (f" (dof {cd.dof})" if cd.dof else "")))
    return items


def _rig_items(data: ReportData) -> list[tuple[str, str]]:
    """The summary's lines about several cameras."""
    return [("cameras", ", ".join(f"{_e(c.name)} ({_e(c.camera.model)})" for c in data.cameras)),
            ("frames", str(len(data.rig_from_board or ())))]


def _summary(page: _Page, data: ReportData, sums: list, who: dict, items: list) -> None:
    """The summary: ``items`` (the rig's, when there are several cameras), each camera's
    counts, RMS and noise, the command, the warnings, dropped views and rejected corners."""
    page.h2("summary", "Summary")
    items = list(items)
    for cd, s in zip(data.cameras, sums, strict=True):
        items += _camera_items(cd, s, who[cd.name])
    items += _rich_items(data)
    if data.status:
        items.append(("optimiser", _e(data.status)))
    if data.target:
        items.append(("target", f"<code>{_e(data.target)}</code>"))
    items.append(("camcal", _e(data.version) + (
        f" (calibrated with {_e(data.result_version)})"
        if data.result_version and data.result_version != data.version else "")))
    items.append(("report written", _dt.datetime.now(_dt.UTC).strftime("%Y-%m-%d %H:%M UTC")))
    page.add('<div class="kv">' + "".join(f"<div><b>{_e(k)}</b>{v}</div>" for k, v in items)
             + "</div>")
    page.add("<h3>Command</h3>")
    page.add(f"<pre>{_e(data.command)}</pre>" if data.command else
             "<p class=\"sub\">not recorded (the report was written from Python or the result "
             "does not say)</p>")
    if data.inputs:
        page.add("<p class=\"sub\">from " + ", ".join(f"<code>{_e(i)}</code>"
                                                      for i in data.inputs) + "</p>")
    page.add("<h3>Warnings</h3>")
    if data.warnings:
        page.add('<div class="box warnings"><ul>' + "".join(
            f"<li>{_e(w)}</li>" for w in data.warnings) + "</ul></div>")
    else:
        page.add('<p class="sub">none: the calibration raised no warning.</p>')
    _dropped_views(page, data.cameras, who)
    _rejected_corners(page, data.cameras, who)


def _rich_items(data: ReportData) -> list:
    """The board's flex (mrcal's ``calobject_warp``: how far the middle of the board stands
    out of the plane of its edges) and a regularised model's share of the cost."""
    out = []
    if data.board_warp is not None:
        unit = _unit(data)

        def one(n, v):
            s, sv = data.board_warp_std.get(n), data.board_warp_std_views.get(n)
            txt = _fmt(v, 4)
            if s is not None:
                txt += f" &plusmn; {_fmt(s, 2)}"
            if sv is not None:
                txt += f" (view-robust &plusmn; {_fmt(sv, 2)})"
            return f"{n} {txt}"

        out.append(("board flex", ", ".join(one(n, v) for n, v in zip(
            ("warp_x", "warp_y"), data.board_warp, strict=True)) + (f" {unit}" if unit else "")))
    if data.regularization_share is not None:
        out.append(("regularisation", f"{100 * data.regularization_share:.2f} % of the cost"))
    return out


def _camera_column(who: dict) -> tuple[list[str], object]:
    """The tables' "camera" column when the page has several cameras: ``(head, cell)``."""
    if any(who.values()):
        return ["camera"], lambda cd: [_e(cd.name)]
    return [], lambda cd: []


def _source_of(cd: CameraData, i: int) -> str:
    return _e(_name(cd.sources[i] if i < len(cd.sources) else None))


def _dropped_views(page: _Page, cams: list, who: dict) -> None:
    head, cell = _camera_column(who)
    rows = [cell(cd) + [str(i), _source_of(cd, i), _e(why)]
            for cd in cams for i, why in sorted(cd.drop_reasons.items())
            if why != metrics.NOT_SEEN]
    if rows:
        page.add("<h3>Dropped views</h3>")
        head = head + ["view", "image", "reason"]
        page.add(_table(head, rows, left=len(head)))


def _rejected_corners(page: _Page, cams: list, who: dict) -> None:
    rej = [(cd, v, c, why) for cd in cams for v, c, why in cd.rejected]
    if not rej:
        return
    head, cell = _camera_column(who)
    page.add(f"<h3>Rejected corners ({len(rej)})</h3>")
    rows = []
    for cd, v, c, why in rej[:50]:
        cid = c
        if cd.has_residuals:
            k = np.flatnonzero((cd.view == v) & (cd.corner == c))
            cid = int(cd.ids[k[0]]) if k.size else c
        rows.append(cell(cd) + [str(v), _source_of(cd, v), str(cid), _e(why)])
    head = head + ["view", "image", "corner id", "reason"]
    page.add(_table(head, rows, left=len(head)))
    if len(rej) > 50:
        page.p(f"... and {len(rej) - 50} more (all of them are in the appendix).")


def _parameters(page: _Page, data: ReportData, who: dict) -> None:
    page.h2("parameters", "Parameters +- one sigma")
    robust = any(cd.std_views is not None for cd in data.cameras)
    page.p("Classical sigma: from the Gauss-Newton covariance, assuming independent pixel noise "
           "of the estimated level. "
           + ("View-robust sigma: the cluster-robust (sandwich) covariance over views, which "
              "stays honest when residuals are correlated within a view; trust it over the "
              "classical one where they differ." if robust else
              "View-robust sigma: not in this result (the file it was read from does not hold "
              "it), so only the classical sigma is shown."))
    profiled = any(cd.profile_interval for cd in data.cameras)
    if profiled:
        page.p("Profile +-2 sigma: the profile-likelihood interval (every other parameter "
               "refined at each trial value). It is value +- 2 sigma where the linearisation "
               "holds; where it is lopsided or unbounded, the classical sigma of that "
               "parameter is not to be trusted (the data leave it free along a curved "
               "valley): quote the interval.")
    for cd in data.cameras:
        if who[cd.name]:
            page.add(f"<h3>{_e(cd.name)} ({_e(cd.camera.model)})</h3>")
        _parameter_table(page, cd, robust, profiled)


def _parameter_table(page: _Page, cd: CameraData, robust: bool, profiled: bool) -> None:
    """One camera's parameters: value, classical sigma, view-robust sigma, profile interval
    (the columns the page has), and the correlation of the free ones."""
    head = ["parameter", "value", "+- sigma (classical)"]
    head += ["+- sigma (view-robust)"] if robust else []
    head += ["profile +-2 sigma"] if profiled else []
    head.append("sigma / |value|")
    rows, cls = [], []
    for n, v in zip(cd.camera.param_names, cd.camera.params, strict=True):
        s = cd.std.get(n)
        fixed = s is None and (n in cd.fixed or bool(cd.std))
        cell = (f'<span data-param="{_e(n)}" data-value="{float(v)!r}">{_fmt(v)}</span>')
        row = [f"<code>{_e(n)}</code>", cell,
               "fixed" if fixed else (_fmt(s, 3) if s is not None else "-")]
        if robust:
            sv = (cd.std_views or {}).get(n)
            row.append("fixed" if fixed else (_fmt(sv, 3) if sv is not None else "-"))
        if profiled:
            lh = (cd.profile_interval or {}).get(n)
            row.append("fixed" if fixed else (_interval(lh) if lh is not None else "-"))
        row.append(f"{s / abs(v):.2%}" if s is not None and v != 0 else "-")
        rows.append(row)
        cls.append("fixed" if fixed else "")
    page.add(_table(head, rows, cls=cls, attrs=f' class="params" data-camera="{_e(cd.name)}"'))
    if not cd.std:
        page.p('<span class="sub">No uncertainties in this result.</span>')
    if cd.covariance is not None and 1 < len(cd.covariance_names) <= 30:
        page.add(f'<figure id="corr-{_e(cd.name)}" class="table">'
                 + _correlation_table(cd) + "<figcaption>Correlation of the free parameters "
                 "(from the classical covariance). Values near +-1 (dark) mean the data "
                 "barely separate the two parameters.</figcaption></figure>")


def _interval(lh) -> str:
    lo, hi = (_fmt(x, 5) if np.isfinite(x) else "unbounded" for x in lh)
    return f"[{lo}, {hi}]"


def _correlation_table(cd: CameraData) -> str:
    """The correlation matrix as a table whose cells are shaded by the value (red positive,
    blue negative): crisp at any zoom and cheaper than a figure."""
    C = cd.covariance
    d = np.sqrt(np.abs(np.diag(C)))
    with np.errstate(invalid="ignore", divide="ignore"):
        R = C / np.outer(d, d)
    names = cd.covariance_names
    head = "".join(f"<th>{_e(n)}</th>" for n in names)
    rows = []
    for i, n in enumerate(names):
        cells = []
        for j in range(len(names)):
            v = R[i, j]
            if not np.isfinite(v):
                cells.append("<td>-</td>")
                continue
            a = min(1.0, abs(float(v)))
            rgb = "179,38,30" if v > 0 else "31,95,168"
            fg = "#fff" if a > 0.6 else "inherit"
            cells.append(f'<td style="background:rgba({rgb},{a:.2f});color:{fg}">{v:.2f}</td>')
        rows.append(f'<tr><th class="l">{_e(n)}</th>{"".join(cells)}</tr>')
    return (f'<div class="scroll"><table class="corr"><thead><tr><th></th>{head}</tr></thead>'
            f"<tbody>{''.join(rows)}</tbody></table></div>")


def _views(page: _Page, cd: CameraData, who: str, max_thumbs: int) -> None:
    from camcal.report import svg

    if not cd.n_views:
        return
    page.add(f'<h3 id="pv-{_e(cd.name)}">Per-view RMS' + (f" - {_e(who)}" if who else "")
             + "</h3>")
    page.svg_figure(lambda: svg.per_view_rms(cd),
                "Bars: each view's RMS over the corners it kept; orange: views with rejected "
                "corners; red crosses: dropped views. One view far above the others usually "
                "means a wrong detection, motion blur or a bent board. Hover a bar for its "
                "view and value.",
                f"per-view RMS {cd.name}", f"views-{cd.name}")
    rows, cls = [], []
    rej_n = {}
    for v, _, _ in cd.rejected:
        rej_n[v] = rej_n.get(v, 0) + 1
    counts = np.bincount(cd.view, minlength=cd.n_views) if cd.has_residuals else None
    for i in range(cd.n_views):
        p = cd.poses[i]
        dist = float(np.linalg.norm(p.t)) if p is not None else None
        tilt = (float(np.degrees(np.arccos(np.clip(abs(p.R[2, 2]), -1, 1))))
                if p is not None else None)
        rows.append([str(i), _e(_name(cd.sources[i] if i < len(cd.sources) else None)),
                     _fmt(cd.per_view_rms[i], 4) if i < cd.per_view_rms.size else "-",
                     "-" if counts is None else str(int(counts[i])), str(rej_n.get(i, 0)),
                     _fmt(dist, 4), _fmt(tilt, 3),
                     _e(cd.drop_reasons.get(i, "used"))])
        cls.append("dropped" if i in cd.drop_reasons else "")
    table = _table(["view", "image", "RMS px", "corners", "rejected", "distance", "tilt deg",
                    "status"], rows, left=2, cls=cls)
    # a long table folds away (print shows it folded); a short one is simply shown
    page.add(table if cd.n_views <= 40 else
             f"<details><summary>Table of the {cd.n_views} views</summary>{table}</details>")
    _thumbnails(page, cd, who, max_thumbs)


def _thumbnail_views(cd: CameraData, max_thumbs: int) -> list[int]:
    have = [i for i in range(cd.n_views) if i < len(cd.images) and cd.images[i] is not None]
    if len(have) <= max_thumbs:
        return have
    vr = np.nan_to_num(np.asarray(cd.per_view_rms, float), nan=np.inf)
    dropped = [i for i in have if i in cd.drop_reasons]
    rest = sorted((i for i in have if i not in cd.drop_reasons), key=lambda i: -vr[i])
    return sorted((dropped + rest)[:max_thumbs])


def _read_image(src):
    if isinstance(src, np.ndarray):
        return src, ""
    from camcal.detection.images import read_gray

    return read_gray(src)


def _thumbnails(page: _Page, cd: CameraData, who: str, max_thumbs: int) -> None:
    from camcal.report import plots

    if not cd.has_residuals:
        return
    pick = _thumbnail_views(cd, max_thumbs)
    n_img = sum(1 for x in cd.images if x is not None)
    if not pick:
        page.note("No thumbnails: the images are not available (the corners file's paths do "
                  "not exist here, or the detections came from arrays). Pass images= to "
                  "write_report, or run the report where the images are.")
        return
    w, h = cd.camera.image_size
    diag = float(np.hypot(w, h))
    starts = np.searchsorted(cd.view, np.arange(cd.n_views + 1))
    norm_all = np.linalg.norm(cd.r[cd.kept], axis=1)
    gain = 0.03 * diag / float(np.percentile(norm_all, 95)) if norm_all.size and \
        np.percentile(norm_all, 95) > 0 else 1.0
    figs = []
    failed = []
    for i in pick:
        img, why = _read_image(cd.images[i])
        if img is None:
            failed.append(f"{_name(cd.sources[i])}: {why}")
            continue
        jpg, _ = plots.thumbnail_jpeg(img)
        s = slice(int(starts[i]), int(starts[i + 1]))
        uv, r, kept = cd.uv[s], cd.r[s], cd.kept[s]
        ih, iw = img.shape[:2]
        cross = 0.006 * diag
        ok = np.all(np.isfinite(uv), axis=1)
        d_c = "".join(f"M{u - cross:.1f} {v:.1f}h{2 * cross:.1f}M{u:.1f} {v - cross:.1f}"
                      f"v{2 * cross:.1f}" for u, v in uv[ok & kept])
        fin = ok & np.all(np.isfinite(r), axis=1)
        seg = gain * r[fin]
        ln = np.linalg.norm(seg, axis=1, keepdims=True)
        seg = np.where(ln > 0.08 * diag, seg * 0.08 * diag / np.maximum(ln, 1e-12), seg)
        d_r = "".join(f"M{u:.1f} {v:.1f}l{du:.1f} {dv:.1f}"
                      for (u, v), (du, dv) in zip(uv[fin], seg, strict=True))
        d_x = "".join(f"M{u - 2 * cross:.1f} {v - 2 * cross:.1f}l{4 * cross:.1f} {4 * cross:.1f}"
                      f"m0 {-4 * cross:.1f}l{-4 * cross:.1f} {4 * cross:.1f}"
                      for u, v in uv[ok & ~kept])
        worst = ""
        nr = np.linalg.norm(r, axis=1)
        if np.isfinite(nr).any():
            top = np.argsort(-np.nan_to_num(nr, nan=-1))[:3]
            worst = "".join(
                f'<circle cx="{uv[j, 0]:.1f}" cy="{uv[j, 1]:.1f}" r="{4 * cross:.1f}"/>'
                for j in top if np.isfinite(nr[j]))
            worst_txt = ", ".join(f"{nr[j]:.2f}" for j in top if np.isfinite(nr[j]))
        else:
            worst_txt = "-"
        lw = 0.0035 * diag
        svg = (f'<svg viewBox="-0.5 -0.5 {iw} {ih}" width="{iw}" height="{ih}" role="img" '
               f'aria-label="view {i}"><image href="data:image/jpeg;base64,{_b64(jpg)}" '
               f'x="-0.5" y="-0.5" width="{iw}" height="{ih}" preserveAspectRatio="none"/>'
               f'<path d="{d_c}" stroke="#00e5ff" stroke-width="{lw:.2f}" fill="none"/>'
               f'<path d="{d_r}" stroke="#ffd400" stroke-width="{1.4 * lw:.2f}" fill="none"/>'
               f'<path d="{d_x}" stroke="#ff2d2d" stroke-width="{1.6 * lw:.2f}" fill="none"/>'
               f'<g stroke="#ff2d2d" stroke-width="{1.4 * lw:.2f}" fill="none">{worst}</g>'
               "</svg>")
        status = cd.drop_reasons.get(i)
        rms_txt = _fmt(cd.per_view_rms[i], 3) if i < cd.per_view_rms.size else "-"
        cap = (f"<b>view {i}</b> {_e(_name(cd.sources[i]))}: "
               + (f"<span style=\"color:#b3261e\">dropped - {_e(status)}</span>" if status
                  else f"RMS {rms_txt} px; worst {worst_txt} px"))
        figs.append(f'<figure class="thumb{" bad" if status else ""}">{svg}'
                    f"<figcaption>{cap}</figcaption></figure>")
    if figs:
        extra = (f" Showing {len(figs)} of {n_img} views with images: the worst by RMS and "
                 "the dropped ones." if len(pick) < n_img else "")
        page.add(f"<h3>Thumbnails{f' - {_e(who)}' if who else ''}</h3>")
        page.p(f"Cyan crosses: detected corners; yellow: residuals magnified {gain:.0f}x "
               "(from the observed corner towards where the calibration projects it, capped "
               "at 8 % of the diagonal); red circles: the three worst corners of each view; red "
               "crosses: rejected corners." + extra)
        page.add('<div class="thumbs">' + "".join(figs) + "</div>")
    if failed:
        page.note("Images that could not be read: " + _e("; ".join(failed[:10])))


def _residuals(page: _Page, cd: CameraData, who: str) -> None:
    from camcal.report import plots, svg

    if who:
        page.add(f'<h3 id="res-{_e(cd.name)}">Residuals - {_e(who)}</h3>')
    page.figure(lambda: plots.residual_field(cd),
                "Every residual (projected minus observed) as an arrow at its corner, all views "
                "together. Random directions are noise; swirls, radial patterns or one region "
                "pointing one way mean the lens model or the board geometry does not fit.",
                f"residual vectors {cd.name}", f"field-{cd.name}")
    page.svg_figure(lambda: svg.residual_histogram(cd),
                "The residual coordinates of the kept corners against the Gaussian of the noise "
                "level the calibration estimated. Heavier tails than the curve (right, log "
                "scale) are outliers or model error.",
                f"residual histogram {cd.name}", f"hist-{cd.name}")
    reg = metrics.regional(cd.uv[cd.kept], cd.r[cd.kept], cd.camera.image_size)
    nz = np.isfinite(reg.bias_z)
    high = int(np.sum(reg.bias_z[nz] > 3))
    page.figure(lambda: plots.regional_map(reg, cd.camera.image_size),
                f"The image in {reg.count.shape[1]} x {reg.count.shape[0]} cells. Left: mean "
                "residual per cell (arrows), coloured by its size in standard errors; values "
                f"above about 3 are bias beyond noise ({high} of {int(nz.sum())} cells here). "
                "Right: the residual spread per cell. Grey: no corners.",
                f"regional residual map {cd.name}", f"regional-{cd.name}")
    cc = cd.camera.params[2:4]
    rad = metrics.radial(cd.uv[cd.kept], cd.r[cd.kept], cc)
    page.figure(lambda: plots.radial_plot(rad),
                "Residuals against the distance from the principal point. A binned mean of the "
                "radial component that drifts away from zero at large radii means the radial "
                "distortion terms are too few (try a richer model).",
                f"residual against radius {cd.name}", f"radial-{cd.name}")


def _coverage(page: _Page, cd: CameraData, who: str) -> None:
    from camcal.report import plots

    if who:
        page.add(f'<h3 id="cov-{_e(cd.name)}">Coverage - {_e(who)}</h3>')
    used = cd.used[cd.view]
    cov = metrics.coverage(cd.uv[used], cd.camera.image_size)
    page.figure(lambda: plots.coverage_map(cov, cd.uv[used], cd.camera.image_size),
                "Where the corners of the used views lie. The lens model is fitted only where "
                "there are corners; in hatched cells (none) it is extrapolated - add views with "
                "the board in those regions, especially the corners of the image.",
                f"coverage {cd.name}", f"coverage-{cd.name}")


def _lens(page: _Page, cd: CameraData, who: str, data: ReportData) -> None:
    from camcal.report import plots

    if who:
        page.add(f'<h3 id="lens-{_e(cd.name)}">Lens - {_e(who)}</h3>')
    df = metrics.distortion_field(cd.camera)
    vr = cd.valid_region
    if vr is not None:
        frac = getattr(vr, "fraction", None)
        covers = getattr(vr, "covers_image", None)
        valid_note = ("The dashed line is the valid region of the fitted distortion (where it "
                      "is monotonic and invertible)"
                      + (f": {frac:.1%} of the image" if frac is not None else "")
                      + ("; it covers the whole image." if covers else
                         "; beyond it the model folds or cannot be inverted - do not use the "
                         "calibration there." if covers is not None else "."))
    else:
        valid_note = ("This result has no valid region of the distortion"
                      + (f" ({_e(cd.valid_region_error)})" if cd.valid_region_error else "")
                      + "; the red line and hatching show where camcal cannot invert the "
                      "model, if anywhere.")
    page.figure(lambda: plots.distortion_map(df, cd.camera.image_size, cd.valid_region),
                "How many pixels the lens moves each image point against a pinhole camera "
                f"with the same focal length and principal point (arrows: direction). "
                f"Largest: {np.nanmax(df.magnitude) if np.isfinite(df.magnitude).any() else 0:.1f}"
                f" px; the image corners are {df.max_angle:.1f} degrees off-axis. "
                + valid_note, f"distortion {cd.name}", f"distortion-{cd.name}")
    cf = metrics.correction_field(cd.camera)
    if cf is not None:
        big = float(np.nanmax(cf.magnitude)) if np.isfinite(cf.magnitude).any() else 0.0
        page.figure(lambda: plots.distortion_map(
                        cf, cd.camera.image_size, cd.valid_region,
                        "The model's correction: pixels moved against its own core"),
                    "The generic model's correction: how many pixels its B-spline field moves "
                    "each image point against the model's own core (the stereographic "
                    f"projection of a splined model); largest {big:.2f} px. Where no board "
                    "was, the field is held near zero by the regularisation.",
                    f"correction {cd.name}", f"correction-{cd.name}")
    if cd.projection_uncertainty is None:
        page.note("Projection-uncertainty maps: not shown - this result holds no projection "
                  "model (a camera or rig file does not store one; the JSON of <code>camcal "
                  "calibrate --json</code> does).")
        return
    dist = metrics.working_distance(cd)
    fields = []
    try:
        if dist is not None:
            fields.append(metrics.uncertainty_field(cd.projection_uncertainty,
                                                    cd.camera.image_size, dist))
        fields.append(metrics.uncertainty_field(cd.projection_uncertainty,
                                                cd.camera.image_size, None))
    except Exception as exc:  # noqa: BLE001 - shown on the page, the rest of it still useful
        if os.environ.get("CAMCAL_DEBUG"):
            raise
        page.failures.append(f"projection uncertainty: {exc}")
        page.add(f'<div class="box error">projection uncertainty could not be computed: '
                 f"{_e(type(exc).__name__)}: {_e(exc)}</div>")
        return
    page.figure(lambda: plots.uncertainty_maps(fields, cd.camera.image_size, _unit(data)),
                "One sigma of where a point seen at each pixel would project after a "
                "recalibration with new noise: at the working distance (the median distance of "
                "the boards) and at infinity. Low where the boards were; rising where the "
                "calibration extrapolates."
                + (" A splined model's uncertainty rises and falls with its knot grid (mrcal's "
                   "'uncertainty wiggles'): that pattern is the model, not noise."
                   if cf is not None else ""), f"projection uncertainty {cd.name}",
                f"uncertainty-{cd.name}")


def _frame_outlines(data: ReportData) -> list:
    """Per frame, the board's bounding rectangle in the rig frame ``(4, 3)`` (None for a
    frame not used): from the board points of the first camera that saw it, else a square a
    tenth of the distance wide."""
    outlines = []
    for f, p in enumerate(data.rig_from_board or ()):
        if p is None:
            outlines.append(None)
            continue
        X = next((cd.object_points[f] for cd in data.cameras if cd.object_points is not None
                  and f < len(cd.object_points) and len(cd.object_points[f])), None)
        if X is None:
            s = 0.1 * float(np.linalg.norm(p.t))
            lo, hi = np.zeros(3), np.array([s, s, 0.0])
        else:
            lo, hi = np.min(X, axis=0), np.max(X, axis=0)
        rect = np.array([[lo[0], lo[1], 0], [hi[0], lo[1], 0], [hi[0], hi[1], 0],
                         [lo[0], hi[1], 0]], float)
        outlines.append(rect @ p.R.T + p.t)
    return outlines


def _rig_geometry(page: _Page, data: ReportData) -> None:
    """The cameras and every board pose in the rig frame (several cameras)."""
    from camcal.report import plots

    page.h2("geometry", "Geometry")
    ref = data.cameras[0]
    outlines = _frame_outlines(data)
    cams = [(n, data.rig.cam_from_rig[n], data.rig.camera(n)) for n in data.rig.names]
    if not any(o is not None for o in outlines):
        page.note("Board poses: not shown - the rig result has no frame poses.")
        outlines = [None]
    page.figure(lambda: plots.board_poses(outlines, cams, _unit(data),
                                          f"Rig and board poses, frame of {ref.name}"),
                "The cameras (red frusta) and every board pose in the rig frame (camera "
                f"{_e(ref.name)}'s): check the layout against the real rig and that the "
                "boards filled the space the rig will work in.", "rig geometry",
                "geometry-rig")


def _camera_geometry(page: _Page, data: ReportData) -> None:
    """Every used view's board in the camera frame (one camera)."""
    from camcal.report import plots

    cd = data.cameras[0]
    if not cd.n_views:
        return
    page.h2("geometry", "Geometry")
    if not cd.used.any():
        page.note("Board poses: not shown - the result has no per-view poses.")
        return
    outlines = metrics.board_outlines(cd)
    page.figure(lambda: plots.board_poses(outlines, [("", _identity(), cd.camera)],
                                          _unit(data)),
                "Every used view's board in the camera frame (the camera is the red frustum, "
                "looking along z). Good calibrations have boards at several distances, tilted "
                "in different directions, filling the field of view.", "board poses",
                "geometry-boards")


def _identity():
    from camcal.geometry.pose import Pose

    return Pose.identity()


def _rig(page: _Page, data: ReportData, max_lines: int = 12) -> None:
    from camcal.report import svg

    rig = data.rig
    page.h2("rig", "Rig")
    names = list(rig.names)
    rows = []
    for cd in data.cameras:
        p = rig.cam_from_rig[cd.name]
        ang = float(np.degrees(np.linalg.norm(p.rvec)))
        centre = p.inverse().t  # the optical centre in the rig frame
        es = cd.extrinsic_std
        rows.append([_e(cd.name), _e(cd.camera.model),
                     f"{cd.camera.image_size[0]} x {cd.camera.image_size[1]}",
                     _px(cd.rms), int(cd.used.sum()), _fmt(ang, 4),
                     ", ".join(_fmt(x, 5) for x in centre),
                     ", ".join(_fmt(es.get(k), 2) for k in ("rx", "ry", "rz")) if es else "-",
                     ", ".join(_fmt(es.get(k), 2) for k in ("tx", "ty", "tz")) if es else "-"])
    page.add(_table(["camera", "model", "image", "RMS", "frames", f"rotation from {names[0]} "
                     "(deg)", f"centre in {names[0]}'s frame (x, y, z)",
                     "+- sigma rotation (deg)", "+- sigma translation"], rows, left=2))
    pairs = []
    for a in range(len(names)):
        for b in range(a + 1, len(names)):
            pose = rig.pose(names[a], names[b])
            pairs.append([_e(names[a]), _e(names[b]), _fmt(rig.baseline(names[a], names[b]), 6),
                          _fmt(np.degrees(np.linalg.norm(pose.rvec)), 4)])
    page.add("<h3>Baselines</h3>")
    page.add(_table(["from", "to", "baseline (board units)", "relative rotation (deg)"], pairs,
                    left=2))
    if data.observations is not None and data.observations.size:
        page.svg_figure(lambda: svg.observation_graph(data.observations, names),
                    "Which camera saw the board in which frame (colour: corners). Every camera "
                    "must be joined to the others through shared frames; more shared frames "
                    "give better extrinsics.", "observation graph", "rig-graph")
    else:
        page.note("Observation graph: not shown - the rig result has no per-frame residuals.")
    _rectified(page, data, names)


def _rectified(page: _Page, data: ReportData, names) -> None:
    from camcal.report import plots
    from camcal.stereo import rectify_images, stereo_rectify

    a, b = names[0], names[1]
    ca, cb = data.cameras[0], data.cameras[1]
    frames = [f for f in range(min(len(ca.images), len(cb.images)))
              if ca.images[f] is not None and cb.images[f] is not None]
    if not frames:
        page.note(f"Rectified pair: not shown - no frame has images of both {_e(a)} and "
                  f"{_e(b)} (pass corners with existing image paths, or images=).")
        return
    f = frames[len(frames) // 2]
    try:
        img1, why1 = _read_image(ca.images[f])
        img2, why2 = _read_image(cb.images[f])
        if img1 is None or img2 is None:
            raise ValueError(why1 or why2)
        rect = stereo_rectify(data.rig, a, b, alpha=0.0)
        r1, r2 = rectify_images(rect, img1, img2)
        P2 = np.asarray(rect.P2, float)
        vertical = abs(P2[1, 3]) > abs(P2[0, 3])
    except Exception as exc:  # noqa: BLE001 - the rest of the page stays useful
        if os.environ.get("CAMCAL_DEBUG"):
            raise
        page.note(f"Rectified pair: not drawn - {_e(type(exc).__name__)}: {_e(exc)}")
        return
    page.figure(lambda: plots.rectified_pair(r1, r2, (a, b), vertical=vertical),
                f"Frame {f} of {_e(a)} and {_e(b)} rectified by <code>stereo_rectify</code> "
                f"(alpha 0) with {'vertical' if vertical else 'horizontal'} epipolar lines: "
                "every feature must lie on the same line in both images.", "rectified pair",
                "rig-rectified")


def _appendix(page: _Page, data: ReportData, sums: list) -> None:
    from camcal.io import CameraFile, native

    page.h2("appendix", "Appendix: the numbers")
    details = details_from_data(data)
    details["summary"] = {cd.name: s for cd, s in zip(data.cameras, sums, strict=True)}
    details["warnings"] = list(data.warnings)
    details["camcal_version"] = data.version
    details["command"] = data.command
    text = json.dumps(_clean(details), allow_nan=False, separators=(",", ":"))
    blob = text.encode("utf-8")
    page.p("Everything the figures show, machine-readable: per-view poses "
           "(<code>cam_from_board</code>: rotation vector and translation, X_cam = R X_board + t),"
           " per-corner ids, observed pixels and residuals (projected minus observed, px), "
           "rejected corners with reasons, the covariance of the free parameters and the noise "
           "estimate.")
    links = [f'<a class="download" download="camcal-report-data.json" '
             f'href="data:application/json;base64,{_b64(blob)}">Download data (JSON, '
             f"{len(blob) / 1024:.0f} KiB)</a>"]
    for cd in data.cameras:
        cf = CameraFile(camera=cd.camera, std=cd.std or None, rms=cd.rms,
                        n_views=int(cd.used.sum()) or None, target=data.target)
        y = native.dumps(cf).encode("utf-8")
        fname = f"{cd.name}.yaml"
        links.append(f'<a class="download" download="{_e(fname)}" '
                     f'href="data:application/x-yaml;base64,{_b64(y)}">Camera file '
                     f"{_e(fname)}</a>")
    page.add("<p>" + "".join(links) + "</p>")


def _clean(x):
    """NaN/inf to None and numpy scalars to Python, so the JSON is strict."""
    if isinstance(x, dict):
        return {str(k): _clean(v) for k, v in x.items()}
    if isinstance(x, list | tuple):
        return [_clean(v) for v in x]
    if isinstance(x, np.generic):
        x = x.item()
    if isinstance(x, float) and not np.isfinite(x):
        return None
    return x


# --- the page -------------------------------------------------------------------------------
def _header(data: ReportData, sub: str) -> str:
    return f"<header><h1>{_e(data.title)}</h1><p class=\"sub\">{sub}</p></header><!--NAV-->"


def _rig_subtitle(data: ReportData) -> str:
    return f"rig of {len(data.cameras)} cameras: " + ", ".join(
        f"{_e(c.name)} ({_e(c.camera.model)})" for c in data.cameras)


def _camera_subtitle(cd: CameraData) -> str:
    c = cd.camera
    return (f"{_e(c.model)} camera, {c.image_size[0]} x {c.image_size[1]} px, "
            f"{int(cd.used.sum())} views")


def _notes(page: _Page, data: ReportData, who: dict) -> None:
    """What the page leaves out and why, at the top."""
    missing = [(f"{_e(who[cd.name])}: " if who[cd.name] else "") + _e(cd.missing_why)
               for cd in data.cameras if not cd.has_residuals and cd.missing_why]
    notes = [_e(n) for n in data.notes]
    if missing and not any("no residual" in n for n in data.notes):
        notes.insert(0, "No residual, per-view, thumbnail or coverage sections: "
                     + "; ".join(missing))
    if notes:
        page.add('<div class="box notes"><b>Not in this report</b><ul>'
                 + "".join(f"<li>{n}</li>" for n in notes) + "</ul></div>")


def _camera_sections(page: _Page, data: ReportData, who: dict, max_thumbnails: int) -> None:
    """Views, residuals, coverage and lens: one part per camera in each."""
    cams = data.cameras
    if any(cd.n_views for cd in cams):
        page.h2("views", "Views")
        for cd in cams:
            _views(page, cd, who[cd.name], max_thumbnails)
    if any(cd.has_residuals for cd in cams):
        page.h2("residuals", "Residuals")
        for cd in cams:
            if cd.has_residuals and cd.kept.any():
                _residuals(page, cd, who[cd.name])
        page.h2("coverage", "Coverage")
        for cd in cams:
            if cd.has_residuals:
                _coverage(page, cd, who[cd.name])
    page.h2("lens", "Lens")
    for cd in cams:
        _lens(page, cd, who[cd.name], data)


def render(data: ReportData, max_thumbnails: int = MAX_THUMBNAILS) -> tuple[str, list[str]]:
    """The page's HTML text for ``data``, and the figures that failed (empty when all drew).
    """
    page = _Page()
    several = data.is_rig  # the one place the page asks: the rig's sections or not
    who = _names_of(data, several)
    page.add(_header(data, _rig_subtitle(data) if several else
                     _camera_subtitle(data.cameras[0])))
    _notes(page, data, who)
    sums = [metrics.summary(cd) for cd in data.cameras]  # at the top and in the appendix
    _summary(page, data, sums, who, _rig_items(data) if several else [])
    _parameters(page, data, who)
    _camera_sections(page, data, who, max_thumbnails)
    if several:
        _rig(page, data)
        _rig_geometry(page, data)
    else:
        _camera_geometry(page, data)
    _kept_frames(page, data.selection)
    _guidance(page, data.guidance)
    _appendix(page, data, sums)
    page.add(f"<footer>Written by camcal {_e(data.version)}. One self-contained file: it loads "
             "nothing from the network and runs no script.</footer>")
    return page.html(data.title), page.failures


def _kept_frames(page: _Page, sel: dict | None) -> None:
    """Which frames of a video (or candidate views) the view selection kept, and why."""
    if not sel:
        return
    page.h2("kept", "Kept frames")
    pred = sel.get("predicted_px") or []
    n, total = len(sel.get("indices", [])), sel.get("n_candidates")
    page.p(f"{n} of {total} candidate views were kept, chosen one by one by what each adds to "
           f"the calibration's information ({_e(sel.get('criterion', ''))} criterion: the "
           "worst-case projection uncertainty over the image, AprilCal's MaxERE); "
           f"{_e(sel.get('stopped', ''))}.")
    srcs = list(sel.get("sources", []))
    pred = list(pred) + [None] * (len(srcs) - len(pred))
    rows = [[str(k + 1), f"<code>{_e(src)}</code>", _px(v, 3)]
            for k, (src, v) in enumerate(zip(srcs, pred[:len(srcs)], strict=True))]
    page.add(_table(["order", "frame", "predicted worst-case sigma after it"], rows,
                    left=2, attrs=' class="kept"'))
    left = list((sel.get("left_out") or {}).items())
    if left:
        page.add("<h3>Left out</h3>")
        page.add(_table(["view", "reason"], [[_e(k), _e(v)] for k, v in left[:30]], left=2))


def _guidance(page: _Page, g: dict | None) -> None:
    """Where to hold the board next: the capture guidance's suggestions and their outlines."""
    if not g:
        return
    page.h2("next", g.get("title") or "Where to add views next")
    for line in g.get("lines", []):
        if not re.match(r"\d+\. ", line):  # the suggestions themselves are the table's rows
            page.p(_e(line))
    png = g.get("png")
    if png:
        page.add(f'<figure id="guidance" class="plot"><img src="data:image/png;base64,'
                 f'{_b64(png)}" alt="suggested board outlines"><figcaption>The views so far in '
                 "grey and the suggested next board poses numbered in colour, best first."
                 "</figcaption></figure>")
    rows = [[str(k + 1), _e(s.get("description", "")), _px(s.get("predicted_px"), 3),
             f"{s['gain']:.1%}" if s.get("gain") is not None else "-"]
            for k, s in enumerate(g.get("suggestions", []))]
    if rows:
        page.add(_table(["#", "board pose", "predicted worst-case sigma", "gain"], rows,
                        left=2, attrs=' class="guidance"'))


def write_report(result, path, *, corners=None, images=None, command: str | None = None,
                 title: str | None = None, max_thumbnails: int = MAX_THUMBNAILS,
                 selection=None, guidance=None) -> Path:
    """Write the calibration report: one self-contained HTML page.

    Parameters
    ----------
    result : CalibrationResult, RigResult or ReportData
        A calibration result (read by duck typing: sections whose data the result lacks are
        left out, and the page says so), or records from
        :func:`camcal.calibration.files.load_result`.
    path : path
        The ``.html`` file to write (atomically: a failed write leaves nothing).
    corners : list of Detection or path of a corners file, optional
        The detections the calibration was made from (for a rig, a dict camera name -> list
        per frame). They give the observed pixels (needed for every residual figure), the
        target points and the image paths for the thumbnails.
    images : list of paths or arrays, optional
        One per view, for the thumbnails (default: the detections' ``source`` paths that
        exist; for a rig a dict by camera name).
    command : str, optional
        The command line that produced the calibration, shown in the summary.
    title : str, optional
    max_thumbnails : int
        Per camera; above it the worst views (and the dropped ones) are shown.
    selection : ViewSelection or dict, optional
        The view selection the calibration was made from (``camcal.select_views``; its
        ``to_dict()``): the "kept frames" section.
    guidance : Guidance or dict, optional
        ``camcal.guide(...)`` (or its ``section()`` with a ``"png"`` entry): the "where to add
        views next" section.

    Returns
    -------
    Path
        The file written.

    Raises
    ------
    InputError
        The path cannot be written (folder missing or read-only), or corners that do not
        match the result.
    """
    from camcal.io.atomic import atomic_write_text

    t0 = time.perf_counter()
    path = Path(path)
    _check_writable(path)
    data = result if isinstance(result, ReportData) else from_result(
        result, corners=corners, images=images, command=command)
    if title:
        data.title = title
    if selection is not None:
        data.selection = selection if isinstance(selection, dict) else selection.to_dict()
    if guidance is not None:
        data.guidance = guidance if isinstance(guidance, dict) else dict(
            guidance.section(), png=guidance.png())
    text, _ = render(data, max_thumbnails)
    atomic_write_text(path, text)
    write_report.last_seconds = time.perf_counter() - t0
    return path


write_report.last_seconds = float("nan")


def _check_writable(path: Path) -> None:
    """Fail before drawing anything when the page cannot be written."""
    from camcal.errors import InputError

    folder = path.parent if str(path.parent) else Path(".")
    if path.is_dir():
        raise InputError(f"cannot write {path}: it is a folder; give a file name")
    if not folder.is_dir():
        raise InputError(f"cannot write {path}: folder {folder} does not exist; create it first")
    if not os.access(folder, os.W_OK):
        raise InputError(f"cannot write {path}: folder {folder} is not writable; choose "
                         "another path")
