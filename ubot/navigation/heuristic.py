"""The look-up-table heuristic of Sec. 6.2.3.2.

Dijkstra backwards from the goal over the relaxed, holonomic state space (x, y,
posture): 16-connected moves (the 8 neighbours and the 8 knight moves) within each
posture's obstacle map cost the posture's cheapest cost per metre times the Euclidean
step, divided by the worst ratio of 16-connected to straight-line distance,
``1 / cos(atan(1/2) / 2) = 1.0275`` (any-angle lattice paths can be shorter than grid
paths); the posture transitions cost exactly what they cost in the search.
``scipy.sparse.csgraph.dijkstra`` does the search.  (An 8-connected grid needs 1.0824,
which also scaled the transitions: the looser bound expanded 3-30x more states.)
"""

from __future__ import annotations

import math

import numpy as np
from scipy.sparse import coo_matrix
from scipy.sparse.csgraph import dijkstra

from .lattice import BALANCING, PRONE, TRANSITION_COST, PrimitiveSet
from .world import World

__all__ = ["heuristic_table", "GRID_OVER_EUCLID", "MOVES"]

#: the 16-connected grid moves (one of each +- pair)
MOVES = ((0, 1), (1, 0), (1, 1), (1, -1), (1, 2), (2, 1), (1, -2), (2, -1))
#: worst detour of a 16-connected grid path against the straight line: the widest angle
#: between neighbouring move directions is atan(1/2) = 26.6 degrees
GRID_OVER_EUCLID = 1.0 / math.cos(math.atan(0.5) / 2)


def heuristic_table(world: World, primitives: PrimitiveSet, goal_cell: tuple[int, int],
                    goal_posture: int = BALANCING) -> np.ndarray:
    """(2, ny, nx) cost-to-goal lower bounds [s] (inf where the goal is unreachable)."""
    ny, nx = world.shape
    free = [~world.obstacles("balancing"), ~world.obstacles("prone")]
    n_cells = ny * nx
    rows, cols, vals = [], [], []
    for p in (BALANCING, PRONE):
        rate = primitives.min_cost_per_metre(p) * world.resolution
        ys, xs = np.nonzero(free[p])
        for dy, dx in MOVES:
            y2, x2 = ys + dy, xs + dx
            inside = (y2 < ny) & (x2 >= 0) & (x2 < nx)
            ok = np.zeros_like(inside)
            ok[inside] = free[p][y2[inside], x2[inside]]
            src, dst = ys[ok] * nx + xs[ok], y2[ok] * nx + x2[ok]
            w = np.full(len(src), rate * math.hypot(dx, dy) / GRID_OVER_EUCLID)
            rows += [src + p * n_cells, dst + p * n_cells]
            cols += [dst + p * n_cells, src + p * n_cells]
            vals += [w, w]
    both = (free[0] & free[1]).ravel()
    cells = np.nonzero(both)[0]
    for (p, q), cost in TRANSITION_COST.items():
        rows.append(cells + p * n_cells)
        cols.append(cells + q * n_cells)
        vals.append(np.full(len(cells), cost))
    graph = coo_matrix((np.concatenate(vals), (np.concatenate(rows), np.concatenate(cols))),
                       shape=(2 * n_cells, 2 * n_cells)).tocsr()
    gx, gy = goal_cell
    goal = goal_posture * n_cells + gy * nx + gx
    # cost-to-goal = distance from the goal in the reversed graph
    dist = dijkstra(graph.T.tocsr(), directed=True, indices=goal)
    return dist.reshape(2, ny, nx)
