"""The multi-object scene (Sec. 5.3.3) as a sweep: one trial is one episode in the contact simulation.

Three ARcubes of the |M| = 30 set, drawn without replacement, stand on their own tables around
uBot-6's start (:func:`ubot.diagrams.physical_world.hub_scene`), each in a random start pose (24
orientations x 8 yaw bins, +-8 deg).  The robot surveys the scene into spatial hypotheses
(Sec. 4.3.2), keeps a belief per hypothesis (Eq. 4.8-4.9), and a policy picks a hypothesis and an
ORBIT / PUSH / LIFT / FLIP, travelling between the cubes in physics, until every hypothesis's
most probable object exceeds beta = 0.95 or ``max_actions`` have run.  The ABP compares the
actions of all hypotheses and takes the best (Sec. 4.3.2); random action selection
(:class:`~ubot.belief.sim.RandomPolicy`) picks a hypothesis uniformly, then an action as in the
single-object runs (Sec. 5.3.3: "three times as many actions to compete with").

Config and seeds as :mod:`ubot.sweep.recognition` (``method``, ``model``, ``max_actions``; the seed
from the trial index alone, so each method meets the same scene).  Record: the three cubes and
poses, per step the hypothesis, action, camera aspect, true cube and node, belief in the true
object and entropy; per hypothesis the truth and the identification; why the episode ended.
Wall time is ``volatile``.
"""

from __future__ import annotations

import math

import numpy as np

from .recognition import METHODS, MODELS, SIZE, YAW_JITTER_DEG, _planning_model, cells

DESCRIPTION = __doc__
DEFAULT_TRIALS = 10
CHUNK = 1  # tens of minutes per trial
SEED_FIELDS = ("size", "objects")
OBJECTS = 3
#: Table 5.3 (accuracy over all experiments, uBot-6, |M| = 30): ABP 100%, random 60%
THESIS_ACCURACY = {"abp": 1.0, "random": 0.6}


def add_arguments(parser) -> None:
    parser.add_argument("--methods", nargs="+", choices=METHODS, default=list(METHODS),
                        help="policies (default: abp random)")
    parser.add_argument("--models", nargs="+", choices=MODELS, default=["handbuilt"],
                        help="planning models for the ABP (default: handbuilt)")
    parser.add_argument("--max-actions", type=int, default=18,
                        help="actions before an episode stops, over all three objects (default 18)")


def configs(args) -> list[dict]:
    if not 1 <= args.max_actions <= 60:
        raise ValueError(f"--max-actions = {args.max_actions} must be in 1..60")
    return [{"size": SIZE, "objects": OBJECTS, "method": method, "model": model, "max_actions": int(args.max_actions)}
            for method in args.methods for model in (args.models if method == "abp" else ["handbuilt"])]


def scene_draw(seed: int, objects: int = OBJECTS) -> dict:
    """The trial's cubes and their start poses, from its seed alone (shared by every method)."""
    rng = np.random.default_rng(np.random.SeedSequence(seed).spawn(1)[0])
    cubes = [int(i) for i in rng.choice(SIZE, size=objects, replace=False)]
    poses = [(int(rng.integers(24)), 45.0 * int(rng.integers(8)) + float(rng.uniform(-YAW_JITTER_DEG, YAW_JITTER_DEG)))
             for _ in cubes]
    return {"cubes": cubes, "rotations": [r for r, _ in poses], "yaw_deg": [y for _, y in poses]}


def trial(config: dict, seed: int) -> dict:
    from ..belief.abp import ActiveBeliefPlanner
    from ..belief.arcube import named_model_set
    from ..belief.sim import RandomPolicy
    from ..diagrams.physical_world import hub_scene, run_physical_recognition

    method, model_name, max_actions = config["method"], config["model"], int(config["max_actions"])
    if method not in METHODS:
        raise ValueError(f"multi-object config 'method' = {method!r}: choose one of {METHODS}")
    _, learned = _planning_model(model_name)
    cubes = named_model_set(SIZE)
    draw = scene_draw(seed, int(config.get("objects", OBJECTS)))
    chosen = [cubes[i] for i in draw["cubes"]]
    policy_rng = np.random.default_rng(np.random.SeedSequence(seed).spawn(2)[1])

    def factory(m, task):
        return RandomPolicy(m, policy_rng) if method == "random" else ActiveBeliefPlanner(m, task)

    scene = hub_scene(chosen, list(zip(draw["rotations"], [math.radians(y) for y in draw["yaw_deg"]])))
    ep = run_physical_recognition(cubes=cubes, planner_factory=factory, max_actions=max_actions,
                                  max_time=120.0 * max_actions, learned=learned, **scene)
    steps = ep.steps
    per = {str(h): {"truth": ep.truth[h], "identified": ep.identified[h], "object_belief": ep.object_belief.get(h),
                    "correct": ep.truth[h] is not None and ep.truth[h] == ep.identified[h]} for h in sorted(ep.truth)}
    return {"cubes": [c.name for c in chosen], "rotations": draw["rotations"], "yaw_deg": draw["yaw_deg"],
            "hypotheses": per, "n_actions": len([s for s in steps if s.sequence > 0]),
            "steps": [{"hypothesis": s.hypothesis, "action": s.action, "camera": s.camera_aspect,
                       "true_object": s.true_object, "truth": s.true_node, "belief": s.object_belief,
                       "entropy": s.entropy, "t": s.sim_time} for s in steps],
            "accuracy": float(np.mean([v["correct"] for v in per.values()])) if per else 0.0,
            "all_correct": bool(ep.success), "reason": ep.reason, "failed": ep.failed,
            "sim_time_s": float(ep.sim_time), "volatile": {"wall_s": float(ep.wall_time)}}


def plot(rows: list[dict], path) -> dict:
    """Per method: each hypothesis's belief in its true object over the episode's actions."""
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from .figures import save_figure

    groups = cells(rows)
    if not groups:
        raise ValueError("multi-object plot: the results file has no rows")
    fig, axes = plt.subplots(1, len(groups), figsize=(5.5 * len(groups), 3.8), squeeze=False)
    for ax, (key, recs) in zip(axes[0], sorted(groups.items())):
        for r in recs:
            for h in r["hypotheses"]:
                pts = [(i, s["belief"]) for i, s in enumerate(s for s in r["steps"]) if str(s["hypothesis"]) == h]
                if pts:
                    x, y = zip(*pts)
                    ax.plot(x, y, "-", alpha=0.5, lw=1)
        ax.set_title(f"{key[0]} ({key[1]}), {len(recs)} scenes", fontsize=10)
        ax.set_xlabel("step of the episode (survey first)")
        ax.set_ylabel("belief in the true object")
        ax.set_ylim(-0.02, 1.02)
    fig.suptitle("Multi-object scene in the contact simulation (Sec. 5.3.3): one line per hypothesis", fontsize=10)
    fig.tight_layout()
    save_figure(fig, path)
    plt.close(fig)
    return {"episodes": sum(len(v) for v in groups.values())}
