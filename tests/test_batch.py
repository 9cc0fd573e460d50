"""camcal.batch and camcal batch: manifests (YAML, CSV, JSON Lines, errors that name the row),
failing jobs that never stop the others, results identical to camcal calibrate's, resuming
(skip by hash, content checked when times change, --force), system failures retried,
detection of long videos in chunks (the detections of an unsplit run), progress, the summary.

The jobs are small synthetic cameras (a 7x5 board, 8 views, corners files) with a known truth;
a few render images. Helpers here are shared by the other test_batch_* files."""

from __future__ import annotations

import csv
import json
import os
import time
from concurrent.futures import Future, ThreadPoolExecutor
from pathlib import Path

import cv2
import numpy as np
import pytest
import yaml
from _helpers import run as run_cli

import camcal
from camcal.detection import Detection, save_corners
from camcal.errors import InputError
from camcal.fleet import Job, read_manifest, resume
from camcal.fleet.job import run_job
from camcal.synth import images_to_video, observe, random_poses, render
from camcal.targets import parse

TARGET = "chessboard:7x5:0.03"
SIZE = (640, 480)


def truth(seed: int, cx_shift: float = 0.0, fx: float = 600.0) -> camcal.Camera:
    """A camera of the fleet: nominal values with unit-to-unit spread (seeded)."""
    rng = np.random.default_rng(1000 + seed)
    f = fx + rng.normal(0, 2.0)
    return camcal.Camera("opencv5", K=[[f, 0, 319.5 + rng.normal(0, 1.5) + cx_shift],
                                       [0, f * (1 + rng.normal(0, 1e-3)),
                                        239.5 + rng.normal(0, 1.5)], [0, 0, 1]],
                         dist=[-0.2 + rng.normal(0, 0.005), 0.05, 0, 0, 0], image_size=SIZE)


def corners_file(path: Path, cam: camcal.Camera, seed: int, n_views: int = 8,
                 noise: float = 0.2) -> Path:
    """A corners file of ``n_views`` views of the board through ``cam``."""
    t = parse(TARGET)
    poses = random_poses(cam, t, n_views, seed=seed)
    uv = observe(cam, t, poses, noise_px=noise, seed=seed)
    ids = np.arange(t.object_points.shape[0])
    dets = [Detection(f"view{k:02d}.png", SIZE, ids=ids, pixels=u, object_points=t.object_points,
                      ok=True, target=TARGET) for k, u in enumerate(uv)]
    save_corners(dets, path)
    return path


def images_folder(folder: Path, cam: camcal.Camera, seed: int, n_views: int = 6,
                  target: str = TARGET) -> Path:
    """Rendered views of a board (``target``) through ``cam``, as PNG files."""
    folder.mkdir(parents=True, exist_ok=True)
    t = parse(target)
    for k, pose in enumerate(random_poses(cam, t, n_views, seed=seed, fill=(0.4, 0.7))):
        img = render(cam, t, pose, noise=1.0, seed=seed * 100 + k, supersample=1).image
        cv2.imwrite(str(folder / f"view{k:02d}.png"), img)
    return folder


def write_yaml(path: Path, jobs: list[dict], defaults: dict | None = None) -> Path:
    doc = {"jobs": jobs}
    if defaults:
        doc["defaults"] = defaults
    path.write_text(yaml.safe_dump(doc, sort_keys=False))
    return path


def same_but_date(a: Path, b: Path) -> bool:
    """The two files are the same bytes, but for the line with the time they were written."""
    def strip(p):
        return [ln for ln in Path(p).read_bytes().splitlines() if not ln.startswith(b"date:")]

    return strip(a) == strip(b)


@pytest.fixture(scope="module")
def fleet(tmp_path_factory):
    """Six synthetic cameras as corners files, and a manifest of them."""
    d = tmp_path_factory.mktemp("fleet")
    for i in range(6):
        corners_file(d / f"cam{i}.json", truth(i), seed=i)
    jobs = [{"name": f"cam{i}", "corners": f"cam{i}.json"} for i in range(6)]
    return d, write_yaml(d / "fleet.yaml", jobs, {"fix": ["k3"], "report": False})


@pytest.fixture(scope="module")
def done(fleet, tmp_path_factory):
    """The fleet's batch, run once: (its folder, its summary)."""
    res = tmp_path_factory.mktemp("done") / "res"
    return res, camcal.batch(fleet[1], out=res)


# --- manifests ---------------------------------------------------------------------------------
def test_yaml_csv_and_json_lines_give_the_same_jobs(tmp_path):
    rows = [
        {"name": "a", "images": "imgs/a/", "target": TARGET, "model": "opencv5",
         "fix": "k3;tangential", "max_rms": "0.5", "max_std": "fx=2;cx=1.5",
         "min_coverage": "0.3"},
        {"name": "b", "corners": "b.json", "model": "fisheye"},
        {"name": "r", "cameras": "left=r/left*.png;right=r/right*.png", "target": TARGET,
         "model": "left=opencv5;right=fisheye"},
    ]
    with open(tmp_path / "m.csv", "w", newline="") as f:
        w = csv.DictWriter(f, ["name", "images", "corners", "cameras", "target", "model", "fix",
                               "max_rms", "max_std", "min_coverage"])
        w.writeheader()
        w.writerows(rows)
    (tmp_path / "m.jsonl").write_text("\n".join(json.dumps(r) for r in rows) + "\n")
    nested = [
        {"name": "a", "images": "imgs/a/", "target": TARGET, "fix": ["k3", "tangential"],
         "limits": {"max_rms": 0.5, "max_std": {"fx": 2, "cx": 1.5}, "min_coverage": 0.3}},
        {"name": "b", "corners": "b.json", "model": "fisheye"},
        {"name": "r", "cameras": {"left": "r/left*.png", "right": "r/right*.png"},
         "target": TARGET, "model": {"left": "opencv5", "right": "fisheye"}},
    ]
    write_yaml(tmp_path / "m.yaml", nested)
    got = [read_manifest(tmp_path / f"m.{ext}").jobs for ext in ("yaml", "csv", "jsonl")]
    assert got[0] == got[1] == got[2]
    a, b, r = got[0]
    assert a.request.images == (os.path.join(tmp_path, "imgs/a/"),)  # relative to the manifest
    assert a.request.fix == ("skew", "k3", "tangential")
    assert a.limits.max_rms == 0.5 and dict(a.limits.max_std) == {"fx": 2.0, "cx": 1.5}
    assert b.request.corners == str(tmp_path / "b.json") and b.kind == "camera"
    assert r.kind == "rig" and r.request.model == {"left": "opencv5", "right": "fisheye"}
    assert r.request.cameras[1] == ("right", (str(tmp_path / "r/right*.png"),))


def test_defaults_apply_to_every_job_and_a_job_overrides_them(tmp_path):
    write_yaml(tmp_path / "m.yaml",
               [{"name": "a", "corners": "a.json"},
                {"name": "b", "corners": "b.json", "model": "opencv8",
                 "limits": {"max_rms": 0.3}}],
               {"model": "opencv4", "fix": ["k3"], "robust": "huber",
                "limits": {"max_rms": 1.0, "min_coverage": 0.2}})
    a, b = read_manifest(tmp_path / "m.yaml").jobs
    assert a.request.model == "opencv4" and b.request.model == "opencv8"
    assert a.request.robust == b.request.robust == "huber"
    assert (a.limits.max_rms, a.limits.min_coverage) == (1.0, 0.2)
    assert (b.limits.max_rms, b.limits.min_coverage) == (0.3, 0.2)  # merged key by key


@pytest.mark.parametrize("jobs, words", [
    ([{"name": "a", "corners": "a.json"}, {"name": "b", "corners": "b.json", "modle": "x"}],
     ["jobs[1] (b)", "unknown key", "'modle'"]),
    ([{"corners": "a.json"}], ["jobs[0]", "no name"]),
    ([{"name": "a", "corners": "a.json"}, {"name": "a", "corners": "b.json"}],
     ["jobs[1] (a)", "taken by jobs[0]"]),
    ([{"name": "a", "corners": "a.json", "images": "x/"}], ["jobs[0] (a)", "not images and"]),
    ([{"name": "a", "images": "x/"}], ["jobs[0] (a)", "give the target"]),
    ([{"name": "a", "images": "x/", "target": "chessboard:7x"}], ["jobs[0] (a)", "chessboard"]),
    ([{"name": "a", "corners": "a.json", "model": "opencv7"}], ["jobs[0] (a)", "opencv7"]),
    ([{"name": "a", "corners": "a.json", "every": 0}], ["jobs[0] (a)", "every", "positive"]),
    ([{"name": "a", "corners": "a.json", "limits": {"max_rmss": 1}}],
     ["jobs[0] (a)", "unknown limit"]),
    ([{"name": "a/b", "corners": "a.json"}], ["jobs[0]", "no folder name"]),
    ([{"name": "a", "corners": "a.json", "model": {"left": "opencv5"}}],
     ["jobs[0] (a)", "for a rig"]),
])
def test_manifest_errors_name_the_row(tmp_path, jobs, words):
    write_yaml(tmp_path / "m.yaml", jobs)
    with pytest.raises(InputError) as e:
        read_manifest(tmp_path / "m.yaml")
    assert all(w in str(e.value) for w in words), str(e.value)
    code, so, se = run_cli("batch", tmp_path / "m.yaml", "-o", tmp_path / "res")
    assert code == 2 and len(se.strip().splitlines()) == 1 and words[0] in se
    assert not (tmp_path / "res").exists()  # nothing ran


def test_csv_and_json_lines_errors_name_the_row(tmp_path):
    (tmp_path / "m.csv").write_text("name,corners,modle\na,a.json,x\n")
    with pytest.raises(InputError, match="the header.*'modle'"):
        read_manifest(tmp_path / "m.csv")
    (tmp_path / "m.csv").write_text("name,corners,every\na,a.json,1\nb,b.json,two\n")
    with pytest.raises(InputError, match=r"row 3 \(b\): every must be a number"):
        read_manifest(tmp_path / "m.csv")
    (tmp_path / "m.jsonl").write_text('{"defaults": {"fix": ["k3"]}}\n{"name": "a", '
                                      '"corners": "a.json"}\n{"name": "b", "fx": 1}\n')
    with pytest.raises(InputError, match=r"line 3 \(b\): unknown key"):
        read_manifest(tmp_path / "m.jsonl")
    (tmp_path / "m.jsonl").write_text('{"name": "a", "corners": "a.json"}\n{"name": \n')
    with pytest.raises(camcal.errors.FormatError, match="line 2 is not valid JSON"):
        read_manifest(tmp_path / "m.jsonl")


# --- running ---------------------------------------------------------------------------------
def test_a_batch_writes_whole_results_and_the_summary(done, tmp_path):
    res, summary = done
    assert summary.exit_status == 0 and summary.ok == [f"cam{i}" for i in range(6)]
    for i in range(6):
        folder = res / f"cam{i}"
        rec = json.loads((folder / "job.json").read_text())
        assert rec["status"] == "ok" and rec["exit_status"] == 0
        assert sorted(rec["files"]) == sorted(p.name for p in folder.iterdir())
        assert {"camera.yaml", "corners.json", "result.json"} <= set(rec["files"])
        cam, t = camcal.load_camera(folder / "camera.yaml"), truth(i)
        for n in ("fx", "fy", "cx", "cy", "k1"):  # the truth within 4 sigma
            assert abs(cam[n] - t[n]) < 4 * rec["cameras"]["camera"]["std"][n], (i, n)
    rows = list(csv.DictReader(open(res / "summary.csv")))
    assert [r["name"] for r in rows] == [f"cam{i}" for i in range(6)]
    assert {"status", "reason", "rms", "fx", "std_fx", "k1", "std_k1", "coverage",
            "warnings"} <= set(rows[0])
    assert float(rows[2]["fx"]) == summary.records[2]["cameras"]["camera"]["params"]["fx"]
    assert rows[0]["std_skew"] == "" and rows[0]["k3"] == "0.0"  # fixed: no sigma
    assert (res / "fleet.html").is_file()
    # camcal report reads a job's JSON
    code, so, se = run_cli("report", res / "cam0" / "result.json", "-o",
                           tmp_path / "r.html")
    assert code == 0, se


def test_the_camera_file_is_the_one_camcal_calibrate_writes(fleet, done, tmp_path):
    d, res = fleet[0], done[0]
    for i in (0, 3):
        code, so, se = run_cli("calibrate", "--corners", d / f"cam{i}.json", "--fix", "k3",
                               "-o", tmp_path / f"cam{i}.yaml")
        assert code == 0, se
        assert same_but_date(tmp_path / f"cam{i}.yaml", res / f"cam{i}" / "camera.yaml")


def test_images_a_rig_and_the_command_it_records(tmp_path):
    """A folder of images and a rig from corners files: results identical to camcal
    calibrate's, and the JSON records the command that makes them."""
    images_folder(tmp_path / "imgs", truth(0), seed=3)
    from test_cli_rig import detections
    from test_rig import LEFT, RIGHT, RIGHT_FROM_LEFT, rig_scene

    views, _ = rig_scene({"left": LEFT, "right": RIGHT},
                         {"left": camcal.Pose.identity(), "right": RIGHT_FROM_LEFT},
                         n_frames=10, seed=5)
    for name in ("left", "right"):
        save_corners(detections(views[name], name, list(range(10))), tmp_path / f"{name}.json")
    write_yaml(tmp_path / "m.yaml", [
        {"name": "imgs", "images": "imgs/", "target": TARGET, "report": True},
        {"name": "rig", "cameras": {"left": "left.json", "right": "right.json"},
         "fix": ["k3"], "allow_unpaired": True}])
    summary = camcal.batch(tmp_path / "m.yaml", out=tmp_path / "res")
    assert summary.exit_status == 0, summary.records
    code, so, se = run_cli("calibrate", tmp_path / "imgs" / "*.png", "--target", TARGET,
                           "-o", tmp_path / "imgs.yaml")
    assert code == 0, se
    assert same_but_date(tmp_path / "imgs.yaml", tmp_path / "res" / "imgs" / "camera.yaml")
    assert (tmp_path / "res" / "imgs" / "report.html").is_file()
    out = tmp_path / "cli" / "rig"  # as deep as res/rig: the same relative corners paths
    out.mkdir(parents=True)
    code, so, se = run_cli("calibrate", "--camera", "left", tmp_path / "left.json", "--camera",
                           "right", tmp_path / "right.json", "--fix", "k3",
                           "--allow-unpaired", "-o", out / "rig.yaml")
    assert code == 0, se
    assert same_but_date(out / "rig.yaml", tmp_path / "res" / "rig" / "rig.yaml")
    rows = [r for r in summary.rows if r["name"] == "rig"]
    assert [r["camera"] for r in rows] == ["left", "right"] and "baseline" not in rows[1]
    assert rows[1]["tx"] == pytest.approx(RIGHT_FROM_LEFT.t[0], abs=3 * rows[1]["std_tx"])
    rec = json.loads((tmp_path / "res" / "rig" / "result.json").read_text())
    assert rec["command"].startswith("camcal calibrate --camera left ")
    assert rec["command"].endswith("--fix k3 --allow-unpaired -o rig.yaml --report report.html "
                                   "--json")


def test_failing_jobs_never_stop_the_others(fleet, tmp_path):
    d, _ = fleet
    (tmp_path / "bad.json").write_text('{"format": "camcal-corners", "detections": [')
    big = images_folder(tmp_path / "big", truth(1), seed=4, n_views=4,
                        target="chessboard:9x6:0.03")
    write_yaml(tmp_path / "m.yaml", [
        {"name": "good", "corners": str(d / "cam0.json")},
        {"name": "missing", "images": "nothere/", "target": TARGET},
        {"name": "corrupt", "corners": "bad.json"},
        {"name": "board", "images": str(big) + "/", "target": TARGET},
        {"name": "strict", "corners": str(d / "cam1.json"), "limits": {"max_rms": 0.01}},
        {"name": "sigma", "corners": str(d / "cam2.json"), "max_std": {"fx": 0.001, "k7": 1}},
        {"name": "good2", "corners": str(d / "cam3.json")},
    ], {"report": False})
    code, so, se = run_cli("batch", tmp_path / "m.yaml", "-o", tmp_path / "res")
    assert code == 1, se
    recs = {r["name"]: r for r in (json.loads((tmp_path / "res" / n / "job.json").read_text())
                                   for n in ("good", "missing", "corrupt", "board", "strict",
                                             "sigma", "good2"))}
    assert recs["good"]["status"] == recs["good2"]["status"] == "ok"
    expect = {"missing": (2, "folder"), "corrupt": (2, "bad.json"),
              "board": (2, "no 7x5 chessboard"), "strict": (1, "max_rms 0.01"),
              "sigma": (1, "max_std")}
    for name, (status, word) in expect.items():
        r = recs[name]
        assert r["status"] == "failed" and r["exit_status"] == status, r
        assert word in r["reason"], r["reason"]
        assert name in so and word in so  # the command's summary names it and why
    assert "k7" in recs["sigma"]["reason"] and "sigma of fx" in recs["sigma"]["reason"]
    # the limits' failures keep their results, for a look; bad input writes none
    assert (tmp_path / "res" / "strict" / "camera.yaml").is_file()
    assert sorted(p.name for p in (tmp_path / "res" / "missing").iterdir()) == ["job.json"]
    rows = list(csv.DictReader(open(tmp_path / "res" / "summary.csv")))
    assert {r["name"]: r["status"] for r in rows}["board"] == "failed"
    assert next(r for r in rows if r["name"] == "corrupt")["reason"] == recs["corrupt"]["reason"]
    # all passing: exit 0
    write_yaml(tmp_path / "ok.yaml", [{"name": "good", "corners": str(d / "cam0.json")}])
    code, so, se = run_cli("batch", tmp_path / "ok.yaml", "-o", tmp_path / "res2")
    assert code == 0, se


# --- resuming --------------------------------------------------------------------------------
def test_a_rerun_skips_what_is_done_and_checks_contents(fleet, tmp_path):
    d, manifest = fleet
    res = tmp_path / "res"
    camcal.batch(manifest, out=res)
    first = (res / "summary.csv").read_bytes()
    inode = {n: (res / n / "camera.yaml").stat().st_ino for n in ("cam0", "cam1", "cam2")}
    seen = []
    summary = camcal.batch(manifest, out=res, progress=seen.append, work=_never)
    assert summary.exit_status == 0 and seen[-1].skipped == 6 and seen[-1].done == 6
    assert (res / "summary.csv").read_bytes() == first
    # touched (same content, new time): the job compares the contents and keeps its result
    src = d / "cam1.json"
    os.utime(src, ns=(time.time_ns(), time.time_ns()))
    camcal.batch(manifest, out=res)
    assert (res / "cam1" / "camera.yaml").stat().st_ino == inode["cam1"]
    rec = json.loads((res / "cam1" / "job.json").read_text())
    assert rec["inputs"][0][2] == src.stat().st_mtime_ns  # the record has the new time
    # changed content: that job runs again, the others do not
    text = src.read_text()
    corners_file(src, truth(1), seed=101)
    try:
        camcal.batch(manifest, out=res)
        assert (res / "cam1" / "camera.yaml").stat().st_ino != inode["cam1"]
        assert (res / "cam2" / "camera.yaml").stat().st_ino == inode["cam2"]
    finally:
        src.write_text(text)
    # --force runs everything again
    camcal.batch(manifest, out=res, force=True)
    assert all((res / n / "camera.yaml").stat().st_ino != inode[n] for n in inode)
    assert (res / "summary.csv").read_bytes() == first


def _never(task, attempt=0):
    raise AssertionError(f"{task.job.name} should not run")


# --- system failures, executors ----------------------------------------------------------------
class Flaky(ThreadPoolExecutor):
    """An executor that loses the first ``n`` tasks, as a cluster loses a worker."""

    def __init__(self, n: int):
        super().__init__(max_workers=2)
        self.n, self.lost = n, []

    def submit(self, fn, *args, **kwargs):
        if len(self.lost) < self.n:
            self.lost.append(args[0].job.name if hasattr(args[0], "job") else args[0])
            f = Future()
            f.set_exception(ConnectionError("worker lost"))
            return f
        return super().submit(fn, *args, **kwargs)


def test_lost_tasks_are_retried_and_deterministic_failures_are_not(fleet, tmp_path):
    d, manifest = fleet
    with Flaky(3) as ex:
        summary = camcal.batch(manifest, ex, out=tmp_path / "res", retries=2)
    assert summary.exit_status == 0 and len(ex.lost) == 3
    with Flaky(100) as ex:
        summary = camcal.batch(manifest, ex, out=tmp_path / "res2", retries=1)
    assert summary.exit_status == 1 and all(
        r["system"] and "2 attempt(s): ConnectionError: worker lost" in r["reason"]
        for r in summary.records)
    assert not any((tmp_path / "res2" / f"cam{i}").exists() for i in range(6))  # rerun runs
    # a job's own failure is recorded once, never retried
    calls = []

    def broken(task, attempt=0):
        calls.append(task.job.name)
        return run_job(task, attempt)

    write_yaml(tmp_path / "bad.yaml", [{"name": "bad", "corners": "nothere.json"}])
    summary = camcal.batch(tmp_path / "bad.yaml", out=tmp_path / "res3", work=broken)
    assert calls == ["bad"] and summary.records[0]["exit_status"] == 2


def test_dask_is_optional_and_says_how_to_install_it(fleet, tmp_path, monkeypatch):
    import builtins

    real = builtins.__import__

    def no_dask(name, *a, **k):
        if name.split(".")[0] in ("distributed", "dask"):
            raise ImportError(name)
        return real(name, *a, **k)

    monkeypatch.setattr(builtins, "__import__", no_dask)
    _, manifest = fleet
    for opt in (("--workers", "2"), ("--scheduler", "tcp://127.0.0.1:1")):
        code, so, se = run_cli("batch", manifest, "-o", tmp_path / "res", *opt)
        assert code == 2 and "pip install 'camcal[dask]'" in se, se


def test_progress_names_the_running_and_the_slowest(fleet, tmp_path):
    from camcal.fleet.resume import running_mark, unmark

    _, manifest = fleet
    seen = []

    def slow(task, attempt=0):
        mark = running_mark(Path(task.root), task.job.name)
        time.sleep(0.3 if task.job.name != "cam2" else 0.9)
        unmark(mark)
        return run_job(task, attempt)

    with ThreadPoolExecutor(3) as ex:
        camcal.batch(manifest, ex, out=tmp_path / "res", progress=seen.append, work=slow,
                     interval=0.1)
    busy = [p for p in seen if p.running]
    assert busy and max(p.running for p in busy) >= 2
    assert any(p.slowest[0] == "cam2" and p.slowest[1] > 0.4 for p in busy)
    assert seen[-1].done == 6 and "6/6 done" in seen[-1].line()
    assert not any((tmp_path / "res" / resume.RUNNING).iterdir())


# --- long videos in chunks -------------------------------------------------------------------
@pytest.fixture(scope="module")
def rig_videos(tmp_path_factory):
    """A stereo pair's two lossless videos of 14 moments, and a cut copy of the right one."""
    from _helpers import video_camera as _camera
    from test_cli_video import RIGHT_FROM_LEFT

    d = tmp_path_factory.mktemp("rigvid")
    cam = _camera()
    t = parse("chessboard:9x6:0.03")
    frames = {"left": [], "right": []}
    for k, pose in enumerate(random_poses(cam, t, 14, seed=21, fill=(0.4, 0.6))):
        for name, p in (("left", pose), ("right", RIGHT_FROM_LEFT @ pose)):
            frames[name].append(render(cam, t, p, noise=1.0, seed=10 * k + len(name),
                                       supersample=1).image)
    for name, imgs in frames.items():
        images_to_video(imgs, d / f"{name}.mkv", hold=1, fps=10.0)
    data = (d / "right.mkv").read_bytes()
    (d / "cut.mkv").write_bytes(data[: int(len(data) * 0.6)])
    return d


# two jobs calibrating at once in two threads of one process: the warnings one job catches can
# escape to the other's catcher, or here (the standard library's catcher is process-wide); the
# records hold the result's own warnings, which do not depend on it
@pytest.mark.filterwarnings("ignore::camcal.errors.ModelErrorWarning")
def test_chunks_of_frames_give_the_result_of_an_unsplit_run(rig_videos, tmp_path):
    d = rig_videos
    jobs = [{"name": "rig", "cameras": {"left": "left.mkv", "right": "right.mkv"},
             "target": "chessboard:9x6:0.03", "fix": ["k3"], "all_frames": True},
            {"name": "one", "images": "left.mkv", "target": "chessboard:9x6:0.03",
             "all_frames": True},
            {"name": "cut", "cameras": {"left": "left.mkv", "right": "cut.mkv"},
             "target": "chessboard:9x6:0.03", "all_frames": True},
            {"name": "triaged", "cameras": {"left": "left.mkv", "right": "right.mkv"},
             "target": "chessboard:9x6:0.03", "fix": ["k3"]}]
    write_yaml(d / "m.yaml", jobs, {"report": False})
    whole = camcal.batch(d / "m.yaml", out=tmp_path / "whole", chunk_frames=None)
    submitted = []

    class Seeing(ThreadPoolExecutor):
        def submit(self, fn, *args, **kwargs):
            submitted.append(fn.__name__)
            return super().submit(fn, *args, **kwargs)

    with Seeing(2) as ex:
        split = camcal.batch(d / "m.yaml", ex, out=tmp_path / "split", chunk_frames=4)
    # 14 frames in 4 chunks per camera: the rig's two videos, the one video, the cut rig's two
    assert submitted.count("run_chunk") == 4 * 2 + 4 + 4 * 2
    for name in ("rig", "one", "triaged"):  # a triaged rig is not split: the same too
        a, b = (tmp_path / w / name for w in ("whole", "split"))
        f = "camera.yaml" if name == "one" else "rig.yaml"
        assert same_but_date(a / f, b / f), name
    assert whole.records[2]["status"] == "failed" and "cut.mkv" in whole.records[2]["reason"]
    assert split.records[2]["reason"] == whole.records[2]["reason"]
    assert not (tmp_path / "split" / resume.WORK / "rig").exists()  # chunks removed
    # a chunk written before a stop is not detected again
    rig = read_manifest(d / "m.yaml").jobs[0]
    from camcal.fleet import chunks

    plan = chunks.plan(rig, resume.spec_hash(rig), tmp_path / "again", 4)
    chunks.run_chunk(plan[0])
    assert Path(plan[0].path).is_file()
    submitted.clear()
    with Seeing(2) as ex:
        camcal.batch([rig], ex, out=tmp_path / "again", chunk_frames=4)
    assert submitted.count("run_chunk") == 7


def test_jobs_are_objects_too(fleet, tmp_path):
    """The library call takes Job objects as well as manifests; a bad call says what to give."""
    d, manifest = fleet
    jobs = list(read_manifest(manifest).jobs[:2])
    assert isinstance(jobs[0], Job)
    summary = camcal.batch(jobs, out=tmp_path / "res")
    assert summary.ok == ["cam0", "cam1"] and "2 jobs: 2 ok" in repr(summary)
    with pytest.raises(InputError, match="Job objects"):
        camcal.batch(["cam0"], out=tmp_path / "res")
    with pytest.raises(InputError, match="same name"):
        camcal.batch([jobs[0], jobs[0]], out=tmp_path / "res")


def test_the_summary_as_parquet(done):
    """Where pyarrow is installed: the same rows and numbers as the CSV."""
    pq = pytest.importorskip("pyarrow.parquet", reason="pyarrow is not installed: "
                             "pip install 'camcal[parquet]'")
    res, summary = done
    table = pq.read_table(res / "summary.parquet").to_pylist()
    rows = list(csv.DictReader(open(res / "summary.csv")))
    assert [r["name"] for r in table] == [r["name"] for r in rows]
    assert list(table[0]) == list(rows[0]) == summary.columns
    for t, r in zip(table, rows, strict=True):
        assert t["fx"] == float(r["fx"]) and t["n_views"] == int(r["n_views"])
        assert t["std_skew"] is None and r["std_skew"] == ""


def test_the_readme_manifests_read(tmp_path):
    """The README's example manifests are valid: the YAML and the CSV."""
    text = (Path(__file__).resolve().parents[1] / "README.md").read_text()
    yaml_block = text.split("# fleet.yaml\n", 1)[1].split("```", 1)[0]
    (tmp_path / "fleet.yaml").write_text(yaml_block)
    jobs = read_manifest(tmp_path / "fleet.yaml").jobs
    assert [j.name for j in jobs] == ["cam001", "cam002", "cam003", "stereo07"]
    assert [j.kind for j in jobs] == ["camera", "camera", "camera", "rig"]
    assert jobs[1].request.min_move == 10 and jobs[3].limits.max_rms == 0.8
    assert jobs[3].limits.min_coverage == 0.3 and jobs[0].request.fix == ("skew", "k3")
    csv_block = text.split("```csv\n", 1)[1].split("```", 1)[0]
    (tmp_path / "fleet.csv").write_text("\n".join(ln.strip() for ln in csv_block.splitlines()))
    a, b = read_manifest(tmp_path / "fleet.csv").jobs
    assert a.limits.max_rms == 0.5 and b.request.fix == ("skew", "k3", "tangential")


def test_at_most_max_pending_tasks_are_with_the_executor(fleet, tmp_path):
    _, manifest = fleet
    state = {"now": 0, "most": 0}

    class Counting(ThreadPoolExecutor):
        def submit(self, fn, *args, **kwargs):
            state["now"] += 1
            state["most"] = max(state["most"], state["now"])
            f = super().submit(fn, *args, **kwargs)
            f.add_done_callback(lambda _: state.__setitem__("now", state["now"] - 1))
            return f

    with Counting(4) as ex:
        summary = camcal.batch(manifest, ex, out=tmp_path / "res", max_pending=2)
    assert summary.exit_status == 0 and state["most"] <= 2
    with pytest.raises(InputError, match="max_pending"):
        camcal.batch(manifest, out=tmp_path / "res", max_pending=0)
