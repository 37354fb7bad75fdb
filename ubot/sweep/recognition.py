"""Table 5.2 as a sweep: one trial is one recognition episode in the contact simulation (Sec. 5.3.2).

uBot-6 stands 1 m from one ARcube of the |M| = 30 set on a low table; its head camera's aspects
(Algorithm 1) update the belief (Eq. 4.8-4.9), and a policy picks ORBIT / PUSH / LIFT / FLIP,
which the skill controllers execute in physics, until some object's posterior exceeds
beta = 0.95 (Eq. 4.12: the robot's own test, not the truth) or ``max_actions`` have run.

Config: ``method`` (``abp``: the greedy Active Belief Planner, alpha = 0.1; ``random``: uniform
over the actions available at the likely aspect nodes, Sec. 5.3.1; both only among the actions
the robot can execute from where it stands, Algorithm 2 lines 21-23: its memory of the cube's
table rules some out, :mod:`ubot.systems.table_feasibility`), ``model`` (the planning
model's transition tables: ``handbuilt``, the thesis's, or ``learned``, the committed tables
measured in physics by ``ubot learn-transitions``), ``max_actions``.  The trial's seed derives
from the trial index alone, so every method and model meets the same cube in the same start
pose for each index (common random numbers).  The cube is drawn uniformly from the 30 (uniform
and eccentric), the start pose from the 24 upright orientations x 8 yaw bins (45 deg apart,
+-8 deg jitter).

Record: the cube, its start node (from the poses), per step the action, the camera's aspect
(what the planner was given), the true node and the true object's belief and entropy, the actions
(per face: ``FLIP+90``) the table ruled out for the decision after it (``vetoed``: entry i for action i + 1); why the
episode ended (task done, action limit, robot fell, a skill's failure); whether the true object
is most probable at the end (Table 5.3's criterion).  Beside it the symbolic world's ABP episode
for the same cube, start node and model (``symbolic``).  Wall and planning times are
``volatile``.  ``ubot plot recognition`` draws the belief roll-outs (Fig. 5.4).
"""

from __future__ import annotations

import math
from functools import lru_cache

import numpy as np

DESCRIPTION = __doc__
DEFAULT_TRIALS = 10  # Table 5.2: 10 trials per method
CHUNK = 1  # minutes-long simulations
SEED_FIELDS = ("size",)
SIZE = 30
METHODS = ("abp", "random")
MODELS = ("handbuilt", "learned")
#: ``all``: PUSH / LIFT / FLIP on any of the four side faces (``FLIP+90``, Sec. 5.2.1); ``front``: on
#: the face in front only (the action set before session 18)
FACES = ("all", "front")
YAW_JITTER_DEG = 8.0
#: Table 5.2 (uBot-6, |M| = 30, alpha = 0.1): method -> (obj. belief mean, std, entropy mean, std, actions, time s)
THESIS_TABLE_5_2 = {"random": (0.48, 0.42, 0.98, 0.72, 8.7, 1149.1), "abp": (0.98, 0.04, 0.14, 0.21, 4.1, 680.6)}
#: Table 5.3: accuracy on uBot-6 (|M| = 30): ABP 10/10, random 6/10
THESIS_ACCURACY = {"abp": 1.0, "random": 0.6}


def add_arguments(parser) -> None:
    parser.add_argument("--methods", nargs="+", choices=METHODS, default=list(METHODS),
                        help="policies (default: abp random)")
    parser.add_argument("--models", nargs="+", choices=MODELS, default=list(MODELS),
                        help="planning models for the ABP (default: handbuilt learned); random always plans "
                             "nothing and updates with the hand-built model")
    parser.add_argument("--max-actions", type=int, default=10,
                        help="actions before an episode stops (default 10; Table 5.2's random mean was 8.7)")
    parser.add_argument("--faces", choices=FACES, default="all",
                        help="manual actions on every side face (all, the thesis's, Sec. 5.2.1; default) or on "
                             "the face in front only (front); the symbolic column the same")


def configs(args) -> list[dict]:
    if not 1 <= args.max_actions <= 30:
        raise ValueError(f"--max-actions = {args.max_actions} must be in 1..30")
    faces = getattr(args, "faces", "all")
    if faces not in FACES:
        raise ValueError(f"--faces = {faces!r}: choose one of {FACES}")
    out = []
    for method in args.methods:
        for model in (args.models if method == "abp" else ["handbuilt"]):
            out.append({"size": SIZE, "method": method, "model": model, "max_actions": int(args.max_actions),
                        "faces": faces})
    return out


@lru_cache(maxsize=2)
def _planning_model(model: str):
    from ..belief.arcube import compile_arcube_set, named_model_set
    from ..belief.learned import read_learned

    if model not in MODELS:
        raise ValueError(f"recognition config 'model' = {model!r}: choose one of {MODELS}")
    learned = read_learned(learned_path()) if model == "learned" else None
    return compile_arcube_set(named_model_set(SIZE), learned=learned), learned


def learned_path():
    from pathlib import Path

    return Path(__file__).resolve().parents[1] / "belief" / "data" / "learned_arcube.json"


def start_pose(seed: int) -> dict:
    """The trial's cube and start pose, from its seed alone (shared by every method and model)."""
    rng = np.random.default_rng(np.random.SeedSequence(seed).spawn(1)[0])
    cube = int(rng.integers(SIZE))
    rotation = int(rng.integers(24))
    yaw = 45.0 * int(rng.integers(8)) + float(rng.uniform(-YAW_JITTER_DEG, YAW_JITTER_DEG))
    return {"cube": cube, "rotation": rotation, "yaw_deg": yaw}


def _symbolic(model, task, cube_name: str, start_node: int, seed: int, max_actions: int,
              face_turns: bool = True) -> dict:
    """The same cube from the same node in the symbolic world (``AtgSimulator``), ABP, with the
    physical run's action set (``face_turns``)."""
    from ..belief.abp import ActiveBeliefPlanner
    from ..belief.sim import run_recognition_episode
    from ..diagrams.physical_world import BuiltSkillsPlanner

    obj = model.object_index(cube_name)
    rng = np.random.default_rng(np.random.SeedSequence(seed).spawn(3)[2])
    planner = BuiltSkillsPlanner(ActiveBeliefPlanner(model, task), built=("ORBIT", "PUSH", "LIFT", "FLIP"),
                                 face_turns=face_turns)
    r = run_recognition_episode(model, planner, obj, start_node, rng, max_actions=max_actions)
    return {"actions": int(r.actions), "action_time_s": float(r.action_time), "object_belief": float(r.object_belief),
            "correct": bool(r.correct)}


def trial(config: dict, seed: int) -> dict:
    from ..belief.arcube import named_model_set, node_from_name
    from ..belief.abp import ActiveBeliefPlanner
    from ..belief.sim import RandomPolicy
    from ..belief.tasks import recognition
    from ..diagrams.physical_world import run_physical_recognition

    method, model_name, max_actions = config["method"], config["model"], int(config["max_actions"])
    faces = config.get("faces", "all")
    if method not in METHODS:
        raise ValueError(f"recognition config 'method' = {method!r}: choose one of {METHODS}")
    if faces not in FACES:
        raise ValueError(f"recognition config 'faces' = {faces!r}: choose one of {FACES}")
    model, learned = _planning_model(model_name)
    cubes = named_model_set(SIZE)
    pose = start_pose(seed)
    cube = cubes[pose["cube"]]
    policy_rng = np.random.default_rng(np.random.SeedSequence(seed).spawn(2)[1])

    def factory(m, task):
        return RandomPolicy(m, policy_rng) if method == "random" else ActiveBeliefPlanner(m, task)

    ep = run_physical_recognition(cube, cubes, factory, max_actions=max_actions, cube_yaw=math.radians(pose["yaw_deg"]),
                                  cube_rotation=pose["rotation"], max_time=90.0 * max_actions, learned=learned,
                                  face_turns=faces == "all")
    steps = ep.steps
    start_node = node_from_name(steps[0].true_node) if steps else None
    symbolic = (_symbolic(model, recognition(model), cube.name, start_node, seed, max_actions, faces == "all")
                if method == "abp" and start_node is not None else None)
    return {"cube": cube.name, "cube_index": pose["cube"], "eccentric": cube.mass_face is not None,
            "rotation": pose["rotation"], "yaw_deg": pose["yaw_deg"], "start_node": steps[0].true_node if steps else None,
            "actions": [s.action for s in steps[1:]], "camera": [s.camera_aspect for s in steps],
            "truth": [s.true_node for s in steps], "true_aspect": [s.true_aspect for s in steps],
            "node_error_deg": [None if math.isnan(s.node_error_deg) else round(s.node_error_deg, 2) for s in steps],
            "aligned_deg": [round(s.aligned_deg, 2) for s in steps],
            "belief": [s.object_belief for s in steps],
            "entropy": [s.entropy for s in steps], "vetoed": [sorted(s.vetoed) for s in steps],
            "n_actions": max(len(steps) - 1, 0),
            "object_belief": steps[-1].object_belief if steps else 1.0 / SIZE,
            "final_entropy": steps[-1].entropy if steps else math.log(SIZE),
            "reason": ep.reason, "failed": ep.failed,
            "correct": bool(ep.success), "sim_time_s": float(ep.sim_time), "symbolic": symbolic,
            "volatile": {"wall_s": float(ep.wall_time)}}


def cells(rows: list[dict]) -> dict:
    """(method, model) -> records."""
    out: dict = {}
    for r in rows:
        out.setdefault((r["config"]["method"], r["config"]["model"]), []).append(r["record"])
    return out


def plot(rows: list[dict], path) -> dict:
    """Fig. 5.4 in physics: the true object's belief and the entropy over objects per action, each
    episode a thin line, the mean per method and model thick; eccentric and uniform cubes apart."""
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from ..diagrams.rollout_plot import label_rollout_axes
    from .figures import save_figure

    groups = cells(rows)
    if not groups:
        raise ValueError("recognition plot: the results file has no rows")
    colours = {("abp", "handbuilt"): "#1f77b4", ("abp", "learned"): "#2ca02c", ("random", "handbuilt"): "#d62728"}
    fig, (ax1, ax2) = plt.subplots(1, 2, figsize=(11, 4))
    for key, recs in sorted(groups.items()):
        colour = colours.get(key, "#555555")
        label = f"{key[0].upper() if key[0] == 'abp' else key[0]} ({key[1]})"
        n = max(len(r["belief"]) for r in recs)
        pad = np.full((len(recs), n), np.nan)
        padh = np.full((len(recs), n), np.nan)
        for i, r in enumerate(recs):
            b, h = np.array(r["belief"], float), np.array(r["entropy"], float)
            pad[i, :len(b)], pad[i, len(b):] = b, b[-1] if len(b) else np.nan  # a finished episode keeps its belief
            padh[i, :len(h)], padh[i, len(h):] = h, h[-1] if len(h) else np.nan
            style = "-" if r.get("eccentric") else ":"
            ax1.plot(range(len(b)), b, style, color=colour, alpha=0.25, lw=1)
            ax2.plot(range(len(h)), h, style, color=colour, alpha=0.25, lw=1)
        ax1.plot(range(n), np.nanmean(pad, axis=0), "o-", color=colour, lw=2.2, label=f"{label}, n = {len(recs)}")
        ax2.plot(range(n), np.nanmean(padh, axis=0), "o-", color=colour, lw=2.2, label=label)
    label_rollout_axes(ax1, ax2, legend_size=8)
    fig.suptitle("Fig. 5.4 in the contact simulation (|M| = 30; thin: episodes, solid eccentric, dotted uniform; "
                 "thick: mean)", fontsize=10)
    fig.tight_layout()
    save_figure(fig, path)
    plt.close(fig)
    return {"episodes": sum(len(v) for v in groups.values())}
