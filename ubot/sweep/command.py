"""``ubot sweep NAME`` and ``ubot plot NAME``: argument parsing and the two commands."""

from __future__ import annotations

import argparse
import os
import sys
from pathlib import Path

from .registry import SWEEPS, sweep_module

__all__ = ["add_sweep_parsers", "add_plot_parsers", "cmd_sweep", "cmd_plot", "DEFAULT_OUT"]

DEFAULT_OUT = "out/sweeps"


def _help(doc: str) -> str:
    """A docstring's first sentence as argparse help (which %-formats it)."""
    first = " ".join(doc.strip().split("\n\n")[0].split())
    import re

    # a sentence ends at ". " before a capital letter: "(Sec. 5.3.1)" is not an end
    return re.split(r"(?<!Sec)(?<!Eq)(?<!Fig)\.\s+(?=[A-Z])", first)[0].rstrip(".").replace("%", "%%")


def add_sweep_parsers(parser: argparse.ArgumentParser) -> None:
    sub = parser.add_subparsers(dest="sweep", metavar="NAME", required=True)
    for name in SWEEPS:
        mod = sweep_module(name)
        p = sub.add_parser(name, help=_help(mod.DESCRIPTION), description=mod.DESCRIPTION,
                           formatter_class=argparse.RawDescriptionHelpFormatter)
        p.add_argument("--workers", type=int, default=None, metavar="N",
                       help=f"local Dask worker processes (default: the CPU count, {os.cpu_count()}); "
                            "0 runs serially in this process")
        p.add_argument("--serial", action="store_true", help="same as --workers 0")
        p.add_argument("--scheduler", metavar="ADDR", help="a running Dask scheduler, e.g. tcp://HOST:8786, "
                                                          "instead of a local cluster")
        p.add_argument("--trials", type=int, default=mod.DEFAULT_TRIALS,
                       help=f"trials per parameter combination (default {mod.DEFAULT_TRIALS})")
        p.add_argument("--seed", type=int, default=0, help="root seed (default 0); each trial's seed derives "
                                                           "from it and the trial's key")
        p.add_argument("--out", default=DEFAULT_OUT, metavar="DIR",
                       help=f"results go to DIR/{name}.jsonl (default {DEFAULT_OUT}); re-running resumes")
        p.add_argument("--chunk", type=int, default=None, metavar="K",
                       help=f"trials per Dask task (default {mod.CHUNK})")
        p.add_argument("--no-progress", action="store_true", help="no progress bar")
        mod.add_arguments(p)


def cmd_sweep(args) -> int:
    from . import specs_for
    from .driver import run_sweep

    specs = specs_for(args.sweep, args)
    path = Path(args.out) / f"{args.sweep}.jsonl"
    workers = 0 if args.serial else args.workers
    if args.serial and args.scheduler:
        raise ValueError("--serial and --scheduler exclude each other")
    try:
        report = run_sweep(args.sweep, specs, path, workers=workers, scheduler=args.scheduler, chunk=args.chunk,
                           progress=not args.no_progress)
    except RuntimeError as exc:  # workers that cannot run these sources, a scheduler that cannot be reached
        print(f"ubot sweep {args.sweep}: error: {exc}", file=sys.stderr)
        return 2
    print(report.summary())
    print(f"plot it: ubot plot {args.sweep} --results {path}")
    return 0 if report.complete else 1


def add_plot_parsers(parser: argparse.ArgumentParser) -> None:
    sub = parser.add_subparsers(dest="plot", metavar="NAME", required=True)
    for name in SWEEPS:
        mod = sweep_module(name)
        p = sub.add_parser(name, help=_help(mod.plot.__doc__ or name), description=mod.plot.__doc__)
        p.add_argument("--results", default=f"{DEFAULT_OUT}/{name}.jsonl", metavar="FILE",
                       help=f"results file (default {DEFAULT_OUT}/{name}.jsonl)")
        p.add_argument("-o", "--output", default=None, metavar="OUT.png|svg",
                       help="figure to write (default: the results file's name with .png)")
        p.add_argument("--seed", type=int, default=None, help="only the rows of this root seed")


def cmd_plot(args) -> int:
    from .results import read_rows

    mod = sweep_module(args.plot)
    rows = read_rows(args.results, sweep=args.plot)
    if args.seed is not None:
        rows = [r for r in rows if r["key"].startswith(f"seed={args.seed}/")]
    if not rows:
        raise ValueError(f"{args.results}: no rows of sweep {args.plot}"
                         + ("" if args.seed is None else f" with seed {args.seed}"))
    out = Path(args.output) if args.output else Path(args.results).with_suffix(".png")
    figures = mod.plot(rows, out)
    print(f"wrote {out} ({len(rows)} trials)")
    for k, v in (figures or {}).items():
        print(f"  {k}: {v:.4g}" if isinstance(v, float) else f"  {k}: {v}")
    return 0
