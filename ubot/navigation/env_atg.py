"""Environment ATGs with doors, and planning on them (Sec. 6.3-6.5).

A topological map (places with the postures they afford, edges labelled with the
postures that can traverse them and their costs, doors with priors and the places that
see them) becomes one ATG per combination of door states (Fig. 6.10-6.11):

* an aspect node per (place, posture afforded there); its aspect is the place and the
  posture, plus the door's state at places that see the door -- so the door is
  observable there and nowhere else;
* ``goto:<place>`` edges for drives (deterministic, cost = time), missing through a
  closed door; ``transition`` edges between a place's postures (19.0 s / 18.3 s,
  Table 6.1).

Navigation is an orient task (Eq. 6.2-6.3): c1 holds the goal place's balancing nodes of
every ATG.  :func:`atg_path` is a flat A* directly on one ATG (connectivity and costs from
its edges, a straight-line heuristic); it is not the hierarchical HA* of
:mod:`ubot.navigation.hastar`, which plans on the lattice.  :class:`NavigationPlanner` is
the ABP's expectimax over (action, expected observation) whose leaves are valued by the
expected ATG shortest-path cost to the goal, so it weighs looking at a door against the
certain but costly posture route.  :func:`exact_expectimax` computes the reference the
benchmarks compare first actions with: the same tree searched exhaustively, memoised,
deep enough that its lower and upper bounds meet.
"""

from __future__ import annotations

import itertools
import math
import time
from dataclasses import dataclass, field

import networkx as nx
import numpy as np
from scipy.sparse import coo_matrix
from scipy.sparse.csgraph import dijkstra

from ..belief.abp import Decision
from ..belief.atg import add_aspect_node, add_outcome, make_atg
from ..belief.compiled import CompiledModel, compile_atgs
from ..belief.tasks import orient
from .lattice import COSTS

__all__ = ["Place", "Road", "Door", "TopologicalMap", "s3_door_map", "two_rooms_door_map", "environment_atgs", "compile_environment",
           "atg_path", "cost_to_goal", "NavigationPlanner", "door_episode", "start_belief", "exact_expectimax",
           "ExactDecision"]

BAL, PRONE = "balancing", "prone"
RATE = {BAL: COSTS["drive_0.3_balancing"] / 0.3, PRONE: COSTS["drive_0.3_prone"] / 0.3}  # s per metre
TRANSITION = {(BAL, PRONE): COSTS["balancing_to_prone"], (PRONE, BAL): COSTS["prone_to_balancing"]}


@dataclass(frozen=True)
class Place:
    name: str
    xy: tuple[float, float]
    postures: tuple[str, ...]


@dataclass(frozen=True)
class Road:
    a: str
    b: str
    postures: tuple[str, ...]
    door: str | None = None


@dataclass(frozen=True)
class Door:
    name: str
    p_open: float
    seen_from: tuple[str, ...]


@dataclass
class TopologicalMap:
    places: list
    roads: list
    doors: list = field(default_factory=list)

    def place(self, name: str) -> Place:
        for p in self.places:
            if p.name == name:
                return p
        raise KeyError(f"no place {name!r}")

    def validate(self) -> None:
        names = {p.name for p in self.places}
        doors = {d.name for d in self.doors}
        for r in self.roads:
            for end in (r.a, r.b):
                if end not in names:
                    raise ValueError(f"road {r.a}-{r.b}: place {end!r} does not exist")
            for p in r.postures:
                if p not in self.place(r.a).postures or p not in self.place(r.b).postures:
                    raise ValueError(f"road {r.a}-{r.b}: posture {p!r} is not afforded at both ends")
            if r.door is not None and r.door not in doors:
                raise ValueError(f"road {r.a}-{r.b}: door {r.door!r} does not exist")
        for d in self.doors:
            if not 0.0 < d.p_open < 1.0:
                raise ValueError(f"door {d.name}: p_open = {d.p_open} must be in (0, 1)")


def s3_door_map(p_open: float = 0.5) -> TopologicalMap:
    """Scenario 3 (Fig. 6.2c) with a door connecting the rooms on the right (Sec. 6.5):
    13 places.  The hallway route needs four transitions (scoot, balance the rubble,
    scoot); the northern route through the door is cheap if the door is open."""
    both, b, p = (BAL, PRONE), (BAL,), (PRONE,)
    places = [Place("A", (2.0, 2.4), both), Place("A_east", (4.2, 2.4), both), Place("hall_in", (5.0, 2.4), p),
              Place("bend_in", (5.6, 2.5), both), Place("rubble", (6.1, 3.0), b), Place("bend_out", (6.6, 3.5), both),
              Place("hall_out", (7.6, 4.3), p), Place("B_south", (8.3, 5.0), both), Place("B", (8.6, 6.8), both),
              Place("A_north", (2.0, 4.0), both), Place("corridor", (3.6, 6.2), both),
              Place("door_view", (5.4, 6.8), both), Place("door", (6.3, 6.8), both)]
    roads = [Road("A", "A_east", both), Road("A_east", "hall_in", p), Road("hall_in", "bend_in", p),
             Road("bend_in", "rubble", b), Road("rubble", "bend_out", b), Road("bend_out", "hall_out", p),
             Road("hall_out", "B_south", p), Road("B_south", "B", both), Road("A", "A_north", both),
             Road("A_north", "corridor", both), Road("corridor", "door_view", both), Road("door_view", "door", both),
             Road("door", "B", both, door="door1")]
    topo = TopologicalMap(places, roads, [Door("door1", p_open, ("door_view", "door"))])
    topo.validate()
    return topo


def two_rooms_door_map(p_open: float = 0.5) -> TopologicalMap:
    """The places of :func:`~ubot.navigation.scenarios.door_world` (Sec. 6.5's door domain,
    balancing only): A, the door's viewpoint, B through the door, and the way round by the
    corridor (A_north, B_north).  The door is seen from ``door_view`` only."""
    from .scenarios import DOOR_PLACES

    b = (BAL,)
    places = [Place(name, xy, b) for name, xy in DOOR_PLACES.items()]
    roads = [Road("A", "door_view", b), Road("door_view", "B", b, door="door1"), Road("A", "A_north", b),
             Road("A_north", "B_north", b), Road("B_north", "B", b)]
    topo = TopologicalMap(places, roads, [Door("door1", p_open, ("door_view",))])
    topo.validate()
    return topo


def environment_atgs(topo: TopologicalMap) -> tuple[list, list]:
    """One ATG per combination of door states, and its prior probability."""
    topo.validate()
    atgs, priors = [], []
    for states in itertools.product((True, False), repeat=len(topo.doors)):
        is_open = {d.name: s for d, s in zip(topo.doors, states)}
        label = "-".join(f"{d.name}_{'open' if s else 'closed'}" for d, s in zip(topo.doors, states)) or "map"
        g = make_atg(label)
        for pl in topo.places:
            seen = [d for d in topo.doors if pl.name in d.seen_from]
            for posture in pl.postures:
                key = f"{pl.name}/{posture}" + "".join(f"/{d.name}:{'open' if is_open[d.name] else 'closed'}"
                                                      for d in seen)
                feats = [{"type": "place", "id": pl.name, "mean": [pl.xy[0], pl.xy[1], 0.0],
                          "cov": (0.01 * np.eye(3)).tolist()}]
                add_aspect_node(g, (pl.name, posture), key, feats, place=pl.name, posture=posture)
        for pl in topo.places:
            if len(pl.postures) == 2:
                for p, q in ((BAL, PRONE), (PRONE, BAL)):
                    add_outcome(g, (pl.name, p), "transition", "TRANSITION", {"to": q}, (pl.name, q), 1.0,
                                TRANSITION[(p, q)])
        for r in topo.roads:
            if r.door is not None and not is_open[r.door]:
                continue  # no passage through a closed door
            length = math.dist(topo.place(r.a).xy, topo.place(r.b).xy)
            for a, b in ((r.a, r.b), (r.b, r.a)):
                for posture in r.postures:
                    add_outcome(g, (a, posture), f"goto:{b}", "DRIVE", {"target": list(topo.place(b).xy)},
                                (b, posture), 1.0, RATE[posture] * length)
        atgs.append(g)
        priors.append(float(np.prod([d.p_open if s else 1 - d.p_open for d, s in zip(topo.doors, states)])))
    return atgs, priors


def compile_environment(topo: TopologicalMap, goal: str, eps: float = 0.0):
    """(model, task, priors): the compiled ATGs and the orient task 'balancing at ``goal``'."""
    atgs, priors = environment_atgs(topo)
    model = compile_atgs(atgs, eps=eps)
    goal_mask = np.zeros(model.n, dtype=bool)
    for o, nodes in enumerate(model.node_ids):
        for k, node in enumerate(nodes):
            goal_mask[model.node_offset[o] + k] = node == (goal, BAL)
    task = orient(model, goal_mask, name=f"navigate to {goal}")
    prior = {model.objects[o]: priors[[g.graph["object"] for g in atgs].index(model.objects[o])]
             for o in range(model.n_objects)}
    return model, task, prior


def start_belief(model: CompiledModel, prior: dict, place: str, posture: str = BAL) -> np.ndarray:
    b = np.zeros(model.n)
    for o, name in enumerate(model.objects):
        b[model.node_index(o, (place, posture))] = prior[name]
    return b / b.sum()


def atg_path(g: nx.MultiDiGraph, start, goal) -> tuple[list, float]:
    """A* on the ATG itself (a flat search over its edges, costs from the ATG, straight-line
    heuristic); the name HA* belongs to :func:`ubot.navigation.hastar.plan_hierarchical`."""
    simple = nx.DiGraph()
    for u, v, d in g.edges(data=True):
        if u != v and (not simple.has_edge(u, v) or simple[u][v]["cost"] > d["cost"]):
            simple.add_edge(u, v, cost=d["cost"], action=d["action"])
    pos = {n: np.array(g.nodes[n]["aspect"]["features"][0]["mean"][:2]) for n in g.nodes}
    rate = min(RATE.values())
    path = nx.astar_path(simple, start, goal, heuristic=lambda a, b: float(np.linalg.norm(pos[a] - pos[b])) * rate,
                         weight="cost")
    return path, float(sum(simple[a][b]["cost"] for a, b in zip(path, path[1:])))


def cost_to_goal(model: CompiledModel, goal_mask: np.ndarray) -> np.ndarray:
    """Shortest-path cost from every aspect node to the goal set of its own ATG (Dijkstra)."""
    rows, cols, vals = [], [], []
    for a in range(len(model.actions)):
        T = model.transition_matrix(a).tocoo()
        keep = (T.row != T.col) & (T.data > 0)
        rows.append(T.row[keep])
        cols.append(T.col[keep])
        vals.append(model.cost_of[a][T.row[keep]])
    G = coo_matrix((np.concatenate(vals), (np.concatenate(rows), np.concatenate(cols))), shape=(model.n, model.n))
    d = dijkstra(G.T.tocsr(), directed=True, indices=np.nonzero(goal_mask)[0], min_only=True)
    return d


class NavigationPlanner:
    """The ABP's depth-d expectimax for navigation: ``Q(b, a) = cost(a) + E_z V(b_az)``,
    leaves valued by the expected cost to the goal under the belief; only actions
    available at the believed nodes are considered (Algorithm 2, line 5)."""

    def __init__(self, model: CompiledModel, task, depth: int = 4, time_budget: float = 1.0):
        self.model, self.task, self.depth, self.time_budget = model, task, depth, time_budget
        goal = task.cell_of_node == task.goal_cell
        self.h = cost_to_goal(model, goal)
        self.goal = goal
        self.nodes = 0

    def _leaf(self, b):
        return float(b @ np.where(np.isfinite(self.h), self.h, 1e4))

    def _value(self, b, d):
        if d == 0 or b[self.goal].sum() > 1 - 1e-9:
            return self._leaf(b)
        return min(q for _, q in self._qs(b, d))

    def _qs(self, b, d):
        m = self.model
        out = []
        for a in range(len(m.actions)):
            if m.available[a] @ b < 0.999:
                continue
            b_bar = m.predict(b, a)
            cost = float(m.cost_of[a] @ b)
            mass = np.bincount(m.aspect_of_node, weights=b_bar, minlength=len(m.aspect_keys))
            q = cost
            for z in np.nonzero(mass > 1e-12)[0]:
                post = b_bar * m.likelihood(int(z))
                post /= post.sum()
                self.nodes += 1
                q += mass[z] * self._value(post, d - 1)
            out.append((a, q))
        return out

    def plan(self, belief, feasible=None) -> Decision:
        start = time.perf_counter()
        self.nodes = 0
        qs = sorted(self._qs(np.asarray(belief, float), self.depth), key=lambda t: t[1])
        if not qs:
            raise RuntimeError("no action is available at the believed place")
        a, q = qs[0]
        return Decision(None, self.model.actions[a], a, -q, self.depth, time.perf_counter() - start,
                        [(-qq, None, self.model.actions[aa]) for aa, qq in qs])


@dataclass(frozen=True)
class ExactDecision:
    action: str  # the optimal first action
    cost: float  # its expected cost to the goal [s]
    depth: int  # the search depth at which the bounds met
    margin: float  # [s] by which every other first action is worse (a lower bound on the difference)


def exact_expectimax(model: CompiledModel, task, belief, max_depth: int = 80) -> ExactDecision:
    """The optimal first action at ``belief`` by exhaustive expectimax over (action, observation),
    ``Q(b, a) = cost(a) + sum_z p(z) V(b_az)``, memoised on the belief.  Searched to depth d
    twice: with leaves valued by the expected shortest-path cost (a lower bound: no policy
    does better than knowing the world) and with leaves at +inf (an upper bound: the best
    policy that reaches the goal within d actions).  d doubles until the best action's two
    bounds meet and every other action's lower bound is above them, which proves it optimal;
    refused if ``max_depth`` does not suffice."""
    b0 = np.asarray(belief, float)
    planner = NavigationPlanner(model, task, depth=1)
    m, goal, h = model, planner.goal, np.where(np.isfinite(planner.h), planner.h, np.inf)

    def solve(depth: int, optimistic: bool):
        memo = {}

        def value(b, d):
            if b[goal].sum() > 1 - 1e-9:
                return 0.0
            if d == 0:
                return float(b @ np.where(np.isfinite(h), h, 1e4)) if optimistic else math.inf
            key = (b.round(12).tobytes(), d)
            if key not in memo:
                memo[key] = min((q for _, q in qs(b, d)), default=math.inf)
            return memo[key]

        def qs(b, d):
            out = []
            for a in range(len(m.actions)):
                if m.available[a] @ b < 0.999:
                    continue
                b_bar = m.predict(b, a)
                q = float(m.cost_of[a] @ b)
                mass = np.bincount(m.aspect_of_node, weights=b_bar, minlength=len(m.aspect_keys))
                for z in np.nonzero(mass > 1e-12)[0]:
                    post = b_bar * m.likelihood(int(z))
                    q += mass[z] * value(post / post.sum(), d - 1)
                out.append((a, q))
            return sorted(out, key=lambda t: t[1])

        return qs(b0, depth)

    depth = 4
    while depth <= max_depth:
        low, high = dict(solve(depth, True)), dict(solve(depth, False))
        a = min(high, key=high.get) if high else None
        if a is not None and math.isfinite(high[a]) and abs(high[a] - low[a]) < 1e-9:
            others = min((q for k, q in low.items() if k != a), default=math.inf)
            if others > high[a] + 1e-9:  # every other first action costs more, even optimistically
                return ExactDecision(m.actions[a], float(high[a]), depth, float(others - high[a]))
        depth *= 2
    raise RuntimeError(f"exact_expectimax: the bounds did not meet within max_depth = {max_depth}")


def door_episode(topo: TopologicalMap, door_open: bool, planner_factory=None, start: str = "A", goal: str = "B",
                 max_actions: int = 40) -> dict:
    """The robot starts with the door unknown; the world's door is ``door_open``."""
    from ..belief.episode import run_episode
    from ..belief.sim import AtgSimulator

    model, task, prior = compile_environment(topo, goal)
    planner = (planner_factory or (lambda m, t: NavigationPlanner(m, t)))(model, task)
    truth = next(o for o, name in enumerate(model.objects) if name.endswith("open") == door_open)
    sim = AtgSimulator(model, truth, model.node_index(truth, (start, BAL)) - int(model.node_offset[truth]),
                       np.random.default_rng(0))

    def at_goal() -> bool:
        return model.node_ids[truth][sim.local_node] == (goal, BAL)

    log = run_episode(model, planner, sim, start_belief(model, prior, start), max_actions,
                      stop=lambda b: task.succeeded([b], 0.99) and at_goal())
    return {"reached": bool(at_goal()), "actions": [d.action for d in log.decisions], "cost": log.cost,
            "planning_times": log.planning_times, "door_belief": float(log.final[model.nodes_of(truth)].sum())}
