"""Largest survivable push, found by bisection (Sec. 3.2.4's low longitudinal impedance).

A push of ``duration`` (0.1 s) at the centre-of-mass height, forward, at ``t_push``; the
robot survives if its pitch stays within :data:`~ubot.diagrams.balancing.FALL_PITCH` of
the set-point until ``t_push + recover`` and has settled back within 5 degrees by then.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, replace

import numpy as np

from .balancing import BalanceScenario, simulate_balance

__all__ = ["PushTrial", "survives_push", "largest_push"]


@dataclass(frozen=True)
class PushTrial:
    force: float
    survived: bool
    max_pitch_error_deg: float
    max_raw_torque: float  # [N m] the largest |torque| the control law asked for, before saturation


def survives_push(base: BalanceScenario, force: float, t_push: float = 0.5, duration: float = 0.1,
                  recover: float = 2.5) -> PushTrial:
    scenario = replace(base, pushes=[(t_push, float(force), duration)], duration=t_push + recover)
    r = simulate_balance(scenario)
    err = np.abs(r.pitch_error)
    late = err[r.t >= scenario.duration - 0.3]
    ok = (not r.fell) and len(late) > 0 and float(np.max(late)) < math.radians(5.0)
    return PushTrial(force, ok, float(np.degrees(np.max(err))), r.largest_unclipped_torque)


def largest_push(base: BalanceScenario, lo: float = 0.0, hi: float = 400.0, tol: float = 2.0,
                 progress=None) -> tuple[float, list[PushTrial]]:
    """Bisection on the push force [N]: returns the largest force survived and the trials."""
    trials = []
    first = survives_push(base, hi)
    trials.append(first)
    if first.survived:
        return hi, trials
    while hi - lo > tol:
        mid = 0.5 * (lo + hi)
        trial = survives_push(base, mid)
        trials.append(trial)
        if progress is not None:
            progress(trial)
        lo, hi = (mid, hi) if trial.survived else (lo, mid)
    return lo, trials
