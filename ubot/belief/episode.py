"""One episode runner: plan -> act -> observe -> Bayes update, for every experiment.

:func:`run_episode` drives a planner (anything with ``plan(belief or {h: belief}) ->
Decision``: the ABP, PBVI / HSVI planners, the navigation planner, a random policy) against
a world (an :class:`~ubot.belief.sim.AtgSimulator`, or one per hypothesis) until ``stop``
holds, the planner declares an end (``halt``) or ``max_actions`` actions are spent.  Each
step executes the decision in the world of the decision's hypothesis, draws that world's
observation and updates that hypothesis' belief (Eq. 4.8-4.9, :func:`~ubot.belief.belief.bayes_update`),
in that order, so the worlds' random streams are consumed the same way by every caller.
"""

from __future__ import annotations

import time
from dataclasses import dataclass, field

from .belief import bayes_update
from .compiled import CompiledModel

__all__ = ["EpisodeLog", "run_episode"]


@dataclass
class EpisodeLog:
    #: the belief (or {h: belief}) each time ``stop`` was checked: before every decision and at the end
    beliefs: list = field(default_factory=list)
    decisions: list = field(default_factory=list)  # the executed decisions, in order
    costs: list = field(default_factory=list)  # each action's cost [s], from the world
    observations: list = field(default_factory=list)  # the aspect observed after each action
    planning_times: list = field(default_factory=list)  # wall time of every plan() call [s], a halting one included
    halted_by: object = None  # the decision ``halt`` accepted (not executed), if any

    @property
    def actions(self) -> int:
        return len(self.decisions)

    @property
    def cost(self) -> float:
        return float(sum(self.costs))

    @property
    def final(self):
        """The belief (or {h: belief}) at the end."""
        return self.beliefs[-1]


def run_episode(model: CompiledModel, planner, world, belief, max_actions: int, stop=None, halt=None) -> EpisodeLog:
    """Run one episode from ``belief`` (a vector, with ``world`` one simulator; or a dict
    {h: belief} with ``world`` a dict {h: simulator}, the decision's ``hypothesis`` saying which acts).

    ``stop(belief) -> bool`` is checked before each decision (and ends the episode when true);
    ``halt(decision) -> bool`` is checked on each decision before it is executed (e.g. a
    POMDP planner's ``at_goal``).  The beliefs passed in are not modified."""
    if max_actions < 0:
        raise ValueError(f"run_episode: max_actions = {max_actions} must be >= 0")
    several = isinstance(belief, dict)
    if several != isinstance(world, dict) or (several and set(belief) != set(world)):
        raise ValueError("run_episode: give one belief and one world, or dicts of both with the same hypotheses")
    beliefs = dict(belief) if several else {None: belief}
    worlds = world if several else {None: world}
    log = EpisodeLog()

    def current():
        return dict(beliefs) if several else beliefs[None]

    while True:
        log.beliefs.append(current())
        if (stop is not None and stop(current())) or log.actions >= max_actions:
            break
        t0 = time.perf_counter()
        decision = planner.plan(current())
        log.planning_times.append(time.perf_counter() - t0)
        if halt is not None and halt(decision):
            log.halted_by = decision
            break
        h = decision.hypothesis if several else None
        if h not in worlds:
            raise ValueError(f"run_episode: the planner chose hypothesis {h!r}; the worlds are {sorted(worlds)}")
        log.costs.append(worlds[h].step(decision.action_index))
        z = worlds[h].observe()
        log.observations.append(z)
        beliefs[h] = bayes_update(model, beliefs[h], decision.action_index, z)
        log.decisions.append(decision)
    return log
