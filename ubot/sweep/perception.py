"""Perception as a sweep: one trial is one rendered view of an ARcube through the head camera.

The views of ``ubot bench perception`` (thesis section 5.2), one per trial.

Config: the target occlusion (fraction of the cube's pixels hidden by a box) and the number
of light directions (their seed fixed).  The trial's seed picks the cube of the |M| = 30 set,
its yaw, distance, bearing and light.  Record: the reported aspect (or None), the acceptable
ones from the pose, the outcome (correct / no_aspect / wrong), the measured hidden fraction,
the centre error; render, detection and Hough times are ``volatile``.
"""

from __future__ import annotations

DESCRIPTION = __doc__
DEFAULT_TRIALS = 250
CHUNK = 5  # views of ~0.1-0.5 s
SEED_FIELDS = ("occlusion",)
LEVELS = (0.0, 0.1, 0.3, 0.5)


def add_arguments(parser) -> None:
    parser.add_argument("--occlusions", type=float, nargs="+", default=list(LEVELS), metavar="F",
                        help="occlusion fractions (default: 0 0.1 0.3 0.5)")
    parser.add_argument("--lights", type=int, default=8, help="light directions (default 8)")


def configs(args) -> list[dict]:
    from .spec import grid

    bad = [f for f in args.occlusions if not 0.0 <= f < 0.9]
    if bad:
        raise ValueError(f"--occlusions {bad}: fractions in [0, 0.9)")
    if not 1 <= args.lights <= 32:
        raise ValueError(f"--lights = {args.lights} must be in 1..32")
    return grid(occlusion=[float(f) for f in args.occlusions], lights=[int(args.lights)])


def warm(configs: list[dict]) -> None:
    from ..diagrams.perception_views import perception_trial

    for c in configs[:1]:
        perception_trial(c, 0)


def trial(config: dict, seed: int) -> dict:
    from ..diagrams.perception_views import perception_trial

    rec = perception_trial(config, seed)
    rec["volatile"] = {k: rec.pop(k) for k in ("detect_ms", "hough_ms", "render_ms")}
    return rec


def plot(rows: list[dict], path) -> dict:
    """Outcome rates per occlusion level, with Wilson 95% intervals."""
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from .figures import save_figure
    from .stats import wilson

    levels = sorted({r["config"]["occlusion"] for r in rows})
    if not levels:
        raise ValueError("perception plot: the results file has no rows")
    fig, ax = plt.subplots(figsize=(7, 3.6))
    width = 0.8 / 3
    for j, (outcome, colour) in enumerate((("correct", "#2ca02c"), ("no_aspect", "#999999"), ("wrong", "#d62728"))):
        xs, ys, err = [], [], [[], []]
        for i, lvl in enumerate(levels):
            recs = [r["record"] for r in rows if r["config"]["occlusion"] == lvl]
            k = sum(x["outcome"] == outcome for x in recs)
            lo, hi = wilson(k, len(recs))
            p = k / len(recs)
            xs.append(i + (j - 1) * width)
            ys.append(p)
            err[0].append(max(0.0, p - lo))
            err[1].append(max(0.0, hi - p))
        ax.bar(xs, ys, width, yerr=err, capsize=3, color=colour, label=outcome.replace("_", " "))
    ax.set_xticks(range(len(levels)), [f"{100 * lvl:.0f}% occluded" for lvl in levels])
    ax.set_ylim(0, 1.05)
    ax.set_ylabel("fraction of views")
    ax.axhline(0.01, color="#d62728", lw=0.8, ls=":")
    ax.legend(fontsize=9)
    n = sorted({sum(r["config"]["occlusion"] == lvl for r in rows) for lvl in levels})
    per = f"{n[0]}" if len(n) == 1 else f"{n[0]}-{n[-1]}"
    ax.set_title(f"ARcube aspects through the head camera ({per} views per level; goal: wrong <= 1%)",
                 fontsize=10)
    fig.tight_layout()
    save_figure(fig, path)
    plt.close(fig)
    return {"levels": len(levels)}
