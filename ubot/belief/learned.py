"""ARcube transition tables learned from the contact simulation (Sec. 4.2.1, 5.2.2; issue 13).

The thesis's FLIP, LIFT and PUSH tables are hand-built and its ORBIT table was learned on
the robot [152]; here every row can come from executing the skill in physics.  A file
(JSON, ``"format": "ubot-learned-arcube/1"``) holds, per action, the outcome distribution
over that action's *relative* outcomes and the mean simulated duration (the action's cost):

* ``ORBIT+45k``: outcome ``"d=-3"`` ... ``"d=+4"``, the landing bin relative to the commanded
  one in 45 deg steps (the hand-built row is 0.6 at d = 0, 0.15 at +-1, 0.02 beyond).
* ``FLIP|POS``, ``LIFT|POS``: outcome ``"q=0"`` ... ``"q=3"``, quarter turns about the robot's
  left-right axis (front face to the top), for a cube whose mass sits at view position ``POS``
  (``uniform``, or front / back / right / left / top / bottom at the start node:
  :func:`ubot.belief.arcube.mass_position`); ``PUSH|POS``: ``"straight"``, ``"plus"``, ``"minus"``.

Each row is the posterior mean of a Dirichlet prior with pseudo-count ``prior_weight`` centred
on the hand-built row, updated with the trial counts the file also records (with the command,
seed and trial counts that produced it).  Errors name the file, the action and the outcome.
"""

from __future__ import annotations

import json
import math
import os
from dataclasses import dataclass, field
from pathlib import Path

from ..fileio import atomic_write_text, read_json_document
from .arcube import ACTIONS, MANUAL_OUTCOMES, MASS_POSITIONS, ORBIT_D, ROTATIONS, hand_built_manual_row

__all__ = ["LearnedTables", "LearnedTableError", "FORMAT", "orbit_label", "read_learned", "write_learned",
           "posterior_row", "hand_built_row", "merged_runs", "OUTCOME_LABELS"]

FORMAT = "ubot-learned-arcube/1"
ORBIT_LABELS = tuple(f"d={d:+d}" for d in range(-3, 5))
OUTCOME_LABELS = {**{a: ORBIT_LABELS for a in ACTIONS if a.startswith("ORBIT")},
                  **{f"{a}|{pos}": labels for a, labels in MANUAL_OUTCOMES.items() for pos in MASS_POSITIONS}}


class LearnedTableError(ValueError):
    """A bad learned-table file; the message names file, action and outcome."""


def orbit_label(d: int) -> str:
    d = (int(d) + 3) % 8 - 3  # -3 .. +4
    return f"d={d:+d}"


def hand_built_row(action: str) -> dict[str, float]:
    """The hand-built row a learned one is compared with (and its Dirichlet prior is centred on)."""
    if action.startswith("ORBIT"):
        return {orbit_label(d): p for d, p in ORBIT_D.items()}
    if action in OUTCOME_LABELS:  # "SKILL|position": the hand-built row at a node with the mass there
        skill, pos = action.split("|")
        if pos == "uniform":
            return hand_built_manual_row(0, skill, None)
        face = _face_at_position(pos)
        return hand_built_manual_row(0, skill, face)
    raise LearnedTableError(f"action {action!r}: no learnable table yet (learnable: {sorted(OUTCOME_LABELS)})")


def _face_at_position(pos: str) -> int:
    """The cube face that node 0's view shows at ``pos`` (so that ``mass_position(0, face) == pos``)."""
    from .arcube import FACE_NORMALS, VIEW_POSITIONS

    R = ROTATIONS[0]
    want = VIEW_POSITIONS[pos]
    return next(f for f in range(6) if tuple(R @ FACE_NORMALS[f]) == want)


def posterior_row(action: str, counts: dict[str, int], prior_weight: float) -> dict[str, float]:
    prior = hand_built_row(action)
    n = sum(counts.values())
    return {k: (counts.get(k, 0) + prior_weight * p) / (n + prior_weight) for k, p in prior.items()}


@dataclass(frozen=True)
class LearnedTables:
    rows: dict = field(default_factory=dict)  # action -> {label: probability}
    costs: dict = field(default_factory=dict)  # action -> mean duration [s]
    counts: dict = field(default_factory=dict)  # action -> {label: trials}
    provenance: dict = field(default_factory=dict)
    prior_weight: float = 2.0

    def key(self) -> tuple:
        """Hashable form for :func:`ubot.belief.arcube.arcube_blocks`: (action, ((d, p), ...), cost);
        a manual row's outcomes are its labels (``q=1``, ``plus``)."""
        out = []
        for action in sorted(self.rows):
            if action.startswith("ORBIT"):
                dist = tuple(sorted((int(label[2:]), float(p)) for label, p in self.rows[action].items()))
            else:  # manual rows keep their outcome names
                dist = tuple(sorted((label, float(p)) for label, p in self.rows[action].items()))
            out.append((action, dist, self.costs.get(action)))
        return tuple(out)


def merged_runs(provenance: dict) -> list[dict]:
    """The learning runs behind a file's rows, newest first, each without its ``merged_from``
    (a file written with ``--merge`` lists the runs it was merged onto; older files nested them)."""
    runs, todo = [], [provenance]
    while todo:
        p = todo.pop(0)
        if not p:
            continue
        runs.append({k: v for k, v in p.items() if k != "merged_from"})
        merged = p.get("merged_from") or []
        todo[:0] = merged if isinstance(merged, list) else [merged]
    return runs


def write_learned(path: str | os.PathLike, counts: dict, durations: dict, prior_weight: float = 2.0,
                  provenance: dict | None = None) -> Path:
    """Write the posterior rows for ``counts[action][label]`` and the mean ``durations[action]`` (or None)."""
    doc = {"format": FORMAT, "prior_weight": prior_weight, "provenance": provenance or {}, "actions": {}}
    for action in sorted(counts):
        row = posterior_row(action, counts[action], prior_weight)
        d = durations.get(action)  # None: no successful trial, the hand-built cost stays
        doc["actions"][action] = {"outcomes": row, "counts": {k: int(v) for k, v in counts[action].items()},
                                  "mean_duration_s": None if d is None else float(d)}
    return atomic_write_text(path, json.dumps(doc, indent=1, sort_keys=True) + "\n")


def read_learned(path: str | os.PathLike) -> LearnedTables:
    path = Path(path)
    doc = read_json_document(path, FORMAT, LearnedTableError)
    actions = doc.get("actions")
    if not isinstance(actions, dict) or not actions:
        raise LearnedTableError(f"{path}: field 'actions' must map action names to rows")
    rows, costs, counts = {}, {}, {}
    for action, entry in actions.items():
        if action not in OUTCOME_LABELS:
            raise LearnedTableError(f"{path}: action {action!r} is not learnable (known: {sorted(OUTCOME_LABELS)})")
        if not isinstance(entry, dict) or not isinstance(entry.get("outcomes"), dict):
            raise LearnedTableError(f"{path}: actions.{action}.outcomes must map outcome names to probabilities")
        row = entry["outcomes"]
        for label, p in row.items():
            if label not in OUTCOME_LABELS[action]:
                raise LearnedTableError(f"{path}: actions.{action}: unknown outcome {label!r} "
                                        f"(known: {', '.join(OUTCOME_LABELS[action])})")
            if isinstance(p, bool) or not isinstance(p, (int, float)) or not math.isfinite(p) or p < 0:
                raise LearnedTableError(f"{path}: actions.{action}.outcomes[{label!r}] = {p!r} must be a probability")
        total = sum(row.values())
        if abs(total - 1.0) > 1e-6:
            raise LearnedTableError(f"{path}: actions.{action}: outcome probabilities sum to {total:.6g}, not 1")
        cost = entry.get("mean_duration_s")
        if cost is not None and (isinstance(cost, bool) or not isinstance(cost, (int, float))
                                 or not math.isfinite(cost) or cost <= 0):
            raise LearnedTableError(f"{path}: actions.{action}.mean_duration_s = {cost!r} must be a positive number")
        rows[action] = {k: float(v) for k, v in row.items()}
        costs[action] = None if cost is None else float(cost)
        counts[action] = dict(entry.get("counts", {}))
    return LearnedTables(rows, costs, counts, doc.get("provenance", {}), float(doc.get("prior_weight", 2.0)))
