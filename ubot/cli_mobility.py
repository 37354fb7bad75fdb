"""``ubot simulate drive``: plan on a map and drive the plan in the contact simulation (issue 15)."""

from __future__ import annotations

import math
import sys
from pathlib import Path

import numpy as np

from .argtypes import finite_float, output_file

__all__ = ["add_simulate_drive_parser", "cmd_simulate_drive", "plot_execution"]

MAPS = ("S1", "S2", "S3", "table")


def _map(name: str):
    from .navigation.scenarios import GOAL, START, TABLE_GOAL, TABLE_START, scenario, table_world

    if name == "table":
        return table_world(), TABLE_START, TABLE_GOAL
    return scenario(name), START, GOAL


def plot_execution(world, ex, path) -> Path:
    """The map (walls black, overhangs brown), every plan followed and the driven trace."""
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    import numpy as np

    from .sweep.figures import save_figure

    c = world.clearance
    img = np.where(np.isinf(c), 1.0, np.where(c == 0, 0.0, 0.55))
    ny, nx = c.shape
    r = world.resolution
    extent = (world.origin[0] - r / 2, world.origin[0] + (nx - 0.5) * r,
              world.origin[1] - r / 2, world.origin[1] + (ny - 0.5) * r)
    fig, ax = plt.subplots(figsize=(min(12.0, 1.1 * nx * r + 1), min(8.0, 1.1 * ny * r + 1.2)), layout="constrained")
    ax.imshow(img, origin="lower", extent=extent, cmap="copper", vmin=0, vmax=1, interpolation="nearest")
    for k, p in enumerate(ex.paths):
        ax.plot(p[:, 0], p[:, 1], "-", color="#1f77b4" if k == 0 else "#ff7f0e", lw=1.6,
                label="plan" if k == 0 else ("re-plan" if k == 1 else None))
    if ex.trace is not None and len(ex.trace):
        ax.plot(ex.trace[:, 0], ex.trace[:, 1], "--", color="#2ca02c", lw=1.4, label="driven (true pose)")
    for s in ex.segments:
        if s.kind == "prone crossing":
            ax.plot([s.start[0], s.end[0]], [s.start[1], s.end[1]], "v", color="#d62728", ms=7)
    ax.set_aspect("equal")
    ax.set_xlabel("x [m]")
    ax.set_ylabel("y [m]")
    verdict = "reached" if ex.reached else f"FAILED: {ex.reason}"
    ax.set_title(f"{world.name}: planned {ex.planned_time:.1f} s, simulated {ex.executed_time:.1f} s, "
                 f"final error {ex.final_error:.2f} m ({verdict})", fontsize=9)
    ax.legend(fontsize=8, loc="best")
    out = save_figure(fig, path)
    plt.close(fig)
    return out


def _check_pose(world, what: str, xy) -> str:
    """'' if (x, y) is a place a balancing robot may start or end on ``world``, else why not."""
    ix, iy = world.cell(xy[0], xy[1])
    ny, nx = world.shape
    r = world.resolution
    if not (0 <= ix < nx and 0 <= iy < ny):
        x0, y0 = world.origin
        return (f"{what} ({xy[0]:.2f}, {xy[1]:.2f}) m is outside map '{world.name}' (x {x0 - r / 2:.2f}.."
                f"{x0 + (nx - 0.5) * r:.2f} m, y {y0 - r / 2:.2f}..{y0 + (ny - 0.5) * r:.2f} m)")
    if world.obstacles("balancing")[iy, ix]:
        c = world.clearance[iy, ix]
        why = ("a wall" if c == 0 else f"clearance {c:.2f} m < 0.90 m (plans start and end balancing)"
               if np.isfinite(c) else "within 0.45 m of an obstacle (the balancing footprint)")
        return f"{what} ({xy[0]:.2f}, {xy[1]:.2f}) m on map '{world.name}' is not free to balance: {why}"
    return ""


def cmd_simulate_drive(args) -> int:
    from .bench import format_table
    from .demo import segment_rows
    from .diagrams.mobility import execute_plan, replay
    from .diagrams.visualize import start_meshcat, write_static_html

    if args.world:
        from .navigation.world import load_world

        world, start, goal = load_world(args.world), None, None
    else:
        world, start, goal = _map(args.map)
    if args.start is not None:
        start = (args.start[0], args.start[1], math.radians(args.start[2]))
    if args.goal is not None:
        goal = tuple(args.goal)
    if start is None or goal is None:
        print("ubot simulate drive: a --world file needs --start X Y YAW_DEG and --goal X Y", file=sys.stderr)
        return 2
    for what, xy in (("--start", start[:2]), ("--goal", goal)):
        problem = _check_pose(world, what, xy)
        if problem:
            print(f"ubot simulate drive: {problem}", file=sys.stderr)
            return 2
    print(f"{world.name}: from ({start[0]:.2f}, {start[1]:.2f}, {math.degrees(start[2]):.0f} deg) to "
          f"({goal[0]:.2f}, {goal[1]:.2f})", flush=True)
    try:
        ex = execute_plan(world, start, goal, progress=lambda s: print(f"  {s.kind}: {s.executed_time:.1f} s "
                                                                       "simulated", flush=True))
    except NotImplementedError as e:
        print(f"ubot simulate drive: cannot execute this plan: {e}", file=sys.stderr)
        return 1
    except ValueError as e:  # e.g. no plan between start and goal
        print(f"ubot simulate drive: {e}", file=sys.stderr)
        return 1
    print(format_table(["piece", "planned [s]", "simulated [s]", "ratio", "from -> to (true pose)", "notes"],
                       segment_rows(ex)))
    print(f"planned {ex.planned_time:.1f} s, simulated {ex.executed_time:.1f} s ({ex.time_ratio:.2f}x), final error "
          f"{ex.final_error:.3f} m, dead reckoning off by {ex.estimate_error:.3f} m, {ex.replans} re-plans, "
          f"real-time factor {ex.real_time_factor:.2f}")
    if args.html:
        meshcat = start_meshcat(camera=None)
        replay(meshcat, world, ex)
        print(f"wrote {write_static_html(meshcat, args.html)}")
    if args.plot:
        print(f"wrote {plot_execution(world, ex, args.plot)}")
    if not ex.reached:
        print(f"FAILED: {ex.reason}")
        return 1
    return 0


def add_simulate_drive_parser(scen) -> None:
    d = scen.add_parser("drive", help="plan on a map (lattice A*) and drive the plan in the contact simulation (Ch. 6)",
                        description="Plan from --start to --goal on a map and drive it with uBot-6: balancing by "
                                    "pure pursuit on wheel odometry, prone crossings by Table 3.3's transitions "
                                    "and a scoot; re-plans when the cross-track error passes 0.15 m. Prints each "
                                    "piece's planned (Table 6.1) and simulated time. Exit 1 if the robot falls, "
                                    "touches an obstacle, or ends more than 0.2 m from the goal.")
    d.add_argument("--map", choices=MAPS, default="S1",
                   help="a built-in map: S1-S3 (Fig. 6.2) or 'table' (Fig. 6.1's); default S1")
    d.add_argument("--world", metavar="FILE.json", help="a map file instead (ubot.navigation.world.load_world)")
    d.add_argument("--start", type=finite_float(what="--start"), nargs=3, metavar=("X", "Y", "YAW_DEG"),
                   help="start pose [m, m, deg] (default: the map's)")
    d.add_argument("--goal", type=finite_float(what="--goal"), nargs=2, metavar=("X", "Y"),
                   help="goal [m] (default: the map's)")
    d.add_argument("--html", type=output_file, metavar="FILE", help="replay to a standalone MeshCat page")
    d.add_argument("--plot", type=output_file, metavar="FILE.png", help="the map, the plans and the driven trace")
    d.set_defaults(func=cmd_simulate_drive)


def cmd_simulate_door(args) -> int:
    from .bench import format_table
    from .diagrams.door_episode import episode_execution, physical_door_episode
    from .diagrams.mobility import replay
    from .diagrams.visualize import start_meshcat, write_static_html
    from .navigation.scenarios import door_world

    door_open = args.door == "open"
    print(f"door domain (Sec. 6.5) in physics: the door is {args.door}; the robot's prior P(open) = {args.p_open}",
          flush=True)
    ep = physical_door_episode(door_open, p_open=args.p_open, seed=args.seed,
                               progress=lambda s: print(f"  {s.action}: {s.executed_s:.1f} s simulated, observed "
                                                        f"'{s.observation or 'no aspect'}', P(open) = {s.p_open:.2f}",
                                                        flush=True))
    rows = [[s.action, round(s.planning_s * 1000, 1), round(s.executed_s, 1), s.observation or "no aspect",
             "-" if s.view is None else f"{s.view.on_leaf}/{s.view.beyond}/{s.view.door_pixels}", round(s.p_open, 3)]
            for s in ep.steps]
    print(format_table(["action", "planning [ms]", "simulated [s]", "observation", "camera leaf/beyond/pixels",
                        "P(open)"], rows))
    print(f"{len(ep.steps)} actions, {ep.sim_time_s:.1f} s simulated + {ep.planning_s:.3f} s planning = "
          f"{ep.total_time_s:.1f} s")
    if args.html:
        meshcat = start_meshcat(camera=None)
        replay(meshcat, door_world(door_open), episode_execution(ep))
        print(f"wrote {write_static_html(meshcat, args.html)}")
    if not ep.reached:
        print(f"FAILED: {ep.reason}")
        return 1
    print("reached B")
    return 0


def add_simulate_door_parser(scen) -> None:
    d = scen.add_parser("door", help="the door domain (Sec. 6.5) in physics: the ATG planner decides from what "
                                     "the head camera sees",
                        description="uBot-6 starts in room A of a two-room map and must reach B. Through the door "
                                    "is 4.8 m, round by the corridor 11.2 m. The environment-ATG planner decides "
                                    "from its belief; every drive runs in the contact simulation; at the door's "
                                    "viewpoint one rendered depth frame says whether the door is open. Prints each "
                                    "decision, its simulated time and the belief. Exit 1 if B is not reached.")
    d.add_argument("--door", choices=("open", "closed"), default="closed", help="the world's door (default closed)")
    d.add_argument("--p-open", type=finite_float(0.0, 1.0, lo_open=True, hi_open=True, what="--p-open"), default=0.5,
                   help="the robot's prior that the door is open, in (0, 1) (default 0.5)")
    d.add_argument("--seed", type=int, default=0, help="depth-noise seed (default 0)")
    d.add_argument("--html", type=output_file, metavar="FILE", help="replay to a standalone MeshCat page")
    d.set_defaults(func=cmd_simulate_door)
