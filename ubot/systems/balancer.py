"""Balancing controllers as Drake ``LeafSystem``s: the shared frame and the LQR.

Both the LQR (:class:`LqrBalancer`, Sec. 3.2.4: "an LQR ... controls the balancing at
1 kHz") and the MPC (:class:`ubot.systems.balance_mpc.MpcBalancer`) are
:class:`BalanceController`s with the same ports, so either drops into the same diagram:

* inputs ``planar_state`` (6, from :class:`~ubot.systems.estimation.BalanceEstimator`),
  ``command`` ``[v, omega]`` (forward speed m/s, yaw rate rad/s), ``planar_params`` and
  ``pitch_setpoint`` (from :class:`~ubot.systems.com_compensator.ComCompensator`),
* output ``wheel_torque`` ``[tau_left, tau_right]``, saturated at the continuous wheel
  torque of Table 3.2,
* output ``unclipped_torque``: the control law's command before that saturation, and
  ``largest_unclipped_torque`` (1): the largest ``|command|`` since the start, both kept in
  the context's discrete state (so a test can see whether the saturation ever acted).

Commands are clamped to uBot-6's limits, 1.2 m/s and 4.1 rad/s (Sec. 3.3.1), and
rate-limited (``accel`` m/s^2, ``yaw_accel`` rad/s^2) so that a step in speed does not
ask for more lean than the wheels can give.  The reference integrates the shaped
command: ``x_ref += v dt``, ``psi_ref += omega dt``, held within ``max_lag`` of the robot so
that a blocked robot does not wind up.  While a speed (or turn) is commanded the band is
``moving_lag``: the balancer then tracks the speed, and a lag built up while leaning into
the start is not caught up later with a burst of extra speed.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from pydrake.systems.controllers import LinearQuadraticRegulator
from pydrake.systems.framework import BasicVector, LeafSystem

from .planar_model import PlanarParams, linearize_planar

__all__ = ["V_MAX", "OMEGA_MAX", "EXPERIMENT_SPEED", "EXPERIMENT_TURN_RATE", "BalanceWeights",
           "BalanceController", "LqrBalancer", "design_lqr", "ParamsCache"]

V_MAX = 1.2  # m/s, Sec. 3.3.1
OMEGA_MAX = 4.1  # rad/s, Sec. 3.3.1
EXPERIMENT_SPEED = 0.5  # m/s, Sec. 3.3.4.1
EXPERIMENT_TURN_RATE = 0.6  # rad/s, Sec. 3.3.4.1


@dataclass(frozen=True)
class BalanceWeights:
    """Diagonal LQR/MPC weights on ``[x, theta, psi, xdot, thetadot, psidot]`` and the torques."""

    q: tuple = (20.0, 60.0, 4.0, 6.0, 2.0, 1.0)
    r: tuple = (0.6, 0.6)

    @property
    def Q(self) -> np.ndarray:
        return np.diag(self.q)

    @property
    def R(self) -> np.ndarray:
        return np.diag(self.r)


def design_lqr(p: PlanarParams, weights: BalanceWeights = BalanceWeights()) -> np.ndarray:
    """LQR gain K (2 x 6) of the planar model linearised with Drake at ``p.theta_eq``."""
    A, B = linearize_planar(p)
    K, _ = LinearQuadraticRegulator(A, B, weights.Q, weights.R)
    return np.asarray(K)


def _clamp(x, lo: float, hi: float) -> float:
    """``np.clip`` for one number (a tenth of its cost, at 1 kHz)."""
    x = float(x)
    return lo if x < lo else hi if x > hi else x


class ParamsCache:
    """Recompute a design only when the planar parameters move by more than ``tol``
    (relative, or 2 mm of COM) from the *anchor*, the parameters of the last design, so gains
    follow the arm posture without re-solving every step.

    The anchor is state: the systems keep it in their context (:meth:`anchor` is pure) and
    :meth:`design` is a memoised pure function of it, so a reset or a second context repeats a
    run exactly.  :meth:`get` keeps an anchor on the object, for code outside a Drake context."""

    def __init__(self, design, tol: float = 0.01, memo_size: int = 256):
        self._design, self._tol, self._memo_size = design, tol, memo_size
        self._memo: dict = {}
        self._key: np.ndarray | None = None
        self.value = None
        self.redesigns = 0  # designs computed (memo misses), a diagnostic

    def anchor(self, previous, params_vector) -> np.ndarray:
        """The anchor after seeing ``params_vector``: ``previous`` (None or NaN: none yet)
        unless the parameters moved beyond the tolerance from it."""
        v = np.asarray(params_vector, dtype=float)
        if previous is None or not np.all(np.isfinite(previous)) or \
                np.any(np.abs(v - previous) > np.maximum(self._tol * np.abs(previous), 2e-3)):
            return v.copy()
        return np.asarray(previous, dtype=float)

    def design(self, anchor):
        key = np.asarray(anchor, dtype=float).tobytes()
        if key not in self._memo:
            if len(self._memo) >= self._memo_size:
                self._memo.pop(next(iter(self._memo)))
            self._memo[key] = self._design(PlanarParams.from_vector(np.asarray(anchor, dtype=float)))
            self.redesigns += 1
        return self._memo[key]

    def get(self, params_vector):
        self._key = self.anchor(self._key, params_vector)
        self.value = self.design(self._key)
        return self.value


class BalanceController(LeafSystem):
    """Shared ports, command clamping and reference generation (see the module docstring)."""

    def __init__(self, period: float, tau_max: float, max_lag: float = 0.3, moving_lag: float = 0.05,
                 accel: float = 0.8, yaw_accel: float = 3.0):
        super().__init__()
        self.period = float(period)
        self.tau_max = float(tau_max)
        self._max_lag, self._moving_lag = max_lag, moving_lag
        self._dv, self._dw = accel * self.period, yaw_accel * self.period
        self._state = self.DeclareVectorInputPort("planar_state", 6)
        self._command = self.DeclareVectorInputPort("command", 2)
        n_params = len(PlanarParams.__dataclass_fields__)
        self._params = self.DeclareVectorInputPort("planar_params", n_params)
        self._setpoint = self.DeclareVectorInputPort("pitch_setpoint", 2)
        # discrete state: [tau_l, tau_r, x_ref, psi_ref, initialised, v_shaped, omega_shaped,
        #                  u_l, u_r (unclipped), max |u| so far, the design's anchor (n_params, NaN: none),
        #                  the controller's own state (controller_state_size, e.g. the MPC's warm start)]
        self._n_params = n_params
        self._memory = self.DeclareDiscreteState(np.concatenate(
            [np.zeros(10), np.full(n_params, np.nan), np.zeros(self.controller_state_size())]))
        self.DeclarePeriodicDiscreteUpdateEvent(self.period, 0.0, self._update)
        held = {self.xd_ticket()}  # no feedthrough
        self.DeclareVectorOutputPort("wheel_torque", 2, self._output, prerequisites_of_calc=held)
        self.DeclareVectorOutputPort("unclipped_torque", 2, self._output_unclipped, prerequisites_of_calc=held)
        self.DeclareVectorOutputPort("largest_unclipped_torque", 1, self._output_largest, prerequisites_of_calc=held)

    def _update(self, context, discrete_state) -> None:
        s = self._state.Eval(context)
        v, w = self._command.Eval(context)
        v, w = _clamp(v, -V_MAX, V_MAX), _clamp(w, -OMEGA_MAX, OMEGA_MAX)
        theta_sp, theta_rate = self._setpoint.Eval(context)
        mem = context.get_discrete_state(self._memory).get_value().copy()
        if mem[4] == 0.0:  # first update: reference starts where the robot is
            mem[2], mem[3], mem[4] = s[0], s[2], 1.0
        v = mem[5] = mem[5] + _clamp(v - mem[5], -self._dv, self._dv)
        w = mem[6] = mem[6] + _clamp(w - mem[6], -self._dw, self._dw)
        lag_x = self._moving_lag if abs(v) > 1e-6 else self._max_lag
        lag_psi = self._moving_lag if abs(w) > 1e-6 else self._max_lag
        mem[2] = _clamp(mem[2] + v * self.period, s[0] - lag_x, s[0] + lag_x)
        mem[3] = _clamp(mem[3] + w * self.period, s[2] - lag_psi, s[2] + lag_psi)
        ref = np.array([mem[2], theta_sp, mem[3], v, theta_rate, w])
        p = slice(10, 10 + self._n_params)
        mem[p] = self.cache().anchor(mem[p], self._params.Eval(context))
        own = mem[10 + self._n_params:]
        u, own = self.control(s, ref, mem[p], v, w, own.copy())
        u = np.asarray(u, dtype=float)
        mem[10 + self._n_params:] = own
        mem[:2] = np.clip(u, -self.tau_max, self.tau_max)
        mem[7:9] = u
        mem[9] = max(mem[9], float(np.max(np.abs(u))))
        discrete_state.get_mutable_vector(self._memory).SetFromVector(mem)

    def controller_state_size(self) -> int:
        """Entries of the controller's own discrete state (0: none)."""
        return 0

    def cache(self) -> ParamsCache:  # pragma: no cover - abstract
        """The design cache whose anchor the context keeps."""
        raise NotImplementedError

    def control(self, s, ref, anchor, v, w, own: np.ndarray) -> tuple[np.ndarray, np.ndarray]:  # pragma: no cover
        """(torque command, the controller's new own state) from the state ``s``, reference
        ``ref``, the design anchor (planar parameters) and the commanded ``v``, ``w``."""
        raise NotImplementedError

    def _output(self, context, output: BasicVector) -> None:
        output.SetFromVector(context.get_discrete_state(self._memory).get_value()[:2])

    def _output_unclipped(self, context, output: BasicVector) -> None:
        output.SetFromVector(context.get_discrete_state(self._memory).get_value()[7:9])

    def _output_largest(self, context, output: BasicVector) -> None:
        output.SetFromVector(context.get_discrete_state(self._memory).get_value()[9:10])


class LqrBalancer(BalanceController):
    """``u = -K (s - s_ref)`` at 1 kHz, saturated; K re-designed when the posture moves the COM."""

    def __init__(self, tau_max: float, weights: BalanceWeights = BalanceWeights(), period: float = 1e-3,
                 moving_lag: float = 0.05):
        self.weights = weights
        self.gains = ParamsCache(lambda p: design_lqr(p, weights))
        super().__init__(period, tau_max, moving_lag=moving_lag)

    def cache(self) -> ParamsCache:
        return self.gains

    def law(self, s, ref, anchor) -> np.ndarray:
        """``u = -K (s - s_ref)`` with K designed at the planar parameters ``anchor``."""
        return -self.gains.design(anchor) @ (s - ref)

    def control(self, s, ref, anchor, v, w, own):
        return self.law(s, ref, anchor), own
