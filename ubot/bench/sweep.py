"""Sweep throughput: the ``table51`` sweep serially, on 1 and on 2 local Dask workers.

Each run (median of ``--repeats``, interleaved with serial runs) writes its rows to a fresh results file (flushed and fsynced per row, as in
``ubot sweep``) after the model sets are compiled in every process, so the figures are
trial throughput, not start-up.  ``identical_records`` is 1 if the three runs' stable
fields (key, config, seed, record) agree bit for bit.  Scheduler overhead per trial =
(1-worker wall time - the trials' own wall times) / trials, beside the same for the serial
path (the results file's write and fsync alone).  Goal: >= 1.7x with 2 workers on
2 cores; on a machine shared with other jobs the speedup is bounded by the idle cores,
so the 1-minute load average is reported beside it.

The ceiling the hardware sets: the same trials split over two plain processes
(``multiprocessing``, no Dask, no results file, single-threaded BLAS like the workers),
warmed the same way, beside one such process (the serial path may use a second BLAS
thread: 14.1 vs 15.7 ms per trial measured).  On this 2-vCPU
machine a trial of ``table51`` (numpy on small arrays, cache-bound) runs slower when another
runs beside it, so even two bare processes stay well below 2x; ``dask_vs_bare`` is the
share of that ceiling the Dask path keeps.  Beneath both: a pure-Python integer loop (no numpy,
no memory traffic) in two processes against one, what the two vCPUs give independent jobs at all
(session 20, this VM idle: 1.21-1.56x).
"""

from __future__ import annotations

import argparse
import os
import statistics
import tempfile
import time
from pathlib import Path

from . import BenchResult

DESCRIPTION = __doc__
KEYS = {
    "trials": "trials per run (|M| in 30, 60, 120 x random/ABP x --trials)",
    "chunk": "trials per Dask task",
    "trials_per_s_serial": "serial path (this process) [trials/s]",
    "trials_per_s_1_worker": "1 local Dask worker [trials/s]",
    "trials_per_s_2_workers": "2 local Dask workers [trials/s]",
    "trials_per_s_2_workers_chunk_1": "2 workers, one trial per task [trials/s]",
    "trials_per_s_2_processes_bare": "the trials split over 2 plain processes, no Dask, no file [trials/s]",
    "speedup_2_processes_bare": "2 bare processes / serial throughput: the ceiling of this machine",
    "dask_vs_bare": "2 Dask workers / 2 bare processes throughput",
    "trials_per_s_1_process_bare": "the trials in 1 plain process with single-threaded BLAS, as a worker has [trials/s]",
    "speedup_2_vs_1_process_bare": "2 bare processes / 1 bare process: the hardware's own scaling",
    "speedup_2_processes_cpu_loop": "a pure-Python integer loop (no numpy, no memory traffic) in 2 vs 1 plain "
                                    "processes: what the CPUs give two independent jobs, the ceiling of any engine",
    "speedup_2_workers": "2 workers / serial throughput (goal >= 1.7)",
    "speedup_2_vs_1_worker": "2 workers / 1 worker throughput",
    "scaling_efficiency": "2-worker throughput / (2 x 1-worker throughput)",
    "overhead_ms_per_trial": "1 worker: (wall time - time inside the trials) / trials: scheduler, transport, "
                             "writing [ms]",
    "serial_outside_trials_ms_per_trial": "serial: (wall time - time inside the trials) / trials: writing the "
                                          "row, fsync [ms]",
    "trial_mean_ms": "mean wall time of one trial where it ran, serial [ms]",
    "cluster_start_s": "LocalCluster(2 workers) + Client start-up, workers registered [s]",
    "repeats": "runs of each path (figures: the median wall time)",
    "identical_records": "1 if serial, 1-worker and 2-worker records are bit-identical",
    "load_1min_before": "1-minute load average before the runs (other jobs on the machine)",
    "load_1min_after": "1-minute load average after the runs",
    "cpu_count": "CPUs of this machine",
}


def add_arguments(parser) -> None:
    parser.add_argument("--trials", type=int, default=40, help="trials per (|M|, method) (default 40: 240 in all)")
    parser.add_argument("--chunk", type=int, default=None, help="trials per Dask task (default: the sweep's)")
    parser.add_argument("--seed", type=int, default=0, help="root seed (default 0)")
    parser.add_argument("--repeats", type=int, default=3, help="runs of each path; the median wall time counts "
                                                               "(default 3)")


def _bare_warm(configs: list[dict]) -> None:
    from ..sweep.worker import warm

    warm("table51", configs)


def _bare_chunk(specs: list[dict]) -> float:
    from ..sweep.worker import run_chunk

    start = time.perf_counter()
    run_chunk("table51", specs)
    return time.perf_counter() - start


def _bare_processes(specs: list[dict], configs: list[dict], n: int = 2) -> float:
    """Wall time [s] of the trials dealt alternately to ``n`` warmed plain processes."""
    import multiprocessing

    from ..sweep.driver import WORKER_ENV

    ctx = multiprocessing.get_context("spawn")
    saved = {k: os.environ.get(k) for k in WORKER_ENV}
    os.environ.update(WORKER_ENV)  # the same single-threaded BLAS as the Dask workers
    try:
        with ctx.Pool(n, initializer=_bare_warm, initargs=(configs,)) as pool:
            pool.map(_bare_chunk, [[]] * n, chunksize=1)  # all started and warm before the clock
            start = time.perf_counter()
            pool.map(_bare_chunk, [specs[i::n] for i in range(n)], chunksize=1)
            return time.perf_counter() - start
    finally:
        for k, v in saved.items():
            if v is None:
                os.environ.pop(k, None)
            else:
                os.environ[k] = v


def _cpu_loop(n: int) -> int:
    s = 0
    for i in range(n):
        s += (i * i) % 7
    return s


def _cpu_loop_speedup(n: int = 3_000_000) -> float:
    """Throughput of 2 spawned processes over 1 on the same pure-Python jobs (two per process)."""
    import multiprocessing

    ctx = multiprocessing.get_context("spawn")
    rate = {}
    for procs in (1, 2):
        with ctx.Pool(procs) as pool:
            pool.map(_cpu_loop, [1000] * procs)  # started before the clock
            start = time.perf_counter()
            pool.map(_cpu_loop, [n] * (2 * procs), chunksize=1)
            rate[procs] = 2 * procs / (time.perf_counter() - start)
    return rate[2] / rate[1]


def run(args) -> BenchResult:
    from ..sweep import read_rows, run_sweep, specs_for, stable
    from ..sweep import table51
    from ..sweep.driver import local_client
    from ..sweep.worker import warm

    if args.trials < 1 or args.repeats < 1:
        raise ValueError(f"--trials ({args.trials}) and --repeats ({args.repeats}) must be >= 1")
    ns = argparse.Namespace(trials=args.trials, seed=args.seed, sizes=list(table51.SIZES),
                            methods=list(table51.METHODS), max_actions=30, model_seed=0)
    specs = specs_for("table51", ns)
    configs = table51.configs(ns)
    chunk = int(args.chunk or table51.CHUNK)
    n = len(specs)
    figures = {"trials": float(n), "chunk": float(chunk), "repeats": float(args.repeats), "cpu_count": float(os.cpu_count() or 1),
               "load_1min_before": os.getloadavg()[0]}
    walls, stables, outside = {}, {}, {}  # outside: wall time not spent inside trials
    with tempfile.TemporaryDirectory(prefix="ubot-bench-sweep-") as tmp:
        def once(label, rep, **kw):
            path = Path(tmp) / f"{label}-{rep}.jsonl"
            start = time.perf_counter()
            report = run_sweep("table51", specs, path, progress=False, chunk=kw.pop("chunk_", chunk), **kw)
            wall = time.perf_counter() - start
            walls.setdefault(label, []).append(wall)
            if not report.complete or report.failed:
                raise RuntimeError(f"bench sweep: the {label} run did not complete: {report.summary()}")
            rows = read_rows(path)
            outside.setdefault(label, []).append(wall - sum(r["wall_s"] for r in rows))
            stables.setdefault(label, []).append({r["key"]: stable(r) for r in rows})
            return rows

        table51.warm(configs)
        trial_ms = []
        dicts = [sp.as_dict() for sp in specs]
        bare, bare1, loop = [], [], []
        for rep in range(args.repeats):  # interleaved: a burst of other load hits every path alike
            loop.append(_cpu_loop_speedup())
            # serial with no cluster alive (a live Client's thread would take the GIL from the trials)
            serial_rows = once("serial", rep, workers=0)
            trial_ms.append(1e3 * sum(r["wall_s"] for r in serial_rows) / n)
            bare.append(_bare_processes(dicts, configs, 2))
            bare1.append(_bare_processes(dicts, configs, 1))
            for w in (1, 2):  # one cluster at a time, started and warmed before the clock
                start = time.perf_counter()
                client, cluster = local_client(w)
                try:
                    client.wait_for_workers(w, timeout=120)
                    if w == 2:
                        figures.setdefault("cluster_start_s", time.perf_counter() - start)
                    client.run(warm, "table51", configs)
                    once(f"{w}_worker", rep, client=client)
                    if w == 2:
                        once("2_worker_chunk_1", rep, client=client, chunk_=1)
                finally:
                    client.close()
                    cluster.close()
    figures["trial_mean_ms"] = statistics.median(trial_ms)
    walls = {k: statistics.median(v) for k, v in walls.items()}
    figures["load_1min_after"] = os.getloadavg()[0]
    figures["trials_per_s_serial"] = n / walls["serial"]
    figures["trials_per_s_1_worker"] = n / walls["1_worker"]
    figures["trials_per_s_2_workers"] = n / walls["2_worker"]
    figures["trials_per_s_2_workers_chunk_1"] = n / walls["2_worker_chunk_1"]
    figures["trials_per_s_2_processes_bare"] = n / statistics.median(bare)
    figures["trials_per_s_1_process_bare"] = n / statistics.median(bare1)
    figures["speedup_2_vs_1_process_bare"] = figures["trials_per_s_2_processes_bare"] / figures["trials_per_s_1_process_bare"]
    figures["speedup_2_processes_cpu_loop"] = statistics.median(loop)
    figures["speedup_2_workers"] = figures["trials_per_s_2_workers"] / figures["trials_per_s_serial"]
    figures["speedup_2_processes_bare"] = figures["trials_per_s_2_processes_bare"] / figures["trials_per_s_serial"]
    figures["dask_vs_bare"] = figures["trials_per_s_2_workers"] / figures["trials_per_s_2_processes_bare"]
    figures["speedup_2_vs_1_worker"] = figures["trials_per_s_2_workers"] / figures["trials_per_s_1_worker"]
    figures["scaling_efficiency"] = figures["speedup_2_vs_1_worker"] / 2
    figures["overhead_ms_per_trial"] = 1e3 * statistics.median(outside["1_worker"]) / n
    figures["serial_outside_trials_ms_per_trial"] = 1e3 * statistics.median(outside["serial"]) / n
    ref = stables["serial"][0]
    same = {k: all(x == ref for x in v) for k, v in stables.items()}
    figures["identical_records"] = float(all(same.values()))
    rows = [[label.replace("_", " "), walls[label], n / walls[label],
             (n / walls[label]) / figures["trials_per_s_serial"], "yes" if same[label] else "NO"]
            for label in ("serial", "1_worker", "2_worker", "2_worker_chunk_1")]
    rows.append(["1 bare process", statistics.median(bare1), figures["trials_per_s_1_process_bare"],
                 figures["trials_per_s_1_process_bare"] / figures["trials_per_s_serial"], "(not compared)"])
    rows.append(["2 bare processes", statistics.median(bare), figures["trials_per_s_2_processes_bare"],
                 figures["speedup_2_processes_bare"], "(not compared)"])
    notes = [f"speedup with 2 workers: {figures['speedup_2_workers']:.2f}x over serial (goal >= 1.7), "
             f"{figures['speedup_2_vs_1_worker']:.2f}x over 1 worker, {figures['dask_vs_bare']:.2f} of two bare "
             f"processes ({figures['speedup_2_processes_bare']:.2f}x serial: this machine's ceiling; a pure-Python loop "
             f"gains {figures['speedup_2_processes_cpu_loop']:.2f}x from a second process); time outside the trials "
             f"{figures['overhead_ms_per_trial']:.2f} ms per trial with 1 worker at {chunk} trials per task, "
             f"{figures['serial_outside_trials_ms_per_trial']:.2f} ms serial (writing + fsync); "
             f"load average {figures['load_1min_before']:.2f} -> {figures['load_1min_after']:.2f} "
             f"on {figures['cpu_count']:.0f} CPUs (other jobs take cores from the workers)"]
    return BenchResult(["run", "wall [s]", "trials/s", "vs serial", "records = serial"], rows, figures, notes)
