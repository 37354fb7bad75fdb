"""Survival probability against push force (Sec. 3.2.4), LQR and MPC, uBot-6 and uBot-7.

One trial is one balance simulation in the full contact model
(:func:`ubot.diagrams.push_recovery.survives_push`): the robot starts balancing, tilted
by ``tilt_deg``, takes a forward push of ``force`` newtons for ``push_duration`` (0.1 s)
at the centre-of-mass height at ``t_push`` and must stay up and settle back within 5
degrees by ``recover`` (2 s) after it; ~2.3-2.8 s simulated.  The trial's seed draws
``t_push`` ~ U[0.3, 0.8] s and ``tilt_deg`` ~ U[-2, 2]; it derives from the trial index
alone, so every force, controller and robot meets the same timings and tilts (common
random numbers: differences between curves are the controllers', not the draws').
Survival is not monotone in the force (the bench's bisection found so), so the sweep
gives a curve; the logistic fit's force at 50% survival is a summary of it.
"""

from __future__ import annotations

import numpy as np

DESCRIPTION = __doc__
DEFAULT_TRIALS = 20
CHUNK = 1  # ~2 s trials
SEED_FIELDS = ()
VARIANTS = ("ubot6", "ubot7")
CONTROLLERS = ("lqr", "mpc")
FORCES = (100.0, 150.0, 200.0, 250.0, 300.0, 350.0, 400.0, 500.0, 600.0)  # [N], around all four thresholds
T_PUSH = (0.3, 0.8)  # [s]
TILT_DEG = (-2.0, 2.0)


def add_arguments(parser) -> None:
    parser.add_argument("--variants", nargs="+", choices=VARIANTS, default=list(VARIANTS), help="robots")
    parser.add_argument("--controllers", nargs="+", choices=CONTROLLERS, default=list(CONTROLLERS),
                        help="balancers")
    parser.add_argument("--forces", type=float, nargs="+", default=list(FORCES), metavar="N",
                        help="push forces [N] (default: 100 150 ... 400 500 600)")
    parser.add_argument("--push-duration", type=float, default=0.1, metavar="S", help="push length [s] (0.1)")
    parser.add_argument("--recover", type=float, default=2.0, metavar="S",
                        help="simulated time after the push [s] (default 2)")


def configs(args) -> list[dict]:
    from .spec import grid

    if any(not (f >= 0 and np.isfinite(f)) for f in args.forces):
        raise ValueError(f"--forces {args.forces}: forces are finite and >= 0 N")
    if not 0 < args.push_duration <= 1.0:
        raise ValueError(f"--push-duration = {args.push_duration} s must be in (0, 1]")
    if not 0.5 <= args.recover <= 10.0:
        raise ValueError(f"--recover = {args.recover} s must be in [0.5, 10]")
    return grid(variant=list(args.variants), controller=list(args.controllers),
                force=[float(f) for f in args.forces], push_duration=[float(args.push_duration)],
                recover=[float(args.recover)])


def draws(seed: int) -> tuple[float, float]:
    """(t_push [s], initial tilt [deg]) of a trial."""
    rng = np.random.default_rng(seed)
    return float(rng.uniform(*T_PUSH)), float(rng.uniform(*TILT_DEG))


def trial(config: dict, seed: int) -> dict:
    from ..diagrams.balancing import BalanceScenario
    from ..diagrams.push_recovery import survives_push

    t_push, tilt = draws(seed)
    base = BalanceScenario(config["variant"], config["controller"], initial_tilt_deg=tilt)
    r = survives_push(base, float(config["force"]), t_push=t_push, duration=float(config["push_duration"]),
                      recover=float(config["recover"]))
    return {"survived": bool(r.survived), "max_pitch_error_deg": float(r.max_pitch_error_deg),
            "t_push": t_push, "tilt_deg": tilt,
            "max_raw_torque_Nm": None if r.max_raw_torque is None else float(r.max_raw_torque)}


def curves(rows: list[dict]) -> dict:
    """(variant, controller) -> {"force": [...], "n": [...], "k": [...] survived, "fit": LogisticFit or None
    when every trial survived or every trial fell (the 50% force is outside the forces swept)}."""
    from .stats import logistic_f50

    cells: dict = {}
    for r in rows:
        c = r["config"]
        cells.setdefault((c["variant"], c["controller"]), {}).setdefault(float(c["force"]), []).append(
            bool(r["record"]["survived"]))
    out = {}
    for case, by_force in sorted(cells.items()):
        forces = sorted(by_force)
        xs = [f for f in forces for _ in by_force[f]]
        ys = [s for f in forces for s in by_force[f]]
        # a 50% force needs both outcomes in the data; otherwise it lies outside the swept forces
        fit = logistic_f50(xs, ys) if len(forces) >= 2 and 0 < sum(ys) < len(ys) else None
        out[case] = {"force": forces, "n": [len(by_force[f]) for f in forces],
                     "k": [sum(by_force[f]) for f in forces], "fit": fit}
    return out


def plot(rows: list[dict], path) -> dict:
    """One panel per robot: survival fraction against force per controller with Wilson
    95% bands, the logistic fit (dashed) and its force at 50% survival with a 95% CI."""
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from .figures import save_figure
    from .stats import wilson

    data = curves(rows)
    if not data:
        raise ValueError("push-survival plot: the results file has no rows")
    variants = [v for v in VARIANTS if any(c[0] == v for c in data)]
    colours = {"lqr": "#d62728", "mpc": "#1f77b4"}
    fig, axes = plt.subplots(1, len(variants), figsize=(6.2 * len(variants), 5.0), squeeze=False,
                             layout="constrained")
    figures = {}
    for ax, v in zip(axes[0], variants):
        for c in CONTROLLERS:
            d = data.get((v, c))
            if d is None:
                continue
            f = np.array(d["force"])
            p = np.array(d["k"]) / np.array(d["n"])
            band = np.array([wilson(k, n) for k, n in zip(d["k"], d["n"])])
            label = c.upper()
            ax.fill_between(f, band[:, 0], band[:, 1], color=colours[c], alpha=0.18, lw=0)
            ax.plot(f, p, "o-", color=colours[c], ms=4, label=f"{label} (n = {min(d['n'])}"
                    f"{'' if min(d['n']) == max(d['n']) else '-' + str(max(d['n']))} per force)")
            fit = d["fit"]
            if fit is not None:
                fine = np.linspace(f.min(), f.max(), 200)
                ax.plot(fine, fit(fine), "--", color=colours[c], lw=1)
                ax.errorbar([fit.f50], [0.5], xerr=[[fit.f50 - fit.lo], [fit.hi - fit.f50]], fmt="s",
                            color=colours[c], capsize=4, ms=5,
                            label=f"{label} 50%: {fit.f50:.0f} N [{fit.lo:.0f}, {fit.hi:.0f}]")
                figures[f"{v}_{c}_f50_N"] = fit.f50
        pushes = sorted({r["config"]["push_duration"] for r in rows if r["config"]["variant"] == v})
        ax.set_title(f"{'uBot-6' if v == 'ubot6' else 'uBot-7'}: {'/'.join(f'{d:g}' for d in pushes)} s forward "
                     "push at the COM height", fontsize=10)
        ax.set_xlabel("push force [N]")
        ax.set_ylabel("survival probability")
        ax.set_ylim(-0.03, 1.03)
        ax.grid(alpha=0.3)
        ax.legend(fontsize=8, loc="upper center", bbox_to_anchor=(0.5, -0.14), ncol=2, frameon=False)
    fig.suptitle("Push survival: fraction of seeded trials survived (Wilson 95% bands)\n"
                 "dashed: logistic fit; squares: its force at 50% survival with a profile-likelihood 95% CI",
                 fontsize=10)
    save_figure(fig, path)
    plt.close(fig)
    return figures
