"""``ubot simulate skill`` and ``ubot learn-transitions``: the ARcube skills in physics (issue 13)."""

from __future__ import annotations

import argparse
import math
import sys
import time

__all__ = ["add_simulate_skill_parser", "add_simulate_recognition_parser", "add_learn_parser"]

LEARN_DEFAULT_OUT = "ubot/belief/data/learned_arcube.json"


def _finite(text: str) -> float:
    v = float(text)
    if not math.isfinite(v):
        raise argparse.ArgumentTypeError(f"{text!r} is not a finite number")
    return v


def cmd_simulate_skill(args) -> int:
    from .belief.arcube import aspect_key, named_model_set, node_name
    from .diagrams.skills import MakeSkillScene, SkillSceneConfig, run_skill
    from .diagrams.visualize import start_meshcat, write_static_html
    from .perception.arcube_body import CubeMass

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
    mass = None
    if args.mass_face is not None:
        mass = CubeMass("face", (args.mass_face,))
    place = tuple(args.place) if args.name == "pick-and-place" else None
    scene = MakeSkillScene(SkillSceneConfig(names[args.cube], distance=args.distance,
                                            cube_yaw=math.radians(args.cube_yaw), library_cubes=cubes, mass=mass,
                                            place_table=place),
                           meshcat)
    if meshcat is not None:
        scene.station.visualizer.StartRecording(set_transforms_while_recording=False)
    if args.name == "orbit":
        k = round(args.theta / 45.0) % 8
        if k == 0 or abs(args.theta - 45.0 * round(args.theta / 45.0)) > 1e-9:
            print(f"ubot simulate skill: --theta = {args.theta} deg must be a non-zero multiple of 45 (the ATG's "
                  "ORBIT actions)", file=sys.stderr)
            return 2
        action = f"ORBIT+{45 * k}"
    else:
        action = args.name.upper()
    out = run_skill(scene, action, timeout=150.0 if place else 90.0)
    if meshcat is not None:
        scene.station.visualizer.StopRecording()
        scene.station.visualizer.PublishRecording()
    cube = names[args.cube]
    print(f"{out.skill}: {out.status} in {out.duration:.2f} s simulated ({out.wall_time:.1f} s wall)")
    print(f"  node (poses):  {node_name(out.node_before)} -> {node_name(out.node_after)} "
          f"({out.node_error_deg:.1f} deg from its ideal view); aspect {aspect_key(cube.labeling, out.node_after)}")
    print(f"  camera saw:    {out.camera_aspect_before} -> {out.camera_aspect_after}")
    print(f"  worst pitch error {out.max_pitch_error_deg:.1f} deg; robot at ({out.robot_xy[0]:.2f}, "
          f"{out.robot_xy[1]:.2f}) m facing {math.degrees(out.robot_yaw):.0f} deg")
    if place:
        print(f"  placed at ({out.cube_xy[0]:.3f}, {out.cube_xy[1]:.3f}) m: {100 * out.place_error:.1f} cm from the "
              f"target, turned {out.place_tilt_deg:.0f} deg off its start face")
    if args.html:
        print(f"wrote {write_static_html(meshcat, args.html)}")
    return 0 if out.ok else 1


def cmd_learn(args) -> int:
    import json

    from tqdm import tqdm

    from .belief.learned import merged_runs, read_learned, write_learned
    from .diagrams import skill_trials as st

    if args.trials < 1:
        print(f"ubot learn-transitions: --trials = {args.trials} must be >= 1", file=sys.stderr)
        return 2
    if args.from_episodes:
        if args.from_results:
            print("ubot learn-transitions: --from-episodes and --from-results exclude each other", file=sys.stderr)
            return 2
        return _learn_from_episodes(args)
    sweep = "transitions" if args.skill == "orbit" else "manual-transitions"
    rows = None
    if args.from_results:  # a sweep's trials, run on Dask (``ubot sweep transitions|manual-transitions``)
        from .sweep import read_rows

        rows = read_rows(args.from_results, sweep=sweep)
        if not rows:
            print(f"ubot learn-transitions: {args.from_results} has no {sweep} trials", file=sys.stderr)
            return 2
    counts, durations, base = {}, {}, None
    if args.merge:  # keep another run's rows (their counts and mean durations)
        base = read_learned(args.merge)
        counts = {a: dict(c) for a, c in base.counts.items()}
        durations = {a: ([base.costs[a]] * max(1, sum(base.counts[a].values())) if base.costs.get(a) else [])
                     for a in base.counts}
    jobs, trial, summary = ((st.orbit_jobs, st.orbit_trial, st.orbit_summary) if args.skill == "orbit"
                            else (st.manual_jobs, st.manual_trial, st.manual_summary))
    records, start = [], time.perf_counter()
    if rows is not None:
        records = [dict(r["record"], seed=r["seed"]) for r in rows]
    else:
        for cfg, seed in tqdm(jobs(args.trials, args.seed), desc=f"learn-transitions: {args.skill} trials",
                              unit="trial"):
            records.append(trial(cfg, seed))
    new_counts, new_durations, failed, unmodelled = summary(records)
    kept = sorted(set(counts) - set(new_counts))
    counts.update(new_counts)
    durations.update(new_durations)
    wall = time.perf_counter() - start
    source = (f"--from-results {args.from_results}" if rows is not None
              else f"--trials {args.trials} --seed {args.seed}")
    prov = {"command": f"ubot learn-transitions --skill {args.skill} {source}"
                       + (f" --merge {args.merge}" if args.merge else ""),
            "trials": len(records), "failed": failed, "unmodelled": unmodelled,
            "outcomes_from": _outcomes_from(records)}
    if rows is None:
        prov["wall_s"] = round(wall, 1)
    else:  # the sweep's own wall time, summed over its trials
        prov["trial_wall_s"] = round(sum(r.get("volatile", {}).get("wall_s", 0.0) for r in rows), 1)
        prov["code"] = sorted({str((r.get("code") or {}).get("describe")) for r in rows})
    if args.merge:  # which rows this run learned, which it kept, and the runs those came from
        prov.update(rows_learned=sorted(new_counts), rows_kept=kept,
                    merged_from=merged_runs(base.provenance))
    mean = {a: (sum(v) / len(v) if v else None) for a, v in durations.items()}
    path = write_learned(args.out, counts, mean, provenance=prov)
    if args.records:
        from .fileio import atomic_write_text

        atomic_write_text(args.records, "".join(json.dumps(r) + "\n" for r in records))
    print(f"{len(records)} trials in {wall:.0f} s wall ({failed} failed, {unmodelled} unmodelled); wrote {path}")
    return 0


def add_simulate_skill_parser(scen) -> None:
    s = scen.add_parser("skill", help="an ARcube skill in the contact simulation (Sec. 5.2.1)",
                        description="Execute one skill on an ARcube in front of the balancing uBot-6 and report "
                                    "the outcome from the physics (aspect nodes from the poses and from the "
                                    "camera). Exit 1 if the skill fails (fall, timeout, stalled, dropped cube, "
                                    "out of reach). The cube stands on a low table (the arms' reach while "
                                    "balancing).")
    s.add_argument("name", choices=("orbit", "push", "lift", "flip", "pick-and-place"),
                   help="the skill (PUSH, LIFT, FLIP: on the scene's cube, standing on a low table; "
                        "PICK-AND-PLACE: carry it to a second table, Sec. 5.4.3)")
    s.add_argument("--place", type=_finite, nargs=2, default=(1.0, 0.6), metavar=("X", "Y"),
                   help="pick-and-place: the second table's centre, world [m] (default 1.0 0.6; the robot starts "
                        "at the origin facing +x)")
    s.add_argument("--theta", type=_finite, default=90.0, metavar="DEG", help="orbit angle in [-180, 180) (default 90)")
    s.add_argument("--cube", default="o_0", help="cube of the |M| = 30 set (default o_0)")
    s.add_argument("--distance", type=_finite, default=1.0, metavar="M", help="robot to cube [m] (default 1.0)")
    s.add_argument("--cube-yaw", type=_finite, default=0.0, metavar="DEG", help="cube yaw [deg] (default 0)")
    s.add_argument("--mass-face", type=int, choices=range(6), metavar="FACE",
                   help="eccentric mass at this cube face (0-5: +x -x +y -y +z -z; default: uniform)")
    s.add_argument("--html", metavar="FILE", help="record to a standalone MeshCat page")
    s.set_defaults(func=cmd_simulate_skill)


def cmd_simulate_recognition(args) -> int:
    from pathlib import Path

    from .belief.abp import ActiveBeliefPlanner
    from .belief.arcube import named_model_set
    from .diagrams.physical_world import run_physical_recognition
    from .diagrams.rollout_plot import plot_rollout
    from .diagrams.visualize import start_meshcat, write_static_html
    from .fileio import atomic_write_bytes

    if not 1 <= args.max_actions <= 30:
        print(f"ubot simulate recognition: --max-actions = {args.max_actions} must be in 1..30", file=sys.stderr)
        return 2
    cubes = named_model_set(30)
    names = {c.name: c for c in cubes}
    chosen = [n.strip() for n in args.cube.split(",")]
    unknown = [n for n in chosen if n not in names]
    if unknown or len(set(chosen)) != len(chosen) or len(chosen) > 3:
        why = (f"{', '.join(map(repr, unknown))} not in the |M| = 30 set" if unknown
               else "names a cube twice" if len(set(chosen)) != len(chosen) else "names more than 3 cubes")
        print(f"ubot simulate recognition: --cube {args.cube!r} {why}", file=sys.stderr)
        return 2
    from .diagrams.physical_world import hub_scene
    from .belief.arcube import compile_arcube_set
    from .belief.tasks import parse_faces, task_from_spec

    scene = hub_scene([names[n] for n in chosen]) if len(chosen) > 1 else dict(cube=names[chosen[0]])
    try:
        faces = parse_faces(args.faces) if args.faces else None
        target = args.target or chosen[0]
        spec = task_from_spec(compile_arcube_set(cubes), args.task, target, faces)  # checked before the run
    except ValueError as e:
        print(f"ubot simulate recognition: --task {args.task}: {e}", file=sys.stderr)
        return 2
    task = lambda m: task_from_spec(m, args.task, target, faces)  # noqa: E731
    learned = observation = None
    if args.learned:
        from .belief.learned import read_learned

        learned = read_learned(args.learned)
    for out in (args.html, args.plot):
        if out:
            Path(out).resolve().parent.mkdir(parents=True, exist_ok=True)
    if args.measured_observations:
        from .belief.arcube import compile_arcube_set
        from .belief.observation_model import confusion_for_model, read_observation_model

        doc = read_observation_model(Path(__file__).parent / "perception" / "data" / "observation_model_m30.json")
        observation = confusion_for_model(doc, compile_arcube_set(cubes).aspect_keys)
    view = ((-1.5, -2.5, 2.2), (0.6, 0.0, 0.2)) if len(chosen) == 1 else ((-3.0, -4.0, 4.0), (0.0, 0.0, 0.2))
    meshcat = start_meshcat(camera=view) if args.html else None

    def show(step):
        on = f"h{step.hypothesis} " if len(chosen) > 1 else ""
        aligned = f", aligned {step.aligned_deg:+.0f} deg" if step.aligned_deg else ""
        print(f"  {step.sequence:2d} {on}{step.action:<10} camera {str(step.camera_aspect):<9} truth "
              f"{step.true_object} {step.true_node} ({step.true_aspect})  t = {step.sim_time:6.1f} s{aligned}",
              flush=True)

    label = "ABP" if args.method == "abp" else "random action selection"
    what = args.cube if len(chosen) == 1 else f"{len(chosen)} cubes around the hub ({args.cube}; Sec. 5.3.3)"
    print(f"{spec.name}: {what} (|M| = 30, {label}, the skills built in physics):")
    world_meshcat = meshcat
    if args.method == "random":
        import numpy as np

        from .belief.sim import RandomPolicy

        rng = np.random.default_rng(args.seed)
        factory = lambda m, task: RandomPolicy(m, rng)  # noqa: E731
    else:
        factory = lambda m, task: ActiveBeliefPlanner(m, task)  # noqa: E731
    ep = run_physical_recognition(cubes=cubes, planner_factory=factory, max_actions=args.max_actions, learned=learned,
                                  observation=observation, meshcat=world_meshcat, progress=show, task=task, **scene)
    actions = len([s for s in ep.steps if s.sequence > 0])
    print(f"ended: {ep.reason}; {actions} actions, {ep.sim_time:.1f} s simulated, {ep.wall_time:.0f} s wall")
    for s in ep.steps:
        extra = f", task cell {s.task_belief:.3f}" if args.task != "recognition" else ""
        print(f"  after {s.action:<10} belief in {s.true_object}: {s.object_belief:.3f}, entropy {s.entropy:.3f}{extra}")
    for h in sorted(ep.truth):
        if ep.cells[h] is None:
            print(f"  hypothesis {h}: not found in the scene")
            continue
        truth_cell, best_cell, belief = ep.cells[h]
        print(f"  hypothesis {h}: is {ep.truth[h]}, identified as {ep.identified[h]} "
              f"(belief {ep.object_belief[h]:.3f}); task cell {truth_cell} by the truth, {best_cell} by the belief "
              f"({belief:.3f})")
    print(("succeeded" if ep.success else "did not succeed") + (
        " (each true object most probable at the end)" if args.task == "recognition" else
        " (the goal believed, and the object believed to meet it truly does)"))
    if args.plot:
        curves = {(f"{label} (physics)" if len(chosen) == 1 else f"h{h} = {ep.truth[h]}"):
                  [(s.sequence, s.object_belief, s.entropy) for s in ep.steps if s.hypothesis == h]
                  for h in sorted(ep.truth)}
        png = plot_rollout(curves, f"{args.cube}: recognition in the contact simulation")
        print(f"wrote {atomic_write_bytes(args.plot, png)}")
    if args.html:
        print(f"wrote {write_static_html(meshcat, args.html)}")
    return 1 if ep.failed else 0


def add_simulate_recognition_parser(scen) -> None:
    s = scen.add_parser("recognition", help="an ABP recognition episode in the contact simulation (Sec. 5.3.2)",
                        description="The ABP chooses skills, uBot-6 executes them in physics, the head camera's "
                                    "aspects update the belief; prints each step beside the ground truth. Exit 1 "
                                    "if the robot falls or a skill fails.")
    s.add_argument("--cube", default="o_0",
                   help="the true cube, of the |M| = 30 set (default o_0); two or three names, comma-separated "
                        "(e.g. o_0,o_3,o_7), make the multi-object scene of Sec. 5.3.3: the cubes stand around "
                        "the robot's start, it surveys them and identifies every one")
    s.add_argument("--task", choices=("recognition", "find-model", "find-features", "orient"), default="recognition",
                   help="the task (Sec. 5.4): recognition (default); find-model: is it --target?; find-features: "
                        "an object that can show --faces (default front=1,top=4,bottom=2); orient: turn it to "
                        "--faces (default front=1,top=4)")
    s.add_argument("--target", metavar="MODEL", help="find-model's model (default: the first --cube)")
    s.add_argument("--faces", metavar="POS=TAG,...", help="find-features / orient: tags at positions "
                                                          "(front, back, left, right, top, bottom), e.g. front=1,top=4")
    s.add_argument("--max-actions", type=int, default=6, help="action limit (default 6)")
    s.add_argument("--method", choices=("abp", "random"), default="abp",
                   help="the greedy ABP (default) or random action selection (Sec. 5.3.1)")
    s.add_argument("--seed", type=int, default=0, help="seed of the random policy (default 0)")
    s.add_argument("--learned", metavar="FILE", help="plan with learned transition tables (ubot learn-transitions)")
    s.add_argument("--measured-observations", action="store_true",
                   help="update the belief with the measured confusion matrix instead of eps = 0.01")
    s.add_argument("--plot", metavar="PNG", help="write the belief roll-out (Fig. 5.4 style)")
    s.add_argument("--html", metavar="FILE", help="record to a standalone MeshCat page")
    s.set_defaults(func=cmd_simulate_recognition)


def _learn_from_episodes(args) -> int:
    """Count every action of a recognition sweep's physical episodes as its ATG row's outcome
    (:mod:`ubot.belief.episode_transitions`); rows the episodes did not reach keep ``--merge``'s."""
    from .belief.arcube import named_model_set
    from .belief.episode_transitions import count_transitions, episode_transitions
    from collections import Counter

    from .belief.learned import merged_runs, read_learned, write_learned
    from .sweep import read_rows

    rows, files = [], {}  # an episode (a key: config and seed) in two files is one episode, counted once
    for path in args.from_episodes:
        file_rows = read_rows(path, sweep="recognition")
        if not file_rows:
            print(f"ubot learn-transitions: {path} has no recognition episodes", file=sys.stderr)
            return 2
        for r in file_rows:
            if r["key"] not in files:
                files[r["key"]] = path
                rows.append(r)
    cubes = {}
    transitions = []
    for r in rows:
        size = int(r["config"]["size"])
        if size not in cubes:
            cubes[size] = {c.name: c for c in named_model_set(size)}
        rec = r["record"]
        if rec["cube"] not in cubes[size]:
            raise ValueError(f"{files[r['key']]}: row {r['key']!r}: cube {rec['cube']!r} is not in the |M| = "
                             f"{size} set")
        try:
            transitions += episode_transitions(rec, cubes[size][rec["cube"]])
        except (KeyError, ValueError) as exc:  # a missing field, a node name or action the ATG does not have
            raise ValueError(f"{files[r['key']]}: row {r['key']!r}: {exc}") from None
    new_counts, tally = count_transitions(transitions)
    counts, costs, base_prov = {}, {}, {}
    if args.merge:
        base = read_learned(args.merge)
        counts = {a: dict(c) for a, c in base.counts.items()}
        costs = dict(base.costs)
        base_prov = base.provenance
    kept = sorted(set(counts) - set(new_counts))
    counts.update(new_counts)  # the episodes' counts replace a row; its mean duration (a trial's) stays
    prov = {"command": f"ubot learn-transitions --from-episodes {' '.join(args.from_episodes)}"
                       + (f" --merge {args.merge}" if args.merge else ""),
            "episodes": len(rows), "transitions": len(transitions), "by": dict(sorted(tally.items())),
            "methods": sorted({r["config"]["method"] for r in rows}),
            "policies": dict(sorted(Counter(_policy(r) for r in rows).items())),
            "seeds": sorted({r["key"].split("/")[0] for r in rows}),
            "code": sorted({str((r.get("code") or {}).get("describe")) for r in rows}),
            "outcomes_from": "the episodes' actions: start node from the poses, outcome from the camera's aspect "
                             "after the action (the poses' node where it saw none of the row's)",
            "rows_learned": sorted(new_counts), "rows_kept": kept}
    if args.merge:
        prov["merged_from"] = merged_runs(base_prov)
    path = write_learned(args.out, counts, {a: costs.get(a) for a in counts}, provenance=prov)
    print(f"{len(rows)} episodes, {len(transitions)} actions "
          f"({', '.join(f'{v} {k}' for k, v in sorted(tally.items()))}); {len(new_counts)} rows learned, "
          f"{len(kept)} kept; wrote {path}")
    return 0


def _policy(row: dict) -> str:
    """The policy that chose an episode's actions: ``random`` or ``abp/<planning model>``."""
    cfg = row["config"]
    return cfg["method"] if cfg["method"] == "random" else f"{cfg['method']}/{cfg.get('model', 'handbuilt')}"


def _outcomes_from(records: list[dict]) -> str:
    """How the records' outcomes were counted: ORBIT by the poses; a manual skill by the camera's
    aspect after it, by the poses where the camera saw no aspect of the row."""
    by = [r.get("outcome_from") for r in records if r.get("row") and r.get("ok")]
    if not by:
        return "ground-truth poses (node_of_view)"
    camera = sum(b == "camera" for b in by)
    return (f"camera aspect after the skill ({camera} of {len(by)}; the poses' nearest node "
            f"(node_of_view) for the other {len(by) - camera})")


def add_learn_parser(sub) -> None:
    p = sub.add_parser("learn-transitions", help="learn ARcube transition tables from physics trials (issue 13)",
                       description="Run seeded skill trials in the contact simulation and write the outcome "
                                   "distributions (Dirichlet posterior around the hand-built rows) as a file "
                                   "compile_arcube_set loads. orbit: 7 angles x square/diagonal start x --trials; "
                                   "manual: PUSH, LIFT, FLIP x uniform / face / edge insert x --trials (edge trials "
                                   "are run but not learned: the ATG models a face insert only).")
    p.add_argument("--skill", choices=("orbit", "manual"), default="orbit", help="skills to learn (default orbit)")
    p.add_argument("--trials", type=int, default=3, help="trials per configuration (default 3)")
    p.add_argument("--merge", metavar="FILE", help="keep the rows (counts, durations) of this learned file and add "
                                                    "the new ones (e.g. manual rows beside the committed ORBIT rows)")
    p.add_argument("--seed", type=int, default=0, help="base seed (default 0)")
    p.add_argument("--out", default=LEARN_DEFAULT_OUT, help=f"learned-table file (default {LEARN_DEFAULT_OUT})")
    p.add_argument("--records", metavar="FILE", help="also write every trial's record as JSON lines")
    p.add_argument("--from-episodes", metavar="FILE", nargs="+",
                   help="count every action of recognition sweeps' physical episodes (ubot sweep recognition: "
                        "start node from the poses, outcome from the camera's aspect after it) instead of "
                        "running skill trials; several files pool their episodes (one in two files counts "
                        "once); with --merge the rows they did not reach are kept")
    p.add_argument("--from-results", metavar="FILE",
                   help="count the trials of a sweep's results file instead of running them (ubot sweep "
                        "transitions for orbit, ubot sweep manual-transitions for manual: the same trials on "
                        "Dask workers, resumable)")
    p.set_defaults(func=cmd_learn)
