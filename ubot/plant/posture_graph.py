"""The postural transition graph (Sec. 3.2.5, Fig. 3.14) with Table 3.3's costs.

A ``networkx.DiGraph`` over the postural configurations; each edge carries the mean and
standard deviation of the energy (J) and time (s) of the transition (Table 3.3, uBot-6).
Fig. 3.14 also links the 3-point stances to their 4-point stances (one arm lifted); the
thesis gives no costs for those, so they carry this project's estimate (2 s, 20 J) and
``measured=False``.

``cheapest_sequence`` finds the cheapest transition sequence by time or energy
(networkx Dijkstra); ``check_transition`` refuses a transition, with the reason, when the
target posture's footprint does not fit the free space at the robot's location (an
occupancy query supplied by the caller, Sec. 3.2.5).
"""

from __future__ import annotations

import math
import networkx as nx
import numpy as np

__all__ = ["TABLE_3_3", "FOOTPRINTS", "posture_graph", "cheapest_sequence", "TransitionRefused",
           "check_transition", "footprint_corners"]

#: Table 3.3: (from, to) -> (energy mean, energy std [J], time mean, time std [s])
TABLE_3_3 = {
    ("balancing", "four_point_hand"): (188.43, 5.11, 5.26, 0.07),
    ("four_point_hand", "balancing"): (260.07, 7.96, 6.03, 0.03),
    ("four_point_hand", "prone"): (631.57, 84.52, 9.59, 0.09),
    ("prone", "four_point_hand"): (981.42, 71.05, 10.04, 0.11),
    ("four_point_elbow", "prone"): (118.10, 51.35, 2.25, 0.97),
    ("prone", "four_point_elbow"): (165.11, 12.77, 4.20, 0.10),
}
_ARM_LIFT_ESTIMATE = (20.0, 0.0, 2.0, 0.0)

#: Ground footprints [m]: (length along the heading, width, forward offset of the centre from
#: the wheel axle), robot frame.  The box that covers both robots' collision geometry in each
#: posture (its :func:`ubot.plant.measure.world_aabb` about the axle), rounded outward to 5 cm; the
#: literals keep this module free of a plant build, and ``tests/test_posture_graph.py``
#: re-measures both plants and fails if the box no longer covers them, or is 5 cm too big.
FOOTPRINTS = {
    "balancing": (0.70, 0.75, 0.150),  # the arms hang ahead of the axle
    "three_point_hand_left": (1.05, 0.65, 0.375), "three_point_hand_right": (1.05, 0.65, 0.375),
    "three_point_elbow_left": (1.45, 0.65, 0.475), "three_point_elbow_right": (1.45, 0.65, 0.475),
    "four_point_hand": (1.05, 0.65, 0.375), "four_point_elbow": (1.40, 0.65, 0.550),
    "prone": (1.45, 0.85, 0.575),
}


def posture_graph() -> nx.DiGraph:
    g = nx.DiGraph()
    g.add_nodes_from(FOOTPRINTS)
    for (a, b), (e, es, t, ts) in TABLE_3_3.items():
        g.add_edge(a, b, energy=e, energy_std=es, time=t, time_std=ts, measured=True)
    for kind in ("hand", "elbow"):
        for side in ("left", "right"):
            three = f"three_point_{kind}_{side}"
            for a, b in ((f"four_point_{kind}", three), (three, f"four_point_{kind}")):
                e, es, t, ts = _ARM_LIFT_ESTIMATE
                g.add_edge(a, b, energy=e, energy_std=es, time=t, time_std=ts, measured=False)
    return g


def cheapest_sequence(g: nx.DiGraph, source: str, target: str, by: str = "time") -> tuple[list, float]:
    """Cheapest posture sequence from ``source`` to ``target`` by ``time`` or ``energy``."""
    if by not in ("time", "energy"):
        raise ValueError(f"by = {by!r}: choose 'time' or 'energy'")
    for p in (source, target):
        if p not in g:
            raise ValueError(f"unknown posture {p!r}; postures: {sorted(g)}")
    path = nx.dijkstra_path(g, source, target, weight=by)
    return path, float(sum(g[a][b][by] for a, b in zip(path, path[1:])))


class TransitionRefused(ValueError):
    """A postural transition cannot be executed here; the message says why."""


def footprint_corners(posture: str, x: float, y: float, heading: float) -> np.ndarray:
    length, width, offset = FOOTPRINTS[posture]
    c, s = math.cos(heading), math.sin(heading)
    local = np.array([[offset - length / 2, -width / 2], [offset + length / 2, -width / 2],
                      [offset + length / 2, width / 2], [offset - length / 2, width / 2]])
    return local @ np.array([[c, s], [-s, c]]) + np.array([x, y])


def check_transition(g: nx.DiGraph, source: str, target: str, pose: tuple[float, float, float], is_free) -> None:
    """Raise :class:`TransitionRefused` unless ``source -> target`` is an edge of the graph and
    the target's footprint at ``pose`` (x, y, heading) passes ``is_free(corners) -> bool``."""
    if not g.has_edge(source, target):
        raise TransitionRefused(f"no transition {source} -> {target} in the postural transition graph "
                                f"(from {source}: {sorted(g.successors(source))})")
    corners = footprint_corners(target, *pose)
    if not is_free(corners):
        length, width, _ = FOOTPRINTS[target]
        raise TransitionRefused(f"{source} -> {target} refused at ({pose[0]:.2f}, {pose[1]:.2f}): the {target} "
                                f"footprint ({length:.2f} m x {width:.2f} m) does not fit the free space there")
