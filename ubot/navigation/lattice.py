"""The state lattice and its motion primitives (Sec. 6.2.3.1, Table 6.1).

States: cell (x, y) on the world's 4 cm grid, one of 36 headings (10 degrees), posture
0 = balancing or 1 = low prone.  Primitives are generated as data and validated:

* drive 0.3 m forward: straight and arcs.  Balancing any radius (heading change up to
  +-30 degrees over the 0.3 m), prone only radii >= R_min = 1.2 m (Sec. 3.3.2.2): with 10
  degree headings that is a change of at most one heading (R = 1.72 m).

  A known contradiction, kept for now: 1.2 m is the thesis's radius at the lowest body
  height, but this project's plant cannot scoot at H = 0.24 m at all (its base rests on
  the floor, measured by :mod:`ubot.diagrams.turn_radius`); in the contact simulation the
  tightest turn that holds is 1.70 m at H = 0.26 m, 1.30 m at 0.30 m (the height the
  transitions and Fig. 6.1's executed crossings use) and 0.53 m at 0.46 m.  So the
  lattice's prone arcs (1.72 m) are drivable from H = 0.26 m up, not in the lowest stance
  the 0.48 s / 0.3 m cost of Table 6.1 assumes.
* drive 0.1 m backward (straight);
* rotate in place (balancing only): 0.3 rad rounded to lattice headings (2 x 10
  degrees), costed proportionally at 0.5 s per 0.3 rad;
* the posture transitions (in place).

Every primitive ends on a lattice state (its end point is snapped to a cell); the cells
it sweeps are listed so a planner can collision-check them in the map of its posture.
Costs are times (Table 6.1): 0.3 m takes 0.48 s prone and 0.60 s balancing; balancing ->
low prone 19.0 s, low prone -> balancing 18.3 s.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

__all__ = ["N_HEADINGS", "BALANCING", "PRONE", "COSTS", "Primitive", "PrimitiveSet", "make_primitives",
           "validate_primitives", "PrimitiveError", "TRANSITION_COST"]

N_HEADINGS = 36
BALANCING, PRONE = 0, 1
POSTURE_NAMES = ("balancing", "prone")
#: Table 6.1
COSTS = {"drive_0.3_prone": 0.48, "drive_0.3_balancing": 0.60, "rotate_0.3rad": 0.50,
         "balancing_to_prone": 19.0, "prone_to_balancing": 18.3}
TRANSITION_COST = {(BALANCING, PRONE): COSTS["balancing_to_prone"], (PRONE, BALANCING): COSTS["prone_to_balancing"]}
PRONE_MIN_RADIUS = 1.2  # m, the thesis's low body height (Sec. 3.3.2.2); the plant's driven radius is 1.30 m at H = 0.30 m (above)


class PrimitiveError(ValueError):
    """A motion primitive is malformed; the message says which one and why."""


@dataclass(frozen=True)
class Primitive:
    posture: int
    start_heading: int
    kind: str  # forward, backward, rotate
    dx: int  # cells
    dy: int
    dheading: int
    cost: float  # s
    cells: tuple  # swept cells (dx, dy), start and end included
    length: float  # metres travelled (0 for rotations)


@dataclass
class PrimitiveSet:
    resolution: float
    primitives: list

    def for_state(self, posture: int, heading: int) -> list:
        return [p for p in self.primitives if p.posture == posture and p.start_heading == heading]

    def min_cost_per_metre(self, posture: int) -> float:
        """Lowest cost per metre of straight-line displacement: keeps the heuristic admissible."""
        rates = [p.cost / (math.hypot(p.dx, p.dy) * self.resolution) for p in self.primitives
                 if p.posture == posture and (p.dx or p.dy)]
        return min(rates)


def _sweep(points: np.ndarray, resolution: float) -> tuple:
    cells = np.unique(np.round(points / resolution).astype(int), axis=0)
    return tuple(map(tuple, cells.tolist()))


def _arc(theta: float, dtheta: float, length: float, n: int = 60) -> np.ndarray:
    s = np.linspace(0.0, length, n)
    if abs(dtheta) < 1e-12:
        return np.stack([s * math.cos(theta), s * math.sin(theta)], axis=1)
    R = length / dtheta
    phi = theta + s / R
    return np.stack([R * (np.sin(phi) - math.sin(theta)), -R * (np.cos(phi) - math.cos(theta))], axis=1)


def make_primitives(resolution: float = 0.04) -> PrimitiveSet:
    step = 2 * math.pi / N_HEADINGS
    prims = []
    for posture in (BALANCING, PRONE):
        per_03 = COSTS["drive_0.3_balancing"] if posture == BALANCING else COSTS["drive_0.3_prone"]
        # balancing: up to 30 degrees per 0.3 m; prone: the largest change whose radius is >= R_min
        max_turn = 3 if posture == BALANCING else max(k for k in range(4) if k == 0 or 0.3 / (k * step) >= PRONE_MIN_RADIUS)
        for h in range(N_HEADINGS):
            theta = h * step
            for dh in range(-max_turn, max_turn + 1):
                pts = _arc(theta, dh * step, 0.3)
                end = np.round(pts[-1] / resolution).astype(int)
                # spread the snap correction along the arc so the swept cells reach the end cell
                pts = pts + np.linspace(0, 1, len(pts))[:, None] * (end * resolution - pts[-1])
                prims.append(Primitive(posture, h, "forward", int(end[0]), int(end[1]), dh, per_03,
                                       _sweep(pts, resolution), 0.3))
            pts = _arc(theta + math.pi, 0.0, 0.1)
            end = np.round(pts[-1] / resolution).astype(int)
            pts = pts + np.linspace(0, 1, len(pts))[:, None] * (end * resolution - pts[-1])
            prims.append(Primitive(posture, h, "backward", int(end[0]), int(end[1]), 0, per_03 / 3,
                                   _sweep(pts, resolution), 0.1))
            if posture == BALANCING:
                k = max(1, round(0.3 / step))  # 0.3 rad rounded to lattice headings
                for dh in (-k, k):
                    prims.append(Primitive(posture, h, "rotate", 0, 0, dh, COSTS["rotate_0.3rad"] * k * step / 0.3,
                                           ((0, 0),), 0.0))
    out = PrimitiveSet(resolution, prims)
    validate_primitives(out)
    return out


def validate_primitives(ps: PrimitiveSet) -> None:
    """Every primitive ends on a lattice state, sweeps its start and end cells, costs > 0,
    and a prone arc respects R_min."""
    step = 2 * math.pi / N_HEADINGS
    for i, p in enumerate(ps.primitives):
        where = f"primitive {i} ({POSTURE_NAMES[p.posture]}, heading {p.start_heading}, {p.kind}, dh {p.dheading})"
        if not all(isinstance(v, int) for v in (p.dx, p.dy, p.dheading)):
            raise PrimitiveError(f"{where}: does not end on a lattice state (dx, dy, dheading must be integers)")
        if not 0 <= p.start_heading < N_HEADINGS:
            raise PrimitiveError(f"{where}: start heading outside 0..{N_HEADINGS - 1}")
        if not (math.isfinite(p.cost) and p.cost > 0):
            raise PrimitiveError(f"{where}: cost {p.cost!r} must be finite and > 0")
        if (0, 0) not in p.cells or (p.dx, p.dy) not in p.cells:
            raise PrimitiveError(f"{where}: swept cells must include the start and end cells")
        if p.posture == PRONE and p.kind == "rotate":
            raise PrimitiveError(f"{where}: prone-scooting cannot turn in place")
        if p.posture == PRONE and p.dheading and p.length / (abs(p.dheading) * step) < PRONE_MIN_RADIUS - 1e-9:
            raise PrimitiveError(f"{where}: radius {p.length / (abs(p.dheading) * step):.2f} m is below "
                                 f"R_min = {PRONE_MIN_RADIUS} m")
