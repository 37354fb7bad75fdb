"""Heuristic search value iteration (HSVI2-style; Smith & Simmons), the solver Sec. 5.5
suggests beyond PBVI.

* Lower bound: alpha-vectors, initialised with the blind policies (always action a:
  ``alpha_a = (I - gamma T_a)^-1 R_a``) plus any given vectors (e.g. goal-initialised);
  improved by point-based backups (:func:`~ubot.belief.pbvi.point_backup`) at the
  beliefs the search visits.
* Upper bound: the fast informed bound (FIB) for the corners, and belief/value points
  combined by the sawtooth approximation.
* Exploration: from ``b0`` follow the action greedy in the upper bound and the
  observation with the largest weighted excess gap ``p(z) (gap(b') - eps gamma^-(t+1))``;
  update both bounds on the way back (only the explored action's Q is re-evaluated: the
  others' stale values are still upper bounds).  Dominated alpha-vectors and upper-bound
  points are pruned; the sawtooth is compiled (numba) and skips points that cannot win.

``solve`` stops when the gap at ``b0`` is under ``target_gap`` (absolute, or relative to
``|V(b0)|`` if ``relative``) or the time budget is spent, and reports both bounds.

``pbvi_seed=(points, horizon)`` starts the lower bound from a short PBVI run at the first
``b0`` (its alpha-vectors are values of conditional plans, so they are valid lower
bounds), inside the time budget.  Where the blind policies never declare the goal, a
poor lower bound keeps the trials deep (the gap test ``eps gamma^-t`` only stops them
once the gap shrinks); on the ARcube ORIENT task the seed takes the gap after 2 s from
8.1% to 5.3%.
"""

from __future__ import annotations

import time
from dataclasses import dataclass

import numpy as np
from numba import njit

from .abp import Decision
from .pbvi import AlphaVectors, _Cache, point_backup
from .pomdp import POMDP

__all__ = ["HSVI", "HsviResult", "HsviPlanner", "fast_informed_bound", "blind_policy_vectors"]


@njit(cache=True)
def _sawtooth_correction(B, idx, val, drop, order):
    """``min(0, min_i phi_i drop_i)`` per row b of B, ``phi_i = min_{s in supp b_i} b(s) / b_i(s)``
    (``idx``/``val``: each point's support, padded with an index past the last state).

    A point can lower the bound by at most its ``drop_i`` (phi <= 1), and scanning its
    support only shrinks phi, so points that cannot beat the best so far are skipped or
    left early; ``order`` lists the points by increasing ``drop`` (the most promising first),
    so once ``drop`` reaches the best correction so far the scan ends."""
    n, S = B.shape
    out = np.zeros(n)
    for r in range(n):
        best = 0.0
        for k in range(order.shape[0]):
            i = order[k]
            d = drop[i]
            if d >= best:
                break
            phi = 1.0
            for j in range(idx.shape[1]):
                s = idx[i, j]
                if s >= S:
                    break
                ratio = B[r, s] / val[i, j]
                if ratio < phi:
                    phi = ratio
                    if phi * d >= best:
                        break
            if phi * d < best:
                best = phi * d
        out[r] = best
    return out


def blind_policy_vectors(p: POMDP) -> AlphaVectors:
    S = p.n_states
    V = np.array([np.linalg.solve(np.eye(S) - p.discount * p.T[a], p.R[a]) for a in range(p.n_actions)])
    return AlphaVectors(V, np.arange(p.n_actions))


def fast_informed_bound(p: POMDP, tol: float = 1e-6, max_iter: int = 10_000) -> np.ndarray:
    """Q(s, a) of the FIB (Hauskrecht): ``R + gamma sum_z max_a' sum_s' T O Q(s', a')``."""
    TO = p.T[:, :, :, None] * p.O[:, None, :, :]  # (A, S, S', Z)
    Q = np.tile((p.R.max() / (1 - p.discount)), (p.n_actions, p.n_states))
    for _ in range(max_iter):
        # for each (a, s, z): max over a' of sum_s' TO[a, s, s', z] Q[a', s']
        inner = np.einsum("astz,bt->aszb", TO, Q, optimize=True).max(axis=3).sum(axis=2)
        new = p.R + p.discount * inner
        if np.max(np.abs(new - Q)) < tol:
            return new
        Q = new
    return Q


@dataclass
class HsviResult:
    lower: float
    upper: float
    time: float
    trials: int
    alpha_vectors: int
    upper_points: int

    @property
    def gap(self) -> float:
        return self.upper - self.lower


class HSVI:
    def __init__(self, p: POMDP, initial: AlphaVectors | None = None, max_depth: int = 200, seed: int = 0,
                 sawtooth_min_prob: float = 1e-3, pbvi_seed: tuple[int, int] | None = None):
        self.p = p
        self.pbvi_seed, self._seeded = pbvi_seed, pbvi_seed is None
        self._initial = initial
        self.sawtooth_min_prob = sawtooth_min_prob
        self._cache = _Cache(p)
        self._O_azt = np.ascontiguousarray(np.transpose(p.O, (0, 2, 1)))
        lb = blind_policy_vectors(p)
        if initial is not None:
            lb = AlphaVectors(np.vstack([lb.vectors, initial.vectors]), np.concatenate([lb.actions, initial.actions]))
        self.lower = lb.pruned()
        self.corner = fast_informed_bound(p).max(axis=0)  # upper bound at the corners
        self.points = np.zeros((0, p.n_states))
        self.point_values = np.zeros(0)
        self.max_depth = max_depth
        self._idx = np.zeros((0, 1), dtype=int)
        self._val = np.ones((0, 1))
        self._drop = np.zeros(0)
        self._order = np.zeros(0, dtype=np.int64)
        self.trials = 0
        self._updates = 0

    # ------------------------------------------------------------ bounds
    def _add_point(self, b: np.ndarray, v: float) -> None:
        """Add an upper-bound point, keeping its support (padded with the dummy state S)."""
        self.points = np.vstack([self.points, b])
        self.point_values = np.append(self.point_values, v)
        nz = np.nonzero(b > 0)[0]
        idx, val = self._idx, self._val
        if len(nz) > idx.shape[1]:  # widen the padding
            pad = len(nz) - idx.shape[1]
            idx = np.hstack([idx, np.full((len(idx), pad), self.p.n_states)])
            val = np.hstack([val, np.ones((len(val), pad))])
        row_idx = np.full(idx.shape[1], self.p.n_states)
        row_val = np.ones(idx.shape[1])
        row_idx[:len(nz)], row_val[:len(nz)] = nz, b[nz]
        self._idx, self._val = np.vstack([idx, row_idx]), np.vstack([val, row_val])
        self._drop = np.append(self._drop, v - b @ self.corner)
        self._order = np.argsort(self._drop, kind="stable")

    def prune_upper(self) -> int:
        """Drop upper-bound points the others already bound at least as tightly; returns how many."""
        keep = np.ones(len(self.points), bool)
        for i in np.argsort(-self._drop):  # the weakest points first
            keep[i] = False
            others = np.nonzero(keep)[0]
            if len(others) == 0:
                keep[i] = True
                continue
            sub = self._order_of(others)
            u = self.points[i] @ self.corner + _sawtooth_correction(
                self.points[i][None, :], self._idx, self._val, self._drop, sub)[0]
            if u > self.point_values[i] + 1e-12:
                keep[i] = True
        dropped = int((~keep).sum())
        if dropped:
            self.points, self.point_values = self.points[keep], self.point_values[keep]
            self._idx, self._val, self._drop = self._idx[keep], self._val[keep], self._drop[keep]
            self._order = np.argsort(self._drop, kind="stable")
        return dropped

    def _order_of(self, subset: np.ndarray) -> np.ndarray:
        return subset[np.argsort(self._drop[subset], kind="stable")]

    def upper_values(self, B: np.ndarray) -> np.ndarray:
        """Sawtooth for each row b of B: ``min(c.b, min_i c.b + phi_i (v_i - c.b_i))`` with
        ``phi_i = min_{s: b_i(s) > 0} b(s) / b_i(s)`` (computed over each point's support)."""
        B = np.atleast_2d(B)
        cb = B @ self.corner
        if len(self.points) == 0:
            return cb
        return cb + _sawtooth_correction(np.ascontiguousarray(B, dtype=float), self._idx, self._val, self._drop,
                                         self._order)

    def upper_value(self, b: np.ndarray) -> float:
        return float(self.upper_values(b[None, :])[0])

    def lower_value(self, b: np.ndarray) -> float:
        return self.lower.value(b)

    def _successors(self, b: np.ndarray):
        """p(z | b, a) (A, Z) and the posteriors (A, Z, S) (zero rows for impossible z)."""
        p = self.p
        joint = (b @ p.T)[:, None, :] * self._O_azt  # b T_a (.) O_a,z: (A, Z, S')
        pz = joint.sum(axis=2)
        with np.errstate(invalid="ignore", divide="ignore"):
            post = np.where(pz[..., None] > 0, joint / pz[..., None], 0.0)
        return pz, post

    def _q_upper(self, b, pz, post) -> np.ndarray:
        """Upper bound on Q(b, a).  Observations with p(z | b, a) < ``sawtooth_min_prob`` use
        the corner bound c . b' (looser, still an upper bound) instead of the sawtooth."""
        p = self.p
        flat_p = pz.ravel()
        flat_post = post.reshape(-1, p.n_states)
        ub = flat_post @ self.corner
        big = flat_p >= self.sawtooth_min_prob
        if big.any():
            ub[big] = self.upper_values(flat_post[big])
        ub = ub.reshape(p.n_actions, p.n_observations)
        return p.R @ b + p.discount * np.sum(np.where(pz > 1e-12, pz * ub, 0.0), axis=1)

    # ------------------------------------------------------------ search
    def _q_upper_action(self, b, pz, post, a: int) -> float:
        """Upper bound on Q(b, a) for one action, from the current bound."""
        p = self.p
        live = pz[a] > 1e-12
        ub = post[a, live] @ self.corner
        big = pz[a, live] >= self.sawtooth_min_prob
        if big.any():
            ub[big] = self.upper_values(post[a, live][big])
        return float(p.R[a] @ b + p.discount * (pz[a, live] @ ub))

    def _update(self, b, q_upper: np.ndarray) -> None:
        """Back both bounds up at ``b``; ``q_upper`` holds upper bounds on Q(b, .) (stale
        entries are still upper bounds: the bound only ever decreases)."""
        new = point_backup(self.p, b[None, :], self.lower, self._cache)
        if new.value(b) > self.lower.value(b) + 1e-12:
            self.lower = AlphaVectors(np.vstack([self.lower.vectors, new.vectors]),
                                      np.concatenate([self.lower.actions, new.actions]))
        v = float(np.max(q_upper))
        if v < self.upper_value(b) - 1e-12:
            self._add_point(b, v)
        self._updates += 1
        if self._updates % 64 == 0:
            self.lower = self.lower.pruned()
        if self._updates % 256 == 0:
            self.prune_upper()

    def _explore(self, b: np.ndarray, eps: float, t: int, deadline: float | None) -> None:
        gamma = self.p.discount
        if t >= self.max_depth or (deadline and time.perf_counter() > deadline):
            return
        if self.upper_value(b) - self.lower_value(b) <= eps * gamma ** (-t):
            return
        pz, post = self._successors(b)
        q = self._q_upper(b, pz, post)
        a = int(np.argmax(q))
        gaps = self.upper_values(post[a]) - self.lower.values(post[a])
        excess = np.where(pz[a] > 1e-12, pz[a] * (gaps - eps * gamma ** (-(t + 1))), -np.inf)
        z = int(np.argmax(excess))
        if np.isfinite(excess[z]):
            self._explore(post[a, z], eps, t + 1, deadline)
        # only the explored action's successors changed: refresh its Q, keep the others
        q[a] = min(q[a], self._q_upper_action(b, pz, post, a))
        self._update(b, q)

    def solve(self, b0: np.ndarray | None = None, time_budget: float = 2.0, target_gap: float = 0.01,
              relative: bool = True) -> HsviResult:
        b0 = self.p.b0 if b0 is None else np.asarray(b0, float)
        start = time.perf_counter()
        deadline = start + time_budget
        if not self._seeded:
            from .pbvi import PBVI

            n, horizon = self.pbvi_seed
            V = PBVI(self.p, n, horizon, initial=self._initial, time_budget=0.5 * time_budget).solve(b0)
            self.lower = AlphaVectors(np.vstack([self.lower.vectors, V.vectors]),
                                      np.concatenate([self.lower.actions, V.actions])).pruned()
            self._seeded = True
        while True:
            lo, hi = self.lower_value(b0), self.upper_value(b0)
            goal = target_gap * max(abs(lo), abs(hi), 1e-9) if relative else target_gap
            if hi - lo <= goal or time.perf_counter() > deadline:
                break
            self._explore(b0, goal, 0, deadline)
            self.trials += 1
        self.lower = self.lower.pruned()
        return HsviResult(self.lower_value(b0), self.upper_value(b0), time.perf_counter() - start, self.trials,
                          len(self.lower.vectors), len(self.points))


class HsviPlanner:
    """Online HSVI with the ABP's interface; the bounds persist between decisions."""

    def __init__(self, p: POMDP, time_budget: float = 2.0, target_gap: float = 0.01, initial=None, to_state=None,
                 pbvi_seed: tuple[int, int] | None = None):
        self.solver = HSVI(p, initial, pbvi_seed=pbvi_seed)
        self.p, self.time_budget, self.target_gap = p, time_budget, target_gap
        self.to_state = to_state or (lambda b: b)
        self.last: HsviResult | None = None

    def plan(self, belief, feasible=None) -> Decision:
        start = time.perf_counter()
        b = self.to_state(belief)
        self.last = self.solver.solve(b, self.time_budget, self.target_gap)
        a = self.solver.lower.action(b)
        return Decision(None, self.p.actions[a], a, self.last.lower, 0, time.perf_counter() - start)
