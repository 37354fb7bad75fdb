"""Fig. 5.4-style belief roll-outs: the true object's belief and the entropy over objects, per action."""

from __future__ import annotations

import io

import numpy as np

__all__ = ["plot_rollout", "label_rollout_axes", "plot_structure_copy"]


def label_rollout_axes(ax1, ax2, legend_size=None) -> None:
    """Fig. 5.4's two panels: the true object's belief (left) and the entropy over objects (right) per action."""
    ax1.set_xlabel("actions")
    ax1.set_ylabel("belief in the true object")
    ax1.set_ylim(0, 1.02)
    ax2.set_xlabel("actions")
    ax2.set_ylabel("entropy over objects [nats]")
    ax2.set_ylim(bottom=0)
    ax1.legend(loc="upper left", fontsize=legend_size)
    from matplotlib.ticker import MaxNLocator

    for ax in (ax1, ax2):
        ax.grid(alpha=0.3)
        ax.xaxis.set_major_locator(MaxNLocator(integer=True))  # actions are counted


def plot_rollout(episodes: dict, title: str = "") -> bytes:
    """PNG bytes of one or more roll-outs; ``episodes`` maps a label (e.g. "ABP") to a list of
    ``(object belief, entropy)`` per step (step 0: the first view), or of ``(action number,
    object belief, entropy)`` when a roll-out's steps are not consecutive (one hypothesis of a
    multi-object episode: the actions the planner spent on it)."""
    import matplotlib

    matplotlib.use("Agg", force=False)
    import matplotlib.pyplot as plt

    fig, (ax1, ax2) = plt.subplots(1, 2, figsize=(9, 3.4))
    for label, steps in episodes.items():
        steps = np.asarray(steps, float).reshape(len(steps), -1)
        x, steps = (steps[:, 0], steps[:, 1:]) if steps.shape[1] == 3 else (np.arange(len(steps)), steps)
        ax1.plot(x, steps[:, 0], "o-", label=label)
        ax2.plot(x, steps[:, 1], "o-", label=label)
    label_rollout_axes(ax1, ax2)
    return _png(fig, title)


def _png(fig, title: str = "") -> bytes:
    """The figure as PNG bytes (closed after), with ``title`` over it."""
    import matplotlib.pyplot as plt

    if title:
        fig.suptitle(title)
    fig.tight_layout()
    buf = io.BytesIO()
    fig.savefig(buf, format="png", dpi=110)
    plt.close(fig)
    return buf.getvalue()


def plot_structure_copy(trace: list, parts: dict, title: str = "") -> bytes:
    """PNG bytes of Fig. 5.12's roll-out for a structure copy: one panel per template part, the
    belief in the goal cell of its phase before each decision (*find*: the acted-on hypothesis's
    belief that its cube is suitable, Eq. 4.14-4.16; *found*: the chosen one's, where the find
    succeeded; *orient*: that the chosen cube shows the part, Eq. 4.16-4.18), the PICK-AND-PLACE
    marked.  ``trace``: the sequencer's ``(slot, phase, hypothesis, action, {h: belief})`` per
    decision; ``parts``: slot -> label."""
    import matplotlib

    matplotlib.use("Agg", force=False)
    import matplotlib.pyplot as plt

    slots = sorted(parts)
    fig, axes = plt.subplots(1, max(1, len(slots)), figsize=(4.6 * max(1, len(slots)), 3.4), squeeze=False)
    colours = {"find": "tab:blue", "found": "tab:purple", "orient": "tab:orange", "place": "tab:green"}
    for ax, slot in zip(axes[0], slots):
        rows = [r for r in trace if r[0] == slot]
        for i, (_, phase, h, action, beliefs) in enumerate(rows):
            ax.plot(i, beliefs[h] if h in beliefs else max(beliefs.values()), "o", color=colours[phase],
                    label=phase if phase not in [r[1] for r in rows[:i]] else None)
            ax.annotate(action, (i, 0.03), fontsize=6, rotation=90, ha="center")
        if rows:
            ax.plot(range(len(rows)), [r[4].get(r[2], max(r[4].values())) for r in rows], "-", color="0.6", lw=0.8)
        from matplotlib.ticker import MaxNLocator

        ax.xaxis.set_major_locator(MaxNLocator(integer=True))  # decisions are counted
        ax.set_title(f"slot {slot}: {parts[slot]}", fontsize=9)
        ax.set_xlabel("decisions")
        ax.set_ylabel("belief in the goal cell")
        ax.set_ylim(0, 1.02)
        ax.grid(alpha=0.3)
        if rows:
            ax.legend(fontsize=7, loc="center right")
        else:
            ax.text(0.5, 0.5, "no decision on this part", ha="center", transform=ax.transAxes)
    return _png(fig, title)
