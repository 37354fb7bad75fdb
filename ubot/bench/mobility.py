"""Plans executed in the contact simulation, and the scooting turn radius (issue 15, Ch. 6, Fig. 3.18).

Execution (:func:`ubot.diagrams.mobility.execute_plan`): uBot-6 balances along the lattice
A* path on map S1 (Fig. 6.2: room A to room B through the angled hallway, no transition)
from ``--seeds`` start poses (the scenario's own, then ones perturbed by up to 5 cm and
5 degrees, seeded), once on a 5 m room where a crate is reported after planning (the robot must
re-plan round it), and on Fig. 6.1's map (``table_world``: a table across a room between
two narrow corridors; the plan goes down, scoots under the table and gets up).  Per run: goal reached (within 0.2 m of the goal, judged from the
plant's state), final error, executed (simulated) / planned (Table 6.1 costs) time,
re-plans, real-time factor.  Goals: every run reaches the goal within 0.2 m, executed /
planned time <= 1.5.  Then S2 and S3 (``--no-s2-s3`` skips them): S2 scoots round the
hallway's bend, its curved prone path scooted by pure pursuit and the Jacobian steering
(:mod:`ubot.diagrams.prone_path`); S3 scoots under the entrance's low obstacle, stands up,
balances past the rubble at its bend, goes down again and scoots round and under the exit's
(4 transitions).  A map without a plan is reported as not reached.

The door domain (Sec. 6.5, :func:`ubot.diagrams.door_episode.physical_door_episode`): on a
two-room map the environment-ATG planner decides from its belief (prior P(open) = 0.5),
every drive runs in the contact simulation, the door's state comes from one rendered
depth frame; once with the door open, once shut.  Per episode: reached, the decisions,
the total (simulated + planning) time, beside the symbolic episode's (the ATG's
straight-line costs, :func:`ubot.navigation.env_atg.door_episode`).

Turn radius (:func:`ubot.diagrams.turn_radius.driven_min_turn_radius`): the smallest
prone-scooting turn that holds in physics, at the experiments' 0.625 m/s (Sec. 3.3.4),
at H = 0.24, 0.30 and 0.46 m beside the
kinematic bound and the thesis (Sec. 3.3.2.2: 1.2 m at the lowest height, 0.68 m at the
highest; Fig. 3.18's value at 0.30 m is read off the figure's trend, not tabulated, so
no thesis figure is printed there).  Goal: within 25% of the thesis.  A radius of -1
means no turn held up to 4 m.
"""

from __future__ import annotations

import math
import time

import numpy as np
from tqdm import tqdm

from . import BenchResult

DESCRIPTION = __doc__
HEIGHTS = (0.24, 0.30, 0.46)
KEYS = {
    "exec_runs": "executed runs (S1 seeds + the crate room + Fig. 6.1's table map + S2 + S3)",
    "exec_goal_reached_rate": "share of runs that ended within 0.2 m of the goal without a fall or a touch",
    "exec_final_error_max_m": "largest distance of the base to the goal at the end [m] (true pose)",
    "exec_vs_planned_time_max": "largest executed (simulated) / planned (first plan's cost) time",
    "exec_replans_mean": "mean re-plans per run",
    "exec_rtf_min": "smallest real-time factor of a run (simulated s per wall s)",
    "S1_planned_time_s": "S1: the plan's cost [s] (Table 6.1 primitive costs)",
    "S1_executed_time_mean_s": "S1: mean simulated time to the goal [s]",
    "S1_final_error_mean_m": "S1: mean final error [m]",
    "S1_estimate_error_mean_m": "S1: mean distance of the dead-reckoned pose from the true one at the end [m]",
    "S1_cross_track_max_m": "S1: largest cross-track error of the estimate [m]",
    "crate_replans": "crate room: re-plans (1 expected: the crate reported at t = 1 s)",
    "crate_reached": "crate room: 1 if the goal was reached",
    "table_reached": "Fig. 6.1 map: 1 if the goal was reached (two posture transitions on the way)",
    "table_planned_time_s": "Fig. 6.1 map: the plan's cost [s]",
    "table_executed_time_s": "Fig. 6.1 map: simulated time to the goal [s]",
    "table_final_error_m": "Fig. 6.1 map: final error [m]",
    "door_open_reached": "door domain, door open: 1 if B was reached",
    "door_open_actions": "door domain, door open: actions taken",
    "door_open_total_s": "door domain, door open: simulated driving + planning time [s]",
    "door_open_symbolic_cost_s": "door domain, door open: the symbolic episode's cost (ATG costs) [s]",
    "door_closed_reached": "door domain, door shut: 1 if B was reached (by the corridor)",
    "door_closed_actions": "door domain, door shut: actions taken",
    "door_closed_total_s": "door domain, door shut: simulated driving + planning time [s]",
    "door_closed_symbolic_cost_s": "door domain, door shut: the symbolic episode's cost (ATG costs) [s]",
    "door_camera_correct_rate": "door domain: share of the camera's door verdicts that match the world's door "
                                "(-1: it gave none)",
    "door_same_decisions": "door domain: 1 if both physical episodes took the symbolic episodes' actions",
    "S2_reached": "S2: 1 if the goal was reached (one curved prone crossing: the whole hallway)",
    "S2_planned_time_s": "S2: the plan's cost [s]",
    "S2_executed_time_s": "S2: simulated time to the goal [s]",
    "S2_final_error_m": "S2: final error [m]",
    "S3_reached": "S3: 1 if the goal was reached (two prone crossings, the rubble balanced past; 0 and no times "
                  "or error if the lattice has no plan)",
    "S3_planned_time_s": "S3: the plan's cost [s]",
    "S3_executed_time_s": "S3: simulated time to the goal [s]",
    "S3_final_error_m": "S3: final error [m]",
    "rmin_h024_m": "driven minimal turn radius at H = 0.24 m [m] (-1: none held)",
    "rmin_h030_m": "driven minimal turn radius at H = 0.30 m [m]",
    "rmin_h046_m": "driven minimal turn radius at H = 0.46 m [m]",
    "rmin_kinematic_h024_m": "kinematic bound (joint limits) at H = 0.24 m [m]",
    "rmin_kinematic_h030_m": "kinematic bound at H = 0.30 m [m]",
    "rmin_kinematic_h046_m": "kinematic bound at H = 0.46 m [m]",
}


def add_arguments(parser) -> None:
    parser.add_argument("--seeds", type=int, default=3, help="S1 runs from perturbed starts (default 3)")
    parser.add_argument("--seed", type=int, default=0, help="root seed of the start perturbations (default 0)")
    parser.add_argument("--no-turn-radius", action="store_true", help="skip the turn-radius measurement")
    parser.add_argument("--no-door", action="store_true", help="skip the door-domain episodes")
    parser.add_argument("--no-s2-s3", action="store_true", help="skip driving S2 and S3 (about 6 min)")


def optional_keys(args) -> set:
    """Keys of the parts left out with --no-turn-radius, --no-door, --no-s2-s3."""
    skip = (("rmin_",) if args.no_turn_radius else ()) + (("door_",) if args.no_door else ()) + \
        (("S2_reached", "S2_planned", "S2_executed", "S2_final", "S3_") if args.no_s2_s3 else ())
    # a map without a plan has no times or error
    unplanned = {f"{m}_{k}" for m in ("S2", "S3") for k in ("planned_time_s", "executed_time_s", "final_error_m")}
    return ({k for k in KEYS if k.startswith(skip)} if skip else set()) | unplanned


def _crate_room(crate: bool):
    from ..navigation.world import World

    c = np.full((75, 125), np.inf)
    c[:3, :] = c[-3:, :] = 0
    c[:, :3] = c[:, -3:] = 0
    if crate:
        c[30:45, 60:68] = 0
    return World(c, np.ones(c.shape, bool), 0.04, (0.0, 0.0), "crate room" if crate else "room")


def run(args) -> BenchResult:
    from ..diagrams.mobility import execute_plan
    from ..diagrams.turn_radius import THESIS_RMIN, driven_min_turn_radius
    from ..navigation.scenarios import GOAL, START, scenario
    from ..plant.build import make_plant
    from ..systems.scooting import EXPERIMENT_SCOOT_SPEED

    if not 1 <= args.seeds <= 100:
        raise ValueError(f"--seeds = {args.seeds} must be in 1..100")
    rng = np.random.default_rng(args.seed)
    starts = [START] + [(START[0] + rng.uniform(-0.05, 0.05), START[1] + rng.uniform(-0.05, 0.05),
                         START[2] + math.radians(rng.uniform(-5, 5))) for _ in range(args.seeds - 1)]
    runs, rows = [], []
    s1 = scenario("S1")
    for k, start in enumerate(tqdm(starts, desc="S1 runs", unit="run")):
        w0 = time.perf_counter()
        ex = execute_plan(s1, start, GOAL)
        runs.append(ex)
        rows.append([f"S1 #{k}", "yes" if ex.reached else "NO", ex.final_error, ex.planned_time, ex.executed_time,
                     ex.time_ratio, ex.replans, ex.real_time_factor, time.perf_counter() - w0, ex.reason or "-"])
    truth = _crate_room(True)
    w0 = time.perf_counter()
    crate = execute_plan(truth, (0.8, 1.5, 0.0), (4.2, 1.5), known_map=_crate_room(False), map_updates=[(1.0, truth)])
    rows.append(["crate room", "yes" if crate.reached else "NO", crate.final_error, crate.planned_time,
                 crate.executed_time, crate.time_ratio, crate.replans, crate.real_time_factor, time.perf_counter() - w0,
                 crate.reason or "; ".join(crate.replan_reasons)])
    from ..navigation.scenarios import TABLE_GOAL, TABLE_START, table_world

    w0 = time.perf_counter()
    table = execute_plan(table_world(), TABLE_START, TABLE_GOAL)
    rows.append(["Fig. 6.1 map", "yes" if table.reached else "NO", table.final_error, table.planned_time,
                 table.executed_time, table.time_ratio, table.replans, table.real_time_factor, time.perf_counter() - w0,
                 table.reason or " / ".join(f"{g.kind} {g.executed_time:.1f} of {g.planned_time:.1f} s"
                                            for g in table.segments)])
    every, extra = runs + [crate, table], {}
    if not args.no_s2_s3:
        for name in tqdm(("S2", "S3"), desc="S2, S3", unit="map"):
            w0 = time.perf_counter()
            try:
                ex = execute_plan(scenario(name), START, GOAL)
            except ValueError as e:  # no plan (e.g. a map the oriented prone footprint cannot pass)
                extra[name] = None
                rows.append([name, "NO", "-", "-", "-", "-", "-", "-", time.perf_counter() - w0, str(e)])
                continue
            extra[name] = ex
            every.append(ex)
            rows.append([name, "yes" if ex.reached else "NO", ex.final_error, ex.planned_time, ex.executed_time,
                         ex.time_ratio, ex.replans, ex.real_time_factor, time.perf_counter() - w0,
                         ex.reason or " / ".join(f"{g.kind} {g.executed_time:.1f} of {g.planned_time:.1f} s"
                                                 for g in ex.segments)])
    s1_runs = runs
    f = {
        "exec_runs": float(len(every)),
        "exec_goal_reached_rate": float(np.mean([e.reached for e in every])),
        "exec_final_error_max_m": float(max(e.final_error for e in every)),
        "exec_vs_planned_time_max": float(max(e.time_ratio for e in every)),
        "exec_replans_mean": float(np.mean([e.replans for e in every])),
        "exec_rtf_min": float(min(e.real_time_factor for e in every)),
        "S1_planned_time_s": float(s1_runs[0].planned_time),
        "S1_executed_time_mean_s": float(np.mean([e.executed_time for e in s1_runs])),
        "S1_final_error_mean_m": float(np.mean([e.final_error for e in s1_runs])),
        "S1_estimate_error_mean_m": float(np.mean([e.estimate_error for e in s1_runs])),
        "S1_cross_track_max_m": float(max(e.max_cross_track for e in s1_runs)),
        "crate_replans": float(crate.replans),
        "crate_reached": float(crate.reached),
        "table_reached": float(table.reached),
        "table_planned_time_s": float(table.planned_time),
        "table_executed_time_s": float(table.executed_time),
        "table_final_error_m": float(table.final_error),
    }
    for name, ex in extra.items():
        if ex is None:  # no plan to drive: reached 0, the times and the error left out
            f[f"{name}_reached"] = 0.0
            continue
        f.update({f"{name}_reached": float(ex.reached), f"{name}_planned_time_s": float(ex.planned_time),
                  f"{name}_executed_time_s": float(ex.executed_time), f"{name}_final_error_m": float(ex.final_error)})
    notes = [f"executed: {sum(e.reached for e in every)}/{len(every)} runs reached the goal within 0.2 m "
             f"(goal: all), largest error {f['exec_final_error_max_m']:.3f} m, executed / planned time at most "
             f"{f['exec_vs_planned_time_max']:.2f} (goal <= 1.5); the transitions' times are the controllers' "
             "(speed limits and convergence, ubot bench postures); S2 and S3's curved prone paths are scooted by "
             "pure pursuit and the Jacobian steering"]
    tables = [rows]
    if not args.no_door:
        _door_rows(f, tables, notes)
    if not args.no_turn_radius:
        _, _, model = make_plant("ubot6")
        thesis = dict(THESIS_RMIN)
        trows = []
        for H in tqdm(HEIGHTS, desc="turn radius", unit="height"):
            r = driven_min_turn_radius(model, H, speed=EXPERIMENT_SCOOT_SPEED)
            key = f"h{round(100 * H):03d}"
            f[f"rmin_{key}_m"] = -1.0 if math.isinf(r.driven) else float(r.driven)
            f[f"rmin_kinematic_{key}_m"] = -1.0 if math.isinf(r.kinematic) else float(r.kinematic)
            th = thesis.get(H)
            rel = "" if th is None or math.isinf(r.driven) else f"{r.driven / th:.2f}"
            driven = "none held" if math.isinf(r.driven) else f"{r.driven:.2f} m"
            trows.append([f"R_min H = {H:.2f} m", "", "", "", "", "", "", "", "",
                          f"driven {driven}, kinematic {r.kinematic:.2f} m, thesis "
                          + ("-" if th is None else f"{th} m") + (f", ours/thesis {rel}" if rel else "")])
            notes.append(f"R_min at H = {H:.2f} m: {r.reason}")
        tables.append(trows)
        notes.append("turn radius: ours / thesis within 25% is the goal; at H = 0.24 m the base rests on the floor "
                     "in this model's 4-point elbow stance, so it does not scoot at all")
    columns = ["run", "reached", "final error [m]", "planned [s]", "executed [s]", "exec/plan", "re-plans", "RTF",
               "wall [s]", "reason / re-plans"]
    return BenchResult(columns, [r for t in tables for r in t], f, notes)


def _door_rows(f: dict, tables: list, notes: list) -> None:
    from ..diagrams.door_episode import physical_door_episode
    from ..navigation.env_atg import door_episode, two_rooms_door_map

    rows, verdicts, same = [], [], True
    for door_open in tqdm((True, False), desc="door episodes", unit="episode"):
        w0 = time.perf_counter()
        ep = physical_door_episode(door_open)
        wall = time.perf_counter() - w0
        sym = door_episode(two_rooms_door_map(), door_open)
        key = "door_open" if door_open else "door_closed"
        f.update({f"{key}_reached": float(ep.reached), f"{key}_actions": float(len(ep.steps)),
                  f"{key}_total_s": ep.total_time_s, f"{key}_symbolic_cost_s": float(sym["cost"])})
        verdicts += [v.state == ("open" if door_open else "closed") for v in ep.camera_views]
        same = same and ep.decisions == sym["actions"]
        rows.append([f"door {'open' if door_open else 'shut'}", "yes" if ep.reached else "NO", "-", sym["cost"],
                     ep.total_time_s, ep.total_time_s / sym["cost"], sum(e.replans for e in ep.executions),
                     ep.sim_time_s / max(sum(e.sim_wall_s for e in ep.executions), 1e-9), wall,
                     ep.reason or " -> ".join(a.split(":")[1] for a in ep.decisions)])
    f["door_camera_correct_rate"] = float(np.mean(verdicts)) if verdicts else -1.0
    f["door_same_decisions"] = float(same)
    tables.append(rows)
    notes.append("door domain: 'planned' is the symbolic episode's ATG cost (straight-line drives at 0.5 m/s), "
                 "'executed' the physical episode's simulated drives + planning; the door's state came from the "
                 f"camera ({100 * f['door_camera_correct_rate']:.0f}% of its verdicts right), never from the world")
