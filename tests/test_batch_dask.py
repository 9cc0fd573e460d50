"""camcal batch on a real Dask cluster: a ``dask scheduler`` and two ``dask worker`` processes
started on 127.0.0.1 by the test, ``--scheduler`` pointed at it: the same summary as the run in
this process; a worker killed mid-job: its job runs again on the other worker and the batch
completes with the same summary; ``--workers 2`` (a LocalCluster) the same. Skips without
Dask (``pip install 'camcal[dask]'``)."""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

pytest.importorskip("distributed", reason="Dask is not installed: pip install 'camcal[dask]'")

from test_batch import corners_file, run_cli, truth, write_yaml  # noqa: E402

import camcal  # noqa: E402

ENV = dict(os.environ, OPENBLAS_NUM_THREADS="1", MKL_NUM_THREADS="1", PYTHONUNBUFFERED="1")


def _start(args: list, log: Path) -> subprocess.Popen:
    return subprocess.Popen([sys.executable, "-m", *args], env=ENV, stdout=open(log, "wb"),
                            stderr=subprocess.STDOUT, start_new_session=True)


class Cluster:
    """A scheduler and ``n`` workers (one thread each, no nanny: a killed worker stays dead)."""

    def __init__(self, folder: Path, n: int = 2):
        self.file = folder / "scheduler.json"
        self.procs = [_start(["distributed.cli.dask_scheduler", "--host", "127.0.0.1",
                              "--port", "0", "--no-dashboard", "--scheduler-file",
                              str(self.file)], folder / "scheduler.log")]
        self.address = self._address()
        self.workers = [_start(["distributed.cli.dask_worker", "--scheduler-file",
                                str(self.file), "--nthreads", "1", "--no-nanny",
                                "--no-dashboard", "--host", "127.0.0.1", "--name", f"w{i}"],
                               folder / f"worker{i}.log") for i in range(n)]
        self.procs += self.workers
        self._wait_for(n)

    def _address(self) -> str:
        t0 = time.monotonic()
        while time.monotonic() - t0 < 60:
            try:
                return json.loads(self.file.read_text())["address"]
            except (OSError, ValueError, KeyError):
                time.sleep(0.1)
        raise RuntimeError("the Dask scheduler did not start")

    def _wait_for(self, n: int) -> None:
        from distributed import Client

        with Client(self.address, timeout=60) as c:
            c.wait_for_workers(n, timeout=120)

    def stop(self) -> None:
        for p in self.procs:
            if p.poll() is None:
                os.killpg(p.pid, signal.SIGTERM)
        for p in self.procs:
            try:
                p.wait(timeout=20)
            except subprocess.TimeoutExpired:
                os.killpg(p.pid, signal.SIGKILL)
                p.wait()


@pytest.fixture(scope="module")
def manifest(tmp_path_factory):
    d = tmp_path_factory.mktemp("dask")
    jobs = []
    for i in range(8):
        corners_file(d / f"c{i}.json", truth(i, cx_shift=25.0 if i == 3 else 0.0), seed=200 + i)
        jobs.append({"name": f"cam{i}", "corners": f"c{i}.json"})
    jobs.append({"name": "bad", "corners": "nothere.json"})
    path = write_yaml(d / "m.yaml", jobs, {"fix": ["k3"], "report": False})
    local = camcal.batch(path, out=d / "local")
    assert local.failed == ["bad"]
    return path, (d / "local" / "summary.csv").read_bytes()


def test_a_dask_cluster_gives_the_summary_of_a_local_run(manifest, tmp_path):
    path, local = manifest
    cluster = Cluster(tmp_path)
    try:
        code, so, se = run_cli("batch", path, "-o", tmp_path / "res", "--scheduler",
                               cluster.address)
    finally:
        cluster.stop()
    assert code == 1, se
    assert (tmp_path / "res" / "summary.csv").read_bytes() == local
    hosts = {json.loads((tmp_path / "res" / f"cam{i}" / "job.json").read_text())["host"]
             for i in range(8)}
    assert len(hosts) == 1  # both workers run here, on 127.0.0.1


def test_a_worker_killed_mid_job_is_replaced_by_the_other(manifest, tmp_path):
    """The job of the killed worker runs again on the other one; the batch completes."""
    path, local = manifest
    # reports make each job last long enough to be caught running
    slow = write_yaml(path.parent / "slow.yaml", [
        {"name": f"cam{i}", "corners": f"c{i}.json"} for i in range(8)]
        + [{"name": "bad", "corners": "nothere.json"}], {"fix": ["k3"], "report": True})
    cluster = Cluster(tmp_path)
    res = tmp_path / "res"
    try:
        p = subprocess.Popen([sys.executable, "-m", "camcal.cli", "batch", str(slow), "-o",
                              str(res), "--scheduler", cluster.address], env=ENV,
                             stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
        pids = {w.pid for w in cluster.workers}
        killed, t0 = None, time.monotonic()
        while killed is None and time.monotonic() - t0 < 300 and p.poll() is None:
            for mark in (res / ".running").glob("cam*"):
                try:
                    info = json.loads(mark.read_text())
                except (OSError, ValueError):
                    continue
                if info["pid"] in pids:
                    os.kill(info["pid"], signal.SIGKILL)
                    killed = (mark.name, info["pid"])
                    break
            time.sleep(0.05)
        so, se = p.communicate(timeout=600)
    finally:
        cluster.stop()
    assert killed is not None, "no job was caught running"
    assert p.returncode == 1, se
    assert "9 job(s): 8 passed, 1 failed" in so
    rec = json.loads((res / killed[0] / "job.json").read_text())
    assert rec["status"] == "ok"
    # the summary is the local run's (reports do not enter it)
    assert (res / "summary.csv").read_bytes() == local


def test_a_local_cluster_of_two_workers(manifest, tmp_path):
    path, local = manifest
    code, so, se = run_cli("batch", path, "-o", tmp_path / "res", "--workers", "2")
    assert code == 1, se
    assert (tmp_path / "res" / "summary.csv").read_bytes() == local
