"""The structure copy's finite state machine (Sec. 5.4.3): find, orient, pick-and-place, per part.

"We use a hand-built finite state machine to sequence task types from Section 4.3.3.2 for our
ABP to complete the structure copy task."  For each part of the template, (front tag, top tag)
as seen from one vantage point, in a seeded random order ("the robot randomly chooses the first
object to obtain"):

1. **find** (Eq. 4.14-4.16, y(x) = 1 on the nodes with that front and top): the ABP plans over
   every search hypothesis not yet placed until one is believed suitable (Eq. 4.13);
2. **orient** (Eq. 4.16-4.18) that hypothesis until the goal aspect is believed.  If the belief
   that it is suitable falls below one half (the orient's observations told otherwise), back to
   find; after ``part_actions`` actions on a part it is given up;
3. **PICK-AND-PLACE+k** it into staging slot k.  The world ends the episode if the carry fails,
   so the next decision after it (or the success test before it) counts the part placed.

:class:`StructureCopySequencer` is both the planner (``plan(beliefs) -> Decision``) and the task
(``succeeded(beliefs, beta)``) of :class:`~ubot.systems.abp_decision.AbpDecisionSystem`; the ABP
inside is any ``planner_factory(model, task)``.  It keeps its phase in itself, not in a Drake
context: one sequencer per episode.
"""

from __future__ import annotations

import time
from dataclasses import dataclass, field

import numpy as np

from .abp import Decision
from .atg_pomdp import AT_GOAL
from .tasks import faces_mask, find, orient

__all__ = ["StructureCopySequencer", "CopyPart", "PLACE_ACTION"]

PLACE_ACTION = "PICK-AND-PLACE"


@dataclass(frozen=True)
class CopyPart:
    """One part of the template: its staging slot and the tags to show there."""

    slot: int
    front: int
    top: int

    @property
    def label(self) -> str:
        return f"'{self.front}' front, '{self.top}' top"


@dataclass
class PartLog:
    part: CopyPart
    hypothesis: object = None  # the cube found for it
    find_actions: int = 0
    orient_actions: int = 0
    placed: bool = False
    skipped: str = ""  # why the part was given up (e.g. no model affords it)


class StructureCopySequencer:
    def __init__(self, model, planner_factory, hypotheses: tuple, beta: float = 0.95, seed: int = 0,
                 part_actions: int = 10):
        if part_actions < 1:
            raise ValueError(f"structure copy: part_actions = {part_actions} must be >= 1")
        self.model, self._factory, self._hs, self.beta = model, planner_factory, tuple(hypotheses), float(beta)
        self.part_actions = int(part_actions)
        self._rng = np.random.default_rng(seed)
        self._planners: dict = {}
        self.parts: list[PartLog] | None = None
        self.remaining = list(self._hs)
        self.k, self.phase, self.done, self.reason = 0, "find", False, ""
        #: per decision: (part slot, phase, hypothesis, action, the goal cell's belief of each hypothesis planned
        #: over); phase "found" marks where the find succeeded (no action)
        self.trace: list = []
        self.name, self.kind = "structure copy", "structure-copy"

    def set_template(self, parts: list[CopyPart]) -> None:
        """The template as perceived; the order of the parts is drawn here (seeded)."""
        if self.parts is not None:
            raise RuntimeError("structure copy: the template was already set")
        parts = list(parts)
        if not parts:
            raise ValueError("structure copy: the template has no parts")
        if len({p.slot for p in parts}) != len(parts):
            raise ValueError(f"structure copy: two template parts for one slot: {parts}")
        order = self._rng.permutation(len(parts))
        self.parts = [PartLog(parts[int(i)]) for i in order]

    def succeeded(self, beliefs, beta: float | None = None) -> bool:
        """Every part done (placed, or given up); the decision system asks before each decision, so
        a carry that just finished is counted here, before its action limit can end the episode."""
        self._advance()
        if self.parts is not None and self.k >= len(self.parts) and not self.done:
            self.done, self.reason = True, self._end_reason()
        return self.done

    def _end_reason(self) -> str:
        return "every part placed" if all(p.placed for p in self.parts) else "every part tried"

    def _advance(self) -> None:
        """Count the carry issued last as placed (it finished: a failed one ends the episode)."""
        if self.parts is not None and self.phase == "place" and self.k < len(self.parts):
            log = self.parts[self.k]
            log.placed = True
            self.remaining.remove(log.hypothesis)
            self.k, self.phase = self.k + 1, "find"

    def _mask(self, part: CopyPart) -> np.ndarray:
        return faces_mask(self.model, front=part.front, top=part.top)

    def _planner(self, kind: str, part: CopyPart):
        key = (kind, part.front, part.top)
        if key not in self._planners:
            mask = self._mask(part)
            task = (find(self.model, mask, name=f"find {part.label}") if kind == "find"
                    else orient(self.model, mask, name=f"orient {part.label}"))
            self._planners[key] = (task, self._factory(self.model, task))
        return self._planners[key]

    def _finish(self, start: float, reason: str) -> Decision:
        self.done, self.reason = True, reason
        return Decision(None, AT_GOAL, -1, 0.0, 0, time.perf_counter() - start)

    def plan(self, beliefs, feasible=None) -> Decision:
        """The next decision; ``feasible(h, action)`` vetoes find and orient actions (Algorithm 2 lines 21-23)."""
        start = time.perf_counter()
        bs = beliefs if isinstance(beliefs, dict) else {self._hs[0]: beliefs}
        if self.parts is None:
            raise RuntimeError("structure copy: the template was not perceived before the first decision")
        while True:
            if self.k >= len(self.parts):
                return self._finish(start, self._end_reason())
            self._advance()
            if self.k >= len(self.parts):
                continue
            log = self.parts[self.k]
            part = log.part
            if not self._mask(part).any():
                log.skipped = "no model of the set affords it"
                self.k += 1
                continue
            if log.find_actions + log.orient_actions >= self.part_actions:
                log.skipped = f"not oriented in {self.part_actions} actions"
                self.k, self.phase = self.k + 1, "find"
                continue
            if self.phase == "find":
                if not self.remaining:
                    return self._finish(start, f"no cube left for {part.label}")
                task, planner = self._planner("find", part)
                cand = {h: bs[h] for h in self.remaining}
                if task.succeeded(cand, self.beta):
                    log.hypothesis = max(cand, key=lambda h: task.cell_belief(cand[h])[task.goal_cell])
                    self.phase = "orient"
                    self.trace.append((part.slot, "found", log.hypothesis, "",
                                       {h: float(task.cell_belief(b)[task.goal_cell]) for h, b in cand.items()}))
                    continue
                d = planner.plan(cand, feasible=feasible)
                log.find_actions += 1
                self.trace.append((part.slot, "find", d.hypothesis, d.action,
                                   {h: float(task.cell_belief(b)[task.goal_cell]) for h, b in cand.items()}))
                return Decision(d.hypothesis, d.action, d.action_index, d.gain, d.depth,
                                time.perf_counter() - start, d.ranking)
            find_task, _ = self._planner("find", part)
            h = log.hypothesis
            if find_task.cell_belief(bs[h])[find_task.goal_cell] < 0.5:  # not suitable after all: find again
                self.phase = "find"
                continue
            task, planner = self._planner("orient", part)
            if task.succeeded([bs[h]], self.beta):
                self.phase = "place"
                action = f"{PLACE_ACTION}+{part.slot}"
                self.trace.append((part.slot, "place", h, action, {h: float(task.cell_belief(bs[h])[task.goal_cell])}))
                return Decision(h, action, -1, 0.0, 0, time.perf_counter() - start)
            d = planner.plan({h: bs[h]}, feasible=feasible)
            log.orient_actions += 1
            self.trace.append((part.slot, "orient", h, d.action, {h: float(task.cell_belief(bs[h])[task.goal_cell])}))
            return Decision(h, d.action, d.action_index, d.gain, d.depth, time.perf_counter() - start, d.ranking)
