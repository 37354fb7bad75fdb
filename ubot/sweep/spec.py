"""Trials as data: a key, a config, an index and a seed that depends on nothing else.

A sweep is the product of its parameter grid (a list of config dicts) and ``n_trials``
indices.  Each trial's seed comes from ``numpy.random.SeedSequence(root_seed,
spawn_key=...)`` with the spawn key a SHA-256 of the trial's *seed key* (the config
fields the sweep names in ``SEED_FIELDS`` plus the index), so it is the same whichever
process, worker or machine runs the trial, and whatever else is in the sweep.  Leaving a
field out of ``SEED_FIELDS`` pairs trials across it (common random numbers): Table 5.1's
ABP and random policy meet the same object, start node and world for each index.
"""

from __future__ import annotations

import hashlib
import itertools
import json
import math
from dataclasses import dataclass

import numpy as np

__all__ = ["TrialSpec", "trial_key", "trial_seed", "trial_specs", "grid"]


@dataclass(frozen=True)
class TrialSpec:
    key: str  # unique within a results file: "seed=0/size=30/method=abp/trial=3"
    config: dict
    trial: int
    seed: int  # derived, < 2**63

    def as_dict(self) -> dict:
        return {"key": self.key, "config": self.config, "trial": self.trial, "seed": self.seed}


def _fmt(value) -> str:
    if isinstance(value, float):
        return repr(value)
    if isinstance(value, (str, int, bool)) or value is None:
        return str(value)
    return json.dumps(value, sort_keys=True, separators=(",", ":"))


def _check_config(config: dict) -> None:
    for name, value in config.items():
        if not isinstance(name, str) or not name or "/" in name or "=" in name:
            raise ValueError(f"sweep config field {name!r}: names are non-empty strings without '/' or '='")
        if isinstance(value, float) and not math.isfinite(value):
            raise ValueError(f"sweep config field {name!r} = {value!r} must be finite")
        json.dumps(value)  # a TypeError here names the value that is not JSON


def trial_key(root_seed: int, config: dict, trial: int) -> str:
    """``seed=S/<field>=<value>/.../trial=I`` with the config's fields in their given order."""
    return "/".join([f"seed={root_seed}", *(f"{k}={_fmt(v)}" for k, v in config.items()), f"trial={trial}"])


def trial_seed(root_seed: int, seed_key: str) -> int:
    """A 63-bit seed from ``SeedSequence(root_seed, spawn_key=sha256(seed_key))``."""
    digest = hashlib.sha256(seed_key.encode()).digest()
    spawn_key = tuple(int.from_bytes(digest[i:i + 4], "little") for i in range(0, 16, 4))
    state = np.random.SeedSequence(int(root_seed), spawn_key=spawn_key).generate_state(1, np.uint64)
    return int(state[0] >> np.uint64(1))


def trial_specs(configs: list[dict], n_trials: int, root_seed: int, seed_fields: tuple[str, ...] | None = None
                ) -> list[TrialSpec]:
    """Every (config, trial index) pair; ``seed_fields`` None means every config field."""
    if not (isinstance(n_trials, int) and n_trials >= 1):
        raise ValueError(f"trials = {n_trials!r} must be an integer >= 1")
    if not (isinstance(root_seed, int) and root_seed >= 0):
        raise ValueError(f"seed = {root_seed!r} must be an integer >= 0")
    specs, seen = [], set()
    for config in configs:
        _check_config(config)
        fields = list(config) if seed_fields is None else list(seed_fields)
        missing = [f for f in fields if f not in config]
        if missing:
            raise ValueError(f"seed fields {missing} are not in the sweep config {config}")
        for i in range(n_trials):
            key = trial_key(root_seed, config, i)
            if key in seen:
                raise ValueError(f"sweep lists the trial {key!r} twice: its parameter grid repeats a config")
            seen.add(key)
            seed_key = "/".join([*(f"{f}={_fmt(config[f])}" for f in fields), f"trial={i}"])
            specs.append(TrialSpec(key, dict(config), i, trial_seed(root_seed, seed_key)))
    return specs


def grid(**axes) -> list[dict]:
    """The product of named axes, in the order given: ``grid(size=[30, 60], method=['abp'])``."""
    for name, values in axes.items():
        if not len(values):
            raise ValueError(f"sweep axis {name!r} is empty")
    return [dict(zip(axes, combo)) for combo in itertools.product(*axes.values())]
