"""The issue's checks of a fleet: a manifest of 40 jobs (the shared sample images as cameras
and a stereo rig, synthetic cameras with a known truth, a video, a rig, and three bad rows),
every good job's result the one ``camcal calibrate`` writes, the bad rows named with their
reasons, a camera glued off-centre flagged; and a batch killed with SIGKILL half-way, whose
rerun runs only the unfinished jobs and ends with the summary of an uninterrupted run."""

from __future__ import annotations

import csv
import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest
from _shared_data import dataset
from test_batch import (
    TARGET,
    corners_file,
    images_folder,
    run_cli,
    same_but_date,
    truth,
    write_yaml,
)

import camcal
from camcal.detection import save_corners
from camcal.synth import board_video

SHARED_TARGET = "chessboard:9x6:0.025"


def _calibrate_args(job: dict, root: Path) -> list:
    """The ``camcal calibrate`` arguments of a manifest job (paths relative to ``root``)."""
    args = ["calibrate"]
    if "corners" in job:
        args += ["--corners", root / job["corners"]]
    elif "cameras" in job:
        for name, src in job["cameras"].items():
            args += ["--camera", name, root / src]
    else:
        args += [root / job["images"]]
    if job.get("target"):
        args += ["--target", job["target"]]
    if job.get("model"):
        args += ["--model", job["model"]]
    if job.get("fix"):
        args += ["--fix", ",".join(job["fix"])]
    if job.get("allow_unpaired"):
        args.append("--allow-unpaired")
    return args


@pytest.fixture(scope="module")
def forty(tmp_path_factory):
    """The 40-job manifest and its batch's results."""
    images = dataset("opencv_stereo_left_right") / "images"
    d = tmp_path_factory.mktemp("forty")
    jobs = []
    for i in range(30):  # camera 7 has its lens glued 25 px off-centre
        corners_file(d / f"c{i:02d}.json", truth(i, cx_shift=25.0 if i == 7 else 0.0), seed=i)
        jobs.append({"name": f"syn{i:02d}", "corners": f"c{i:02d}.json", "fix": ["k3"]})
    for i in range(2):
        images_folder(d / f"imgs{i}", truth(40 + i), seed=40 + i, n_views=5)
        jobs.append({"name": f"img{i}", "images": f"imgs{i}/", "target": TARGET,
                     "model": "opencv4"})
    from test_cli_rig import detections
    from test_rig import LEFT, RIGHT, RIGHT_FROM_LEFT, rig_scene

    views, _ = rig_scene({"left": LEFT, "right": RIGHT},
                         {"left": camcal.Pose.identity(), "right": RIGHT_FROM_LEFT},
                         n_frames=10, seed=8)
    for name in ("left", "right"):
        save_corners(detections(views[name], name, list(range(10))), d / f"rig_{name}.json")
    jobs.append({"name": "synrig", "cameras": {"left": "rig_left.json",
                                               "right": "rig_right.json"},
                 "fix": ["k3"], "allow_unpaired": True})
    from _helpers import video_camera as _camera

    board_video(d / "clip.mkv", _camera(), "chessboard:9x6:0.03", n_frames=40, seed=6)
    jobs.append({"name": "video", "images": "clip.mkv", "target": "chessboard:9x6:0.03"})
    jobs += [{"name": "left", "images": str(images / "left*.jpg"), "target": SHARED_TARGET},
             {"name": "right", "images": str(images / "right*.jpg"), "target": SHARED_TARGET,
              "fix": ["k3"]},
             {"name": "stereo", "cameras": {"left": str(images / "left*.jpg"),
                                            "right": str(images / "right*.jpg")},
              "target": SHARED_TARGET, "fix": ["k3"]}]
    (d / "corrupt.json").write_text('{"format": "camcal-corners", "detections": [{"sou')
    images_folder(d / "big", truth(50), seed=50, n_views=3, target="chessboard:9x6:0.03")
    jobs += [{"name": "bad-missing", "images": "gone/", "target": TARGET},
             {"name": "bad-board", "images": "big/", "target": TARGET},
             {"name": "bad-corrupt", "corners": "corrupt.json"}]
    assert len(jobs) == 40
    manifest = write_yaml(d / "fleet.yaml", jobs, {"report": False})
    code, so, se = run_cli("batch", manifest, "-o", d / "results")
    return d, jobs, code, so


def test_forty_jobs_exit_1_and_name_the_bad_rows(forty):
    d, jobs, code, so = forty
    assert code == 1
    rows = list(csv.DictReader(open(d / "results" / "summary.csv")))
    status = {}
    for r in rows:
        status.setdefault(r["name"], set()).add(r["status"])
    assert set(status) == {j["name"] for j in jobs}
    bad = {n for n, s in status.items() if s != {"ok"}}
    assert bad == {"bad-missing", "bad-board", "bad-corrupt"}, bad
    reasons = {r["name"]: r["reason"] for r in rows if r["name"] in bad}
    assert "gone" in reasons["bad-missing"] and "does not exist" in reasons["bad-missing"]
    assert "no 7x5 chessboard" in reasons["bad-board"]
    assert "corrupt.json" in reasons["bad-corrupt"]
    assert all(f"{n} (exit 2)" in so for n in bad)
    # the glued lens stands out of the fleet, in its principal point
    syn7 = next(r for r in rows if r["name"] == "syn07")
    assert "cx" in syn7["outside_fleet"], syn7["outside_fleet"]
    flagged = {r["name"] for r in rows if r["outside_fleet"]}
    assert flagged <= {"syn07", "left", "right", "stereo", "img0", "img1", "video"}, flagged


def test_every_good_job_is_what_camcal_calibrate_writes(forty):
    d, jobs, _, _ = forty
    for job in jobs:
        if job["name"].startswith("bad"):
            continue
        rig = "cameras" in job
        folder = d / "cli" / job["name"]  # beside results/NAME: the same relative paths
        folder.mkdir(parents=True)
        out = folder / ("rig.yaml" if rig else "camera.yaml")
        code, so, se = run_cli(*_calibrate_args(job, d), "-o", out)
        assert code == 0, (job, se)
        assert same_but_date(out, d / "results" / job["name"] / out.name), job["name"]


def test_the_synthetic_cameras_are_within_their_sigma_of_the_truth(forty):
    d, _, _, _ = forty
    z = []
    for i in range(30):
        rec = json.loads((d / "results" / f"syn{i:02d}" / "job.json").read_text())
        c, t = rec["cameras"]["camera"], truth(i, cx_shift=25.0 if i == 7 else 0.0)
        z += [(c["params"][n] - t[n]) / c["std"][n] for n in ("fx", "fy", "cx", "cy", "k1")]
    z = np.array(z)
    assert np.all(np.abs(z) < 4.5) and 0.5 < np.mean(z**2) < 1.6, np.mean(z**2)


# --- resume after SIGKILL --------------------------------------------------------------------
def _command(*args) -> list[str]:
    return [sys.executable, "-m", "camcal.cli", *map(str, args)]


def _whole(folder: Path) -> bool:
    """A result folder is whole: its record lists its files, each complete and readable."""
    rec = json.loads((folder / "job.json").read_text())
    assert sorted(rec["files"]) == sorted(p.name for p in folder.iterdir()), folder
    if rec["status"] == "ok":
        camcal.load_camera(folder / "camera.yaml")
        json.loads((folder / "result.json").read_text())
        camcal.load_corners(folder / "corners.json")
    return True


def test_a_batch_killed_half_way_resumes_where_it_stopped(tmp_path):
    d = tmp_path / "in"
    d.mkdir()
    jobs = []
    for i in range(12):
        corners_file(d / f"c{i}.json", truth(i), seed=60 + i)
        jobs.append({"name": f"cam{i:02d}", "corners": f"c{i}.json"})
    jobs.append({"name": "bad", "corners": "nothere.json"})
    manifest = write_yaml(d / "m.yaml", jobs, {"fix": ["k3"], "report": False})
    code, so, se = run_cli("batch", manifest, "-o", tmp_path / "whole")
    assert code == 1, se
    res = tmp_path / "killed"
    env = dict(os.environ, PYTHONUNBUFFERED="1")
    p = subprocess.Popen(_command("batch", manifest, "-o", res), env=env,
                         stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    t0 = time.monotonic()
    try:
        while time.monotonic() - t0 < 300:
            if p.poll() is not None:
                pytest.fail("the batch ended before it could be killed")
            if len(list(res.glob("*/job.json"))) >= 6:
                break
            time.sleep(0.02)
        os.kill(p.pid, signal.SIGKILL)
    finally:
        p.wait()
    finished = {f.parent.name: f.stat().st_ino for f in res.glob("*/job.json")}
    assert 6 <= len(finished) < len(jobs), finished
    assert all(_whole(res / n) for n in finished)  # no half-written file in a result
    assert not (res / "summary.csv").exists()
    out = subprocess.run(_command("batch", manifest, "-o", res), capture_output=True,
                         text=True, timeout=600)
    assert out.returncode == 1, out.stderr
    for n, ino in finished.items():  # what was done was not done again
        assert (res / n / "job.json").stat().st_ino == ino, n
        assert f"] {n} ok (done before)" in out.stderr, n
    rerun = [n for n in (j["name"] for j in jobs) if n not in finished]
    for n in rerun:
        assert "done before" not in next(ln for ln in out.stderr.splitlines()
                                         if f"] {n} " in ln), n
    assert (res / "summary.csv").read_bytes() == (tmp_path / "whole" / "summary.csv"
                                                  ).read_bytes()
    assert not [p.name for p in res.iterdir() if p.name.startswith(".") and p.is_dir()
                and p.name != ".running"]  # the killed run's temporary folders are gone
