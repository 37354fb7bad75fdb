"""Active Belief Planner on the ARcube domain (Sec. 5.3, Table 5.1).

Planning time per greedy decision (recognition task, entropy over objects) after the
first observation, for |M| = 30, 120, 1,000, 10,000 and 100,000 (thesis, |M| = 120: 0.5 s
mean, 1.5 s worst; goals here: |M| = 120 under 5 ms median, 10,000 under 20 ms, 100,000
under 500 ms within 4 GiB), with the planner's default kernel and -- for the sizes up to
``--reference-max`` -- the reference kernel in the same run (the structured kernel decides as
the reference does, see ``ubot.belief.abp``; both are timed on the same beliefs).  Building
each model set (drawing the cubes, compiling, the structured kernel's tables) is timed too.
Then Table 5.1 for |M| = 30, 60, 120: random action selection against the ABP on the same N
trials (random object and start node, at most 30 actions, stop when the true object's
posterior exceeds 0.95).  Goal: ABP under half the random policy's actions at 100%
accuracy.  Seeded and reproducible.  Times are wall clock (``time.perf_counter``).
"""

from __future__ import annotations

import resource
import time
import tracemalloc

import numpy as np
from tqdm import tqdm

from ..argtypes import positive_int
from . import BenchResult

DESCRIPTION = __doc__
PLAN_SIZES = (30, 120, 1000, 10000, 100000)
TABLE_SIZES = (30, 60, 120)
THESIS_T51 = {(30, "random"): 14.2, (30, "abp"): 4.5, (60, "random"): 20.2, (60, "abp"): 5.1,
              (120, "random"): 18.8, (120, "abp"): 5.9}  # Table 5.1 actions
KEYS = {}
for _s in PLAN_SIZES:
    KEYS[f"plan_{_s}_median_ms"] = f"|M| = {_s}: median planning time per greedy decision [ms]"
    KEYS[f"plan_{_s}_max_ms"] = f"|M| = {_s}: worst planning time per greedy decision [ms]"
    KEYS[f"plan_{_s}_reference_median_ms"] = f"|M| = {_s}: the same, reference kernel (up to --reference-max)"
    KEYS[f"plan_{_s}_peak_mib"] = f"|M| = {_s}: peak memory allocated during one decision (tracemalloc) [MiB]"
    KEYS[f"model_{_s}_build_s"] = f"|M| = {_s}: time to draw, compile and tabulate the model set [s]"
for _s in TABLE_SIZES:
    for _m in ("random", "abp"):
        for _k, _d in (("object_belief_mean", "true object's posterior, mean"), ("object_belief_std", "... std"),
                       ("entropy_mean", "entropy over objects [nats], mean"), ("entropy_std", "... std"),
                       ("actions_mean", "actions taken, mean"), ("time_mean", "action costs + planning [s], mean"),
                       ("accuracy", "fraction with the true object most probable (Table 5.3)")):
            KEYS[f"t51_{_s}_{_m}_{_k}"] = f"Table 5.1, |M| = {_s}, {_m}: {_d}"
    KEYS[f"t51_{_s}_actions_ratio"] = f"|M| = {_s}: ABP actions / random actions (goal < 0.5)"
KEYS["trials"] = "trials per (|M|, method)"
KEYS["plan_120_vs_thesis_mean"] = "thesis mean planning time at |M| = 120 (0.5 s) / our median"
KEYS["rss_peak_mib"] = "the bench process's peak resident memory, models included [MiB]"


def add_arguments(parser) -> None:
    parser.add_argument("--trials", type=positive_int, default=30,
                        help="Table 5.1 trials per |M| and method (default 30)")
    parser.add_argument("--decisions", type=positive_int, default=20, help="first-observation decisions timed per |M|")
    parser.add_argument("--seed", type=int, default=0, help="random seed (default 0)")
    parser.add_argument("--reference-max", type=int, default=10000,
                        help="time the reference kernel too for |M| up to this (default 10000)")


def optional_keys(args) -> set[str]:
    """The reference kernel is not timed above ``--reference-max``."""
    return {f"plan_{s}_reference_median_ms" for s in PLAN_SIZES if s > args.reference_max}


def run(args) -> BenchResult:
    from ..belief.abp import AbpConfig, ActiveBeliefPlanner
    from ..belief.arcube import compile_arcube_set, named_model_set
    from ..belief.belief import observation_update, uniform_prior
    from ..belief.sim import AtgSimulator, table_5_1
    from ..belief.tasks import recognition

    if args.trials < 1 or args.decisions < 1:
        raise ValueError(f"--trials ({args.trials}) and --decisions ({args.decisions}) must be >= 1")
    figures, rows = {"trials": float(args.trials)}, []
    models = {}
    for size in tqdm(PLAN_SIZES, desc="bench abp: planning time", leave=False):
        start = time.perf_counter()
        model = compile_arcube_set(named_model_set(size, seed=args.seed))
        model.family_shapes  # the structured kernel's tables, built once per model
        figures[f"model_{size}_build_s"] = time.perf_counter() - start
        if size in TABLE_SIZES:
            models[size] = model
        task = recognition(model)
        planners = {"": ActiveBeliefPlanner(model, task)}
        if size <= args.reference_max:
            planners["_reference"] = ActiveBeliefPlanner(model, task, AbpConfig(kernel="reference"))
        rng = np.random.default_rng([args.seed, size])
        times = {k: [] for k in planners}
        for _ in range(args.decisions):
            sim = AtgSimulator(model, int(rng.integers(model.n_objects)), int(rng.integers(48)), rng)
            b = observation_update(model, uniform_prior(model), sim.observe())
            for k, planner in planners.items():
                start = time.perf_counter()
                planner.plan(b)
                times[k].append(time.perf_counter() - start)
        tracemalloc.start()
        planners[""].plan(b)
        figures[f"plan_{size}_peak_mib"] = tracemalloc.get_traced_memory()[1] / 2**20
        tracemalloc.stop()
        figures[f"plan_{size}_median_ms"] = 1e3 * float(np.median(times[""]))
        figures[f"plan_{size}_max_ms"] = 1e3 * float(np.max(times[""]))
        if "_reference" in times:
            figures[f"plan_{size}_reference_median_ms"] = 1e3 * float(np.median(times["_reference"]))
        del model, planners
    figures["plan_120_vs_thesis_mean"] = 500.0 / figures["plan_120_median_ms"]
    with tqdm(total=2 * args.trials * len(TABLE_SIZES), desc="bench abp: Table 5.1", leave=False) as bar:
        table = table_5_1({s: models.get(s) or compile_arcube_set(named_model_set(s, seed=args.seed))
                           for s in TABLE_SIZES}, n_trials=args.trials, seed=args.seed, progress=bar.update)
    for r in table:
        s, m = r["size"], r["method"]
        for k in ("object_belief_mean", "object_belief_std", "entropy_mean", "entropy_std", "actions_mean",
                  "time_mean", "accuracy"):
            figures[f"t51_{s}_{m}_{k}"] = r[k]
        rows.append([f"Table 5.1 |M|={s}", m, f"{r['object_belief_mean']:.2f} +- {r['object_belief_std']:.2f}",
                     f"{r['entropy_mean']:.2f} +- {r['entropy_std']:.2f}", r["actions_mean"],
                     THESIS_T51[(s, m)], r["time_mean"], f"{100 * r['accuracy']:.0f}%"])
    for s in TABLE_SIZES:
        figures[f"t51_{s}_actions_ratio"] = figures[f"t51_{s}_abp_actions_mean"] / figures[f"t51_{s}_random_actions_mean"]
    figures["rss_peak_mib"] = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024  # Linux: KiB
    plan_rows = []
    for s in PLAN_SIZES:
        ref = figures.get(f"plan_{s}_reference_median_ms")
        plan_rows.append([f"planning |M|={s}", "abp (greedy)", f"{figures[f'plan_{s}_median_ms']:.2f} ms median",
                          f"{figures[f'plan_{s}_max_ms']:.2f} ms worst",
                          "-" if ref is None else f"reference {ref:.2f} ms", f"{figures[f'plan_{s}_peak_mib']:.0f} MiB",
                          f"build {figures[f'model_{s}_build_s']:.1f} s", "-"])
    notes = [f"|M| = {s}: ABP / random actions = {figures[f't51_{s}_actions_ratio']:.2f} (goal < 0.5), ABP accuracy "
             f"{100 * figures[f't51_{s}_abp_accuracy']:.0f}%" for s in TABLE_SIZES]
    notes.append(f"planning at |M| = 120 is {figures['plan_120_vs_thesis_mean']:.0f}x faster than the thesis's 0.5 s mean")
    notes.append(f"planning |M| = 10,000: {figures['plan_10000_median_ms']:.1f} ms median (goal <= 20 ms); |M| = 100,000: "
                 f"{figures['plan_100000_median_ms']:.0f} ms (goal <= 500 ms), process peak "
                 f"{figures['rss_peak_mib']:.0f} MiB (goal <= 4 GiB)")
    return BenchResult(["experiment", "method", "object belief", "entropy", "actions", "thesis actions",
                        "time [s]", "accuracy"], plan_rows + rows, figures, notes)
