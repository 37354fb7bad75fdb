"""A discrete POMDP <S, A, T, R, Z, O, gamma> (Sec. 4.1) and a policy evaluator.

``T[a, s, s']``, ``O[a, s', z]`` (the observation after arriving in s'), expected
reward ``R[a, s]`` and the start distribution ``b0``.  Every planner over it has
``plan(belief) -> Decision`` and ``update(belief, action, z) -> belief``, like the ABP.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

__all__ = ["POMDP", "belief_update", "evaluate_policy", "PolicyEvaluation"]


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
        if self.T.shape != (A, S, S) or self.O.shape != (A, S, Z) or self.R.shape != (A, S):
            raise ValueError(f"POMDP arrays have shapes T{self.T.shape} O{self.O.shape} R{self.R.shape}; "
                             f"expected T({A},{S},{S}) O({A},{S},{Z}) R({A},{S})")
        for name, M in (("T", self.T), ("O", self.O)):
            rows = M.sum(axis=2)
            bad = np.argwhere(np.abs(rows - 1) > 1e-4)
            if len(bad):
                a, s = bad[0]
                raise ValueError(f"POMDP {name}[{self.actions[a]}, {self.states[s]}] sums to {rows[a, s]:.6g}, not 1")
        if not 0 <= self.discount <= 1:
            raise ValueError(f"POMDP discount {self.discount} must be in [0, 1]")
        if abs(self.b0.sum() - 1) > 1e-4 or (self.b0 < 0).any():
            raise ValueError("POMDP start distribution must be a probability vector")
        self.T = self.T / self.T.sum(axis=2, keepdims=True)
        self.O = self.O / self.O.sum(axis=2, keepdims=True)
        self.b0 = self.b0 / self.b0.sum()

    @property
    def n_states(self) -> int:
        return len(self.states)

    @property
    def n_actions(self) -> int:
        return len(self.actions)

    @property
    def n_observations(self) -> int:
        return len(self.observations)


def belief_update(p: POMDP, b: np.ndarray, a: int, z: int) -> tuple[np.ndarray, float]:
    """tau(b, a, z) and p(z | b, a)."""
    b_bar = b @ p.T[a]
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
    simulated from the start distribution for ``steps`` steps per run."""
    rng = np.random.default_rng(seed)
    totals = np.empty(runs)
    cumT = np.cumsum(p.T, axis=2)
    cumO = np.cumsum(p.O, axis=2)
    for r in range(runs):
        s = int(rng.choice(p.n_states, p=p.b0))
        b = p.b0.copy()
        total, disc = 0.0, 1.0
        for _ in range(steps):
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
