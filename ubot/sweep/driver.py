"""The driver: trials out to Dask (or run in this process), rows into the results file.

``run_sweep(name, specs, path)`` skips every trial whose key is already in the results
file, sends the rest in chunks with ``client.map(run_chunk, ..., pure=False)`` and
writes each row as its chunk completes (``as_completed``), behind a tqdm bar with ETA.
A worker that dies mid-chunk has its tasks rescheduled by the scheduler, so the trial
runs again; the writer drops any row whose key it already holds, so no trial is counted
twice.  ``workers=0`` is the serial path: the same :func:`~.worker.run_chunk` in this
process, giving the same stable fields bit for bit.
"""

from __future__ import annotations

import math
import os
import sys
import time
import uuid
from dataclasses import dataclass, field
from pathlib import Path

from tqdm import tqdm

from .provenance import code_version
from .registry import sweep_module
from .results import Recovery, ResultsFile
from .spec import TrialSpec
from .worker import run_chunk, warm, worker_sources

__all__ = ["run_sweep", "SweepReport", "local_client", "check_workers", "task_key"]


@dataclass
class SweepReport:
    sweep: str
    path: Path
    total: int  # trials in the sweep
    already_done: int  # found in the results file
    written: int  # rows written by this run
    failed: dict = field(default_factory=dict)  # key -> traceback (not written; the next run retries)
    recovery: Recovery | None = None
    duplicates_skipped: int = 0
    other_code_rows: int = 0  # rows in the file made from other sources than this driver's
    workers: str = "serial"
    wall_s: float = 0.0

    @property
    def complete(self) -> bool:
        return self.already_done + self.written == self.total

    def summary(self) -> str:
        parts = [f"sweep {self.sweep}: {self.already_done + self.written}/{self.total} trials in {self.path}",
                 f"{self.written} run now ({self.workers}, {self.wall_s:.1f} s)",
                 f"{self.already_done} already there"]
        if self.failed:
            parts.append(f"{len(self.failed)} FAILED (not written; run again to retry)")
        if self.duplicates_skipped:
            parts.append(f"{self.duplicates_skipped} duplicate rows dropped")
        return ", ".join(parts)


#: worker processes' environment: single-threaded BLAS (see :func:`local_client`)
WORKER_ENV = {"OPENBLAS_NUM_THREADS": "1", "OMP_NUM_THREADS": "1", "MKL_NUM_THREADS": "1"}
#: Dask settings for the local workers, each measured on ``ubot bench sweep`` (2 cores):
#: no statistical profiler (it samples every thread's stack every 10 ms, which a trial of
#: pure Python pays for in the GIL) and no GIL monitor; one malloc arena (a task runs in the
#: worker's executor thread, whose own arena made a trial up to 25% slower than in a plain
#: process: 1 worker 69-78 -> 83 trials/s, a bare process 90-97); the event loop's tick,
#: the memory and the system monitors at 1-2 s instead of every 20-500 ms (each wakes the
#: loop, which takes the GIL from the trial); and a 128 MiB glibc trim threshold instead of
#: the nanny's 64 KiB (which hands freed memory back to the OS at once, so a trial's
#: temporaries are paged in again)
WORKER_DASK_CONFIG = {"distributed.worker.profile.enabled": False,
                      "distributed.admin.system-monitor.gil.enabled": False,
                      "distributed.nanny.pre-spawn-environ.MALLOC_TRIM_THRESHOLD_": 128 * 1024 * 1024,
                      "distributed.nanny.pre-spawn-environ.MALLOC_ARENA_MAX": 1,
                      "distributed.admin.tick.interval": "1s",
                      "distributed.worker.memory.monitor-interval": "1s",
                      "distributed.admin.system-monitor.interval": "2s"}


def local_client(n_workers: int):
    """``Client(LocalCluster(n_workers, threads_per_worker=1, processes=True))``, all on
    loopback; returns ``(client, cluster)``."""
    from distributed import Client, LocalCluster

    # the scheduler's HTTP status server on a free loopback port (not 8787, which another cluster may hold);
    # one BLAS thread per worker: each worker is one trial at a time on one core, and OpenBLAS's own
    # threads would fight the other worker for it (measured: 1.51x -> 1.67x with 2 workers on 2 cores)
    import dask

    with dask.config.set(WORKER_DASK_CONFIG):  # the nannies hand this config to their workers
        cluster = LocalCluster(n_workers=n_workers, threads_per_worker=1, processes=True, host="127.0.0.1",
                               dashboard_address="127.0.0.1:0", env=dict(WORKER_ENV))
    try:
        return Client(cluster), cluster
    except BaseException:
        cluster.close()
        raise


def check_workers(client) -> int:
    """Refuse workers that cannot import ``ubot`` or run other sources; returns their number."""
    mine = code_version()["sources"]
    try:
        info = client.run(worker_sources)
    except Exception as exc:  # noqa: BLE001 - e.g. ModuleNotFoundError unpickling on a bare worker
        raise RuntimeError(f"the Dask workers cannot run ubot ({type(exc).__name__}: {exc}); install the "
                           "same ubot package and its pinned dependencies (drake==1.51.1) on every worker") from exc
    bad = {addr: i["sources"] for addr, i in info.items() if i["sources"] != mine}
    if bad:
        raise RuntimeError(f"Dask workers run other ubot sources than this driver ({mine}): {bad}; install the "
                           "same ubot on every worker (see the README's 'Sweeps on a Dask cluster')")
    return len(info)


def task_key(sweep: str, first_trial: str, tag: str) -> str:
    """The Dask key of a chunk: ``sweep|<its first trial's key>|<tag of this run>``."""
    return f"{sweep}|{first_trial}|{tag}"


def _chunks(specs: list[TrialSpec], size: int, workers: int = 1) -> list[list[dict]]:
    """Tasks of at most ``size`` trials, shrinking towards the end (guided self-scheduling,
    Polychronopoulos & Kuck 1987): a task takes ``ceil(remaining / (2 workers))`` trials,
    so the last tasks are single trials and no worker idles while another finishes a long
    one (measured on ``table51``, 2 workers, 8 per task and no shrinking: one worker idled
    0.28 s of 2.7)."""
    out, i, n = [], 0, len(specs)
    while i < n:
        k = max(1, min(size, math.ceil((n - i) / (2 * max(workers, 1)))))
        out.append([s.as_dict() for s in specs[i:i + k]])
        i += k
    return out


def run_sweep(name: str, specs: list[TrialSpec], path: str | os.PathLike, *, workers: int | None = None,
              scheduler: str | None = None, client=None, chunk: int | None = None, progress: bool = True,
              on_row=None, log=None, warm_up: bool = True) -> SweepReport:
    """Run the trials of ``specs`` missing from ``path``; see the module docstring.

    Args:
        workers: local worker processes (default: CPU count); 0 runs serially in this process.
        scheduler: address of a running Dask scheduler (``tcp://HOST:PORT``) instead of a LocalCluster.
        client: an existing ``distributed.Client`` (not closed here); overrides both.
        chunk: trials per task (default: the sweep's ``CHUNK``).
        on_row: ``f(row, report)`` after each row is written (tests use it to kill a worker).
        log: ``f(str)`` for notes (default: print to stderr).
    """
    mod = sweep_module(name)
    log = log or (lambda text: print(text, file=sys.stderr, flush=True))
    chunk = int(chunk or getattr(mod, "CHUNK", 1))
    if chunk < 1:
        raise ValueError(f"chunk = {chunk} must be >= 1")
    workers = (os.cpu_count() or 1) if workers is None else int(workers)
    if workers < 0:
        raise ValueError(f"--workers = {workers} must be >= 0 (0: serial)")
    mine = code_version()["sources"]
    start = time.perf_counter()
    with ResultsFile(path, name) as rf:
        report = SweepReport(name, rf.path, len(specs), 0, 0, recovery=rf.recovery,
                             duplicates_skipped=rf.duplicates_skipped)
        if rf.recovery is not None:
            log(f"{rf.path}: {rf.recovery}")
        wanted = {s.key for s in specs}
        report.already_done = sum(1 for k in rf.rows if k in wanted)
        report.other_code_rows = sum(1 for r in rf.rows.values() if r.get("code", {}).get("sources") != mine)
        if report.other_code_rows:
            log(f"{rf.path}: {report.other_code_rows} rows were made by other ubot sources than these ({mine}); "
                "they are kept (each row names its code)")
        todo = [s for s in specs if s.key not in rf.rows]
        if not todo:
            report.wall_s = time.perf_counter() - start
            return report
        configs = list({repr(s.config): s.config for s in todo}.values())
        bar = tqdm(total=len(todo), desc=f"sweep {name}", unit="trial", disable=not progress, file=sys.stderr,
                   smoothing=0.1)

        def take(items: list[dict]) -> None:
            rows = []
            for item in items:
                if "error" in item:
                    report.failed[item["key"]] = item["error"]
                    log(f"sweep {name}: trial {item['key']} failed:\n{item['error']}")
                elif item["code"]["sources"] != mine:
                    report.failed[item["key"]] = f"ran on other ubot sources ({item['code']['sources']})"
                    log(f"sweep {name}: row {item['key']} from pid {item['pid']} on {item['host']} ran other "
                        f"ubot sources ({item['code']['sources']} != {mine}); not written")
                else:
                    rows.append(item)
            for item, written in zip(rows, rf.append_many(rows)):  # one write + fsync for the batch
                if written:
                    report.written += 1
                    if on_row is not None:
                        on_row(item, report)
                else:
                    report.duplicates_skipped += 1
            bar.update(len(items))

        own = None
        try:
            if client is None and scheduler is None and workers == 0:
                if warm_up:
                    warm(name, configs)
                for c in _chunks(todo, chunk):
                    take(run_chunk(name, c))
            else:
                from distributed import as_completed

                if client is None:
                    if scheduler is not None:
                        from distributed import Client

                        client = own = Client(scheduler, timeout="30s")
                        client.wait_for_workers(1, timeout=120)
                    else:
                        client, cluster = local_client(workers)
                        own = (client, cluster)
                n = check_workers(client)
                report.workers = f"{n} Dask worker{'s' * (n != 1)}" + (f" at {scheduler}" if scheduler else "")
                if warm_up:
                    client.run(warm, name, configs)
                chunks = _chunks(todo, chunk, n)
                tag = uuid.uuid4().hex[:8]
                futures = client.map(run_chunk, [name] * len(chunks), chunks, pure=False,
                                     key=[task_key(name, c[0]["key"], tag) for c in chunks])
                index = {f.key: c for f, c in zip(futures, chunks)}
                # every task finished so far is fetched in one gather, not one round trip each
                for batch in as_completed(futures).batches():
                    got = client.gather({f.key: f for f in batch if f.status != "error"}, errors="skip")
                    items = []
                    for fut in batch:
                        if fut.key in got:
                            items.extend(got[fut.key])
                        else:  # e.g. KilledWorker: the chunk's workers kept dying
                            exc = fut.exception()
                            items.extend({"key": s["key"], "error": f"{type(exc).__name__}: {exc}"}
                                         for s in index[fut.key])
                        fut.release()
                    take(items)
        finally:
            bar.close()
            if isinstance(own, tuple):
                own[0].close()
                own[1].close()
            elif own is not None:
                own.close()
        report.wall_s = time.perf_counter() - start
        return report
