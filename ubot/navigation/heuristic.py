"""The look-up-table heuristic of Sec. 6.2.3.2.

Dijkstra backwards from the goal over the relaxed, holonomic state space (x, y,
posture): 16-connected moves (the 8 neighbours and the 8 knight moves) within each
posture's obstacle map, and the posture transitions at exactly what they cost in the
search.  ``scipy.sparse.csgraph.dijkstra`` does the search; it starts from every cell of
the goal square, since a plan ends anywhere within one cell of the goal.

A move m costs the *gauge* of the posture's primitives at m (:func:`grid_move_costs`):
``L(v) = min sum_j a_j c_j`` over ``a_j >= 0`` with ``sum_j a_j d_j = v``, the cheapest way to make the
displacement v from the primitives' displacements d_j and costs c_j, headings ignored.  Every
primitive costs at least L of its displacement, and L is convex and positively homogeneous,
so a path of primitives costs at least L of the sum of their displacements.  For these
primitives L is linear between neighbouring grid directions (the extreme points of the
displacement-per-cost polygon lie on the 0, 45, 90 ... degree rays; the function checks
that and otherwise scales the moves down by the worst ratio it finds), and each cone
between neighbouring moves is unimodular, so every integer displacement is an integer
sum of its cone's two moves costing exactly L: the grid bound is as tight as the
relaxation allows.  Against the former rate -- the single cheapest cost per metre, set by
the backward 0.1 m step that snaps to a 0.113 m diagonal, divided by the 16-connected
detour factor 1.0275 -- moves along the axes cost 9% more (1.875 s/m balancing, 1.5 s/m
prone: the forward 0.32 m step) and knight moves 14% more.

Two faults of the former table are gone: it searched from the goal cell only and so
overestimated next to the goal square (by up to 0.1 s, at 0.07% of the S1 states), and
it is now checked against the exact lattice cost-to-go at every state of a small world
(``tests/test_navigation.py``).

The table ignores headings: a balancing robot facing away must turn in place (0.58 s per
20 degrees), a scooting one cannot turn in place at all.  :func:`heading_heuristic_table`
takes the maximum with a *free-space* table (as SBPL's and Nav2 Smac's lattice planners do):
the exact cost-to-goal of the obstacle-free lattice over (posture, dx, dy, heading) within
``W`` cells of the goal, found once per primitive set by a Dijkstra backwards from the goal
square (:func:`free_space_table`).  Obstacles only remove paths, so it is a lower bound in
any world, except that it counts only paths that stay in its window: a path that leaves
the window (``|q|_inf > W`` at some state q) travels at least ``2W + 1 - |D|_inf`` cells at the
fastest rate of any primitive, and the table is capped by that.

Both tables are loose where the search goes on S1 and S2.  The relaxation's cheapest diagonal
is the backward 0.1 m step, snapped to a 0.113 m diagonal (1.77 s/m), which the robot can
only drive facing away from where it goes; so along the hallway's 40 degree leg the 2-D table
charges 0.575 s for each 0.6 s forward step, and it puts S1's start at 23.65 s of 24.6 s (S2:
55.86 of 57.46 s; 56.38 s with the former prone disc: the relaxed prone map, free at some
heading of the oriented footprint, is narrower sideways than the disc was).  The free-space table does not help there: it ignores the walls that force
the hallway route (its exact obstacle-free cost from S1's start is 23.4 s).  A* expands every
state with f < C*: 77 k of S1's 81 k expansions (measured).

:func:`corridor_table`, the search's default, is therefore the lattice's own cost-to-go inside
a *corridor*: the cells (posture, x, y) whose cheapest 2-D path through them,
``from_start + table``, lies within ``slack`` of the 2-D estimate at the start, where a backward
Dijkstra over every state of the corridor (all 36 headings, the real primitives with their
swept cells, the transitions; :func:`~ubot.navigation.packed.corridor_costs`) lets a state also
end its path by a move out of the corridor, at that move's cost plus the heading table at the
state q it reaches.  Admissible: an optimal path from a corridor state s either stays in the
corridor, and is a path of that Dijkstra, or its first move out, from e' to e, costs c and the
rest at least ``heading(e)``, so the path costs at least ``cost(s -> e') + c + heading(e)``, which
the Dijkstra counted.  Outside the corridor the table is the heading table; with
``slack = inf`` it is the exact cost-to-go (both checked against the exact cost-to-go at every
state of a small world, ``tests/test_navigation.py``).  A* only expands states on cells with
``from_start + table <= C*``, so a slack of at least ``C* - table(start)`` (0.95 s on S1, 1.6 s
on S2) covers all of them; :data:`CORRIDOR_SLACK` = 1.5 s.  The price is the backward search: about
0.5-0.9 M corridor states on S1-S3 (bucketed, ~0.2 s; the A* it guides then expands 42 and 230
states on S1 and S2, S2 45 with a 1.7 s slack, which covers S2's 1.6 s).  S3's heuristic
depression is not removed: the corridor follows the 2-D route through the bend that the
scooting robot cannot take, so A* still explores the depression (Sec. 6.2.3.3) -- that is
HA*'s job (Sec. 6.2.4): A* expands 0.9 M states on S3 (its bend moved 1.6 m east so that
the oriented prone footprint has a plan, :data:`~ubot.navigation.scenarios.S3_BEND_SHIFT`).

The oriented prone footprint (:mod:`.world`): the 2-D table searches the relaxation
:meth:`~ubot.navigation.world.World.obstacles` ("prone"), the cells free at *some* heading, and
lets a transition happen wherever one fits at some heading; every lattice path's cells are free
there, so the table stays a lower bound.  The free-space table has no obstacles; the corridor's
backward search and the exact cost-to-go check every move in its heading's (and steering's) map.
"""

from __future__ import annotations

import math

import numpy as np
from scipy.sparse import coo_matrix
from scipy.ndimage import maximum_filter
from scipy.sparse.csgraph import dijkstra

from .lattice import BALANCING, N_HEADINGS, PRONE, TRANSITION_COST, PrimitiveSet
from .world import World

__all__ = ["heuristic_table", "heading_heuristic_table", "free_space_table", "corridor_table", "relaxed_graph",
           "grid_move_costs", "FREE_SPACE_WINDOW", "CORRIDOR_SLACK", "MOVES"]

#: the 16-connected grid moves (one of each +- pair)
MOVES = ((0, 1), (1, 0), (1, 1), (1, -1), (1, 2), (2, 1), (1, -2), (2, -1))
#: half-width [cells] of the free-space table's window (2.4 m at 4 cm)
FREE_SPACE_WINDOW = 60
#: how far [s] beyond the 2-D table's estimate at the start a cell's 2-D path cost may lie and stay in the
#: corridor (module docstring: S1 and S2 need 1.1 s)
CORRIDOR_SLACK = 1.5


def _gauge(D: np.ndarray, C: np.ndarray, v: np.ndarray) -> float:
    """L(v): the cheapest nonnegative combination of displacements D (k, 2) with costs C that
    makes v; an optimal basic solution of this two-row LP uses at most two of them."""
    det = D[:, None, 0] * D[None, :, 1] - D[:, None, 1] * D[None, :, 0]
    with np.errstate(divide="ignore", invalid="ignore"):
        a = (v[0] * D[None, :, 1] - v[1] * D[None, :, 0]) / det
        b = (D[:, None, 0] * v[1] - D[:, None, 1] * v[0]) / det
        pair = np.where((np.abs(det) > 1e-12) & (a >= -1e-12) & (b >= -1e-12), a * C[:, None] + b * C[None, :], np.inf)
        along = np.abs(D[:, 0] * v[1] - D[:, 1] * v[0]) < 1e-12
        single = np.where(along & (D @ v > 0), C * np.linalg.norm(v) / np.linalg.norm(D, axis=1), np.inf)
    return float(min(pair.min(), single.min()))


def grid_move_costs(primitives: PrimitiveSet, posture: int) -> dict:
    """{(dx, dy): cost [s]} of the 16 grid moves for the posture: the primitives' gauge (module
    docstring), scaled down by the worst ratio of a two-move path to the gauge between
    neighbouring moves (1 for these primitives); cached on the primitive set."""
    cache = primitives.__dict__.setdefault("_grid_move_costs", {})
    if posture not in cache:
        best: dict = {}
        for p in primitives.primitives:
            if p.posture == posture and (p.dx or p.dy):
                best[(p.dx, p.dy)] = min(best.get((p.dx, p.dy), math.inf), p.cost)
        D, C = np.array(list(best), dtype=float), np.array(list(best.values()))
        moves = sorted({m for dy, dx in MOVES for m in ((dx, dy), (-dx, -dy))}, key=lambda m: math.atan2(m[1], m[0]))
        L = {m: _gauge(D, C, np.array(m, dtype=float)) for m in moves}
        worst = 1.0
        for m1, m2 in zip(moves, moves[1:] + moves[:1]):
            for t in np.linspace(0.0, 1.0, 65)[1:-1]:
                v = t * np.array(m1, dtype=float) + (1 - t) * np.array(m2, dtype=float)
                worst = max(worst, (t * L[m1] + (1 - t) * L[m2]) / _gauge(D, C, v))
        cache[posture] = {m: c / worst for m, c in L.items()}
    return cache[posture]


def relaxed_graph(world: World, primitives: PrimitiveSet):
    """The relaxed (x, y, posture) graph of the 2-D table as a CSR matrix over the 2 * ny * nx
    nodes ``posture * ny * nx + y * nx + x``: gauge-costed 16-connected moves within each posture's
    free cells, and the transitions where both postures fit."""
    ny, nx = world.shape
    # prone: free at some heading (World.obstacles), a relaxation of the oriented footprint
    free = [~world.obstacles("balancing"), ~world.obstacles("prone")]
    n_cells = ny * nx
    rows, cols, vals = [], [], []
    for p in (BALANCING, PRONE):
        move_cost = grid_move_costs(primitives, p)
        ys, xs = np.nonzero(free[p])
        for dy, dx in MOVES:
            y2, x2 = ys + dy, xs + dx
            inside = (y2 < ny) & (x2 >= 0) & (x2 < nx)
            ok = np.zeros_like(inside)
            ok[inside] = free[p][y2[inside], x2[inside]]
            src, dst = ys[ok] * nx + xs[ok], y2[ok] * nx + x2[ok]
            rows += [src + p * n_cells, dst + p * n_cells]
            cols += [dst + p * n_cells, src + p * n_cells]
            vals += [np.full(len(src), move_cost[(dx, dy)]), np.full(len(src), move_cost[(-dx, -dy)])]
    both = ~world.transition_obstacles().all(axis=0).ravel()  # a transition fits at some heading
    cells = np.nonzero(both)[0]
    for (p, q), cost in TRANSITION_COST.items():
        rows.append(cells + p * n_cells)
        cols.append(cells + q * n_cells)
        vals.append(np.full(len(cells), cost))
    return coo_matrix((np.concatenate(vals), (np.concatenate(rows), np.concatenate(cols))),
                      shape=(2 * n_cells, 2 * n_cells)).tocsr()


def heuristic_table(world: World, primitives: PrimitiveSet, goal_cell: tuple[int, int],
                    goal_posture: int = BALANCING, goal_tol: int = 1, graph=None) -> np.ndarray:
    """(2, ny, nx) cost-to-goal lower bounds [s] (inf where the goal is unreachable)."""
    ny, nx = world.shape
    if graph is None:
        graph = relaxed_graph(world, primitives)
    free = ~world.obstacles(("balancing", "prone")[goal_posture])
    gx, gy = goal_cell
    # a plan ends anywhere within one cell of the goal: every free cell of that square is a source
    square = [(y, x) for y in range(gy - goal_tol, gy + goal_tol + 1) for x in range(gx - goal_tol, gx + goal_tol + 1)
              if 0 <= y < ny and 0 <= x < nx and free[y, x]]
    n_cells = ny * nx
    goals = [goal_posture * n_cells + y * nx + x for y, x in square] or [goal_posture * n_cells + gy * nx + gx]
    # cost-to-goal = distance from the goal in the reversed graph
    dist = dijkstra(graph.T.tocsr(), directed=True, indices=goals, min_only=True)
    return dist.reshape(2, ny, nx)


def free_space_table(primitives: PrimitiveSet, goal_posture: int = BALANCING, window: int = FREE_SPACE_WINDOW,
                     goal_tol: int = 1) -> np.ndarray:
    """(2, 2W + 1, 2W + 1, 36) lower bounds [s] on the cost from (posture, goal + (dx - W, dy - W),
    heading) to the goal square in any world (see the module docstring); cached on the primitive set."""
    from .packed import backward_costs, pack_primitives, primitive_layers, reversed_primitives

    cache = primitives.__dict__.setdefault("_free_space", {})
    key = (goal_posture, window, goal_tol)
    if key not in cache:
        offset, pdx, pdy, pdh, pcost, cell_off, cdx, cdy, prims = pack_primitives(primitives)
        order, roff, h0of = reversed_primitives(offset, pdh)
        tcost = np.array([TRANSITION_COST[(BALANCING, PRONE)], TRANSITION_COST[(PRONE, BALANCING)]])
        empty = np.zeros((4, N_HEADINGS, 2 * window + 1, 2 * window + 1), dtype=np.uint8)
        table = backward_costs(empty, empty[0], window, window, goal_posture, goal_tol, order, roff, h0of, pdx, pdy, pcost,
                                cell_off, cdx, cdy, tcost, False, primitive_layers(prims))
        fastest = min(primitives.min_cost_per_metre(p) for p in (BALANCING, PRONE)) * primitives.resolution
        d = np.arange(2 * window + 1) - window
        cheb = np.maximum(np.abs(d)[:, None], np.abs(d)[None, :])
        leave = fastest * (2 * window + 1 - cheb)  # the cheapest path through a state outside the window
        cache[key] = np.minimum(table, leave[None, :, :, None])
    return cache[key]


def heading_heuristic_table(world: World, primitives: PrimitiveSet, goal_cell: tuple[int, int],
                            goal_posture: int = BALANCING, table: np.ndarray | None = None,
                            window: int = FREE_SPACE_WINDOW) -> np.ndarray:
    """(2, ny, nx, 36) cost-to-goal lower bounds [s]: the max of :func:`heuristic_table` (``table``
    if given) and :func:`free_space_table` around the goal -- the heuristic that
    :func:`~ubot.navigation.astar.plan_lattice` evaluates state by state, as one array."""
    if table is None:
        table = heuristic_table(world, primitives, goal_cell, goal_posture)
    out = np.repeat(table[..., None], N_HEADINGS, axis=3)
    free = free_space_table(primitives, goal_posture, window)
    ny, nx = world.shape
    gx, gy = goal_cell
    x0, x1, y0, y1 = max(0, gx - window), min(nx, gx + window + 1), max(0, gy - window), min(ny, gy + window + 1)
    sub = free[:, y0 - gy + window:y1 - gy + window, x0 - gx + window:x1 - gx + window]
    np.maximum(out[:, y0:y1, x0:x1], sub, out=out[:, y0:y1, x0:x1])
    return out


def corridor_table(world: World, primitives: PrimitiveSet, start_cell: tuple[int, int], start_posture: int,
                   goal_cell: tuple[int, int], goal_posture: int = BALANCING, slack: float = CORRIDOR_SLACK,
                   table: np.ndarray | None = None, graph=None, goal_tol: int = 1):
    """The corridor's cost-to-goal lower bounds (module docstring): (ids, vals, inside), where
    ``inside`` (2, ny, nx) bool is the corridor, ``ids`` numbers its cells (-1 outside) and
    ``vals[ids[p, y, x] * 36 + h]`` [s] is the bound at state (p, x, y, h) -- the max of the
    lattice's cost-to-go there and :func:`heading_heuristic_table`; outside the corridor the
    heading table is the bound.  ``table``: the 2-D table, ``graph``: its :func:`relaxed_graph`,
    if already built.  The start only shapes the corridor: the bounds hold from every state."""
    from .packed import corridor_costs, pack_primitives, primitive_layers, reversed_primitives

    ny, nx = world.shape
    if graph is None:
        graph = relaxed_graph(world, primitives)
    if table is None:
        table = heuristic_table(world, primitives, goal_cell, goal_posture, goal_tol, graph)
    sx, sy = start_cell
    from_start = dijkstra(graph, directed=True, indices=start_posture * ny * nx + sy * nx + sx).reshape(2, ny, nx)
    occ, tocc = world.lattice_occupancy()
    free = np.stack([~world.obstacles("balancing"), ~world.obstacles("prone")])  # at some heading
    inside = free & (from_start + table <= table[start_posture, sy, sx] + slack)
    if not np.isfinite(table[start_posture, sy, sx]):  # the goal is out of reach: no corridor to search
        inside[:] = False
    offset, pdx, pdy, pdh, pcost, cell_off, cdx, cdy, prims = pack_primitives(primitives)
    order, roff, h0of = reversed_primitives(offset, pdh)
    reach = int(max(np.abs(pdx).max(), np.abs(pdy).max()))
    outside = ~inside
    near = inside & (maximum_filter(outside, size=(1, 2 * reach + 1, 2 * reach + 1), mode="constant", cval=True)
                     | outside[::-1])
    sweep = int(max(np.abs(cdx).max(), np.abs(cdy).max()))
    any_heading = occ.max(axis=1)  # per layer: blocked at some heading
    per_posture = np.stack([any_heading[0], any_heading[1:].max(axis=0)])
    clear = maximum_filter(per_posture, size=(1, 2 * sweep + 1, 2 * sweep + 1), mode="constant", cval=1) == 0
    lut = free_space_table(primitives, goal_posture)
    w = lut.shape[1] // 2
    tcost = np.array([TRANSITION_COST[(BALANCING, PRONE)], TRANSITION_COST[(PRONE, BALANCING)]])
    ids, vals = corridor_costs(occ, tocc, clear.astype(np.uint8), inside.astype(np.uint8), near.astype(np.uint8), table, lut,
                               goal_cell[0] - w, goal_cell[1] - w, goal_cell[0], goal_cell[1], goal_posture, goal_tol,
                               offset, order, roff, h0of, pdx, pdy, pdh, pcost, cell_off, cdx, cdy, tcost,
                               primitive_layers(prims))
    return ids, vals, inside
