"""What runs on a worker (or in the driver, on the serial path): a chunk of trials in,
finished rows out.  Only names and small dicts travel; the sweep's module is imported
where the trial runs, and any Drake object is built inside the trial."""

from __future__ import annotations

import datetime
import json
import os
import socket
import time
import traceback

from .provenance import code_version
from .registry import sweep_module

__all__ = ["run_trial", "run_chunk", "worker_sources", "warm"]


def run_trial(sweep: str, spec: dict) -> dict:
    """One row: the sweep's ``trial(config, seed)`` record plus where, when and how long."""
    mod = sweep_module(sweep)
    start = time.perf_counter()
    record = mod.trial(dict(spec["config"]), int(spec["seed"]))
    wall = time.perf_counter() - start
    if not isinstance(record, dict):
        raise TypeError(f"sweep {sweep}: trial {spec['key']!r} returned {type(record).__name__}, not a dict")
    record = dict(record)
    volatile = record.pop("volatile", {})
    try:
        json.dumps(record, allow_nan=False)
    except (TypeError, ValueError) as exc:
        raise ValueError(f"sweep {sweep}: trial {spec['key']!r} returned a record that is not strict JSON "
                         f"({exc}): {record!r}") from None
    return {"key": spec["key"], "sweep": sweep, "config": spec["config"], "trial": spec["trial"],
            "seed": spec["seed"], "record": record, "code": code_version(), "wall_s": wall,
            "host": socket.gethostname(), "pid": os.getpid(),
            "finished_utc": datetime.datetime.now(datetime.timezone.utc).isoformat(timespec="milliseconds"),
            "volatile": volatile}


def run_chunk(sweep: str, specs: list[dict]) -> list[dict]:
    """:func:`run_trial` for each spec, in order (one Dask task).  A trial that raises
    gives ``{"key": ..., "error": <traceback>}`` instead of a row, so one bad trial does
    not take its chunk's others with it (and is not written: the next run tries it again)."""
    out = []
    for spec in specs:
        try:
            out.append(run_trial(sweep, spec))
        except Exception:  # noqa: BLE001 - reported to the driver with its traceback
            out.append({"key": spec["key"], "error": traceback.format_exc()})
    return out


def worker_sources() -> dict:
    """This process's code version and pid (the driver checks every worker's against its own)."""
    return {**code_version(), "pid": os.getpid()}


def warm(sweep: str, configs: list[dict]) -> int:
    """Let the sweep prepare caches (e.g. compiled model sets) before timing starts."""
    hook = getattr(sweep_module(sweep), "warm", None)
    if hook is not None:
        hook(configs)
    return os.getpid()
