"""The MPC balancer: a drop-in replacement for :class:`~ubot.systems.balancer.LqrBalancer`.

At ``period`` (default 10 ms, 100 Hz) it discretises the planar model
(:mod:`ubot.systems.planar_model`, zero-order hold at the same step) and solves a
:class:`~ubot.mpc.linear_mpc.CondensedLinearMpc` over ``horizon`` steps (default 50:
0.5 s) with the wheel torques bounded by Table 3.2's continuous torque (hard) and the
pitch within ``pitch_bound`` of the set-point (soft).  The torques are move-blocked
(held over 1, 1, 2, 2, 4, 5, 5, 10, 10, 10 steps) and the pitch bound checked at the block
ends, which keeps the condensed QP at 21 unknowns: about 0.4 ms per OSQP solve.  Weights are the LQR's
continuous ones times the step; the terminal cost is the discrete LQR's Riccati
solution, so without active constraints the MPC acts like the LQR.
"""

from __future__ import annotations

import numpy as np
from pydrake.systems.controllers import DiscreteTimeLinearQuadraticRegulator

from ..mpc.linear_mpc import CondensedLinearMpc
from .balancer import BalanceController, BalanceWeights, ParamsCache
from .planar_model import PlanarParams, discretize, linearize_planar

__all__ = ["MpcBalancer", "blocking"]


def blocking(N: int) -> list[int]:
    """Move-blocking pattern: short blocks first, long ones late; sums to N."""
    pattern = [1, 1, 2, 2, 4, 5, 5, 10, 10, 10]
    out, total = [], 0
    for b in pattern:
        if total + b > N:
            break
        out.append(b)
        total += b
    while total < N:
        b = min(10, N - total)
        out.append(b)
        total += b
    return out


class MpcBalancer(BalanceController):
    """The MPC: its model anchor and its QP's warm start are discrete state (a reset or a second
    context repeats a run); the QP object is a workspace rebuilt from them.  ``solve_times``
    and ``failures`` are diagnostics on the object, summed over every context it served."""

    def __init__(self, tau_max: float, weights: BalanceWeights = BalanceWeights(), period: float = 0.01,
                 horizon: int = 50, pitch_bound: float = 0.2, solver: str = "osqp"):
        self.weights, self.horizon, self.pitch_bound, self.solver = weights, int(horizon), pitch_bound, solver
        self._blocks = blocking(self.horizon)
        self._mpc: CondensedLinearMpc | None = None
        self._model_anchor = None
        self.models = ParamsCache(self._discrete_model)
        self.solve_times: list[float] = []
        self.failures = 0
        super().__init__(period, tau_max)

    def controller_state_size(self) -> int:
        return len(self._blocks) * 2 + 1  # the QP's unknowns (blocked torques and the slack): its warm start

    def cache(self) -> ParamsCache:
        return self.models

    def _discrete_model(self, p: PlanarParams):
        A, B = discretize(*linearize_planar(p), self.period)
        Q, R = self.weights.Q * self.period, self.weights.R * self.period
        _, P = DiscreteTimeLinearQuadraticRegulator(A, B, Q, R)
        return A, B, Q, R, P, p.theta_eq

    def control(self, s, ref, anchor, v, w, own):
        A, B, Q, R, P, theta_eq = self.models.design(anchor)
        if self._mpc is None:
            # the QP's box sits a hair inside the limit so that OSQP's tolerance (1e-4)
            # never lets a raw solution exceed the actuator bound
            bound = self.tau_max * (1.0 - 1e-3)
            self._mpc = CondensedLinearMpc(A, B, Q, R, P, self.horizon, [-bound] * 2, [bound] * 2,
                                           {1: (-self.pitch_bound, self.pitch_bound)}, solver=self.solver,
                                           blocks=self._blocks, bound_steps=list(np.cumsum(self._blocks) - 1))
        elif self._model_anchor is None or not np.array_equal(self._model_anchor, anchor):
            self._mpc.update_model(A, B, Q, R, P)
        self._model_anchor = np.array(anchor, dtype=float)
        lin = np.array([0.0, theta_eq, 0.0, 0.0, 0.0, 0.0])
        k = np.arange(1, self.horizon + 1)[:, None] * self.period
        refs = np.tile(ref, (self.horizon, 1))
        refs[:, [0]] += v * k
        refs[:, [2]] += w * k
        solution = self._mpc.solve(s - lin, refs - lin, guess=own)
        self.solve_times.append(solution.solve_time)
        if not solution.success:
            self.failures += 1
        # its largest |value| is kept in the context (``largest_unclipped_torque``)
        return solution.u[0], solution.guess

    def stats(self) -> dict:
        t = np.array(self.solve_times) if self.solve_times else np.zeros(1)
        return {"solves": len(self.solve_times), "solve_median_s": float(np.median(t)),
                "solve_p99_s": float(np.percentile(t, 99)),
                "failures": self.failures, "redesigns": self.models.redesigns}
