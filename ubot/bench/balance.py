"""Balancing: LQR vs MPC in the loop of the full 3D contact simulation (Sec. 3.2.4).

For each robot and controller: the real-time factor of a 5 s drive (0.5 m/s) with the
controller in the loop, the MPC's solve times, the settle time after a 5 degree tilt,
the drift while both arms swing forward-horizontal in 1 s (with and without the COM
compensator), and the largest 0.1 s push at the centre-of-mass height survived under
the same torque limits (Table 3.2) as the force at 50% survival: a logistic fit with a 95%
profile-likelihood interval over a small ``push-survival`` sweep (``--survival-forces`` x
``--survival-trials`` seeded push timings and tilts, on ``--workers`` local Dask workers),
or over the rows of a full ``ubot sweep push-survival`` file (``--survival-results``).
Survival is not monotone in the force, so a bisection's single answer is not trusted.
Baseline: the LQR.  Goals: MPC / LQR 50% force >= 1.2 and the MPC loop at least 2x faster
than real time.
"""

from __future__ import annotations

from tqdm import tqdm

from ..argtypes import finite_float
from . import BenchResult

DESCRIPTION = __doc__
VARIANTS = ("ubot6", "ubot7")
CONTROLLERS = ("lqr", "mpc")
KEYS = {}
for _v in VARIANTS:
    for _c in CONTROLLERS:
        KEYS[f"{_v}_{_c}_rtf"] = f"{_v}, {_c}: real-time factor of a 5 s drive with the controller in the loop"
        KEYS[f"{_v}_{_c}_push_N"] = f"{_v}, {_c}: 0.1 s push at the COM height survived half the time [N] (logistic fit)"
        KEYS[f"{_v}_{_c}_push_lo_N"] = f"{_v}, {_c}: lower end of its 95% confidence interval [N]"
        KEYS[f"{_v}_{_c}_push_hi_N"] = f"{_v}, {_c}: upper end of its 95% confidence interval [N]"
        KEYS[f"{_v}_{_c}_push_trials"] = f"{_v}, {_c}: push trials the fit is made from"
        KEYS[f"{_v}_{_c}_settle_s"] = f"{_v}, {_c}: time until |pitch error| stays < 0.5 deg after a 5 deg tilt [s]"
        KEYS[f"{_v}_{_c}_arm_drift_m"] = f"{_v}, {_c}: drift while both arms swing forward in 1 s, compensated [m]"
        KEYS[f"{_v}_{_c}_arm_drift_uncompensated_m"] = f"{_v}, {_c}: the same drift without the COM compensator [m]"
    KEYS[f"{_v}_mpc_solve_median_ms"] = f"{_v}: median OSQP solve time per MPC step [ms]"
    KEYS[f"{_v}_mpc_solve_p99_ms"] = f"{_v}: 99th percentile OSQP solve time per MPC step [ms]"
    KEYS[f"{_v}_mpc_max_raw_torque_Nm"] = f"{_v}: largest |torque| the MPC's QP returned in the push trials [N m]"
    KEYS[f"{_v}_push_ratio"] = f"{_v}: MPC / LQR force at 50% survival (goal >= 1.2)"


SURVIVAL_FORCES = (100.0, 200.0, 300.0, 400.0, 500.0, 600.0)


def add_arguments(parser) -> None:
    parser.add_argument("--survival-forces", type=finite_float(0.0, lo_open=True, what="--survival-forces"), nargs="+",
                        default=list(SURVIVAL_FORCES), metavar="N",
                        help="push forces of the survival sweep [N] (default: 100 200 ... 600)")
    parser.add_argument("--survival-trials", type=int, default=4,
                        help="seeded pushes per force and case (default 4)")
    parser.add_argument("--survival-results", metavar="FILE",
                        help="fit the rows of this 'ubot sweep push-survival' file instead of running a sweep")
    parser.add_argument("--workers", type=int, default=None,
                        help="local Dask workers for the survival sweep (default: CPUs; 0: serial)")
    parser.add_argument("--seed", type=int, default=0, help="root seed of the survival sweep (default 0)")


def survival_rows(args) -> list[dict]:
    """The push-survival rows the 50% forces are fitted to (a sweep, or a results file)."""
    import argparse
    import tempfile
    from pathlib import Path

    from ..sweep import push_survival, read_rows, run_sweep, specs_for

    if args.survival_results:
        rows = [r for r in read_rows(args.survival_results, sweep="push-survival")
                if r["config"]["push_duration"] == 0.1]
        missing = sorted({(v, c) for v in VARIANTS for c in CONTROLLERS}
                         - {(r["config"]["variant"], r["config"]["controller"]) for r in rows})
        if missing:
            raise ValueError(f"--survival-results {args.survival_results}: no 0.1 s push rows for {missing}")
        return rows
    if args.survival_trials < 1 or len(args.survival_forces) < 2:
        raise ValueError(f"--survival-trials ({args.survival_trials}) must be >= 1 and --survival-forces "
                         f"({args.survival_forces}) at least two forces")
    ns = argparse.Namespace(trials=args.survival_trials, seed=args.seed, variants=list(VARIANTS),
                            controllers=list(CONTROLLERS), forces=list(args.survival_forces), push_duration=0.1,
                            recover=2.0)
    with tempfile.TemporaryDirectory(prefix="ubot-bench-balance-") as tmp:
        path = Path(tmp) / "push-survival.jsonl"
        report = run_sweep("push-survival", specs_for("push-survival", ns), path, workers=args.workers,
                           chunk=push_survival.CHUNK)
        if not report.complete:
            raise RuntimeError(f"bench balance: the survival sweep did not complete: {report.summary()}")
        return read_rows(path)


def run(args) -> BenchResult:
    from ..diagrams.balancing import BalanceScenario, simulate_balance
    from ..sweep.push_survival import curves

    survival = survival_rows(args)
    fits = curves(survival)
    figures, rows = {}, []
    cases = [(v, c) for v in VARIANTS for c in CONTROLLERS]
    for v, c in tqdm(cases, desc="bench balance", unit="case", leave=False):
        drive = simulate_balance(BalanceScenario(v, c, duration=5.0, commands=[(0.0, 0.0, 0.0), (0.5, 0.5, 0.0)]))
        tilt = simulate_balance(BalanceScenario(v, c, duration=3.0, initial_tilt_deg=5.0))
        arms = [(0.5, 0.35), (1.5, 1.5707963267948966)]
        for key, comp in (("arm_drift_m", True), ("arm_drift_uncompensated_m", False)):
            figures[f"{v}_{c}_{key}"] = simulate_balance(
                BalanceScenario(v, c, duration=4.0, arm_motion=arms, compensator=comp)).drift
        if (v, c) not in fits or fits[(v, c)]["fit"] is None:
            raise ValueError(f"bench balance: the survival trials of {v} {c} are all survived or all fallen; "
                             "widen --survival-forces so the 50% force lies inside them")
        fit = fits[(v, c)]["fit"]
        push = fit.f50
        figures[f"{v}_{c}_rtf"] = drive.real_time_factor
        figures[f"{v}_{c}_push_N"] = fit.f50
        figures[f"{v}_{c}_push_lo_N"] = fit.lo
        figures[f"{v}_{c}_push_hi_N"] = fit.hi
        figures[f"{v}_{c}_push_trials"] = float(fit.n)
        figures[f"{v}_{c}_settle_s"] = tilt.settle_time(0.5)
        median = p99 = float("nan")
        if c == "mpc":
            median = 1e3 * drive.controller_stats["solve_median_s"]
            p99 = 1e3 * drive.controller_stats["solve_p99_s"]
            figures[f"{v}_mpc_solve_median_ms"] = median
            figures[f"{v}_mpc_solve_p99_ms"] = p99
            figures[f"{v}_mpc_max_raw_torque_Nm"] = max(
                (r["record"]["max_raw_torque_Nm"] for r in survival if r["config"]["variant"] == v
                 and r["config"]["controller"] == "mpc" and r["record"]["max_raw_torque_Nm"] is not None),
                default=float("nan"))
        rows.append([v, c, drive.real_time_factor, tilt.settle_time(0.5),
                     f"{push:.0f} [{fit.lo:.0f}, {fit.hi:.0f}]", figures[f"{v}_{c}_arm_drift_m"],
                     figures[f"{v}_{c}_arm_drift_uncompensated_m"],
                     "-" if c == "lqr" else f"{median:.2f}", "-" if c == "lqr" else f"{p99:.2f}"])
    for v in VARIANTS:
        figures[f"{v}_push_ratio"] = figures[f"{v}_mpc_push_N"] / max(figures[f"{v}_lqr_push_N"], 1e-9)
    notes = [f"{v}: MPC / LQR force at 50% survival = {figures[f'{v}_push_ratio']:.2f} (goal >= 1.20); "
             f"MPC loop {figures[f'{v}_mpc_rtf']:.2f}x real time (goal >= 2); MPC max raw torque "
             f"{figures[f'{v}_mpc_max_raw_torque_Nm']:.4f} N m" for v in VARIANTS]
    notes.append(f"push: force at 50% survival [95% CI] from {len(survival)} seeded push trials (logistic fit)")
    return BenchResult(["variant", "controller", "real-time factor", "settle [s]", "50% push [N]", "arm drift [m]",
                        "arm drift, no comp. [m]", "solve median [ms]", "solve p99 [ms]"], rows, figures, notes)
