"""Fig. 5.4-style belief roll-outs: the true object's belief and the entropy over objects, per action."""

from __future__ import annotations

import io

import numpy as np

__all__ = ["plot_rollout", "label_rollout_axes"]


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
    if title:
        fig.suptitle(title)
    fig.tight_layout()
    buf = io.BytesIO()
    fig.savefig(buf, format="png", dpi=110)
    plt.close(fig)
    return buf.getvalue()
