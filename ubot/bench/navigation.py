"""Dexterous mobility: lattice A* and hierarchical A* on S1-S3 (Tables 6.2, 6.3), and
the planners on the environment ATGs with a door (Sec. 6.5).

For each scenario: A*'s search time, expansions, path cost and transitions against
Table 6.2 (0.21 s / 7,327; 0.51 s / 22,850; 192.73 s / 4,798,315; A* runs with the corridor
heuristic of ``ubot.navigation.heuristic`` -- the lattice's cost-to-go, found by a backward search
over the states of a corridor around the 2-D route, whose time is in A*'s and whose states are
reported beside A*'s expansions, since the thesis's heuristic was a 2-D table alone; its
free-space table is built once per primitive set and timed apart), and HA*'s time,
abstract expansions, local searches and path cost against Table 6.3 (1.82 s / 28,
6.54 s / 73, 13.01 s / 144) and against the optimal A* cost.  Then the door map (13
places, 2 ATGs): a flat A* on each ATG, the ABP-style expectimax, PBVI and HSVI -- their
first action, against the optimal one an exhaustive expectimax computes, and decision time.
Goals: A* >= 250,000 expansions/s; HA* on S3 >= 10x faster than A* within 15% of the optimal
cost; A* on an ATG < 10 ms; ABP < 100 ms per decision.
"""

from __future__ import annotations

import math
import time

from tqdm import tqdm

from ..argtypes import positive_int
from . import BenchResult

DESCRIPTION = __doc__
THESIS_62 = {"S1": (0.21, 7327), "S2": (0.51, 22850), "S3": (192.73, 4798315)}
THESIS_63 = {"S1": (1.82, 28), "S2": (6.54, 73), "S3": (13.01, 144)}
KEYS = {}
for _s in ("S1", "S2", "S3"):
    for _k, _d in (("astar_time_s", "A* search time incl. the heuristic table [s]"),
                   ("astar_expansions", "A* expanded states"),
                   ("astar_found", "1 if A* found a plan (0: none; then the cost keys are left out)"),
                   ("hastar_found", "1 if HA* found a plan"),
                   ("astar_cost_s", "A* path cost (time) [s]"),
                   ("astar_heuristic_s", "A*'s heuristic tables, part of the A* time [s]"),
                   ("astar_heuristic_states", "lattice states the corridor heuristic's backward search covered"),
                   ("astar_transitions", "A* postural transitions"),
                   ("astar_expansions_per_s", "A* expansions per second (compiled search)"),
                   ("hastar_time_s", "HA* time: subgoals, abstract search with local searches, refinement [s]"),
                   ("hastar_query_s", "HA* without its subgoal generation: abstract search + refinement [s]"),
                   ("hastar_expansions", "HA* abstract (subgoal-graph) expansions"),
                   ("hastar_local_searches", "HA* low-level lattice searches"),
                   ("hastar_cost_s", "HA* refined path cost [s]"), ("hastar_transitions", "HA* transitions"),
                   ("hastar_cost_ratio", "HA* cost / optimal A* cost (goal <= 1.15)"),
                   ("hastar_speedup", "A* time / HA* time (goal on S3 >= 10)")):
        KEYS[f"{_s}_{_k}"] = f"{_s}: {_d}"
KEYS.update({
    "atg_astar_ms": "door map: A* on one ATG (flat, its edges), per plan [ms] (goal < 10)",
    "atg_abp_ms": "door map: expectimax (ABP) decision time at the start [ms] (goal < 100)",
    "atg_abp_first_is_look": "1 if the ABP's first action is the optimal one (exhaustive expectimax: look at the door)",
    "atg_abp_reaches_goal_open": "1 if the door episode reaches the goal with the door open",
    "atg_abp_reaches_goal_closed": "1 if the door episode reaches the goal with the door closed",
    "atg_pbvi_s": "door map: PBVI (10 points, horizon 7) decision time [s]",
    "atg_pbvi_first_is_look": "1 if PBVI's first action is that optimal one",
    "atg_hsvi_s": "door map: HSVI decision time [s]",
    "atg_hsvi_first_is_look": "1 if HSVI's first action is that optimal one",
    "astar_free_space_table_s": "A*'s free-space heading table, built once per primitive set (not in the A* times) [s]",
})


#: left out when a planner finds no plan (an infinite cost)
_COST_KEYS = ("astar_cost_s", "hastar_cost_s", "hastar_cost_ratio")


def optional_keys(args) -> set:
    """Keys of the scenarios left out with --scenarios, and the costs of plans not found."""
    return {k for k in KEYS if k[:2] in ("S1", "S2", "S3") and (k[:2] not in args.scenarios or k[3:] in _COST_KEYS)}


def add_arguments(parser) -> None:
    parser.add_argument("--scenarios", nargs="+", default=["S1", "S2", "S3"], choices=["S1", "S2", "S3"],
                        help="which scenarios (default all; the JSON then has only their keys)")
    parser.add_argument("--repeats", type=positive_int, default=3,
                        help="time each planner this many times and report the median (default 3)")


def run(args) -> BenchResult:
    from ..belief.atg_pomdp import atg_pomdp
    from ..belief.hsvi import HsviPlanner
    from ..belief.pbvi import PbviPlanner
    from ..navigation.astar import PackedPrimitives, plan_lattice
    from ..navigation.env_atg import (NavigationPlanner, atg_path, compile_environment, door_episode,
                                      environment_atgs, exact_expectimax, s3_door_map, start_belief)
    from ..navigation.hastar import plan_hierarchical
    from ..navigation.heuristic import free_space_table
    from ..navigation.lattice import make_primitives
    from ..navigation.scenarios import GOAL, START, scenario

    ps = make_primitives()
    packed = PackedPrimitives(ps)
    plan_lattice(scenario("S1"), START, GOAL, primitives=ps, max_expansions=10)  # compile the numba core
    t0 = time.perf_counter()
    free_space_table(make_primitives())  # timed on a fresh set (compiled): the searches reuse ps's, cached
    free_table_s = time.perf_counter() - t0
    plan_hierarchical(scenario("S1"), START, GOAL, packed=packed)
    figures, rows = {"astar_free_space_table_s": free_table_s}, []
    if args.repeats < 1:
        raise ValueError(f"--repeats = {args.repeats} must be >= 1")

    def timed(fn):
        runs = []
        for _ in range(args.repeats):
            t0 = time.perf_counter()
            out = fn()
            runs.append((time.perf_counter() - t0, out))
        runs.sort(key=lambda r: r[0])
        return runs[len(runs) // 2]

    for name in tqdm(args.scenarios, desc="bench navigation", leave=False):
        w = scenario(name)
        ta, a = timed(lambda: plan_lattice(w, START, GOAL, primitives=ps))
        th, h = timed(lambda: plan_hierarchical(w, START, GOAL, packed=packed))
        figures[f"{name}_hastar_query_s"] = h.time_abstract + h.time_refine
        figures.update({f"{name}_astar_time_s": ta, f"{name}_astar_expansions": float(a.expansions),
                        f"{name}_astar_heuristic_s": a.heuristic_time,
                        f"{name}_astar_heuristic_states": float(a.heuristic_states),
                        f"{name}_astar_cost_s": a.cost, f"{name}_astar_transitions": float(a.transitions),
                        f"{name}_astar_expansions_per_s": a.expansions_per_second,
                        f"{name}_hastar_time_s": th, f"{name}_hastar_expansions": float(h.abstract_expansions),
                        f"{name}_hastar_local_searches": float(h.local_searches), f"{name}_hastar_cost_s": h.cost,
                        f"{name}_hastar_transitions": float(h.transitions), f"{name}_hastar_cost_ratio": h.cost / a.cost,
                        f"{name}_hastar_speedup": ta / th,
                        f"{name}_astar_found": float(a.found), f"{name}_hastar_found": float(h.found)})
        for k in _COST_KEYS:  # no plan: no cost
            if not math.isfinite(figures[f"{name}_{k}"]):
                del figures[f"{name}_{k}"]
        rows.append([name, "A*", ta, f"{a.expansions:,} (heuristic {a.heuristic_states:,})", a.cost, a.transitions,
                     f"{THESIS_62[name][0]} s / {THESIS_62[name][1]:,}"])
        rows.append([name, "HA*", th, f"{h.abstract_expansions} ({h.local_searches} local)", h.cost, h.transitions,
                     f"{THESIS_63[name][0]} s / {THESIS_63[name][1]}"])
    topo = s3_door_map()
    atgs, _ = environment_atgs(topo)
    t0 = time.perf_counter()
    for g in atgs:
        atg_path(g, ("A", "balancing"), ("B", "balancing"))
    figures["atg_astar_ms"] = 1e3 * (time.perf_counter() - t0) / len(atgs)
    model, task, prior = compile_environment(topo, "B")
    b = start_belief(model, prior, "A")
    d = NavigationPlanner(model, task).plan(b)
    look = exact_expectimax(model, task, b).action  # the optimal first action, computed (goto:A_north: look)
    figures["atg_abp_ms"] = 1e3 * d.planning_time
    figures["atg_abp_first_is_look"] = float(d.action == look)
    figures["atg_abp_reaches_goal_open"] = float(door_episode(topo, True)["reached"])
    figures["atg_abp_reaches_goal_closed"] = float(door_episode(topo, False)["reached"])
    ap = atg_pomdp(model, task, discount=0.99)
    dp = PbviPlanner(ap.pomdp, 10, 7, initial=ap.initial, to_state=ap.to_state).plan(b)
    figures["atg_pbvi_s"], figures["atg_pbvi_first_is_look"] = dp.planning_time, float(dp.action == look)
    dh = HsviPlanner(ap.pomdp, time_budget=2.0, target_gap=0.01, initial=ap.initial, to_state=ap.to_state).plan(b)
    figures["atg_hsvi_s"], figures["atg_hsvi_first_is_look"] = dh.planning_time, float(dh.action == look)
    for label, t, act in (("A* on each ATG", figures["atg_astar_ms"] / 1e3, "full path"),
                          ("ABP (expectimax)", d.planning_time, d.action), ("PBVI 10/7", dp.planning_time, dp.action),
                          ("HSVI", dh.planning_time, dh.action)):
        rows.append(["door map", label, t, "-", "-", "-", f"first action {act}"])
    notes = [f"median of {args.repeats} runs per planner; HA* time includes its subgoal generation"]
    if "S3" in args.scenarios and "S3_hastar_cost_ratio" not in figures:
        notes.append(f"S3: no plan (A* found {figures['S3_astar_found']:.0f}, HA* {figures['S3_hastar_found']:.0f}): "
                     f"A* exhausted the lattice in {figures['S3_astar_expansions']:,.0f} expansions "
                     f"({figures['S3_astar_expansions_per_s']:,.0f} expansions/s)")
    elif "S3" in args.scenarios:
        notes.append(f"S3: HA* {figures['S3_hastar_speedup']:.2f}x the speed of A* (goal >= 10), cost ratio "
                     f"{figures['S3_hastar_cost_ratio']:.3f} (goal <= 1.15); A* "
                     f"{figures['S3_astar_expansions_per_s']:,.0f} expansions/s (goal >= 250,000)")
    notes.append(f"door map: A* on an ATG {figures['atg_astar_ms']:.2f} ms, ABP {figures['atg_abp_ms']:.1f} ms per decision")
    return BenchResult(["scenario", "planner", "time [s]", "expansions", "cost [s]", "transitions", "thesis"],
                       rows, figures, notes)
