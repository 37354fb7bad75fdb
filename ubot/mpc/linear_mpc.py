"""A condensed, constrained linear MPC solved with OSQP (or Clarabel) through Drake.

Model ``z_{k+1} = A z_k + B u_k`` (deviation coordinates).  Stacking the predictions
``Z = [z_1; ...; z_N] = Phi z_0 + Gamma U`` with ``U = [u_0; ...; u_{N-1}]`` turns

    min  sum_{k=1..N-1} |z_k - r_k|_Q^2 + |z_N - r_N|_P^2 + sum_k |u_k|_R^2 + rho eps^2 + rho_1 eps
    s.t. u_min <= u_k <= u_max                       (hard)
         lo_i - eps <= (z_k)_i <= hi_i + eps, eps >= 0 (soft state bounds, one slack)

into a dense QP in ``(U, eps)`` with Hessian ``2 (Gamma' Qbar Gamma + Rbar)`` and linear
term ``2 Gamma' Qbar (Phi z_0 - r)``.  Move blocking (``blocks``: the number of steps each
free input is held) writes ``U = T V`` with fewer unknowns ``V``, and the state bounds can be
imposed at a subset of steps (``bound_steps``); both keep the dense QP small, which is
what makes OSQP fast here (its factorisation of a dense 100-variable KKT system costs
several milliseconds).  The ``MathematicalProgram`` is built once; each
solve only updates the linear cost term and the state-bound rows' bounds, which depend on
``z_0`` and the reference.  ``update_model`` replaces A, B (gain scheduling).
"""

from __future__ import annotations

import time
from dataclasses import dataclass

import numpy as np
from pydrake.solvers import ClarabelSolver, MathematicalProgram, OsqpSolver, SolverOptions

__all__ = ["CondensedLinearMpc", "MpcSolution", "prediction_matrices"]


def prediction_matrices(A: np.ndarray, B: np.ndarray, N: int) -> tuple[np.ndarray, np.ndarray]:
    """``Phi`` (N n x n) and ``Gamma`` (N n x N m) with ``Z = Phi z0 + Gamma U``."""
    n, m = B.shape
    Phi = np.zeros((N * n, n))
    Gamma = np.zeros((N * n, N * m))
    Ak = np.eye(n)
    powers = []
    for k in range(N):
        powers.append(Ak @ B)  # A^k B
        Ak = A @ Ak
        Phi[k * n:(k + 1) * n] = Ak
    for k in range(N):
        for j in range(k + 1):
            Gamma[k * n:(k + 1) * n, j * m:(j + 1) * m] = powers[k - j]
    return Phi, Gamma


@dataclass
class MpcSolution:
    u: np.ndarray  # N x m
    z: np.ndarray  # predicted states, N x n
    slack: float
    success: bool
    solve_time: float  # wall-clock seconds of the solver call
    guess: np.ndarray | None = None  # the QP's unknowns to warm-start the next solve with


class CondensedLinearMpc:
    def __init__(self, A, B, Q, R, P, N: int, u_min, u_max, state_bounds: dict[int, tuple[float, float]] | None = None,
                 slack_weight: float = 1e4, solver: str = "osqp", blocks: list[int] | None = None,
                 bound_steps: list[int] | None = None):
        self.n, self.m = np.asarray(B).shape
        self.N = int(N)
        if self.N < 1:
            raise ValueError(f"MPC horizon N = {N} must be >= 1")
        blocks = [1] * self.N if blocks is None else [int(b) for b in blocks]
        if sum(blocks) != self.N or min(blocks) < 1:
            raise ValueError(f"MPC blocks = {blocks} must be positive and add up to N = {self.N}")
        self.blocks = blocks
        T = np.zeros((self.N, len(blocks)))
        k = 0
        for j, b in enumerate(blocks):
            T[k:k + b, j] = 1.0
            k += b
        self._T = np.kron(T, np.eye(self.m))
        steps = list(range(self.N)) if bound_steps is None else sorted(bound_steps)
        self._bounds = dict(state_bounds or {})
        self._rows = [k * self.n + i for k in steps for i in sorted(self._bounds)]
        self._lo = np.array([self._bounds[i][0] for k in steps for i in sorted(self._bounds)])
        self._hi = np.array([self._bounds[i][1] for k in steps for i in sorted(self._bounds)])
        self.prog = MathematicalProgram()
        self.U = self.prog.NewContinuousVariables(len(blocks) * self.m, "v")
        self.eps = self.prog.NewContinuousVariables(1, "eps")
        self.vars = np.concatenate([self.U, self.eps])
        nv = len(self.vars)
        self._cost = self.prog.AddQuadraticCost(np.eye(nv), np.zeros(nv), self.vars, is_convex=True)
        self._slack_weight = slack_weight
        lo_u, hi_u = np.tile(np.asarray(u_min, float), len(blocks)), np.tile(np.asarray(u_max, float), len(blocks))
        self.prog.AddBoundingBoxConstraint(lo_u, hi_u, self.U)
        self.prog.AddBoundingBoxConstraint(0.0, np.inf, self.eps)
        self._state_rows = None
        if self._rows:
            sign = np.array([[1.0]] * len(self._rows))
            zeros = np.zeros((len(self._rows), len(self.U)))
            self._state_rows = self.prog.AddLinearConstraint(
                np.hstack([zeros, sign]), self._lo, np.full(len(self._rows), np.inf), self.vars)
            self._state_rows_hi = self.prog.AddLinearConstraint(
                np.hstack([zeros, -sign]), np.full(len(self._rows), -np.inf), self._hi, self.vars)
        if solver == "osqp":
            self._solver = OsqpSolver()
            self._options = SolverOptions()
            for k, v in {"polishing": 0, "eps_abs": 1e-4, "eps_rel": 1e-4, "max_iter": 4000, "rho": 0.1,
                         "adaptive_rho": 1, "verbose": 0}.items():
                self._options.SetOption(OsqpSolver.id(), k, v)
        elif solver == "clarabel":
            self._solver = ClarabelSolver()
            self._options = SolverOptions()
        else:
            raise ValueError(f"solver = {solver!r}: choose 'osqp' or 'clarabel'")
        self.update_model(A, B, Q, R, P)

    def update_model(self, A, B, Q, R, P) -> None:
        """New model/weights: recompute the prediction matrices and the Hessian."""
        A, B = np.asarray(A, float), np.asarray(B, float)
        self.Phi, Gamma = prediction_matrices(A, B, self.N)
        self.Gamma = Gamma @ self._T  # in the blocked unknowns V
        Qbar = np.kron(np.eye(self.N), np.asarray(Q, float))
        Qbar[-self.n:, -self.n:] = np.asarray(P, float)
        self._QG = Qbar @ self.Gamma
        Rbar = self._T.T @ np.kron(np.eye(self.N), np.asarray(R, float)) @ self._T
        H = np.zeros((len(self.vars), len(self.vars)))
        H[:-1, :-1] = 2 * (self.Gamma.T @ self._QG + Rbar)
        H[-1, -1] = 2 * self._slack_weight
        self._H = 0.5 * (H + H.T)
        if self._state_rows is not None:
            G = self.Gamma[self._rows]
            ones = np.ones((len(self._rows), 1))
            self._state_rows.evaluator().UpdateCoefficients(np.hstack([G, ones]), self._lo, np.full(len(self._rows), np.inf))
            self._state_rows_hi.evaluator().UpdateCoefficients(np.hstack([G, -ones]), np.full(len(self._rows), -np.inf),
                                                               self._hi)
        self._guess = np.zeros(len(self.vars))

    def solve(self, z0, ref, guess=None) -> MpcSolution:
        """Solve from deviation state ``z0`` with reference ``ref`` (N x n, for z_1..z_N).
        ``guess``: the unknowns to warm-start from (a previous solution's ``guess``; the caller
        keeps it, e.g. in a Drake context); without one, the last solve's."""
        z0 = np.asarray(z0, float)
        ref = np.asarray(ref, float).reshape(self.N * self.n)
        free = self.Phi @ z0
        f = np.zeros(len(self.vars))
        f[:-1] = 2 * self._QG.T @ (free - ref)
        f[-1] = self._slack_weight  # linear slack penalty: exact for small violations
        self._cost.evaluator().UpdateCoefficients(self._H, f)
        if self._state_rows is not None:
            offset = free[self._rows]
            self._state_rows.evaluator().UpdateLowerBound(self._lo - offset)
            self._state_rows_hi.evaluator().UpdateUpperBound(self._hi - offset)
        start_guess = self._guess if guess is None else np.asarray(guess, float)
        if start_guess.shape != self._guess.shape:
            raise ValueError(f"MPC guess has shape {start_guess.shape}; the QP has {self._guess.shape[0]} unknowns")
        start = time.perf_counter()
        result = self._solver.Solve(self.prog, start_guess, self._options)
        elapsed = time.perf_counter() - start
        x = result.GetSolution(self.vars) if result.is_success() else start_guess
        self._guess = x  # warm start (blocks do not shift exactly; close enough)
        U = (self._T @ x[:-1]).reshape(self.N, self.m)
        Z = (free + self.Gamma @ x[:-1]).reshape(self.N, self.n)
        return MpcSolution(U, Z, float(x[-1]), bool(result.is_success()), elapsed, x.copy())
