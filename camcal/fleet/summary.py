"""The fleet's statistics: ``summary.csv`` (and ``summary.parquet`` where pyarrow is
installed), one row per camera, and ``fleet.html``.

A single-camera job is one row; a rig job one row per camera (``camera`` names it; a rig's
cameras after the first carry their pose relative to it, ``rx ry rz`` in degrees and ``tx ty
tz`` in the target's unit, with their sigmas); a job that failed one row with its reason. The
columns: ``name``, ``camera``, ``status`` (``ok`` or ``failed``), ``reason``, ``exit_status``,
``model``, ``width``, ``height``, ``rms``, ``n_views``, ``coverage``, every parameter of the
fleet's models and its sigma (``fx``, ``std_fx``, ``fy``, ``std_fy``, ...; empty where a camera
has none), ``outside_fleet`` (the parameters :mod:`camcal.fleet.outliers` flags) and
``warnings``. Numbers are written in full (Python's shortest round-trip form), nothing about
time or place: the same results give the same file, byte for byte.
"""

from __future__ import annotations

import csv
import io
from pathlib import Path

from camcal.errors import InputError

__all__ = ["Summary", "rows_of", "write_summary"]

_HEAD = ["name", "camera", "status", "reason", "exit_status", "model", "width", "height", "rms",
         "n_views", "coverage"]
_CORE = ["fx", "fy", "cx", "cy", "skew"]


class Summary:
    """What a batch did: one record per job (in the manifest's order), the summary's rows, the
    fleet's outliers, and the files written.

    Attributes
    ----------
    records : list of dict
        Each job's record (``job.json``; a job lost to the system has ``system: True``).
    rows : list of dict
        One per camera (see the module docstring for the columns).
    flags : list of camcal.fleet.outliers.Flag
        Cameras outside the fleet's spread (``flags[k].row`` indexes ``rows``).
    files : dict
        ``"csv"``, ``"html"`` and, with pyarrow, ``"parquet"`` -> Path.
    """

    def __init__(self, records, rows, columns, flags, groups, files):
        self.records, self.rows, self.columns = records, rows, columns
        self.flags, self.groups, self.files = flags, groups, files

    @property
    def ok(self) -> list[str]:
        """Names of the jobs that passed."""
        return [r["name"] for r in self.records if r.get("status") == "ok"]

    @property
    def failed(self) -> list[str]:
        """Names of the jobs that failed."""
        return [r["name"] for r in self.records if r.get("status") != "ok"]

    @property
    def exit_status(self) -> int:
        """0 when every job passed, 1 otherwise (``camcal batch``'s)."""
        return 1 if self.failed else 0

    def __len__(self) -> int:
        return len(self.records)

    def __repr__(self) -> str:
        return (f"Summary({len(self.records)} jobs: {len(self.ok)} ok, {len(self.failed)} "
                f"failed; {len(self.flags)} outside the fleet's spread)")


def rows_of(records: list[dict]) -> tuple[list[dict], list[str]]:
    """The summary's rows of job records, and its columns in order."""
    rows, params = [], []
    for rec in records:
        cams = rec.get("cameras") or {}
        base = {"name": rec["name"], "status": rec.get("status", "failed"),
                "reason": rec.get("reason") or "", "exit_status": rec.get("exit_status"),
                "warnings": " | ".join(rec.get("warnings") or [])}
        if not cams:
            rows.append({**base, "camera": ""})
            continue
        for cam, c in cams.items():
            row = {**base, "camera": cam if rec.get("kind") == "rig" else "",
                   "model": c["model"], "width": c["image_size"][0],
                   "height": c["image_size"][1], "rms": c["rms"], "n_views": c["n_views"],
                   "coverage": c["coverage"]}
            for p, v in c["params"].items():
                row[p] = v
                if p in c["std"]:
                    row[f"std_{p}"] = c["std"][p]
                if p not in params:
                    params.append(p)
            rows.append(row)
    order = [p for p in _CORE if p in params] + [p for p in params if p not in _CORE]
    columns = _HEAD + [c for p in order for c in (p, f"std_{p}")] + ["outside_fleet",
                                                                      "warnings"]
    return rows, columns


def _cell(v) -> str:
    if v is None:
        return ""
    if isinstance(v, float):
        return repr(v) if v == v else ""
    return str(v)


def write_summary(root: Path, records: list[dict]) -> Summary:
    """Write ``summary.csv``, ``summary.parquet`` (with pyarrow) and ``fleet.html`` under
    ``root`` from the jobs' records (in the jobs' order); atomically, as every camcal file."""
    from camcal.fleet.html import write_fleet_page
    from camcal.fleet.outliers import flag_outliers
    from camcal.io.atomic import atomic_write_text

    rows, columns = rows_of(records)
    flags, groups = flag_outliers(rows)
    for f in flags:
        rows[f.row]["outside_fleet"] = "; ".join(
            x for x in (rows[f.row].get("outside_fleet"), f"{f.parameter} (z {f.z:+.1f})") if x)
    buf = io.StringIO()
    w = csv.writer(buf, lineterminator="\n")
    w.writerow(columns)
    for r in rows:
        w.writerow([_cell(r.get(c)) for c in columns])
    root = Path(root)
    files = {"csv": atomic_write_text(root / "summary.csv", buf.getvalue())}
    parquet = _write_parquet(root / "summary.parquet", rows, columns)
    if parquet is not None:
        files["parquet"] = parquet
    summary = Summary(records, rows, columns, flags, groups, files)
    files["html"] = write_fleet_page(root / "fleet.html", summary)
    return summary


_TEXT = {"name", "camera", "status", "reason", "model", "outside_fleet", "warnings"}
_INT = {"exit_status", "width", "height", "n_views"}


def _write_parquet(path: Path, rows: list[dict], columns: list[str]) -> Path | None:
    """The summary as Parquet, where pyarrow is installed (None otherwise)."""
    try:
        import pyarrow as pa
        import pyarrow.parquet as pq
    except ImportError:
        return None
    from camcal.io.atomic import atomic_write_bytes

    def kind(c):
        return pa.string() if c in _TEXT else pa.int64() if c in _INT else pa.float64()

    data = {c: [r.get(c, "" if c in _TEXT else None) for r in rows] for c in columns}
    table = pa.table({c: pa.array(v, type=kind(c)) for c, v in data.items()})
    sink = pa.BufferOutputStream()
    try:
        pq.write_table(table, sink)
    except (pa.ArrowException, OSError) as exc:
        raise InputError(f"cannot write {path}: {exc}") from None
    return atomic_write_bytes(path, sink.getvalue().to_pybytes())
