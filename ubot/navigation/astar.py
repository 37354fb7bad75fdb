"""Lattice A* (Sec. 6.2.3) with a compiled core.

The environment (the world's per-posture obstacle maps and the motion primitives of
:mod:`.lattice`) is kept apart from the search: :func:`plan_lattice` packs them into
arrays and runs :func:`_search`, an A* with a binary heap compiled by numba (pure
Python manages tens of thousands of expansions per second; the goal here is 250,000).
States are ``(posture, y, x, heading)``; the goal is a cell (within one cell) in a
posture, any heading.  Collision checks index the world's per-heading maps
(:meth:`~ubot.navigation.world.World.lattice_occupancy`, ``occ[layer, heading, y, x]``): a
primitive's swept cells in its layer (balancing; prone straight, left or right arc) at its start
and its end heading, a transition in the transitions' map of its heading.  The heuristic is :mod:`.heuristic`'s corridor table by default.

The queue orders states by f = g + h (rounded to 1e-7 s, so that equal sums of the same
costs compare equal), and among equal f the larger g first: with a heuristic that is exact
along the optimal path every state on it has f = C*, and this order follows the path down
instead of expanding the other states that tie with it.  Measured on S1 / S2 with the corridor
table and the former 0.55 m prone disc: 42 / 45 expansions (with the oriented prone footprint of
:mod:`.world` 42 / 230: S2's C* - table(start) is now 1.6 s, beyond the 1.5 s slack), against 1,442 / 738 in the heap's own order among ties and 7,721 /
6,108 with the smaller g first; with the former heading table 76,922 on S1 (the former heap:
80,897), as nearly all of those states had f < C*.
Optimality is kept: the goal leaves the queue only when no state has a smaller f.

*Expansions* count the states taken off the queue to generate their successors (the goal
state, when it is taken off, included): a state whose entry is stale (it was improved and
pushed again, or already closed) is skipped and not counted; a state that the search
re-opens (the 2-D table is admissible but not everywhere consistent) counts each time it is
expanded.  States generated but never expanded do not count, and a successor whose heuristic
says it cannot reach the goal at all (the 2-D table's inf, stored as 1e18: the relaxation has
no path, so neither has the lattice) is not queued.  The thesis does not say which
it counted for Table 6.2; "expanded states" is read as this.
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass

import numpy as np
from numba import njit

from .heuristic import CORRIDOR_SLACK, corridor_table, free_space_table, heuristic_table, relaxed_graph
from .packed import (backward_costs, heuristic_at as _h, key_pop as _pop, key_push as _push, pack_primitives,
                     primitive_layers, queue_key, reversed_primitives)
from .lattice import BALANCING, N_HEADINGS, POSTURE_NAMES, TRANSITION_COST, PrimitiveSet, make_primitives
from .world import World

__all__ = ["LatticePlan", "plan_lattice", "search_heuristic", "local_search", "PackedPrimitives", "cost_to_go"]


_NO_LUT = np.zeros((0, 0, 0, N_HEADINGS))
#: heuristic values from here up mean "no path to the goal" (the 2-D table's inf is stored as 1e18)
_NO_PATH = 1e17
_NO_IDS = np.full((0, 0, 0), -1, dtype=np.int64)
_NO_VALS = np.zeros(0)
_NO_TOCC = np.ones((1, 1, 1), dtype=np.uint8)  # single-posture searches make no transitions


@njit(cache=True)
def _search(occ, tocc, htab, start, goal_x, goal_y, goal_p, offset, pdx, pdy, pdh, pcost, cell_off, cdx, cdy, tcost,
            max_expansions, f_bound=np.inf, prim_posture=-1, goal_tol=1, goal_free=np.zeros((0, 0, 0), np.uint8),
            lut=np.zeros((0, 0, 0, 36)), lut_x0=0, lut_y0=0, cids=np.full((0, 0, 0), -1, np.int64), cvals=np.zeros(0),
            tie=1, play=np.zeros(0, np.int64)):
    """A*; with ``prim_posture >= 0`` the search is single-posture: occ/htab have one layer
    (index 0) and that posture's primitives are used.  ``occ`` is (layers, 36, ny, nx) [layer,
    heading, y, x]: primitive j's swept cells must be free in its layer ``play[j]`` at its start
    and its end heading;
    ``tocc`` (36, ny, nx): where a transition at a heading does not fit.  The heuristic is
    :func:`~ubot.navigation.packed.heuristic_at`: ``htab[p, y, x]``, its max with the free-space
    table ``lut`` in its window and with the corridor's ``cvals`` on the corridor's cells ``cids``."""
    P = 1 if prim_posture >= 0 else 2  # postures of the states
    ny, nx = occ.shape[2], occ.shape[3]
    H = 36
    n = P * ny * nx * H
    g = np.full(n, np.inf)
    closed = np.zeros(n, dtype=np.uint8)
    parent = np.empty(n, dtype=np.int64)  # set with g (read only where g is finite)
    how = np.empty(n, dtype=np.int64)  # primitive index, or -2 for a transition
    parent[start] = -1
    how[start] = -1
    heap_k = np.empty(1 << 16, dtype=np.int64)
    heap_s = np.empty(1 << 16, dtype=np.int64)
    size = 0
    g[start] = 0.0
    sx = (start // H) % nx
    sy = (start // (H * nx)) % ny
    sp = start // (H * nx * ny)
    heap_k, heap_s, size = _push(heap_k, heap_s, size,
                                 queue_key(_h(htab, lut, lut_x0, lut_y0, cids, cvals, sp, sy, sx, start % H), 0.0, tie),
                                 start)
    expansions = 0
    found = -1
    while size > 0:
        _, s, size = _pop(heap_k, heap_s, size)
        if closed[s]:
            continue
        closed[s] = 1
        expansions += 1
        h = s % H
        x = (s // H) % nx
        y = (s // (H * nx)) % ny
        p = s // (H * nx * ny)
        if p == goal_p and abs(x - goal_x) <= goal_tol and abs(y - goal_y) <= goal_tol and (
                goal_free.shape[0] == 0 or goal_free[h, y, x]):
            found = s
            break
        if expansions >= max_expansions:
            break
        gs = g[s]
        pp = p if prim_posture < 0 else prim_posture
        for j in range(offset[pp * H + h], offset[pp * H + h + 1]):
            x2, y2 = x + pdx[j], y + pdy[j]
            if x2 < 0 or y2 < 0 or x2 >= nx or y2 >= ny:
                continue
            h2 = (h + pdh[j]) % H
            ok = True
            for c in range(cell_off[j], cell_off[j + 1]):
                cx, cy = x + cdx[c], y + cdy[c]
                if cx < 0 or cy < 0 or cx >= nx or cy >= ny or occ[play[j], h, cy, cx] or occ[play[j], h2, cy, cx]:
                    ok = False
                    break
            if not ok:
                continue
            s2 = ((p * ny + y2) * nx + x2) * H + h2
            g2 = gs + pcost[j]
            h_2 = _h(htab, lut, lut_x0, lut_y0, cids, cvals, p, y2, x2, h2)
            if g2 < g[s2] and g2 + h_2 <= f_bound and h_2 < _NO_PATH:  # (no path from there: not queued)
                closed[s2] = 0  # re-open: the lattice heuristic is admissible, not exactly consistent
                g[s2] = g2
                parent[s2] = s
                how[s2] = j
                heap_k, heap_s, size = _push(heap_k, heap_s, size, queue_key(g2 + h_2, g2, tie), s2)
        q = 1 - p
        if prim_posture < 0 and tcost[p] < np.inf and not tocc[h, y, x]:
            s2 = ((q * ny + y) * nx + x) * H + h
            g2 = gs + tcost[p]
            h_2 = _h(htab, lut, lut_x0, lut_y0, cids, cvals, q, y, x, h)
            if g2 < g[s2] and h_2 < _NO_PATH:
                closed[s2] = 0
                g[s2] = g2
                parent[s2] = s
                how[s2] = -2
                heap_k, heap_s, size = _push(heap_k, heap_s, size, queue_key(g2 + h_2, g2, tie), s2)
    return found, expansions, g, parent, how, closed


def cost_to_go(world: World, goal: tuple[float, float], goal_posture: int = BALANCING,
               primitives: PrimitiveSet | None = None, goal_tol: int = 1) -> np.ndarray:
    """(2, ny, nx, 36) exact lattice cost [s] from every state to the goal (inf: unreachable),
    by a Dijkstra backwards over the whole lattice: the reference the heuristics are checked
    against (a whole search, so no heuristic)."""
    ps = primitives or make_primitives(world.resolution)
    occ, tocc = world.lattice_occupancy()
    gx, gy = world.cell(goal[0], goal[1])
    offset, pdx, pdy, pdh, pcost, cell_off, cdx, cdy, prims = pack_primitives(ps)
    order, roff, h0of = reversed_primitives(offset, pdh)
    tcost = np.array([TRANSITION_COST[(0, 1)], TRANSITION_COST[(1, 0)]])
    return backward_costs(occ, tocc, gx, gy, goal_posture, goal_tol, order, roff, h0of, pdx, pdy, pcost, cell_off, cdx,
                           cdy, tcost, True, primitive_layers(prims))


@dataclass
class LatticePlan:
    found: bool
    cost: float  # s
    states: list  # (posture, x, y, heading) along the path
    moves: list  # between consecutive states: a lattice Primitive, or "transition"
    transitions: int
    expansions: int
    search_time: float  # s (the compiled search only)
    heuristic_time: float  # s
    expanded_cells: np.ndarray  # (2, ny, nx) bool: cells with an expanded state, per posture
    heuristic_states: int = 0  # lattice states the corridor heuristic's backward search covered

    @property
    def expansions_per_second(self) -> float:
        return self.expansions / max(self.search_time, 1e-12)


def _heuristic_arrays(world, ps, start_cell, start_posture, goal_cell, goal_posture, heuristic, slack):
    """What :func:`_search` evaluates: the 2-D table (inf -> 1e18), the free-space table with the
    offset of its window (empty for "2d"), the corridor's cell ids and values (empty but for
    "corridor"), and the number of corridor states."""
    gx, gy = goal_cell
    graph = relaxed_graph(world, ps)
    htab = heuristic_table(world, ps, goal_cell, goal_posture, graph=graph)
    lut, lut_x0, lut_y0, cids, cvals, states = _NO_LUT, 0, 0, _NO_IDS, _NO_VALS, 0
    if heuristic in ("heading", "corridor"):
        lut = free_space_table(ps, goal_posture)
        lut_x0, lut_y0 = gx - (lut.shape[2] // 2), gy - (lut.shape[1] // 2)
    if heuristic == "corridor":
        cids, cvals, inside = corridor_table(world, ps, start_cell, start_posture, goal_cell, goal_posture, slack,
                                             htab, graph)
        states = int(inside.sum()) * N_HEADINGS
    return np.where(np.isfinite(htab), htab, 1e18), lut, lut_x0, lut_y0, cids, cvals, states


def search_heuristic(world: World, start: tuple[float, float, float], goal: tuple[float, float],
                     start_posture: int = BALANCING, goal_posture: int = BALANCING,
                     primitives: PrimitiveSet | None = None, heuristic: str = "corridor",
                     slack: float = CORRIDOR_SLACK) -> np.ndarray:
    """(2, ny, nx, 36): the heuristic :func:`plan_lattice` evaluates at every state for these
    arguments, as one array (for the tests against the exact cost-to-go)."""
    ps = primitives or make_primitives(world.resolution)
    ny, nx = world.shape
    htab, lut, x0, y0, cids, cvals, _ = _heuristic_arrays(world, ps, world.cell(start[0], start[1]), start_posture,
                                                          world.cell(goal[0], goal[1]), goal_posture, heuristic, slack)
    out = np.repeat(htab[..., None], N_HEADINGS, axis=3)
    ly, lx = lut.shape[1:3]
    if ly:
        ys, xs = slice(max(0, y0), min(ny, y0 + ly)), slice(max(0, x0), min(nx, x0 + lx))
        sub = lut[:, ys.start - y0:ys.stop - y0, xs.start - x0:xs.stop - x0]
        np.maximum(out[:, ys, xs], sub, out=out[:, ys, xs])
    if cids.shape[0]:
        inside = cids >= 0
        out[inside] = np.maximum(out[inside], cvals.reshape(-1, N_HEADINGS))
    return out


def plan_lattice(world: World, start: tuple[float, float, float], goal: tuple[float, float],
                 start_posture: int = BALANCING, goal_posture: int = BALANCING,
                 primitives: PrimitiveSet | None = None, max_expansions: int = 50_000_000,
                 use_heuristic: bool = True, heuristic: str = "corridor",
                 slack: float = CORRIDOR_SLACK) -> LatticePlan:
    """A* on the state lattice from ``start`` = (x, y, heading rad) to the ``goal`` cell
    (``use_heuristic=False``: Dijkstra, the exhaustive reference).  ``heuristic``: "corridor"
    (the default: the lattice's cost-to-go in a corridor of ``slack`` s around the 2-D route,
    the heading table elsewhere), "heading" (the 2-D table and the free-space table per
    heading) or "2d" (the 2-D table alone), all :mod:`.heuristic`'s."""
    if heuristic not in ("corridor", "heading", "2d"):
        raise ValueError(f"heuristic = {heuristic!r} must be 'corridor', 'heading' or '2d'")
    ps = primitives or make_primitives(world.resolution)
    occ, tocc = world.lattice_occupancy()
    sx, sy = world.cell(start[0], start[1])
    gx, gy = world.cell(goal[0], goal[1])
    ny, nx = world.shape
    if ny * nx * 2 * N_HEADINGS > 2**31:
        raise ValueError(f"world '{world.name}' of {nx} x {ny} cells is too large for the lattice search")
    h0 = int(round(start[2] / (2 * math.pi / N_HEADINGS))) % N_HEADINGS
    for what, (x, y), p, hs in (("start", (sx, sy), start_posture, [h0]),
                                ("goal", (gx, gy), goal_posture, range(N_HEADINGS))):
        if not (0 <= x < nx and 0 <= y < ny):
            raise ValueError(f"{what} ({x * world.resolution:.2f}, {y * world.resolution:.2f}) m is outside the map")
        if all(occ[p, h, y, x] for h in hs):
            raise ValueError(f"{what} cell ({x}, {y}) is in collision in the {POSTURE_NAMES[p]} map")
    t0 = time.perf_counter()
    if use_heuristic:
        htab, lut, lut_x0, lut_y0, cids, cvals, h_states = _heuristic_arrays(world, ps, (sx, sy), start_posture,
                                                                             (gx, gy), goal_posture, heuristic, slack)
    else:
        htab, lut, lut_x0, lut_y0, cids, cvals, h_states = np.zeros((2, ny, nx)), _NO_LUT, 0, 0, _NO_IDS, _NO_VALS, 0
    t_h = time.perf_counter() - t0
    offset, pdx, pdy, pdh, pcost, cell_off, cdx, cdy, prims = pack_primitives(ps)
    tcost = np.array([TRANSITION_COST[(0, 1)], TRANSITION_COST[(1, 0)]])
    start_state = ((start_posture * ny + sy) * nx + sx) * N_HEADINGS + h0
    t0 = time.perf_counter()
    found, expansions, g, parent, how, closed = _search(occ, tocc, htab, start_state, gx, gy, goal_posture, offset, pdx,
                                                        pdy, pdh, pcost, cell_off, cdx, cdy, tcost, max_expansions,
                                                        np.inf, -1, 1, np.zeros((0, 0, 0), np.uint8), lut, lut_x0, lut_y0,
                                                        cids, cvals, 1, primitive_layers(prims))
    t_s = time.perf_counter() - t0
    expanded = closed.reshape(2, ny, nx, N_HEADINGS).any(axis=3)
    if found < 0:
        return LatticePlan(False, math.inf, [], [], 0, int(expansions), t_s, t_h, expanded, h_states)
    states, moves, s = [], [], found
    while s >= 0:
        if parent[s] >= 0:
            moves.append("transition" if how[s] == -2 else prims[how[s]])
        h = s % N_HEADINGS
        x = (s // N_HEADINGS) % nx
        y = (s // (N_HEADINGS * nx)) % ny
        p = s // (N_HEADINGS * nx * ny)
        states.append((int(p), int(x), int(y), int(h)))
        s = parent[s]
    states.reverse()
    moves.reverse()
    transitions = sum(1 for a, b in zip(states, states[1:]) if a[0] != b[0])
    return LatticePlan(True, float(g[found]), states, moves, transitions, int(expansions), t_s, t_h, expanded,
                       h_states)


class PackedPrimitives:
    """Primitives as arrays for the compiled search (build once, reuse for many searches)."""

    def __init__(self, ps: PrimitiveSet):
        self.ps = ps
        (self.offset, self.dx, self.dy, self.dh, self.cost, self.cell_off, self.cdx, self.cdy,
         self.prims) = pack_primitives(ps)
        # layers within one posture's maps (World.lattice_occupancy's layers 0 | 1-3), for local_search
        self.play_single = primitive_layers(self.prims) - np.array([p.posture for p in self.prims], dtype=np.int64)
        self.rate = [ps.min_cost_per_metre(p) for p in (0, 1)]


def local_search(occ_p: np.ndarray, posture: int, start: tuple[int, int, int], goal: tuple[int, int],
                 packed: PackedPrimitives, resolution: float, bound: float = np.inf, margin_cells: int = 12,
                 window=None, goal_tol: int = 3, goal_free: np.ndarray | None = None):
    """Single-posture lattice A* (no transitions) in a window around ``start`` and ``goal``
    (or the given ``window`` = (x0, y0, x1, y1)), with the straight-line heuristic (to the
    edge of the goal square) and an
    optional cost ``bound``; ``occ_p`` is the posture's layers of
    :meth:`~ubot.navigation.world.World.lattice_occupancy` ([0:1] balancing, [1:4] prone: (layers,
    36, ny, nx)).  The goal is reached within
    ``goal_tol`` cells (and, if given, at a state where ``goal_free`` (36, ny, nx) is true: e.g.
    where a postural transition fits at that heading).  Returns (cost, states [(p, x, y, h)], moves, expansions),
    cost ``inf`` if there is no path within the bound."""
    ny, nx = occ_p.shape[2], occ_p.shape[3]
    (sx, sy, sh), (gx, gy) = start, goal
    if window is None:
        window = (min(sx, gx) - margin_cells, min(sy, gy) - margin_cells, max(sx, gx) + margin_cells,
                  max(sy, gy) + margin_cells)
    x0, y0 = max(0, window[0]), max(0, window[1])
    x1, y1 = min(nx, window[2] + 1), min(ny, window[3] + 1)
    sub = occ_p[:, :, y0:y1, x0:x1]  # this posture's layers only: a view (the search reads it strided)
    ys, xs = np.ogrid[0:sub.shape[2], 0:sub.shape[3]]
    # straight-line time to the goal square (within goal_tol cells): no lattice path is shorter
    reach = np.maximum(np.hypot(xs - (gx - x0), ys - (gy - y0)) - goal_tol * math.sqrt(2.0), 0.0)
    htab = (reach * resolution * packed.rate[posture])[None, :, :]
    start_state = ((sy - y0) * sub.shape[3] + (sx - x0)) * N_HEADINGS + sh
    found, expansions, g, parent, how, _ = _search(
        sub, _NO_TOCC, htab, start_state, gx - x0, gy - y0, 0, packed.offset, packed.dx, packed.dy, packed.dh,
        packed.cost, packed.cell_off, packed.cdx, packed.cdy, np.array([np.inf, np.inf]), 10_000_000, bound, posture,
        goal_tol, np.zeros((0, 0, 0), np.uint8) if goal_free is None
        else np.ascontiguousarray(goal_free[:, y0:y1, x0:x1], dtype=np.uint8), _NO_LUT, 0, 0, _NO_IDS, _NO_VALS, 1,
        packed.play_single)
    if found < 0:
        return np.inf, [], [], int(expansions)
    wy, wx = sub.shape[2], sub.shape[3]
    states, moves, s = [], [], found
    while s >= 0:
        if parent[s] >= 0:
            moves.append(packed.prims[how[s]])
        h = s % N_HEADINGS
        x = (s // N_HEADINGS) % wx
        y = (s // (N_HEADINGS * wx)) % wy
        states.append((posture, int(x + x0), int(y + y0), int(h)))
        s = parent[s]
    return float(g[found]), states[::-1], moves[::-1], int(expansions)
