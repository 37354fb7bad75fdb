"""Postural transition controllers (Sec. 3.2.5, Fig. 3.14, Table 3.3) as phased joint trajectories.

Every edge of Table 3.3 is a :class:`Transition`: a few :class:`Phase` s, each a
``PiecewisePolynomial`` of targets for the robot's implicit-PD actuators (tracked by
Drake's ``PdControllerGains``) together with a mode for the base wheels:

* ``"balance"``: the LQR balancer drives the wheels (2-point stance, Sec. 3.2.4);
* ``"roll"``: the wheels follow a rolling angle (relative to the phase start) that the
  trajectory carries in the wheels' entries; zero holds the base where it is.

The trajectories follow *stance paths*: one-parameter families of configurations, in
the body pitch ``p``, whose supports stay on the floor:

* hand path: elbows straight, shoulder roll putting both hands on the floor, base
  travel keeping the hands where they are (the wheels roll; the hands do not slide);
  from the upright landing on the hands down to prone;
* elbow path: Eq. 3.1 in reverse, ``h = r1 + b cos p``, shoulder roll
  ``theta_1 = p + acos((h - r2)/a)`` and the forearm 20 degrees above the horizontal;
  the elbow wheels roll, the base stays.

Raising the body out of prone onto the hands is a toggle: arm and body lie almost in
line, so the base wheels pushing the base towards the hands lift the shoulders.  It is
still the hardest edge (Table 3.3's 981 J): the arms' effort limit in transitions is
:data:`INTERMITTENT_TORQUE` times the continuous torque.

Timing.  No phase is given a duration: each reference is as fast as
:data:`SPEED_FRACTION` of Table 3.2's maximum joint speed allows (the fastest joint of
the phase sets it, :meth:`TransitionLibrary.speed_limited`), a lean at most
:data:`LEAN_RATE`, and the supervisor's governor slows it further whenever the robot lags
(:class:`~ubot.systems.supervisor.PostureSupervisor`).  A step's length is therefore the
geometry of its stance paths and the controllers' response; Table 3.3's times are only
compared with it (``ubot bench postures``).

Hand-over at contact: going down (2-point -> 4-point) the balancer stays on while the
arms reach down and its set-point then moves forward, tipping the robot onto its hands
before the wheels switch to holding; going up (4-point -> 2-point) the balancer is
switched on once the hand path has brought the centre of mass just past the axle, and
the arms lift (elbows first: swinging the arms back would drive the hands into the floor).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np
from pydrake.trajectories import PiecewisePolynomial

from ..plant.build import UbotModel
from ..plant.postures import balance_pitch, eq_3_1, head_level, posture, roll_onto_floor
from ..plant.posture_graph import TABLE_3_3
from ..plant.specs import SIDES

__all__ = ["WHEEL_MODES", "INTERMITTENT_TORQUE", "Phase", "Transition", "TransitionLibrary", "drive_phase",
           "rolled_distance"]

WHEEL_MODES = ("balance", "roll")

#: Effort limit of the arm joints during transitions, as a multiple of Table 3.2's
#: continuous torque.  Raising the body from prone onto straight arms needs about 1.25x
#: at the elbow (measured: at 1.0x the elbows fold and the robot stays down; at 1.25x and
#: above it stands); 1.5x is a usual intermittent rating of a planetary gear motor.  The
#: RMS torque over each transition is reported against the continuous torque.
INTERMITTENT_TORQUE = 1.5

#: The fastest a transition reference moves an actuator, as a fraction of its Table 3.2
#: maximum speed (uBot-6: shoulder roll 20 deg/s, the other arm joints 47 deg/s).  Table 3.2
#: rates the motors unloaded; in transitions they move the robot's weight, and at a fifth
#: of it the PD's lag stays within a few degrees (measured: 3.7 deg at most, under the
#: body's weight).  One number for every phase and both robots; it is not fitted to Table 3.3.
SPEED_FRACTION = 0.2

#: The fastest the balancer's pitch set-point is leaned onto the hands [rad/s].
LEAN_RATE = math.radians(10.0)

#: The shortest phase [s] (a phase that hardly moves still gives the PD time to settle).
MIN_PHASE = 0.25


@dataclass(frozen=True)
class Phase:
    """``trajectory(t)`` (phase-local t in [0, duration]) gives the actuator targets in
    actuator order; in ``"roll"`` mode the wheel entries are rolling-angle offsets [rad]."""

    label: str
    wheels: str
    trajectory: PiecewisePolynomial
    posture: str | None = None  # posture the robot is in during the phase (None: in transit)
    #: "balance" only: offset [rad] added to the balancer's pitch set-point, ramped in over
    #: the phase, so the robot leans forward onto its hands before the hand-over
    lean: float = 0.0
    #: "roll" only: scooting with this steering angle phi_des [rad] (Sec. 3.3.2.2): the
    #: supervisor trims the shoulder yaw from the measured arms to keep the leading elbow
    #: wheels on their tracks (:func:`~ubot.systems.scooting.caster_trim`)
    steer: float | None = None

    def __post_init__(self):
        if self.wheels not in WHEEL_MODES:
            raise ValueError(f"Phase '{self.label}': wheels = {self.wheels!r}; choose one of {WHEEL_MODES}")

    @property
    def duration(self) -> float:
        return float(self.trajectory.end_time() - self.trajectory.start_time())


@dataclass(frozen=True)
class Transition:
    source: str
    target: str
    phases: tuple[Phase, ...]
    body_height: float | None = None
    notes: dict = field(default_factory=dict)

    @property
    def duration(self) -> float:
        return sum(p.duration for p in self.phases)

    @property
    def table_3_3_time(self) -> float | None:
        row = TABLE_3_3.get((self.source, self.target))
        return None if row is None else row[2]


def _smoothstep(s: np.ndarray) -> np.ndarray:
    return s * s * (3.0 - 2.0 * s)


class TransitionLibrary:
    """Builds the transition trajectories of ``model`` (see the module docstring).

    ``body_height`` is the elbow stance's H (Eq. 3.1; default the posture's 0.30 m).
    """

    #: Hand height [m] above the floor when the arms have reached down while balancing.
    REACH_CLEARANCE = 0.03
    #: Elbow wheels are targeted this far [m] into the floor, so that the PD presses them on
    #: and they take load rather than hover.  (Hands are not: pushing a hand into the floor
    #: levers the body backwards, which tipped the robot over at the hand-over.)
    PRESS = 0.01
    #: Pitch [rad] beyond the centre-of-mass-over-axle pitch at which the balancer takes over.
    HANDOVER_LEAN = math.radians(3.0)
    #: Set-point offset [rad] with which the balancer leans the robot onto its hands.
    LANDING_LEAN = math.radians(3.0)
    SAMPLES = 16

    def __init__(self, model: UbotModel, body_height: float | None = None):
        self.model = model
        self.names = list(model.actuated_joints)
        self._balancing = posture(model, "balancing")
        self._hand = posture(model, "four_point_hand")
        self._elbow = posture(model, "four_point_elbow", body_height)
        self._prone = posture(model, "prone")
        self.body_height = self._elbow.body_height

    # -- configuration helpers -------------------------------------------------------
    def vector(self, joints: dict[str, float], wheel_offset: float = 0.0) -> np.ndarray:
        """Actuator-order targets from joint angles; wheels get ``wheel_offset``."""
        q = np.array([joints.get(n, 0.0) for n in self.names], dtype=float)
        for side in SIDES:
            q[self.names.index(f"{side}_wheel")] = wheel_offset
        return q

    def hand_stance(self, pitch: float, height: float = 0.0) -> dict[str, float]:
        """Straight arms with both hands ``height`` above the floor (negative: pressing)."""
        q = dict(self._hand.joints)
        q.update(head_level(self.model, pitch))
        # the hand is lowest with the arm vertical (theta_1 = pitch); the stance is the
        # crossing in front of that
        theta1 = roll_onto_floor(self.model, q, pitch, "left", "hand", bracket=(pitch, pitch + 2.0),
                                 height=height)
        for side in SIDES:
            q[f"{side}_shoulder_roll"] = theta1
        return q

    def hand_reach(self, pitch: float) -> float:
        """Horizontal distance [m] from the axle to the hands' floor contact on the hand path."""
        ctx = self.model.scratch_context()
        _place(self.model, ctx, pitch, self.hand_stance(pitch))
        plant = self.model.plant
        p = plant.CalcPointsPositions(ctx, self.model.body("left_hand").body_frame(),
                                      [0.0, 0.0, -self.model.layout.hand_radius], plant.world_frame())
        return float(p[0, 0])

    def elbow_stance(self, pitch: float, press: float = 0.0) -> dict[str, float]:
        """Eq. 3.1 at the shoulder height ``h = r1 + b cos(pitch)`` (elbow wheels pressed by ``press``)."""
        lay = self.model.layout
        h = lay.wheel_radius + lay.b * math.cos(pitch)
        _, _, beta = eq_3_1(h + press, lay.a, lay.b, lay.wheel_radius, lay.elbow_wheel_radius)
        lo, hi = self.model.spec.joint("left_elbow").range_rad
        q = dict(self._elbow.joints)
        q.update(head_level(self.model, pitch))
        for side in SIDES:
            q[f"{side}_shoulder_roll"] = pitch + beta
            q[f"{side}_elbow"] = float(np.clip(math.radians(110.0) - beta, lo, hi))
        return q

    def handover_pitch(self) -> float:
        """Pitch on the hand path where the COM is over the axle, plus :attr:`HANDOVER_LEAN`."""
        from scipy.optimize import brentq

        model, ctx = self.model, self.model.scratch_context()

        def com_x(p: float) -> float:
            _place(model, ctx, p, self.hand_stance(p))
            return float(model.plant.CalcCenterOfMassPositionInWorld(ctx, [model.instance])[0])

        return brentq(com_x, -0.6, self._hand.base_pitch) + self.HANDOVER_LEAN

    def reach_pose(self) -> tuple[dict[str, float], float]:
        """Straight arms reaching down to :attr:`REACH_CLEARANCE` above the floor while
        balancing (pitch and arm angle solved together: the arms move the COM)."""
        q = dict(self._balancing.joints)
        for side in SIDES:  # the hand stance's straight arms, so the hand path continues smoothly
            for j in ("shoulder_pitch", "shoulder_yaw", "elbow"):
                q[f"{side}_{j}"] = self._hand.joints[f"{side}_{j}"]
        pitch = self._balancing.base_pitch
        for _ in range(8):
            theta1 = roll_onto_floor(self.model, q, pitch, "left", "hand", bracket=(pitch, pitch + 2.0),
                                     height=self.REACH_CLEARANCE)
            for side in SIDES:
                q[f"{side}_shoulder_roll"] = theta1
            pitch = balance_pitch(self.model, q)
        q.update(head_level(self.model, pitch))
        return q, pitch

    # -- phase builders ----------------------------------------------------------------
    def speed_limited(self, unit: PiecewisePolynomial, lean: float = 0.0) -> float:
        """The duration [s] at which the unit-time reference ``unit`` moves no actuator faster
        than :data:`SPEED_FRACTION` of its Table 3.2 speed, nor leans faster than
        :data:`LEAN_RATE` (a smoothstep ``lean`` peaks at 1.5 lean / T), nor is shorter than
        :data:`MIN_PHASE`: ``T = max_j max_s |dq_j/ds| / (SPEED_FRACTION w_j)``."""
        s = np.linspace(unit.start_time(), unit.end_time(), 201)
        rate = np.max(np.abs(np.column_stack([unit.EvalDerivative(x, 1).ravel() for x in s])), axis=1)
        limit = np.array([SPEED_FRACTION * self.model.spec.joint(n).max_speed for n in self.names])
        return max(MIN_PHASE, float(np.max(rate / limit)), 1.5 * abs(lean) / LEAN_RATE)

    def move(self, label: str, wheels: str, q_a: np.ndarray, q_b: np.ndarray,
             posture_name: str | None = None, lean: float = 0.0) -> Phase:
        """A rest-to-rest cubic from ``q_a`` to ``q_b``, as fast as :meth:`speed_limited` allows."""
        knots = np.column_stack([q_a, q_b])
        duration = self.speed_limited(PiecewisePolynomial.CubicHermite([0.0, 1.0], knots, np.zeros_like(knots)),
                                      lean)
        traj = PiecewisePolynomial.CubicHermite([0.0, duration], knots, np.zeros_like(knots))
        return Phase(label, wheels, traj, posture_name, lean)

    def path(self, label: str, wheels: str, p_a: float, p_b: float, joints_at, travel_at=None) -> Phase:
        """Follow a stance path from pitch ``p_a`` to ``p_b`` (smoothstep in the path parameter,
        as fast as :meth:`speed_limited` allows); ``travel_at(p)`` is the base travel [m]
        (forward positive) the wheels roll relative to ``p_a``."""
        s = np.linspace(0.0, 1.0, self.SAMPLES)
        pitches = p_a + (p_b - p_a) * _smoothstep(s)
        r = self.model.layout.wheel_radius
        x0 = travel_at(p_a) if travel_at else 0.0
        knots = np.column_stack([self.vector(joints_at(p), ((travel_at(p) - x0) / r) if travel_at else 0.0)
                                 for p in pitches])
        duration = self.speed_limited(PiecewisePolynomial.CubicShapePreserving(s, knots, zero_end_point_derivatives=True))
        traj = PiecewisePolynomial.CubicShapePreserving(duration * s, knots, zero_end_point_derivatives=True)
        return Phase(label, wheels, traj)

    # -- the six transitions of Table 3.3 ----------------------------------------------
    def plan(self, source: str, target: str) -> Transition:
        """The transition ``source -> target`` (an edge of Table 3.3)."""
        key = (source, target)
        if key not in TABLE_3_3:
            edges = ", ".join(f"{a}->{b}" for a, b in TABLE_3_3)
            raise ValueError(f"no transition controller for {source} -> {target}; the controlled "
                             f"transitions are Table 3.3's: {edges}")
        return getattr(self, f"_{source}_to_{target}")()

    def _hand_travel(self, p: float) -> float:
        # hands stay put: the base moves by minus the change of the axle-to-hand distance
        return -self.hand_reach(p)

    def touch_pitch(self, joints: dict[str, float]) -> float:
        """Pitch at which the hands of arms held at ``joints`` meet the floor."""
        from scipy.optimize import brentq

        model, ctx = self.model, self.model.scratch_context()
        plant = model.plant

        def low(p: float) -> float:
            _place(model, ctx, p, joints)
            c = plant.CalcPointsPositions(ctx, model.body("left_hand").body_frame(),
                                          [0.0, 0.0, -model.layout.hand_radius], plant.world_frame())
            return float(c[2, 0] - model.layout.hand_radius)

        return brentq(low, -0.6, self._hand.base_pitch)

    def _balancing_to_four_point_hand(self) -> Transition:
        bal = self.vector(self._balancing.joints)
        reach_q, reach_pitch = self.reach_pose()
        reach = self.vector(reach_q)
        p_touch = self.touch_pitch(reach_q)
        hand_p = self._hand.base_pitch
        phases = (
            self.move("reach down", "balance", bal, reach, posture_name="balancing"),
            # the balancer's set-point moves forward: the robot tips onto its hands
            self.move("lean onto the hands", "balance", reach,
                      self.vector({**reach_q, **head_level(self.model, p_touch)}),
                      lean=(p_touch - reach_pitch) + self.LANDING_LEAN),
            self.path("lean forward", "roll", p_touch, hand_p, self.hand_stance, self._hand_travel),
        )
        return Transition("balancing", "four_point_hand", phases, notes={"touch_pitch": p_touch})

    def _four_point_hand_to_balancing(self) -> Transition:
        p_up = self.handover_pitch()
        up = self.vector(self.hand_stance(p_up))
        # lift the hands by bending the elbows and swinging the arms up: swinging them back
        # first would drive the hands into the floor and push the robot over backwards
        up_q = self.hand_stance(p_up)
        lift = self.vector({**up_q, **{f"{s}_shoulder_roll": up_q["left_shoulder_roll"] + 0.15 for s in SIDES},
                            **{f"{s}_elbow": 0.8 for s in SIDES}})
        phases = (
            self.path("push up", "roll", self._hand.base_pitch, p_up,
                      self.hand_stance, self._hand_travel),
            self.move("hands off (balancer on)", "balance", up, lift),
            self.move("arms in", "balance", lift, self.vector(self._balancing.joints)),
        )
        return Transition("four_point_hand", "balancing", phases)

    def _four_point_hand_to_prone(self) -> Transition:
        p_end = math.pi / 2
        on_floor = self.vector(self.hand_stance(p_end))
        phases = (
            self.path("lower the body", "roll", self._hand.base_pitch, p_end,
                      self.hand_stance, self._hand_travel),
            self.move("arms forward", "roll", on_floor, self.vector(self._prone.joints)),
        )
        return Transition("four_point_hand", "prone", phases)

    def _prone_to_four_point_hand(self) -> Transition:
        p_start = math.pi / 2
        on_floor = self.vector(self.hand_stance(p_start))
        phases = (
            self.move("hands on the floor", "roll", self.vector(self._prone.joints), on_floor,
                      posture_name="prone"),
            self.path("push up (wheels drive in)", "roll", p_start, self._hand.base_pitch,
                      self.hand_stance, self._hand_travel),
        )
        return Transition("prone", "four_point_hand", phases)

    def _prone_to_four_point_elbow(self) -> Transition:
        p_start, p_end = math.pi / 2, self._elbow.base_pitch
        phases = (
            self.move("elbow wheels down", "roll", self.vector(self._prone.joints),
                      self.vector(self.elbow_stance(p_start, -self.PRESS)), posture_name="prone"),
            self.path("raise the body", "roll", p_start, p_end,
                      lambda p: self.elbow_stance(p, -self.PRESS)),
        )
        return Transition("prone", "four_point_elbow", phases, body_height=self.body_height)

    def _four_point_elbow_to_prone(self) -> Transition:
        p_start, p_end = self._elbow.base_pitch, math.pi / 2
        phases = (
            self.path("lower the body", "roll", p_start, p_end, lambda p: self.elbow_stance(p, -self.PRESS)),
            self.move("arms forward", "roll", self.vector(self.elbow_stance(p_end, -self.PRESS)),
                      self.vector(self._prone.joints)),
        )
        return Transition("four_point_elbow", "prone", phases, body_height=self.body_height)

    # -- sequences --------------------------------------------------------------------
    def elbow_stance_targets(self) -> np.ndarray:
        """Targets that hold the elbow stance (what the elbow transitions end on)."""
        return self.vector(self.elbow_stance(self._elbow.base_pitch, -self.PRESS))

    def scoot(self, distance: float, speed: float | None = None, label: str = "scoot") -> Transition:
        """Prone-scoot ``distance`` [m] straight in the elbow stance (default speed: the
        experiments' 0.625 m/s, Sec. 3.3.4) as a one-phase step."""
        from .scooting import EXPERIMENT_SCOOT_SPEED

        phase = drive_phase(self, self.elbow_stance_targets(), distance,
                            EXPERIMENT_SCOOT_SPEED if speed is None else speed, label=label)
        return Transition("four_point_elbow", "four_point_elbow", (phase,), body_height=self.body_height)


def rolled_distance(library: "TransitionLibrary", steps) -> float:
    """Base travel [m] of the roll phases of ``steps`` (the wheels' rolling targets at each
    phase's end: the base moves while the hands or elbow wheels stay put)."""
    r = library.model.layout.wheel_radius
    wheel = library.names.index("left_wheel")
    return float(sum(ph.trajectory.value(ph.trajectory.end_time())[wheel, 0] * r
                     for step in steps for ph in step.phases if ph.wheels == "roll"))


def drive_phase(library: TransitionLibrary, targets: np.ndarray, distance: float, speed: float,
                accel: float = 0.5, label: str = "scoot", posture_name: str = "four_point_elbow") -> Phase:
    """Drive ``distance`` [m] straight at ``speed`` [m/s] with trapezoidal speed (``accel``
    m/s^2), holding the arm targets: prone-scooting in the elbow stance (Sec. 3.3.2)."""
    if not (distance > 0 and speed > 0 and accel > 0):
        raise ValueError(f"drive_phase: distance = {distance}, speed = {speed}, accel = {accel} must be > 0")
    from ..systems.scooting import MAX_SCOOT_SPEED

    if speed > MAX_SCOOT_SPEED:
        raise ValueError(f"drive_phase: speed = {speed} m/s exceeds the {MAX_SCOOT_SPEED} m/s maximum (Sec. 3.3.2.3)")
    t_acc = speed / accel
    if distance < speed * t_acc:  # triangular profile
        t_acc = math.sqrt(distance / accel)
        speed = accel * t_acc
    t_cruise = (distance - speed * t_acc) / speed
    T = 2 * t_acc + t_cruise
    t = np.linspace(0.0, T, max(20, int(T / 0.05)))

    def x(tt):
        if tt < t_acc:
            return 0.5 * accel * tt * tt
        if tt < t_acc + t_cruise:
            return 0.5 * accel * t_acc**2 + speed * (tt - t_acc)
        return distance - 0.5 * accel * (T - tt) ** 2

    r = library.model.layout.wheel_radius
    wheels = [library.names.index(f"{s}_wheel") for s in SIDES]
    knots = np.repeat(np.asarray(targets, float)[:, None], len(t), axis=1)
    for k, tt in enumerate(t):
        knots[wheels, k] = x(tt) / r
    traj = PiecewisePolynomial.CubicShapePreserving(t, knots, zero_end_point_derivatives=True)
    return Phase(label, "roll", traj, posture_name, steer=0.0)


def _place(model: UbotModel, ctx, pitch: float, joints: dict[str, float]) -> None:
    from pydrake.math import RigidTransform, RotationMatrix

    model.plant.SetFreeBodyPose(ctx, model.base, RigidTransform(RotationMatrix.MakeYRotation(pitch),
                                                                [0, 0, model.layout.wheel_radius]))
    model.set_joint_positions(ctx, joints)
