"""Learning ORBIT's transitions as a sweep: one trial is one ORBIT in the contact simulation.

The trials of ``ubot learn-transitions`` (``ubot.diagrams.skill_trials.orbit_trial``), one per task.

Config: the angle index k (ORBIT+45k, k = 1..7) and the start view (square / diagonal).  The
trial's seed picks the cube, its distance, start jitter and the floor friction.  Record: status,
the landing-bin offset d (-3..+4, None if the node left the orbit's circle), the simulated
duration, the aspect nodes from the poses and from the camera; wall time is ``volatile``.
``ubot plot transitions`` draws the outcome counts as a heat map beside the hand-built row.
"""

from __future__ import annotations

DESCRIPTION = __doc__
DEFAULT_TRIALS = 3
CHUNK = 1  # 10-30 s simulations
SEED_FIELDS = ("k", "view")


def add_arguments(parser) -> None:
    parser.add_argument("--angles", type=int, nargs="+", default=list(range(1, 8)), metavar="K",
                        help="orbit angles as multiples of 45 deg (default: 1 .. 7)")


def configs(args) -> list[dict]:
    from .spec import grid

    bad = [k for k in args.angles if not 1 <= k <= 7]
    if bad:
        raise ValueError(f"--angles {bad}: multiples of 45 deg in 1..7")
    return grid(k=[int(k) for k in args.angles], view=["square", "diagonal"])


def trial(config: dict, seed: int) -> dict:
    from ..diagrams.skill_trials import orbit_trial

    rec = orbit_trial(config, seed)
    rec["volatile"] = {"wall_s": rec.pop("wall_s")}
    rec.pop("seed", None)
    return rec


def plot(rows: list[dict], path) -> dict:
    """Counts of landing-bin offsets d per orbit angle (heat map), and the hand-built row."""
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    import numpy as np

    from ..belief.arcube import ORBIT_D
    from .figures import save_figure

    ks = sorted({r["config"]["k"] for r in rows})
    if not ks:
        raise ValueError("transitions plot: the results file has no rows")
    ds = list(range(-3, 5))
    M = np.zeros((len(ks), len(ds)))
    for r in rows:
        d = r["record"].get("offset")
        if r["record"].get("ok") and d is not None:
            M[ks.index(r["config"]["k"]), ds.index(d)] += 1
    P = M / np.maximum(M.sum(axis=1, keepdims=True), 1)
    fig, (ax, ax2) = plt.subplots(1, 2, figsize=(10, 3.6), gridspec_kw={"width_ratios": [3, 1.2]})
    im = ax.imshow(P, cmap="viridis", vmin=0, vmax=1, aspect="auto")
    for i in range(len(ks)):
        for j in range(len(ds)):
            if M[i, j]:
                ax.text(j, i, f"{int(M[i, j])}", ha="center", va="center", color="white" if P[i, j] < 0.6 else "black",
                        fontsize=8)
    ax.set_xticks(range(len(ds)), [f"{d:+d}" for d in ds])
    ax.set_yticks(range(len(ks)), [f"ORBIT+{45 * k}" for k in ks])
    ax.set_xlabel("landing bin relative to the commanded one (45 deg steps)")
    ax.set_title("measured in the contact simulation (counts; colour: fraction)", fontsize=10)
    fig.colorbar(im, ax=ax, fraction=0.04)
    ax2.bar(ds, [ORBIT_D[d] for d in ds], color="#999999")
    ax2.set_xticks(ds, [f"{d:+d}" for d in ds], fontsize=8)
    ax2.set_ylim(0, 1)
    ax2.set_title("hand-built row (every angle)", fontsize=10)
    fig.tight_layout()
    save_figure(fig, path)
    plt.close(fig)
    return {"angles": len(ks)}
