"""Balancing: LQR vs MPC in the loop of the full 3D contact simulation (Sec. 3.2.4).

For each robot and controller: the real-time factor of a 5 s drive (0.5 m/s) with the
controller in the loop, the MPC's solve times, the settle time after a 5 degree tilt,
the drift while both arms swing forward-horizontal in 1 s (with and without the COM
compensator), and the largest 0.1 s push at the centre-of-mass height survived under
the same torque limits (Table 3.2), found by bisection.  Baseline: the LQR.  Goals: MPC push / LQR push
>= 1.2 and the MPC loop at least 2x faster than real time.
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
        KEYS[f"{_v}_{_c}_push_N"] = f"{_v}, {_c}: largest 0.1 s push at the COM height survived [N]"
        KEYS[f"{_v}_{_c}_settle_s"] = f"{_v}, {_c}: time until |pitch error| stays < 0.5 deg after a 5 deg tilt [s]"
        KEYS[f"{_v}_{_c}_arm_drift_m"] = f"{_v}, {_c}: drift while both arms swing forward in 1 s, compensated [m]"
        KEYS[f"{_v}_{_c}_arm_drift_uncompensated_m"] = f"{_v}, {_c}: the same drift without the COM compensator [m]"
    KEYS[f"{_v}_mpc_solve_median_ms"] = f"{_v}: median OSQP solve time per MPC step [ms]"
    KEYS[f"{_v}_mpc_solve_p99_ms"] = f"{_v}: 99th percentile OSQP solve time per MPC step [ms]"
    KEYS[f"{_v}_mpc_max_raw_torque_Nm"] = f"{_v}: largest |torque| the MPC's QP returned in the push trials [N m]"
    KEYS[f"{_v}_push_ratio"] = f"{_v}: MPC push / LQR push (goal >= 1.2)"


def add_arguments(parser) -> None:
    parser.add_argument("--push-max", type=finite_float(0.0, lo_open=True, what="--push-max"), default=1000.0,
                        help="upper end of the push bisection [N]")
    parser.add_argument("--push-tol", type=finite_float(0.0, lo_open=True, what="--push-tol"), default=2.0,
                        help="bisection tolerance [N]")


def run(args) -> BenchResult:
    from ..diagrams.balancing import BalanceScenario, simulate_balance
    from ..diagrams.push_recovery import largest_push

    if not args.push_max > args.push_tol > 0:
        raise ValueError(f"--push-max ({args.push_max}) must exceed --push-tol ({args.push_tol}) > 0")
    figures, rows = {}, []
    cases = [(v, c) for v in VARIANTS for c in CONTROLLERS]
    for v, c in tqdm(cases, desc="bench balance", unit="case", leave=False):
        drive = simulate_balance(BalanceScenario(v, c, duration=5.0, commands=[(0.0, 0.0, 0.0), (0.5, 0.5, 0.0)]))
        tilt = simulate_balance(BalanceScenario(v, c, duration=3.0, initial_tilt_deg=5.0))
        arms = [(0.5, 0.35), (1.5, 1.5707963267948966)]
        for key, comp in (("arm_drift_m", True), ("arm_drift_uncompensated_m", False)):
            figures[f"{v}_{c}_{key}"] = simulate_balance(
                BalanceScenario(v, c, duration=4.0, arm_motion=arms, compensator=comp)).drift
        push, trials = largest_push(BalanceScenario(v, c), hi=args.push_max, tol=args.push_tol)
        figures[f"{v}_{c}_rtf"] = drive.real_time_factor
        figures[f"{v}_{c}_push_N"] = push
        figures[f"{v}_{c}_settle_s"] = tilt.settle_time(0.5)
        median = p99 = float("nan")
        if c == "mpc":
            median = 1e3 * drive.controller_stats["solve_median_s"]
            p99 = 1e3 * drive.controller_stats["solve_p99_s"]
            figures[f"{v}_mpc_solve_median_ms"] = median
            figures[f"{v}_mpc_solve_p99_ms"] = p99
            figures[f"{v}_mpc_max_raw_torque_Nm"] = max(t.max_raw_torque for t in trials)
        rows.append([v, c, drive.real_time_factor, tilt.settle_time(0.5), push, figures[f"{v}_{c}_arm_drift_m"],
                     figures[f"{v}_{c}_arm_drift_uncompensated_m"],
                     "-" if c == "lqr" else f"{median:.2f}", "-" if c == "lqr" else f"{p99:.2f}"])
    for v in VARIANTS:
        figures[f"{v}_push_ratio"] = figures[f"{v}_mpc_push_N"] / max(figures[f"{v}_lqr_push_N"], 1e-9)
    notes = [f"{v}: MPC / LQR surviving push = {figures[f'{v}_push_ratio']:.2f} (goal >= 1.20); "
             f"MPC loop {figures[f'{v}_mpc_rtf']:.2f}x real time (goal >= 2); MPC max raw torque "
             f"{figures[f'{v}_mpc_max_raw_torque_Nm']:.4f} N m" for v in VARIANTS]
    return BenchResult(["variant", "controller", "real-time factor", "settle [s]", "push [N]", "arm drift [m]",
                        "arm drift, no comp. [m]", "solve median [ms]", "solve p99 [ms]"], rows, figures, notes)
