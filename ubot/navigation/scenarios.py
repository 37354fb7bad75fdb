"""The three scenarios of Fig. 6.2, built in code (Sec. 6.2.1).

A 15 m x 10 m world of 4 cm cells.  Room A (x 0.4-6.4 m, y 0.4-5.4 m) and room B
(x 8.6-14.6 m, y 4.6-9.6 m) are joined by an angled hallway 1.6 m wide whose centre line
runs from (6.0, 2.4) east to the bend at (7.8, 2.4) and then at 40 degrees to room B
(40 degrees: a lattice heading, Sec. 6.2.3).  Start: A = (2.0, 2.4), heading east;
goal: B = (12.6, 7.8); both balancing.  (The rooms' size bounds the exhaustive search in
S3's heuristic depression, Sec. 6.2.3.3.)

* ``S1``: the hallway is free: the best plan has no transition.
* ``S2``: low-hanging obstacles (0.6 m clearance) 0.6 m long across the hallway at its
  entrance (x 6.6-7.2 m) and exit (2.3-2.9 m along the 40 degree leg) block balancing:
  the best plan scoots the whole hallway (2 transitions).
* ``S3``: as S2, but with its bend 1.6 m further east (at (9.4, 2.4)) and rubble narrowing
  the bend to 1.2 m around a jog of 0.35 m to the left within 0.4 m: the scooting turn
  radius (>= 1.2 m, Sec. 3.3.2.2) cannot take it, a balancing robot turning in place can
  (4 transitions).  The narrowed bend stays open to a holonomic point in the prone map, so
  the Sec. 6.2.3.2 heuristic is fooled there.  Why the bend moved: with the oriented prone
  footprint (:mod:`.world`: hands 1.19 m ahead, the arms steered into arcs) and the bend at
  7.8 m, the 1.2 m rubble corridor began 0.1 m before the entrance's low obstacle, so the
  robot could neither stand up between the two (its hands would be in the jog) nor scoot the
  jog: S3 had no plan.  (With the former 0.55 m prone disc it had one, 95.24 s, which the
  executed robot could not drive: its hands touched the rubble.)
"""

from __future__ import annotations

import math

import numpy as np

from .world import World

__all__ = ["scenario", "SCENARIOS", "START", "GOAL", "table_world", "TABLE_START", "TABLE_GOAL", "door_world",
           "DOOR", "DOOR_PLACES", "door_leaf"]

SIZE = (15.0, 10.0)
RES = 0.04
START = (2.0, 2.4, 0.0)  # x, y, heading [rad]
GOAL = (12.6, 7.8)
HALL_WIDTH = 1.6
BEND = np.array([7.8, 2.4])
#: [m] S3's bend lies this much further east: with the measured prone footprint (hands 1.19 m
#: ahead of the axle, the transitions' envelope -1.02..+0.56 m) the robot needs room to stand
#: up between the entrance's low obstacle and the rubble, which the 7.8 m bend does not leave
#: (no plan at all)
S3_BEND_SHIFT = np.array([1.6, 0.0])
LEG2 = np.array([math.cos(math.radians(40)), math.sin(math.radians(40))])
SCENARIOS = ("S1", "S2", "S3")


def _grid():
    nx, ny = int(round(SIZE[0] / RES)), int(round(SIZE[1] / RES))
    ys, xs = np.mgrid[0:ny, 0:nx]
    return xs * RES, ys * RES


def _dist_to_segment(X, Y, a, b):
    a, b = np.asarray(a, float), np.asarray(b, float)
    d = b - a
    t = np.clip(((X - a[0]) * d[0] + (Y - a[1]) * d[1]) / (d @ d), 0.0, 1.0)
    return np.hypot(X - (a[0] + t * d[0]), Y - (a[1] + t * d[1]))


def _dist_to_polyline(X, Y, pts):
    return np.min([_dist_to_segment(X, Y, pts[i], pts[i + 1]) for i in range(len(pts) - 1)], axis=0)


def scenario(name: str) -> World:
    """World ``S1``, ``S2`` or ``S3`` (see the module docstring)."""
    if name not in SCENARIOS:
        raise ValueError(f"unknown scenario {name!r}; choose one of {SCENARIOS}")
    X, Y = _grid()
    bend = BEND + (S3_BEND_SHIFT if name == "S3" else 0.0)
    clearance = np.zeros(X.shape)
    rooms = ((X >= 0.4) & (X <= 6.4) & (Y >= 0.4) & (Y <= 5.4)) | ((X >= 8.6) & (X <= 14.6) & (Y >= 4.6) & (Y <= 9.6))
    end = bend + LEG2 * ((4.6 + 0.6 - bend[1]) / LEG2[1])
    centre = [np.array([6.0, 2.4]), bend, end]
    hall = _dist_to_polyline(X, Y, centre) <= HALL_WIDTH / 2
    if name == "S3":  # rubble at the bend: free only within 0.6 m of a jogged centre line
        u1, n1 = np.array([1.0, 0.0]), np.array([0.0, 1.0])
        jog = [bend - 1.0 * u1, bend - 0.4 * u1, bend - 0.4 * u1 + 0.35 * n1 + 0.4 * u1, bend + 0.35 * n1 + 1.0 * LEG2,
               bend + 1.6 * LEG2]
        near_bend = np.hypot(X - bend[0], Y - bend[1]) <= 1.3
        hall &= ~near_bend | (_dist_to_polyline(X, Y, jog) <= 0.6)
    clearance[rooms | hall] = np.inf
    if name in ("S2", "S3"):
        entrance = hall & (X >= 6.6) & (X <= 7.2)
        along = (X - bend[0]) * LEG2[0] + (Y - bend[1]) * LEG2[1]
        exit_ = hall & (along >= 2.3) & (along <= 2.9) & (X > bend[0])
        clearance[entrance | exit_] = 0.6
    return World(clearance, np.ones(X.shape, dtype=bool), RES, (0.0, 0.0), name)


#: Fig. 6.1's map: start and goal on either side of the table [m, m, rad]
TABLE_START = (1.0, 1.6, 0.0)
TABLE_GOAL = (8.8, 1.6)


def table_world(table_x: tuple[float, float] = (4.2, 5.0), height: float = 0.5) -> World:
    """Fig. 6.1 as a map, 9.6 m x 3.2 m: the robot starts in a narrow corridor (x < 2.8 m, 0.96 m
    wide: wide enough to balance through; the oriented prone footprint, 0.92 m wide with its
    margin, fits it too, and the plan goes down in it, at x = 1.64 m), which
    opens into a room 2.56 m wide with a table across its whole width (top ``height`` above
    the floor between ``table_x``: too low to pass balancing, 0.90 m, high enough to scoot
    under, 0.50 m), and leaves it by another narrow corridor (x > 6.6 m) to the goal.  So
    the plan must go down after the first corridor, scoot under the table and get up
    before the second; where exactly is the planner's choice."""
    if not (2.8 < table_x[0] < table_x[1] < 6.6) or not (0.0 < height < 0.9):
        raise ValueError(f"table_x = {table_x} must lie in (2.8, 6.6) m, increasing, and height = {height} "
                         "in (0, 0.9) m")
    nx, ny = int(round(9.6 / RES)), int(round(3.2 / RES))
    c = np.full((ny, nx), np.inf)
    X, Y = np.arange(nx) * RES, np.arange(ny) * RES
    wall = 0.32
    c[(Y < wall) | (Y > 3.2 - wall - 1e-9), :] = 0.0
    c[:, (X < wall) | (X > 9.6 - wall - 1e-9)] = 0.0
    narrow = (X < 2.8) | (X > 6.6)
    c[np.ix_((Y < 1.12 - 1e-9) | (Y > 2.08 + 1e-9), narrow)] = 0.0
    under = np.ix_(np.ones(ny, dtype=bool), (X >= table_x[0]) & (X <= table_x[1]))
    c[under] = np.where(np.isinf(c[under]), height, c[under])  # the table top over the room's floor only
    return World(c, np.ones(c.shape, dtype=bool), RES, (0.0, 0.0), "table")


#: The door of :func:`door_world`: (x of its plane, y range of the opening) [m]
DOOR = (4.0, (1.2, 2.4))
#: The places of :func:`door_world`'s topological map (:func:`~ubot.navigation.env_atg.two_rooms_door_map`)
DOOR_PLACES = {"A": (1.6, 1.8), "door_view": (2.7, 1.8), "B": (6.4, 1.8), "A_north": (1.6, 5.0),
               "B_north": (6.4, 5.0)}


def door_world(door_open: bool) -> World:
    """Two rooms and a corridor, 8.0 m x 6.4 m, for the door domain in physics (Sec. 6.5).

    The thesis adds a door to scenario 3 (:func:`~ubot.navigation.env_atg.s3_door_map`);
    this map is ours, a smaller stand-in whose routes are balancing only, so that an
    episode drives in a minute or two of simulation.

    Room A (x < 3.52 m) and room B (x > 4.48 m), y 0.32-3.2 m, are joined by a door 1.2 m
    wide (y 1.2-2.4 m) in the 0.96 m wall between them; both open (x 1.0-2.2 m and 5.8-7.0 m)
    onto a corridor along the north (y 4.0-6.08 m).  With the door open, A to B is 4.8 m
    straight; closed, the way round by the corridor is 11.2 m.  A closed door is a 0.16 m
    leaf in the wall's middle (x 3.92-4.08 m).  Balancing only: no overhangs."""
    nx, ny = int(round(8.0 / RES)), int(round(6.4 / RES))
    c = np.full((ny, nx), np.inf)
    X, Y = np.arange(nx) * RES, np.arange(ny) * RES  # cell centres (World.point)
    wall = 0.32
    c[(Y < wall) | (Y > 6.4 - wall), :] = 0.0
    c[:, (X < wall) | (X > 8.0 - wall)] = 0.0
    rooms_top = (Y > 3.2) & (Y < 4.0)
    c[np.ix_(rooms_top, ~(((X > 1.0) & (X < 2.2)) | ((X > 5.8) & (X < 7.0))))] = 0.0
    x_door, (y0, y1) = DOOR
    between = (X > 3.52) & (X < 4.48)
    c[np.ix_((Y < 3.2) & ~((Y > y0) & (Y < y1)), between)] = 0.0
    if not door_open:
        c[np.ix_((Y > y0) & (Y < y1), (X > x_door - 0.08) & (X < x_door + 0.08))] = 0.0
    return World(c, np.ones(c.shape, dtype=bool), RES, (0.0, 0.0), f"door {'open' if door_open else 'closed'}")


def door_leaf() -> tuple[float, float, float, float]:
    """The shut leaf of :func:`door_world` as the map has it: (x0, x1, y0, y1) [m] of the cells
    that are wall when the door is shut and free when it is open, to the cells' edges."""
    leaf = (door_world(False).clearance == 0) & (door_world(True).clearance > 0)
    iy, ix = np.nonzero(leaf)
    return (float((ix.min() - 0.5) * RES), float((ix.max() + 0.5) * RES), float((iy.min() - 0.5) * RES),
            float((iy.max() + 0.5) * RES))
