"""POMDP solvers: PBVI (Sec. 4.4) and the heuristic (HSVI-style) solver on Tiger, Hallway
and the ARcube ORIENT task (Sec. 5.3.4).

For each problem and solver: planning time, belief points (PBVI) or bounds (HSVI), and
the mean discounted reward +- standard error over ``--runs`` simulated runs of
``--steps`` steps from the start distribution.  ARcube: ORIENT tasks ('4' on top, '0' in
front) on one cube (48 aspect nodes + heaven/hell, 19 actions + at_goal), online: success
rate, actions to goal and planning time per action (PBVI at 10 belief points and horizon
7, against the thesis's ~55 s); and, for ``--first-beliefs`` episodes, the time a fresh HSVI
takes to bring the relative bound gap at the episode's first belief (after the robot's
first look) under 1% within a 2 s budget, plus the gap from the uniform prior after 2 s.
A large generated problem, RockSample(5, 5) (``ubot.belief.rocksample``: 801 states, 10
actions, 3 observations): HSVI's initialisation time (goal <= 10 s), its bounds after
``--large-budget`` seconds, and PBVI on a time budget it must honour within 10%.

Per problem: HSVI's time to a 5% and a 1% relative gap (from its trace; 1e6 = not reached
within the run) and its relative gap at the end; PBVI's peak traced memory (tracemalloc, in
a second, untimed run of the same solve).  Times are on ``--clock`` (wall by default;
``process`` = this process's CPU time, fairer on a loaded machine).
Goals: Tiger within 0.1% of 19.37; Hallway within 5% of ~1.0; ARcube PBVI under 0.5 s per
action, HSVI gap under 1% in 2 s.
"""

from __future__ import annotations

import time
from pathlib import Path

import numpy as np
from tqdm import tqdm

from ..argtypes import finite_float, positive_int
from . import BenchResult

DESCRIPTION = __doc__
KEYS = {
    "tiger_pbvi_time_s": "Tiger: PBVI solve time (20 points, 150 backups) [s]",
    "tiger_pbvi_value": "Tiger: PBVI value at the start belief",
    "tiger_pbvi_points": "Tiger: PBVI belief points",
    "tiger_pbvi_reward_mean": "Tiger: PBVI mean discounted reward over the runs",
    "tiger_pbvi_reward_se": "Tiger: ... its standard error",
    "tiger_hsvi_time_s": "Tiger: HSVI time to a 0.1% gap (or its budget) [s]",
    "tiger_hsvi_lower": "Tiger: HSVI lower bound at the start belief",
    "tiger_hsvi_upper": "Tiger: HSVI upper bound at the start belief",
    "tiger_hsvi_reward_mean": "Tiger: HSVI mean discounted reward",
    "tiger_hsvi_reward_se": "Tiger: ... its standard error",
    "tiger_optimum": "Tiger: the optimal value from the uniform start, computed: the midpoint of a separate HSVI "
                     "run's bounds closed to an absolute gap of 1e-5 (the literature gives 19.37)",
    "tiger_optimum_gap": "Tiger: ... the width of that run's bracket (the optimum lies within it)",
    "hallway_pbvi_time_s": "Hallway: PBVI solve time [s]",
    "hallway_pbvi_points": "Hallway: PBVI belief points",
    "hallway_pbvi_value": "Hallway: PBVI value at the start belief",
    "hallway_pbvi_reward_mean": "Hallway: PBVI mean discounted reward over 251-step runs",
    "hallway_pbvi_reward_se": "Hallway: ... its standard error",
    "hallway_hsvi_time_s": "Hallway: HSVI solve time [s]",
    "hallway_hsvi_lower": "Hallway: HSVI lower bound",
    "hallway_hsvi_upper": "Hallway: HSVI upper bound",
    "hallway_hsvi_reward_mean": "Hallway: HSVI mean discounted reward over 251-step runs",
    "hallway_hsvi_reward_se": "Hallway: ... its standard error",
    "arcube_pbvi_success": "ARcube ORIENT: PBVI (10 points, horizon 7) success rate",
    "arcube_pbvi_actions": "ARcube ORIENT: PBVI mean actions to the goal",
    "arcube_pbvi_plan_s": "ARcube ORIENT: PBVI median planning time per action [s]",
    "arcube_pbvi_speedup_vs_thesis": "ARcube ORIENT: thesis 55 s / our PBVI time per action",
    "arcube_hsvi_success": "ARcube ORIENT: HSVI success rate",
    "arcube_hsvi_actions": "ARcube ORIENT: HSVI mean actions to the goal",
    "arcube_hsvi_plan_s": "ARcube ORIENT: HSVI median planning time per action [s]",
    "arcube_hsvi_time_to_1pct_median": "ARcube ORIENT: median time for a fresh HSVI to bring the relative bound gap "
                                       "at an episode's first belief (after the first look) under 1% [s]",
    "arcube_hsvi_time_to_1pct_max": "ARcube ORIENT: ... the slowest of those first beliefs [s] (2 s = not reached)",
    "arcube_hsvi_reached_1pct": "ARcube ORIENT: fraction of those first beliefs brought under 1% within 2 s",
    "arcube_hsvi_gap_2s": "ARcube ORIENT: the largest relative gap left at those first beliefs (2 s budget)",
    "arcube_hsvi_lower_2s": "ARcube ORIENT: HSVI lower bound at the first episode's first belief",
    "arcube_hsvi_upper_2s": "ARcube ORIENT: HSVI upper bound at the first episode's first belief",
    "arcube_hsvi_prior_gap_2s": "ARcube ORIENT: HSVI relative gap from the uniform prior (before any look), "
                                "stopping at 1% or 2 s",
    "arcube_hsvi_prior_time_s": "ARcube ORIENT: ... the time that took [s]",
    "first_beliefs": "ARcube ORIENT: first beliefs the time-to-1% figures are taken over",
    "door_pbvi_s": "Sec. 6.5 door map: PBVI (10 points, horizon 7) decision time at the start [s]",
    "door_optimal_cost_s": "Sec. 6.5 door map: the optimal expected cost from the start [s], by exhaustive "
                           "expectimax (navigation.env_atg.exact_expectimax), whose first action is the reference",
    "door_pbvi_right": "1 if PBVI's first action is that optimal one (at p_open 0.5: go and look at the door)",
    "door_hsvi_s": "Sec. 6.5 door map: HSVI decision time at the start [s]",
    "door_hsvi_right": "1 if HSVI's first action is that optimal one",
    "door_hsvi_gap": "Sec. 6.5 door map: HSVI bound gap at the start after its decision",
    "tiger_pbvi_peak_mib": "Tiger: PBVI's peak traced memory (tracemalloc, a second run of the same solve) [MiB]",
    "tiger_hsvi_time_to_5pct_s": "Tiger: HSVI's time to a 5% relative gap [s] (1e6 = not within the run)",
    "tiger_hsvi_time_to_1pct_s": "Tiger: HSVI's time to a 1% relative gap [s] (1e6 = not within the run)",
    "tiger_hsvi_gap": "Tiger: HSVI's relative gap (upper - lower) / max(|lower|, |upper|) at the end of its run",
    "hallway_pbvi_peak_mib": "Hallway: PBVI's peak traced memory (tracemalloc, a second run of the same solve) [MiB]",
    "hallway_hsvi_time_to_5pct_s": "Hallway: HSVI's time to a 5% relative gap [s] (1e6 = not within the run)",
    "hallway_hsvi_time_to_1pct_s": "Hallway: HSVI's time to a 1% relative gap [s] (1e6 = not within the run)",
    "hallway_hsvi_gap": "Hallway: HSVI's relative gap (upper - lower) / max(|lower|, |upper|) at the end of its run",
    "large_pbvi_peak_mib": "RockSample(5,5): PBVI's peak traced memory (tracemalloc, a second run of the same solve) [MiB]",
    "large_hsvi_time_to_5pct_s": "RockSample(5,5): HSVI's time to a 5% relative gap [s] (1e6 = not within the run)",
    "large_hsvi_time_to_1pct_s": "RockSample(5,5): HSVI's time to a 1% relative gap [s] (1e6 = not within the run)",
    "large_hsvi_gap": "RockSample(5,5): HSVI's relative gap (upper - lower) / max(|lower|, |upper|) at the end of its run",
    "large_states": "RockSample(5,5): states (5 x 5 cells x 2^5 rock qualities + the exit)",
    "large_hsvi_init_s": "RockSample(5,5): HSVI's initialisation (blind policies, QMDP, FIB) [s] (goal <= 10 s)",
    "large_hsvi_time_s": "RockSample(5,5): HSVI's solve time (--large-budget, or a 0.1% gap) [s]",
    "large_hsvi_lower": "RockSample(5,5): HSVI lower bound at the start belief",
    "large_hsvi_upper": "RockSample(5,5): HSVI upper bound at the start belief",
    "large_hsvi_reward_mean": "RockSample(5,5): HSVI lower-bound policy's mean discounted reward",
    "large_hsvi_reward_se": "RockSample(5,5): ... its standard error",
    "large_pbvi_budget_s": "RockSample(5,5): PBVI's time budget (256 points, horizon 30: more than the budget allows) [s]",
    "large_pbvi_time_s": "RockSample(5,5): PBVI's solve time [s]",
    "large_pbvi_overrun": "RockSample(5,5): PBVI's solve time / its budget (goal <= 1.1)",
    "large_pbvi_points": "RockSample(5,5): PBVI belief points when the budget ran out",
    "large_pbvi_vectors": "RockSample(5,5): PBVI alpha-vectors (the pruned union)",
    "large_pbvi_value": "RockSample(5,5): PBVI value (lower bound) at the start belief",
    "large_pbvi_reward_mean": "RockSample(5,5): PBVI's greedy policy's mean discounted reward",
    "large_pbvi_reward_se": "RockSample(5,5): ... its standard error",
    "hallway_pbvi_vectors": "Hallway: PBVI alpha-vectors (the pruned union of its generations)",
    "runs": "simulated runs per evaluation",
}


#: HSVI on the ARcube starts its lower bound from PBVI at 30 points, horizon 20 (see ubot.belief.hsvi)
ARCUBE_SEED = (30, 20)


def add_arguments(parser) -> None:
    parser.add_argument("--runs", type=positive_int, default=1000, help="simulated runs per evaluation (default 1000)")
    parser.add_argument("--steps", type=positive_int, default=251, help="steps per run (default 251)")
    parser.add_argument("--hallway-budget", type=finite_float(0.0, lo_open=True, what="--hallway-budget"), default=30.0,
                        help="HSVI time on Hallway [s] (default 30)")
    parser.add_argument("--large-budget", type=finite_float(0.0, lo_open=True, what="--large-budget"), default=15.0,
                        help="HSVI time on RockSample(5,5) [s] (default 15); PBVI gets a third of it")
    parser.add_argument("--clock", choices=("wall", "process"), default="wall",
                        help="the solvers' budget clock: wall time (default) or this process's CPU time")
    parser.add_argument("--episodes", type=positive_int, default=20,
                        help="ARcube ORIENT episodes per solver (default 20)")
    parser.add_argument("--first-beliefs", type=positive_int, default=24,
                        help="ARcube first beliefs for HSVI's time to a 1%% gap (default 24)")
    parser.add_argument("--shared", default=None, help="folder with Tiger.pomdp and Hallway.pomdp "
                                                       "(default: ../shared/pomdp beside the checkout, or $UBOT_SHARED/pomdp)")


def _shared(args) -> Path:
    from ..shared_data import shared_dir

    return Path(args.shared) if args.shared else shared_dir("pomdp")


def run(args) -> BenchResult:
    import gc

    if args.runs < 2 or args.steps < 1 or args.episodes < 1 or args.first_beliefs < 1:
        raise ValueError("--runs must be >= 2, --steps, --episodes and --first-beliefs >= 1")
    folder = _shared(args)
    figures = {"runs": float(args.runs)}
    rows: list = []
    bar = tqdm(total=10, desc="bench pomdp", leave=False)
    _warm_up()
    # one problem at a time: each one's solvers are released (and collected) before the
    # next is timed; a 30 s Hallway solver left alive slowed the ARcube figures by ~15%
    for section in (_tiger, _hallway, _large, _arcube, _door):
        rows += section(args, folder, figures, bar)
        gc.collect()
    bar.close()
    notes = [f"Tiger: PBVI {figures['tiger_pbvi_value']:.4f}, HSVI lower {figures['tiger_hsvi_lower']:.4f} "
             f"(optimum {figures['tiger_optimum']:.4f} +- {figures['tiger_optimum_gap'] / 2:.1g}, computed; "
             f"goal within 0.1%)",
             f"Hallway: HSVI {figures['hallway_hsvi_reward_mean']:.3f} +- {figures['hallway_hsvi_reward_se']:.3f}, "
             f"PBVI {figures['hallway_pbvi_reward_mean']:.3f} (goal within 5% of ~1.0)",
             f"ARcube: PBVI {figures['arcube_pbvi_plan_s'] * 1e3:.0f} ms per action "
             f"({figures['arcube_pbvi_speedup_vs_thesis']:.0f}x the thesis's 55 s; goal < 0.5 s); HSVI under a 1% gap "
             f"at {100 * figures['arcube_hsvi_reached_1pct']:.0f}% of {args.first_beliefs} first beliefs within 2 s "
             f"(median {figures['arcube_hsvi_time_to_1pct_median']:.2f} s, slowest "
             f"{figures['arcube_hsvi_time_to_1pct_max']:.2f} s; goal < 1% in < 2 s); from the uniform prior "
             f"{100 * figures['arcube_hsvi_prior_gap_2s']:.3f}% after {figures['arcube_hsvi_prior_time_s']:.2f} s",
             f"RockSample(5,5): {figures['large_states']:.0f} states, HSVI initialised in "
             f"{figures['large_hsvi_init_s']:.2f} s (goal <= 10 s), gap {100 * figures['large_hsvi_gap']:.2f}% after "
             f"{figures['large_hsvi_time_s']:.1f} s; PBVI took {figures['large_pbvi_overrun']:.3f}x its "
             f"{figures['large_pbvi_budget_s']:.1f} s budget (goal <= 1.1)",
             f"HSVI against issue 17's goals ({args.clock} clock; the goals are CPU time): Tiger to 1% in "
             f"{figures['tiger_hsvi_time_to_1pct_s']:.3f} s (goal <= 0.1 s); Hallway "
             f"[{figures['hallway_hsvi_lower']:.4f}, {figures['hallway_hsvi_upper']:.4f}] after "
             f"{figures['hallway_hsvi_time_s']:.0f} s (goal at 30 s: lower >= 0.994, upper <= 1.2126, SARSOP's at "
             f"300 s); ARcube first beliefs to 1% within 2 s: slowest {figures['arcube_hsvi_time_to_1pct_max']:.2f} s",
             f"times on the {args.clock} clock"]
    return BenchResult(["problem", "solver", "time [s]", "points / bounds", "value", "discounted reward"],
                       rows, figures, notes)


def _evaluate(args, p, policy):
    from ..belief.pomdp import evaluate_policy

    return evaluate_policy(p, policy.action, runs=args.runs, steps=args.steps, seed=0)


def _tiger(args, folder, figures, bar) -> list:
    from ..belief.hsvi import HSVI
    from ..belief.pomdp_file import read_pomdp

    rows = _pbvi_and_hsvi(args, folder / "Tiger.pomdp", "Tiger", figures, bar, pbvi=(20, 150, None),
                          hsvi=(15.0, 0.001), digits=4)
    # the reference the figures are judged against, computed rather than quoted: a separate HSVI
    # closed to an absolute 1e-5 (about 140 trials), whose bracket holds the optimum
    ref = HSVI(read_pomdp(folder / "Tiger.pomdp")).solve(time_budget=None, max_trials=5000, target_gap=1e-5,
                                                        relative=False)
    if ref.gap > 1e-5:
        raise RuntimeError(f"bench pomdp: the Tiger reference did not close to 1e-5 in 5000 trials (gap {ref.gap:.2g})")
    figures.update(tiger_optimum=0.5 * (ref.lower + ref.upper), tiger_optimum_gap=ref.gap)
    rows.append(["Tiger", "reference (HSVI to 1e-5)", ref.time, f"[{ref.lower:.6f}, {ref.upper:.6f}]",
                 f"optimum {figures['tiger_optimum']:.5f}", "-"])
    return rows


def _hallway(args, folder, figures, bar) -> list:
    return _pbvi_and_hsvi(args, folder / "Hallway.pomdp", "Hallway", figures, bar,
                          pbvi=(64, 60, args.hallway_budget), hsvi=(args.hallway_budget, 0.01), digits=3)


#: what a time-to-gap key holds when the gap was not reached within the run
NOT_REACHED = 1e6


def _warm_up() -> None:
    """Load the solvers' compiled (numba) kernels before anything is timed."""
    from ..belief.bounds import UpperBound
    from ..belief.pbvi import AlphaVectors, _merge_masks

    from ..belief.hsvi import HSVI
    from ..belief.pomdp import POMDP

    _merge_masks(np.zeros((1, 2)), np.ones((1, 2)))
    AlphaVectors(np.eye(2), np.arange(2)).pruned()
    UpperBound(np.zeros((1, 2))).values(np.full((1, 2), 0.5))
    # a two-state problem through HSVI's compiled trial and corner backups
    flip = np.array([[[0.9, 0.1], [0.1, 0.9]]] * 2)
    tiny = POMDP(["l", "r"], ["stay", "go"], ["zl", "zr"], flip, flip.copy(), np.array([[1.0, 0.0], [0.0, 0.5]]),
                 0.9, np.array([0.5, 0.5]))
    HSVI(tiny).solve(time_budget=None, max_trials=2)


def _time_to(trace, fraction: float) -> float:
    """The first time in an HSVI trace at which the relative gap is under ``fraction``."""
    for t, lo, hi in trace:
        if hi - lo <= fraction * max(abs(lo), abs(hi), 1e-9):
            return float(t)
    return NOT_REACHED


def _hsvi_figures(figures, key, r) -> None:
    figures.update({f"{key}_hsvi_time_to_5pct_s": _time_to(r.trace, 0.05),
                    f"{key}_hsvi_time_to_1pct_s": _time_to(r.trace, 0.01), f"{key}_hsvi_gap": r.relative_gap})


def _pbvi_peak_mib(make) -> float:
    """Peak memory traced while ``make().solve()`` runs (a second, untimed run) [MiB]."""
    import tracemalloc

    solver = make()
    tracemalloc.start()
    try:
        solver.solve()
        return tracemalloc.get_traced_memory()[1] / 2**20
    finally:
        tracemalloc.stop()


def _pbvi_and_hsvi(args, path, name, figures, bar, pbvi, hsvi, digits) -> list:
    """PBVI (points, horizon, time budget) then HSVI (time budget, relative gap) on a file,
    each evaluated by simulation; figures under ``<name>_pbvi_*`` / ``<name>_hsvi_*``."""
    from ..belief.hsvi import HSVI
    from ..belief.pbvi import PBVI
    from ..belief.pomdp_file import read_pomdp

    p, key = read_pomdp(path), name.lower()
    make = lambda: PBVI(p, pbvi[0], pbvi[1], time_budget=pbvi[2], clock=args.clock)  # noqa: E731
    solver = make()
    V = solver.solve()
    ev = _evaluate(args, p, V)
    figures.update({f"{key}_pbvi_time_s": solver.elapsed, f"{key}_pbvi_value": V.value(p.b0),
                    f"{key}_pbvi_points": float(len(solver.points)), f"{key}_pbvi_reward_mean": ev.mean,
                    f"{key}_pbvi_reward_se": ev.stderr, f"{key}_pbvi_peak_mib": _pbvi_peak_mib(make)})
    if f"{key}_pbvi_vectors" in KEYS:
        figures[f"{key}_pbvi_vectors"] = float(len(V.vectors))
    rows = [[name, "PBVI", figures[f"{key}_pbvi_time_s"], f"{len(V.vectors)} vectors, {len(solver.points)} points",
             f"V(b0) = {V.value(p.b0):.{digits}f}", f"{ev.mean:.3f} +- {ev.stderr:.3f}"]]
    bar.update()
    h = HSVI(p, clock=args.clock)
    r = h.solve(time_budget=hsvi[0], target_gap=hsvi[1], clock=args.clock)
    ev = _evaluate(args, p, h.lower)
    figures.update({f"{key}_hsvi_time_s": r.time, f"{key}_hsvi_lower": r.lower, f"{key}_hsvi_upper": r.upper,
                    f"{key}_hsvi_reward_mean": ev.mean, f"{key}_hsvi_reward_se": ev.stderr})
    _hsvi_figures(figures, key, r)
    rows.append([name, "HSVI", r.time, f"[{r.lower:.{digits}f}, {r.upper:.{digits}f}]", f"gap {r.gap:.{digits}f}",
                 f"{ev.mean:.3f} +- {ev.stderr:.3f}"])
    bar.update()
    return rows


def _large(args, folder, figures, bar) -> list:
    """RockSample(5, 5): HSVI's initialisation and bounds, PBVI on a budget it must honour."""
    from ..belief.hsvi import HSVI
    from ..belief.pbvi import PBVI
    from ..belief.rocksample import rocksample

    p = rocksample(5, 5)
    budget = args.large_budget / 3
    make = lambda: PBVI(p, 256, 30, time_budget=budget, clock=args.clock)  # noqa: E731
    solver = make()
    V = solver.solve()
    ev = _evaluate(args, p, V)
    figures.update(large_states=float(p.n_states), large_pbvi_budget_s=budget, large_pbvi_time_s=solver.elapsed,
                   large_pbvi_overrun=solver.elapsed / budget, large_pbvi_points=float(len(solver.points)),
                   large_pbvi_vectors=float(len(V.vectors)), large_pbvi_value=V.value(p.b0),
                   large_pbvi_reward_mean=ev.mean, large_pbvi_reward_se=ev.stderr,
                   large_pbvi_peak_mib=_pbvi_peak_mib(make))
    rows = [["RockSample(5,5)", "PBVI", solver.elapsed, f"{len(V.vectors)} vectors, {len(solver.points)} points "
             f"({solver.elapsed / budget:.3f}x its {budget:.1f} s budget)", f"V(b0) = {V.value(p.b0):.3f}",
             f"{ev.mean:.3f} +- {ev.stderr:.3f}"]]
    bar.update()
    p = rocksample(5, 5)  # afresh, so that the initialisation includes the sparse matrices' construction
    h = HSVI(p, clock=args.clock)
    r = h.solve(time_budget=args.large_budget, target_gap=0.001, clock=args.clock)
    ev = _evaluate(args, p, h.lower)
    figures.update(large_hsvi_init_s=h.init_time, large_hsvi_time_s=r.time, large_hsvi_lower=r.lower,
                   large_hsvi_upper=r.upper, large_hsvi_reward_mean=ev.mean, large_hsvi_reward_se=ev.stderr)
    _hsvi_figures(figures, "large", r)
    rows.append(["RockSample(5,5)", "HSVI", r.time, f"[{r.lower:.3f}, {r.upper:.3f}] (initialised in "
                 f"{h.init_time:.2f} s)", f"gap {100 * r.relative_gap:.2f}%", f"{ev.mean:.3f} +- {ev.stderr:.3f}"])
    bar.update()
    return rows


def _arcube(args, folder, figures, bar) -> list:
    from ..belief.arcube import ARCube, compile_arcube_set
    from ..belief.atg_pomdp import atg_pomdp
    from ..belief.belief import observation_update, uniform_prior
    from ..belief.hsvi import HSVI, HsviPlanner
    from ..belief.pbvi import PbviPlanner
    from ..belief.sim import AtgSimulator, orient_episode
    from ..belief.tasks import faces_mask, orient

    rows = []
    model = compile_arcube_set([ARCube("cube", tuple(range(6)))])
    ap = atg_pomdp(model, orient(model, faces_mask(model, top=4, front=0)))
    for name, make in (("pbvi", lambda: PbviPlanner(ap.pomdp, 10, 7, initial=ap.initial, to_state=ap.to_state)),
                       ("hsvi", lambda: HsviPlanner(ap.pomdp, time_budget=0.5, target_gap=0.01, initial=ap.initial,
                                                    to_state=ap.to_state, pbvi_seed=ARCUBE_SEED, clock=args.clock))):
        outs = []
        for e in range(args.episodes):
            rng = np.random.default_rng([e, 7])
            outs.append(orient_episode(model, ap, make(), 0, int(rng.integers(48)), rng))
        figures[f"arcube_{name}_success"] = float(np.mean([o["success"] for o in outs]))
        figures[f"arcube_{name}_actions"] = float(np.mean([o["actions"] for o in outs]))
        figures[f"arcube_{name}_plan_s"] = float(np.median([t for o in outs for t in o["planning_times"]]))
        bar.update()
    figures["arcube_pbvi_speedup_vs_thesis"] = 55.0 / figures["arcube_pbvi_plan_s"]
    # the 2 s goal: a fresh solver from each episode's first belief, stopping at a 1% gap
    times, gaps = [], []
    for e in range(args.first_beliefs):
        rng = np.random.default_rng(e)
        sim = AtgSimulator(model, 0, int(rng.integers(48)), rng)
        b = ap.to_state(observation_update(model, uniform_prior(model), sim.observe()))
        r = HSVI(ap.pomdp, ap.initial, pbvi_seed=ARCUBE_SEED).solve(b, 2.0, 0.01, clock=args.clock)
        times.append(r.time)
        gaps.append(r.relative_gap)
        if e == 0:
            figures["arcube_hsvi_lower_2s"], figures["arcube_hsvi_upper_2s"] = r.lower, r.upper
    r = HSVI(ap.pomdp, ap.initial, pbvi_seed=ARCUBE_SEED).solve(ap.pomdp.b0, 2.0, 0.01, clock=args.clock)
    figures.update(arcube_hsvi_time_to_1pct_median=float(np.median(times)), arcube_hsvi_time_to_1pct_max=max(times),
                   arcube_hsvi_reached_1pct=float(np.mean(np.array(gaps) <= 0.01)), arcube_hsvi_gap_2s=max(gaps),
                   arcube_hsvi_prior_gap_2s=r.relative_gap, arcube_hsvi_prior_time_s=r.time,
                   first_beliefs=float(args.first_beliefs))
    bar.update()
    for name in ("pbvi", "hsvi"):
        rows.append(["ARcube ORIENT", name.upper(), figures[f"arcube_{name}_plan_s"], "per action",
                     f"success {100 * figures[f'arcube_{name}_success']:.0f}%, "
                     f"{figures[f'arcube_{name}_actions']:.1f} actions", "-"])
    rows.append(["ARcube ORIENT", "HSVI", figures["arcube_hsvi_time_to_1pct_median"],
                 f"to a 1% gap (median of {args.first_beliefs}; slowest {max(times):.2f} s)",
                 f"largest gap left {100 * max(gaps):.3f}%", "-"])
    rows.append(["ARcube ORIENT", "HSVI", r.time, "from the uniform prior", f"gap {100 * r.relative_gap:.3f}%", "-"])
    return rows


def _door(args, folder, figures, bar) -> list:
    from ..belief.atg_pomdp import atg_pomdp
    from ..belief.hsvi import HsviPlanner
    from ..belief.pbvi import PbviPlanner
    from ..navigation.env_atg import compile_environment, exact_expectimax, s3_door_map, start_belief

    rows = []
    nav_model, nav_task, prior = compile_environment(s3_door_map(), "B")
    nb = start_belief(nav_model, prior, "A")
    nap = atg_pomdp(nav_model, nav_task, discount=0.99)
    dp = PbviPlanner(nap.pomdp, 10, 7, initial=nap.initial, to_state=nap.to_state).plan(nb)
    hs = HsviPlanner(nap.pomdp, time_budget=2.0, target_gap=0.01, initial=nap.initial, to_state=nap.to_state)
    dh = hs.plan(nb)
    exact = exact_expectimax(nav_model, nav_task, nb)  # the reference: proven optimal by its bounds
    right = exact.action
    figures.update(door_optimal_cost_s=exact.cost, door_pbvi_s=dp.planning_time, door_pbvi_right=float(dp.action == right),
                   door_hsvi_s=dh.planning_time, door_hsvi_right=float(dh.action == right),
                   door_hsvi_gap=hs.last.gap)
    rows.append(["door map (6.5)", "exhaustive expectimax", "-", f"depth {exact.depth}, margin {exact.margin:.2f} s",
                 f"optimal first: {right}", "-"])
    rows.append(["door map (6.5)", "PBVI", dp.planning_time, "10 points, horizon 7", f"first: {dp.action}", "-"])
    rows.append(["door map (6.5)", "HSVI", dh.planning_time, f"gap {hs.last.gap:.3g}", f"first: {dh.action}", "-"])
    bar.update()
    return rows
