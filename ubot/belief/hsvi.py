"""Heuristic search value iteration (HSVI2-style; Smith & Simmons 2004, 2005), the solver
Sec. 5.5 suggests beyond PBVI, with SARSOP's target propagation and pruning
(Kurniawati, Hsu & Lee 2008).

* Lower bound (:class:`~ubot.belief.bounds.LowerBound`): alpha-vectors, initialised with the
  blind policies (always action a: ``alpha_a = (I - gamma T_a)^-1 R_a``) plus any given
  vectors (e.g. goal-initialised), improved by point-based backups (Eq. 4.19-4.22, as
  :func:`~ubot.belief.pbvi.point_backup`) at the beliefs the search visits.
* Upper bound (:class:`~ubot.belief.bounds.UpperBound`): the smaller of the fast informed
  bound's vectors and the sawtooth over visited beliefs (on the FIB's corners).  The
  vectors matter on ATG tasks: next to a goal corner with a thin tail of doubt, declaring
  costs ``gamma p(not goal) c_max / (1 - gamma)``, far steeper than the corners' slope, and the
  sawtooth alone generalises a stored point only to beliefs whose every entry is at least
  ``phi`` times the point's.
* Exploration: from ``b0`` follow the action greedy in the upper bound and the observation
  with the largest weighted excess gap ``p(z) (gap(b') - eps gamma^-(t+1))``; update both
  bounds on the way back (only the explored action's Q is re-evaluated: the others' stale
  values are still upper bounds).
* Trial precision (SARSOP's, ``trial_fraction``): a trial's ``eps`` is not the goal but
  ``max(goal, trial_fraction * gap(b0))`` (SARSOP's default fraction 0.5), so early trials
  stop shallow, where the bounds are loosest, instead of diving to the depth the final gap
  needs.  Measured on the process clock (before the archive below, compiled trials with
  loop backups): Tiger to 1% in 0.013 s instead of 0.042 s (the
  goal of the run 0.1%), Hallway after 30 s [1.002, 1.195] instead of [0.997, 1.204],
  RockSample(5, 5) after 15 s 2.47% instead of 2.54%; on the ARcube ORIENT first beliefs
  the median to 1% 0.57 s instead of 0.62 s (the slowest 1.48 s instead of 1.35 s).
  ``trial_fraction=0`` is HSVI's fixed ``eps``.
* Termination of a trial: HSVI's ``gap(b) <= eps gamma^-t`` or the target handed down from
  the parent (SARSOP): b's parent reaches its target ``G`` once ``gamma sum_z p(z) gap_z <= G``,
  so the child z may stop at ``(G / gamma - sum_{z' != z} p(z') gap_z') / p(z)``.  A rare
  observation gets a large target and the trial stops there, instead of following an
  unlikely branch (or an action that keeps failing into the same belief) to the depth limit.
* Corners (``corner_updates``, problems of at most ``CORNER_STATES`` states): after each
  trial both bounds are backed up at every corner ``e_s`` and the sawtooth's corner values
  lowered to the backed-up ones (any upper bounds at the corners keep it an upper bound).
* Pruning: pointwise-dominated vectors, and (``witness_pruning``) vectors that are best at
  no stored belief, except that a kept vector's children (the vectors its plan continues
  with) move to an archive that the executed policy (:attr:`HSVI.lower`) still reads, so
  that the greedy policy earns the bound (:class:`~ubot.belief.bounds.LowerBound`);
  upper-bound points that the others already bound.
* Compiled trials (``compiled``, by default on every problem with dense arrays): a trial
  runs as one numba function on the bounds' arrays (:mod:`ubot.belief.hsvi_trial`, the
  same choices and backups as :meth:`HSVI._explore`, which sparse problems keep); the
  prunings follow at the same update counts, between trials.  Tiger spent ~330 us per
  belief backed up in numpy calls' overhead, ~2,800 of them to a 1% gap: 1.6 CPU-s then,
  0.04 s compiled.

Each can be switched off (``fib_vectors``, ``propagate_targets``, ``witness_pruning``,
``corner_updates``, ``compiled``, ``trial_fraction=0``).  On
the ARcube ORIENT task (six first beliefs and the uniform prior, median / slowest time to
a 1% gap) all three give 0.44 / 1.3 s; without the FIB's vectors 1.2 / 4.8 s, without
targets 0.9 / 3.5 s, without witness pruning 0.6 / 2.4 s (``notebooks/pomdp_solvers.ipynb``).

``solve`` stops when the gap at ``b0`` is under ``target_gap`` (absolute, or relative to
``max(|lower|, |upper|)`` if ``relative``), or a budget is spent, and reports both.  Two
budgets, either or both:

* ``time_budget`` [s], for users and benchmarks.  ``clock="wall"`` (default) counts wall
  time (``time.perf_counter``): what a robot waiting on a decision sees, but it stretches
  on a loaded machine (another process sharing the core halves the trials in a second).
  ``clock="process"`` counts this process's CPU time (``time.process_time``), which a
  neighbour does not steal, though it adds every thread's time (BLAS) and so may run
  ahead of the wall clock.  The initialisation and ``solve`` therefore run with one BLAS
  thread (``blas=1``; ``None`` leaves OpenBLAS as it is, see :mod:`ubot.belief.blas`): with
  two, a fresh ARcube ORIENT solve ran 16 trials in 2 CPU-s instead of 43 in 0.9 s.
  A compiled trial reads the clock only when it ends (the numpy search at every belief),
  so a budget may be overrun by one trial: on these problems a few ms (Tiger ~1 ms,
  ARcube ~15 ms, Hallway ~60 ms).
* ``max_trials``: a number of trials (from ``b0`` down to a stop), for tests and for
  reproducible runs: the search has no randomness, so the same trials give the same bounds
  on any machine.  ``time_budget=None, max_trials=n`` is a pure trial budget.

Initialisation scales to large problems: on a sparse problem (``POMDP.sparse``: >= 200
states, T at most 5% nonzeros) every transition product is sparse, the blind policies are
sparse LU solves and the FIB is iterated with a sparse (A Z S) x S operator (no dense
A x S x S x Z array), from the QMDP bound (tighter than the flat ``max R / (1 - gamma)``),
for at most ``fib_budget`` seconds on ``clock`` (every iterate is an upper bound, so a cut
iteration is still sound).  ``init_time`` reports what it took.

``pbvi_seed=(points, horizon)`` starts the lower bound from a short PBVI run at the first
``b0`` (its last generation of alpha-vectors, one per point: values of conditional plans,
so valid lower bounds), inside half the time budget if there is one (else PBVI's own
point budget).  The search reads only that generation; the executed policy (:attr:`lower`)
also PBVI's whole union, where the generation's plans continue.
"""

from __future__ import annotations

import time
from dataclasses import dataclass, field

import numpy as np

from .abp import Decision
from .blas import blas_threads
from .bounds import LowerBound, UpperBound, blind_policy_vectors, fast_informed_bound
from .hsvi_trial import corner_values, trial
from .pbvi import AlphaVectors
from .pomdp import POMDP, PomdpPlanner, as_belief, back, clock_named, predict

__all__ = ["HSVI", "HsviResult", "HsviPlanner", "fast_informed_bound", "blind_policy_vectors"]

#: corner backups after each trial, on problems of at most this many states (see
#: ``HSVI._update_corners``): Tiger closes to 1% in 51 trials instead of 59; on Hallway (60
#: states) the 60 backups per trial cost more than they gain (12 CPU-s: gap 0.285 with them,
#: 0.261 without), on the ARcube ORIENT task (50) about break even
CORNER_STATES = 16


@dataclass
class HsviResult:
    lower: float
    upper: float
    time: float  # [s] on the solve's clock (wall or process CPU time)
    trials: int
    alpha_vectors: int
    upper_points: int
    trace: list = field(default_factory=list)  # (seconds into the solve, lower, upper) after each trial

    @property
    def gap(self) -> float:
        """``upper - lower``, floored at 0 (the bounds can cross by rounding, ~1e-14)."""
        return max(self.upper - self.lower, 0.0)

    @property
    def relative_gap(self) -> float:
        """The gap relative to ``max(|lower|, |upper|)``, the measure ``solve`` stops on."""
        return self.gap / max(abs(self.lower), abs(self.upper), 1e-9)


class HSVI:
    def __init__(self, p: POMDP, initial: AlphaVectors | None = None, max_depth: int = 200,
                 sawtooth_min_prob: float = 1e-3, pbvi_seed: tuple[int, int] | None = None,
                 propagate_targets: bool = True, witness_pruning: bool = True, fib_vectors: bool = True,
                 fib_budget: float | None = 5.0, clock: str = "wall", corner_updates: bool = True,
                 blas: int | None = 1, compiled: bool | None = None, trial_fraction: float = 0.5):
        now = clock_named(clock, "HSVI")
        start = now()
        self.blas = blas
        if not 0.0 <= trial_fraction < 1.0:
            raise ValueError(f"HSVI: trial_fraction must be in [0, 1), got {trial_fraction}")
        self.trial_fraction = float(trial_fraction)
        # the compiled trial (hsvi_trial) works on the dense arrays; sparse problems keep numpy's
        self.compiled = (not p.sparse) if compiled is None else bool(compiled)
        if self.compiled and p.sparse:
            raise ValueError("HSVI: the compiled trial needs a problem with dense arrays (POMDP.sparse is set)")
        with blas_threads(blas):
            self._init(p, initial, max_depth, sawtooth_min_prob, pbvi_seed, propagate_targets, witness_pruning,
                       fib_vectors, fib_budget, clock, corner_updates)
        self.init_time = now() - start  # [s] on ``clock``: the bounds' initialisation

    def _init(self, p, initial, max_depth, sawtooth_min_prob, pbvi_seed, propagate_targets, witness_pruning,
              fib_vectors, fib_budget, clock, corner_updates) -> None:
        self.p = p
        self.pbvi_seed, self._seeded = pbvi_seed, pbvi_seed is None
        self._initial = initial
        self.sawtooth_min_prob = sawtooth_min_prob
        self.max_depth = max_depth
        self.propagate_targets, self.witness_pruning = propagate_targets, witness_pruning
        self.corner_updates = corner_updates
        self._O_azt = np.ascontiguousarray(np.transpose(p.O, (0, 2, 1)))
        self._T = None if p.sparse else np.ascontiguousarray(p.T, dtype=float)
        lb = blind_policy_vectors(p)
        if initial is not None:
            lb = AlphaVectors(np.vstack([lb.vectors, initial.vectors]), np.concatenate([lb.actions, initial.actions]))
        self._lower = LowerBound(lb, p.n_observations)
        self.upper = UpperBound(fast_informed_bound(p, time_budget=fib_budget, clock=clock), fib_vectors)
        self._roots: list[np.ndarray] = []
        self.trials = 0
        self._updates = 0

    # ------------------------------------------------------------ bounds
    @property
    def lower(self) -> AlphaVectors:
        """The lower bound's alpha-vectors with the archived ones their plans continue with
        (:class:`~ubot.belief.bounds.LowerBound`): a policy, ``lower.action(b)``, that earns
        at least ``lower.value(b)``."""
        return self._lower.policy

    def upper_values(self, B: np.ndarray) -> np.ndarray:
        return self.upper.values(B)

    def upper_value(self, b: np.ndarray) -> float:
        return self.upper.value(b)

    def lower_value(self, b: np.ndarray) -> float:
        return self._lower.value(b)

    def _successors(self, b: np.ndarray):
        """p(z | b, a) (A, Z), the posteriors (A, Z, S) (zero rows for impossible z) and the
        unnormalised ``b T_a (.) O_a,z`` they come from."""
        p = self.p
        joint = predict(p, b)[0][:, None, :] * self._O_azt  # (A, Z, S')
        pz = joint.sum(axis=2)
        post = np.divide(joint, pz[..., None], out=np.zeros_like(joint), where=pz[..., None] > 0)
        return pz, post, joint

    def _lower_backup(self, b: np.ndarray, joint: np.ndarray, kids: bool = False):
        """Eq. 4.19-4.22 at b (as :func:`~ubot.belief.pbvi.point_backup`, on b's successors):
        for each (a, z) the vector best at ``b T_a (.) O_a,z``, then
        ``alpha_a = R_a + gamma T_a sum_z O_a,z (.) alpha_{a,z}`` and the best a at b:
        ``(alpha, a)``, and with ``kids`` the ids of the vectors ``alpha_{a,z}`` too."""
        p, V = self.p, self._lower.matrix
        A, Z, S = joint.shape
        flat = joint.reshape(A * Z, S)
        cols = np.flatnonzero(flat.any(axis=0)) if S >= 200 else None  # the support: small on a large problem
        if cols is not None and 2 * len(cols) < S:
            best = np.argmax(flat[:, cols] @ self._lower.columns(cols), axis=1).reshape(A, Z)
        else:
            best = np.argmax(flat @ V.T, axis=1).reshape(A, Z)
        W = np.einsum("azs,azs->as", self._O_azt, V[best])
        alphas = p.R + p.discount * back(p, W[None])[0]
        a = int(np.argmax(alphas @ b))
        if kids:
            return alphas[a], a, self._lower.ids[best[a]]
        return alphas[a], a

    def _upper_q(self, b: np.ndarray, pz: np.ndarray, post: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Upper bounds on Q(b, a) (A,) and on V at the posteriors (A, Z):
        ``Q(b, a) <= R_a . b + gamma sum_z p(z | b, a) U(b_az)``.

        Lazily: every action first gets the FIB at its posteriors; then, best first, actions
        get the full bound at the posteriors with ``p(z | b, a) >= sawtooth_min_prob`` until
        the next action's FIB value cannot beat the best refined one.  Every entry stays an
        upper bound and the maximum is that of refining them all."""
        S = self.p.n_states
        ub = self.upper.fib_values(post.reshape(-1, S)).reshape(pz.shape)
        q = self._q(b, pz, ub)
        best = -np.inf
        for a in np.argsort(-q):
            if q[a] <= best:
                break
            big = pz[a] >= self.sawtooth_min_prob
            if big.any():
                ub[a, big] = self.upper.values(post[a, big])
                q[a] = self._q(b, pz, ub, a)
            best = max(best, q[a])
        return q, ub

    def _q(self, b: np.ndarray, pz: np.ndarray, ub: np.ndarray, a: int | None = None):
        """``R_a . b + gamma sum_z p(z | b, a) ub[a, z]`` for one action or all."""
        if a is None:
            return self.p.R @ b + self.p.discount * np.sum(np.where(pz > 1e-12, pz * ub, 0.0), axis=1)
        live = pz[a] > 1e-12
        return float(self.p.R[a] @ b + self.p.discount * (pz[a, live] @ ub[a, live]))

    def _update(self, b, joint: np.ndarray, q_upper: np.ndarray) -> None:
        """Back both bounds up at ``b``; ``q_upper`` holds upper bounds on Q(b, .) (stale
        entries are still upper bounds: the bound only ever decreases)."""
        alpha, a, kids = self._lower_backup(b, joint, kids=True)
        if alpha @ b > self._lower.value(b) + 1e-12:
            self._lower.add(alpha, a, kids)
        v = float(np.max(q_upper))
        if v < self.upper.value(b) - 1e-12:
            self.upper.add(b, v)
        self._updates += 1
        if self._updates % 64 == 0:
            self._prune_lower()
        if self._updates % 256 == 0:
            self.upper.prune()

    def _prune_lower(self) -> None:
        witnesses = np.vstack([self.upper.points, *self._roots]) if self.witness_pruning else None
        self._lower.prune(witnesses)

    def _update_corners(self, b0: np.ndarray) -> None:
        """Back both bounds up at the corners ``e_s``, on a problem of at most
        :data:`CORNER_STATES` states: a lower corner value lowers the sawtooth everywhere b
        has weight on s, not only near one stored point (HSVI2 and SARSOP keep the corners
        among their upper-bound points and back them up too)."""
        S = self.p.n_states
        if S > CORNER_STATES:
            return
        states = np.arange(S)
        if self.compiled:
            L, U = self._lower, self.upper
            L.reserve(len(L) + S)
            nV, nP = np.array([len(L)]), np.array([len(U)])
            values = corner_values(self._T, self._O_azt, self.p.R, self.p.discount, self.sawtooth_min_prob,
                                   *L.arrays(), nV, *U.arrays(), nP)
            L._n = int(nV[0])
            U.lower_corners(states, values)
            return
        values = np.empty(len(states))
        for k, s in enumerate(states):
            e = np.zeros(S)
            e[s] = 1.0
            pz, post, joint = self._successors(e)
            q, _ = self._upper_q(e, pz, post)
            values[k] = np.max(q)
            alpha, a, kids = self._lower_backup(e, joint, kids=True)
            if alpha[s] > self._lower.value(e) + 1e-12:
                self._lower.add(alpha, a, kids)
        self.upper.lower_corners(states, values)

    # ------------------------------------------------------------ search
    def _trial_compiled(self, b0: np.ndarray, eps: float, target: float) -> None:
        """One trial of :func:`~ubot.belief.hsvi_trial.trial` (the search of :meth:`_explore`,
        compiled) on the bounds' arrays, grown first by what it may add; the prunings follow
        at the same update counts, but between trials."""
        L, U = self._lower, self.upper
        room = self.max_depth + 1
        L.reserve(len(L) + room)
        U.reserve(len(U) + room, self.p.n_states)
        nV, nP = np.array([len(L)]), np.array([len(U)])
        n = trial(b0, eps, target, self.max_depth, self.propagate_targets, self.sawtooth_min_prob, self._T,
                  self._O_azt, self.p.R, self.p.discount, *L.arrays(), nV, *U.arrays(), nP)
        L._n, U._n = int(nV[0]), int(nP[0])
        before, self._updates = self._updates, self._updates + int(n)
        if self._updates // 64 > before // 64:
            self._prune_lower()
        if self._updates // 256 > before // 256:
            self.upper.prune()

    def _explore(self, b: np.ndarray, eps: float, t: int, deadline: float | None, target: float,
                 gap: float | None = None, now=time.perf_counter) -> None:
        """One trial below ``b`` at depth ``t``; ``target``: the gap at ``b`` that would bring
        its parent to the parent's target (``gap``: b's gap, if the parent has it)."""
        gamma = self.p.discount
        if t >= self.max_depth or (deadline is not None and now() > deadline):
            return
        floor = eps * gamma ** (-t)  # HSVI's test: stop once the gap is under eps gamma^-t
        if gap is None:
            gap = self.upper.value(b) - self._lower.value(b)
        if gap <= max(target, floor):
            return
        pz, post, joint = self._successors(b)
        q, ub = self._upper_q(b, pz, post)
        a = int(np.argmax(q))
        live = pz[a] > 1e-12
        # the chosen action's posteriors all get the full bound, as each would give itself: a
        # child picked for a gap it does not have would stop at once, and the trial repeat
        ub_a = ub[a]
        rare = live & (pz[a] < self.sawtooth_min_prob)
        if rare.any():
            ub_a[rare] = self.upper.values(post[a, rare])
            q[a] = min(q[a], self._q(b, pz, ub, a))
        gaps = ub_a - self._lower.values(post[a])
        excess = np.where(live, pz[a] * (gaps - floor / gamma), -np.inf)
        z = int(np.argmax(excess))
        if np.isfinite(excess[z]):
            child = 0.0
            if self.propagate_targets:
                # b reaches its target once gamma sum_z p(z) gap_z does: the share left to z
                rest = float(pz[a, live] @ gaps[live]) - pz[a, z] * gaps[z]
                child = (max(target, floor) / gamma - rest) / pz[a, z]
            self._explore(post[a, z], eps, t + 1, deadline, child, float(gaps[z]), now)
            # z's subtree changed; its siblings' values are stale but still upper bounds
            ub_a[z] = self.upper.value(post[a, z])
            q[a] = min(q[a], self._q(b, pz, ub, a))
        self._update(b, joint, q)

    def solve(self, b0: np.ndarray | None = None, time_budget: float | None = 2.0, target_gap: float = 0.01,
              relative: bool = True, max_trials: int | None = None, clock: str = "wall") -> HsviResult:
        """Search from ``b0`` until the gap is under ``target_gap`` or a budget is spent:
        ``time_budget`` seconds on ``clock`` ("wall" or "process"), ``max_trials`` trials of
        this call (see the module docstring); at least one budget must be given."""
        with blas_threads(self.blas):
            return self._solve(b0, time_budget, target_gap, relative, max_trials, clock)

    def _solve(self, b0, time_budget, target_gap, relative, max_trials, clock) -> HsviResult:
        b0 = self.p.b0 if b0 is None else as_belief(self.p, b0, "HSVI.solve")
        if time_budget is None and max_trials is None:
            raise ValueError("HSVI.solve: give a time_budget [s] or max_trials (or both); got neither")
        if time_budget is not None and not time_budget > 0:
            raise ValueError(f"HSVI.solve: time_budget must be > 0 (or None), got {time_budget}")
        if max_trials is not None and not (isinstance(max_trials, (int, np.integer)) and max_trials >= 0):
            raise ValueError(f"HSVI.solve: max_trials must be an integer >= 0 (or None), got {max_trials!r}")
        if not target_gap >= 0:
            raise ValueError(f"HSVI.solve: target_gap must be >= 0, got {target_gap}")
        now = clock_named(clock, "HSVI.solve")
        start = now()
        deadline = None if time_budget is None else start + time_budget
        self._roots.append(b0[None, :])
        if not self._seeded:
            from .pbvi import PBVI

            n, horizon = self.pbvi_seed
            seed_budget = None if time_budget is None else 0.5 * time_budget
            seeder = PBVI(self.p, n, horizon, initial=self._initial, time_budget=seed_budget, clock=clock,
                          blas=self.blas)
            seeder.solve(b0)
            V = seeder.generation  # its last backup's vectors: the union of all would slow every backup here
            # ... but the greedy policy needs the union: the last generation's children are there
            self._lower.keep_for_policy(seeder.policy)
            for alpha, a in zip(V.vectors, V.actions):
                self._lower.add(alpha, int(a))
            self._lower.prune()
            self._seeded = True
        trace, trials = [], 0
        while True:
            lo, hi = self.lower_value(b0), self.upper_value(b0)
            trace.append((now() - start, lo, hi))
            goal = target_gap * max(abs(lo), abs(hi), 1e-9) if relative else target_gap
            if hi - lo <= goal or (deadline is not None and now() > deadline) or \
                    (max_trials is not None and trials >= max_trials):
                break
            # SARSOP's trial precision: each trial aims at a fraction of the gap left, not at the goal
            eps = max(goal, self.trial_fraction * (hi - lo)) if self.trial_fraction else goal
            if self.compiled:
                self._trial_compiled(b0, eps, eps)
            else:
                self._explore(b0, eps, 0, deadline, eps, None, now)
            if self.corner_updates:
                self._update_corners(b0)
            trials += 1
            self.trials += 1
        self._lower.prune()
        return HsviResult(self.lower_value(b0), self.upper_value(b0), now() - start, self.trials,
                          len(self._lower), len(self.upper), trace)


class HsviPlanner(PomdpPlanner):
    """Online HSVI with the ABP's interface; the bounds persist between decisions.  Each
    ``plan`` searches for ``time_budget`` seconds on ``clock`` and/or ``max_trials`` trials
    (:meth:`HSVI.solve`); tests use ``time_budget=None, max_trials=n``."""

    def __init__(self, p: POMDP, time_budget: float | None = 2.0, target_gap: float = 0.01, initial=None,
                 to_state=None, pbvi_seed: tuple[int, int] | None = None, from_state=None,
                 max_trials: int | None = None, clock: str = "wall"):
        super().__init__(p, to_state, from_state)
        if time_budget is None and max_trials is None:
            raise ValueError("HsviPlanner: give a time_budget [s] or max_trials (or both); got neither")
        clock_named(clock, "HsviPlanner")
        self.solver = HSVI(p, initial, pbvi_seed=pbvi_seed)
        self.time_budget, self.target_gap = time_budget, target_gap
        self.max_trials, self.clock = max_trials, clock
        self.last: HsviResult | None = None

    def plan(self, belief, feasible=None) -> Decision:
        start = time.perf_counter()
        b = self.state_belief(belief)
        self.last = self.solver.solve(b, self.time_budget, self.target_gap, max_trials=self.max_trials,
                                      clock=self.clock)
        a = self._choose(b, self.solver.lower, feasible)
        return Decision(None, self.p.actions[a], a, self.last.lower, 0, time.perf_counter() - start)
