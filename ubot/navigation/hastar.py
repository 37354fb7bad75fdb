"""Hierarchical A* (HA*) with automatically generated subgoals (Sec. 6.2.4).

Subgoals (the thesis placed them by hand, Fig. 6.8) are generated from the world:

* *boundaries*: where the set of afforded postures changes -- on each side of every
  border between regions affording different posture sets, one subgoal per 0.8 m of
  border (the postural transitions happen here, Fig. 6.7 left),
* *corners*: convex corners of each posture's obstacle map, offset into free space (the
  visibility around a corner, Fig. 6.7 right),
* *coverage*: a subgoal wherever free space is far from every other subgoal,

plus the start and the goal.  The subgoal graph has a node per (subgoal, posture it
affords; for prone also the arrival heading, since a prone robot cannot turn in place).
Its edges are single-posture lattice A* searches between subgoals in line of sight
(walls block the view; low obstacles do not), bounded by a cost limit from the
straight-line time (``bound_factor`` x it + ``bound_slack`` s); transitions are allowed
only at subgoals.  The abstract search is *lazy* A*: an edge enters the queue with its
straight-line lower bound and its local search runs only when it reaches the front.  Its
heuristic is a Dijkstra backwards from the goal over (subgoal, posture) with those lower
bounds and the transition costs (the abstract analogue of Sec. 6.2.3.2's table), so it
knows which stretches need a posture change.  Two shortcuts avoid searches: a balancing
edge whose straight line is free is costed at its straight-line time (balancing turns in
place), and a prone edge whose end lies beyond what the 1.2 m turn radius can reach
within the bound (:func:`forward_reach_length`) is dropped.  The abstract path is then
*refined*: each stretch between postural transitions is re-planned with the lattice A*
directly from one transition point to the next (Sec. 6.2.4).  The local searches check the
world's per-heading maps (the oriented prone footprint, :mod:`.world`); a subgoal affords
prone where some heading fits, and a stretch that precedes a transition must end at a state
whose heading the transition fits.
"""

from __future__ import annotations

import heapq
import itertools
import math
import time
from dataclasses import dataclass, field

import numpy as np
from numba import njit
from scipy.ndimage import distance_transform_edt, label
from scipy.sparse import csr_matrix
from scipy.sparse.csgraph import dijkstra

from .astar import PackedPrimitives, local_search
from .lattice import BALANCING, N_HEADINGS, PRONE, PRONE_MIN_RADIUS, TRANSITION_COST, make_primitives
from .world import World

__all__ = ["Subgoal", "generate_subgoals", "HierarchicalPlan", "plan_hierarchical", "line_of_sight",
           "forward_reach_length"]


@dataclass(frozen=True)
class Subgoal:
    x: int
    y: int
    kind: str  # boundary, corner, coverage, start, goal
    postures: tuple


def line_of_sight(occ: np.ndarray, a: tuple[int, int], b: tuple[int, int]) -> bool:
    """No occupied cell of ``occ`` (ny, nx) on the straight line from cell ``a`` to ``b``
    (one sample per cell along the longer axis, rounded to the nearest cell)."""
    return _line_free(occ, int(a[0]), int(a[1]), int(b[0]), int(b[1]))


@njit(cache=True)
def _line_free(occ, ax, ay, bx, by):
    # the samples of np.linspace(a, b, n), rounded half to even as np.rint, endpoint exact
    n = max(abs(bx - ax), abs(by - ay)) + 1
    sx = (bx - ax) / (n - 1) if n > 1 else 0.0
    sy = (by - ay) / (n - 1) if n > 1 else 0.0
    for k in range(n):
        x = bx if k == n - 1 else int(np.rint(ax + k * sx))
        y = by if k == n - 1 else int(np.rint(ay + k * sy))
        if occ[y, x]:
            return False
    return True


def forward_reach_length(du: float, dv: float, radius: float) -> float:
    """Length [m] of the shortest turn-then-straight path (Dubins CS) for a car that only
    drives forward with turn radius >= ``radius``, from the origin heading along +u to
    the point (du, dv); the straight distance if the point lies inside both turning
    circles (then a CC path is shorter and this is no bound)."""
    best = math.inf
    for side in (1.0, -1.0):  # left circle centre (0, R), right (0, -R)
        v = side * dv
        d = math.hypot(du, v - radius)
        if d < radius:
            continue
        phi = math.atan2(v - radius, du)
        arc = (phi - math.acos(radius / d) + math.pi / 2) % (2 * math.pi)
        best = min(best, radius * arc + math.sqrt(d * d - radius * radius))
    return best if math.isfinite(best) else math.hypot(du, dv)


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
    # within 0.6 m of each class (a Euclidean distance transform: a 30-cell disc dilation is slow)
    grown = [distance_transform_edt(~c) * res <= 0.6 if c.any() else c for c in classes]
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
    states: list  # refined lattice states (p, x, y, h); a postural transition is two states on one cell
    transitions: int
    abstract_expansions: int
    low_level_expansions: int
    local_searches: int
    subgoals: list = field(default_factory=list)
    time: float = 0.0  # s, subgoals + abstract search + refinement
    #: the parts of ``time`` [s]
    time_subgoals: float = 0.0
    time_abstract: float = 0.0
    time_refine: float = 0.0

    @property
    def expansions(self) -> int:
        return self.abstract_expansions


def plan_hierarchical(world: World, start: tuple[float, float, float], goal: tuple[float, float],
                      visibility: float = 2.5, bound_factor: float = 1.2, packed: PackedPrimitives | None = None,
                      subgoals: list[Subgoal] | None = None, weight: float = 1.0,
                      bound_slack: float = 0.5, prone_headings: int = N_HEADINGS) -> HierarchicalPlan:
    t0 = time.perf_counter()
    res = world.resolution
    packed = packed or PackedPrimitives(make_primitives(res))
    lattice_occ, tocc = world.lattice_occupancy()
    occ = [lattice_occ[0:1], lattice_occ[1:4]]  # per posture its layers: [layer, heading, y, x]
    walls = world.clearance <= 0.0  # what blocks the view: walls, not low obstacles or footprint margins
    transition_ok = tocc == 0  # (36, ny, nx): a transition fits at that heading
    s_cell, g_cell = world.cell(start[0], start[1]), world.cell(goal[0], goal[1])
    sgs = subgoals if subgoals is not None else generate_subgoals(world, s_cell, g_cell)
    t_subgoals = time.perf_counter() - t0
    start_i = next(i for i, s in enumerate(sgs) if s.kind == "start")
    goal_i = next(i for i, s in enumerate(sgs) if s.kind == "goal")
    h0 = int(round(start[2] / (2 * math.pi / N_HEADINGS))) % N_HEADINGS
    xy = np.array([(s.x, s.y) for s in sgs], dtype=float)
    cache: dict = {}
    low = searches = 0

    if N_HEADINGS % prone_headings:
        raise ValueError(f"prone_headings = {prone_headings} must divide the lattice's {N_HEADINGS} headings")
    coarse = N_HEADINGS // prone_headings

    def snap(hd: int) -> int:
        return (int(round(hd / coarse)) % prone_headings) * coarse

    def heading_to(i, j):
        return int(round(math.atan2(sgs[j].y - sgs[i].y, sgs[j].x - sgs[i].x) / (2 * math.pi / N_HEADINGS))) % N_HEADINGS

    def edge(i, j, p, h_start):
        """Local single-posture search from subgoal i (arriving with heading h_start) to j:
        (cost, heading at j)."""
        nonlocal low, searches
        key = (i, j, p, h_start)
        if key not in cache:
            straight = math.dist(xy[i], xy[j]) * res * packed.rate[p]
            bound = bound_factor * straight + bound_slack
            if p == BALANCING and line_of_sight(occ[p][0, 0], (sgs[i].x, sgs[i].y), (sgs[j].x, sgs[j].y)):
                # balancing turns in place: with the straight line free, driving it is the
                # edge (costed at the straight-line time; the refinement plans the lattice path)
                cache[key] = (straight, h_start)
                return cache[key]
            if p == PRONE:  # prune what the turn radius cannot reach within the bound
                a = h_start * 2 * math.pi / N_HEADINGS
                dx, dy = (xy[j] - xy[i]) * res
                du, dv = dx * math.cos(a) + dy * math.sin(a), -dx * math.sin(a) + dy * math.cos(a)
                if forward_reach_length(du, dv, PRONE_MIN_RADIUS) * packed.rate[p] > bound:
                    cache[key] = (math.inf, h_start)
                    return cache[key]
            cost, states, _, exp = local_search(occ[p], p, (sgs[i].x, sgs[i].y, h_start), (sgs[j].x, sgs[j].y),
                                                packed, res, bound)
            low += exp
            searches += 1
            cache[key] = (cost, states[-1][3] if states else h_start)
        return cache[key]

    visible_cache: dict = {}
    near = np.hypot(xy[:, None, 0] - xy[None, :, 0], xy[:, None, 1] - xy[None, :, 1]) * res <= visibility
    np.fill_diagonal(near, False)

    def visible(i):
        if i not in visible_cache:
            visible_cache[i] = [int(j) for j in np.flatnonzero(near[i])
                                if line_of_sight(walls, (sgs[i].x, sgs[i].y), (sgs[j].x, sgs[j].y))]
        return visible_cache[i]

    # Heuristic: Dijkstra backwards from the goal over (subgoal, posture) with straight-line
    # drive costs (a lower bound on every local search) and the transition costs: the
    # abstract analogue of Sec. 6.2.3.2's look-up table.  It knows which stretches need a
    # posture change, which a distance-only bound does not.
    n = len(sgs)
    rows, cols, vals = [], [], []
    for i in range(n):
        for p in (BALANCING, PRONE):
            if p not in sgs[i].postures:
                continue
            for j in visible(i):
                if p in sgs[j].postures:
                    rows.append(2 * i + p), cols.append(2 * j + p)
                    vals.append(math.dist(xy[i], xy[j]) * res * packed.rate[p])
        if BALANCING in sgs[i].postures and PRONE in sgs[i].postures:
            for a, b in ((BALANCING, PRONE), (PRONE, BALANCING)):
                rows.append(2 * i + a), cols.append(2 * i + b), vals.append(TRANSITION_COST[(a, b)])
    graph = csr_matrix((vals, (rows, cols)), shape=(2 * n, 2 * n))
    to_goal = dijkstra(graph.T.tocsr(), indices=2 * goal_i + BALANCING)

    def h(i, p=BALANCING):
        return weight * float(to_goal[2 * i + p])

    # Abstract A* over (subgoal, posture, arrival heading): a prone robot cannot turn in
    # place, so where it may go next depends on how it arrived.  Edges are evaluated
    # lazily (lazy A*): a drive edge enters the queue with its straight-line lower bound
    # and its local lattice search runs only when it comes to the front.
    start_node = (start_i, BALANCING, -1)
    g = {start_node: 0.0}
    parent = {start_node: None}
    tie = itertools.count()
    heap = [(h(start_i, BALANCING), next(tie), 0.0, start_node, None)]  # (f, tie, g, node, pending edge)
    closed = set()
    expansions = 0
    found = None
    while heap:
        f, _, gv, node, pending = heapq.heappop(heap)
        if pending is not None:  # evaluate the edge, then queue its real end node
            i, j, p, h_start = pending
            c, h_end = edge(i, j, p, h_start)
            # a prone arrival heading is kept to the nearest of ``prone_headings`` directions:
            # the next edge starts from it (the refinement re-plans the real headings)
            nxt = (j, p, -1 if p == BALANCING else snap(h_end))
            if math.isfinite(c) and nxt not in closed and gv + c < g.get(nxt, math.inf):
                g[nxt] = gv + c
                parent[nxt] = node
                heapq.heappush(heap, (gv + c + h(j, p), next(tie), gv + c, nxt, None))
            continue
        if node in closed or gv > g.get(node, math.inf):
            continue
        closed.add(node)
        expansions += 1
        i, p, hd = node
        if i == goal_i and p == BALANCING:
            found = node
            break
        succ = []
        if p == BALANCING:
            # balancing turns in place: its nodes carry no heading; a transition to prone may
            # face any visible prone neighbour first
            if PRONE in sgs[i].postures:
                for j in visible(i):
                    if PRONE in sgs[j].postures:
                        succ.append(((i, PRONE, heading_to(i, j)), TRANSITION_COST[(BALANCING, PRONE)]))
        elif BALANCING in sgs[i].postures:
            succ.append(((i, BALANCING, -1), TRANSITION_COST[(PRONE, BALANCING)]))
        for nxt, c in succ:  # transitions: exact costs, no search
            g2 = gv + c
            if nxt not in closed and g2 < g.get(nxt, math.inf):
                g[nxt] = g2
                parent[nxt] = node
                heapq.heappush(heap, (g2 + h(nxt[0], nxt[1]), next(tie), g2, nxt, None))
        for j in visible(i):
            if p in sgs[j].postures:
                bound = math.dist(xy[i], xy[j]) * res * packed.rate[p]  # no lattice path is shorter
                heapq.heappush(heap, (gv + bound + h(j, p), next(tie), gv, node,
                                      (i, j, p, heading_to(i, j) if p == BALANCING else hd)))
    t_abstract = time.perf_counter() - t0 - t_subgoals
    if found is None:
        return HierarchicalPlan(False, math.inf, math.inf, [], [], 0, expansions, low, searches, sgs,
                                time.perf_counter() - t0, t_subgoals, t_abstract)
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
        if len(stretch) == 1:  # a transition in place (e.g. back to balancing at the goal): one state
            states.append((p, *here))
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
    t_total = time.perf_counter() - t0
    return HierarchicalPlan(True, total, g[found], path, states, transitions, expansions, low, searches, sgs,
                            t_total, t_subgoals, t_abstract, t_total - t_subgoals - t_abstract)
