"""The report's numbers are the result's: every parameter, classical and view-robust sigma, RMS,
noise estimate, per-view RMS and (rigs) extrinsic sigma and baseline shown on the page, read
back from the HTML, equals the result's to the printed precision; one camera and a rig; from
the live result and from the files ``camcal calibrate`` writes (``--json``, the rig file). A
planted bug (the classical sigma shown in the view-robust column) makes the check fail."""

from __future__ import annotations

import json
import warnings
from html.parser import HTMLParser

import numpy as np
import pytest
from test_report import SPEC, make_rig, make_scene
from test_report_rig import _by_frame, _numbered

import camcal
import camcal.report.data as report_data
from camcal.cli import main
from camcal.cli.rig import match_frames
from camcal.detection import load_corners, save_corners
from camcal.report import write_report


class _Tables(HTMLParser):
    """Every table of a page (its attributes, header cells and rows of cell texts) and the
    summary's ``key: value`` items."""

    def __init__(self):
        super().__init__()
        self.tables: list[dict] = []
        self.items: dict[str, str] = {}
        self._cell: list[str] | None = None
        self._row: list[str] | None = None
        self._kv: list | None = None
        self._in_kv = 0

    def handle_starttag(self, tag, attrs):
        a = dict(attrs)
        if tag == "table":
            self.tables.append({"attrs": a, "head": [], "rows": []})
        elif tag == "tr" and self.tables:
            self._row = []
        elif tag in ("td", "th") and self._row is not None:
            self._cell = []
        elif tag == "div" and a.get("class") == "kv":
            self._in_kv = 1
        elif tag == "div" and self._in_kv:
            self._in_kv += 1
            self._kv = [[], []]
        elif tag == "b" and self._kv is not None:
            self._kv.append("key")

    def handle_endtag(self, tag):
        if tag in ("td", "th") and self._cell is not None:
            self._row.append("".join(self._cell).strip())
            self._cell = None
        elif tag == "tr" and self._row is not None:
            t = self.tables[-1]
            if t["head"]:
                t["rows"].append(self._row)
            else:
                t["head"] = self._row
            self._row = None
        elif tag == "b" and self._kv is not None:
            self._kv.pop()
        elif tag == "div" and self._in_kv:
            self._in_kv -= 1
            if self._kv is not None:
                self.items["".join(self._kv[0]).strip()] = "".join(self._kv[1]).strip()
                self._kv = None

    def handle_data(self, data):
        if self._cell is not None:
            self._cell.append(data)
        if self._kv is not None:
            self._kv[0 if self._kv[-1] == "key" else 1].append(data)


def parse_page(text: str) -> _Tables:
    p = _Tables()
    p.feed(text)
    return p


def _params(page: _Tables, camera: str) -> dict:
    """Parameter name -> its row of the camera's table, by column header."""
    t = next(t for t in page.tables if t["attrs"].get("class") == "params"
             and t["attrs"].get("data-camera") == camera)
    return {row[0]: dict(zip(t["head"], row, strict=True)) for row in t["rows"]}


def _per_view_tables(page: _Tables) -> list:
    return [t for t in page.tables if t["head"][:3] == ["view", "image", "RMS px"]]


def _g(v, digits: int) -> str:
    return "-" if v is None or not np.isfinite(v) else f"{float(v):.{digits}g}"


def check_page_numbers(text: str, result) -> None:
    """Assert that every number the page shows of ``result`` is the result's, as printed."""
    rr = getattr(result, "rig_result", result)
    page = parse_page(text)
    names = list(rr.rig.names)
    several = len(names) > 1
    views = _per_view_tables(page)
    assert len(views) == len(names)
    for c, n in enumerate(names):
        cr = rr.camera_results[n]
        rows = _params(page, n)
        assert list(rows) == list(cr.camera.param_names)
        for p, v in zip(cr.camera.param_names, cr.camera.params, strict=True):
            row = rows[p]
            assert row["value"] == f"{v:.7g}", (n, p)
            if p in cr.std:
                assert row["+- sigma (classical)"] == _g(cr.std[p], 3), (n, p)
                assert row["+- sigma (view-robust)"] == _g(cr.std_views[p], 3), (n, p)
            else:
                assert row["+- sigma (classical)"] == "fixed" == row["+- sigma (view-robust)"]
        pre = f"{n}: " if several else ""
        assert page.items[pre + "RMS, kept corners"] == f"{cr.rms:.4f} px"
        assert page.items[pre + "noise estimate"] == (
            f"{rr.sigma:.4f} px per coordinate (dof {rr.dof})")
        shown = [row[2] for row in views[c]["rows"]]
        assert shown == [_g(v, 4) for v in cr.per_view_rms], n
    if several:
        _check_rig_table(page, rr)


def _check_rig_table(page: _Tables, rr) -> None:
    names = list(rr.rig.names)
    t = next(t for t in page.tables if t["head"][:2] == ["camera", "model"])
    for row, n in zip(t["rows"], names, strict=True):
        cr = rr.camera_results[n]
        cells = dict(zip(t["head"], row, strict=True))
        assert cells["camera"] == n and cells["RMS"] == f"{cr.rms:.4f} px"
        es = cr.extrinsics_std
        want_r = ", ".join(_g(es[k], 2) for k in ("rx", "ry", "rz")) if es else "-"
        want_t = ", ".join(_g(es[k], 2) for k in ("tx", "ty", "tz")) if es else "-"
        assert cells["+- sigma rotation (deg)"] == want_r and cells["+- sigma translation"] == \
            want_t, n
    b = next(t for t in page.tables if t["head"][:3] == ["from", "to", "baseline (board units)"])
    for a, c, base, _ in b["rows"]:
        assert base == _g(rr.rig.baseline(a, c), 6)


def _differs_at_print(result) -> bool:
    """The check has power: some view-robust sigma differs from the classical one as printed."""
    rr = getattr(result, "rig_result", result)
    return any(_g(cr.std[p], 3) != _g(cr.std_views[p], 3)
               for cr in rr.camera_results.values() for p in cr.std)


@pytest.fixture(scope="module")
def scene():
    return make_scene()


@pytest.fixture(scope="module")
def rig():
    return make_rig()


def test_single_camera_page_numbers_are_the_results(scene, tmp_path):
    res, dets, _ = scene
    text = write_report(res, tmp_path / "r.html", corners=dets).read_text()
    assert _differs_at_print(res)
    check_page_numbers(text, res)


def test_rig_page_numbers_are_the_results(rig, tmp_path):
    result, corners = rig
    text = write_report(result, tmp_path / "r.html", corners=corners).read_text()
    assert _differs_at_print(result)
    check_page_numbers(text, result)


def test_classical_sigma_in_the_view_robust_column_is_caught(scene, rig, tmp_path,
                                                              monkeypatch):
    """The planted bug: the report shows the classical sigma where the view-robust one
    belongs. The page check above must fail on it, for one camera and for a rig."""
    real = report_data._fill_uncertainty

    def planted(cd, cr, rr):
        real(cd, cr, rr)
        cd.std_views = dict(cd.std)

    monkeypatch.setattr(report_data, "_fill_uncertainty", planted)
    res, dets, _ = scene
    text = write_report(res, tmp_path / "a.html", corners=dets).read_text()
    with pytest.raises(AssertionError):
        check_page_numbers(text, res)
    result, corners = rig
    text = write_report(result, tmp_path / "b.html", corners=corners).read_text()
    with pytest.raises(AssertionError):
        check_page_numbers(text, result)


def _comparable(text: str) -> dict:
    """The page's numbers: every table and summary item but the time it was written."""
    page = parse_page(text)
    return {"items": {k: v for k, v in page.items.items() if k != "report written"},
            "tables": [(t["head"], t["rows"]) for t in page.tables]}


def test_report_from_calibrate_json_shows_the_live_results_numbers(scene, tmp_path, capsys):
    """`camcal calibrate --json > result.json` then `camcal report result.json`: the page's
    numbers are those of the live result (calibrated here on the same corners)."""
    _, dets, _ = scene
    save_corners(dets, tmp_path / "corners.json")
    assert main(["calibrate", "--corners", str(tmp_path / "corners.json"), "--json"]) == 0
    (tmp_path / "result.json").write_text(capsys.readouterr().out)
    assert main(["report", str(tmp_path / "result.json"), "-o", str(tmp_path / "j.html")]) == 0
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        live = camcal.calibrate([d.object_points for d in dets], [d.pixels for d in dets],
                                dets[0].image_size, model="opencv5", fix=("skew",))
    text = (tmp_path / "j.html").read_text()
    check_page_numbers(text, live)
    mem = write_report(live, tmp_path / "m.html", corners=dets).read_text()
    assert _comparable(text) == _comparable(mem)


def test_report_from_rig_json_shows_the_live_results_numbers(rig, tmp_path, capsys):
    _, corners = rig
    dets = _numbered(corners)
    for n in dets:
        save_corners(dets[n], tmp_path / f"{n}.json")
    assert main(["calibrate", "--camera", "left", str(tmp_path / "left.json"), "--camera",
                 "right", str(tmp_path / "right.json"), "--allow-unpaired", "--json"]) == 0
    (tmp_path / "result.json").write_text(capsys.readouterr().out)
    assert main(["report", str(tmp_path / "result.json"), "-o", str(tmp_path / "j.html")]) == 0
    _, views = match_frames({n: load_corners(tmp_path / f"{n}.json") for n in dets},
                            allow_unpaired=True)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        live = camcal.calibrate_rig(views, fix=("skew",))
    text = (tmp_path / "j.html").read_text()
    check_page_numbers(text, live)
    mem = write_report(live, tmp_path / "m.html", corners=views).read_text()
    assert _comparable(text) == _comparable(mem)


def test_rig_file_report_numbers_are_the_results(rig, tmp_path):
    """``camcal report rig.yaml``: the rig file's page shows the result's numbers (the
    view-robust sigma and the per-view RMS too, re-projected through the saved frames)."""
    from camcal.calibration.files import load_result

    result, corners = rig
    dets = _numbered(corners)
    for n in dets:
        save_corners(dets[n], tmp_path / f"{n}.json")
    camcal.save_rig(result, tmp_path / "rig.yaml", views=_by_frame(dets),
                    corners={n: tmp_path / f"{n}.json" for n in dets})
    text = write_report(load_result(tmp_path / "rig.yaml"), tmp_path / "f.html").read_text()
    check_page_numbers(text, result)


def test_camera_file_report_numbers_are_the_results(scene, tmp_path):
    """``camcal report camera.yaml --corners corners.json``: re-projected through the poses
    the file records, the page shows the result's numbers."""
    from camcal.calibration.files import load_result

    res, dets, _ = scene
    camcal.save_camera(res, tmp_path / "camera.yaml", target=SPEC)
    save_corners(dets, tmp_path / "corners.json")
    data = load_result(tmp_path / "camera.yaml", corners=tmp_path / "corners.json")
    text = write_report(data, tmp_path / "f.html").read_text()
    d = json.loads(json.dumps(camcal.io.native.to_mapping(camcal.io.load_camera_file(
        tmp_path / "camera.yaml"))))
    assert len(d["calibration"]["board_poses"]) == len(dets)
    check_page_numbers(text, res)
