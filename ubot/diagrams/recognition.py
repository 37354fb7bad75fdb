"""An ABP episode as a Drake ``Diagram``: ``AtgWorldSystem`` <-> ``AbpDecisionSystem``.

``MakeBeliefEpisodeDiagram`` connects the world's ``observation`` and ``skill_done``
outputs to the decision system and its ``action`` back to the world;
``run_belief_episode`` simulates it under a Drake ``Simulator`` until the decision
system reports DONE (or ``max_time`` of simulated time passes).
"""

from __future__ import annotations

from dataclasses import dataclass

from pydrake.systems.analysis import Simulator
from pydrake.systems.framework import DiagramBuilder

from ..belief.belief import object_belief
from ..systems.abp_decision import AbpDecisionSystem, AtgWorldSystem

__all__ = ["MakeBeliefEpisodeDiagram", "run_belief_episode", "BeliefEpisode"]


@dataclass
class BeliefEpisode:
    actions: list  # ActionCommands in order
    sim_time: float  # simulated seconds until DONE (action costs + decision latency)
    action_cost: float
    done: bool
    beliefs: dict
    object_beliefs: dict


def MakeBeliefEpisodeDiagram(model, task, planner, objects: dict, starts: dict, seed: int = 0,
                             max_actions: int = 30, beta: float = 0.95, world=None):
    """``world``: any system with an ``action`` input and ``observation`` / ``skill_done`` outputs
    (default: an :class:`AtgWorldSystem` on ``objects`` and ``starts``; the physical world of
    :mod:`ubot.diagrams.physical_world` drops in the same way)."""
    builder = DiagramBuilder()
    world = builder.AddNamedSystem("world", world if world is not None else AtgWorldSystem(model, objects, starts, seed))
    params_of = None
    if hasattr(model, "cubes"):  # ARcube sets: object-frame parameters at the most likely node
        from ..belief.arcube import action_parameters

        params_of = lambda h, action, belief: action_parameters(model, belief, action)  # noqa: E731
    decide = builder.AddNamedSystem("abp", AbpDecisionSystem(model, task, planner, tuple(objects), beta, max_actions,
                                                             params_of=params_of))
    builder.Connect(world.GetOutputPort("observation"), decide.GetInputPort("observation"))
    builder.Connect(world.GetOutputPort("skill_done"), decide.GetInputPort("skill_done"))
    builder.Connect(decide.GetOutputPort("action"), world.GetInputPort("action"))
    builder.ExportOutput(decide.GetOutputPort("action"), "action")
    diagram = builder.Build()
    diagram.set_name("abp_episode")
    return diagram, world, decide


def run_belief_episode(model, task, planner, objects: dict, starts: dict, seed: int = 0, max_time: float = 5000.0,
                       max_actions: int = 30) -> BeliefEpisode:
    diagram, world, decide = MakeBeliefEpisodeDiagram(model, task, planner, objects, starts, seed, max_actions)
    context = diagram.CreateDefaultContext()
    simulator = Simulator(diagram, context)
    decide_ctx = decide.GetMyContextFromRoot(context)
    t = 0.0
    while t < max_time and not decide.log(decide_ctx).done:
        t = min(max_time, t + 20.0)
        simulator.AdvanceTo(t)
    log = decide.log(decide_ctx)
    w = world.world(world.GetMyContextFromRoot(context))
    return BeliefEpisode([c for _, c, _ in log.history], context.get_time(), w.total_cost, log.done,
                         log.beliefs, {h: object_belief(model, b) for h, b in log.beliefs.items()})
