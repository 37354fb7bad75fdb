"""The posture supervisor: runs a sequence of transitions (and drives) as one ``LeafSystem``.

``PostureSupervisor(model, steps)`` plays the phases of each
:class:`~ubot.systems.transitions.Transition` in turn, at 1 kHz:

* ``desired_state`` (output): the phase trajectory's targets ``[q; qdot]`` for the
  implicit-PD actuators (Drake's ``PdControllerGains`` track them);
* ``wheel_torque`` (output): in ``"balance"`` phases the LQR of Sec. 3.2.4, the law of
  :class:`~ubot.systems.balancer.LqrBalancer` (``u = -K (s - s_ref)``, K re-designed as the
  arms move the COM, with the set-point of the
  :class:`~ubot.systems.com_compensator.ComCompensator`); in ``"roll"`` phases a PD
  on each wheel's rolling angle (encoder + pitch, Sec. 3.1.2.3) following the phase's
  rolling offsets (zero: hold the base); both saturated at Table 3.2's wheel torque;
* ``scheduled_posture`` (output): the index in :data:`~ubot.plant.postures.POSTURES` of the
  posture the schedule says the robot is in (a step's source until the step's planned end,
  then its target).  It is read off the clock, not sensed: whether the robot got there is
  what the plant's contact results say (:class:`~ubot.diagrams.postures.ContactMonitor`);
* ``scheduled_contact_set`` (abstract output): that scheduled posture's nominal floor
  contacts (geometry names), again from the schedule, not from the contact results;
* ``status`` (output): ``[step, phase within the step, time into the phase, done]``.

Scooting phases (``Phase.steer`` set) also trim the shoulder yaw at 20 Hz from the
measured arm angles (input ``state``, the robot's ``[q; v]``), which keeps the leading
elbow wheels on their tracks (:func:`~ubot.systems.scooting.caster_trim`).

On entering a phase the supervisor latches the wheels' rolling angles and the balance
reference (travel and heading), so a phase starts from where the last one left the robot.
"""

from __future__ import annotations

import numpy as np
from pydrake.common.value import AbstractValue
from pydrake.systems.framework import BasicVector, LeafSystem

from ..plant.build import UbotModel
from ..plant.postures import POSTURES, posture
from ..plant.specs import SIDES
from .balancer import BalanceWeights, LqrBalancer
from .planar_model import PlanarParams
from .transitions import Transition

__all__ = ["PostureSupervisor"]


class PostureSupervisor(LeafSystem):
    def __init__(self, model: UbotModel, steps: list[Transition], period: float = 1e-3,
                 weights: BalanceWeights = BalanceWeights(), wheel_kp: float | None = None, wheel_kd: float = 3.0):
        super().__init__()
        if not steps:
            raise ValueError("PostureSupervisor: steps is empty; give at least one transition")
        for a, b in zip(steps, steps[1:]):
            if a.target != b.source:
                raise ValueError(f"PostureSupervisor: step {a.source}->{a.target} is followed by "
                                 f"{b.source}->{b.target}; each step must start where the last one ended")
        self.model, self.steps, self.period = model, list(steps), float(period)
        self.names = list(model.actuated_joints)
        self._wheels = [self.names.index(f"{s}_wheel") for s in SIDES]
        self.tau_max = model.spec.joint("left_wheel").continuous_torque
        # rolling-angle PD: saturates at 0.05 rad (6 mm of travel) of error
        self._kp = self.tau_max / 0.05 if wheel_kp is None else float(wheel_kp)
        self._kd = float(wheel_kd)
        # the balancing law is the LqrBalancer's (its gain cache included), called in "balance" phases
        self._lqr = LqrBalancer(self.tau_max, weights, period=self.period)
        # the flat phase list: (step index, phase index in step, phase, start time)
        self.phases, t = [], 0.0
        for i, step in enumerate(self.steps):
            for j, ph in enumerate(step.phases):
                self.phases.append((i, j, ph, t))
                t += ph.duration
        self.end_time = t
        self._starts = np.array([p[3] for p in self.phases])
        self._contacts = {name: posture(model, name).contacts for name in set(
            [s.source for s in self.steps] + [s.target for s in self.steps])}
        n = len(self.names)
        self._state = self.DeclareVectorInputPort("planar_state", 6)
        self._params = self.DeclareVectorInputPort("planar_params", len(PlanarParams.__dataclass_fields__))
        self._setpoint = self.DeclareVectorInputPort("pitch_setpoint", 2)
        self._encoders = self.DeclareVectorInputPort("wheel_encoders", 4)
        self._robot_state = self.DeclareVectorInputPort("state", model.plant.num_multibody_states(model.instance))
        self._yaw = [self.names.index(f"{s}_shoulder_yaw") for s in SIDES]
        self._steering = {k: self._steering_setup(ph, self.steps[i].body_height)
                          for k, (i, _, ph, _) in enumerate(self.phases) if ph.steer is not None}
        # discrete state: [tau_l, tau_r, phase, phi0_l, phi0_r, x_ref, psi_ref, trim_l, trim_r,
        #                  the LQR design's anchor (planar parameters; NaN: none yet)]
        self._n_params = len(PlanarParams.__dataclass_fields__)
        self._memory = self.DeclareDiscreteState(np.concatenate(
            [[0.0, 0.0, -1.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0], np.full(self._n_params, np.nan)]))
        self.DeclarePeriodicDiscreteUpdateEvent(self.period, 0.0, self._update)
        held = {self.xd_ticket()}
        self.DeclareVectorOutputPort("wheel_torque", 2, self._out_torque, prerequisites_of_calc=held)
        timed = {self.time_ticket()}
        self.DeclareVectorOutputPort("desired_state", 2 * n, self._out_desired,
                                     prerequisites_of_calc={self.time_ticket(), self.xd_ticket()})
        self.DeclareVectorOutputPort("scheduled_posture", 1, self._out_posture, prerequisites_of_calc=timed)
        self.DeclareVectorOutputPort("status", 4, self._out_status, prerequisites_of_calc=timed)
        self.DeclareAbstractOutputPort("scheduled_contact_set", lambda: AbstractValue.Make(frozenset()),
                                       self._out_contacts, prerequisites_of_calc=timed)

    def _steering_setup(self, ph, body_height: float | None):
        """Nominal wheel tracks and a context for the measured arms of a scooting phase
        (in the elbow stance at ``body_height``)."""
        from ..plant.postures import apply_posture
        from .scooting import scoot_geometry

        q = ph.trajectory.value(ph.trajectory.start_time()).ravel()
        joints = {n: float(v) for n, v in zip(self.names, q) if not n.endswith("_wheel")}
        ctx = self.model.plant.CreateDefaultContext()
        apply_posture(self.model, ctx, posture(self.model, "four_point_elbow", body_height))
        self.model.set_joint_positions(ctx, joints)
        where = {n: self.model.position_index(n) for n in (f"{s}_shoulder_{j}" for s in SIDES for j in ("pitch", "yaw"))}
        return scoot_geometry(self.model, ctx).wheels, ctx, where

    def _trim(self, k: int, ph, context, trims: np.ndarray) -> np.ndarray:
        from .scooting import STEERING_LIMITS, caster_trim

        nominal, ctx, where = self._steering[k]
        x = self._robot_state.Eval(context)
        self.model.set_joint_positions(ctx, {n: x[i] for n, i in where.items()})
        d = caster_trim(self.model, ctx, nominal, ph.steer)
        lo, hi = STEERING_LIMITS["shoulder_yaw"]
        base = ph.trajectory.value(min(context.get_time() - self.phases[k][3], ph.duration)).ravel()[self._yaw]
        return np.clip(base + trims + np.array([d[s] for s in SIDES]), lo, hi) - base

    # -- schedule --------------------------------------------------------------------
    def locate(self, t: float) -> tuple[int, float]:
        """(flat phase index, time into that phase); past the end, the last phase at its end."""
        k = int(np.searchsorted(self._starts, t, side="right") - 1)
        k = max(0, min(k, len(self.phases) - 1))
        _, _, ph, t0 = self.phases[k]
        return k, min(t - t0, ph.duration)

    def posture_at(self, t: float) -> str:
        """The posture the schedule has the robot in at ``t`` (not a measurement)."""
        if t >= self.end_time:
            return self.steps[-1].target
        i, _, _, _ = self.phases[self.locate(t)[0]]
        return self.steps[i].source

    def step_times(self) -> list[tuple[float, float]]:
        """(start, end) time of every step."""
        out, t = [], 0.0
        for s in self.steps:
            out.append((t, t + s.duration))
            t += s.duration
        return out

    # -- control ---------------------------------------------------------------------
    def _update(self, context, discrete_state) -> None:
        t = context.get_time()
        k, tau = self.locate(t)
        ph = self.phases[k][2]
        s = self._state.Eval(context)
        enc = self._encoders.Eval(context)
        mem = context.get_discrete_state(self._memory).get_value().copy()
        rolling = enc[:2] + s[1]
        rolling_rate = enc[2:] + s[4]
        if int(mem[2]) != k:  # entering a phase: latch where the robot is
            mem[2], mem[3:5], mem[5], mem[6], mem[7:9] = k, rolling, s[0], s[2], 0.0
        if k in self._steering and abs(t / 0.05 - round(t / 0.05)) < 1e-6:  # 20 Hz
            mem[7:9] = self._trim(k, ph, context, mem[7:9])
        if ph.wheels == "balance":
            theta_sp, theta_rate = self._setpoint.Eval(context)
            if ph.lean:
                x = min(1.0, tau / ph.duration)
                theta_sp += ph.lean * x * x * (3.0 - 2.0 * x)
            ref = np.array([mem[5], theta_sp, mem[6], 0.0, theta_rate, 0.0])
            mem[9:] = self._lqr.gains.anchor(mem[9:], self._params.Eval(context))
            u = self._lqr.law(s, ref, mem[9:])
        else:
            q = ph.trajectory.value(tau).ravel()
            qd = ph.trajectory.EvalDerivative(tau, 1).ravel() if tau < ph.duration else np.zeros(len(q))
            target = mem[3:5] + q[self._wheels]
            u = self._kp * (target - rolling) + self._kd * (qd[self._wheels] - rolling_rate)
        mem[:2] = np.clip(u, -self.tau_max, self.tau_max)
        discrete_state.get_mutable_vector(self._memory).SetFromVector(mem)

    def _out_torque(self, context, output: BasicVector) -> None:
        output.SetFromVector(context.get_discrete_state(self._memory).get_value()[:2])

    def _out_desired(self, context, output: BasicVector) -> None:
        k, tau = self.locate(context.get_time())
        traj = self.phases[k][2].trajectory
        q = traj.value(tau).ravel()
        qd = traj.EvalDerivative(tau, 1).ravel() if tau < traj.end_time() else np.zeros(len(q))
        if k in self._steering:
            mem = context.get_discrete_state(self._memory).get_value()
            if int(mem[2]) == k:
                q[self._yaw] += mem[7:9]
        output.SetFromVector(np.concatenate([q, qd]))

    def _out_posture(self, context, output: BasicVector) -> None:
        output.SetAtIndex(0, POSTURES.index(self.posture_at(context.get_time())))

    def _out_status(self, context, output: BasicVector) -> None:
        t = context.get_time()
        k, tau = self.locate(t)
        i, j, _, _ = self.phases[k]
        output.SetFromVector([i, j, tau, float(t >= self.end_time)])

    def _out_contacts(self, context, output) -> None:
        output.set_value(frozenset(self._contacts[self.posture_at(context.get_time())]))
