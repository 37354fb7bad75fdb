"""The ``ubot`` command line: ``ubot --help`` lists the subcommands."""

from __future__ import annotations

import argparse
import math
import sys
import time
from pathlib import Path

from .argtypes import NEGATIVE_VALUE, finite_float, output_file, port
from .plant.specs import VARIANTS

__all__ = ["main", "EXIT_CODES"]

#: Exit status of every command (also in ``ubot --help``).
EXIT_CODES = {0: "ok", 1: "the robot fell / the scenario failed", 2: "bad usage: a bad option value or input file",
              3: "an internal error (the traceback only with --debug)"}


class _Parser(argparse.ArgumentParser):
    """Bad usage is one line (no usage block) and exit status 2."""

    def error(self, message: str):
        self.exit(2, f"{self.prog}: error: {message} (see '{self.prog} --help')\n")


def _variant(parser: argparse.ArgumentParser, default: str = "ubot6") -> None:
    parser.add_argument("--variant", choices=sorted(VARIANTS), default=default,
                        help=f"which robot (default: {default})")


def cmd_demo(args) -> int:
    from .demo import run_demo

    if args.table_height is not None and not (0.2 <= args.table_height <= 2.0):
        print(f"ubot demo: --table-height = {args.table_height} m must be within [0.2, 2.0]", file=sys.stderr)
        return 2
    return run_demo(Path(args.out), serve=args.serve, extra_pages=not args.only_main, table_height=args.table_height,
                    scripted=args.scripted)


def cmd_view(args) -> int:
    from pydrake.systems.analysis import Simulator

    from .diagrams.station import MakeUbotStation, RobotConfig, StationConfig, hold_inputs
    from .diagrams.visualize import start_meshcat, write_static_html
    from .plant.postures import apply_posture, posture

    try:
        meshcat = start_meshcat(args.port)
    except RuntimeError as exc:
        raise OSError(f"--port {args.port}: MeshCat could not open it (already in use?): {exc}") from None
    station = MakeUbotStation(StationConfig(robots=[RobotConfig(args.variant)], sensors=False), meshcat)
    model = station.models[args.variant]
    context = station.diagram.CreateDefaultContext()
    plant_context = station.plant.GetMyMutableContextFromRoot(context)
    apply_posture(model, plant_context, posture(model, args.posture, args.body_height))
    if args.simulate > 0:
        hold_inputs(station, context)
        station.visualizer.StartRecording()
        Simulator(station.diagram, context).AdvanceTo(args.simulate)
        station.visualizer.StopRecording()
        station.visualizer.PublishRecording()
    else:
        station.diagram.ForcedPublish(context)
    if args.html:
        path = write_static_html(meshcat, args.html)
        print(f"wrote {path} ({args.variant}, posture {args.posture})")
        return 0
    print(f"MeshCat: {meshcat.web_url()}  ({args.variant}, posture {args.posture}); Ctrl-C to stop", flush=True)
    try:
        deadline = time.monotonic() + args.duration if args.duration else None
        while deadline is None or time.monotonic() < deadline:
            time.sleep(0.2)
    except KeyboardInterrupt:
        pass
    return 0


def cmd_export(args) -> int:
    from .fileio import atomic_write_text
    from .plant.generate import describe

    robot = describe(args.variant)
    text = robot.to_urdf() if args.format == "urdf" else robot.to_sdf()
    path = atomic_write_text(args.output, text)
    print(f"wrote {path}: {args.variant} as {args.format.upper()}, {len(robot.links)} links, "
          f"{len(robot.joints)} joints")
    return 0


def parse_push(text: str) -> tuple[float, float, float]:
    """'60N@1s' or '60N@1s/0.2s' -> (t, force, duration); units optional.  Force, time and
    duration must be finite, the time >= 0 and the duration > 0 (a push shorter than the
    1 ms step is applied as the same impulse over one step)."""
    import re

    num = r"[-+]?(?:\d+\.?\d*|\.\d+)(?:[eE][-+]?\d+)?"
    m = re.fullmatch(rf"\s*({num})\s*N?\s*@\s*({num})\s*s?\s*(?:/\s*({num})\s*s?)?\s*", text)
    if not m:
        raise argparse.ArgumentTypeError(f"push {text!r}: write FORCE@TIME, e.g. 60N@1s (or 60N@1s/0.1s)")
    force, t, d = float(m.group(1)), float(m.group(2)), float(m.group(3) or 0.1)
    if not all(math.isfinite(x) for x in (force, t, d)):
        raise argparse.ArgumentTypeError(f"push {text!r}: force, time and duration must be finite")
    if t < 0 or d <= 0:
        raise argparse.ArgumentTypeError(f"push {text!r}: the time must be >= 0 s and the duration > 0 s")
    return t, force, d


def parse_at(text: str) -> tuple[float, float]:
    """'0.5@1' -> (t, value); both finite, t >= 0 (no time means from t = 0)."""
    value, _, t = text.partition("@")
    try:
        t, value = float(t or 0.0), float(value)
    except ValueError:
        raise argparse.ArgumentTypeError(f"{text!r}: write VALUE@TIME, e.g. 0.5@1") from None
    if not (math.isfinite(t) and math.isfinite(value)):
        raise argparse.ArgumentTypeError(f"{text!r}: value and time must be finite numbers")
    if t < 0:
        raise argparse.ArgumentTypeError(f"{text!r}: the time {t:g} s must be >= 0")
    return t, value


def cmd_simulate_balance(args) -> int:
    import math

    from .diagrams.balancing import BalanceScenario, command_rows, simulate_balance
    from .diagrams.visualize import start_meshcat, write_static_html

    rows = command_rows(args.speed or [], args.turn or [])  # each of --speed, --turn held until its own next change
    scenario = BalanceScenario(args.variant, args.controller, duration=args.duration, commands=rows,
                               pushes=list(args.push or []), initial_tilt_deg=args.tilt,
                               arm_motion=[(0.5, 0.35), (1.5, math.pi / 2)] if args.arms else None,
                               compensator=not args.no_compensator)
    meshcat = start_meshcat() if args.html else None
    result = simulate_balance(scenario, meshcat=meshcat, record=bool(args.html))
    from .bench import format_table

    summary = result.summary()
    summary.update({k: v for k, v in result.controller_stats.items()})
    print(format_table(["figure", "value"], [[k, float(v) if not isinstance(v, bool) else str(v)]
                                            for k, v in summary.items()]))
    if args.html:
        print(f"wrote {write_static_html(meshcat, args.html)}")
    return 1 if result.fell else 0


def cmd_simulate_postures(args) -> int:
    from .bench import format_table
    from .demo import under_table_rows
    from .diagrams.postures import simulate_steps
    from .diagrams.visualize import start_meshcat, write_static_html
    from .plant.build import make_plant
    from .systems.transitions import TransitionLibrary

    names = args.through
    if len(names) < 2:
        print("ubot simulate postures: --through needs at least two postures", file=sys.stderr)
        return 2
    repeated = next((a for a, b in zip(names, names[1:]) if a == b), None)
    if repeated:
        print(f"ubot simulate postures: --through names {repeated} twice in a row (no transition between them)",
              file=sys.stderr)
        return 2
    import networkx as nx

    from .plant.posture_graph import TABLE_3_3

    # a pair that is not an edge of Table 3.3 goes the fastest way through the controlled edges
    graph = nx.DiGraph()
    for (a, b), (_, _, seconds, _) in TABLE_3_3.items():
        graph.add_edge(a, b, time=seconds)
    route = [names[0]]
    for a, b in zip(names, names[1:]):
        try:
            route += nx.shortest_path(graph, a, b, weight="time")[1:]
        except (nx.NetworkXNoPath, nx.NodeNotFound):
            print(f"ubot simulate postures: no controlled transitions lead from {a} to {b} "
                  f"(the controllers cover Table 3.3's edges between {', '.join(sorted(graph))})", file=sys.stderr)
            return 2
    if route != list(names):
        print("route: " + " -> ".join(route))
    lib = TransitionLibrary(make_plant(args.variant)[2], args.body_height)
    steps = [lib.plan(a, b) for a, b in zip(route, route[1:])]
    meshcat = start_meshcat() if args.html else None
    run = simulate_steps(args.variant, steps, meshcat=meshcat, record=bool(args.html),
                         ground_friction=args.friction)
    print(format_table(["phase", "Table 3.3 [s]", "planned [s]", "contacts reached [s]", "wall [s]",
                        "work / Table 3.3 [J]", "closest to an obstacle", "check"], under_table_rows(run)))
    for problem in run.failures():
        print(problem)
    if args.html:
        print(f"wrote {write_static_html(meshcat, args.html)}")
    return 0 if run.ok else 1


def cmd_bench(args) -> int:
    from .bench import run_benchmark

    args.cli_main = main  # bench fuzz tries bad command lines on it (the bench layer does not import the CLI)
    return run_benchmark(args)


def cmd_sweep(args) -> int:
    from .sweep.command import cmd_sweep as run

    return run(args)


def cmd_plot(args) -> int:
    from .sweep.command import cmd_plot as run

    return run(args)


def build_parser() -> argparse.ArgumentParser:
    parser = _Parser(
        prog="ubot",
        description="uBot-6 / uBot-7 in Drake: models, simulation, MeshCat views and benchmarks "
                    "(after Ruiken 2017, Belief-Space Planning for Resourceful Manipulation and Mobility).",
        epilog="exit status: " + "; ".join(f"{k} {v}" for k, v in EXIT_CODES.items()) + ".")
    parser.add_argument("--debug", action="store_true",
                        help="on an internal error print the traceback (may also follow the subcommand)")
    sub = parser.add_subparsers(dest="command", metavar="COMMAND", required=True)

    p = sub.add_parser("demo", help="the main job: Fig. 6.1 planned and driven (uBot-6 scoots under a table)",
                       description="Fig. 6.1, planned: the lattice A* planner finds a way for uBot-6 from a "
                                   "narrow corridor past a 50 cm table across a room to the goal (where to go "
                                   "down, how far to scoot, where to get up), and the full contact simulation "
                                   "drives it: balancing by pure pursuit, Table 3.3's transitions, a prone "
                                   "scoot under the table. Prints each piece's planned time beside the "
                                   "simulated one and writes a standalone MeshCat page (the run, the planned "
                                   "path, the driven trace). Beside it: postures.html (both robots in every "
                                   "named posture) and balance.html (uBot-7 balancing through a push). Exit 1 "
                                   "if no plan exists, the robot falls, misses a posture, touches the table or "
                                   "a wall, or ends more than 0.2 m from the goal.")
    p.add_argument("--out", type=output_file, default="out/demo.html",
                   help="page to write (default: out/demo.html)")
    p.add_argument("--serve", type=finite_float(0.0, what="--serve"), default=0.0, metavar="SECONDS",
                   help="also keep the live MeshCat server up this long")
    p.add_argument("--only-main", action="store_true", help="skip the posture-tour and balancing pages")
    p.add_argument("--table-height", type=finite_float(what="--table-height"), default=None, metavar="M",
                   help="height of the table top [m] (default 0.50; lower it to see the demo refuse)")
    p.add_argument("--scripted", action="store_true",
                   help="run the fixed sequence in front of the table instead (no planner)")
    p.set_defaults(func=cmd_demo)

    from .plant.postures import POSTURES

    p = sub.add_parser("view", help="show one robot in one posture in MeshCat",
                       description="Serve MeshCat (prints its URL) with the robot in a named posture, "
                                   "or with --html write a standalone page instead.")
    _variant(p)
    p.add_argument("--posture", choices=POSTURES, default="balancing", help="named posture (Sec. 3.2)")
    p.add_argument("--body-height", type=finite_float(0.0, lo_open=True, what="--body-height"), default=None,
                   metavar="H", help="body height H [m] for the elbow stances (Eq. 3.1)")
    p.add_argument("--simulate", type=finite_float(0.0, what="--simulate"), default=0.0, metavar="SECONDS",
                   help="simulate this long with the posture held by the joint PD (a recording)")
    p.add_argument("--html", type=output_file, metavar="FILE", help="write a standalone page instead of serving")
    p.add_argument("--port", type=port, default=None, help="MeshCat port 1024..65535 (default: any free port)")
    p.add_argument("--duration", type=finite_float(0.0, what="--duration"), default=0.0, metavar="SECONDS",
                   help="serve this long, then exit (default: until Ctrl-C)")
    p.set_defaults(func=cmd_view)

    p = sub.add_parser("export", help="write the generated robot model as URDF or SDFormat",
                       description="Write the model generated from Tables 3.1/3.2 for other tools. "
                                   "SDFormat carries the SEA springs; URDF has no joint springs.")
    _variant(p)
    p.add_argument("--format", choices=("urdf", "sdf"), default="sdf", help="file format (default: sdf)")
    p.add_argument("-o", "--output", type=output_file, required=True, metavar="FILE", help="file to write")
    p.set_defaults(func=cmd_export)

    p = sub.add_parser("simulate", help="run a scenario in the full contact simulation",
                       description="Run a scenario and print its summary; 'ubot simulate balance --help'.")
    scen = p.add_subparsers(dest="scenario", metavar="SCENARIO", required=True)
    b = scen.add_parser("balance", help="balancing with the LQR or the MPC (Sec. 3.2.4)",
                        description="Balance, drive, turn, swing the arms or take pushes; exit 1 if the robot falls.")
    _variant(b)
    b.add_argument("--controller", choices=("lqr", "mpc"), default="lqr", help="balancer (default: lqr)")
    b._negative_number_matcher = NEGATIVE_VALUE  # --push -60N@1s and --speed -0.5@1 are values
    b.add_argument("--duration", type=finite_float(0.0, 3600.0, lo_open=True, what="--duration"), default=4.0,
                   help="simulated seconds, (0, 3600] (default 4)")
    b.add_argument("--push", type=parse_push, action="append", metavar="F@T",
                   help="push of F newtons at T seconds at the COM height, e.g. 60N@1s (repeatable)")
    b.add_argument("--speed", type=parse_at, action="append", metavar="V@T", help="forward speed V m/s from T s")
    b.add_argument("--turn", type=parse_at, action="append", metavar="W@T", help="yaw rate W rad/s from T s")
    b.add_argument("--tilt", type=finite_float(-90.0, 90.0, lo_open=True, hi_open=True, what="--tilt"),
                   default=0.0, metavar="DEG", help="initial tilt [deg], within (-90, 90)")
    b.add_argument("--arms", action="store_true", help="swing both arms forward-horizontal at 0.5-1.5 s")
    b.add_argument("--no-compensator", action="store_true", help="hold the initial COM set-point")
    b.add_argument("--html", type=output_file, metavar="FILE", help="record to a standalone MeshCat page")
    b.set_defaults(func=cmd_simulate_balance)
    from .plant.postures import POSTURES as _POSTURES

    t = scen.add_parser("postures", help="postural transitions through Table 3.3's graph (Sec. 3.2.5)",
                        description="Run the transition controllers through a sequence of postures, each "
                                    "step an edge of Table 3.3 (e.g. --through prone four_point_elbow prone); "
                                    "print each step's time beside Table 3.3's and its checks; exit 1 if a "
                                    "posture is missed or another body touches the floor.")
    _variant(t)
    t.add_argument("--through", nargs="+", choices=_POSTURES, metavar="POSTURE",
                   default=["balancing", "four_point_hand", "prone", "four_point_elbow"],
                   help="postures to pass through (default: balancing four_point_hand prone four_point_elbow)")
    t.add_argument("--body-height", type=finite_float(0.0, lo_open=True, what="--body-height"), default=None,
                   metavar="H", help="elbow-stance body height H [m] (Eq. 3.1; default 0.30)")
    t.add_argument("--friction", type=finite_float(0.0, 10.0, lo_open=True, what="--friction"), default=1.0,
                   help="floor friction coefficient, (0, 10] (default 1.0)")
    t.add_argument("--html", type=output_file, metavar="FILE", help="record to a standalone MeshCat page")
    t.set_defaults(func=cmd_simulate_postures)
    from .cli_skills import add_learn_parser, add_simulate_recognition_parser, add_simulate_skill_parser

    add_simulate_skill_parser(scen)
    add_simulate_recognition_parser(scen)
    from .cli_structure_copy import add_simulate_structure_copy_parser

    add_simulate_structure_copy_parser(scen)
    from .cli_mobility import add_simulate_door_parser, add_simulate_drive_parser

    add_simulate_drive_parser(scen)
    add_simulate_door_parser(scen)
    add_learn_parser(sub)

    from .bench import add_bench_parsers

    p = sub.add_parser("bench", help="benchmarks; 'ubot bench NAME --help' documents each",
                       description="Run a benchmark: prints a table and, with --json FILE, writes the "
                                   "same figures as one flat JSON object.")
    add_bench_parsers(p)
    p.set_defaults(func=cmd_bench)

    from .sweep.command import add_plot_parsers, add_sweep_parsers

    p = sub.add_parser("sweep", help="seeded trials on Dask into a resumable results file; 'ubot sweep NAME --help'",
                       description="Run a sweep's trials (its parameter grid x --trials seeds) on a local Dask "
                                   "cluster, a remote scheduler or serially; rows are appended to "
                                   "OUT/NAME.jsonl and a re-run runs only the missing trials.")
    add_sweep_parsers(p)
    p.set_defaults(func=cmd_sweep)
    p = sub.add_parser("plot", help="figures from a sweep's results file",
                       description="Turn a results file of 'ubot sweep NAME' into its figure (PNG, SVG or PDF).")
    add_plot_parsers(p)
    p.set_defaults(func=cmd_plot)
    return parser


def main(argv: list[str] | None = None) -> int:
    """Run one command; the exit status is one of :data:`EXIT_CODES`."""
    argv = list(sys.argv[1:] if argv is None else argv)
    debug = "--debug" in argv
    argv = [a for a in argv if a != "--debug"]
    parser = build_parser()
    try:
        args = parser.parse_args(argv)  # bad usage: one line on stderr, status 2
    except SystemExit as exc:  # --help (0) or bad usage (2), returned so that main() is callable
        return exc.code if isinstance(exc.code, int) else 2
    try:
        return int(args.func(args) or 0)
    except (ValueError, OSError) as exc:
        if debug:
            import traceback

            traceback.print_exc()
        print(f"ubot {args.command}: error: {exc}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        return 130
    except Exception as exc:  # an internal error: one line, the traceback only with --debug
        if debug:
            import traceback

            traceback.print_exc()
        first = str(exc).strip().splitlines()[0] if str(exc).strip() else ""
        print(f"ubot {args.command}: internal error: {type(exc).__name__}: {first}"
              + ("" if debug else " (rerun with --debug for the traceback)"), file=sys.stderr)
        return 3


if __name__ == "__main__":
    sys.exit(main())
