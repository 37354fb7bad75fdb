"""ORBIT (Sec. 5.2.1): drive on a circle about the object by theta, then face it again, while balancing.

A balancing uBot cannot move sideways, so an orbit is three phases of the balancer's
``command`` ``[v, omega]`` (Sec. 3.3.1): turn in place by -90 deg x sign(theta) so that the
object is abeam, drive an arc of radius r (the robot-object distance at the start) about it
for |theta| r metres at ``omega = sign(theta) v / r``, and turn back by +90 deg x sign(theta) to
face it.  Each phase is closed on **wheel odometry and the IMU only** (the estimator's
travel ``x`` and heading ``psi``, Sec. 3.1.2.3), so wheel slip and the balancer's lean show up
as real pose errors, which the ATG's ORBIT outcome distribution then has to describe.

A phase ends when the controller has converged (heading within :data:`HEADING_TOL` and
turning slower than :data:`RATE_TOL`; the arc's length reached and the robot slower than
:data:`SPEED_TOL`), never on a timer, so the skill's duration emerges from the dynamics.
The skill's state lives in the context (abstract state), its request arrives on an input
port, and its progress is an output port.

A request may instead carry its own ``phases`` (``"turn"``, ``"arc"`` about an object
``radius`` ahead, ``"line"`` straight on): the skill executive drives the robot between the
objects of a multi-object scene with them (Sec. 5.3.3), closed on the same odometry.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field, replace

import numpy as np
from pydrake.common.value import AbstractValue
from pydrake.systems.framework import BasicVector, LeafSystem

__all__ = ["OrbitRequest", "SkillStatus", "OrbitSkill", "orbit_phases", "HEADING_TOL", "RATE_TOL", "SPEED_TOL",
           "ARC_SPEED", "TURN_RATE", "turn_command", "line_command"]

HEADING_TOL = math.radians(1.5)
RATE_TOL = 0.05  # rad/s
SPEED_TOL = 0.04  # m/s
ARC_SPEED = 0.35  # m/s on the arc
TURN_RATE = 0.8  # rad/s, turning in place (uBot-6 turns at up to 4.1 rad/s; Sec. 3.3.4.1 uses 0.6)
K_HEADING = 2.5  # 1/s
K_DISTANCE = 1.2  # 1/s, slowing down towards the arc's end


@dataclass(frozen=True)
class OrbitRequest:
    """Orbit by ``theta`` [rad] in [-pi, pi) about an object ``radius`` metres ahead; ``id`` > 0
    starts a new skill (a request with the id already done is ignored)."""

    id: int = 0
    theta: float = 0.0
    radius: float = 0.8
    #: [(kind, amount)] in place of the orbit's own (:func:`orbit_phases`): "turn" [rad], "arc"
    #: [rad about the object ``radius`` ahead], "line" [m, negative backwards]
    phases: tuple = ()

    def plan(self) -> list[tuple[str, float]]:
        """The phases this request drives (checked: a bad route is refused, not driven)."""
        if not self.phases:
            return orbit_phases(self.theta, self.radius)
        for i, ph in enumerate(self.phases):
            if not (len(ph) == 2 and ph[0] in PHASE_KINDS and math.isfinite(ph[1])):
                raise ValueError(f"OrbitRequest.phases[{i}] = {ph!r}: must be (kind, finite amount), kind in "
                                 f"{PHASE_KINDS}")
        return [(str(k), float(a)) for k, a in self.phases]


PHASE_KINDS = ("turn", "arc", "line")


@dataclass
class SkillStatus:
    id: int = 0  # the request being (or last) executed
    phase: int = -1  # index into the phases; -1 idle
    done: bool = False
    failure: str = ""  # why the skill ended without succeeding ("": it did not fail), as ManipulationStatus has it
    t_start: float = math.nan
    t_end: float = math.nan
    phase_times: list = field(default_factory=list)
    # phase references
    psi0: float = 0.0
    x0: float = 0.0

    @property
    def duration(self) -> float:
        return self.t_end - self.t_start


def orbit_phases(theta: float, radius: float) -> list[tuple[str, float]]:
    """[(kind, amount)]: ("turn", dpsi [rad]), ("arc", signed angle about the object [rad])."""
    if not (math.isfinite(theta) and -math.pi - 1e-9 <= theta < math.pi + 1e-9):
        raise ValueError(f"ORBIT theta = {theta} rad must be in [-pi, pi)")
    if not (math.isfinite(radius) and 0.3 <= radius <= 3.0):
        raise ValueError(f"ORBIT radius = {radius} m must be in [0.3, 3] m")
    if abs(theta) < 1e-9:
        return []
    s = 1.0 if theta > 0 else -1.0
    return [("turn", -s * math.pi / 2), ("arc", theta), ("turn", s * math.pi / 2)]


def turn_command(psi_target: float, psi: float, psid: float, rate: float = TURN_RATE) -> tuple[np.ndarray, bool]:
    """Turn in place to heading ``psi_target``: ``[0, omega]`` and whether it has converged."""
    err = psi_target - psi
    if abs(err) < HEADING_TOL and abs(psid) < RATE_TOL:
        return np.zeros(2), True
    return np.array([0.0, float(np.clip(K_HEADING * err, -rate, rate))]), False


def line_command(length: float, travelled: float, xd: float, psi_ref: float, psi: float, yaw_rate: float = 0.0,
                 speed: float = ARC_SPEED, tol: float = 0.01) -> tuple[np.ndarray, bool]:
    """Drive ``length`` metres (negative: backwards) on odometry; ``yaw_rate`` per metre of travel
    bends the line into an arc (``1/r``), ``psi_ref`` is the heading it should have now; done
    within ``tol`` metres and still."""
    remaining = length - travelled
    if abs(remaining) < tol and abs(xd) < SPEED_TOL:
        return np.zeros(2), True
    v = float(np.clip(K_DISTANCE * remaining, -speed, speed))
    w = yaw_rate * v + K_HEADING * (psi_ref - psi)
    return np.array([v, float(np.clip(w, -TURN_RATE, TURN_RATE))]), False


class OrbitSkill(LeafSystem):
    """Ports: ``planar_state`` (6, the estimator's) and ``request`` (:class:`OrbitRequest`) in;
    ``command`` ``[v, omega]`` (to the balancer) and ``status`` (:class:`SkillStatus`) out."""

    def __init__(self, period: float = 0.01):
        super().__init__()
        self._period = float(period)
        self._state_in = self.DeclareVectorInputPort("planar_state", 6)
        self._request = self.DeclareAbstractInputPort("request", AbstractValue.Make(OrbitRequest()))
        self._status = self.DeclareAbstractState(AbstractValue.Make(SkillStatus()))
        self._cmd = self.DeclareDiscreteState(2)
        self.DeclarePeriodicUnrestrictedUpdateEvent(self._period, 0.0, self._update)
        self.DeclareVectorOutputPort("command", 2, self._output_command, prerequisites_of_calc={self.xd_ticket()})
        self.DeclareAbstractOutputPort("status", lambda: AbstractValue.Make(SkillStatus()), self._output_status,
                                       prerequisites_of_calc={self.abstract_state_ticket(self._status)})

    def _update(self, context, state) -> None:
        t = context.get_time()
        s = self._state_in.Eval(context)
        req: OrbitRequest = self._request.Eval(context)
        st: SkillStatus = replace(context.get_abstract_state(int(self._status)).get_value())
        st.phase_times = list(st.phase_times)
        cmd = np.zeros(2)
        if req.id > 0 and req.id != st.id:  # a new request
            st = SkillStatus(id=req.id, phase=0, done=False, t_start=t, phase_times=[], psi0=s[2], x0=s[0])
        phases = req.plan() if st.phase >= 0 else []
        if st.phase >= 0 and not st.done:
            while st.phase < len(phases):
                kind, amount = phases[st.phase]
                cmd, finished = self._control(kind, amount, req.radius, s, st)
                if not finished:
                    break
                st.phase_times.append(t)
                st.phase += 1
                st.psi0, st.x0 = float(s[2]), float(s[0])
                cmd = np.zeros(2)
            if st.phase >= len(phases):
                st.done, st.t_end, cmd = True, t, np.zeros(2)
        state.get_mutable_abstract_state(int(self._status)).set_value(st)
        state.get_mutable_discrete_state().get_mutable_vector(0).SetFromVector(cmd)

    @staticmethod
    def _control(kind: str, amount: float, radius: float, s, st: SkillStatus) -> tuple[np.ndarray, bool]:
        x, psi, xd, psid = s[0], s[2], s[3], s[5]
        if kind == "turn":
            return turn_command(st.psi0 + amount, psi, psid)
        if kind == "line":
            return line_command(amount, x - st.x0, xd, st.psi0, psi)
        sign = 1.0 if amount > 0 else -1.0
        travelled = x - st.x0
        return line_command(abs(amount) * radius, travelled, xd, st.psi0 + sign * travelled / radius, psi,
                            yaw_rate=sign / radius)

    def _output_command(self, context, output: BasicVector) -> None:
        output.SetFromVector(context.get_discrete_state(0).get_value())

    def _output_status(self, context, output) -> None:
        output.set_value(context.get_abstract_state(int(self._status)).get_value())
