"""fleet.html in a real browser: Debian's headless Chromium driven by playwright, as the report's
test does. The page loads from a file:// URL with no console error and no request, every
figure has a size, the failed jobs and the cameras outside the fleet's spread are listed with
the summary's numbers, one mark per camera (a histogram for a large fleet), and it fits a
phone's width and prints. Skips only without /usr/bin/chromium."""

from __future__ import annotations

import numpy as np
import pytest
from _browser import open_page as _open  # skips the module without Chromium
from test_batch import corners_file, truth, write_yaml  # noqa: E402

import camcal  # noqa: E402
from camcal.fleet.summary import write_summary  # noqa: E402


@pytest.fixture(scope="module")
def fleet_page(tmp_path_factory):
    """A batch of 8 synthetic cameras (one with its lens 25 px off-centre) and a failing job."""
    d = tmp_path_factory.mktemp("page")
    jobs = []
    for i in range(8):
        corners_file(d / f"c{i}.json", truth(i, cx_shift=25.0 if i == 5 else 0.0), seed=i)
        jobs.append({"name": f"cam{i}", "corners": f"c{i}.json"})
    jobs.append({"name": "broken", "corners": "nothere.json"})
    summary = camcal.batch(write_yaml(d / "m.yaml", jobs, {"fix": ["k3"], "report": False}),
                           out=d / "res")
    return summary, d / "res" / "fleet.html"


def _figures(page) -> list[dict]:
    return page.eval_on_selector_all(
        "figure svg", "els => els.map(e => { const r = e.getBoundingClientRect();"
        " return {w: r.width, h: r.height, marks: e.querySelectorAll('circle').length,"
        " bars: e.querySelectorAll('rect').length}; })")


def test_the_fleet_page_in_a_browser(browser, fleet_page, tmp_path):
    summary, path = fleet_page
    page, errors, requests = _open(browser, path)
    assert errors == []
    assert requests == [path.resolve().as_uri()]
    figs = _figures(page)
    # one figure per estimated parameter of the fleet's one kind of camera
    assert len(figs) == len(summary.groups[("opencv5", 640, 480)][1]) >= 8
    assert all(f["w"] > 100 and f["h"] > 50 and f["marks"] == 8 for f in figs)
    failed = page.inner_text("#failed + div")
    assert "broken" in failed and "nothere.json" in failed
    flagged = page.eval_on_selector_all(
        "#outside ~ div table tbody tr", "rows => rows.map(r => Array.from(r.cells, c => "
        "c.innerText))")
    flag = next(f for f in summary.flags if f.parameter == "cx")
    assert summary.rows[flag.row]["name"] == "cam5"
    row = next(r for r in flagged if r[0] == "cam5" and r[1] == "cx")
    assert float(row[2]) == pytest.approx(flag.value, rel=1e-5) and row[6] == f"{flag.z:+.1f}"
    # the marked camera is drawn red, with its value in its tooltip
    reds = page.eval_on_selector_all("figure svg circle[fill='#d62728'] title",
                                     "ts => ts.map(t => t.textContent)")
    assert any(t.startswith("cam5: ") for t in reds)
    page.close()
    # a phone's width: nothing wider than the screen but the scrolling tables
    page, errors, _ = _open(browser, path, width=390)
    wide = page.evaluate("document.documentElement.scrollWidth")
    assert errors == [] and wide <= 392, wide
    pdf = page.pdf(path=str(tmp_path / "fleet.pdf"))
    assert pdf[:4] == b"%PDF"
    page.close()


def test_a_large_fleet_is_drawn_as_histograms(browser, tmp_path):
    rng = np.random.default_rng(4)
    records = []
    for i in range(400):
        params = {"fx": 600 + rng.normal(0, 2), "fy": 600 + rng.normal(0, 2),
                  "cx": 319.5 + rng.normal(0, 1.5) + (30 if i == 17 else 0)}
        records.append({"name": f"cam{i:03d}", "kind": "camera", "status": "ok",
                        "reason": "", "exit_status": 0, "warnings": [],
                        "cameras": {"camera": {"model": "opencv5", "image_size": [640, 480],
                                               "params": params, "rms": 0.2, "n_views": 10,
                                               "coverage": 0.6,
                                               "std": {k: 1.0 for k in params}}}})
    summary = write_summary(tmp_path, records)
    assert [summary.rows[f.row]["name"] for f in summary.flags] == ["cam017"]
    page, errors, requests = _open(browser, summary.files["html"])
    assert errors == [] and len(requests) == 1
    figs = _figures(page)
    assert len(figs) == 3 and all(f["marks"] == 0 and f["bars"] >= 5 and f["h"] > 50
                                  for f in figs)
    ticks = page.eval_on_selector_all("figure svg line[stroke='#d62728'] title",
                                      "ts => ts.map(t => t.textContent)")
    assert ticks == [t for t in ticks if t.startswith("cam017: ")] and ticks
    page.close()
