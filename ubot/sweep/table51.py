"""Table 5.1 as a sweep: one trial is one symbolic recognition episode (Sec. 5.3.1).

Config: model-set size |M| (30, 60, 120), method (``abp``: the greedy Active Belief
Planner; ``random``: uniform over the available actions), ``max_actions`` and the
model set's own seed.  The trial's seed picks the true object and start node and drives
the simulated world; it derives from (size, model_seed, index) only, so ABP and the
random policy meet the same object from the same start for each index (the pairing
of :func:`ubot.belief.sim.table_5_1`).  Record: actions, summed action cost [s],
the true object's final posterior, entropy over objects [nats], whether the true object
is the most probable.  Planning time is wall-clock, so it is kept under ``volatile``.
"""

from __future__ import annotations

from functools import lru_cache

import numpy as np

DESCRIPTION = __doc__
DEFAULT_TRIALS = 30
CHUNK = 32  # ~10 ms trials: up to 32 per Dask task (~0.3 s) keep the scheduler's share small
SEED_FIELDS = ("size", "model_seed")
SIZES = (30, 60, 120)
METHODS = ("random", "abp")
#: Table 5.1 of the thesis: mean actions per (|M|, method)
THESIS_ACTIONS = {(30, "random"): 14.2, (30, "abp"): 4.5, (60, "random"): 20.2, (60, "abp"): 5.1,
                  (120, "random"): 18.8, (120, "abp"): 5.9}


def add_arguments(parser) -> None:
    parser.add_argument("--sizes", type=int, nargs="+", default=list(SIZES), metavar="M",
                        help="model-set sizes |M| (default: 30 60 120)")
    parser.add_argument("--methods", nargs="+", choices=METHODS, default=list(METHODS),
                        help="policies (default: random abp)")
    parser.add_argument("--max-actions", type=int, default=30, help="actions before an episode stops (default 30)")
    parser.add_argument("--model-seed", type=int, default=0, help="seed of the model sets (default 0)")


def configs(args) -> list[dict]:
    from ..belief.arcube import NAMED_SETS
    from .spec import grid

    bad = [s for s in args.sizes if s not in NAMED_SETS]
    if bad:
        raise ValueError(f"--sizes {bad}: no named model set; named sizes are {sorted(NAMED_SETS)}")
    if args.max_actions < 1:
        raise ValueError(f"--max-actions = {args.max_actions} must be >= 1")
    return grid(size=list(args.sizes), method=list(args.methods), max_actions=[int(args.max_actions)],
                model_seed=[int(args.model_seed)])


@lru_cache(maxsize=8)
def _model(size: int, model_seed: int):
    from ..belief.arcube import compile_arcube_set, named_model_set

    return compile_arcube_set(named_model_set(size, seed=model_seed))


@lru_cache(maxsize=8)
def _task(size: int, model_seed: int):
    from ..belief.tasks import recognition

    return recognition(_model(size, model_seed))


def warm(configs: list[dict]) -> None:
    for c in configs:
        _task(c["size"], c["model_seed"])


def trial(config: dict, seed: int) -> dict:
    from ..belief.abp import ActiveBeliefPlanner
    from ..belief.sim import RandomPolicy, run_recognition_episode

    size, model_seed, method = int(config["size"]), int(config["model_seed"]), config["method"]
    if method not in METHODS:
        raise ValueError(f"table51 config 'method' = {method!r}: choose one of {METHODS}")
    model = _model(size, model_seed)
    pick, world, policy_rng = (np.random.default_rng(s) for s in np.random.SeedSequence(seed).spawn(3))
    obj = int(pick.integers(model.n_objects))
    nodes = model.nodes_of(obj)
    start = int(pick.integers(nodes.stop - nodes.start))
    policy = (RandomPolicy(model, policy_rng) if method == "random"
              else ActiveBeliefPlanner(model, _task(size, model_seed)))
    r = run_recognition_episode(model, policy, obj, start, world, max_actions=int(config["max_actions"]))
    return {"true_object": obj, "start_node": start, "actions": int(r.actions), "action_time_s": float(r.action_time),
            "object_belief": float(r.object_belief), "entropy": float(r.entropy), "correct": bool(r.correct),
            "volatile": {"planning_s": float(r.planning_time),
                         "planning_max_s": float(max(r.planning_times, default=0.0))}}


def summary(rows: list[dict]) -> list[dict]:
    """Per (size, method): n, and mean with 95% CI of actions, action time, belief, entropy; accuracy (Wilson)."""
    from .stats import bootstrap_mean, wilson

    cells: dict = {}
    for r in rows:
        cells.setdefault((r["config"]["size"], r["config"]["method"]), []).append(r["record"])
    out = []
    for (size, method), recs in sorted(cells.items()):
        row = {"size": size, "method": method, "n": len(recs)}
        for k in ("actions", "action_time_s", "object_belief", "entropy"):
            row[k] = bootstrap_mean([x[k] for x in recs])
        k = sum(bool(x["correct"]) for x in recs)
        row["accuracy"] = (k / len(recs), *wilson(k, len(recs)))
        out.append(row)
    return out


def plot(rows: list[dict], path) -> dict:
    """Table 5.1 as grouped bars (95% CIs): actions, final true-object belief, entropy,
    accuracy; the thesis's mean actions as black diamonds."""
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from .figures import save_figure

    table = summary(rows)
    if not table:
        raise ValueError("table51 plot: the results file has no rows")
    sizes = sorted({r["size"] for r in table})
    methods = [m for m in METHODS if any(r["method"] == m for r in table)]
    colours = {"random": "#999999", "abp": "#1f77b4"}
    panels = [("actions", "actions per episode"), ("object_belief", "true object's final posterior"),
              ("entropy", "entropy over objects [nats]"), ("accuracy", "accuracy (true object most probable)")]
    fig, axes = plt.subplots(1, 4, figsize=(15, 3.8))
    width = 0.8 / len(methods)
    for ax, (k, label) in zip(axes, panels):
        for j, m in enumerate(methods):
            xs, ys, err = [], [], [[], []]
            for i, s in enumerate(sizes):
                cell = next((r for r in table if r["size"] == s and r["method"] == m), None)
                if cell is None:
                    continue
                mean, lo, hi = cell[k]
                xs.append(i + (j - (len(methods) - 1) / 2) * width)
                ys.append(mean)
                err[0].append(mean - lo)
                err[1].append(hi - mean)
            ax.bar(xs, ys, width, yerr=err, capsize=3, color=colours[m], label=m.upper() if m == "abp" else m)
            if k == "actions":
                th = [(x, THESIS_ACTIONS[(s, m)]) for x, s in zip(xs, sizes) if (s, m) in THESIS_ACTIONS]
                if th:
                    ax.plot(*zip(*th), "kD", ms=5, label="thesis Table 5.1 (mean)" if j == len(methods) - 1 else None)
        ax.set_xticks(range(len(sizes)), [f"|M| = {s}" for s in sizes])
        ax.set_title(label, fontsize=10)
        if k in ("object_belief", "accuracy"):
            ax.set_ylim(0, 1.05)
        ax.grid(axis="y", alpha=0.3)
    handles, labels = axes[0].get_legend_handles_labels()
    fig.legend(handles, labels, loc="lower center", ncol=len(labels), fontsize=9, frameon=False)
    n = sorted({r["n"] for r in table})
    fig.suptitle(f"Table 5.1: symbolic recognition, {n[0] if len(n) == 1 else f'{n[0]}-{n[-1]}'} episodes per bar "
                 "(mean, 95% bootstrap CI; accuracy: Wilson 95%)", fontsize=11)
    fig.tight_layout(rect=(0, 0.06, 1, 1))
    save_figure(fig, path)
    plt.close(fig)
    return {"cells": len(table)}

