"""camcal batch: throughput over workers, the batch's own overhead, memory per worker, and the
scheduler path over 10 000 simulated jobs.

Run as ``python bench/batch.py`` (sections: ``--throughput``, ``--overhead``, ``--simulate``;
default all). Needs Dask (``pip install 'camcal[dask]'``) for the cluster rows.

- **throughput**: ``--jobs`` (40) jobs, each a camera of the fleet from ``--images`` (6)
  rendered 640x480 views of a 9x6 board (detection, calibration, report: a ``camcal
  calibrate``), run by ``camcal.batch`` on a Dask ``LocalCluster`` of 1 and of 2 worker
  processes (one detection thread per job), alternating, ``--repeat`` times; and once in this
  process (the default: one job at a time, its detection on every core). Jobs per hour, and
  the speed-up of 2 workers over 1; the jobs per hour one core sustains sizes a cluster.
- **overhead**: the same jobs by ``camcal.workflow.run`` in a loop (what ``camcal calibrate``
  does, its JSON written too) against ``camcal.batch`` in this process (one worker thread):
  the batch's own share (hashing the inputs, records, temporary folders, scheduling, the
  summary and fleet page), median of ``--repeat`` alternating runs.
- **memory**: each worker's peak resident memory after its first job and after its last (job
  records carry it), against one job in a fresh process: bounded by one job's, not growing
  with the jobs a worker has run.
- **simulate**: manifests of 1 000, 3 000 and 10 000 jobs (CSV) whose jobs sleep ``--sleep``
  ms and write a record with a camera's parameters, on a LocalCluster of 2 workers x 8
  threads: time per job through the whole path (manifest, hashes, skip checks, submission,
  collection, summary and fleet page of 10 000 rows), the same through a pool of 16 threads in
  this process (camcal's own path without Dask's scheduler), and a rerun where every job is
  done.

Timings on a shared machine are noisy: medians and ratios, and the load is printed.
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import resource
import statistics
import subprocess
import sys
import tempfile
import time
from concurrent.futures import ThreadPoolExecutor
from pathlib import Path

import cv2
import numpy as np

import camcal
from camcal.synth import random_poses, render
from camcal.targets import parse

TARGET = "chessboard:9x6:0.025"


def camera(i: int) -> camcal.Camera:
    rng = np.random.default_rng(i)
    f = 620 + rng.normal(0, 3)
    return camcal.Camera("opencv5", K=[[f, 0, 322 + rng.normal(0, 2)],
                                       [0, f * 0.997, 241 + rng.normal(0, 2)], [0, 0, 1]],
                         dist=[-0.28, 0.09, 0.0012, -0.0008, -0.01], image_size=(640, 480))


def fleet(cache: Path, n: int, n_images: int) -> Path:
    """``n`` cameras' image folders (rendered once) and their manifest."""
    t = parse(TARGET)
    rows = []
    for i in range(n):
        folder = cache / f"cam{i:03d}"
        if len(list(folder.glob("*.png"))) != n_images:
            folder.mkdir(parents=True, exist_ok=True)
            cam = camera(i)
            for k, pose in enumerate(random_poses(cam, t, n_images, seed=i)):
                img = render(cam, t, pose, blur_px=0.7, noise=2.0, seed=100 * i + k).image
                cv2.imwrite(str(folder / f"view{k:02d}.png"), img)
        rows.append(f"cam{i:03d},{folder}/,{TARGET}")
    path = cache / f"fleet{n}.csv"
    path.write_text("name,images,target\n" + "\n".join(rows) + "\n")
    return path


def load() -> str:
    one, five, _ = os.getloadavg()
    return f"load average {one:.1f} (1 min), {five:.1f} (5 min) on {os.cpu_count()} cores"


def _timed_batch(manifest, out: Path, executor=None, **kw) -> tuple[float, object]:
    t0 = time.perf_counter()
    s = camcal.batch(manifest, executor, out=out, force=True, **kw)
    return time.perf_counter() - t0, s


def throughput(cache: Path, n: int, n_images: int, repeat: int) -> dict:
    from camcal.fleet.executors import dask_executor

    manifest = fleet(cache, n, n_images)
    print(f"\n## throughput: {n} jobs of {n_images} images 640x480 (detect, calibrate "
          f"opencv5, report); {load()}\n")
    walls: dict = {1: [], 2: [], "here": []}
    records = {}
    with tempfile.TemporaryDirectory() as tmp:
        for k in range(repeat):  # alternating, so that a change of load hits both
            for workers in (1, 2):
                with dask_executor(workers=workers) as ex:
                    ex.submit(len, "warm the workers").result()
                    wall, s = _timed_batch(manifest, Path(tmp) / f"w{workers}", ex, threads=1)
                assert s.exit_status == 0, s.failed
                walls[workers].append(wall)
                records[workers] = s.records
            if k == 0:
                wall, s = _timed_batch(manifest, Path(tmp) / "here")
                assert s.exit_status == 0
                walls["here"].append(wall)
    med = {w: statistics.median(v) for w, v in walls.items()}
    print("| executor | threads per job | median wall s | runs s | jobs/hour | "
          "speed-up vs 1 worker |")
    print("|---|---:|---:|---|---:|---:|")
    for w, label, threads in ((1, "LocalCluster, 1 worker", 1), (2, "LocalCluster, 2 workers",
                                                                  1),
                              ("here", "this process (default: a job at a time)",
                               os.cpu_count())):
        print(f"| {label} | {threads} | {med[w]:.1f} | "
              f"{', '.join(f'{x:.1f}' for x in walls[w])} | {3600 * n / med[w]:.0f} | "
              f"{med[1] / med[w]:.2f} |")
    pairs = [a / b for a, b in zip(walls[1], walls[2], strict=True)]
    print(f"\n2 workers over 1, run by run: {', '.join(f'{x:.2f}' for x in pairs)}")
    job_s = statistics.median(r["seconds"] for r in records[1])
    print(f"one core sustains {3600 * n / med[1]:.0f} jobs/hour of this kind (median job "
          f"{job_s:.2f} s on one worker); size a cluster as jobs per hour / that.")
    return records


def memory(records: dict) -> None:
    """Each worker's peak after its first job and after its last, and one job alone."""
    print("\n## memory per worker (peak resident MiB)\n")
    print("| workers | worker | jobs | after its first job | after its last job |")
    print("|---:|---|---:|---:|---:|")
    for workers, recs in records.items():
        by: dict[int, list] = {}
        for r in recs:  # in the manifest's order; a worker's peak only grows
            by.setdefault(r["pid"], []).append(r["peak_rss_mb"])
        for pid, peaks in by.items():
            print(f"| {workers} | pid {pid} | {len(peaks)} | {min(peaks):.0f} | "
                  f"{max(peaks):.0f} |")
    code = ("import resource, sys, camcal\n"
            "s = camcal.batch(sys.argv[1], out=sys.argv[2], force=True, threads=1)\n"
            "print(resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024)\n")
    first = records[1][0]
    with tempfile.TemporaryDirectory() as tmp:
        m = Path(tmp) / "one.csv"
        folder = Path(first["inputs"][0][0]).parent
        m.write_text(f"name,images,target\n{first['name']},{folder}/,{TARGET}\n")
        out = subprocess.run([sys.executable, "-c", code, str(m), str(Path(tmp) / "r")],
                             capture_output=True, text=True, check=True)
    print(f"\none job in a fresh process: peak {float(out.stdout.split()[-1]):.0f} MiB "
          "(a worker adds Dask's own few tens of MiB)")


def overhead(cache: Path, n: int, n_images: int, repeat: int) -> None:
    from camcal.fleet import read_manifest
    from camcal.workflow import Outputs, Request, run, to_json
    from camcal.workflow.records import write_json

    manifest = fleet(cache, n, n_images)
    jobs = read_manifest(manifest).jobs
    print(f"\n## overhead: {n} jobs, one at a time in this process; {load()}\n")

    def direct(out: Path):
        for job in jobs:
            folder = out / job.name
            folder.mkdir(parents=True)
            req: Request = job.request
            oc = run(req, Outputs(camera="camera.yaml", report="report.html",
                                  corners="corners.json", command=req.command(),
                                  folder=folder))
            write_json(folder / "result.json", to_json(oc))

    times = {"direct": [], "batch": []}
    with tempfile.TemporaryDirectory() as tmp:
        for k in range(repeat):
            t0 = time.perf_counter()
            direct(Path(tmp) / f"d{k}")
            times["direct"].append(time.perf_counter() - t0)
            with ThreadPoolExecutor(1) as ex:
                wall, _ = _timed_batch(manifest, Path(tmp) / f"b{k}", ex)
            times["batch"].append(wall)
    d, b = (statistics.median(times[x]) for x in ("direct", "batch"))
    print("| run | median wall s | runs |")
    print("|---|---:|---|")
    print(f"| camcal.workflow.run in a loop (what camcal calibrate does) | {d:.2f} | "
          f"{', '.join(f'{x:.2f}' for x in times['direct'])} |")
    print(f"| camcal.batch, one worker thread | {b:.2f} | "
          f"{', '.join(f'{x:.2f}' for x in times['batch'])} |")
    print(f"\nthe batch's own overhead, whole runs: {100 * (b - d) / d:+.1f} % of the jobs' "
          "time (the load makes single runs vary more than that)")
    components(manifest, jobs)


def components(manifest: Path, jobs) -> None:
    """The batch's own work, timed apart: what it adds to each job (hashes, skip checks,
    temporary folders, records) and once (the manifest, the summary and fleet page)."""
    from camcal.fleet import read_manifest, resume
    from camcal.fleet.summary import write_summary

    with tempfile.TemporaryDirectory() as tmp:
        root = Path(tmp)
        with ThreadPoolExecutor(1) as ex:
            s = camcal.batch(manifest, ex, out=root / "res")
        job_s = sum(r["seconds"] for r in s.records)
        parts = {}
        t0 = time.perf_counter()
        read_manifest(manifest)
        parts["read the manifest"] = time.perf_counter() - t0
        t0 = time.perf_counter()
        for job in jobs:
            resume.spec_hash(job)
            files = resume.input_files(job)
            resume.input_stats(files)
            resume.input_digests(files)
        parts["hash the options and every input file (SHA-256)"] = time.perf_counter() - t0
        t0 = time.perf_counter()
        for job in jobs:
            rec = resume.read_record(root / "res" / job.name)
            resume.is_current(rec, resume.spec_hash(job),
                              resume.input_stats(resume.input_files(job)))
        parts["skip checks of a rerun (records, stats)"] = time.perf_counter() - t0
        t0 = time.perf_counter()
        for job in jobs:
            tmp_folder = resume.new_tmp(root, job.name)
            (tmp_folder / "job.json").write_text(json.dumps(s.records[0]))
            resume.replace_folder(tmp_folder, root / f"x{job.name}")
        parts["temporary folders, records, renames"] = time.perf_counter() - t0
        t0 = time.perf_counter()
        write_summary(root / "res", s.records)
        parts["summary.csv, .parquet, fleet.html, outlier check"] = time.perf_counter() - t0
    print(f"\n| the batch's own work over {len(jobs)} jobs | s | share of the jobs' "
          f"{job_s:.1f} s |")
    print("|---|---:|---:|")
    for what, t in parts.items():
        print(f"| {what} | {t:.3f} | {100 * t / job_s:.2f} % |")
    total = sum(parts.values())
    print(f"| all of it | {total:.3f} | {100 * total / job_s:.2f} % |")


def sleep_job(task, attempt=0, ms: float = 5.0):
    """A stand-in job: sleeps, then writes a record with a camera's parameters, as a job does."""
    from camcal.fleet import resume
    from camcal.io.atomic import atomic_write_text

    time.sleep(ms / 1000.0)
    rng = np.random.default_rng(abs(hash(task.job.name)) % 2**32)
    params = {"fx": 600 + rng.normal(0, 2), "fy": 600 + rng.normal(0, 2),
              "cx": 319.5 + rng.normal(0, 1.5), "cy": 239.5 + rng.normal(0, 1.5)}
    files = resume.input_files(task.job)
    rec = {"format": resume.FORMAT, "format_version": resume.FORMAT_VERSION,
           "name": task.job.name, "kind": "camera", "spec": task.spec,
           "inputs": [s + [None] for s in resume.input_stats(files)],
           "status": "ok", "reason": "", "exit_status": 0, "warnings": [], "rms": 0.2,
           "cameras": {"camera": {"model": "opencv5", "image_size": [640, 480],
                                  "params": params, "rms": 0.2, "n_views": 10,
                                  "coverage": 0.5, "std": dict.fromkeys(params, 0.5)}}}
    folder = Path(task.root) / task.job.name
    folder.mkdir(parents=True, exist_ok=True)
    atomic_write_text(folder / resume.RECORD, json.dumps(rec))
    return rec


def simulate(sizes: list[int], sleep_ms: float) -> None:
    import functools

    import distributed

    from camcal.fleet import read_manifest
    from camcal.fleet.summary import write_summary

    print(f"\n## simulated fleets: jobs that sleep {sleep_ms:g} ms, LocalCluster 2 workers x 8 "
          f"threads; {load()}\n")
    print("| jobs | read manifest s | batch on Dask s | per job ms | per job ms, 16 threads "
          "here (no Dask) | rerun (all done) s | summary + fleet page s |")
    print("|---:|---:|---:|---:|---:|---:|---:|")
    work = functools.partial(sleep_job, ms=sleep_ms)
    with tempfile.TemporaryDirectory() as tmp, \
            distributed.LocalCluster(n_workers=2, threads_per_worker=8, processes=True,
                                     dashboard_address=None, silence_logs=40) as cluster, \
            distributed.Client(cluster) as client:
        ex = client.get_executor()
        ex.submit(len, "warm").result()
        corners = Path(tmp) / "c.json"
        corners.write_text(json.dumps({"format": "camcal-corners", "format_version": 1,
                                       "detections": []}))
        for n in sizes:
            m = Path(tmp) / f"sim{n}.csv"
            m.write_text("name,corners\n" + "".join(f"j{i:05d},c.json\n" for i in range(n)))
            t0 = time.perf_counter()
            jobs = read_manifest(m)
            t_read = time.perf_counter() - t0
            out = Path(tmp) / f"r{n}"
            t0 = time.perf_counter()
            s = camcal.batch(jobs, ex, out=out, work=work)
            t_batch = time.perf_counter() - t0
            assert len(s.ok) == n, s.failed[:3]
            t0 = time.perf_counter()
            camcal.batch(jobs, ex, out=out, work=work)
            t_rerun = time.perf_counter() - t0
            t0 = time.perf_counter()
            write_summary(out, s.records)
            t_sum = time.perf_counter() - t0
            with ThreadPoolExecutor(16) as pool:
                t0 = time.perf_counter()
                camcal.batch(jobs, pool, out=Path(tmp) / f"t{n}", work=work)
                t_pool = time.perf_counter() - t0
            print(f"| {n} | {t_read:.2f} | {t_batch:.1f} | {1000 * t_batch / n:.2f} | "
                  f"{1000 * t_pool / n:.2f} | {t_rerun:.1f} | {t_sum:.2f} |")


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--throughput", action="store_true")
    ap.add_argument("--overhead", action="store_true")
    ap.add_argument("--simulate", action="store_true")
    ap.add_argument("--jobs", type=int, default=40)
    ap.add_argument("--images", type=int, default=6)
    ap.add_argument("--repeat", type=int, default=3)
    ap.add_argument("--sleep", type=float, default=5.0, help="ms a simulated job sleeps")
    ap.add_argument("--sizes", default="1000,3000,10000")
    ap.add_argument("--cache", default=os.path.join(tempfile.gettempdir(), "camcal-bench-batch"))
    a = ap.parse_args()
    every = not (a.throughput or a.overhead or a.simulate)
    cache = Path(a.cache)
    print(f"camcal {camcal.__version__}, Python {platform.python_version()}, "
          f"{platform.machine()}, {os.cpu_count()} cores")
    if every or a.throughput:
        memory(throughput(cache, a.jobs, a.images, a.repeat))
    if every or a.overhead:
        overhead(cache, min(a.jobs, 20), a.images, a.repeat)
    if every or a.simulate:
        simulate([int(x) for x in a.sizes.split(",")], a.sleep)
    print(f"\npeak memory of this process: "
          f"{resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024:.0f} MiB")


if __name__ == "__main__":
    main()
