"""``ubot simulate skill`` and ``ubot learn-transitions``: the ARcube skills in physics (issue 13)."""

from __future__ import annotations

import argparse
import math
import sys
import time

__all__ = ["add_simulate_skill_parser", "add_learn_parser"]

LEARN_DEFAULT_OUT = "ubot/belief/data/learned_arcube.json"


def _finite(text: str) -> float:
    v = float(text)
    if not math.isfinite(v):
        raise argparse.ArgumentTypeError(f"{text!r} is not a finite number")
    return v


def cmd_simulate_skill(args) -> int:
    from .belief.arcube import aspect_key, named_model_set, node_name
    from .diagrams.skills import MakeSkillScene, SkillSceneConfig, run_orbit
    from .diagrams.visualize import start_meshcat, write_static_html

    if not -180.0 <= args.theta < 180.0:
        print(f"ubot simulate skill: --theta = {args.theta} deg must be in [-180, 180)", file=sys.stderr)
        return 2
    cubes = named_model_set(30)
    names = {c.name: c for c in cubes}
    if args.cube not in names:
        print(f"ubot simulate skill: --cube {args.cube!r} is not in the |M| = 30 set ({', '.join(names)})",
              file=sys.stderr)
        return 2
    if args.html:  # refuse an unwritable page before simulating
        from pathlib import Path

        parent = Path(args.html).resolve().parent
        parent.mkdir(parents=True, exist_ok=True)
    meshcat = start_meshcat(camera=((-1.5, -2.5, 2.2), (0.6, 0.0, 0.2))) if args.html else None
    scene = MakeSkillScene(SkillSceneConfig(names[args.cube], distance=args.distance,
                                            cube_yaw=math.radians(args.cube_yaw), library_cubes=cubes), meshcat)
    if meshcat is not None:
        scene.station.visualizer.StartRecording(set_transforms_while_recording=False)
    out = run_orbit(scene, math.radians(args.theta))
    if meshcat is not None:
        scene.station.visualizer.StopRecording()
        scene.station.visualizer.PublishRecording()
    cube = names[args.cube]
    print(f"ORBIT({args.theta:+.0f} deg): {out.status} in {out.duration:.2f} s simulated ({out.wall_time:.1f} s wall)")
    print(f"  node (poses):  {node_name(out.node_before)} -> {node_name(out.node_after)} "
          f"({out.node_error_deg:.1f} deg from its ideal view); aspect {aspect_key(cube.labeling, out.node_after)}")
    print(f"  camera saw:    {out.camera_aspect_before} -> {out.camera_aspect_after}")
    print(f"  worst pitch error {out.max_pitch_error_deg:.1f} deg; robot at ({out.robot_xy[0]:.2f}, "
          f"{out.robot_xy[1]:.2f}) m facing {math.degrees(out.robot_yaw):.0f} deg")
    if args.html:
        print(f"wrote {write_static_html(meshcat, args.html)}")
    return 0 if out.ok else 1


def cmd_learn(args) -> int:
    import json

    from tqdm import tqdm

    from .belief.learned import orbit_label, write_learned
    from .diagrams.skill_trials import orbit_trial

    if args.trials < 1:
        print(f"ubot learn-transitions: --trials = {args.trials} must be >= 1", file=sys.stderr)
        return 2
    configs = [{"k": k, "view": v} for k in range(1, 8) for v in ("square", "diagonal")]
    seeds = [args.seed * 100_000 + 1_000 * i + j for i in range(len(configs)) for j in range(args.trials)]
    jobs = [(configs[i // args.trials], s) for i, s in enumerate(seeds)]
    records, start = [], time.perf_counter()
    for cfg, seed in tqdm(jobs, desc="learn-transitions: ORBIT trials", unit="trial"):
        records.append(orbit_trial(cfg, seed))
    counts, durations, unmodelled, failed = {}, {}, 0, 0
    for r in records:
        a = r["skill"]
        counts.setdefault(a, {})
        durations.setdefault(a, [])
        if not r["ok"]:
            failed += 1
            continue
        durations[a].append(r["duration_s"])
        if r["offset"] is None:
            unmodelled += 1
            continue
        label = orbit_label(r["offset"])
        counts[a][label] = counts[a].get(label, 0) + 1
    wall = time.perf_counter() - start
    prov = {"command": f"ubot learn-transitions --skill orbit --trials {args.trials} --seed {args.seed}",
            "trials": len(records), "trials_per_row": args.trials * 2, "failed": failed, "unmodelled": unmodelled,
            "wall_s": round(wall, 1), "outcomes_from": "ground-truth poses (node_of_view)"}
    mean = {a: (sum(v) / len(v) if v else None) for a, v in durations.items()}
    path = write_learned(args.out, counts, {a: m if m is not None else float("nan") for a, m in mean.items()},
                         provenance=prov)
    if args.records:
        from .fileio import atomic_write_text

        atomic_write_text(args.records, "".join(json.dumps(r) + "\n" for r in records))
    print(f"{len(records)} trials in {wall:.0f} s wall ({failed} failed, {unmodelled} unmodelled); wrote {path}")
    return 0


def add_simulate_skill_parser(scen) -> None:
    s = scen.add_parser("skill", help="an ARcube skill in the contact simulation (Sec. 5.2.1)",
                        description="Execute one skill on an ARcube in front of the balancing uBot-6 and report "
                                    "the outcome from the physics (aspect nodes from the poses and from the "
                                    "camera). Exit 1 if the skill fails (fall, timeout).")
    s.add_argument("name", choices=("orbit",), help="the skill (ORBIT; PUSH, LIFT, FLIP are not built yet)")
    s.add_argument("--theta", type=_finite, default=90.0, metavar="DEG", help="orbit angle in [-180, 180) (default 90)")
    s.add_argument("--cube", default="o_0", help="cube of the |M| = 30 set (default o_0)")
    s.add_argument("--distance", type=_finite, default=1.2, metavar="M", help="robot to cube [m] (default 1.2)")
    s.add_argument("--cube-yaw", type=_finite, default=0.0, metavar="DEG", help="cube yaw [deg] (default 0)")
    s.add_argument("--html", metavar="FILE", help="record to a standalone MeshCat page")
    s.set_defaults(func=cmd_simulate_skill)


def add_learn_parser(sub) -> None:
    p = sub.add_parser("learn-transitions", help="learn ARcube transition tables from physics trials (issue 13)",
                       description="Run seeded skill trials in the contact simulation (7 orbit angles x square/"
                                   "diagonal start x --trials) and write the outcome distributions (Dirichlet "
                                   "posterior around the hand-built rows) as a file compile_arcube_set loads.")
    p.add_argument("--skill", choices=("orbit",), default="orbit", help="skill to learn (default orbit)")
    p.add_argument("--trials", type=int, default=3, help="trials per (angle, start view) (default 3)")
    p.add_argument("--seed", type=int, default=0, help="base seed (default 0)")
    p.add_argument("--out", default=LEARN_DEFAULT_OUT, help=f"learned-table file (default {LEARN_DEFAULT_OUT})")
    p.add_argument("--records", metavar="FILE", help="also write every trial's record as JSON lines")
    p.set_defaults(func=cmd_learn)
