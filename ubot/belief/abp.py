"""The Active Belief Planner (ABP): Algorithm 2, Sec. 4.3.4-4.3.5.

Greedy 1-ply (Algorithm 2): for every action ``a`` the process update gives
``bel_bar`` (line 8); aspect nodes with ``bel_bar(x) > alpha max bel_bar`` (line 10)
predict the observation ``z = ATG(x)`` (their aspect, line 11), whose observation update
(line 13) is scored with the task metric M over the partition (lines 14-15); nodes below
the threshold contribute the current metric (line 17).  With
``tau_a = sum_x bel_bar(x) m(x)``, the information gain is ``IG(a) = M(c_t) - tau_a``
(line 19).

Equivalent expected observations give the same posterior, so they are *grouped*: for
each predicted aspect z the posterior's cell beliefs follow from two sums,
``S[c, z] = sum_{x in c, aspect(x) = z} bel_bar(x)`` and ``B[c] = sum_{x in c} bel_bar(x)``:
``bel(c | z) = eta (p_match S[c, z] + p_other (B[c] - S[c, z]))``.  One decision costs
about |A| |X| work instead of |A| |X|^2.

Extensions:

* depth-d expectimax over (action, expected observation) -- ``depth=d`` -- and the
  automatic depth increase as belief condenses (``depth="auto"``: iterative deepening up
  to ``max_depth`` while ``time_budget`` and ``node_budget`` allow; condensed belief has
  few predicted observations, so deeper trees fit),
* ``cost_weighted``: IG divided by the expected action cost, minimising time instead of
  the number of actions (Sec. 4.3.5),
* several hypotheses: the best (hypothesis, action) over all; a ``feasible(h, action)``
  callback vetoes actions and the next best is returned (Algorithm 2, lines 21-23).
"""

from __future__ import annotations

import time
from dataclasses import dataclass, field

import numpy as np

from .belief import bayes_update, check_belief
from .compiled import CompiledModel
from .tasks import TaskPartition

__all__ = ["AbpConfig", "Decision", "ActiveBeliefPlanner", "PlanningBudgetExceeded"]


class PlanningBudgetExceeded(RuntimeError):
    pass


@dataclass(frozen=True)
class AbpConfig:
    alpha: float = 0.1  # future observation update threshold (line 1); the thesis used 0.1
    depth: int | str = 1
    max_depth: int = 3
    time_budget: float | None = 0.2  # [s] for depth="auto"
    node_budget: int = 200_000  # posterior evaluations per decision, depth > 1
    cost_weighted: bool = False

    def __post_init__(self):
        if not 0.0 < self.alpha <= 1.0:
            raise ValueError(f"AbpConfig.alpha = {self.alpha} must be in (0, 1]")
        if self.depth != "auto" and not (isinstance(self.depth, int) and self.depth >= 1):
            raise ValueError(f"AbpConfig.depth = {self.depth!r} must be an integer >= 1 or 'auto'")


@dataclass
class Decision:
    hypothesis: object
    action: str
    action_index: int
    gain: float
    depth: int
    planning_time: float
    ranking: list = field(default_factory=list)  # [(gain, hypothesis, action), ...] best first


class ActiveBeliefPlanner:
    """``plan(belief or {h: belief}) -> Decision``; ``update(belief, action, z) -> belief``."""

    def __init__(self, model: CompiledModel, task: TaskPartition, config: AbpConfig = AbpConfig()):
        if len(task.cell_of_node) != model.n:
            raise ValueError(f"task '{task.name}' partitions {len(task.cell_of_node)} nodes; the model has {model.n}")
        self.model, self.task, self.config = model, task, config
        self._nodes = 0

    # ------------------------------------------------------------ Algorithm 2
    def _grouped_tau(self, b_bar: np.ndarray, m_now: float) -> float:
        """tau for one predicted belief (lines 9-18), with equivalent observations grouped."""
        model, task = self.model, self.task
        above = b_bar > self.config.alpha * b_bar.max()
        w_all = np.bincount(model.aspect_of_node[above], weights=b_bar[above], minlength=len(model.aspect_keys))
        zs = np.nonzero(w_all)[0]
        w = w_all[zs]
        below = max(0.0, 1.0 - w.sum())
        groups = [model.nodes_with_aspect(int(z)) for z in zs]
        idx = np.concatenate(groups)
        zi = np.repeat(np.arange(len(zs)), [len(g) for g in groups])
        S = np.bincount(task.cell_of_node[idx] * len(zs) + zi, weights=b_bar[idx],
                        minlength=task.n_cells * len(zs)).reshape(task.n_cells, len(zs))
        B = task.cell_belief(b_bar)
        post = model.p_other * B[:, None] + (model.p_match - model.p_other) * S
        post /= post.sum(axis=0, keepdims=True)
        return float(w @ task.metric_of_cells(post) + below * m_now)

    def _q(self, b: np.ndarray, a: int, depth: int, m_now: float) -> float:
        """Expected metric after action a and (depth - 1) further best actions."""
        b_bar = self.model.predict(b, a)
        if depth == 1:
            return self._grouped_tau(b_bar, m_now)
        model = self.model
        above = b_bar > self.config.alpha * b_bar.max()
        zs, inverse = np.unique(model.aspect_of_node[above], return_inverse=True)
        w = np.bincount(inverse, weights=b_bar[above], minlength=len(zs))
        tau = max(0.0, 1.0 - w.sum()) * m_now
        for z, wz in zip(zs, w):
            self._nodes += 1
            if self._nodes > self.config.node_budget or (self._deadline and time.perf_counter() > self._deadline):
                raise PlanningBudgetExceeded
            post = b_bar * model.likelihood(int(z))
            post /= post.sum()
            m_post = self.task.metric(post)
            tau += wz * min(self._q(post, a2, depth - 1, m_post) for a2 in range(len(model.actions)))
        return tau

    def gains(self, b: np.ndarray, depth: int = 1) -> np.ndarray:
        """IG(a) for every action (line 19), cost-weighted if configured (Sec. 4.3.5)."""
        b = check_belief(b, self.model.n)
        m_now = self.task.metric(b)
        g = np.array([m_now - self._q(b, a, depth, m_now) for a in range(len(self.model.actions))])
        if self.config.cost_weighted:
            g = g / np.maximum(self.model.cost_of @ b, 1e-9)
        return g

    def _gains_with_depth(self, b: np.ndarray) -> tuple[np.ndarray, int]:
        cfg = self.config
        self._nodes = 0
        if cfg.depth != "auto":
            self._deadline = None
            return self.gains(b, cfg.depth), cfg.depth
        self._deadline = None if cfg.time_budget is None else time.perf_counter() + cfg.time_budget
        best, depth = self.gains(b, 1), 1
        for d in range(2, cfg.max_depth + 1):
            try:
                best, depth = self.gains(b, d), d
            except PlanningBudgetExceeded:
                break
        self._deadline = None
        return best, depth

    def plan(self, beliefs, feasible=None) -> Decision:
        """Best (hypothesis, action); ``feasible(h, action) -> bool`` vetoes (lines 21-23)."""
        start = time.perf_counter()
        beliefs = beliefs if isinstance(beliefs, dict) else {None: beliefs}
        ranking, depths = [], []
        for h, b in beliefs.items():
            g, d = self._gains_with_depth(b)
            depths.append(d)
            ranking += [(float(g[a]), h, a) for a in range(len(g))]
        ranking.sort(key=lambda r: -r[0])
        for gain, h, a in ranking:
            action = self.model.actions[a]
            if feasible is None or feasible(h, action):
                return Decision(h, action, a, gain, min(depths), time.perf_counter() - start,
                                [(gg, hh, self.model.actions[aa]) for gg, hh, aa in ranking])
        raise RuntimeError("every action of every hypothesis was vetoed as infeasible")

    def update(self, belief: np.ndarray, action, observation) -> np.ndarray:
        return bayes_update(self.model, belief, action, observation)
