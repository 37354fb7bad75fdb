"""The transitions a recognition episode executed, counted as the ATG's rows (Sec. 4.2.1, 5.2.2).

The thesis learned ORBIT's table from the robot's own executions [152]; here every row can be
counted from the physical episodes themselves: each action of an episode record (``ubot sweep
recognition``) took the cube from its start node (the poses' nearest node, known in training as
the cube is) to the node whose aspect the camera saw after the action, which is the aspect the
episode aligns onto and observes.  So the counts describe the conditions the planner meets (a
PUSH on a side face after the face orbit, a cube already pushed off its start), not those of a
trial set up for one skill.

* ``ORBIT+45k`` from node n: the landing bin d (-3..+4) relative to the commanded one
  (``d=+1`` ...), as :func:`ubot.belief.arcube.outcome_distribution` places it;
* ``SKILL+turn`` (PUSH, LIFT, FLIP): the row ``SKILL|mass position`` at the face node the action
  acts from (:func:`~ubot.belief.arcube.face_node`), its outcome ``straight`` / ``plus`` /
  ``minus`` or ``q=k`` (:func:`~ubot.belief.arcube.manual_outcome_nodes`).

Where the camera saw no aspect, or one that no outcome of the row has, the poses' node counts
(``by = "poses"``); an action that ended the episode by failure (a fall, a cube off the table, a
blocked arm) is ``failed`` and not counted.
"""

from __future__ import annotations

from dataclasses import dataclass

from .arcube import (ARCube, aspect_key, face_node, manual_outcome_nodes, mass_position, node_from_name,
                     outcome_distribution, split_action, MANUAL_SKILLS)

__all__ = ["Transition", "episode_transitions", "count_transitions", "label_seen"]

ORBIT_OFFSETS = range(-3, 5)


@dataclass(frozen=True)
class Transition:
    row: str  # "ORBIT+90", "PUSH|right", ...
    label: str | None  # "d=+0", "minus", "q=1", ...; None: not counted
    by: str  # "camera", "poses", "failed" or "unmodelled"
    action: str
    step: int


def label_seen(nodes: dict[str, int], labeling: tuple, aspect: str | None) -> str | None:
    """The label of ``nodes`` (outcome label -> node) whose aspect is the one the camera saw, or None
    (no aspect, or one no outcome has)."""
    if aspect is None:
        return None
    return next((k for k, m in nodes.items() if aspect_key(labeling, m) == aspect), None)


def _outcomes(n: int, action: str, mass_face: int | None) -> tuple[str, dict[str, int]]:
    """(row, {label: node}) of ``action`` executed from node ``n``."""
    if action.startswith("ORBIT"):
        nodes = {}
        for d in ORBIT_OFFSETS:
            (m,) = outcome_distribution(n, action, None, {d: 1.0})
            nodes[f"d={d:+d}"] = m
        return action, nodes
    skill, turn = split_action(action)
    if skill not in MANUAL_SKILLS:
        raise ValueError(f"episode action {action!r} is neither an ORBIT nor a manual skill ({MANUAL_SKILLS})")
    f = face_node(n, turn)
    return f"{skill}|{mass_position(f, mass_face)}", manual_outcome_nodes(f, skill)


def episode_transitions(record: dict, cube: ARCube) -> list[Transition]:
    """Every action of one recognition episode ``record`` (fields ``actions``, ``truth``, ``camera``,
    ``failed``) on ``cube``, as a :class:`Transition`."""
    actions, truth, camera = record["actions"], record["truth"], record["camera"]
    if len(truth) != len(actions) + 1 or len(camera) != len(actions) + 1:
        raise ValueError(f"episode record of {record.get('cube')!r}: {len(actions)} actions need "
                         f"{len(actions) + 1} truth and camera entries, not {len(truth)} and {len(camera)}")
    out = []
    for i, action in enumerate(actions):
        row, nodes = _outcomes(node_from_name(truth[i]), action, cube.mass_face)
        if record.get("failed") and i == len(actions) - 1:
            out.append(Transition(row, None, "failed", action, i))
            continue
        z, after = camera[i + 1], node_from_name(truth[i + 1])
        by_camera = label_seen(nodes, cube.labeling, z)
        by_poses = next((k for k, m in nodes.items() if m == after), None)
        if by_camera is not None:
            out.append(Transition(row, by_camera, "camera", action, i))
        elif by_poses is not None:
            out.append(Transition(row, by_poses, "poses", action, i))
        else:  # e.g. a cube knocked onto another face by a PUSH
            out.append(Transition(row, None, "unmodelled", action, i))
    return out


def count_transitions(transitions: list[Transition]) -> tuple[dict, dict]:
    """(counts[row][label], tally[by]) over counted transitions."""
    counts: dict[str, dict[str, int]] = {}
    tally: dict[str, int] = {}
    for t in transitions:
        tally[t.by] = tally.get(t.by, 0) + 1
        if t.label is not None:
            counts.setdefault(t.row, {})
            counts[t.row][t.label] = counts[t.row].get(t.label, 0) + 1
    return counts, tally
