"""Learning PUSH / LIFT / FLIP's transitions as a sweep: one trial is one manual skill in the contact simulation.

The trials of ``ubot learn-transitions --skill manual`` (``ubot.diagrams.skill_trials.manual_trial``),
one per task, so that a learning run with many trials per row uses every worker and resumes after an
interruption; ``ubot learn-transitions --from-results FILE`` turns the results into the learned
tables (Sec. 4.2.1: the thesis's manual rows are hand-built; here they are measured).

Config: the skill and the mass insert (uniform, a face insert of Fig. 5.2, or an edge insert, run but
not learned: the ATG models a face insert only).  The trial's seed picks the cube, its distance, yaw
(0 or 180 deg +-5, so a face insert sits on either side) and the floor friction.  Record: status,
the ATG row (``SKILL|mass position``), the outcome counted by the camera's aspect after the skill
(the aspect an episode aligns onto and observes) and by the poses' nearest node, the simulated
duration; wall time is ``volatile``.  ``ubot plot manual-transitions`` draws each row's counts beside
the hand-built row.
"""

from __future__ import annotations

DESCRIPTION = __doc__
DEFAULT_TRIALS = 10
CHUNK = 1  # 20-40 s simulations
SEED_FIELDS = ("skill", "mass")
SKILLS = ("PUSH", "LIFT", "FLIP")
MASSES = ("uniform", "face", "edge")


def add_arguments(parser) -> None:
    parser.add_argument("--skills", nargs="+", choices=SKILLS, default=list(SKILLS),
                        help="manual skills (default: PUSH LIFT FLIP)")
    parser.add_argument("--masses", nargs="+", choices=MASSES, default=list(MASSES),
                        help="mass inserts (default: uniform face edge)")


def configs(args) -> list[dict]:
    from .spec import grid

    return grid(skill=list(args.skills), mass=list(args.masses))


def trial(config: dict, seed: int) -> dict:
    from ..diagrams.skill_trials import manual_trial

    rec = manual_trial(config, seed)
    rec["volatile"] = {"wall_s": rec.pop("wall_s")}
    rec.pop("seed", None)
    return rec


def records(rows: list[dict]) -> list[dict]:
    """The trial records of a results file's rows, in the form ``manual_summary`` counts."""
    return [r["record"] for r in rows]


def plot(rows: list[dict], path) -> dict:
    """Per learnable row: the outcome counts (camera-counted), with the hand-built row beside them."""
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    import numpy as np

    from ..belief.learned import OUTCOME_LABELS, hand_built_row
    from ..diagrams.skill_trials import manual_summary
    from .figures import save_figure

    counts, _, failed, _ = manual_summary(records(rows))
    learned = sorted(a for a in counts if sum(counts[a].values()))
    if not learned:
        raise ValueError("manual-transitions plot: the results file has no successful learnable trial")
    fig, axes = plt.subplots(1, len(learned), figsize=(max(6.0, 2.6 * len(learned)), 3.4), squeeze=False)
    for ax, action in zip(axes[0], learned):
        labels = list(OUTCOME_LABELS[action])
        n = np.array([counts[action].get(k, 0) for k in labels], float)
        prior = hand_built_row(action)
        x = np.arange(len(labels))
        ax.bar(x - 0.2, n / n.sum(), 0.4, label=f"measured (n={int(n.sum())})", color="#3b75af")
        ax.bar(x + 0.2, [prior[k] for k in labels], 0.4, label="hand-built", color="#bbbbbb")
        ax.set_xticks(x, labels, fontsize=8)
        ax.set_ylim(0, 1)
        ax.set_title(action, fontsize=10)
        ax.legend(fontsize=7)
    fig.suptitle(f"manual skills in the contact simulation\noutcome by the camera's aspect ({failed} failed)",
                 fontsize=9)
    fig.tight_layout()
    save_figure(fig, path)
    plt.close(fig)
    return {"rows": len(learned), "failed": failed}
