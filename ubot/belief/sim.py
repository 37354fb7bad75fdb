"""The ATG simulator, a random policy, and the Sec. 5.3 experiments.

:class:`AtgSimulator` samples action outcomes from the true object's ATG and
observations from the observation model (Sec. 5.3.1: "the behavior of the simulated
environment is guaranteed to match the models").  :class:`RandomPolicy` picks uniformly
among the actions available from the current belief (Sec. 5.3.1).

:func:`run_recognition_episode` is one Table 5.1 trial: uniform prior, a first
observation, then at most ``max_actions`` actions until some object's posterior exceeds
``stop`` (0.95; Eq. 4.12, the robot's own test: it cannot stop on the truth it does not
know).  :func:`table_5_1` runs N trials per model-set size and method;
:func:`multi_object_episode` is the three-object scene of Sec. 5.3.3.
"""

from __future__ import annotations

import time
from dataclasses import dataclass, field

import numpy as np

from .abp import AbpConfig, ActiveBeliefPlanner, Decision
from .belief import bayes_update, object_belief, observation_update, uniform_prior
from .compiled import CompiledModel
from .episode import run_episode
from .tasks import entropy, recognition

__all__ = ["AtgSimulator", "RandomPolicy", "EpisodeResult", "run_recognition_episode", "table_5_1",
           "multi_object_episode", "summarise"]


class AtgSimulator:
    """The world: one object of the model set in one aspect node."""

    def __init__(self, model: CompiledModel, true_object: int | str, start_node: int, rng: np.random.Generator):
        self.model, self.rng = model, rng
        self.object = model.object_index(true_object) if isinstance(true_object, str) else int(true_object)
        sl = model.nodes_of(self.object)
        if not 0 <= start_node < sl.stop - sl.start:
            raise ValueError(f"start node {start_node} outside object {self.object}'s {sl.stop - sl.start} nodes")
        self.x = sl.start + int(start_node)
        self._class = next(c for c in model.classes if c.start <= self.x < c.stop)

    def __deepcopy__(self, memo) -> "AtgSimulator":
        """A copy with its own position and random stream, sharing the (read-only) model; so a
        Drake context holding simulators (``AtgWorldSystem``) copies cheaply and never shares them."""
        import copy

        new = object.__new__(AtgSimulator)
        new.__dict__.update(self.__dict__)
        new.rng = copy.deepcopy(self.rng, memo)
        return new

    @property
    def local_node(self) -> int:
        return (self.x - self._class.start) % self._class.size

    def observe(self) -> int:
        """An aspect index: the node's own with probability 1 - eps, else any other one (or drawn from
        the model's measured confusion row)."""
        m = self.model
        true = int(m.aspect_of_node[self.x])
        if m.confusion is not None:
            return int(self.rng.choice(len(m.aspect_keys), p=m.confusion[true]))
        if len(m.aspect_keys) == 1 or self.rng.random() >= m.eps:
            return true
        other = int(self.rng.integers(len(m.aspect_keys) - 1))
        return other + (other >= true)

    def step(self, action: int | str) -> float:
        """Execute ``action``: sample the outcome node; returns the action's cost [s]."""
        a = self.model.action_index(action) if isinstance(action, str) else int(action)
        c = self._class
        local = self.local_node
        row = c.blocks[a][local]
        nxt = int(self.rng.choice(c.size, p=row / row.sum()))
        cost = float(c.cost[a][local])
        self.x = self.x - local + nxt
        return cost


class RandomPolicy:
    """Uniform over the actions available at the aspect nodes with significant belief."""

    def __init__(self, model: CompiledModel, rng: np.random.Generator, alpha: float = 0.1):
        self.model, self.rng, self.alpha = model, rng, alpha

    def plan(self, beliefs, feasible=None) -> Decision:
        start = time.perf_counter()
        beliefs = beliefs if isinstance(beliefs, dict) else {None: beliefs}
        h = list(beliefs)[int(self.rng.integers(len(beliefs)))]
        b = beliefs[h]
        likely = b > self.alpha * b.max()
        options = [a for a in range(len(self.model.actions)) if self.model.available[a, likely].any()]
        if feasible is not None:
            options = [a for a in options if feasible(h, self.model.actions[a])]
        if not options:
            raise RuntimeError("no available action")
        a = options[int(self.rng.integers(len(options)))]
        return Decision(h, self.model.actions[a], a, 0.0, 0, time.perf_counter() - start)

    def update(self, belief, action, observation):
        return bayes_update(self.model, belief, action, observation)


@dataclass
class EpisodeResult:
    actions: int
    action_time: float  # sum of action costs [s]
    planning_time: float  # [s]
    object_belief: float  # posterior of the true object at the end
    entropy: float  # entropy over objects at the end
    correct: bool  # the true object has the largest posterior
    planning_times: list = field(default_factory=list)
    trace: list = field(default_factory=list)  # object beliefs after each step

    @property
    def time(self) -> float:
        return self.action_time + self.planning_time


def run_recognition_episode(model: CompiledModel, policy, true_object: int, start_node: int, rng,
                            max_actions: int = 30, stop: float = 0.95, keep_trace: bool = False) -> EpisodeResult:
    sim = AtgSimulator(model, true_object, start_node, rng)
    b = observation_update(model, uniform_prior(model), sim.observe())
    log = run_episode(model, policy, sim, b, max_actions, stop=lambda b: object_belief(model, b).max() > stop)
    ob = object_belief(model, log.final)
    trace = [object_belief(model, b) for b in log.beliefs] if keep_trace else []
    return EpisodeResult(log.actions, log.cost, float(sum(log.planning_times)), float(ob[sim.object]),
                         float(entropy(ob)), bool(np.argmax(ob) == sim.object), log.planning_times, trace)


def summarise(results: list[EpisodeResult]) -> dict:
    ob = np.array([r.object_belief for r in results])
    h = np.array([r.entropy for r in results])
    return {"object_belief_mean": float(ob.mean()), "object_belief_std": float(ob.std()),
            "entropy_mean": float(h.mean()), "entropy_std": float(h.std()),
            "actions_mean": float(np.mean([r.actions for r in results])),
            "time_mean": float(np.mean([r.time for r in results])),
            "accuracy": float(np.mean([r.correct for r in results])),
            "planning_median_s": float(np.median([t for r in results for t in r.planning_times] or [0.0])),
            "planning_max_s": float(np.max([t for r in results for t in r.planning_times] or [0.0]))}


def table_5_1(model_sets: dict, n_trials: int = 30, seed: int = 0, max_actions: int = 30,
              config: AbpConfig = AbpConfig(), progress=None) -> list[dict]:
    """Table 5.1: for each |M| (model_sets: size -> CompiledModel) and method (random, ABP)
    the same N (object, start node) trials; returns one summary row per (size, method)."""
    rows = []
    for size, model in model_sets.items():
        pick = np.random.default_rng([seed, size])
        trials = [(int(pick.integers(model.n_objects)), int(pick.integers(48 if model.classes[0].size == 48
                                                                          else model.classes[0].size)))
                  for _ in range(n_trials)]
        task = recognition(model)
        for method in ("random", "abp"):
            results = []
            for i, (obj, start) in enumerate(trials):
                rng = np.random.default_rng([seed, size, i])  # same world randomness for both methods
                policy = (RandomPolicy(model, np.random.default_rng([seed, size, i, 1])) if method == "random"
                          else ActiveBeliefPlanner(model, task, config))
                size_nodes = model.nodes_of(obj).stop - model.nodes_of(obj).start
                results.append(run_recognition_episode(model, policy, obj, start % size_nodes, rng, max_actions))
                if progress is not None:
                    progress()
            rows.append({"size": size, "method": method, **summarise(results)})
    return rows


def multi_object_episode(model: CompiledModel, policy, objects: list[int], starts: list[int], rng,
                         max_actions: int = 60, stop: float = 0.95) -> dict:
    """Sec. 5.3.3: one hypothesis per unknown object; act until every one is identified."""
    sims = {h: AtgSimulator(model, o, s, rng) for h, (o, s) in enumerate(zip(objects, starts))}
    beliefs = {h: observation_update(model, uniform_prior(model), sim.observe()) for h, sim in sims.items()}

    def condensed(bs):  # Eq. 4.12: the robot's own test, every hypothesis's belief condensed on some object
        return all(object_belief(model, bs[h]).max() > stop for h in sims)

    def identified(bs):  # ... and on the right one (the experimenter's test)
        return all(object_belief(model, bs[h])[sims[h].object] > stop for h in sims)

    log = run_episode(model, policy, sims, beliefs, max_actions, stop=condensed)
    per_h = {h: sum(d.hypothesis == h for d in log.decisions) for h in sims}
    ob = {h: object_belief(model, log.final[h]) for h in sims}
    return {"actions": log.actions, "time": log.cost, "actions_per_hypothesis": per_h,
            "identified": identified(log.final),
            "correct": all(int(np.argmax(ob[h])) == sims[h].object for h in sims)}


def orient_episode(model, ap, planner, true_object: int, start_node: int, rng, max_actions: int = 30) -> dict:
    """Sec. 5.3.4: one ORIENT episode driven by a POMDP planner over an
    :class:`~ubot.belief.atg_pomdp.AtgPomdp` until it declares ``at_goal``."""
    from .atg_pomdp import AT_GOAL

    sim = AtgSimulator(model, true_object, start_node, rng)
    b = observation_update(model, uniform_prior(model), sim.observe())
    log = run_episode(model, planner, sim, b, max_actions, halt=lambda d: d.action == AT_GOAL)
    declared = log.halted_by is not None
    return {"success": declared and bool(ap.goal[sim.x]), "actions": log.actions, "planning_times": log.planning_times,
            "declared": declared}
