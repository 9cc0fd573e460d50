"""The report in a real browser: Debian's headless Chromium driven by playwright.

The page must load from a ``file://`` URL with no console error and no network request, every
figure must have a non-zero size, the parameter table must show the result's values, it must
fit a phone's width and print. Skips only when ``/usr/bin/chromium`` is absent (install it with
``apt-get install -y chromium chromium-driver``); playwright's own browser download is not used.
"""

from __future__ import annotations

from pathlib import Path

import pytest
from _browser import open_page as _open  # skips the module without Chromium
from test_report import make_rig, make_scene  # noqa: E402

from camcal.report import write_report  # noqa: E402


def _check_page(browser, path: Path, params: dict, shot: Path) -> dict:
    page, errors, requests = _open(browser, path)
    url = path.resolve().as_uri()
    assert errors == []
    # the page itself is the only thing fetched (data: URIs are not requests)
    assert [r for r in requests if not r.startswith("data:")] == [url]
    figs = page.eval_on_selector_all(
        "figure img, figure svg",
        "els => els.map(e => { const r = e.getBoundingClientRect();"
        " return {w: r.width, h: r.height, nat: e.naturalWidth === undefined ? -1 :"
        " e.naturalWidth, done: e.complete === undefined ? true : e.complete}; })")
    assert figs, "no figures"
    for f in figs:
        assert f["w"] > 50 and f["h"] > 30 and f["done"] and f["nat"] != 0, f
    for cam, values in params.items():
        for name, v in values.items():
            text = page.inner_text(f'table[data-camera="{cam}"] span[data-param="{name}"]')
            assert float(text) == pytest.approx(v, rel=1e-6, abs=1e-12), (cam, name)
    assert page.inner_text("h1") == "camcal calibration report"
    page.screenshot(path=str(shot), full_page=True)
    assert shot.stat().st_size > 50_000
    page.close()
    return {"figures": len(figs)}


def _fits_a_phone_and_prints(browser, path: Path, tmp_path: Path) -> None:
    page, errors, _ = _open(browser, path, width=390)
    # nothing wider than the phone: wide tables scroll inside their own box
    assert page.evaluate("document.documentElement.scrollWidth") <= 391
    page.screenshot(path=str(tmp_path / "phone.png"), full_page=True)
    pdf = page.pdf(format="A4")
    assert pdf[:4] == b"%PDF" and pdf.count(b"/Type /Page") >= 3
    assert errors == []
    page.close()


def test_single_camera_page(browser, tmp_path):
    res, dets, _ = make_scene(n_views=10, folder=tmp_path, n_images=4)
    path = write_report(res, tmp_path / "report.html", corners=dets, command="camcal demo")
    params = {"camera": dict(zip(res.camera.param_names, res.camera.params, strict=True))}
    out = _check_page(browser, path, params, tmp_path / "report.png")
    # per-view RMS, 4 thumbnails, 4 residual figures, coverage, lens, geometry
    assert out["figures"] >= 12
    _fits_a_phone_and_prints(browser, path, tmp_path)


def test_fisheye_page(browser, tmp_path):
    res, dets, _ = make_scene("fisheye", n_views=10, bad_view=False, bad_corners=0)
    path = write_report(res, tmp_path / "fisheye.html", corners=dets)
    params = {"camera": dict(zip(res.camera.param_names, res.camera.params, strict=True))}
    out = _check_page(browser, path, params, tmp_path / "fisheye.png")
    assert out["figures"] >= 8


def test_rig_page(browser, tmp_path):
    result, corners = make_rig(tmp_path, images=True)
    path = write_report(result, tmp_path / "rig.html", corners=corners)
    params = {n: dict(zip(c.param_names, c.params, strict=True))
              for n, c in result.cameras.items()}
    out = _check_page(browser, path, params, tmp_path / "rig.png")
    assert out["figures"] >= 14


def test_rig_page_from_the_rig_file(browser, tmp_path):
    """``camcal report rig.yaml``: the page rebuilt from the native rig file and the corners
    files it names (residuals re-projected through the saved frame poses)."""
    import camcal
    from camcal.calibration.files import load_result
    from camcal.detection import save_corners

    result, corners = make_rig(tmp_path, images=True)
    for n, dets in corners.items():
        save_corners([d for d in dets if d is not None], tmp_path / f"{n}.json")
    camcal.save_rig(result, tmp_path / "rig.yaml", views=corners,
                    corners={n: tmp_path / f"{n}.json" for n in corners})
    data = load_result(tmp_path / "rig.yaml")
    assert all(cd.has_residuals for cd in data.cameras) and data.notes == []
    path = write_report(data, tmp_path / "rig_file.html")
    params = {n: dict(zip(c.param_names, c.params, strict=True))
              for n, c in result.cameras.items()}
    out = _check_page(browser, path, params, tmp_path / "rig_file.png")
    assert out["figures"] >= 14
    page, _, _ = _open(browser, path)
    for fid in ("rig-graph", "rig-rectified", "field-left", "field-right", "geometry-rig"):
        box = page.eval_on_selector(f"#{fid} img, #{fid} svg",
                                    "e => e.getBoundingClientRect().width")
        assert box > 300, fid
    page.close()
