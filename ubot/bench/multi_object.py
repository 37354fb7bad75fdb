"""The multi-object scene in the contact simulation (Sec. 5.3.3; issue 14): the ABP against random action selection.

Runs the ``multi-object`` sweep (:mod:`ubot.sweep.multi_object`): per trial index three ARcubes of
the |M| = 30 set in random start poses around uBot-6's start; the robot surveys them into
hypotheses, and each method in turn chooses (hypothesis, action) until every hypothesis is
recognised (posterior > 0.95) or the action limit; the robot travels between the cubes in
physics.  Columns: per-object accuracy (Table 5.3's criterion, per hypothesis), scenes with all
three right, actions, simulated time, failures; the thesis's Table 5.3 accuracy beside ours (its
multi-object scene reports no action counts).  Goals (Sec. 5.3.3): the ABP identifies every
object; random does worse.

The trials run on Dask (``--workers``, default 2) and stream into ``--results``; a re-run resumes.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from . import BenchResult

DESCRIPTION = __doc__
KEYS = {
    "trials": "scenes per (method, model)",
    "abp_accuracy": "ABP (hand-built): fraction of hypotheses whose most probable object is the true cube",
    "random_accuracy": "random action selection: the same fraction (thesis Table 5.3, uBot-6: 0.6)",
    "abp_scene_success": "ABP: fraction of scenes with all three objects identified",
    "random_scene_success": "random: the same fraction",
    "abp_actions_mean": "ABP: mean actions per scene (all hypotheses)",
    "random_actions_mean": "random: mean actions per scene",
    "actions_ratio": "abp_actions_mean / random_actions_mean",
    "abp_time_mean_s": "ABP: mean simulated scene time [s] (survey, travels, actions, decisions)",
    "random_time_mean_s": "random: mean simulated scene time [s]",
    "failure_rate": "fraction of all scenes ended by a fall, a failed skill, a lost cube or a failed survey",
    "wall_s_per_trial": "mean wall time per scene [s]",
}


def add_arguments(parser) -> None:
    from ..sweep.multi_object import add_arguments as sweep_arguments

    parser.add_argument("--trials", type=int, default=10, help="scenes per (method, model) (default 10)")
    parser.add_argument("--seed", type=int, default=0, help="root seed (default 0)")
    parser.add_argument("--workers", type=int, default=2, help="local Dask workers (default 2; 0: serial)")
    parser.add_argument("--results", default="out/sweeps/multi_object.jsonl", metavar="FILE",
                        help="results file; a re-run resumes from it (default out/sweeps/multi_object.jsonl)")
    sweep_arguments(parser)


def run(args) -> BenchResult:
    from ..sweep import completed_rows
    from ..sweep.multi_object import THESIS_ACCURACY, cells

    if "abp" not in args.methods or "random" not in args.methods:
        raise ValueError("bench multi-object compares abp with random: --methods needs both")
    rows, report = completed_rows("multi-object", args, Path(args.results), args.workers)
    groups = cells(rows)
    columns = ["method", "model", "world", "scenes", "accuracy", "all three", "actions", "time [s]", "failed",
               "ended by"]
    table, fig = [], {}
    for key in sorted(groups):
        recs = groups[key]
        acc = float(np.mean([v["correct"] for r in recs for v in r["hypotheses"].values()] or [0.0]))
        scene = float(np.mean([r["all_correct"] for r in recs]))
        acts = float(np.mean([r["n_actions"] for r in recs]))
        t = float(np.mean([r["sim_time_s"] for r in recs]))
        failed = sum(bool(r["failed"]) for r in recs)
        reasons: dict = {}
        for r in recs:
            short = r["reason"].split(":")[0].split(" (")[0]
            reasons[short] = reasons.get(short, 0) + 1
        table.append([key[0], key[1], "physics", len(recs), acc, scene, acts, t, failed,
                      ", ".join(f"{k} {v}" for k, v in sorted(reasons.items()))])
        if key[1] == "handbuilt":
            m = key[0]
            fig.update({f"{m}_accuracy": acc, f"{m}_scene_success": scene, f"{m}_actions_mean": acts,
                        f"{m}_time_mean_s": t})
            table.append([m, "handbuilt", "thesis robot", "", THESIS_ACCURACY[m], "", "", "", "", "Table 5.3"])
    if "handbuilt" not in args.models:
        raise ValueError("bench multi-object compares the methods with the hand-built model: --models needs handbuilt")
    every = [r for recs in groups.values() for r in recs]
    fig["trials"] = float(args.trials)
    fig["actions_ratio"] = fig["abp_actions_mean"] / max(fig["random_actions_mean"], 1e-9)
    fig["failure_rate"] = float(np.mean([bool(r["failed"]) for r in every]))
    fig["wall_s_per_trial"] = float(np.mean([r["wall_s"] for r in rows]))
    notes = [f"actions ratio ABP / random {fig['actions_ratio']:.2f}", report.summary(),
             f"roll-outs: ubot plot multi-object --results {args.results}"]
    return BenchResult(columns, table, fig, notes)
