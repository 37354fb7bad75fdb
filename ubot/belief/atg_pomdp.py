"""ATG models as POMDPs for PBVI / HSVI (Sec. 4.4.3).

States are the compiled model's aspect nodes plus *heaven* and *hell*; actions are the
model's actions plus ``at_goal``; observations are the aspects plus ``end``.  Executing
``at_goal`` in a goal node (the task partition's c_1) moves to heaven, elsewhere to hell;
both self-loop under every action and are seen as ``end``.  Rewards are minus the action
costs (an action an ATG does not offer at a node costs the maximum), zero in heaven and
minus the maximal cost in hell.  The initial alpha-vectors
include the value of declaring the goal at once (0 in goal nodes, the discounted hell
value elsewhere): "alpha-vectors initialised from known goal states" (Sec. 4.4.3).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .compiled import CompiledModel
from .pbvi import AlphaVectors
from .pomdp import POMDP
from .tasks import TaskPartition

__all__ = ["AtgPomdp", "atg_pomdp", "AT_GOAL", "HEAVEN", "HELL"]

AT_GOAL, HEAVEN, HELL = "at_goal", "heaven", "hell"


@dataclass
class AtgPomdp:
    pomdp: POMDP
    model: CompiledModel
    goal: np.ndarray  # bool over X
    initial: AlphaVectors

    @property
    def heaven(self) -> int:
        return self.model.n

    @property
    def hell(self) -> int:
        return self.model.n + 1

    def to_state(self, belief_over_x: np.ndarray) -> np.ndarray:
        return np.concatenate([np.asarray(belief_over_x, float), [0.0, 0.0]])

    def from_state(self, belief: np.ndarray) -> np.ndarray:
        """Back to the aspect nodes; refuses a belief with mass in heaven or hell (the task
        has ended there)."""
        end = float(belief[self.model.n:].sum())
        if end > 1e-9:
            raise ValueError(f"the belief has {end:.3g} of its mass in heaven/hell: the task has ended")
        return np.asarray(belief[:self.model.n], float)


def atg_pomdp(model: CompiledModel, task: TaskPartition, discount: float = 0.95, b0=None) -> AtgPomdp:
    if task.goal_cell is None:
        raise ValueError(f"task '{task.name}' has no goal subset: PBVI needs an orient or find task (Sec. 4.4.3)")
    n, A, Z = model.n, len(model.actions), len(model.aspect_keys)
    goal = task.cell_of_node == task.goal_cell
    S = n + 2
    T = np.zeros((A + 1, S, S))
    for a in range(A):
        T[a, :n, :n] = model.transition_matrix(a).toarray()
    T[:, n, n] = 1.0
    T[:, n + 1, n + 1] = 1.0
    T[A, np.nonzero(goal)[0], n] = 1.0
    T[A, np.nonzero(~goal)[0], n + 1] = 1.0
    O = np.zeros((A + 1, S, Z + 1))
    if model.confusion is not None:
        lik = model.confusion[model.aspect_of_node].copy()
    else:
        lik = np.full((n, Z), model.p_other)
        lik[np.arange(n), model.aspect_of_node] = model.p_match
    O[:, :n, :Z] = lik
    O[:, n:, Z] = 1.0
    c_max = float(model.cost_of.max())
    R = np.zeros((A + 1, S))
    R[:A, :n] = np.where(model.available, -model.cost_of, -c_max)  # an action the ATG lacks is no free wait
    R[:, n + 1] = -c_max
    b = np.full(n, 1.0 / n) if b0 is None else np.asarray(b0, float)
    pomdp = POMDP([f"x{i}" for i in range(n)] + [HEAVEN, HELL], list(model.actions) + [AT_GOAL],
                  [f"z{i}" for i in range(Z)] + ["end"], T, O, R, discount, np.concatenate([b, [0.0, 0.0]]))
    hell_value = -c_max / (1 - discount)
    declare = np.where(np.concatenate([goal, [True, False]]), 0.0, discount * hell_value)
    declare[n + 1] = hell_value
    return AtgPomdp(pomdp, model, goal, AlphaVectors(declare[None, :], np.array([A])))
