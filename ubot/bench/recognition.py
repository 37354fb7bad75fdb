"""Table 5.2 in the contact simulation (Sec. 5.3.2; issue 14): the ABP against random action selection.

Runs the ``recognition`` sweep (:mod:`ubot.sweep.recognition`): per trial index one ARcube of the
|M| = 30 set, drawn at random (uniform and eccentric), in a random start pose, met by each
method and planning model in turn; uBot-6 sees it with its head camera (Algorithm 1) and
executes the chosen ORBIT / PUSH / LIFT / FLIP in physics until some object's posterior
exceeds 0.95 (Eq. 4.12, the robot's own test) or the action limit.  Columns as Table 5.2
(Obj. Bel and entropy mean +- std, actions, time = simulated action time + decision latency)
and Table 5.3 (accuracy: the true object most probable at the end), the thesis's rows beside
ours, and the symbolic world's ABP for the same cubes and start nodes.  An episode ended by a fall or a failed skill counts (its
belief is what it was); the failure column says how many.

The trials run on Dask (``--workers``, default 2) and stream into ``--results`` (JSON lines);
re-running the same command resumes from it, so a long table can be built in pieces.
Goals (issue 14): ABP accuracy 100%, ABP actions <= 0.5 x random, fewer ABP actions with the
learned model than with the hand-built one.
"""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np

from . import BenchResult

DESCRIPTION = __doc__
KEYS = {
    "trials": "episodes per (method, model)",
    "abp_accuracy": "ABP (hand-built model): fraction of episodes ending with the true object most probable",
    "random_accuracy": "random action selection: the same fraction",
    "abp_actions_mean": "ABP (hand-built): mean actions per episode (thesis Table 5.2: 4.1)",
    "random_actions_mean": "random: mean actions per episode (thesis: 8.7)",
    "actions_ratio": "abp_actions_mean / random_actions_mean (goal <= 0.5)",
    "abp_object_belief_mean": "ABP (hand-built): mean final posterior of the true object (thesis: 0.98)",
    "random_object_belief_mean": "random: mean final posterior of the true object (thesis: 0.48)",
    "abp_entropy_mean": "ABP (hand-built): mean final entropy over objects [nats] (thesis: 0.14)",
    "abp_time_mean_s": "ABP (hand-built): mean simulated episode time [s], actions + decisions (thesis: 680.6)",
    "random_time_mean_s": "random: mean simulated episode time [s] (thesis: 1149.1)",
    "abp_actions_mean_handbuilt": "ABP planning with the hand-built tables: mean actions (= abp_actions_mean)",
    "abp_actions_mean_learned": "ABP planning with the tables learned in physics: mean actions",
    "abp_accuracy_learned": "ABP with the learned tables: accuracy",
    "learned_minus_handbuilt_actions": "ABP actions with the learned tables minus with the hand-built ones, paired by "
                                       "trial (the same cube and start), mean over the pairs (goal < 0)",
    "learned_minus_handbuilt_p": "two-sided Wilcoxon signed-rank p of those paired differences (exact for small n; "
                                 "1 when every pair ties)",
    "symbolic_abp_actions_mean": "ABP in the symbolic world (AtgSimulator), same cubes, start nodes, hand-built model",
    "symbolic_abp_accuracy": "ABP in the symbolic world: accuracy",
    "failure_rate": "fraction of all episodes ended by a fall or a failed skill",
    "wall_s_per_trial": "mean wall time per physical episode [s]",
    "camera_agreement": "fraction of the observations after an action (all physical episodes) whose camera aspect "
                        "is the one the poses give (the ATG's observation assumption; no aspect counts as a miss; absent for "
                        "results from before it was logged)",
    "align_rate": "fraction of the observed manual actions after which the executive orbited onto the view of the "
                  "aspect it saw before observing (the cube turned part way; a drive back to the observing distance "
                  "alone is not counted)",
}
LEARNED_KEYS = {"abp_actions_mean_learned", "abp_accuracy_learned", "learned_minus_handbuilt_actions",
                "learned_minus_handbuilt_p"}


def optional_keys(args) -> set:
    step_keys = {"camera_agreement", "align_rate"}  # absent when no row logs its steps' true aspects and aligns
    return step_keys | (set() if "learned" in args.models and "abp" in args.methods else set(LEARNED_KEYS))


def add_arguments(parser) -> None:
    from ..sweep.recognition import add_arguments as sweep_arguments

    parser.add_argument("--trials", type=int, default=10, help="episodes per (method, model) (default 10, Table 5.2)")
    parser.add_argument("--seed", type=int, default=0, help="root seed (default 0)")
    parser.add_argument("--workers", type=int, default=2, help="local Dask workers (default 2; 0: serial)")
    parser.add_argument("--results", default="out/sweeps/recognition.jsonl", metavar="FILE",
                        help="results file; a re-run resumes from it (default out/sweeps/recognition.jsonl)")
    sweep_arguments(parser)


def _mean_std(x) -> tuple[float, float]:
    x = np.asarray(x, float)
    return float(x.mean()), float(x.std())


def _agreement(rows) -> tuple[float, float]:
    """(camera aspect = the poses' after an action, align orbit after a manual action): fractions over
    the observed steps of ``rows`` (a failed action's has no truth); nan without such steps.  Rows
    from before these were logged are skipped."""
    agree, aligned = [], []
    for r in rows:
        if "true_aspect" not in r or "aligned_deg" not in r:
            continue
        for action, cam, true, al in zip(r["actions"], r["camera"][1:], r["true_aspect"][1:], r["aligned_deg"][1:]):
            if not true:  # a step with nothing true beside it (a failed action) is not an observation
                continue
            agree.append(cam == true)
            if not action.startswith("ORBIT"):
                aligned.append(abs(al) > 0)
    return (float(np.mean(agree)) if agree else math.nan), (float(np.mean(aligned)) if aligned else math.nan)


def paired_actions(rows) -> tuple[float, float, int]:
    """(mean, Wilcoxon p, pairs) of the ABP's actions with the learned tables minus with the hand-built
    ones, paired by trial index: common random numbers give both the same cube and start pose, so the
    pair's difference is the model's alone.  ``(nan, nan, 0)`` without pairs."""
    from scipy.stats import wilcoxon

    by = {}
    for r in rows:
        if r["config"]["method"] == "abp":
            by.setdefault(r["trial"], {})[r["config"]["model"]] = r["record"]["n_actions"]
    d = np.array([p["learned"] - p["handbuilt"] for p in by.values() if {"learned", "handbuilt"} <= set(p)], float)
    if not len(d):
        return math.nan, math.nan, 0
    p = 1.0 if not np.any(d) else float(wilcoxon(d).pvalue)
    return float(d.mean()), p, len(d)


def run(args) -> BenchResult:
    from ..sweep import completed_rows
    from ..sweep.recognition import THESIS_ACCURACY, THESIS_TABLE_5_2, cells

    if "abp" not in args.methods or "random" not in args.methods:
        raise ValueError("bench recognition compares abp with random: --methods needs both")
    rows, report = completed_rows("recognition", args, Path(args.results), args.workers)
    groups = cells(rows)
    #: the cells the thesis has a row for (Table 5.2 ran the hand-built model), by their key prefix
    thesis_row = {("abp", "handbuilt"): "abp", ("random", "handbuilt"): "random"}
    columns = ["method", "model", "world", "n", "obj. bel", "entropy", "actions", "time [s]", "accuracy",
               "failed", "ended by"]
    table, fig = [], {}
    for key in [("abp", "handbuilt"), ("abp", "learned"), ("random", "handbuilt")]:
        recs = groups.get(key)
        if not recs:
            continue
        ob, h = _mean_std([r["object_belief"] for r in recs]), _mean_std([r["final_entropy"] for r in recs])
        acts = float(np.mean([r["n_actions"] for r in recs]))
        t = float(np.mean([r["sim_time_s"] for r in recs]))
        acc = float(np.mean([r["correct"] for r in recs]))
        failed = sum(bool(r["failed"]) for r in recs)
        reasons: dict = {}
        for r in recs:
            short = r["reason"].split(":")[0].split(" (")[0]
            reasons[short] = reasons.get(short, 0) + 1
        table.append([key[0], key[1], "physics", len(recs), f"{ob[0]:.2f} +- {ob[1]:.2f}", f"{h[0]:.2f} +- {h[1]:.2f}",
                      acts, t, acc, failed, ", ".join(f"{k} {v}" for k, v in sorted(reasons.items()))])
        prefix = thesis_row.get(key)
        if prefix:
            fig.update({f"{prefix}_accuracy": acc, f"{prefix}_actions_mean": acts, f"{prefix}_time_mean_s": t,
                        f"{prefix}_object_belief_mean": ob[0]})
            if prefix == "abp":
                fig["abp_entropy_mean"] = h[0]
                fig["abp_actions_mean_handbuilt"] = acts
        if key == ("abp", "learned"):
            fig["abp_actions_mean_learned"], fig["abp_accuracy_learned"] = acts, acc
        if prefix:
            m = prefix
            th = THESIS_TABLE_5_2[m]
            table.append([m, "handbuilt", "thesis robot", 10, f"{th[0]:.2f} +- {th[1]:.2f}",
                          f"{th[2]:.2f} +- {th[3]:.2f}", th[4], th[5], THESIS_ACCURACY[m], "", "Table 5.2 / 5.3"])
        if key[0] == "abp":
            sym = [r["symbolic"] for r in recs if r.get("symbolic")]
            if sym:
                sob = _mean_std([s["object_belief"] for s in sym])
                sa = float(np.mean([s["actions"] for s in sym]))
                sacc = float(np.mean([s["correct"] for s in sym]))
                table.append(["abp", key[1], "symbolic", len(sym), f"{sob[0]:.2f} +- {sob[1]:.2f}", "", sa,
                              float(np.mean([s["action_time_s"] for s in sym])), sacc, 0, "same cubes, start nodes"])
                if key == ("abp", "handbuilt"):
                    fig["symbolic_abp_actions_mean"], fig["symbolic_abp_accuracy"] = sa, sacc
    every = [r for recs in groups.values() for r in recs]
    fig["trials"] = float(args.trials)
    fig["actions_ratio"] = fig["abp_actions_mean"] / max(fig["random_actions_mean"], 1e-9)
    fig["failure_rate"] = float(np.mean([bool(r["failed"]) for r in every]))
    fig["wall_s_per_trial"] = float(np.mean([r["wall_s"] for r in rows]))
    agreement, align_rate = _agreement(every)
    fig.update({k: v for k, v in (("camera_agreement", agreement), ("align_rate", align_rate)) if math.isfinite(v)})
    notes = [f"actions ratio ABP / random {fig['actions_ratio']:.2f} (goal <= 0.5; thesis 4.1 / 8.7 = 0.47)",
             f"camera aspect = the poses' after {fig['camera_agreement']:.0%} of the actions; align orbit after "
             f"{fig['align_rate']:.0%} of the manual actions",
             f"{report.summary()}",
             f"Fig. 5.4 roll-outs: ubot plot recognition --results {args.results}"]
    diff, p, pairs = paired_actions(rows)
    if pairs:
        fig["learned_minus_handbuilt_actions"], fig["learned_minus_handbuilt_p"] = diff, p
        notes.insert(1, f"ABP actions: learned model {fig['abp_actions_mean_learned']:.2f}, hand-built "
                        f"{fig['abp_actions_mean_handbuilt']:.2f} (goal: learned fewer); paired by trial "
                        f"{diff:+.2f} over {pairs} pairs (Wilcoxon p = {p:.2f})")
    return BenchResult(columns, table, fig, notes)
