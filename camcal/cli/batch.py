"""``camcal batch MANIFEST -o RESULTS``: every camera and rig of a manifest, resumably.

The work is :func:`camcal.batch`'s (:mod:`camcal.fleet`): each job runs what ``camcal
calibrate`` runs and writes ``RESULTS/NAME/``; this module picks the executor (this process;
``--workers N`` a Dask ``LocalCluster``; ``--scheduler ADDRESS`` an existing Dask cluster) and
shows the progress.
"""

from __future__ import annotations

import os
import time

from camcal.cli._common import EXIT_OK, RAW, _console, _positive_int
from camcal.errors import InputError


def _threads(args) -> int | None:
    """Detection threads per job: every core for jobs run one at a time here, a share of them
    for a local cluster, one on a cluster (whose workers run a job per core)."""
    if args.threads is not None:
        return args.threads
    if args.workers is not None:
        return max(1, (os.cpu_count() or 1) // args.workers)
    return 1 if args.scheduler is not None else None


class _Shown:
    """The progress: a line per finished job on standard error, and on a terminal a status
    line (done / running / failed, the slowest running job)."""

    def __init__(self, total: int):
        self.con = _console(stderr=True)
        self.live = None
        self.total = total
        self.last = 0.0
        if self.con.is_terminal:
            from rich.status import Status

            self.live = Status("starting", console=self.con)
            self.live.start()

    def __call__(self, p) -> None:
        r = p.record
        if r is not None:
            mark = "ok" if r.get("status") == "ok" else "failed"
            what = (f"rms {r['rms']:.4f} px" if mark == "ok" and r.get("rms") is not None
                    else r.get("reason") or "")
            before = " (done before)" if p.resumed else ""
            self.con.print(f"[{p.done}/{p.total}] {r['name']} {mark}{before}: {what}",
                           markup=False, highlight=False)
        if self.live is not None:
            self.live.update(p.line())
        elif r is None and time.monotonic() - self.last >= 30.0:
            self.last = time.monotonic()
            self.con.print(p.line(), markup=False, highlight=False)

    def stop(self) -> None:
        if self.live is not None:
            self.live.stop()


def run(args) -> int:
    from camcal.fleet import batch, read_manifest

    if args.workers is not None and args.scheduler is not None:
        raise InputError("give --workers N (a local Dask cluster) or --scheduler ADDRESS (an "
                         "existing one), not both")
    manifest = read_manifest(args.manifest)
    shown = _Shown(len(manifest.jobs))
    kw = {"out": args.output, "force": args.force, "threads": _threads(args),
          "retries": args.retries, "chunk_frames": args.chunk_frames or None,
          "progress": shown}
    try:
        if args.workers is None and args.scheduler is None:
            summary = batch(manifest, **kw)
        else:
            from camcal.fleet.executors import dask_executor

            with dask_executor(args.workers, args.scheduler) as ex:
                summary = batch(manifest, ex, **kw)
    finally:
        shown.stop()
    _print_summary(summary)
    return summary.exit_status or EXIT_OK


def _print_summary(summary) -> None:
    con = _console()
    con.print(f"{len(summary)} job(s): {len(summary.ok)} passed, {len(summary.failed)} failed",
              markup=False)
    bad = [r for r in summary.records if r.get("status") != "ok"]
    for r in bad[:20]:
        con.print(f"  {r['name']} (exit {r.get('exit_status')}): {r.get('reason')}",
                  markup=False, highlight=False)
    if len(bad) > 20:
        con.print(f"  ... and {len(bad) - 20} more (see the summary)", markup=False)
    for f in summary.flags[:20]:
        row = summary.rows[f.row]
        who = row["name"] + (f"/{row['camera']}" if row.get("camera") else "")
        con.print(f"  outside the fleet: {who} {f.parameter} {f.value:.6g} (fleet {f.centre:.6g}"
                  f" +- {f.tau:.3g}, its sigma {f.sigma:.3g}, z {f.z:+.1f})", markup=False,
                  highlight=False)
    for what, path in summary.files.items():
        con.print(f"wrote {path} ({what})", markup=False, highlight=False)


def add_parser(sub) -> None:
    """Declare the ``batch`` command."""
    d = sub.add_parser(
        "batch",
        formatter_class=RAW,
        help="calibrate every camera and rig of a manifest, resumably",
        description="Run one `camcal calibrate` per job of a manifest (YAML, CSV or JSON "
        "Lines; see the README), each writing RESULTS/NAME/ (camera or rig file, corners, "
        "report, result.json, job.json) whole; a rerun skips the jobs whose options and inputs "
        "are unchanged, so a stopped batch resumes. A failing job never stops the others. "
        "Writes RESULTS/summary.csv (and .parquet with pyarrow) and RESULTS/fleet.html: the "
        "fleet's distributions, the failed jobs, and the cameras outside the fleet's spread. "
        "Exit status 1 when a job failed, 0 when all passed.",
        epilog="examples:\n"
        "  camcal batch fleet.yaml -o results/\n"
        "  camcal batch fleet.csv -o results/ --workers 8\n"
        "  camcal batch fleet.jsonl -o results/ --scheduler tcp://10.0.0.5:8786\n\n"
        "--workers and --scheduler need Dask: pip install 'camcal[dask]'",
    )
    d.add_argument("manifest", help="the manifest: .yaml, .csv or .jsonl")
    d.add_argument("-o", "--output", required=True, metavar="RESULTS",
                   help="the results folder")
    d.add_argument("--workers", type=_positive_int, default=None, metavar="N",
                   help="run the jobs on a Dask LocalCluster of N processes on this machine "
                   "(default: one job at a time in this process)")
    d.add_argument("--scheduler", default=None, metavar="ADDRESS",
                   help="run the jobs on an existing Dask cluster (tcp://host:8786); its "
                   "workers must see the inputs and RESULTS at the same paths")
    d.add_argument("--force", action="store_true",
                   help="run every job, even those done before with the same inputs")
    d.add_argument("--threads", type=_positive_int, default=None, metavar="T",
                   help="detection threads per job (default: every core here, cores / N "
                   "with --workers, 1 with --scheduler)")
    d.add_argument("--retries", type=int, default=2, metavar="R",
                   help="times a job lost to the system (a worker lost) is run again "
                   "(default 2); a job's own failure is not retried")
    d.add_argument("--chunk-frames", type=int, default=2000, metavar="N",
                   help="detect videos longer than N frames in chunks of N, spread over the "
                   "workers (default 2000; 0: never)")
    d.set_defaults(func=run)

