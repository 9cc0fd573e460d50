"""``camcal.batch(jobs, executor=None)``: every job of a manifest on any
:class:`concurrent.futures.Executor`, resumable, with a fleet summary.

The jobs are submitted to the executor (by default a pool of one thread in this process, each
job's detection using every core; ``distributed.Client(...).get_executor()`` runs them on a
Dask cluster, :func:`camcal.fleet.executors.dask_executor` makes one) and collected as they
finish, in whatever order. camcal schedules nothing itself: a job is one call, the detection of
a long video a few more calls whose results the job's call then takes (:mod:`camcal.fleet.
chunks`); a job that raises (a worker lost, memory exhausted: no fault of the job, which
returns its own failures as records, :mod:`camcal.fleet.job`) is submitted again, up to
``retries`` times. At most ``max_pending`` tasks are with the executor at once (backpressure,
so that a manifest of 100 000 jobs is not one burst to a cluster's scheduler; its workers
still choose what runs where). A job whose record says it is done with the same options and
inputs is not submitted (:mod:`camcal.fleet.resume`): a batch killed half-way resumes where
it stopped.
"""

from __future__ import annotations

import json
import os
import queue
import time
from collections import deque
from collections.abc import Callable
from concurrent.futures import CancelledError, Executor, ThreadPoolExecutor
from pathlib import Path

from camcal._dataclass import dataclass
from camcal.errors import InputError
from camcal.fleet import chunks as _chunks
from camcal.fleet import resume
from camcal.fleet.job import EXIT_FAILED, Task, run_job
from camcal.fleet.manifest import Job, Manifest, read_manifest

__all__ = ["Progress", "batch"]


@dataclass(frozen=True)
class Progress:
    """How a batch stands, for a progress line.

    Attributes
    ----------
    total, done, failed, running, skipped : int
        Jobs: in all; finished (ok or failed, skipped ones included); of those, failed;
        running now (on any worker); found done by an earlier run.
    slowest : (name, seconds) or None
        The job that has been running longest, and for how long.
    seconds : float
        Since the batch started.
    record : dict or None
        The record of the job that just finished (None for a periodic update).
    resumed : bool
        That record was found done by an earlier run (the job did not run).
    """

    total: int
    done: int
    failed: int
    running: int
    skipped: int
    slowest: tuple | None
    seconds: float
    record: dict | None = None
    resumed: bool = False

    def line(self) -> str:
        """``"12/40 done (1 failed), 2 running; slowest cam07 31 s"``."""
        out = f"{self.done}/{self.total} done ({self.failed} failed), {self.running} running"
        if self.skipped:
            out += f", {self.skipped} done before"
        if self.slowest is not None:
            out += f"; slowest {self.slowest[0]} {self.slowest[1]:.0f} s"
        return out


def _as_jobs(jobs) -> list[Job]:
    if isinstance(jobs, str | os.PathLike):
        jobs = read_manifest(jobs)
    if isinstance(jobs, Manifest):
        jobs = jobs.jobs
    out = list(jobs)
    bad = [type(j).__name__ for j in out if not isinstance(j, Job)]
    if bad:
        raise InputError(f"jobs must be camcal.fleet.Job objects (or a manifest), got {bad[0]}")
    names = [j.name for j in out]
    if len(set(names)) != len(names):
        raise InputError("two jobs have the same name; give each job its own")
    if not out:
        raise InputError("no jobs given")
    return out


class _Run:
    """The state of one batch: what is submitted, what came back."""

    def __init__(self, jobs, root: Path, ex: Executor, opts: dict, progress):
        self.jobs, self.root, self.ex, self.opts = jobs, root, ex, opts
        self.progress = progress
        self.q: queue.SimpleQueue = queue.SimpleQueue()
        self.records: list = [None] * len(jobs)
        self.specs = [resume.spec_hash(j) for j in jobs]
        self.chunks: dict[int, list] = {}
        self.chunk_done: dict[int, set] = {}
        self.waiting: deque = deque()  # tasks not yet handed to the executor
        self.in_flight = 0
        self.outstanding = 0  # waiting or in flight
        self.done = self.failed = self.skipped = 0
        self.t0 = time.perf_counter()

    # --- submitting ----------------------------------------------------------------------
    def submit(self, key, fn: Callable, args: tuple, attempt: int, first: bool = False) -> None:
        """Queue a task (``first``: ahead of the others: a retry, a job whose chunks are
        done) and hand the executor what its window allows."""
        self.outstanding += 1
        item = (key, fn, args, attempt)
        if first:
            self.waiting.appendleft(item)
        else:
            self.waiting.append(item)
        self.pump()

    def pump(self) -> None:
        """At most ``max_pending`` tasks with the executor: a manifest of 100 000 jobs is not
        sent to a cluster's scheduler in one burst."""
        while self.waiting and self.in_flight < self.opts["max_pending"]:
            key, fn, args, attempt = self.waiting.popleft()
            self.in_flight += 1
            try:
                fut = self.ex.submit(fn, *args, attempt)
            except Exception as exc:  # noqa: BLE001 - a broken pool: this task is lost
                self.q.put((key, attempt, None, exc))
                continue
            fut.add_done_callback(lambda f, k=key, a=attempt: self.q.put((k, a, f, None)))

    def task(self, i: int, files=None) -> Task:
        return Task(self.jobs[i], str(self.root), self.specs[i], self.opts["threads"],
                    self.opts["force"], files)

    def start(self, i: int) -> None:
        job, spec = self.jobs[i], self.specs[i]
        if not self.opts["force"]:
            rec = resume.read_record(self.root / job.name)
            if rec is not None:
                try:
                    stats = resume.input_stats(resume.input_files(job))
                except (InputError, OSError):
                    stats = None
                if resume.is_current(rec, spec, stats):
                    self.finish(i, rec, skipped=True)
                    return
        work = self.opts["work"]
        plan = (_chunks.plan(job, spec, self.root, self.opts["chunk_frames"])
                if work is run_job else None)
        if not plan:
            self.submit(("job", i), work, (self.task(i),), 0)
            return
        self.chunks[i] = plan
        self.chunk_done[i] = {k for k, c in enumerate(plan) if Path(c.path).is_file()}
        for k, c in enumerate(plan):
            if k not in self.chunk_done[i]:
                self.submit(("chunk", i, k), _chunks.run_chunk, (c, self.opts["threads"]), 0)
        self.after_chunk(i)

    def chunk_files(self, i: int) -> tuple:
        """``(camera, its chunk files in frame order)`` of job ``i``."""
        per: dict[str, list] = {}
        for c in self.chunks[i]:
            per.setdefault(c.camera, []).append(c.path)
        return tuple((n, tuple(f)) for n, f in per.items())

    def after_chunk(self, i: int) -> None:
        if len(self.chunk_done[i]) == len(self.chunks[i]):
            self.submit(("job", i), run_job, (self.task(i, self.chunk_files(i)),), 0,
                        first=True)

    # --- collecting ----------------------------------------------------------------------
    def collect(self) -> None:
        interval = self.opts["interval"]
        last = time.perf_counter()
        while self.outstanding:
            try:
                key, attempt, fut, exc = self.q.get(timeout=interval)
            except queue.Empty:
                self.report(None)
                last = time.perf_counter()
                continue
            self.outstanding -= 1
            self.in_flight -= 1
            if exc is None:
                try:
                    exc = fut.exception()
                except CancelledError as cancelled:
                    exc = cancelled
            if exc is not None:
                self.retry(key, attempt, exc)
            elif key[0] == "job":
                self.finish(key[1], fut.result())
            else:
                self.chunk_done[key[1]].add(key[2])
                self.after_chunk(key[1])
            self.pump()
            if time.perf_counter() - last >= interval:
                self.report(None)
                last = time.perf_counter()

    def retry(self, key, attempt: int, exc: BaseException) -> None:
        i = key[1]
        if attempt < self.opts["retries"]:
            if key[0] == "job" and i in self.chunks:
                fn, args = run_job, (self.task(i, self.chunk_files(i)),)
            elif key[0] == "job":
                fn, args = self.opts["work"], (self.task(i),)
            else:
                fn, args = _chunks.run_chunk, (self.chunks[i][key[2]], self.opts["threads"])
            self.submit(key, fn, args, attempt + 1, first=True)
            return
        if self.records[i] is not None:  # another chunk of this job failed before
            return
        self.finish(i, _system_failure(self.jobs[i], self.specs[i], attempt + 1, exc))

    def finish(self, i: int, record: dict, skipped: bool = False) -> None:
        self.records[i] = record
        self.done += 1
        self.skipped += skipped
        self.failed += record.get("status") != "ok"
        self.report(record, skipped)

    def report(self, record, resumed: bool = False) -> None:
        if self.progress is None:
            return
        running, slowest = running_jobs(self.root)
        self.progress(Progress(len(self.jobs), self.done, self.failed, running, self.skipped,
                               slowest, time.perf_counter() - self.t0, record, resumed))


def _system_failure(job: Job, spec: str, attempts: int, exc: BaseException) -> dict:
    """The record of a job lost to the system (not written: a rerun tries it again)."""
    return {"format": resume.FORMAT, "format_version": resume.FORMAT_VERSION,
            "name": job.name, "kind": job.kind, "spec": spec, "inputs": [],
            "status": "failed", "exit_status": EXIT_FAILED, "cameras": {}, "system": True,
            "reason": f"system failure, {attempts} attempt(s): {type(exc).__name__}: "
                      f"{str(exc).strip().splitlines()[0] if str(exc).strip() else ''}"}


def running_jobs(root: Path) -> tuple[int, tuple | None]:
    """Jobs running now (from the marks their workers leave) and the one running longest."""
    folder = Path(root) / resume.RUNNING
    starts: dict[str, float] = {}
    try:
        entries = list(os.scandir(folder))
    except OSError:
        return 0, None
    for e in entries:
        try:
            start = float(json.loads(Path(e.path).read_text())["start"])
        except (OSError, ValueError, KeyError, TypeError):
            continue
        name = e.name.split("@", 1)[0]
        starts[name] = min(start, starts.get(name, start))
    if not starts:
        return 0, None
    name = min(starts, key=starts.get)
    return len(starts), (name, max(0.0, time.time() - starts[name]))


def batch(jobs, executor: Executor | None = None, *, out="results", force: bool = False,
          threads: int | None = None, retries: int = 2, chunk_frames: int | None = 2000,
          progress: Callable[[Progress], None] | None = None, work: Callable | None = None,
          interval: float = 1.0, max_pending: int = 1024):
    """Run every job of a manifest; write each job's results and the fleet's summary.

    Parameters
    ----------
    jobs : Manifest, path of a manifest, or iterable of Job
        See :func:`camcal.fleet.read_manifest`.
    executor : concurrent.futures.Executor, optional
        Where the jobs run: any executor whose workers see ``out`` and the inputs at the same
        paths (``distributed.Client(address).get_executor()`` for a Dask cluster). Default: a
        pool of one thread in this process (each job's detection on every core).
    out : path
        The results folder: ``out/NAME/`` per job, ``out/summary.csv``, ``out/fleet.html``.
    force : bool
        Run every job, even those an earlier run finished with the same options and inputs.
    threads : int, optional
        Detection threads per job (default one per core); results do not depend on it.
    retries : int
        Times a job (or a chunk of frames) that raised is submitted again before it is
        recorded as a system failure.
    chunk_frames : int or None
        Split the detection of videos longer than this many frames into chunks of it
        (:mod:`camcal.fleet.chunks`); None: never.
    progress : callable, optional
        ``progress(Progress)`` as each job finishes and every ``interval`` seconds.
    work : callable, optional
        What runs a job: ``work(Task, attempt) -> record`` (default
        :func:`camcal.fleet.job.run_job`); a stand-in measures the batch's own overhead.
    interval : float
        Seconds between progress updates while nothing finishes.
    max_pending : int
        Tasks handed to the executor at once; the others wait here, so that a huge manifest
        is not sent to a cluster's scheduler in one burst (1024 keep a thousand workers busy).

    Returns
    -------
    Summary
        One record per job in the manifest's order (:class:`camcal.fleet.summary.Summary`);
        ``summary.exit_status`` is 0 when every job passed, 1 otherwise.

    Raises
    ------
    InputError
        A bad manifest (nothing runs), an output folder that cannot be created.
    """
    from camcal.fleet.summary import write_summary

    job_list = _as_jobs(jobs)
    if isinstance(retries, bool) or not isinstance(retries, int) or retries < 0:
        raise InputError(f"retries must be a non-negative integer, got {retries!r}")
    if isinstance(max_pending, bool) or not isinstance(max_pending, int) or max_pending < 1:
        raise InputError(f"max_pending must be a positive integer, got {max_pending!r}")
    root = Path(out)
    try:
        root.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        raise InputError(f"cannot create {root}: {exc.strerror or exc}") from None
    resume.clean(root)
    own = executor is None
    ex = ThreadPoolExecutor(max_workers=1, thread_name_prefix="camcal-batch") if own \
        else executor
    opts = {"force": force, "threads": threads, "retries": retries, "interval": interval,
            "chunk_frames": chunk_frames, "work": work or run_job, "max_pending": max_pending}
    run = _Run(job_list, root, ex, opts, progress)
    try:
        for i in range(len(job_list)):
            run.start(i)
        run.collect()
    finally:
        if own:
            ex.shutdown(wait=True, cancel_futures=True)
    return write_summary(root, run.records)
