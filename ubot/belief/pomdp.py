"""A discrete POMDP <S, A, T, R, Z, O, gamma> (Sec. 4.1) and a policy evaluator.

``T[a, s, s']``, ``O[a, s', z]`` (the observation after arriving in s'), expected
reward ``R[a, s]`` and the start distribution ``b0``.  Every planner over it has
``plan(belief) -> Decision`` and ``update(belief, action, z) -> belief``, like the ABP.

A large problem with a sparse T (``POMDP.sparse``) is solved with scipy sparse products
(:func:`predict`, :func:`back`); those matrices, like the cumulative sums the simulators
sample from, are built once on first use and cached, so a POMDP's arrays are not to be
changed in place after it has been solved.
"""

from __future__ import annotations

import time
from dataclasses import dataclass
from functools import cached_property

import numpy as np

__all__ = ["POMDP", "as_belief", "belief_update", "evaluate_policy", "PolicyEvaluation", "PomdpPlanner", "CLOCKS",
           "clock_named", "predict", "back"]

#: a problem is solved with sparse transition products from this many states, if T's
#: density (nonzeros / (A S^2)) is at most SPARSE_DENSITY; below it dense numpy is faster
SPARSE_STATES, SPARSE_DENSITY = 200, 0.05

# The solvers' time budgets: "wall" time is what a caller waiting on a decision sees, but a
# loaded machine stretches it; "process" is this process's CPU time, which a neighbour does
# not steal (it sums every thread's time, so it may run ahead of the wall clock).
CLOCKS = {"wall": time.perf_counter, "process": time.process_time}


def clock_named(clock: str, where: str):
    """The timer ``clock`` names (a key of :data:`CLOCKS`); ``where`` names the caller in the error."""
    try:
        return CLOCKS[clock]
    except (KeyError, TypeError):
        raise ValueError(f"{where}: clock must be one of {sorted(CLOCKS)}, got {clock!r}") from None


@dataclass
class POMDP:
    states: list
    actions: list
    observations: list
    T: np.ndarray  # (A, S, S)
    O: np.ndarray  # (A, S, Z)
    R: np.ndarray  # (A, S) expected immediate reward
    discount: float
    b0: np.ndarray

    def __post_init__(self):
        A, S, Z = len(self.actions), len(self.states), len(self.observations)
        self.b0 = np.asarray(self.b0, dtype=float)
        if self.b0.shape != (S,):
            raise ValueError(f"POMDP start distribution has shape {self.b0.shape}; expected ({S},)")
        if self.T.shape != (A, S, S) or self.O.shape != (A, S, Z) or self.R.shape != (A, S):
            raise ValueError(f"POMDP arrays have shapes T{self.T.shape} O{self.O.shape} R{self.R.shape}; "
                             f"expected T({A},{S},{S}) O({A},{S},{Z}) R({A},{S})")
        for name, M in (("T", self.T), ("O", self.O), ("R", self.R), ("b0", self.b0)):
            if not np.all(np.isfinite(M)):
                raise ValueError(f"POMDP {name} contains NaN or infinity")
        for name, M in (("T", self.T), ("O", self.O)):
            if (M < 0).any():
                a, s, k = np.argwhere(M < 0)[0]
                raise ValueError(f"POMDP {name}[{self.actions[a]}, {self.states[s]}] has a negative entry "
                                 f"{M[a, s, k]:.6g} at column {k}")
            rows = M.sum(axis=2)
            bad = np.argwhere(np.abs(rows - 1) > 1e-4)
            if len(bad):
                a, s = bad[0]
                raise ValueError(f"POMDP {name}[{self.actions[a]}, {self.states[s]}] sums to {rows[a, s]:.6g}, not 1")
        if not 0 <= self.discount <= 1:
            raise ValueError(f"POMDP discount {self.discount} must be in [0, 1]")
        if abs(self.b0.sum() - 1) > 1e-4 or (self.b0 < 0).any():
            raise ValueError("POMDP start distribution must be a probability vector")
        # rows within 1e-4 of one are renormalised (a copy, so the caller's arrays are never
        # changed); rows already exact to round-off are kept as they are (no second big array)
        for name in ("T", "O"):
            M = getattr(self, name)
            sums = M.sum(axis=2, keepdims=True)
            if np.abs(sums - 1).max() > 1e-12:
                setattr(self, name, M / sums)
        self.b0 = self.b0 / self.b0.sum()

    @cached_property
    def sparse(self) -> bool:
        """Whether the solvers use sparse transition products (:data:`SPARSE_STATES`)."""
        S = self.n_states
        return S >= SPARSE_STATES and np.count_nonzero(self.T) <= SPARSE_DENSITY * self.n_actions * S * S

    @cached_property
    def T_csr(self) -> list:
        """T_a as scipy CSR matrices (S x S), one per action."""
        from scipy import sparse

        return [sparse.csr_matrix(Ta) for Ta in self.T]

    @cached_property
    def _T_pred(self):
        """``[T_0^T; T_1^T; ...]`` (A S x S), so ``pred @ B^T`` is every ``B T_a`` at once."""
        from scipy import sparse

        return sparse.vstack([Ta.T for Ta in self.T_csr], format="csr")

    @cached_property
    def _T_block(self):
        """``diag(T_0, T_1, ...)`` (A S x A S), so one product gives every ``T_a w_a``."""
        from scipy import sparse

        return sparse.block_diag(self.T_csr, format="csr")

    @cached_property
    def cum_T(self) -> np.ndarray:
        """``cumsum(T, axis=2)``, for sampling successors."""
        return np.cumsum(self.T, axis=2)

    @cached_property
    def cum_O(self) -> np.ndarray:
        """``cumsum(O, axis=2)``, for sampling observations."""
        return np.cumsum(self.O, axis=2)

    @property
    def n_states(self) -> int:
        return len(self.states)

    @property
    def n_actions(self) -> int:
        return len(self.actions)

    @property
    def n_observations(self) -> int:
        return len(self.observations)


def as_belief(p: POMDP, b, who: str) -> np.ndarray:
    """``b`` as a probability vector over p's states, or a ValueError naming ``who`` and what is wrong."""
    b = np.asarray(b, float)
    if b.shape != (p.n_states,) or not np.all(np.isfinite(b)) or b.min() < 0 or abs(b.sum() - 1) > 1e-6:
        raise ValueError(f"{who}: the belief must be a probability vector over the {p.n_states} states; "
                         f"got shape {b.shape}, sum {np.sum(b):.6g}, min {np.min(b) if b.size else 'n/a'}")
    return b


def predict(p: POMDP, B: np.ndarray) -> np.ndarray:
    """``B T_a`` for every action: (n, S) -> (n, A, S) (sparse products on a sparse problem)."""
    B = np.atleast_2d(B)
    if p.sparse:
        return np.asarray(p._T_pred.dot(B.T)).T.reshape(len(B), p.n_actions, p.n_states)
    return np.transpose(B @ p.T, (1, 0, 2))


def back(p: POMDP, W: np.ndarray) -> np.ndarray:
    """``T_a w_a`` for every action and row: (n, A, S) -> (n, A, S), i.e. ``sum_s' T(s, a, s') w(a, s')``."""
    n, A, S = W.shape
    if p.sparse:
        flat = np.transpose(W, (1, 2, 0)).reshape(A * S, n)
        return np.transpose(np.asarray(p._T_block.dot(flat)).reshape(A, S, n), (2, 0, 1))
    return (p.T[None] @ W[..., None])[..., 0]


def belief_update(p: POMDP, b: np.ndarray, a: int, z: int) -> tuple[np.ndarray, float]:
    """tau(b, a, z) and p(z | b, a)."""
    b_bar = p.T_csr[a].T.dot(b) if p.sparse else b @ p.T[a]
    post = b_bar * p.O[a][:, z]
    pz = post.sum()
    if pz <= 0:
        raise ValueError(f"observation {p.observations[z]!r} is impossible after {p.actions[a]!r} from this belief")
    return post / pz, float(pz)


@dataclass
class PolicyEvaluation:
    mean: float
    stderr: float
    runs: int
    steps: int


def evaluate_policy(p: POMDP, act, runs: int = 1000, steps: int = 251, seed: int = 0) -> PolicyEvaluation:
    """Mean discounted reward (and its standard error) of ``act(belief) -> action index``,
    simulated from the start distribution for ``steps`` steps per run.  A run ends early in a
    state that every action keeps with reward 0 (a terminal state): the rest is exactly 0."""
    rng = np.random.default_rng(seed)
    totals = np.empty(runs)
    cumT, cumO = p.cum_T, p.cum_O
    diag = p.T[:, np.arange(p.n_states), np.arange(p.n_states)]
    terminal = np.all(diag == 1.0, axis=0) & np.all(p.R == 0.0, axis=0)
    for r in range(runs):
        s = int(rng.choice(p.n_states, p=p.b0))
        b = p.b0.copy()
        total, disc = 0.0, 1.0
        for _ in range(steps):
            if terminal[s]:
                break
            a = int(act(b))
            total += disc * p.R[a, s]
            s2 = min(int(np.searchsorted(cumT[a, s], rng.random())), p.n_states - 1)
            z = min(int(np.searchsorted(cumO[a, s2], rng.random())), p.n_observations - 1)
            b, _ = belief_update(p, b, a, z)
            s = s2
            disc *= p.discount
        totals[r] = total
    return PolicyEvaluation(float(totals.mean()), float(totals.std(ddof=1) / np.sqrt(runs)) if runs > 1 else 0.0,
                            runs, steps)


class PomdpPlanner:
    """What the point-based planners share with the ABP (Sec. 4.3): ``plan(belief) ->
    Decision`` and ``update(belief, action, observation) -> belief``.

    ``to_state`` / ``from_state`` map the caller's beliefs to and from the POMDP's states
    (an ATG task: beliefs over the aspect nodes, without heaven and hell).  Actions and
    observations are given by index or by name."""

    def __init__(self, p: POMDP, to_state=None, from_state=None):
        self.p = p
        self.to_state = to_state or (lambda b: np.asarray(b, float))
        self.from_state = from_state or (lambda b: b)

    def state_belief(self, belief) -> np.ndarray:
        """The caller's belief as one over the POMDP's states.  A POMDP holds one world, so a
        ``{hypothesis: belief}`` mapping must have a single entry."""
        if isinstance(belief, dict):
            if len(belief) != 1:
                raise ValueError(f"a POMDP planner plans for one hypothesis; got {len(belief)} "
                                 f"({', '.join(map(str, belief))})")
            belief = next(iter(belief.values()))
        return as_belief(self.p, self.to_state(belief), type(self).__name__)

    def update(self, belief, action, observation) -> np.ndarray:
        """Eq. 4.8-4.9 in the POMDP: ``b'(s') ~ O(z | s', a) sum_s T(s' | s, a) b(s)``."""
        a = self._index(action, self.p.actions, "action")
        z = self._index(observation, self.p.observations, "observation")
        return self.from_state(belief_update(self.p, self.state_belief(belief), a, z)[0])

    @staticmethod
    def _index(item, names: list, what: str) -> int:
        if isinstance(item, (bool, np.bool_)):
            raise ValueError(f"{what} {item!r} must be a name or an integer index, not a boolean")
        if isinstance(item, (int, np.integer)):
            if not 0 <= item < len(names):
                raise ValueError(f"{what} index {item} is out of range 0..{len(names) - 1}")
            return int(item)
        if item not in names:
            raise ValueError(f"unknown {what} {item!r}")
        return names.index(item)

    def _choose(self, b: np.ndarray, V, feasible) -> int:
        """The action of V's best vector at b or, if ``feasible(None, action)`` vetoes it, the
        best feasible action by one-step lookahead on V (``R_a . b + gamma sum_z p(z) V(b_az)``)."""
        a = V.action(b)
        if feasible is None or feasible(None, self.p.actions[a]):
            return a
        p = self.p
        joint = (b @ p.T)[:, :, None] * p.O  # (A, S', Z)
        pz = joint.sum(axis=1)
        with np.errstate(invalid="ignore", divide="ignore"):
            post = np.where(pz[:, None, :] > 0, joint / pz[:, None, :], 0.0)
        values = V.values(np.transpose(post, (0, 2, 1)).reshape(-1, p.n_states)).reshape(pz.shape)
        q = p.R @ b + p.discount * np.sum(pz * values, axis=1)
        for a in np.argsort(-q):
            if feasible(None, p.actions[a]):
                return int(a)
        raise RuntimeError("every action was vetoed as infeasible")
