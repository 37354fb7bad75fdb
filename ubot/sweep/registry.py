"""The sweeps ``ubot sweep NAME`` knows: name -> module.  A new sweep is one entry here
and one module defining

* ``DESCRIPTION`` (first line: the one-line help), ``DEFAULT_TRIALS``, ``CHUNK`` (trials
  per Dask task: many for millisecond trials, 1 for simulations);
* ``SEED_FIELDS``: the config fields a trial's seed derives from (see :mod:`.spec`);
* ``add_arguments(parser)`` and ``configs(args) -> list[dict]`` (the parameter grid);
* ``trial(config, seed) -> dict``: pure, picklable, small JSON record; timings that
  are not reproducible go under the record's ``"volatile"`` key;
* ``plot(rows, path)``: the figure from the results rows;
* optionally ``warm(configs)`` to fill per-process caches.
"""

from __future__ import annotations

import importlib

__all__ = ["SWEEPS", "sweep_module"]

#: name -> module
SWEEPS = {
    "table51": "ubot.sweep.table51",
    "push-survival": "ubot.sweep.push_survival",
    "perception": "ubot.sweep.perception",
    "transitions": "ubot.sweep.transitions",
    "manual-transitions": "ubot.sweep.manual_transitions",
    "recognition": "ubot.sweep.recognition",
    "multi-object": "ubot.sweep.multi_object",
    "turn-radius": "ubot.sweep.turn_radius",
}


def sweep_module(name: str):
    if name not in SWEEPS:
        raise ValueError(f"unknown sweep {name!r}; choose one of {', '.join(sorted(SWEEPS))}")
    return importlib.import_module(SWEEPS[name])
