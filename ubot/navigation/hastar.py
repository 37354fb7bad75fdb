"""Hierarchical A* (HA*) with automatically generated subgoals (Sec. 6.2.4).

Subgoals (the thesis placed them by hand, Fig. 6.8) are generated from the world:

* *boundaries*: where the set of afforded postures changes -- on each side of every
  border between regions affording different posture sets, one subgoal per 0.8 m of
  border (the postural transitions happen here, Fig. 6.7 left),
* *corners*: convex corners of each posture's obstacle map, offset into free space (the
  visibility around a corner, Fig. 6.7 right),
* *coverage*: a subgoal wherever free space is far from every other subgoal,

plus the start and the goal.  The subgoal graph has a node per (subgoal, posture it
affords).  Its edges are single-posture lattice A* searches between subgoals in line of
sight (walls block the view; low obstacles do not), starting with the heading the
abstract path arrived with, bounded by a cost limit from the straight-line heuristic, evaluated when the
abstract A* first needs them; transitions are allowed only at subgoals.  The abstract
path is then *refined*: each stretch between postural transitions is re-planned with the
lattice A* directly from one transition point to the next (Sec. 6.2.4).
"""

from __future__ import annotations

import heapq
import math
import time
from dataclasses import dataclass, field

import numpy as np
from scipy.ndimage import binary_dilation, label

from .astar import PackedPrimitives, local_search
from .lattice import BALANCING, N_HEADINGS, PRONE, TRANSITION_COST, make_primitives
from .world import World, disc

__all__ = ["Subgoal", "generate_subgoals", "HierarchicalPlan", "plan_hierarchical", "line_of_sight"]


@dataclass(frozen=True)
class Subgoal:
    x: int
    y: int
    kind: str  # boundary, corner, coverage, start, goal
    postures: tuple


def line_of_sight(occ: np.ndarray, a: tuple[int, int], b: tuple[int, int]) -> bool:
    n = int(max(abs(b[0] - a[0]), abs(b[1] - a[1]))) + 1
    xs = np.rint(np.linspace(a[0], b[0], n)).astype(int)
    ys = np.rint(np.linspace(a[1], b[1], n)).astype(int)
    return not occ[ys, xs].any()


def _free_postures(world: World, x: int, y: int) -> tuple:
    return tuple(p for p, name in ((BALANCING, "balancing"), (PRONE, "prone")) if not world.obstacles(name)[y, x])


def generate_subgoals(world: World, start: tuple[int, int], goal: tuple[int, int], spacing: float = 1.5,
                      corner_offset: float = 0.2, border_spacing: float = 0.8,
                      corner_spacing: float = 0.6) -> list[Subgoal]:
    res = world.resolution
    free_b, free_p = ~world.obstacles("balancing"), ~world.obstacles("prone")
    both = free_b & free_p
    subgoals: list[Subgoal] = []

    def add(x, y, kind):
        post = _free_postures(world, x, y)
        if post:
            subgoals.append(Subgoal(int(x), int(y), kind, post))

    # boundaries: on each side of every border between terrain regions that afford different
    # posture sets (the annotated map, not the footprint-dilated obstacle maps)
    aff_b, aff_p = world.affords("balancing"), world.affords("prone")
    classes = [aff_b & aff_p, aff_b & ~aff_p, aff_p & ~aff_b]
    grown = [binary_dilation(c, structure=disc(0.6 / res)) for c in classes]
    for k, region in enumerate(classes):
        for j in range(len(classes)):
            if j == k or not classes[j].any():
                continue
            band = region & grown[j] & (free_b | free_p)
            labels, n = label(band, structure=np.ones((3, 3)))
            for c in range(1, n + 1):
                ys, xs = np.nonzero(labels == c)
                prefer = both[ys, xs]  # transitions need both postures to fit
                if prefer.any():
                    ys, xs = ys[prefer], xs[prefer]
                order = np.argsort((xs - xs.mean()) ** 2 + (ys - ys.mean()) ** 2)
                chosen = []
                for i in order:
                    if all(math.hypot(xs[i] - cx, ys[i] - cy) * res >= border_spacing for cx, cy in chosen):
                        chosen.append((xs[i], ys[i]))
                        add(xs[i], ys[i], "boundary")
    # convex corners of each posture's free space
    off = int(round(corner_offset / res))
    for free in (free_b, free_p):
        occ = ~free
        for dx, dy in ((1, 1), (1, -1), (-1, 1), (-1, -1)):
            diag = np.roll(np.roll(occ, -dy, axis=0), -dx, axis=1)
            side_x = np.roll(occ, -dx, axis=1)
            side_y = np.roll(occ, -dy, axis=0)
            corner = free & diag & ~side_x & ~side_y
            for y, x in np.argwhere(corner):
                cx, cy = x - dx * off, y - dy * off
                if 0 <= cx < world.shape[1] and 0 <= cy < world.shape[0] and free[cy, cx]:
                    if all(math.hypot(cx - s.x, cy - s.y) * res > corner_spacing for s in subgoals
                           if s.kind == "corner"):
                        add(cx, cy, "corner")
    add(*start, "start")
    add(*goal, "goal")
    # coverage: free space far from every subgoal
    step = max(1, int(round(spacing / 2 / res)))
    anyfree = free_b | free_p
    for y in range(0, world.shape[0], step):
        for x in range(0, world.shape[1], step):
            if anyfree[y, x] and all(math.hypot(x - s.x, y - s.y) * res > spacing for s in subgoals):
                add(x, y, "coverage")
    return subgoals


@dataclass
class HierarchicalPlan:
    found: bool
    cost: float  # refined path cost [s]
    abstract_cost: float
    abstract_path: list  # [(subgoal index, posture)]
    states: list  # refined lattice states
    transitions: int
    abstract_expansions: int
    low_level_expansions: int
    local_searches: int
    subgoals: list = field(default_factory=list)
    time: float = 0.0  # s, subgoals + abstract search + refinement

    @property
    def expansions(self) -> int:
        return self.abstract_expansions


def plan_hierarchical(world: World, start: tuple[float, float, float], goal: tuple[float, float],
                      visibility: float = 2.5, bound_factor: float = 1.5, packed: PackedPrimitives | None = None,
                      subgoals: list[Subgoal] | None = None) -> HierarchicalPlan:
    t0 = time.perf_counter()
    res = world.resolution
    packed = packed or PackedPrimitives(make_primitives(res))
    occ = [world.obstacles("balancing").astype(np.uint8), world.obstacles("prone").astype(np.uint8)]
    walls = world.clearance <= 0.0  # what blocks the view: walls, not low obstacles or footprint margins
    transition_ok = (occ[0] == 0) & (occ[1] == 0)
    s_cell, g_cell = world.cell(start[0], start[1]), world.cell(goal[0], goal[1])
    sgs = subgoals if subgoals is not None else generate_subgoals(world, s_cell, g_cell)
    start_i = next(i for i, s in enumerate(sgs) if s.kind == "start")
    goal_i = next(i for i, s in enumerate(sgs) if s.kind == "goal")
    h0 = int(round(start[2] / (2 * math.pi / N_HEADINGS))) % N_HEADINGS
    xy = np.array([(s.x, s.y) for s in sgs], dtype=float)
    rate_min = min(packed.rate)
    cache: dict = {}
    low = searches = 0

    def heading_to(i, j):
        return int(round(math.atan2(sgs[j].y - sgs[i].y, sgs[j].x - sgs[i].x) / (2 * math.pi / N_HEADINGS))) % N_HEADINGS

    def edge(i, j, p, h_start):
        """Local single-posture search from subgoal i (arriving with heading h_start) to j:
        (cost, heading at j)."""
        nonlocal low, searches
        key = (i, j, p, h_start)
        if key not in cache:
            straight = math.dist(xy[i], xy[j]) * res * packed.rate[p]
            bound = bound_factor * straight + 1.0
            cost, states, _, exp = local_search(occ[p], p, (sgs[i].x, sgs[i].y, h_start), (sgs[j].x, sgs[j].y),
                                                packed, res, bound)
            low += exp
            searches += 1
            cache[key] = (cost, states[-1][3] if states else h_start)
        return cache[key]

    def h(i):
        return math.dist(xy[i], xy[goal_i]) * res * rate_min / 1.0824

    # abstract A* over (subgoal, posture, arrival heading): a prone robot cannot turn in
    # place, so where it may go next depends on how it arrived
    start_node = (start_i, BALANCING, -1)
    g = {start_node: 0.0}
    parent = {start_node: None}
    heap = [(h(start_i), 0.0, start_node)]
    closed = set()
    expansions = 0
    found = None
    while heap:
        f, gv, node = heapq.heappop(heap)
        if node in closed:
            continue
        closed.add(node)
        expansions += 1
        i, p, hd = node
        if i == goal_i and p == BALANCING:
            found = node
            break
        succ = []
        visible = [j for j in range(len(sgs)) if j != i and math.dist(xy[i], xy[j]) * res <= visibility
                   and line_of_sight(walls, (sgs[i].x, sgs[i].y), (sgs[j].x, sgs[j].y))]
        if p == BALANCING:
            # balancing turns in place: its nodes carry no heading; a transition to prone may
            # face any visible prone neighbour first
            if PRONE in sgs[i].postures:
                for j in visible:
                    if PRONE in sgs[j].postures:
                        succ.append(((i, PRONE, heading_to(i, j)), TRANSITION_COST[(BALANCING, PRONE)]))
        elif BALANCING in sgs[i].postures:
            succ.append(((i, BALANCING, -1), TRANSITION_COST[(PRONE, BALANCING)]))
        for j in visible:
            if p not in sgs[j].postures:
                continue
            c, h_end = edge(i, j, p, heading_to(i, j) if p == BALANCING else hd)
            if math.isfinite(c):
                succ.append(((j, p, -1 if p == BALANCING else h_end), c))
        for nxt, c in succ:
            g2 = gv + c
            if nxt not in closed and g2 < g.get(nxt, math.inf):
                g[nxt] = g2
                parent[nxt] = node
                heapq.heappush(heap, (g2 + h(nxt[0]), g2, nxt))
    if found is None:
        return HierarchicalPlan(False, math.inf, math.inf, [], [], 0, expansions, low, searches, sgs,
                                time.perf_counter() - t0)
    path, n = [], found
    while n is not None:
        path.append(n[:2])
        n = parent[n]
    path.reverse()
    # refinement: re-plan each single-posture stretch between transitions directly
    stretches, cur = [], [path[0]]
    for a, b in zip(path, path[1:]):
        if a[1] != b[1]:
            stretches.append(cur)
            cur = [b]
        else:
            cur.append(b)
    stretches.append(cur)
    states, total = [], 0.0
    here = (s_cell[0], s_cell[1], h0)  # each stretch starts where the previous one ended
    transitions = len(stretches) - 1
    for k, stretch in enumerate(stretches):
        p = stretch[0][1]
        b = sgs[stretch[-1][0]]
        if k > 0:
            total += TRANSITION_COST[(1 - p, p)]
        if len(stretch) == 1:
            continue
        pts = np.array([(sgs[i].x, sgs[i].y) for i, _ in stretch])
        margin = 25
        window = (int(pts[:, 0].min()) - margin, int(pts[:, 1].min()) - margin, int(pts[:, 0].max()) + margin,
                  int(pts[:, 1].max()) + margin)
        last = k == len(stretches) - 1
        tol = 1 if b.kind == "goal" else 3  # the goal itself within one cell, like the lattice A*
        # an intermediate stretch must end where the next postural transition fits
        cost, seg, _, exp = local_search(occ[p], p, here, (b.x, b.y), packed, res, window=window,
                                         goal_tol=tol, goal_free=None if last else transition_ok)
        low += exp
        searches += 1
        if not math.isfinite(cost):  # the abstract path still holds: follow its edges instead
            cost, seg = 0.0, []
            for n_edge, ((i, _), (j, _)) in enumerate(zip(stretch, stretch[1:])):
                final = n_edge == len(stretch) - 2
                c, part, _, exp = local_search(occ[p], p, here, (sgs[j].x, sgs[j].y), packed, res,
                                               goal_tol=1 if sgs[j].kind == "goal" else 3,
                                               goal_free=transition_ok if final and not last else None)
                low += exp
                cost += c
                seg += part
                if part:
                    here = (part[-1][1], part[-1][2], part[-1][3])
        total += cost
        states += seg
        if seg:
            here = (seg[-1][1], seg[-1][2], seg[-1][3])
    return HierarchicalPlan(True, total, g[found], path, states, transitions, expansions, low, searches, sgs,
                            time.perf_counter() - t0)
