"""Point-based value iteration (PBVI), Sec. 4.4 (Pineau et al.).

Value function: alpha-vectors ``V = {alpha_i}`` with actions; ``V(b) = max_i alpha_i . b``.
The point-based backup (Eq. 4.19-4.22), vectorised over actions, observations, alpha
vectors and belief points with numpy:

    Gamma^{a,*}     = R(., a)                                            (4.19)
    Gamma^{a,z}_i   = gamma sum_{s'} T(., a, s') O(z, s', a) alpha_i(s')  (4.20)
    Gamma^a_b       = Gamma^{a,*} + sum_z argmax_{alpha in Gamma^{a,z}} (alpha . b)   (4.21)
    V              <- argmax_{Gamma^a_b, a in A} (Gamma^a_b . b)   for every b in B   (4.22)

Belief-point expansion (Sec. 4.4.2): from every point, one stochastic step per action;
the successor farthest (L1) from the set is added, at most doubling B.  ``solve``
alternates ``horizon`` backups and expansion until ``n_points`` points (anytime).

Budgets: ``n_points`` and ``horizon`` bound the work (the budget tests use: same seed, same
points, same vectors on any machine); ``time_budget`` [s] additionally stops the expansion
once spent, on ``clock="wall"`` (``time.perf_counter``, default) or ``"process"`` (this
process's CPU time, ``time.process_time``, which a loaded machine does not stretch).
"""

from __future__ import annotations

import time
from dataclasses import dataclass

import numpy as np
from numba import njit

from .abp import Decision
from .pomdp import POMDP, PomdpPlanner, as_belief, belief_update, clock_named

__all__ = ["AlphaVectors", "point_backup", "expand_beliefs", "PBVI", "PbviPlanner", "lower_bound_vector"]


@dataclass
class AlphaVectors:
    vectors: np.ndarray  # (k, S)
    actions: np.ndarray  # (k,)

    def values(self, B: np.ndarray) -> np.ndarray:
        return np.max(np.atleast_2d(B) @ self.vectors.T, axis=1)

    def value(self, b: np.ndarray) -> float:
        return float(np.max(self.vectors @ b))

    def action(self, b: np.ndarray) -> int:
        return int(self.actions[int(np.argmax(self.vectors @ b))])

    def pruned(self) -> "AlphaVectors":
        """Drop duplicates and vectors pointwise dominated by another (compiled)."""
        V = np.ascontiguousarray(self.vectors, dtype=float)
        keep = _undominated(V)
        return AlphaVectors(V[keep], self.actions[keep])


@njit(cache=True)
def _undominated(V):
    """``keep[i]`` unless some kept ``V[j] >= V[i]`` everywhere (of equal vectors the first is
    kept); each comparison stops at the first entry that refutes it."""
    k, S = V.shape
    keep = np.ones(k, dtype=np.bool_)
    for i in range(k):
        for j in range(k):
            if j == i or not keep[j]:
                continue
            dominates, equal = True, True
            for s in range(S):
                d = V[j, s] - V[i, s]
                if d < -1e-12:
                    dominates = False
                    break
                if d > 1e-12:
                    equal = False
            if dominates and (not equal or j < i):
                keep[i] = False
                break
    return keep


def lower_bound_vector(p: POMDP) -> np.ndarray:
    """``min_{s,a} R / (1 - gamma)``: every policy does at least this well."""
    return np.full(p.n_states, p.R.min() / (1.0 - p.discount))


class _Cache:
    """Kept for API stability: the backup below needs no precomputed tensors."""

    def __init__(self, p: POMDP):
        self.p = p


def point_backup(p: POMDP, B: np.ndarray, V: AlphaVectors, cache: _Cache | None = None) -> AlphaVectors:
    """One PBVI backup of ``V`` at the belief points ``B`` (n x S), Eq. 4.19-4.22.

    Evaluated per belief point without forming every ``Gamma^{a,z}``:
    ``alpha^{a,z}_i . b = gamma (b T_a (.) O_{a,z}) . alpha_i``, so the argmax of Eq. 4.21 costs
    n A Z S |V|, and the chosen vectors are backed up as
    ``Gamma^a_b = R_a + gamma T_a sum_z O_{a,z} (.) alpha_{best(a, z)}``.
    """
    B = np.atleast_2d(B)
    O_azt = np.transpose(p.O, (0, 2, 1))
    pred = np.transpose(B @ p.T, (1, 0, 2))  # b T_a: (n, A, S')
    joint = pred[:, :, None, :] * O_azt[None, :, :, :]  # (n, A, Z, S')
    scores = joint @ V.vectors.T  # (n, A, Z, k)
    best = np.argmax(scores, axis=3)  # Eq. 4.21's argmax
    chosen = V.vectors[best]  # (n, A, Z, S')
    W = (O_azt[None] * chosen).sum(axis=2)  # sum_z O (.) alpha: (n, A, S')
    gab = p.R[None, :, :] + p.discount * np.matmul(W[:, :, None, :], np.transpose(p.T, (0, 2, 1))[None])[:, :, 0, :]
    values = (gab * B[:, None, :]).sum(axis=2)
    a_star = np.argmax(values, axis=1)  # Eq. 4.22
    return AlphaVectors(gab[np.arange(len(B)), a_star], a_star)


def expand_beliefs(p: POMDP, B: np.ndarray, rng: np.random.Generator, max_points: int | None = None) -> np.ndarray:
    """Sec. 4.4.2: for each b, simulate one step per action; keep its farthest successor."""
    new = [b for b in B]
    cumT, cumO = np.cumsum(p.T, axis=2), np.cumsum(p.O, axis=2)
    for b in B:
        if max_points is not None and len(new) >= max_points:
            break
        candidates = []
        for a in range(p.n_actions):
            s = int(rng.choice(p.n_states, p=b))
            s2 = min(int(np.searchsorted(cumT[a, s], rng.random())), p.n_states - 1)
            z = min(int(np.searchsorted(cumO[a, s2], rng.random())), p.n_observations - 1)
            try:
                candidates.append(belief_update(p, b, a, z)[0])
            except ValueError:
                continue
        if not candidates:
            continue
        current = np.array(new)
        dist = [np.min(np.abs(current - c).sum(axis=1)) for c in candidates]
        k = int(np.argmax(dist))
        if dist[k] > 1e-9:  # thrown away if it already exists in B
            new.append(candidates[k])
    return np.array(new)


class PBVI:
    """Anytime PBVI: ``solve(b0)`` then ``policy.action(b)``."""

    def __init__(self, p: POMDP, n_points: int = 10, horizon: int = 7, seed: int = 0,
                 initial: AlphaVectors | None = None, time_budget: float | None = None, clock: str = "wall"):
        if n_points < 1 or horizon < 1:
            raise ValueError(f"PBVI needs n_points >= 1 and horizon >= 1, got {n_points}, {horizon}")
        self._now = clock_named(clock, "PBVI")
        self.p, self.n_points, self.horizon = p, n_points, horizon
        self.rng = np.random.default_rng(seed)
        self.initial = initial
        self.time_budget = time_budget
        self._cache = _Cache(p)
        self.policy: AlphaVectors | None = None
        self.points: np.ndarray | None = None

    def initial_vectors(self) -> AlphaVectors:
        V = AlphaVectors(lower_bound_vector(self.p)[None, :], np.array([0]))
        if self.initial is not None:
            V = AlphaVectors(np.vstack([V.vectors, self.initial.vectors]),
                             np.concatenate([V.actions, self.initial.actions]))
        return V

    def solve(self, b0: np.ndarray | None = None) -> AlphaVectors:
        b0 = self.p.b0 if b0 is None else as_belief(self.p, b0, "PBVI.solve")
        start = self._now()
        B = b0[None, :]
        V = self.initial_vectors()
        while True:
            for _ in range(self.horizon):
                V = self._merge(point_backup(self.p, B, V, self._cache))
            out_of_time = self.time_budget is not None and self._now() - start > self.time_budget
            if len(B) >= self.n_points or out_of_time:
                break
            grown = expand_beliefs(self.p, B, self.rng, self.n_points)
            if len(grown) == len(B):
                break
            B = grown
        self.policy, self.points = V, B
        return V

    def _merge(self, V: AlphaVectors) -> AlphaVectors:
        if self.initial is None:
            return V
        # keep the goal-initialised vectors available (they are valid lower bounds)
        return AlphaVectors(np.vstack([V.vectors, self.initial.vectors]), np.concatenate([V.actions, self.initial.actions]))


class PbviPlanner(PomdpPlanner):
    """Online PBVI with the ABP's interface: each ``plan(b)`` solves from ``b``."""

    def __init__(self, p: POMDP, n_points: int = 10, horizon: int = 7, seed: int = 0,
                 initial: AlphaVectors | None = None, to_state=None, from_state=None):
        super().__init__(p, to_state, from_state)
        self.n_points, self.horizon, self.initial = n_points, horizon, initial
        self.rng_seed = seed
        self._calls = 0

    def plan(self, belief, feasible=None) -> Decision:
        start = time.perf_counter()
        b = self.state_belief(belief)
        solver = PBVI(self.p, self.n_points, self.horizon, seed=self.rng_seed + self._calls, initial=self.initial)
        self._calls += 1
        V = solver.solve(b)
        a = self._choose(b, V, feasible)
        return Decision(None, self.p.actions[a], a, V.value(b), self.horizon, time.perf_counter() - start)
