"""Around the table, cube in hand: waypoints for a PICK-AND-PLACE carry (Sec. 5.4.3).

The robot grasps a cube from wherever its last action left it, and an orient task (Eq. 4.17-4.18)
may leave it on the far side of the cube's table from the staging area.  The orient's result is
the cube's aspect *relative to the robot*, so the robot may not first orbit to a better side; it
carries the cube round instead.  :func:`carry_waypoints` walks the axle around the table on the
circle it backed off to, in steps of at most ``step``, until the straight line to the goal clears
the table's keep-out disc (the table's half-diagonal plus the robot's half-width), then goes
straight.  The robot drives each leg on its odometry (:func:`~ubot.systems.manipulation.manipulation_plan`).
"""

from __future__ import annotations

import math

import numpy as np

__all__ = ["carry_waypoints", "segment_clearance", "KEEP_OUT"]

#: m, cube centre to axle: the table's half-diagonal (0.32 m) and the robot's half-width (0.31 m)
KEEP_OUT = 0.63


def segment_clearance(a, b, c) -> float:
    """Distance [m] from point ``c`` to the segment ``a``-``b`` (the plane)."""
    a, b, c = (np.asarray(v, float)[:2] for v in (a, b, c))
    d = b - a
    t = 0.0 if float(d @ d) < 1e-12 else float(np.clip((c - a) @ d / (d @ d), 0.0, 1.0))
    return float(np.linalg.norm(a + t * d - c))


def carry_waypoints(cube, start, goal, keep_out: float = KEEP_OUT, step: float = math.radians(45.0)) -> list:
    """Axle waypoints [(x, y)] from ``start`` (backed off from the ``cube`` it holds) to ``goal``
    whose legs stay ``keep_out`` from the cube's centre: none if the straight line does; else
    points on the circle through ``start`` about the cube, turning the shorter way round.

    Raises ValueError if ``start`` is inside the keep-out disc (the robot cannot go round) or no
    route is found within a full turn."""
    c, p, g = (np.asarray(v, float)[:2] for v in (cube, start, goal))
    r = float(np.linalg.norm(p - c))
    if not r >= keep_out:
        raise ValueError(f"carry_waypoints: the start is {r:.2f} m from the cube, inside the keep-out {keep_out} m")
    if segment_clearance(p, g, c) >= keep_out:
        return []
    a0 = math.atan2(p[1] - c[1], p[0] - c[0])
    ag = math.atan2(g[1] - c[1], g[0] - c[0])
    sign = 1.0 if math.remainder(ag - a0, 2 * math.pi) >= 0 else -1.0
    # chords of at most ``step`` on radius r stay r cos(step / 2) from the centre
    if r * math.cos(step / 2) < keep_out:
        step = 2 * math.acos(min(1.0, keep_out / r))
        if step < math.radians(5.0):
            raise ValueError(f"carry_waypoints: the start is {r:.2f} m from the cube, too near the keep-out "
                             f"{keep_out} m to go round it")
    points, a = [], a0
    for _ in range(int(math.ceil(2 * math.pi / step))):
        a += sign * step
        w = c + r * np.array([math.cos(a), math.sin(a)])
        points.append((float(w[0]), float(w[1])))
        if segment_clearance(w, g, c) >= keep_out:
            return points
    raise ValueError(f"carry_waypoints: no route round the cube at {tuple(c)} from {tuple(p)} to {tuple(g)}")
