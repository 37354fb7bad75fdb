"""Fig. 3.18 as a sweep: uBot-6's smallest scooting turn radius against body height.

One trial is one height: the kinematic bound (:func:`ubot.systems.scooting.min_turn_radius`,
joint limits only) and the radius that holds in the contact simulation, bisected with
:func:`ubot.diagrams.turn_radius.driven_min_turn_radius` (5-9 scooting simulations of
3-12 s, ~10-20 s wall).  The trial's seed draws the scooting speed from U[0.3, 0.625] m/s
(0.625 m/s: the experiments' speed, Sec. 3.3.4), so repeated trials at one height show how
much the driven bound depends on it.  Record: both radii, the reason the next tighter
turn failed (which body touched the floor), the number of simulations.
"""

from __future__ import annotations

import math

import numpy as np

DESCRIPTION = __doc__
DEFAULT_TRIALS = 1
CHUNK = 1
SEED_FIELDS = ()  # every height meets the same speeds
HEIGHTS = tuple(round(0.24 + 0.02 * i, 2) for i in range(12))  # 0.24 ... 0.46 m (Fig. 3.18's range)
SPEED = (0.3, 0.625)  # [m/s]


def add_arguments(parser) -> None:
    parser.add_argument("--heights", type=float, nargs="+", default=list(HEIGHTS), metavar="H",
                        help="body heights [m] (default 0.24 0.26 ... 0.46)")
    parser.add_argument("--r-max", type=float, default=4.0, metavar="M",
                        help="largest radius tried [m] (default 4)")
    parser.add_argument("--tol", type=float, default=0.05, metavar="M", help="bisection tolerance [m] (0.05)")


def configs(args) -> list[dict]:
    from .spec import grid

    bad = [h for h in args.heights if not 0.2 <= h <= 0.5]
    if bad:
        raise ValueError(f"--heights {bad}: body heights of the 4-point elbow stance are in [0.2, 0.5] m")
    if not 0.5 <= args.r_max <= 20.0:
        raise ValueError(f"--r-max = {args.r_max} m must be in [0.5, 20]")
    if not 0.005 <= args.tol <= 1.0:
        raise ValueError(f"--tol = {args.tol} m must be in [0.005, 1]")
    return grid(body_height=[float(h) for h in args.heights], r_max=[float(args.r_max)], tol=[float(args.tol)])


def speed_of(seed: int) -> float:
    return float(np.random.default_rng(seed).uniform(*SPEED))


def trial(config: dict, seed: int) -> dict:
    from ..diagrams.turn_radius import driven_min_turn_radius
    from ..plant.build import make_plant

    _, _, model = make_plant("ubot6")
    r = driven_min_turn_radius(model, float(config["body_height"]), speed=speed_of(seed),
                               r_max=float(config["r_max"]), tol=float(config["tol"]))
    finite = (lambda x: None if math.isinf(x) else float(x))  # strict JSON: no Infinity
    return {"body_height": r.body_height, "speed": r.speed, "kinematic_m": finite(r.kinematic),
            "driven_m": finite(r.driven), "reason": r.reason, "simulations": len(r.tests),
            "floor_contacts": sorted({k for t in r.tests for k in t.floor_contacts})}


def summary(rows: list[dict]) -> dict:
    """height -> {"kinematic": [...], "driven": [...] (None: no turn held), "reasons": [...]}"""
    out: dict = {}
    for r in rows:
        rec = r["record"]
        d = out.setdefault(round(rec["body_height"], 4), {"kinematic": [], "driven": [], "reasons": []})
        d["kinematic"].append(rec["kinematic_m"])
        d["driven"].append(rec["driven_m"])
        d["reasons"].append(rec["reason"])
    return dict(sorted(out.items()))


def plot(rows: list[dict], path) -> dict:
    """Fig. 3.18: R_min against body height, the kinematic bound (joint limits) and the
    radius that holds in the contact simulation (median and range over the trials), with
    the thesis's two stated points (Sec. 3.3.2.2); heights where no turn held are marked
    on the top edge with the body that touched the floor."""
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from ..diagrams.turn_radius import THESIS_RMIN
    from .figures import save_figure

    data = summary(rows)
    if not data:
        raise ValueError("turn-radius plot: the results file has no rows")
    H = np.array(list(data))
    kin = np.array([np.nan if any(k is None for k in d["kinematic"]) else np.median(d["kinematic"])
                    for d in data.values()])
    fig, ax = plt.subplots(figsize=(6.4, 4.6), layout="constrained")
    ax.plot(H, kin, "s--", color="0.45", ms=4, label="kinematic bound (steering joint limits)")
    top = np.nanmax([x for d in data.values() for x in d["driven"] + d["kinematic"] if x is not None] + [1.5]) * 1.1
    figures = {}
    for h, d in data.items():
        held = [x for x in d["driven"] if x is not None]
        if held:
            med = float(np.median(held))
            ax.errorbar([h], [med], yerr=[[med - min(held)], [max(held) - med]], fmt="o", color="#1f77b4",
                        capsize=3, ms=5)
            figures[f"rmin_h{round(100 * h):03d}_m"] = med
        if len(held) < len(d["driven"]):
            ax.plot([h], [top], "v", color="#d62728", ms=7)
            why = next(r for r, x in zip(d["reasons"], d["driven"]) if x is None)
            body = why.split("on the floor: ")[-1].split(" ")[0] if "on the floor" in why else "no turn"
            ax.annotate(body, (h, top), textcoords="offset points", xytext=(4, -12), fontsize=7, color="#d62728")
    ax.plot([], [], "o", color="#1f77b4", label="held in the contact simulation (median, range)")
    ax.plot([], [], "v", color="#d62728", label="no turn held (body on the floor)")
    th = np.array(THESIS_RMIN)
    ax.plot(th[:, 0], th[:, 1], "k*", ms=11, label="thesis, Sec. 3.3.2.2")
    ax.set_xlabel("body height H [m]")
    ax.set_ylabel("minimal turn radius [m]")
    ax.set_ylim(0, top * 1.05)
    ax.set_title("uBot-6 prone scooting: minimal turn radius vs body height (Fig. 3.18)", fontsize=10)
    ax.grid(alpha=0.3)
    ax.legend(fontsize=8, loc="upper right")
    save_figure(fig, path)
    plt.close(fig)
    return figures
