"""How far the robot may drive at its cube before the wheels meet the cube's table.

A balancing robot whose wheels press on furniture cannot back off: to roll back it must first
roll its wheels forward under its lean, and the table holds them (measured in Table 5.2 episodes:
a PUSH from the near side of a cube that an earlier PUSH had left on its table's far half drove
the wheels onto the table's edge; the hand slipped off the pivoting cube onto the table top and
the robot, propped on both, stalled for 20 s with 13 deg of lean).  The skill executive remembers
the table the cube was first seen on (its centre and the cube's yaw then: the table is square to
the cube); :func:`travel_to_table` is the odometry travel along a heading that keeps the robot's
front (the wheels' leading edge) :data:`TABLE_MARGIN` off it, and a PUSH's plan clips its forward
drives to it, a LIFT's or FLIP's its put-back (:attr:`~ubot.systems.manipulation.ManipulationRequest.reach`).
"""

from __future__ import annotations

import math

import numpy as np

__all__ = ["travel_to_table", "in_table_frame", "square_slab", "TABLE_MARGIN"]

TABLE_MARGIN = 0.02  # m kept between the wheels' leading edge and the table


def travel_to_table(axle, heading: float, table_xy, table_yaw: float, table_size: float, front: float,
                    half_width: float, margin: float = TABLE_MARGIN) -> float:
    """Travel [m] along ``heading`` [rad] from ``axle`` (x, y) before the robot's front, the segment
    ``front`` ahead of the axle and ``half_width`` either side, comes within ``margin`` of the square
    table (centre ``table_xy``, turned by ``table_yaw``, side ``table_size``); 0 if it already is
    within it, inf if the line misses the table.  The margin grows the square on every side."""
    p, u = in_table_frame(axle, (math.cos(heading), math.sin(heading)), table_xy, table_yaw)
    n = np.array([-u[1], u[0]])
    h = table_size / 2 + margin
    a0 = p + front * u
    ends = (a0 - half_width * n, a0 + half_width * n)
    d = ends[1] - ends[0]
    lo, hi = square_slab(ends[0], d, h)
    if lo <= hi and lo <= 1.0 and hi >= 0.0:  # the front already over it
        return 0.0
    best = math.inf
    for p in ends:  # the front's ends run into the square
        lo, hi = square_slab(p, u, h)
        if lo <= hi and hi >= 0:
            best = min(best, max(lo, 0.0))
    A = np.column_stack([d, u])
    if abs(np.linalg.det(A)) > 1e-12:
        for corner in ((h, h), (h, -h), (-h, h), (-h, -h)):  # or a corner of it meets the front between them
            lam, t = np.linalg.solve(A, np.asarray(corner, float) - ends[0])  # corner - t u = ends[0] + lam d
            if 0.0 <= lam <= 1.0 and t >= 0.0:
                best = min(best, float(t))
    return float(best)


def in_table_frame(point, direction, table_xy, table_yaw: float) -> tuple[np.ndarray, np.ndarray]:
    """``point`` (x, y) and the unit ``direction`` (x, y) in the frame of the table centred at
    ``table_xy`` and turned by ``table_yaw``."""
    c, s = math.cos(-table_yaw), math.sin(-table_yaw)
    R = np.array([[c, -s], [s, c]])
    d = np.asarray(direction, float)[:2]
    return R @ (np.asarray(point, float)[:2] - np.asarray(table_xy, float)[:2]), R @ (d / np.linalg.norm(d))


def square_slab(p: np.ndarray, u: np.ndarray, h: float) -> tuple[float, float]:
    """The parameters (lo, hi) over which the line ``p + t u`` is inside the square ``|x|, |y| <= h``
    (lo > hi: never)."""
    lo, hi = -math.inf, math.inf
    for i in range(2):
        if abs(u[i]) < 1e-12:
            if abs(p[i]) > h:
                return math.inf, -math.inf
            continue
        t1, t2 = (-h - p[i]) / u[i], (h - p[i]) / u[i]
        lo, hi = max(lo, min(t1, t2)), min(hi, max(t1, t2))
    return lo, hi
