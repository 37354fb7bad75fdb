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
about |A| |X| work instead of |A| |X|^2 (``kernel="reference"``, kept as the reference).

The structured kernel (``kernel="structured"``; ``"auto"``, the default, uses it for recognition
with entropy from :data:`STRUCTURED_FROM` objects on) computes the same numbers without
touching every node for every action.  Three facts of the compiled model carry it:

1. objects of a block class share one ``size x size`` matrix per action, so objects with
   *equal belief rows* have equal predicted rows: rows are grouped (a hash, then an exact
   comparison of every row with its group's representative), and each action's outcome
   is computed once per group -- a few hundred groups instead of |M| objects after the
   first observations, when every object that never showed a seen aspect looks alike;
2. within an aspect family (:attr:`CompiledModel.families`) an object's likelihood is
   constant on each of its blocks, so ``S[c, z]`` is the predicted mass of the block on
   which object c shows z, and ``p(z | x)`` differs between the family's objects only by
   *which* aspect a block shows: a group's contribution to every aspect is one product
   with the (aspect x block) table of how many of its members show z on block g;
3. with ``u_c = p_other B[c] + (p_match - p_other) S[c, z]`` and ``N_z = sum_c u_c``,
   ``H(bel(. | z)) = log N_z - (1 / N_z) sum_c u_c log u_c``, and the sum splits into
   ``F = sum_c phi(p_other B[c])`` (all objects, ``phi(u) = u log u``) plus a correction
   ``phi(u_c) - phi(p_other B[c])`` over only the objects that show z.

The family's largest group is counted from its static table minus the other groups, and
node-level predictions are made only for the few groups heavy enough to reach the line-10
threshold, so a decision costs about |X| (reading and grouping the belief) plus the work
for the objects outside the largest groups, not |A| |X|.  No term is dropped: the gains equal the reference
kernel's up to round-off (``tests/test_belief.py`` compares decisions on random beliefs).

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

__all__ = ["AbpConfig", "Decision", "ActiveBeliefPlanner", "PlanningBudgetExceeded", "STRUCTURED_FROM"]


class PlanningBudgetExceeded(RuntimeError):
    pass


#: |M| from which kernel="auto" plans with the structured kernel.  Both give the same decisions; below
#: a few hundred objects the reference's few array passes cost less than the structured kernel's
#: fixed overhead once the belief has condensed (measured: |M| = 120, later decisions 0.9 ms vs 1.2 ms;
#: |M| = 1,000, 4.0 vs 3.1 ms; after the first observation 1.4 vs 1.0 ms and 10.3 vs 1.9 ms)
STRUCTURED_FROM = 500

_HASH = np.random.default_rng(0x5EED).random(4096) + 0.5  # row-grouping hash weights, in [0.5, 1.5)


def _phi(u: np.ndarray) -> np.ndarray:
    """``u log u`` with ``phi(0) = 0``."""
    with np.errstate(divide="ignore", invalid="ignore"):
        return np.where(u > 0, u * np.log(np.where(u > 0, u, 1.0)), 0.0)


@dataclass(frozen=True)
class AbpConfig:
    alpha: float = 0.1  # future observation update threshold (line 1); the thesis used 0.1
    depth: int | str = 1
    max_depth: int = 3
    time_budget: float | None = 0.2  # [s] for depth="auto"
    node_budget: int = 200_000  # posterior evaluations per decision, depth > 1
    cost_weighted: bool = False
    kernel: str = "auto"  # "structured", "reference" (see the module docstring) or "auto": structured from
    #                       STRUCTURED_FROM objects on, for recognition with entropy

    def __post_init__(self):
        if not 0.0 < self.alpha <= 1.0:
            raise ValueError(f"AbpConfig.alpha = {self.alpha} must be in (0, 1]")
        if self.kernel not in ("auto", "structured", "reference"):
            raise ValueError(f"AbpConfig.kernel = {self.kernel!r} must be 'auto', 'structured' or 'reference'")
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
        self._deadline = None
        # the structured kernel needs cells = objects and the entropy metric; anything else runs the reference
        applies = (task.metric_name == "entropy" and task.n_cells == model.n_objects
                   and np.array_equal(task.cell_of_node, model.object_of_node))
        self.structured = applies and (config.kernel == "structured" or
                                       (config.kernel == "auto" and model.n_objects >= STRUCTURED_FROM))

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

    def _taus(self, b: np.ndarray, depth: int, m_now: float) -> np.ndarray:
        """Expected metric after each action and (depth - 1) further best actions."""
        model = self.model
        if depth == 1:
            if self.structured:
                return self._structured_taus(b, m_now)
            return np.array([self._grouped_tau(model.predict(b, a), m_now) for a in range(len(model.actions))])
        taus = np.empty(len(model.actions))
        for a in range(len(model.actions)):
            b_bar = model.predict(b, a)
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
                tau += wz * float(self._taus(post, depth - 1, self.task.metric(post)).min())
            taus[a] = tau
        return taus

    # ------------------------------------------------------- structured kernel
    def _row_groups(self, rows: np.ndarray, family: np.ndarray):
        """Equal rows of one family grouped exactly: (representatives, group of each row, multiplicities).
        The key is a hash of the row plus 4 x family (a belief row sums to at most 1, the hash to under 1.5);
        every row is then compared with its group's representative, and a mismatch gets its own group."""
        key = (rows * _HASH[:rows.shape[1]]).sum(axis=1) + 4.0 * family  # no BLAS: threads cost on a busy machine
        _, first, inv, mult = np.unique(key, return_index=True, return_inverse=True, return_counts=True)
        inv = inv.ravel()
        reps = rows[first]
        bad = np.flatnonzero(~(rows == reps[inv]).all(axis=1))
        if len(bad):
            np.subtract.at(mult, inv[bad], 1)
            inv[bad] = len(first) + np.arange(len(bad))
            first = np.concatenate([first, bad])
            reps = rows[first]
            mult = np.concatenate([mult, np.ones(len(bad), dtype=mult.dtype)])
        return reps, first, inv, mult

    def _structured_taus(self, b: np.ndarray, m_now: float) -> np.ndarray:
        """tau for every action (lines 8-18), equal to :meth:`_grouped_tau`'s, via the three facts above.

        Predicted rows node by node are needed only for the threshold of line 10, and only for groups
        heavy enough to hold a node above it: a node's predicted belief is at most its object's mass B
        (rows are stochastic), so a group with ``B <= alpha L`` -- L a predicted node belief already
        found -- has no node above ``alpha max bel_bar`` and cannot hold the maximum.  Every other
        group needs only its blocks' predicted masses, one product with ``T_a G`` per family."""
        from scipy.sparse import csr_matrix

        model, alpha = self.model, self.config.alpha
        n_a, nz = len(model.actions), len(model.aspect_keys)
        p_o, d = model.p_other, model.p_match - model.p_other
        work = []
        for sh in model.family_shapes:
            rows = (b[sh.start:sh.start + sh.size * len(sh.family)].reshape(-1, sh.size) if sh.nodes is None
                    else b[sh.nodes])
            reps, first, inv, mult = self._row_groups(rows, sh.family)
            fam = sh.family[first]  # each group's family
            V = np.zeros((len(reps), sh.n_blocks, 4 * n_a))  # per group and block: S, psi, W, I per action
            for j, TG in enumerate(sh.TG):
                sel = np.flatnonzero(fam == j)
                V[sel, :, :n_a] = (reps[sel] @ TG).reshape(len(sel), sh.n_blocks, n_a)  # S: mass per block
            work.append((sh, reps, inv, mult, fam, reps.sum(axis=1), V))

        def predicted(sh, reps, fam, groups):  # (len(groups), A, size): rows after each action
            bar = np.empty((len(groups), n_a, sh.size))
            for j, T in enumerate(sh.T):
                sel = np.flatnonzero(fam[groups] == j)
                bar[sel] = (reps[groups[sel]] @ T).reshape(len(sel), n_a, sh.size)
            return bar

        # L: the heaviest group's largest predicted node belief per action, a lower bound on the maximum
        heaviest = max(range(len(work)), key=lambda i: work[i][5].max())
        sh, reps, inv, mult, fam, mass, V = work[heaviest]
        L = predicted(sh, reps, fam, np.array([int(np.argmax(mass))]))[0].max(axis=1)
        cut = alpha * L.min() / (1.0 + 1e-9)  # margin for round-off in the sums
        peak, heavy = np.zeros(n_a), []
        for sh, reps, inv, mult, fam, mass, V in work:
            groups = np.flatnonzero(mass > cut)
            bar = predicted(sh, reps, fam, groups)
            if len(groups):
                np.maximum(peak, bar.max(axis=(0, 2)), out=peak)
            heavy.append((groups, bar))
        thr = alpha * peak  # line 10: bel_bar(x) > alpha max bel_bar, per action
        F = total = 0.0  # sum_c phi(p_other B[c]); sum_c B[c] (1 up to round-off)
        out = np.zeros((nz, 4 * n_a))
        rows_z, cols, vals, offset = [], [], [], 0
        for (sh, reps, inv, mult, fam, mass, V), (groups, bar) in zip(work, heavy):
            k = sh.n_blocks
            above = bar > thr[None, :, None]
            V[groups, :, 2 * n_a:3 * n_a] = (np.where(above, bar, 0.0) @ sh.G).transpose(0, 2, 1)  # W
            V[groups, :, 3 * n_a:] = (above @ sh.G).transpose(0, 2, 1)  # I: nodes above, per block
            u0 = p_o * mass
            phi0 = _phi(u0)
            V[:, :, n_a:2 * n_a] = _phi(u0[:, None, None] + d * V[:, :, :n_a]) - phi0[:, None, None]  # psi
            F += float(mult @ phi0)
            total += float(mult @ mass)
            # each family's largest group counts through the family's static table, the others as corrections
            modal = np.array([np.flatnonzero(fam == j)[np.argmax(mult[fam == j])] for j in range(len(sh.T))])
            out += sh.static @ V[modal].reshape(len(modal) * k, 4 * n_a)
            is_modal = np.zeros(len(mult), dtype=bool)
            is_modal[modal] = True
            others = np.flatnonzero(~is_modal[inv])
            if len(others):
                groups, local = np.unique(inv[others], return_inverse=True)
                rows_z.append(sh.labels[others].ravel())
                cols.append(offset + (local.ravel()[:, None] * k + np.arange(k)).ravel())
                vals.append((V[groups] - V[modal[fam[groups]]]).reshape(len(groups) * k, 4 * n_a))
                offset += len(groups) * k
        if offset:
            rz = np.concatenate(rows_z)
            out += csr_matrix((np.ones(len(rz)), (rz, np.concatenate(cols))), shape=(nz, offset)) @ np.vstack(vals)
        P, D, W, I = (out[:, i * n_a:(i + 1) * n_a] for i in range(4))
        seen = I > 0.5  # z is predicted (line 11) by at least one node above the threshold
        W = np.where(seen, W, 0.0)
        N = np.where(seen, p_o * total + d * P, 1.0)
        H = np.log(N) - (F + D) / N
        return (W * H).sum(axis=0) + np.maximum(0.0, 1.0 - W.sum(axis=0)) * m_now

    def gains(self, b: np.ndarray, depth: int = 1) -> np.ndarray:
        """IG(a) for every action (line 19), cost-weighted if configured (Sec. 4.3.5)."""
        b = check_belief(b, self.model.n)
        m_now = self.task.metric(b)
        g = m_now - self._taus(b, depth, m_now)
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
