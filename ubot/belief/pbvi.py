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
points, same vectors on any machine); ``time_budget`` [s] additionally stops the solve once
spent (checked between chunks of a backup, so honoured to a few ms), on ``clock="wall"``
(``time.perf_counter``, default: the time a caller waiting on it sees, stretched on a
loaded machine) or ``"process"`` (this process's CPU time, ``time.process_time``, which a
neighbour does not steal, though it adds every BLAS thread's time).  ``solve`` runs with
one BLAS thread (``blas=1``, :mod:`ubot.belief.blas`; ``None`` leaves OpenBLAS alone): its
products are too small to gain from a second one, which only spins on a shared machine.
"""

from __future__ import annotations

import time
from dataclasses import dataclass

import numpy as np
from numba import njit

from .abp import Decision
from .blas import blas_threads
from .pomdp import POMDP, PomdpPlanner, as_belief, back, belief_update, clock_named, predict

__all__ = ["AlphaVectors", "point_backup", "expand_beliefs", "PBVI", "PbviPlanner", "lower_bound_vector"]


@dataclass
class AlphaVectors:
    vectors: np.ndarray  # (k, S)
    actions: np.ndarray  # (k,)

    def values(self, B: np.ndarray) -> np.ndarray:
        return np.max(np.atleast_2d(B) @ self.vectors.T, axis=1)

    def _scores(self, b: np.ndarray) -> np.ndarray:
        """``alpha_i . b`` for every vector, over b's support when it is small (a large problem)."""
        if len(b) >= 200:
            supp = np.flatnonzero(b)
            if 2 * len(supp) < len(b):
                return self.vectors[:, supp] @ b[supp]
        return self.vectors @ b

    def value(self, b: np.ndarray) -> float:
        return float(np.max(self._scores(b)))

    def action(self, b: np.ndarray) -> int:
        return int(self.actions[int(np.argmax(self._scores(b)))])

    def pruned(self) -> "AlphaVectors":
        """Drop duplicates and vectors pointwise dominated by another (compiled)."""
        V = np.ascontiguousarray(self.vectors, dtype=float)
        keep = _undominated(V)
        return AlphaVectors(V[keep], self.actions[keep])


@njit(cache=True)
def _undominated(V):
    """``keep[i]`` unless some kept ``V[j] >= V[i]`` everywhere (of equal vectors the first is
    kept); each comparison stops at the first entry that refutes it."""
    return _dominators(V) < 0


@njit(cache=True)
def _dominators(V):
    """``by[i]``: a row that dominates row i (pointwise >=, the first of equal rows
    dominating the others) and is itself undominated, or -1 if i is undominated; the rows
    with ``by == -1`` are :func:`_undominated`'s."""
    k, S = V.shape
    by = np.full(k, -1, dtype=np.int64)
    for i in range(k):
        for j in range(k):
            if j == i or by[j] >= 0:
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
                by[i] = j
                break
    for i in range(k):  # a dominator found early may have gone since: follow to one that stays
        while by[i] >= 0 and by[by[i]] >= 0:
            by[i] = by[by[i]]
    return by


@njit(cache=True)
def _geq(x, y):
    """0 if ``x < y`` somewhere (beyond 1e-12), 1 if ``x >= y`` with ``x > y`` somewhere, 2 if equal."""
    equal = True
    for s in range(x.shape[0]):
        d = x[s] - y[s]
        if d < -1e-12:
            return 0
        if d > 1e-12:
            equal = False
    return 2 if equal else 1


@njit(cache=True)
def _merge_masks(V, W):
    """Which of a mutually undominated set V and of new vectors W to keep in their union:
    a new vector goes if a kept old one is at least as large everywhere, or a kept new one
    dominates it (of equal new vectors the first stays); then an old vector goes if a kept
    new one dominates it.  Costs |W| (|V| + |W|) S at most, not (|V| + |W|)^2 S."""
    kV = np.ones(V.shape[0], dtype=np.bool_)
    kW = np.ones(W.shape[0], dtype=np.bool_)
    for i in range(W.shape[0]):
        for j in range(V.shape[0]):
            if _geq(V[j], W[i]) > 0:
                kW[i] = False
                break
        if not kW[i]:
            continue
        for j in range(W.shape[0]):
            if j != i and kW[j]:
                g = _geq(W[j], W[i])
                if g == 1 or (g == 2 and j < i):
                    kW[i] = False
                    break
    for j in range(V.shape[0]):
        for i in range(W.shape[0]):
            if kW[i] and _geq(W[i], V[j]) > 0:
                kV[j] = False
                break
    return kV, kW


def lower_bound_vector(p: POMDP) -> np.ndarray:
    """``min_{s,a} R / (1 - gamma)``: every policy does at least this well."""
    return np.full(p.n_states, p.R.min() / (1.0 - p.discount))


class _Cache:
    """Kept for API stability: the backup below needs no precomputed tensors."""

    def __init__(self, p: POMDP):
        self.p = p


#: belief points per chunk of a backup are chosen so that its (points, A, Z, max(S, |V|))
#: intermediates hold about this many numbers (~32 MB): memory stays bounded whatever |B|
#: and |V|, and a deadline is checked between chunks
CHUNK_ENTRIES = 4_000_000


def _chunk(p: POMDP, k: int) -> int:
    return max(1, CHUNK_ENTRIES // (p.n_actions * p.n_observations * max(p.n_states, k)))


def _backup_points(p: POMDP, B: np.ndarray, V: AlphaVectors, O_azt: np.ndarray) -> AlphaVectors:
    """Eq. 4.19-4.22 at the rows of B (one chunk); see :func:`point_backup`."""
    pred = predict(p, B)  # b T_a: (n, A, S')
    joint = pred[:, :, None, :] * O_azt[None, :, :, :]  # (n, A, Z, S')
    best = np.argmax(joint @ V.vectors.T, axis=3)  # Eq. 4.21's argmax: (n, A, Z)
    W = (O_azt[None] * V.vectors[best]).sum(axis=2)  # sum_z O (.) alpha: (n, A, S')
    gab = p.R[None, :, :] + p.discount * back(p, W)
    values = (gab * B[:, None, :]).sum(axis=2)
    a_star = np.argmax(values, axis=1)  # Eq. 4.22
    return AlphaVectors(gab[np.arange(len(B)), a_star], a_star)


def point_backup(p: POMDP, B: np.ndarray, V: AlphaVectors, cache: _Cache | None = None,
                 deadline: float | None = None, now=time.perf_counter) -> AlphaVectors:
    """One PBVI backup of ``V`` at the belief points ``B`` (n x S), Eq. 4.19-4.22.

    Evaluated per belief point without forming every ``Gamma^{a,z}``:
    ``alpha^{a,z}_i . b = gamma (b T_a (.) O_{a,z}) . alpha_i``, so the argmax of Eq. 4.21 costs
    n A Z S |V|, and the chosen vectors are backed up as
    ``Gamma^a_b = R_a + gamma T_a sum_z O_{a,z} (.) alpha_{best(a, z)}`` (sparse products on a
    sparse problem).  The points go in chunks (:data:`CHUNK_ENTRIES`); past ``deadline`` (on
    the clock ``now``) the remaining chunks are skipped and only the points done so far get a
    vector (at least the first chunk is always done).
    """
    B = np.atleast_2d(B)
    O_azt = np.transpose(p.O, (0, 2, 1))
    step = _chunk(p, len(V.vectors))
    if step >= len(B):
        return _backup_points(p, B, V, O_azt)
    parts = []
    for i in range(0, len(B), step):
        if parts and deadline is not None and now() > deadline:
            break
        parts.append(_backup_points(p, B[i:i + step], V, O_azt))
    return AlphaVectors(np.vstack([q.vectors for q in parts]), np.concatenate([q.actions for q in parts]))


def expand_beliefs(p: POMDP, B: np.ndarray, rng: np.random.Generator, max_points: int | None = None,
                   deadline: float | None = None, now=time.perf_counter) -> np.ndarray:
    """Sec. 4.4.2: for each b, simulate one step per action; keep its farthest successor
    (until ``max_points``, or ``deadline`` on the clock ``now``)."""
    new = [b for b in B]
    cumT, cumO = p.cum_T, p.cum_O
    for b in B:
        if max_points is not None and len(new) >= max_points:
            break
        if deadline is not None and now() > deadline:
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
    """Anytime PBVI: ``solve(b0)`` then ``policy.action(b)``.

    Each backup is of the previous backup's vectors (``generation``: one per point, plus the
    ``initial`` ones), as in plain PBVI, but the returned set (``policy``) is the union of
    every generation, without vectors pointwise dominated by (or equal to) another (pruned
    after every backup).  Its value then never decreases anywhere and every vector is a
    backup of a set it bounds from above, so the greedy policy ``policy.action`` earns at
    least ``policy.value(b)`` from any b (the set is uniformly improvable, ``V <= H_pi V``):
    the bound describes the policy that is run.  The last generation alone, plain PBVI's
    result, loses that: a vector's plan relies on vectors of the generation before, which
    may be larger than the last one where the plan goes, so the greedy policy can fall below
    the value it claims.  The union holds at most one vector per point per backup; in
    practice far fewer (Hallway, 64 points x 420 backups: ~1,100).

    ``time_budget`` [s] is checked after every backup, inside a backup between chunks of
    points and inside the expansion between points, so it is honoured to about one
    chunk's time (a few ms); at least one chunk of one backup is always done.
    """

    def __init__(self, p: POMDP, n_points: int = 10, horizon: int = 7, seed: int = 0,
                 initial: AlphaVectors | None = None, time_budget: float | None = None, clock: str = "wall",
                 blas: int | None = 1):
        if n_points < 1 or horizon < 1:
            raise ValueError(f"PBVI needs n_points >= 1 and horizon >= 1, got {n_points}, {horizon}")
        if time_budget is not None and not time_budget > 0:
            raise ValueError(f"PBVI: time_budget must be > 0 (or None), got {time_budget}")
        self._now = clock_named(clock, "PBVI")
        self.p, self.n_points, self.horizon = p, n_points, horizon
        self.rng = np.random.default_rng(seed)
        self.initial = initial
        self.time_budget, self.blas = time_budget, blas
        self._cache = _Cache(p)
        self.policy: AlphaVectors | None = None
        self.points: np.ndarray | None = None
        self.backups = 0
        self.elapsed = 0.0  # [s] of the last solve, on its clock

    def initial_vectors(self) -> AlphaVectors:
        V = AlphaVectors(lower_bound_vector(self.p)[None, :], np.array([0]))
        if self.initial is not None:
            V = AlphaVectors(np.vstack([V.vectors, self.initial.vectors]),
                             np.concatenate([V.actions, self.initial.actions]))
        return V.pruned()

    def solve(self, b0: np.ndarray | None = None) -> AlphaVectors:
        b0 = self.p.b0 if b0 is None else as_belief(self.p, b0, "PBVI.solve")
        with blas_threads(self.blas):
            return self._solve(b0)

    def _solve(self, b0: np.ndarray) -> AlphaVectors:
        now = self._now
        start = now()
        deadline = None if self.time_budget is None else start + self.time_budget
        B = b0[None, :]
        gen = V = self.initial_vectors()
        out_of_time = False
        while not out_of_time:
            for _ in range(self.horizon):
                new = point_backup(self.p, B, gen, self._cache, deadline, now)
                # a backup cut short by the deadline covers only some points: the others keep theirs
                full = len(new.vectors) == len(B)
                new = self._with_initial(new)
                gen = new if full else self._merge(gen, new)
                V = self._merge(V, gen)
                self.backups += 1
                out_of_time = deadline is not None and now() > deadline
                if out_of_time:
                    break
            if out_of_time or len(B) >= self.n_points:
                break
            grown = expand_beliefs(self.p, B, self.rng, self.n_points, deadline, now)
            if len(grown) == len(B):
                break
            B = grown
        self.policy, self.points, self.generation = V, B, gen
        self.elapsed = now() - start
        return V

    def _with_initial(self, V: AlphaVectors) -> AlphaVectors:
        if self.initial is None:
            return V
        # keep the goal-initialised vectors available (they are valid lower bounds)
        return AlphaVectors(np.vstack([V.vectors, self.initial.vectors]), np.concatenate([V.actions, self.initial.actions]))

    @staticmethod
    def _merge(V: AlphaVectors, new: AlphaVectors) -> AlphaVectors:
        """The union without dominated or duplicate vectors (see the class docstring)."""
        kV, kW = _merge_masks(np.ascontiguousarray(V.vectors), np.ascontiguousarray(new.vectors))
        if not kW.any() and kV.all():
            return V
        return AlphaVectors(np.vstack([new.vectors[kW], V.vectors[kV]]), np.concatenate([new.actions[kW], V.actions[kV]]))


class PbviPlanner(PomdpPlanner):
    """Online PBVI with the ABP's interface: each ``plan(b)`` solves from ``b``, within
    ``n_points`` / ``horizon`` and, if given, ``time_budget`` seconds on ``clock`` ("wall":
    ``time.perf_counter``; "process": this process's CPU time, ``time.process_time``)."""

    def __init__(self, p: POMDP, n_points: int = 10, horizon: int = 7, seed: int = 0,
                 initial: AlphaVectors | None = None, to_state=None, from_state=None,
                 time_budget: float | None = None, clock: str = "wall"):
        super().__init__(p, to_state, from_state)
        clock_named(clock, "PbviPlanner")
        self.n_points, self.horizon, self.initial = n_points, horizon, initial
        self.time_budget, self.clock = time_budget, clock
        self.rng_seed = seed
        self._calls = 0

    def plan(self, belief, feasible=None) -> Decision:
        start = time.perf_counter()
        b = self.state_belief(belief)
        solver = PBVI(self.p, self.n_points, self.horizon, seed=self.rng_seed + self._calls, initial=self.initial,
                      time_budget=self.time_budget, clock=self.clock)
        self._calls += 1
        V = solver.solve(b)
        a = self._choose(b, V, feasible)
        return Decision(None, self.p.actions[a], a, V.value(b), self.horizon, time.perf_counter() - start)
