"""``ubot simulate structure-copy``: Sec. 5.4.3's structure copy in the contact simulation."""

from __future__ import annotations

import json
import math
import sys

__all__ = ["add_simulate_structure_copy_parser"]


def _names(text: str, what: str, counts: tuple, names: dict) -> list:
    chosen = [n.strip() for n in text.split(",") if n.strip()]
    unknown = [n for n in chosen if n not in names]
    if unknown:
        raise ValueError(f"{what} {text!r}: {', '.join(map(repr, unknown))} not in the |M| = 30 set")
    if len(chosen) not in counts:
        raise ValueError(f"{what} {text!r}: {len(chosen)} cubes, expected {' or '.join(map(str, counts))}")
    return [names[n] for n in chosen]


def _rotations(text: str, what: str, n: int) -> list:
    from .belief.arcube import ROTATIONS

    try:
        out = [int(v) for v in text.split(",")]
    except ValueError:
        raise ValueError(f"{what} {text!r}: comma-separated rotation indices 0..{len(ROTATIONS) - 1}") from None
    if len(out) != n or not all(0 <= r < len(ROTATIONS) for r in out):
        raise ValueError(f"{what} {text!r}: {n} rotation indices in 0..{len(ROTATIONS) - 1}")
    return out


def _poses(text: str, what: str) -> list:
    out = []
    for item in text.split(","):
        r, _, yaw = item.partition(":")
        try:
            pose = (int(r), math.radians(float(yaw or 0.0)))
        except ValueError:
            raise ValueError(f"{what} {text!r}: ROT:YAW_DEG per search cube, e.g. 2:0,0:17") from None
        if not math.isfinite(pose[1]):
            raise ValueError(f"{what} {text!r}: yaw {yaw} is not finite")
        out.append(pose)
    if len(out) != 2:
        raise ValueError(f"{what} {text!r}: {len(out)} ROT:YAW pairs, expected 2 (one per search cube)")
    _rotations(",".join(str(r) for r, _ in out), what, 2)
    return out


def cmd_simulate_structure_copy(args) -> int:
    from .belief.abp import ActiveBeliefPlanner
    from .belief.arcube import named_model_set
    from .diagrams.rollout_plot import plot_structure_copy
    from .diagrams.structure_copy import run_structure_copy
    from .diagrams.visualize import start_meshcat, write_static_html
    from .fileio import atomic_write_bytes, atomic_write_text

    cubes = named_model_set(30)
    names = {c.name: c for c in cubes}
    try:
        if not 1 <= args.max_actions <= 40:
            raise ValueError(f"--max-actions = {args.max_actions} must be in 1..40")
        if args.seed < 0:
            raise ValueError(f"--seed = {args.seed} must be >= 0")
        template = _names(args.template, "--template", (1, 2), names)
        search = _names(args.search, "--search", (2,), names)
        rotations = _rotations(args.template_rotations, "--template-rotations", len(template))
        poses = _poses(args.search_poses, "--search-poses")
    except ValueError as e:
        print(f"ubot simulate structure-copy: {e}", file=sys.stderr)
        return 2
    meshcat = start_meshcat(camera=((-3.0, -4.0, 4.0), (0.0, 0.0, 0.2))) if args.html else None
    print(f"structure copy (Sec. 5.4.3): template {args.template} (rotations {args.template_rotations}), search scene "
          f"{args.search}; |M| = 30, the ABP choosing the skills built in physics")

    def show(e):
        print(f"  {e.sequence:2d} h{e.hypothesis} {e.action:<16} camera {str(e.key):<9} t = {e.t_end:6.1f} s", flush=True)

    result = run_structure_copy(search, template, cubes, lambda m, task: ActiveBeliefPlanner(m, task),
                                search_poses=poses, template_rotations=rotations, max_actions=args.max_actions,
                                seed=args.seed, meshcat=meshcat, progress=show)
    print(f"ended: {result.reason}; {len(result.actions)} actions, {result.sim_time:.1f} s simulated, "
          f"{result.planning_time:.1f} s planning, {result.wall_time:.0f} s wall")
    for p in result.parts:
        seen = "not read" if p.template_seen is None else f"front {p.template_seen['front']} top {p.template_seen['top']}"
        copy = ("no cube in the slot" if not p.cube else
                f"{p.cube} shows front {p.copy_faces['front']} top {p.copy_faces['top']} "
                f"({p.copy_view_deg:.0f} deg from square), {100 * p.place_error_m:.1f} cm from the slot")
        print(f"  slot {p.slot}: template {p.template_cube} front {p.template_true['front']} top "
              f"{p.template_true['top']} (camera: {seen}); hypothesis {p.hypothesis}, {p.find_actions} find + "
              f"{p.orient_actions} orient actions; {copy}: {'copied' if p.success else 'NOT copied'}")
    print("succeeded: every part copied" if result.success else "did not succeed")
    if args.plot:
        labels = {p.slot: f"front {p.template_true['front']}, top {p.template_true['top']}" for p in result.parts}
        png = plot_structure_copy(result.trace, labels, "structure copy in the contact simulation")
        print(f"wrote {atomic_write_bytes(args.plot, png)}")
    if args.json:
        doc = {"reason": result.reason, "success": result.success, "sim_time_s": result.sim_time,
               "wall_time_s": result.wall_time, "planning_time_s": result.planning_time,
               "actions": [[str(h), a, t] for h, a, t in result.actions],
               "parts": [{k: (v if not isinstance(v, float) or math.isfinite(v) else None)
                          for k, v in vars(p).items()} for p in result.parts]}
        print(f"wrote {atomic_write_text(args.json, json.dumps(doc, indent=1, default=str) + chr(10))}")
    if args.html:
        print(f"wrote {write_static_html(meshcat, args.html)}")
    return 0 if result.success else 1


def add_simulate_structure_copy_parser(scen) -> None:
    from .argtypes import output_file

    s = scen.add_parser("structure-copy", help="copy a two-cube template in the contact simulation (Sec. 5.4.3)",
                        description="uBot-6 surveys the scene from its start: the head camera reads the template "
                                    "(per cube the tag in front and the tag on top) and finds the search cubes. "
                                    "For each template part, in a seeded random order, the ABP runs a find task "
                                    "over the search cubes and an orient task on the one found, then the robot "
                                    "picks it up and places it in the part's staging slot, carrying it round its "
                                    "table. Each part is judged from the final poses. Exit 0 if every part is "
                                    "copied, 1 if not, 2 on bad arguments.")
    s.add_argument("--template", default="o_7,o_3", help="the template's cubes, slots 0 and 1 (default o_7,o_3)")
    s.add_argument("--template-rotations", default="1,4", metavar="R,R",
                   help="their rotation indices (arcube.ROTATIONS: which face is up; default 1,4)")
    s.add_argument("--search", default="o_3,o_7", help="the two search cubes, ahead and behind the start "
                                                       "(default o_3,o_7)")
    s.add_argument("--search-poses", default="4:25,1:25", metavar="ROT:YAW,ROT:YAW",
                   help="their rotation indices and yaws [deg] (default 4:25,1:25: each with its template "
                        "twin's top tag up, so the orients are orbits; 2:0,0:17 needs FLIPs)")
    s.add_argument("--max-actions", type=int, default=20, help="action limit of the whole copy (default 20)")
    s.add_argument("--seed", type=int, default=0, help="seed of the order the parts are copied in (default 0)")
    s.add_argument("--plot", type=output_file, metavar="PNG", help="write the belief roll-out per part (Fig. 5.12 style)")
    s.add_argument("--json", type=output_file, metavar="FILE", help="write the result (parts, actions, times) as JSON")
    s.add_argument("--html", type=output_file, metavar="FILE", help="record to a standalone MeshCat page")
    s.set_defaults(func=cmd_simulate_structure_copy)
