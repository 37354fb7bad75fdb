"""Benchmarks: ``ubot bench NAME`` prints a table; ``--json FILE`` writes the same figures.

Each benchmark module defines ``DESCRIPTION``, ``KEYS`` (JSON key -> meaning, shown in
its ``--help``), ``add_arguments(parser)`` and ``run(args) -> BenchResult``.
"""

from __future__ import annotations

import argparse
import importlib
import json
import math
from dataclasses import dataclass, field

from ..argtypes import output_file

__all__ = ["BENCHMARKS", "BenchResult", "add_bench_parsers", "run_benchmark", "format_table"]

#: name -> module under ubot.bench
BENCHMARKS = {"plant": "ubot.bench.plant", "balance": "ubot.bench.balance", "abp": "ubot.bench.abp", "pomdp": "ubot.bench.pomdp",
              "navigation": "ubot.bench.navigation", "postures": "ubot.bench.postures",
              "perception": "ubot.bench.perception",
              "skills": "ubot.bench.skills",
              "recognition": "ubot.bench.recognition",
              "multi-object": "ubot.bench.multi_object",
              "fuzz": "ubot.bench.fuzz",
              "sweep": "ubot.bench.sweep",
              "mobility": "ubot.bench.mobility"}


@dataclass
class BenchResult:
    columns: list[str]
    rows: list[list]
    figures: dict[str, float] = field(default_factory=dict)
    notes: list[str] = field(default_factory=list)


def _module(name: str):
    return importlib.import_module(BENCHMARKS[name])


def add_bench_parsers(parser: argparse.ArgumentParser) -> None:
    sub = parser.add_subparsers(dest="bench", metavar="NAME", required=True)
    for name in BENCHMARKS:
        mod = _module(name)
        keys = "\n".join(f"  {k:<28} {v}" for k, v in mod.KEYS.items())
        p = sub.add_parser(name, help=mod.DESCRIPTION.splitlines()[0],
                           description=mod.DESCRIPTION, epilog=f"JSON keys (--json FILE):\n{keys}",
                           formatter_class=argparse.RawDescriptionHelpFormatter)
        p.add_argument("--json", type=output_file, metavar="FILE",
                       help="also write the figures as one flat JSON object")
        mod.add_arguments(p)


def format_table(columns: list[str], rows: list[list]) -> str:
    def cell(v):
        if isinstance(v, float):
            return f"{v:.4g}" if abs(v) < 1e5 else f"{v:,.0f}"
        return str(v)

    cells = [[cell(v) for v in row] for row in rows]
    widths = [max(len(c), *(len(r[i]) for r in cells)) for i, c in enumerate(columns)]
    numeric = [all(isinstance(row[i], (int, float)) for row in rows) for i in range(len(columns))]
    line = "  ".join(c.rjust(w) if n else c.ljust(w) for c, w, n in zip(columns, widths, numeric))
    sep = "  ".join("-" * w for w in widths)
    body = ["  ".join(v.rjust(w) if n else v.ljust(w) for v, w, n in zip(r, widths, numeric)) for r in cells]
    return "\n".join([line, sep, *body])


def run_benchmark(args) -> int:
    from ..fileio import atomic_write_text

    mod = _module(args.bench)
    result: BenchResult = mod.run(args)
    missing = set(mod.KEYS) - set(result.figures) - set(getattr(mod, "optional_keys", lambda a: set())(args))
    extra = set(result.figures) - set(mod.KEYS)
    if missing or extra:
        raise RuntimeError(f"bench {args.bench}: figures do not match the documented keys "
                           f"(missing {sorted(missing)}, undocumented {sorted(extra)})")
    bad = {k: v for k, v in result.figures.items() if not (isinstance(v, (int, float)) and math.isfinite(v))}
    if bad:
        raise RuntimeError(f"bench {args.bench}: non-finite figures {bad}")
    print(format_table(result.columns, result.rows))
    for note in result.notes:
        print(note)
    if args.json:
        path = atomic_write_text(args.json, json.dumps(result.figures, indent=2, sort_keys=True) + "\n")
        print(f"wrote {path}")
    return 0
