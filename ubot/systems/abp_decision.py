"""The ABP as a Drake ``LeafSystem`` (Sec. 4.3), and the ATG world it acts on.

:class:`AbpDecisionSystem` holds the belief over aspect nodes per hypothesis in its
abstract state.  Ports (all abstract):

* input ``observation``: ``{hypothesis: aspect index}``, the latest observation (``None``: no
  aspect was seen, e.g. the camera found fewer than two tags; the belief then takes the
  action's process update only),
* input ``skill_done``: a :class:`SkillStatus` -- the sequence number of the last skill
  that finished, and the (hypothesis, action) pairs the world cannot execute from where the
  robot stands (the action's planning label: ``FLIP`` on the front face, ``FLIP+90`` on the
  next; the planner takes its best feasible action, Algorithm 2 lines 21-23),
* output ``action``: the chosen :class:`ActionCommand` (type, object-frame parameters,
  hypothesis, sequence number), or one of type ``"DONE"`` once the task succeeds
  (Eq. 4.12 / 4.13) or the action limit is reached.

It decides only when ``skill_done`` reports the action it last issued: it then applies
the Bayes update (Eq. 4.8-4.9) with that action and the new observation (an action outside
the ATG, the structure copy's PICK-AND-PLACE, leaves the belief as it was), and plans the
next one with any planner that has ``plan(beliefs) -> Decision`` (the ABP, PBVI or HSVI;
a POMDP planner's ``at_goal`` ends the episode like the task's own success test).

:class:`AtgWorldSystem` is the ATG simulator (:class:`~ubot.belief.sim.AtgSimulator`) as
a system: it executes each new command, takes the action's cost in seconds of simulated
time, then publishes a sampled observation and marks the skill done.
"""

from __future__ import annotations

import copy

from dataclasses import dataclass, field

import numpy as np
from pydrake.common.value import AbstractValue
from pydrake.systems.framework import LeafSystem

from ..belief.atg_pomdp import AT_GOAL
from ..belief.belief import bayes_update, observation_update, process_update, uniform_prior
from ..belief.sim import AtgSimulator

__all__ = ["ActionCommand", "SkillStatus", "AbpDecisionSystem", "AtgWorldSystem", "DecisionLog"]


@dataclass(frozen=True)
class ActionCommand:
    sequence: int = 0  # 0: nothing issued yet
    type: str = "NONE"  # ORBIT, PUSH, FLIP, LIFT, ..., or DONE
    action: str = ""  # planning label, e.g. "ORBIT+90"
    hypothesis: object = None
    params: dict = field(default_factory=dict)


@dataclass(frozen=True)
class SkillStatus:
    sequence: int = 0  # last finished command (0: the initial observation is ready)
    #: {(hypothesis, action label)} infeasible for the next decision (the ATG world vetoes nothing)
    vetoed: frozenset = frozenset()


@dataclass
class DecisionLog:
    beliefs: dict
    processed: int = -1  # last skill sequence incorporated
    issued: ActionCommand = field(default_factory=ActionCommand)
    history: list = field(default_factory=list)  # (time, command, planning time)
    done: bool = False
    vetoes: list = field(default_factory=list)  # (sequence decided, sorted vetoed (hypothesis, action) pairs)


class AbpDecisionSystem(LeafSystem):
    def __init__(self, model, task, planner, hypotheses=(0,), beta: float = 0.95, max_actions: int = 30,
                 period: float = 0.5, params_of=None):
        super().__init__()
        self._model, self._task, self._planner = model, task, planner
        self._beta, self._max_actions = beta, max_actions
        self._params_of = params_of or (lambda h, action, belief: {})
        self._hypotheses = tuple(hypotheses)
        self._atg_actions = frozenset(model.actions) if hasattr(model, "actions") else None
        self._observation = self.DeclareAbstractInputPort("observation", AbstractValue.Make({}))
        self._status = self.DeclareAbstractInputPort("skill_done", AbstractValue.Make(SkillStatus()))
        prior = {h: uniform_prior(model) for h in self._hypotheses}
        self._log = self.DeclareAbstractState(AbstractValue.Make(DecisionLog(prior)))
        self.DeclarePeriodicUnrestrictedUpdateEvent(period, 0.0, self._update)
        self.DeclareAbstractOutputPort("action", lambda: AbstractValue.Make(ActionCommand()), self._output,
                                       prerequisites_of_calc={self.all_state_ticket()})

    def log(self, context) -> DecisionLog:
        return context.get_abstract_state(int(self._log)).get_value()

    def _update(self, context, state) -> None:
        log = self.log(context)
        status = self._status.Eval(context)
        if log.done or status.sequence <= log.processed or status.sequence < log.issued.sequence:
            return
        z = self._observation.Eval(context)
        beliefs = dict(log.beliefs)
        if status.sequence == 0:  # the first observation, before any action (uniform prior)
            for h in beliefs:
                if z.get(h) is not None:  # None: the camera saw no aspect; nothing to update
                    beliefs[h] = observation_update(self._model, beliefs[h], z[h])
        else:
            cmd = log.issued
            h = cmd.hypothesis
            if self._atg_actions is not None and cmd.action not in self._atg_actions:  # e.g. the structure copy's PICK-AND-PLACE: no ATG
                pass  # edge models it, so the belief stays as it was (the cube left the search scene)
            elif z.get(h) is None:  # no aspect seen: the action's process update only (Eq. 4.6)
                beliefs[h] = process_update(self._model, beliefs[h], cmd.action)
            else:
                beliefs[h] = bayes_update(self._model, beliefs[h], cmd.action, z[h])
        new = DecisionLog(beliefs, status.sequence, log.issued, list(log.history), False, list(log.vetoes))
        t = context.get_time()
        if self._task.succeeded(beliefs, self._beta) or len(new.history) >= self._max_actions:
            new.issued = ActionCommand(status.sequence + 1, "DONE")
            new.done = True
        else:
            b = beliefs if len(beliefs) > 1 else beliefs[self._hypotheses[0]]
            if status.vetoed:  # lines 21-23: the best action the world can execute (h None: the one hypothesis)
                only, vetoed = self._hypotheses[0], status.vetoed
                new.vetoes.append((status.sequence + 1, sorted(vetoed, key=repr)))
                decision = self._planner.plan(b, feasible=lambda h, action: (
                    only if h is None else h, action) not in vetoed)
            else:
                decision = self._planner.plan(b)
            h = decision.hypothesis if len(beliefs) > 1 else self._hypotheses[0]
            if decision.action == AT_GOAL:  # a POMDP planner declares the goal (Sec. 4.4.3)
                new.issued = ActionCommand(status.sequence + 1, "DONE", AT_GOAL, h)
                new.done = True
            else:
                new.issued = ActionCommand(status.sequence + 1, decision.action.split("+")[0], decision.action, h,
                                           self._params_of(h, decision.action, beliefs[h]))
            new.history.append((t, new.issued, decision.planning_time))
        state.get_mutable_abstract_state(int(self._log)).set_value(new)

    def _output(self, context, output) -> None:
        output.set_value(self.log(context).issued)


@dataclass
class WorldState:
    sims: dict
    executing: ActionCommand = field(default_factory=ActionCommand)
    finish_time: float = 0.0
    finished: int = 0
    observation: dict = field(default_factory=dict)
    total_cost: float = 0.0


class AtgWorldSystem(LeafSystem):
    """Objects in aspect nodes; each action takes its ATG cost in simulated seconds."""

    def __init__(self, model, objects: dict, starts: dict, seed: int = 0, period: float = 0.5):
        super().__init__()
        rng = np.random.default_rng(seed)
        sims = {h: AtgSimulator(model, objects[h], starts[h], rng) for h in objects}
        first = {h: s.observe() for h, s in sims.items()}
        self._command = self.DeclareAbstractInputPort("action", AbstractValue.Make(ActionCommand()))
        self._world = self.DeclareAbstractState(AbstractValue.Make(WorldState(sims, observation=first)))
        self.DeclarePeriodicUnrestrictedUpdateEvent(period, 0.0, self._update)
        held = {self.all_state_ticket()}
        self.DeclareAbstractOutputPort("observation", lambda: AbstractValue.Make({}),
                                       lambda c, o: o.set_value(dict(self.world(c).observation)),
                                       prerequisites_of_calc=held)
        self.DeclareAbstractOutputPort("skill_done", lambda: AbstractValue.Make(SkillStatus()),
                                       lambda c, o: o.set_value(SkillStatus(self.world(c).finished)),
                                       prerequisites_of_calc=held)

    def world(self, context) -> WorldState:
        return context.get_abstract_state(int(self._world)).get_value()

    def _update(self, context, state) -> None:
        w = self.world(context)
        cmd = self._command.Eval(context)
        t = context.get_time()
        changed = False
        # the simulators in the context's state are never mutated: the one that acts or is
        # observed is copied (position and random stream) into the new state
        if cmd.sequence > w.executing.sequence and cmd.type not in ("NONE", "DONE"):
            sims = {**w.sims, cmd.hypothesis: copy.deepcopy(w.sims[cmd.hypothesis])}
            cost = sims[cmd.hypothesis].step(cmd.action)  # the outcome happens now, is seen at the end
            w = WorldState(sims, cmd, t + cost, w.finished, w.observation, w.total_cost + cost)
            changed = True
        if w.executing.sequence > w.finished and t >= w.finish_time:
            h = w.executing.hypothesis
            sims = {**w.sims, h: copy.deepcopy(w.sims[h])}
            obs = dict(w.observation)
            obs[h] = sims[h].observe()
            w = WorldState(sims, w.executing, w.finish_time, w.executing.sequence, obs, w.total_cost)
            changed = True
        if changed:
            state.get_mutable_abstract_state(int(self._world)).set_value(w)
