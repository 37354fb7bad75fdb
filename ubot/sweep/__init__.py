"""Seeded sweeps on Dask: many pure trials, one append-only results file, plots.

A sweep (``registry.SWEEPS``) is a parameter grid times ``--trials`` indices; each
trial is a pure function of (config, seed) returning a small record (``spec``), run on
Dask workers or serially (``worker``, ``driver``), its row appended, flushed and fsynced
to a JSON-lines file that a re-run resumes from (``results``), with the code that made
it (``provenance``).  ``stats`` has the intervals the plots draw.

Layering: above ``belief`` and ``diagrams`` (trials call them), below ``bench`` and
``cli``.
"""

from .driver import SweepReport, run_sweep
from .registry import SWEEPS, sweep_module
from .results import STABLE_FIELDS, VOLATILE_FIELDS, ResultsFile, read_rows, stable
from .spec import TrialSpec, trial_specs

__all__ = ["SWEEPS", "sweep_module", "run_sweep", "SweepReport", "ResultsFile", "read_rows", "stable",
           "STABLE_FIELDS", "VOLATILE_FIELDS", "TrialSpec", "trial_specs", "specs_for", "completed_rows"]


def specs_for(name: str, args) -> list[TrialSpec]:
    """The trials of sweep ``name`` for parsed arguments (``--trials``, ``--seed`` and the sweep's own)."""
    mod = sweep_module(name)
    return trial_specs(mod.configs(args), args.trials, args.seed, mod.SEED_FIELDS)


def completed_rows(name: str, args, results, workers: int | None) -> tuple[list[dict], SweepReport]:
    """Run (or resume) sweep ``name``'s trials for ``args`` into ``results`` and return the rows of
    exactly those trials; a trial that failed to run raises, naming how many (re-run to retry)."""
    specs = specs_for(name, args)
    report = run_sweep(name, specs, results, workers=workers)
    if not report.complete:
        raise RuntimeError(f"bench {name}: {len(report.failed)} trials failed to run; re-run to retry "
                           f"({report.summary()})")
    wanted = {s.key for s in specs}
    return [r for r in read_rows(results, sweep=name) if r["key"] in wanted], report
