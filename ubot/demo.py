"""The main job (``ubot demo`` / ``make demo``): Fig. 6.1 planned and driven.

uBot-6 stands in a narrow corridor (0.96 m: it balances and, with the oriented prone footprint,
scoots through it) that opens into a room with a
50 cm table across its whole width, beyond which another corridor leads to the goal
(:func:`ubot.navigation.scenarios.table_world`).  The lattice A* planner (Ch. 6) decides
where to go down, how far to scoot and where to get up; the contact simulation drives
the plan (:func:`ubot.diagrams.mobility.execute_plan`): balancing along the path by pure
pursuit, Table 3.3's transitions down, a prone scoot under the table, the transitions up,
balancing on to the goal.  It prints each piece's planned time (Table 6.1's costs) beside
the simulated one and writes ``out/demo.html`` (a standalone MeshCat page: the replayed
run, the planned path and the driven trace) and ``out/demo.json`` (the same figures), then
two more pages beside it: both robots
in every named posture (``postures.html``) and uBot-7 balancing under the MPC through a
60 N push (``balance.html``).

Exit status 1 (and a message saying what went wrong) if no plan exists, the robot falls,
misses a posture, touches the table or a wall, ends more than 0.2 m from the goal, or a
page's check fails.  ``--scripted`` runs the former fixed sequence instead (the robot in
front of the table, the steps planned from its kinematics; also a regression test).
"""

from __future__ import annotations

import math
import time
from pathlib import Path

from tqdm import tqdm

from .bench import format_table
from .diagrams.visualize import start_meshcat, write_static_html

__all__ = ["run_demo", "run_scripted_demo", "under_table_rows", "segment_rows"]

#: camera framing the table scene (position, target)
SCENE_CAMERA = ((0.9, -3.6, 1.7), (0.9, 0.0, 0.3))


def under_table_rows(run) -> list[list]:
    """One summary row per step: Table 3.3's time, the planned (scheduled) time, the measured
    time until the target's floor contacts held, wall time, checks."""
    from .plant.posture_graph import TABLE_3_3

    rows = []
    for s in run.steps:
        name = "scoot under the table" if s.source == s.target else f"{s.source} -> {s.target}"
        table = f"{s.table_3_3_time:.2f}" if s.table_3_3_time is not None else "-"
        energy = TABLE_3_3.get((s.source, s.target), (None,))[0]
        work = f"{s.mechanical_energy:.0f}" + (f" / {energy:.0f}" if energy else "")
        gap = f"{100 * s.min_clearance:.1f} cm" if math.isfinite(s.min_clearance) else "-"
        measured = "-" if s.measured_duration is None else round(s.measured_duration, 2)
        rows.append([name, table, round(s.planned_duration, 2), measured, round(s.wall_time, 1), work, gap,
                     "ok" if s.ok else "FAILED"])
    return rows


#: camera framing the whole Fig. 6.1 map
MAP_CAMERA = ((4.8, -5.2, 5.0), (4.8, 1.6, 0.0))


def segment_rows(ex) -> list[list]:
    """One row per executed piece: what it was, planned (Table 6.1) and simulated time, where."""
    rows = []
    for s in ex.segments:
        rows.append([s.kind, round(s.planned_time, 2), round(s.executed_time, 2),
                     round(s.executed_time / s.planned_time, 2) if s.planned_time > 0 else "-",
                     f"({s.start[0]:.2f}, {s.start[1]:.2f}) -> ({s.end[0]:.2f}, {s.end[1]:.2f})", s.note or "-"])
    return rows


def write_summary(ex, path: Path) -> Path:
    """The executed run as JSON (what the table prints, per piece, plus the totals)."""
    import json

    from .fileio import atomic_write_text

    doc = {"map": ex.map, "reached": ex.reached, "reason": ex.reason, "planned_time_s": ex.planned_time,
           "executed_time_s": ex.executed_time, "final_error_m": ex.final_error,
           "estimate_error_m": ex.estimate_error, "replans": ex.replans,
           "segments": [{"kind": s.kind, "planned_time_s": s.planned_time, "executed_time_s": s.executed_time,
                         "start": list(s.start), "end": list(s.end), "note": s.note,
                         "planned_cells": [list(c) for c in s.planned_cells]} for s in ex.segments]}
    return atomic_write_text(path, json.dumps(doc, indent=1, allow_nan=False) + "\n")


def run_demo(out: Path = Path("out/demo.html"), serve: float = 0.0, extra_pages: bool = True,
             table_height: float | None = None, scripted: bool = False) -> int:
    if scripted:
        return run_scripted_demo(out, serve, extra_pages, table_height)
    from .diagrams.mobility import execute_plan, replay
    from .navigation.scenarios import TABLE_GOAL, TABLE_START, table_world

    out = Path(out)
    height = 0.5 if table_height is None else float(table_height)
    world = table_world(height=height)
    print(f"Fig. 6.1, planned: uBot-6 from {TABLE_START[:2]} to {TABLE_GOAL} past a {100 * height:.0f} cm table "
          "(lattice A*, then the full contact simulation)", flush=True)
    bar = tqdm(desc="executing", unit="piece", leave=False)

    def progress(seg):
        bar.set_postfix_str(f"{seg.kind} done, {seg.executed_time:.1f} s simulated")
        bar.update()

    try:
        ex = execute_plan(world, TABLE_START, TABLE_GOAL, progress=progress)
    except (ValueError, NotImplementedError) as e:  # no plan, or one this executive cannot drive
        bar.close()
        print(f"demo FAILED: {e}")
        return 1
    bar.close()
    print(format_table(["piece", "planned [s]", "simulated [s]", "ratio", "from -> to (true pose)", "notes"],
                       segment_rows(ex)))
    print(f"total: planned {ex.planned_time:.1f} s, simulated {ex.executed_time:.1f} s "
          f"({ex.time_ratio:.2f}x); ended {ex.final_error:.3f} m from the goal (dead reckoning off by "
          f"{ex.estimate_error:.3f} m); {ex.replans} re-plans; {ex.sim_wall_s:.0f} s wall")
    summary = write_summary(ex, out.with_suffix(".json"))
    print(f"wrote {summary}")
    meshcat = start_meshcat(camera=MAP_CAMERA)
    replay(meshcat, world, ex)
    path = write_static_html(meshcat, out)
    print(f"wrote {path.resolve()} ({path.stat().st_size / 1e6:.1f} MB): open it in a browser and press play")
    if not ex.reached:
        print(f"demo FAILED: {ex.reason}")
        return 1
    print("reached the goal")
    return _finish(meshcat, out, serve, extra_pages)


def run_scripted_demo(out: Path = Path("out/demo.html"), serve: float = 0.0, extra_pages: bool = True,
                      table_height: float | None = None) -> int:
    """The fixed Fig. 6.1 sequence (:mod:`ubot.diagrams.under_table`): no planner."""
    from .diagrams.under_table import TABLE_HEIGHT, UnderTableFailure, run_under_the_table

    out = Path(out)
    meshcat = start_meshcat(camera=SCENE_CAMERA)
    height = TABLE_HEIGHT if table_height is None else float(table_height)
    print(f"Fig. 6.1: uBot-6 scoots under a {100 * height:.0f} cm table (full contact simulation)", flush=True)
    bar = tqdm(desc="simulating", unit="step", leave=False)  # the steps' count is the plan's, made inside

    def progress(k, s):
        bar.set_postfix_str(f"{s.source} -> {s.target} {'ok' if s.ok else 'FAILED'}, t = {s.end:.1f} s")
        bar.update()

    try:
        plan, run = run_under_the_table(meshcat=meshcat, record=True, table_height=height, progress=progress)
    except UnderTableFailure as e:
        bar.close()
        write_static_html(meshcat, out)
        print(str(e))
        print(f"demo FAILED (the recording so far is in {out})")
        return 1
    bar.close()
    print(format_table(["phase", "Table 3.3 [s]", "planned [s]", "contacts reached [s]", "wall [s]",
                        "work / Table 3.3 [J]", "closest to table", "check"], under_table_rows(run)))
    total = run.steps[-1].end
    down, up = run.steps[:3], run.steps[4:]

    def measured(steps) -> str:  # until the last transition's contacts held, from the first one's start
        last = steps[-1].contacts_reached_at
        return "not reached" if last is None else f"{last - steps[0].start:.2f} s"

    print(f"down to 4-point elbow: contacts reached after {measured(down)} (planned "
          f"{sum(s.planned_duration for s in down):.2f} s; thesis Table 6.1: 19.00 s); back up: {measured(up)} "
          f"(planned {sum(s.planned_duration for s in up):.2f} s; thesis 18.30 s); scooted "
          f"{plan.scoot_distance:.2f} m; {total:.1f} s simulated in {sum(s.wall_time for s in run.steps):.1f} s")
    path = write_static_html(meshcat, out)
    print(f"wrote {path.resolve()} ({path.stat().st_size / 1e6:.1f} MB): open it in a browser and press play")
    return _finish(meshcat, out, serve, extra_pages)


def _finish(meshcat, out: Path, serve: float, extra_pages: bool) -> int:
    """Keep the live server up ``serve`` seconds, then write the two extra pages (exit status)."""
    if serve > 0:
        print(f"live MeshCat at {meshcat.web_url()} for {serve:.0f} s", flush=True)
        time.sleep(serve)
    if not extra_pages:
        return 0
    return _posture_page(out.with_name("postures.html")) or _balance_page(out.with_name("balance.html"))


def _posture_page(path: Path) -> int:
    from .diagrams.posture_tour import record_posture_tour

    meshcat = start_meshcat()
    _, frames = record_posture_tour(meshcat)
    bad = [f for f in frames if f.contacts != f.expected]
    for f in bad:
        print(f"posture tour: {f.robot} {f.posture} touches {sorted(f.contacts)}, expected {sorted(f.expected)}")
    page = write_static_html(meshcat, path)
    print(f"wrote {page.resolve()}: both robots in every named posture; contacts "
          f"{'MISMATCH' if bad else 'as expected'}")
    return 1 if bad else 0


def _balance_page(path: Path) -> int:
    from .diagrams.balancing import BalanceScenario, simulate_balance

    meshcat = start_meshcat()
    result = simulate_balance(BalanceScenario("ubot7", "mpc", duration=3.0, pushes=[(1.0, 60.0, 0.1)],
                                              commands=[(0.0, 0.0, 0.0), (1.8, 0.5, 0.0)]),
                              meshcat=meshcat, record=True)
    page = write_static_html(meshcat, path)
    summary = result.summary()
    print(f"wrote {page.resolve()}: uBot-7, MPC, 60 N push at 1 s, then 0.5 m/s; max pitch error "
          f"{summary['max_abs_pitch_error_deg']:.1f} deg, fell: {summary['fell']}")
    return 1 if result.fell else 0
