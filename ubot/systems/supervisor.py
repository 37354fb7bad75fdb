"""The posture supervisor: runs a sequence of transitions (and drives) as one ``LeafSystem``.

``PostureSupervisor(model, steps)`` plays the phases of each
:class:`~ubot.systems.transitions.Transition` in turn, at 1 kHz.  A phase's trajectory
is its reference path; neither its clock nor its end is a timer:

* **the governor**: the reference's own time ``tau`` advances at a rate ``g`` in [0, 1]
  of real time (``dtau/dt = g(e)``): 1 while the robot keeps up, falling linearly to 0 as
  its lag ``e`` grows from ``lag_free`` to ``lag_stop`` (shoulder and elbow joints) or from ``roll_free``
  to ``roll_stop`` (the wheels' rolling angle, ``"roll"`` phases).  The lag of an actuator
  the reference moves is its error *behind* the reference, ``-sign(dq_ref/dtau) (q -
  q_ref)``; of one the phase holds, ``|q - q_ref|``.  A robot ahead of its reference
  (the body sinking faster than planned) is not held back by it.  The reference so waits
  for a robot that lags (a joint saturated under load, a perturbed start, an arm held
  back) and the phase takes longer; the feed-forward velocity is scaled by the same ``g``;
* the phase **ends when the robot has converged** on the trajectory's end (so a step's
  duration emerges from the controllers and changes with the start state): once the
  reference has run out, the supervisor waits until every shoulder and elbow joint is
  within ``q_tol`` (8 degrees: the PD's steady error under the body's weight) of its target
  and slower than ``qd_tol``, the base wheels are within ``roll_tol`` of their rolling
  target or have stalled within ``stall_tol`` of it or past it (``"roll"`` phases: the base
  blocked by the body lying on the floor, or carried on by it), or the body pitches
slower than ``qd_tol`` (``"balance"`` phases), for ``dwell`` seconds; after ``max_wait``
seconds it moves on anyway and counts a timeout, as it does when the governor has held
the reference more than ``hold_factor`` times the phase's length.  The outputs:

* ``desired_state`` (output): the phase trajectory's targets ``[q; qdot]`` for the
  implicit-PD actuators (Drake's ``PdControllerGains`` track them);
* ``wheel_torque`` (output): in ``"balance"`` phases the LQR of Sec. 3.2.4, the law of
  :class:`~ubot.systems.balancer.LqrBalancer` (``u = -K (s - s_ref)``, K re-designed as the
  arms move the COM, with the set-point of the
  :class:`~ubot.systems.com_compensator.ComCompensator`); in ``"roll"`` phases a PD
  on each wheel's rolling angle (encoder + pitch, Sec. 3.1.2.3) following the phase's
  rolling offsets (zero: hold the base); both saturated at Table 3.2's wheel torque;
* ``scheduled_posture`` (output): the index in :data:`~ubot.plant.postures.POSTURES` of the
  posture the supervisor has the robot in (a step's source until its last phase has
  converged, then its target).  It is the controller's view, not a contact measurement:
  whether the robot got there is what the plant's contact results say
  (:class:`~ubot.diagrams.postures.ContactMonitor`);
* ``scheduled_contact_set`` (abstract output): that posture's nominal floor contacts
  (geometry names), again not from the contact results;
* ``status`` (output): ``[step, phase within the step, the reference's time tau, done]``;
* ``step_ends`` (output): per step the simulated time it ended (NaN: not yet), and the
  number of phases that ended on ``max_wait`` or ``phase_limit`` rather than on convergence.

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
                 weights: BalanceWeights = BalanceWeights(), wheel_kp: float | None = None, wheel_kd: float = 3.0,
                 q_tol: float = np.radians(8.0), qd_tol: float = 0.25, roll_tol: float = 0.08, dwell: float = 0.05,
                 max_wait: float = 2.0, stall_tol: float = 0.4, lag_free: float = np.radians(4.0),
                 lag_stop: float = np.radians(10.0), roll_free: float = 0.1, roll_stop: float = 0.3,
                 hold_factor: float = 3.0):
        super().__init__()
        if not steps:
            raise ValueError("PostureSupervisor: steps is empty; give at least one transition")
        for a, b in zip(steps, steps[1:]):
            if a.target != b.source:
                raise ValueError(f"PostureSupervisor: step {a.source}->{a.target} is followed by "
                                 f"{b.source}->{b.target}; each step must start where the last one ended")
        self.model, self.steps, self.period = model, list(steps), float(period)
        self.q_tol, self.qd_tol, self.roll_tol = float(q_tol), float(qd_tol), float(roll_tol)
        self.dwell, self.max_wait, self.stall_tol = float(dwell), float(max_wait), float(stall_tol)
        if not (0 <= lag_free < lag_stop and 0 <= roll_free < roll_stop and hold_factor >= 1):
            raise ValueError(f"PostureSupervisor: need 0 <= lag_free ({lag_free}) < lag_stop ({lag_stop}), "
                             f"0 <= roll_free ({roll_free}) < roll_stop ({roll_stop}), hold_factor ({hold_factor}) >= 1")
        self.lag_free, self.lag_stop = float(lag_free), float(lag_stop)
        self.roll_free, self.roll_stop, self.hold_factor = float(roll_free), float(roll_stop), float(hold_factor)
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
        self.end_time = t  # of the reference alone: the steps' design durations added up
        self._starts = np.array([p[3] for p in self.phases])
        self._held = [self._held_actuators(ph) for _, _, ph, _ in self.phases]
        # per phase, the sign of its wheels' whole rolling motion (+1 forward, -1 back, 0 held)
        self._wheel_sense = [np.sign(ph.trajectory.value(ph.duration).ravel()[self._wheels]
                                     - ph.trajectory.value(0.0).ravel()[self._wheels]) for _, _, ph, _ in self.phases]
        arms = [n for n in self.names if not n.endswith("_wheel")]
        # the governor watches the limbs (shoulders, elbows): the head and torso carry no load,
        # and a head resting on the floor must not hold a transition up
        limbs = [n for n in arms if "shoulder" in n or "elbow" in n]
        self._limbs = np.array([self.names.index(n) for n in limbs])
        self._limb_q = np.array([model.position_index(n) for n in limbs])
        self._limb_v = np.array([model.plant.num_positions(model.instance) + model.velocity_index(n) for n in limbs])
        self._arm_act = np.array([self.names.index(n) for n in arms])
        self._arm_q = np.array([model.position_index(n) for n in arms])
        self._arm_v = np.array([model.plant.num_positions(model.instance) + model.velocity_index(n) for n in arms])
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
        #                  then [phase start time, converged since (NaN: not), done, timeouts,
        #                  the end time of every step (NaN: not yet)],
        #                  then [the reference's time tau, the governor's rate g, when tau ran out]
        self._clock = 9 + self._n_params
        self._tau = self._clock + 4 + len(self.steps)
        self._memory = self.DeclareDiscreteState(np.concatenate(
            [[0.0, 0.0, -1.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0], np.full(self._n_params, np.nan),
             [0.0, np.nan, 0.0, 0.0], np.full(len(self.steps), np.nan), [0.0, 1.0, np.nan]]))
        self.DeclarePeriodicDiscreteUpdateEvent(self.period, 0.0, self._update)
        held = {self.xd_ticket()}
        self.DeclareVectorOutputPort("wheel_torque", 2, self._out_torque, prerequisites_of_calc=held)
        timed = {self.time_ticket(), self.xd_ticket()}
        self.DeclareVectorOutputPort("desired_state", 2 * n, self._out_desired, prerequisites_of_calc=timed)
        self.DeclareVectorOutputPort("scheduled_posture", 1, self._out_posture, prerequisites_of_calc=timed)
        self.DeclareVectorOutputPort("status", 4, self._out_status, prerequisites_of_calc=timed)
        self.DeclareVectorOutputPort("step_ends", len(self.steps) + 1, self._out_step_ends, prerequisites_of_calc=held)
        self.DeclareAbstractOutputPort("scheduled_contact_set", lambda: AbstractValue.Make(frozenset()),
                                       self._out_contacts, prerequisites_of_calc=timed)

    @staticmethod
    def _held_actuators(ph) -> np.ndarray:
        """Per actuator: does the phase hold it (its reference moves less than 1 degree)?"""
        traj = ph.trajectory
        q = np.column_stack([traj.value(t).ravel() for t in np.linspace(traj.start_time(), traj.end_time(), 41)])
        return np.ptp(q, axis=1) < np.radians(1.0)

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

    def _trim(self, k: int, ph, context, trims: np.ndarray, tau: float) -> np.ndarray:
        from .scooting import STEERING_LIMITS, caster_trim

        nominal, ctx, where = self._steering[k]
        x = self._robot_state.Eval(context)
        self.model.set_joint_positions(ctx, {n: x[i] for n, i in where.items()})
        d = caster_trim(self.model, ctx, nominal, ph.steer)
        lo, hi = STEERING_LIMITS["shoulder_yaw"]
        base = ph.trajectory.value(tau).ravel()[self._yaw]
        return np.clip(base + trims + np.array([d[s] for s in SIDES]), lo, hi) - base

    # -- where the supervisor is ---------------------------------------------------------
    def _where(self, mem: np.ndarray, t: float) -> tuple[int, float]:
        """(flat phase index, the reference's time tau in it, within the reference)."""
        k = max(int(mem[2]), 0)
        return k, min(max(float(mem[self._tau]), 0.0), self.phases[k][2].duration)

    def locate(self, context) -> tuple[int, float]:
        """(flat phase index, the reference's time tau in it) in ``context``."""
        return self._where(context.get_discrete_state(self._memory).get_value(), context.get_time())

    def posture_in(self, context) -> str:
        """The posture the supervisor has the robot in (not a measurement)."""
        mem = context.get_discrete_state(self._memory).get_value()
        if mem[self._clock + 2] > 0.5:
            return self.steps[-1].target
        i = self.phases[self._where(mem, context.get_time())[0]][0]
        return self.steps[i].source

    def step_ends(self, context) -> np.ndarray:
        """Per step the simulated time it ended (NaN: not yet)."""
        return context.get_discrete_state(self._memory).get_value()[self._clock + 4:self._tau].copy()

    def phase_limit(self, ph) -> float:
        """The longest a phase may take [s] before the supervisor moves on (a timeout)."""
        return self.hold_factor * ph.duration + self.max_wait

    def step_limit(self, step) -> float:
        """The longest a step may take [s] (its phases' :meth:`phase_limit` s)."""
        return sum(self.phase_limit(ph) for ph in step.phases)

    def _governor(self, k: int, tau: float, x: np.ndarray, mem: np.ndarray, rolling, rolling_rate) -> float:
        """The reference's rate ``g`` in [0, 1] from the robot's lag (module docstring); 0 for
        a state that is not finite (a diverged simulation must not make the clock NaN)."""
        ph, held = self.phases[k][2], self._held[k]
        q_ref = self._reference(k, tau, mem)
        direction = np.sign(ph.trajectory.EvalDerivative(tau, 1).ravel())
        err = np.empty(len(self.names))
        err[self._arm_act] = x[self._arm_q] - q_ref[self._arm_act]
        err[self._wheels] = rolling - mem[3:5] - q_ref[self._wheels]
        lag = np.where(held, np.abs(err), -direction * err)
        g = (self.lag_stop - float(np.max(lag[self._limbs]))) / (self.lag_stop - self.lag_free)
        if ph.wheels == "roll" and np.any(np.abs(rolling_rate) >= 0.05):
            # stalled wheels are not lagging (the base is blocked; convergence accepts a stall)
            g = min(g, (self.roll_stop - float(np.max(lag[self._wheels]))) / (self.roll_stop - self.roll_free))
        if not g > 0.0:  # also NaN
            return 0.0
        return min(g, 1.0)

    def design_step_times(self) -> list[tuple[float, float]]:
        """(start, end) of every step if each phase ended with its reference (the design)."""
        out, t = [], 0.0
        for s in self.steps:
            out.append((t, t + s.duration))
            t += s.duration
        return out

    def _reference(self, k: int, tau: float, mem: np.ndarray) -> np.ndarray:
        """Phase ``k``'s targets at ``tau``, with the scoot's shoulder-yaw trims (as output)."""
        q_ref = self.phases[k][2].trajectory.value(tau).ravel()
        if k in self._steering and int(mem[2]) == k:
            q_ref[self._yaw] += mem[7:9]
        return q_ref

    def _converged(self, k: int, tau: float, x: np.ndarray, s: np.ndarray, mem: np.ndarray, rolling,
                   rolling_rate) -> bool:
        """The limbs (shoulders, elbows) within ``q_tol`` of their targets and slower than
        ``qd_tol`` (the head and torso carry no load: a head resting on the floor may stay
        off its target), and the wheels or the body settled (module docstring)."""
        ph = self.phases[k][2]
        q_ref = self._reference(k, tau, mem)
        if np.any(np.abs(x[self._limb_q] - q_ref[self._limbs]) > self.q_tol):
            return False
        if np.any(np.abs(x[self._limb_v]) > self.qd_tol):
            return False
        if ph.wheels == "roll":
            signed = rolling - mem[3:5] - q_ref[self._wheels]
            err = np.abs(signed)
            if np.all(err < self.roll_tol) and np.all(np.abs(rolling_rate) < 1.0):
                return True
            # stalled: the base blocked short of its target (e.g. the body lying on the floor),
            # or carried past it (the body sank faster than the reference)
            ahead = self._wheel_sense[k] * signed > 0
            return bool(np.all((err < self.stall_tol) | ahead) and np.all(np.abs(rolling_rate) < 0.05))
        return abs(float(s[4])) < self.qd_tol  # balancing: the body has stopped pitching

    # -- control ---------------------------------------------------------------------
    def _update(self, context, discrete_state) -> None:
        t = context.get_time()
        s = self._state.Eval(context)
        enc = self._encoders.Eval(context)
        mem = context.get_discrete_state(self._memory).get_value().copy()
        rolling = enc[:2] + s[1]
        rolling_rate = enc[2:] + s[4]
        c = self._clock
        g_at = self._tau + 1
        if int(mem[2]) < 0:  # the first update: phase 0 starts here; latch where the robot is
            mem[2], mem[3:5], mem[5], mem[6], mem[7:9], mem[c] = 0, rolling, s[0], s[2], 0.0, t
            mem[self._tau:] = 0.0, 1.0, np.nan
        k, tau = self._where(mem, t)
        ph = self.phases[k][2]
        x = self._robot_state.Eval(context)
        if mem[c + 2] < 0.5 and tau < ph.duration:  # the governor advances the reference
            mem[g_at] = self._governor(k, tau, x, mem, rolling, rolling_rate)
            mem[self._tau] = tau = min(tau + mem[g_at] * self.period, ph.duration)
            if tau >= ph.duration:
                mem[g_at + 1] = t
        if mem[c + 2] < 0.5 and tau >= ph.duration:  # the reference has run out: converged yet?
            if self._converged(k, tau, x, s, mem, rolling, rolling_rate):
                if np.isnan(mem[c + 1]):
                    mem[c + 1] = t
            else:
                mem[c + 1] = np.nan
            settled = not np.isnan(mem[c + 1]) and t - mem[c + 1] >= self.dwell
            late = t - mem[g_at + 1] >= self.max_wait
        else:
            settled, late = False, False
        if mem[c + 2] < 0.5 and not settled and t - mem[c] >= self.phase_limit(ph):
            late = True  # held by the governor (or converging) for too long
        if mem[c + 2] < 0.5 and (settled or late):
            mem[c + 3] += float(late and not settled)
            i = self.phases[k][0]
            if k + 1 == len(self.phases) or self.phases[k + 1][0] != i:
                mem[c + 4 + i] = t  # the step is over
            if k + 1 < len(self.phases):  # the next phase starts from where the robot is
                mem[2], mem[3:5], mem[5], mem[6], mem[7:9], mem[c], mem[c + 1] = (
                    k + 1, rolling, s[0], s[2], 0.0, t, np.nan)
                mem[self._tau:] = 0.0, 1.0, np.nan
                k, tau = k + 1, 0.0
                ph = self.phases[k][2]
            else:
                mem[c + 2] = 1.0
        if k in self._steering and abs(t / 0.05 - round(t / 0.05)) < 1e-6:  # 20 Hz
            mem[7:9] = self._trim(k, ph, context, mem[7:9], tau)
        if ph.wheels == "balance":
            theta_sp, theta_rate = self._setpoint.Eval(context)
            if ph.lean:
                x = min(1.0, tau / ph.duration)
                theta_sp += ph.lean * x * x * (3.0 - 2.0 * x)
            ref = np.array([mem[5], theta_sp, mem[6], 0.0, theta_rate, 0.0])
            a = slice(9, 9 + self._n_params)  # the LQR design's anchor
            mem[a] = self._lqr.gains.anchor(mem[a], self._params.Eval(context))
            u = self._lqr.law(s, ref, mem[a])
        else:
            q = ph.trajectory.value(tau).ravel()
            qd = mem[g_at] * ph.trajectory.EvalDerivative(tau, 1).ravel() if tau < ph.duration else np.zeros(len(q))
            target = mem[3:5] + q[self._wheels]
            u = self._kp * (target - rolling) + self._kd * (qd[self._wheels] - rolling_rate)
        mem[:2] = np.clip(u, -self.tau_max, self.tau_max)
        discrete_state.get_mutable_vector(self._memory).SetFromVector(mem)

    def _out_torque(self, context, output: BasicVector) -> None:
        output.SetFromVector(context.get_discrete_state(self._memory).get_value()[:2])

    def _out_desired(self, context, output: BasicVector) -> None:
        k, tau = self.locate(context)
        traj = self.phases[k][2].trajectory
        mem = context.get_discrete_state(self._memory).get_value()
        q = traj.value(tau).ravel()
        qd = mem[self._tau + 1] * traj.EvalDerivative(tau, 1).ravel() if tau < traj.end_time() else np.zeros(len(q))
        if k in self._steering:
            if int(mem[2]) == k:
                q[self._yaw] += mem[7:9]
        output.SetFromVector(np.concatenate([q, qd]))

    def _out_posture(self, context, output: BasicVector) -> None:
        output.SetAtIndex(0, POSTURES.index(self.posture_in(context)))

    def _out_status(self, context, output: BasicVector) -> None:
        k, tau = self.locate(context)
        i, j, _, _ = self.phases[k]
        done = context.get_discrete_state(self._memory).get_value()[self._clock + 2]
        output.SetFromVector([i, j, tau, float(done > 0.5)])

    def _out_step_ends(self, context, output: BasicVector) -> None:
        mem = context.get_discrete_state(self._memory).get_value()
        output.SetFromVector(np.concatenate([mem[self._clock + 4:self._tau], [mem[self._clock + 3]]]))

    def timeouts(self, context) -> int:
        """Phases that ended on ``max_wait`` or ``phase_limit`` rather than on convergence, so far."""
        return int(context.get_discrete_state(self._memory).get_value()[self._clock + 3])

    def _out_contacts(self, context, output) -> None:
        output.set_value(frozenset(self._contacts[self.posture_in(context)]))
