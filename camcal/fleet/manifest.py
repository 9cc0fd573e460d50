"""A batch's manifest: one job per camera or rig, in YAML, CSV or JSON Lines.

YAML: a top-level ``jobs:`` list, each job a mapping; a ``defaults:`` mapping gives any key
for every job (a job's own value wins; ``limits`` merge key by key)::

    defaults:
      target: chessboard:9x6:0.025
      model: opencv5
      fix: [k3]
      limits: {max_rms: 0.5, max_std: {fx: 2.0, cx: 2.0}, min_coverage: 0.3}
    jobs:
      - name: cam01
        images: cam01/              # a folder, a glob ('cam01/*.png') or a video
      - name: cam02
        corners: cam02.corners.json
      - name: stereo07
        cameras: {left: stereo07/left*.png, right: stereo07/right*.png}
        model: fisheye

CSV: the same keys as columns (an empty cell: not given), lists separated by ``;`` (``fix``:
``k3;tangential``), a mapping as ``key=value`` pairs separated by ``;`` (``cameras``:
``left=l/*.png;right=r/*.png``, ``max_std``: ``fx=2;cx=2``); the limits as the columns
``max_rms``, ``max_std``, ``min_coverage`` (YAML and JSON Lines may give them so too).
JSON Lines: one JSON object per line with the keys of a YAML job; a first line
``{"defaults": {...}}`` gives the defaults. Relative paths are relative to the manifest's
folder. An unknown key, a missing or repeated name, a malformed value is an error that names
the row (nothing runs); a missing input file is not: that job fails when it runs, the others do
not.
"""

from __future__ import annotations

import csv
import json
import math
import os
from collections.abc import Mapping
from pathlib import Path

from camcal._dataclass import dataclass
from camcal.errors import FormatError, InputError
from camcal.workflow.request import Request

__all__ = ["KEYS", "Job", "Limits", "Manifest", "jobs_from_entries", "read_manifest"]

#: The keys of a job, and what each is.
KEYS: dict[str, str] = {
    "name": "the job's name: its results are written to RESULTS/NAME/",
    "images": "one camera's images: a folder, a glob pattern or a video (or a list of them)",
    "corners": "one camera's corners file (camcal detect's), instead of images",
    "cameras": "a rig: camera name -> its images, video or corners file (the first camera "
               "is the rig frame), instead of images",
    "target": "target spec, e.g. chessboard:9x6:0.025",
    "model": "lens model (default opencv5) or auto; a rig: one for all or camera -> model",
    "fix": "parameters or groups held fixed besides skew (a list)",
    "limits": "max_rms (px), max_std (parameter -> one sigma), min_coverage (0 to 1)",
    "max_rms": "limit: largest RMS reprojection error of a camera, pixels",
    "max_std": "limit: parameter -> largest one sigma",
    "min_coverage": "limit: smallest fraction of the image's cells the corners reach",
    "robust": "robust loss: huber or cauchy",
    "estimate_skew": "estimate the skew too (held at 0 by default)",
    "reject": "reject outliers (default true)",
    "every": "look at every N-th image or frame",
    "max_frames": "look at the first N images or frames",
    "all_frames": "videos: detect every frame and calibrate from every detection, without "
                  "triage or view selection",
    "max_views": "videos: calibrate from at most this many selected views",
    "board_warp": "also fit the board's flex (warp_x, warp_y in the target's unit)",
    "max_blur": "videos: largest motion blur of a kept frame, pixels",
    "min_move": "videos: how far the corners must move for a new frame to be kept, pixels",
    "max_offset": "a rig of videos: pair frames by timestamp, at most this many seconds apart",
    "allow_unpaired": "a rig of images: skip frames not every camera has",
    "report": "write the HTML report (default true; about a second a camera)",
}
_LIMIT_KEYS = ("max_rms", "max_std", "min_coverage")
_TRUE, _FALSE = {"true", "yes", "1", "on"}, {"false", "no", "0", "off", ""}


@dataclass(frozen=True)
class Limits:
    """What a job's result must meet to pass.

    Attributes
    ----------
    max_rms : float or None
        Largest RMS reprojection error of each camera, pixels.
    max_std : tuple of (name, float)
        Largest one sigma of each named parameter (of every camera of the job).
    min_coverage : float or None
        Smallest fraction of the image's cells (20 x 14) that the used corners reach.
    """

    max_rms: float | None = None
    max_std: tuple = ()
    min_coverage: float | None = None

    def to_dict(self) -> dict:
        return {"max_rms": self.max_rms, "max_std": dict(self.max_std),
                "min_coverage": self.min_coverage}


@dataclass(frozen=True)
class Job:
    """One job of a batch: a camera or a rig to calibrate, and the limits its result must meet.

    Attributes
    ----------
    name : str
        Its results go to ``RESULTS/NAME/``.
    request : camcal.workflow.Request
        What ``camcal calibrate`` is asked (paths absolute).
    limits : Limits
    report : bool
        Write the HTML report.
    """

    name: str
    request: Request
    limits: Limits = Limits()
    report: bool = True

    @property
    def kind(self) -> str:
        """``"rig"`` or ``"camera"``."""
        return "rig" if self.request.is_rig else "camera"


@dataclass(frozen=True)
class Manifest:
    """The jobs of a manifest file, in order."""

    path: Path | None
    jobs: tuple


def read_manifest(path) -> Manifest:
    """The jobs of a manifest: YAML (``.yaml``, ``.yml``), CSV (``.csv``) or JSON Lines
    (``.jsonl``, ``.ndjson``); see the module docstring.

    Raises
    ------
    InputError
        A missing file, an unknown extension, a row with an unknown key, a bad value, a
        missing or repeated name (the message names the row).
    FormatError
        A file that is not valid YAML / CSV / JSON.
    """
    p = Path(path)
    if not p.is_file():
        raise InputError(f"manifest {p} does not exist; check the path")
    ext = p.suffix.lower()
    readers = {".yaml": _yaml_entries, ".yml": _yaml_entries, ".csv": _csv_entries,
               ".jsonl": _jsonl_entries, ".ndjson": _jsonl_entries}
    if ext not in readers:
        raise InputError(f"manifest {p}: unknown extension {ext!r}; give a .yaml, .csv or "
                         ".jsonl file")
    defaults, entries = readers[ext](p)
    return Manifest(p, jobs_from_entries(entries, defaults, p.parent.resolve(), str(p)))


def jobs_from_entries(entries, defaults: Mapping | None = None, base: Path | None = None,
                      source: str = "manifest") -> tuple:
    """Jobs from ``(row label, mapping)`` pairs (see :func:`read_manifest`); paths relative to
    ``base`` (default: the working folder)."""
    base = Path.cwd() if base is None else Path(base)
    defaults = dict(defaults or {})
    _check_keys(defaults, f"{source}: defaults")
    if "name" in defaults:
        raise InputError(f"{source}: defaults give a name; each job names itself")
    jobs, seen = [], {}
    for label, entry in entries:
        where = f"{source}: {label}"
        if not isinstance(entry, Mapping):
            raise InputError(f"{where}: a job is a mapping of keys, got "
                             f"{type(entry).__name__}")
        name = _name(entry.get("name"), where)
        where = f"{where} ({name})"
        _check_keys(entry, where)
        if name in seen:
            raise InputError(f"{where}: the name {name!r} is taken by {seen[name]}; give each "
                             "job its own name")
        seen[name] = label
        jobs.append(_job(name, _merged(defaults, entry), base, where))
    if not jobs:
        raise InputError(f"{source} lists no job; give a 'jobs:' list (YAML) or rows")
    return tuple(jobs)


def _check_keys(entry: Mapping, where: str) -> None:
    unknown = [k for k in entry if k not in KEYS]
    if unknown:
        raise InputError(f"{where}: unknown key(s) {', '.join(repr(k) for k in unknown)}; the "
                         f"keys are {', '.join(KEYS)}")


def _merged(defaults: dict, entry: Mapping) -> dict:
    out = {**defaults, **{k: v for k, v in entry.items() if v is not None}}
    if isinstance(defaults.get("limits"), Mapping) and isinstance(entry.get("limits"), Mapping):
        out["limits"] = {**defaults["limits"], **entry["limits"]}
    return out


def _name(value, where: str) -> str:
    if value is None or (isinstance(value, str) and not value.strip()):
        raise InputError(f"{where}: no name; give every job a name (its results folder)")
    name = str(value).strip()
    bad = any(c in name for c in "/\\:*?\"<>|@") or name.startswith(".") or any(
        ord(c) < 32 for c in name)
    if bad:
        raise InputError(f"{where}: the name {name!r} is no folder name; use letters, digits, "
                         "'-', '_' (not starting with '.')")
    return name


def _job(name: str, e: dict, base: Path, where: str) -> Job:
    """One job from its merged entry."""
    given = [k for k in ("images", "corners", "cameras") if e.get(k) not in (None, "", [], {})]
    if len(given) != 1:
        raise InputError(f"{where}: give one of images, corners or cameras"
                         + (f", not {' and '.join(given)}" if given else ""))
    sources: dict = {}
    if "images" in given:
        sources["images"] = tuple(_path(s, base) for s in _list(e["images"], where, "images"))
    elif "corners" in given:
        sources["corners"] = _path(_str(e["corners"], where, "corners"), base)
    else:
        sources["cameras"] = tuple(
            (cam, tuple(_path(s, base) for s in _list(v, where, f"cameras.{cam}")))
            for cam, v in _mapping(e["cameras"], where, "cameras").items())
    target = None if e.get("target") in (None, "") else _str(e["target"], where, "target")
    if target is None and "corners" not in given and not (
            "cameras" in given and all(len(s) == 1 and s[0].endswith(".json")
                                       for _, s in sources["cameras"])):
        raise InputError(f"{where}: give the target (e.g. target: chessboard:9x6:0.025) for "
                         "images and videos")
    try:
        if target is not None:
            from camcal.targets import parse

            parse(target)
        model = _model(e.get("model", "opencv5"), where, sources)
        fix = [] if _bool(e.get("estimate_skew", False), where, "estimate_skew") else ["skew"]
        fix += [f for f in _list(e.get("fix") or [], where, "fix") if f not in fix]
        flags = {k: _bool(e[k], where, k) for k in ("reject", "all_frames", "allow_unpaired",
                                                        "board_warp")
                 if k in e}
        counts = ("every", "max_frames", "max_views")
        numbers = {k: _number(e[k], where, k, integer=k in counts, positive=k in counts)
                   for k in (*counts, "max_blur", "min_move", "max_offset")
                   if k in e}
        robust = None if e.get("robust") in (None, "", "none") else _str(e["robust"], where,
                                                                          "robust")
        request = Request(**sources, target=target, model=model, fix=tuple(fix), robust=robust,
                          **flags, **numbers)
    except InputError as exc:
        raise InputError(f"{where}: {exc}") from None
    return Job(name, request, _limits(e, where), _bool(e.get("report", True), where, "report"))


def _limits(e: dict, where: str) -> Limits:
    flat = {k: e[k] for k in _LIMIT_KEYS if k in e}
    nested = e.get("limits")
    if nested is not None:
        if not isinstance(nested, Mapping):
            raise InputError(f"{where}: limits must be a mapping of {', '.join(_LIMIT_KEYS)}")
        unknown = [k for k in nested if k not in _LIMIT_KEYS]
        if unknown:
            raise InputError(f"{where}: unknown limit(s) {unknown}; the limits are "
                             f"{', '.join(_LIMIT_KEYS)}")
        both = [k for k in flat if k in nested]
        if both:
            raise InputError(f"{where}: {both} given both in limits and as keys; give once")
        flat.update(nested)
    max_rms = flat.get("max_rms")
    cov = flat.get("min_coverage")
    std = _mapping(flat.get("max_std") or {}, where, "max_std")
    out = Limits(
        None if max_rms in (None, "") else _number(max_rms, where, "max_rms", positive=True),
        tuple((k, _number(v, where, f"max_std.{k}", positive=True)) for k, v in std.items()),
        None if cov in (None, "") else _number(cov, where, "min_coverage"))
    if out.min_coverage is not None and out.min_coverage > 1:
        raise InputError(f"{where}: min_coverage is a fraction from 0 to 1, got {cov!r}")
    return out


def _model(value, where: str, sources: dict):
    from camcal import models

    if isinstance(value, str) and "=" in value:
        value = _mapping(value, where, "model")
    if isinstance(value, Mapping):
        if "cameras" not in sources:
            raise InputError("a model per camera is for a rig (cameras)")
        names = [n for n, _ in sources["cameras"]]
        if set(value) != set(names):
            raise InputError(f"model names cameras {sorted(value)}, the rig has {names}")
        return {n: _model(value[n], where, {}) for n in names}
    if not isinstance(value, str) or not value:
        raise InputError(f"model must be a model name, got {value!r}")
    return value if value.lower() == "auto" else models.get(value).name


def _path(p: str, base: Path) -> str:
    p = os.path.expanduser(str(p).strip())
    return p if os.path.isabs(p) else os.path.join(base, p)  # keeps a folder's final '/'



def _str(v, where: str, key: str) -> str:
    if isinstance(v, str | int | float) and not isinstance(v, bool):
        return str(v).strip()
    raise InputError(f"{where}: {key} must be a text, got {v!r}")


def _list(v, where: str, key: str) -> list[str]:
    if isinstance(v, str):
        seps = ";," if key == "fix" else ";"
        parts = [v]
        for s in seps:
            parts = [x for p in parts for x in p.split(s)]
        return [x.strip() for x in parts if x.strip()]
    if isinstance(v, list | tuple):
        return [_str(x, where, key) for x in v]
    raise InputError(f"{where}: {key} must be a text or a list, got {v!r}")


def _mapping(v, where: str, key: str) -> dict:
    if isinstance(v, Mapping):
        return {str(k): x for k, x in v.items()}
    if isinstance(v, str):
        out = {}
        text = v.replace(",", ";") if key == "model" else v  # a model as --model takes it
        for part in text.split(";"):
            if not part.strip():
                continue
            k, sep, x = part.partition("=")
            if not sep or not k.strip():
                raise InputError(f"{where}: {key} {v!r}: give name=value pairs separated by "
                                 "';'")
            out[k.strip()] = x.strip()
        return out
    raise InputError(f"{where}: {key} must be a mapping (or name=value;... in a cell), got "
                     f"{v!r}")


def _bool(v, where: str, key: str) -> bool:
    if isinstance(v, bool):
        return v
    if isinstance(v, str) and v.strip().lower() in _TRUE | _FALSE:
        return v.strip().lower() in _TRUE
    raise InputError(f"{where}: {key} must be true or false, got {v!r}")


def _number(v, where: str, key: str, integer: bool = False, positive: bool = False):
    try:
        if isinstance(v, bool):
            raise ValueError
        x = float(v)
    except (TypeError, ValueError):
        raise InputError(f"{where}: {key} must be a number, got {v!r}") from None
    if not math.isfinite(x) or x < 0 or (positive and x == 0):
        raise InputError(f"{where}: {key} must be a {'positive' if positive else 'non-negative'}"
                         f" number, got {v!r}")
    if integer:
        if x != int(x):
            raise InputError(f"{where}: {key} must be a whole number, got {v!r}")
        return int(x)
    return x


def _yaml_entries(p: Path):
    import yaml

    try:
        doc = yaml.safe_load(p.read_text(encoding="utf-8"))
    except (yaml.YAMLError, UnicodeDecodeError) as exc:
        raise FormatError(f"manifest {p} is not valid YAML: "
                          f"{str(exc).splitlines()[0]}") from None
    if not isinstance(doc, dict) or "jobs" not in doc:
        raise InputError(f"manifest {p}: give a top-level 'jobs:' list (and optionally "
                         "'defaults:')")
    unknown = [k for k in doc if k not in ("jobs", "defaults")]
    if unknown:
        raise InputError(f"manifest {p}: unknown top-level key(s) {unknown}; give 'jobs:' and "
                         "'defaults:'")
    jobs, defaults = doc["jobs"], doc.get("defaults") or {}
    if not isinstance(jobs, list):
        raise InputError(f"manifest {p}: 'jobs:' must be a list of mappings")
    if not isinstance(defaults, dict):
        raise InputError(f"manifest {p}: 'defaults:' must be a mapping")
    return defaults, [(f"jobs[{i}]", j) for i, j in enumerate(jobs)]


def _csv_entries(p: Path):
    try:
        with open(p, newline="", encoding="utf-8-sig") as f:
            rows = list(csv.reader(f))
    except (csv.Error, UnicodeDecodeError) as exc:
        raise FormatError(f"manifest {p} is not valid CSV: {exc}") from None
    rows = [r for r in rows if any(c.strip() for c in r)]
    if not rows:
        raise InputError(f"manifest {p} is empty; give a header row and one row per job")
    head = [h.strip() for h in rows[0]]
    _check_keys(dict.fromkeys(head), f"manifest {p}: the header")
    out = []
    for i, r in enumerate(rows[1:], start=2):
        if len(r) > len(head):
            raise InputError(f"{p}: row {i}: {len(r)} cells for {len(head)} columns")
        out.append((f"row {i}", {h: c.strip() for h, c in zip(head, r, strict=False)
                                 if c.strip()}))
    return {}, out


def _jsonl_entries(p: Path):
    defaults, out = {}, []
    with open(p, encoding="utf-8") as f:
        for i, line in enumerate(f, start=1):
            if not line.strip():
                continue
            try:
                d = json.loads(line)
            except json.JSONDecodeError as exc:
                raise FormatError(f"manifest {p}: line {i} is not valid JSON: {exc}") from None
            if isinstance(d, dict) and set(d) == {"defaults"}:
                if out:
                    raise InputError(f"manifest {p}: line {i}: defaults come before the jobs")
                if not isinstance(d["defaults"], dict):
                    raise InputError(f"manifest {p}: line {i}: defaults must be a mapping")
                defaults = d["defaults"]
                continue
            out.append((f"line {i}", d))
    return defaults, out
