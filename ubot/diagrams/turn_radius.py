"""The smallest turn radius uBot-6 can scoot in the contact simulation, per body height
(Fig. 3.18, Sec. 3.3.2.2).

:func:`ubot.systems.scooting.min_turn_radius` is the kinematic bound: the tightest
Ackermann turn whose steering errors the arms can null within their joint limits
(``STEERING_LIMITS``).  The physics can refuse a turn the kinematics allows: a steered
forearm rolls down onto the floor, or at the lowest heights the base itself scrapes.
:func:`driven_min_turn_radius` therefore bisects on the commanded radius with
:func:`~ubot.diagrams.scooting.simulate_scoot`, from the kinematic bound up to ``r_max``:

* a turn **holds** when the robot covers at least ``PROGRESS`` of the distance it was
  commanded, its fitted path radius is within ``RADIUS_TOL`` of the commanded one, and no
  body but the four wheels touches the floor at the end;
* the turns are assumed to get easier as the radius grows (the arms steer less), so the
  bisection returns the smallest holding radius to within ``tol`` -- or ``inf`` when even
  ``r_max`` (or driving straight, at the lowest heights) fails, with the reason.

Thesis: 1.2 m at the lowest body height, 0.68 m at the highest (Sec. 3.3.2.2; Fig. 3.18
plots the curve between, which the text does not tabulate).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

from ..plant.build import UbotModel
from ..systems.scooting import min_turn_radius
from .scooting import ScootResult, simulate_scoot

__all__ = ["TurnTest", "TurnRadius", "try_turn", "driven_min_turn_radius", "THESIS_RMIN", "PROGRESS",
           "RADIUS_TOL"]

#: (body height [m], R_min [m]) stated in Sec. 3.3.2.2 (the ends of Fig. 3.18)
THESIS_RMIN = ((0.24, 1.2), (0.46, 0.68))
PROGRESS = 0.6  # share of the commanded distance a holding turn covers
RADIUS_TOL = 0.15  # relative error of the fitted path radius of a holding turn


@dataclass(frozen=True)
class TurnTest:
    """One scooting simulation at a commanded radius and what it showed."""
    radius: float  # commanded [m] (inf: straight)
    holds: bool
    reason: str  # "" when it holds
    fitted_radius: float
    distance: float  # driven [m]
    heading_change_deg: float
    floor_contacts: dict


@dataclass
class TurnRadius:
    """R_min at one body height: the kinematic bound and the driven one (Fig. 3.18)."""
    body_height: float
    speed: float
    kinematic: float  # [m], joint limits only
    driven: float  # [m], inf if no turn holds up to r_max
    reason: str  # why the next tighter radius failed (or why none held)
    tests: list[TurnTest] = field(default_factory=list)


def try_turn(variant: str, body_height: float, radius: float, speed: float, duration: float) -> TurnTest:
    """Scoot for ``duration`` at ``radius`` and judge the turn (see the module docstring)."""
    r: ScootResult = simulate_scoot(variant, body_height=body_height, speed=speed, radius=radius,
                                    duration=duration)
    fitted = r.fitted_radius() if not math.isinf(radius) else math.inf
    wanted = speed * (r.t[-1] - r.t[0])
    reasons = []
    if r.distance < PROGRESS * wanted:
        reasons.append(f"drove {r.distance:.2f} of {wanted:.2f} m")
    if not math.isinf(radius) and abs(fitted - radius) > RADIUS_TOL * radius:
        reasons.append(f"path radius {fitted:.2f} m, not {radius:.2f}")
    if r.floor_contacts:
        reasons.append("on the floor: " + ", ".join(f"{k} {v:.0f} N" for k, v in sorted(r.floor_contacts.items())))
    return TurnTest(radius, not reasons, "; ".join(reasons), fitted, r.distance, r.heading_change_deg,
                    dict(r.floor_contacts))


def driven_min_turn_radius(model: UbotModel, body_height: float, speed: float = 0.5, r_max: float = 4.0,
                           tol: float = 0.05, turn_deg: float = 60.0) -> TurnRadius:
    """Bisect the smallest radius in [kinematic R_min, ``r_max``] that holds, to ``tol`` [m].
    Each test drives an arc of ``turn_deg`` (at least 3 s, at most 12 s simulated)."""
    if not 0.05 <= speed <= 1.8:
        raise ValueError(f"speed = {speed} m/s: scooting speeds are in [0.05, 1.8] (Sec. 3.3.2.3)")
    if not tol > 0 or not r_max > 0:
        raise ValueError(f"tol = {tol} m and r_max = {r_max} m must be > 0")
    kin = min_turn_radius(model, body_height)
    out = TurnRadius(body_height, speed, kin, math.inf, "")

    def run(radius: float) -> TurnTest:
        arc = radius * math.radians(turn_deg) if not math.isinf(radius) else 1.5
        t = try_turn(model.variant, body_height, radius, speed, min(max(arc / speed, 3.0), 12.0))
        out.tests.append(t)
        return t

    lo = kin
    if math.isinf(lo) or lo > r_max:
        straight = run(math.inf)
        out.reason = (f"no turn within the joint limits up to {r_max} m"
                      + ("" if straight.holds else f"; straight: {straight.reason}"))
        return out
    first = run(lo)
    if first.holds:  # the joint limits bind, not the floor
        out.driven, out.reason = lo, "joint limits (the kinematic bound holds)"
        return out
    top = run(r_max)
    if not top.holds:
        straight = run(math.inf)
        out.reason = f"{r_max} m: {top.reason}" + ("" if straight.holds else f"; straight: {straight.reason}")
        return out
    fail, hi = first, r_max
    while hi - lo > tol:
        mid = 0.5 * (lo + hi)
        t = run(mid)
        if t.holds:
            hi = mid
        else:
            lo, fail = mid, t
    out.driven, out.reason = hi, f"{fail.radius:.2f} m: {fail.reason}"
    return out
