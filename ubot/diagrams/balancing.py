"""The balancing scenario (Sec. 3.2.4, 3.3.1, 3.4) as one Drake ``Diagram``.

``MakeBalancingDiagram(scenario, meshcat=None)`` wires

    station (plant + sensors) -> BalanceEstimator -> controller (LQR or MPC) -> wheels
                     joint encoders -> ComCompensator -^
    command schedule (v, omega) -^        arm trajectory -> implicit-PD targets
    pushes (ExternallyAppliedSpatialForce at the COM height) -> plant

and logs the planar state, the wheel torques, the set-point and the robot state.
``simulate_balance`` runs it and returns a :class:`BalanceResult` with the summary
figures the tests and ``ubot bench balance`` use.
"""

from __future__ import annotations

import math
import time
import warnings
from dataclasses import dataclass, field

import numpy as np
from pydrake.common.value import AbstractValue
from pydrake.math import RigidTransform, RotationMatrix
from pydrake.multibody.math import SpatialForce
from pydrake.multibody.plant import ExternallyAppliedSpatialForce
from pydrake.systems.analysis import Simulator
from pydrake.systems.framework import DiagramBuilder, EventStatus, LeafSystem
from pydrake.systems.primitives import LogVectorOutput, MatrixGain, TrajectorySource
from pydrake.trajectories import PiecewisePolynomial

from ..plant.postures import apply_posture, posture
from ..systems.balancer import OMEGA_MAX, V_MAX, BalanceWeights, LqrBalancer
from ..systems.com_compensator import ComCompensator
from ..systems.estimation import BalanceEstimator
from .station import MakeUbotStation, RobotConfig, StationConfig, pd_targets

__all__ = ["command_rows", "BalanceScenario", "BalancingDiagram", "BalanceResult", "MakeBalancingDiagram", "AddBalanceSensing",
           "ConnectWheelTorques",
           "simulate_balance", "PushSource", "FALL_PITCH"]

#: A pitch error beyond this [rad] from the set-point counts as a fall.
FALL_PITCH = 0.7


def command_rows(speeds=(), turns=()) -> list[tuple[float, float, float]]:
    """Merge two piecewise-constant signals into :attr:`BalanceScenario.commands` rows:
    ``speeds`` (t, v [m/s]) and ``turns`` (t, omega [rad/s]), each held from its t until its
    own next change (0 before the first), in any order; a later entry at the same t wins.
    Rows ``(t, v, omega)`` at every time either changes, from t = 0."""
    def value_at(events, t):
        held = 0.0
        for te, x in sorted(events, key=lambda e: e[0]):  # stable: same-t entries keep their order
            if te <= t:
                held = x
        return held

    times = sorted({0.0} | {float(t) for t, _ in speeds} | {float(t) for t, _ in turns})
    return [(t, value_at(speeds, t), value_at(turns, t)) for t in times]


@dataclass
class BalanceScenario:
    """One balancing experiment.

    ``commands``: (t, v [m/s], omega [rad/s]) held from t on.  ``pushes``: (t, force [N]
    forward, duration [s]) applied at the COM height.  ``arm_motion``: (t, shoulder roll
    [rad]) knots for both arms (cubic moves, at rest at every knot).
    """

    variant: str = "ubot6"
    controller: str = "lqr"  # "lqr" or "mpc"
    duration: float = 3.0
    commands: list = field(default_factory=lambda: [(0.0, 0.0, 0.0)])
    pushes: list = field(default_factory=list)
    arm_motion: list | None = None
    initial_tilt_deg: float = 0.0
    compensator: bool = True
    weights: BalanceWeights = field(default_factory=BalanceWeights)
    mpc_period: float = 0.01
    mpc_horizon: int = 50
    mpc_pitch_bound: float = 0.2  # [rad] soft bound on |pitch - set-point|
    log_period: float = 0.005

    def validate(self) -> None:
        if self.controller not in ("lqr", "mpc"):
            raise ValueError(f"BalanceScenario.controller = {self.controller!r}: choose 'lqr' or 'mpc'")
        if not (math.isfinite(self.duration) and self.duration > 0):
            raise ValueError(f"BalanceScenario.duration = {self.duration!r} must be > 0 s")
        times = [c[0] for c in self.commands]
        if not self.commands or times != sorted(times) or times[0] != 0.0:
            raise ValueError(f"BalanceScenario.commands = {self.commands!r}: (t, v, omega) rows with "
                             "increasing t starting at 0")
        for t, f, d in self.pushes:
            if not (math.isfinite(d) and d > 0 and math.isfinite(f) and math.isfinite(t) and t >= 0):
                raise ValueError(f"BalanceScenario.pushes: push ({t}, {f}, {d}) needs a finite time >= 0, "
                                 "a finite force and a finite duration > 0")
        for row in self.commands:
            if not all(math.isfinite(x) for x in row):
                raise ValueError(f"BalanceScenario.commands: row {row!r} must be finite")
            if row[0] >= self.duration and row[0] > 0:
                raise ValueError(f"BalanceScenario.commands: the command at t = {row[0]:g} s starts after the "
                                 f"run ends ({self.duration:g} s); it would never be applied")
        for t, f, d in self.pushes:
            if t >= self.duration:
                raise ValueError(f"BalanceScenario.pushes: the push at t = {t:g} s starts after the run ends "
                                 f"({self.duration:g} s); it would never be applied")
        if not math.isfinite(self.initial_tilt_deg) or abs(self.initial_tilt_deg) >= 90:
            raise ValueError(f"BalanceScenario.initial_tilt_deg = {self.initial_tilt_deg!r} must be finite "
                             "and within (-90, 90)")

    def saturated_commands(self) -> list[str]:
        """One line per command beyond the balancer's clamp (Sec. 3.3.1's 1.2 m/s, 4.1 rad/s)."""
        out = []
        for t, v, w in self.commands:
            if abs(v) > V_MAX:
                out.append(f"speed command {v:g} m/s at t = {t:g} s exceeds {V_MAX} m/s (Sec. 3.3.1); "
                           f"the balancer clamps it to {math.copysign(V_MAX, v):g} m/s")
            if abs(w) > OMEGA_MAX:
                out.append(f"turn command {w:g} rad/s at t = {t:g} s exceeds {OMEGA_MAX} rad/s (Sec. 3.3.1); "
                           f"the balancer clamps it to {math.copysign(OMEGA_MAX, w):g} rad/s")
        return out


class PushSource(LeafSystem):
    """Pushes as ``ExternallyAppliedSpatialForce``s on the base at a point of it (world +x).

    The discrete plant samples this force once per step of ``time_step`` and holds it
    for the step, so the output at ``t`` is each push's *mean* force over ``[t, t +
    time_step)``: a push shorter than a step, or off the step grid, is applied as the
    same impulse ``force * duration`` spread over the step(s) it overlaps (a 0.1 ms push
    of 600 N becomes 60 N for 1 ms), never stretched to a whole step nor dropped.
    ``time_step = 0`` gives the pointwise force (continuous plants)."""

    def __init__(self, body_index, point_in_body, pushes, time_step: float = 0.0):
        super().__init__()
        self._body, self._point, self._pushes = body_index, np.asarray(point_in_body, float), list(pushes)
        self._dt = float(time_step)
        self.DeclareAbstractOutputPort("forces", lambda: AbstractValue.Make([ExternallyAppliedSpatialForce()]),
                                       self._calc)

    def _calc(self, context, output) -> None:
        t = context.get_time()
        if self._dt > 0:
            force = sum(f * max(0.0, min(t + self._dt, t0 + d) - max(t, t0)) for t0, f, d in self._pushes) / self._dt
        else:
            force = sum(f for t0, f, d in self._pushes if t0 <= t < t0 + d)
        applied = ExternallyAppliedSpatialForce()
        applied.body_index = self._body
        applied.p_BoBq_B = self._point
        applied.F_Bq_W = SpatialForce(tau=np.zeros(3), f=[float(force), 0.0, 0.0])
        output.set_value([applied])


@dataclass
class BalancingDiagram:
    diagram: object
    station: object
    controller: object
    compensator: ComCompensator
    loggers: dict
    initial_joints: dict
    model: object


def _arm_targets(model, plant_context, arm_motion, duration):
    """Desired state [q; v] of every actuator over time: hold, plus the arm knots."""
    q0 = pd_targets(model, plant_context)[: len(model.actuated_joints)]
    names = [model.plant.get_joint_actuator(i).joint().name()
             for i in model.plant.GetJointActuatorIndices(model.instance)]
    if not arm_motion:
        return PiecewisePolynomial(np.column_stack([q0]))
    times = [0.0] + [t for t, _ in arm_motion]
    if times != sorted(times) or len(set(times)) != len(times):
        raise ValueError(f"arm_motion = {arm_motion!r}: knot times must increase after 0")
    knots = []
    for k, t in enumerate(times):
        q = q0.copy()
        if k > 0:
            for side in ("left", "right"):
                q[names.index(f"{side}_shoulder_roll")] = arm_motion[k - 1][1]
        knots.append(q)
    if times[-1] < duration:
        times.append(duration)
        knots.append(knots[-1])
    # Hermite cubics with zero velocity at every knot: each move starts and ends at rest
    # and never overshoots its knots (a C2 spline through hold knots would ring).
    knots = np.column_stack(knots)
    return PiecewisePolynomial.CubicHermite(times, knots, np.zeros_like(knots))


def AddBalanceSensing(builder, station, name: str, initial_context, compensator: bool = True):
    """Add the balancer's sensing to ``builder`` for robot ``name`` of ``station``: the
    :class:`BalanceEstimator` on its IMU and wheel encoders and the :class:`ComCompensator`
    on its joint encoders, started from the joint angles in ``initial_context`` (a plant
    context).  Returns ``(estimator, compensator, initial_joints)``."""
    sd, model = station.diagram, station.models[name]
    lay = model.layout
    names = station.sensors[name].joint_names
    initial_joints = {n: model.joint_output_angle(initial_context, n) for n in names}
    estimator = builder.AddNamedSystem("estimator", BalanceEstimator(lay.wheel_radius, lay.wheel_track_half))
    for port in ("imu_orientation", "imu_angular_velocity", "wheel_encoders"):
        builder.Connect(sd.GetOutputPort(f"{name}.{port}"), estimator.GetInputPort(port))
    comp = builder.AddNamedSystem("compensator", ComCompensator(model, names, initial_joints, enabled=compensator))
    builder.Connect(sd.GetOutputPort(f"{name}.joint_encoders"), comp.GetInputPort("joint_encoders"))
    return estimator, comp, initial_joints


def actuators_of(plant, model) -> list[str]:
    """The joint names of ``model``'s actuators, in the order of its actuation vectors."""
    return [plant.get_joint_actuator(i).joint().name() for i in plant.GetJointActuatorIndices(model.instance)]


def ConnectWheelTorques(builder, station, name: str, wheel_torque_port) -> None:
    """Route a ``[tau_left, tau_right]`` output into robot ``name``'s actuation input (the
    other actuators' feed-forward stays zero)."""
    plant, model = station.plant, station.models[name]
    actuators = actuators_of(plant, model)
    S = np.zeros((len(actuators), 2))
    S[actuators.index("left_wheel"), 0] = 1.0
    S[actuators.index("right_wheel"), 1] = 1.0
    to_actuation = builder.AddNamedSystem("wheel_to_actuation", MatrixGain(S))
    builder.Connect(wheel_torque_port, to_actuation.get_input_port())
    builder.Connect(to_actuation.get_output_port(), station.diagram.GetInputPort(f"{name}.actuation"))


def MakeBalancingDiagram(scenario: BalanceScenario, meshcat=None) -> BalancingDiagram:
    """Build the balancing diagram for ``scenario`` (see the module docstring).

    Returns a :class:`BalancingDiagram` whose ``diagram`` exports ``ubot.planar_state``,
    ``ubot.wheel_torque`` and ``ubot.pitch_setpoint``.
    """
    scenario.validate()
    builder = DiagramBuilder()
    station = MakeUbotStation(StationConfig(robots=[RobotConfig(scenario.variant, name="ubot")]), meshcat)
    builder.AddNamedSystem("station", station.diagram)
    sd = station.diagram
    model = station.models["ubot"]
    plant = station.plant

    # Initial configuration: the balancing posture (needed for targets and set-points).
    scratch = plant.CreateDefaultContext()
    apply_posture(model, scratch, posture(model, "balancing"))
    estimator, compensator, initial_joints = AddBalanceSensing(builder, station, "ubot", scratch,
                                                               compensator=scenario.compensator)

    tau_max = model.spec.joint("left_wheel").continuous_torque
    if scenario.controller == "lqr":
        controller = LqrBalancer(tau_max, scenario.weights)
    else:
        from ..systems.balance_mpc import MpcBalancer

        controller = MpcBalancer(tau_max, scenario.weights, period=scenario.mpc_period,
                                 horizon=scenario.mpc_horizon, pitch_bound=scenario.mpc_pitch_bound)
    builder.AddNamedSystem("controller", controller)
    builder.Connect(estimator.GetOutputPort("planar_state"), controller.GetInputPort("planar_state"))
    builder.Connect(compensator.GetOutputPort("planar_params"), controller.GetInputPort("planar_params"))
    builder.Connect(compensator.GetOutputPort("pitch_setpoint"), controller.GetInputPort("pitch_setpoint"))

    times = [c[0] for c in scenario.commands]
    values = np.array([[c[1], c[2]] for c in scenario.commands]).T
    if len(times) == 1:
        times, values = [0.0, max(scenario.duration, 1e-3)], np.column_stack([values[:, 0], values[:, 0]])
    else:
        times, values = times + [max(scenario.duration, times[-1] + 1e-3)], np.column_stack([values, values[:, -1]])
    command = builder.AddNamedSystem("command", TrajectorySource(PiecewisePolynomial.ZeroOrderHold(times, values)))
    builder.Connect(command.get_output_port(), controller.GetInputPort("command"))

    ConnectWheelTorques(builder, station, "ubot", controller.GetOutputPort("wheel_torque"))

    targets = builder.AddNamedSystem("arm_targets", TrajectorySource(
        _arm_targets(model, scratch, scenario.arm_motion, scenario.duration), output_derivative_order=1))
    builder.Connect(targets.get_output_port(), sd.GetInputPort("ubot.desired_state"))

    if scenario.pushes:
        com = plant.CalcCenterOfMassPositionInWorld(scratch, [model.instance])
        X_WB = plant.EvalBodyPoseInWorld(scratch, model.base)
        point_B = X_WB.inverse() @ np.array([0.0, 0.0, com[2]])  # on the body axis, at COM height
        push = builder.AddNamedSystem("pushes", PushSource(model.base.index(), point_B, scenario.pushes,
                                                           plant.time_step()))
        builder.Connect(push.get_output_port(), sd.GetInputPort("applied_spatial_force"))

    builder.ExportOutput(estimator.GetOutputPort("planar_state"), "ubot.planar_state")
    builder.ExportOutput(controller.GetOutputPort("wheel_torque"), "ubot.wheel_torque")
    builder.ExportOutput(compensator.GetOutputPort("pitch_setpoint"), "ubot.pitch_setpoint")
    dt = scenario.log_period
    loggers = {
        "planar_state": LogVectorOutput(estimator.GetOutputPort("planar_state"), builder, dt),
        "wheel_torque": LogVectorOutput(controller.GetOutputPort("wheel_torque"), builder, dt),
        "unclipped_torque": LogVectorOutput(controller.GetOutputPort("unclipped_torque"), builder, dt),
        "net_actuation": LogVectorOutput(sd.GetOutputPort("ubot.net_actuation"), builder, dt),
        "pitch_setpoint": LogVectorOutput(compensator.GetOutputPort("pitch_setpoint"), builder, dt),
        "state": LogVectorOutput(sd.GetOutputPort("ubot.state"), builder, dt),
    }
    diagram = builder.Build()
    diagram.set_name(f"balancing_{scenario.variant}_{scenario.controller}")
    return BalancingDiagram(diagram, station, controller, compensator, loggers, initial_joints, model)


@dataclass
class BalanceResult:
    scenario: BalanceScenario
    t: np.ndarray
    planar_state: np.ndarray  # 6 x T
    wheel_torque: np.ndarray  # 2 x T, the controller's saturated output
    unclipped_torque: np.ndarray  # 2 x T, the control law's command before saturation
    wheel_actuation: np.ndarray  # 2 x T, the torques the plant applied at the wheels (its net actuation)
    largest_unclipped_torque: float  # max |command| over every controller update, not only the logged ones
    pitch_setpoint: np.ndarray  # T
    base_xy: np.ndarray  # 2 x T, world
    robot_state: np.ndarray  # the robot's [q; v] (instance order) x T
    wall_time: float
    fell: bool
    controller_stats: dict

    @property
    def real_time_factor(self) -> float:
        return self.scenario.duration / self.wall_time

    @property
    def pitch_error(self) -> np.ndarray:
        return self.planar_state[1] - self.pitch_setpoint

    @property
    def drift(self) -> float:
        """Largest horizontal distance of the base from where it started [m]."""
        return float(np.max(np.linalg.norm(self.base_xy - self.base_xy[:, :1], axis=0)))

    def settle_time(self, tol_deg: float = 0.5) -> float:
        """First time after which |pitch error| stays below ``tol_deg`` (inf if never)."""
        bad = np.nonzero(np.abs(self.pitch_error) > math.radians(tol_deg))[0]
        if len(bad) == 0:
            return 0.0
        if bad[-1] == len(self.t) - 1:
            return math.inf
        return float(self.t[bad[-1] + 1])

    def mean_speed(self, t0: float, t1: float) -> float:
        m = (self.t >= t0) & (self.t <= t1)
        return float(np.mean(self.planar_state[3, m]))

    def mean_yaw_rate(self, t0: float, t1: float) -> float:
        m = (self.t >= t0) & (self.t <= t1)
        return float(np.mean(self.planar_state[5, m]))

    def summary(self) -> dict:
        return {"fell": self.fell, "max_abs_pitch_error_deg": float(np.degrees(np.max(np.abs(self.pitch_error)))),
                "drift_m": self.drift, "settle_time_s": self.settle_time(),
                "max_abs_torque_Nm": float(np.max(np.abs(self.wheel_actuation))),
                "largest_unclipped_torque_Nm": self.largest_unclipped_torque,
                "real_time_factor": self.real_time_factor}


def simulate_balance(scenario: BalanceScenario, meshcat=None, record: bool = False) -> BalanceResult:
    """Build, initialise (balancing posture, optional tilt) and simulate ``scenario``.
    A command beyond the balancer's clamp is reported with a ``UserWarning``."""
    for message in scenario.saturated_commands():
        warnings.warn(message, UserWarning, stacklevel=2)
    bd = MakeBalancingDiagram(scenario, meshcat)
    model, plant = bd.model, bd.station.plant
    context = bd.diagram.CreateDefaultContext()
    plant_context = plant.GetMyMutableContextFromRoot(context)
    p = posture(model, "balancing")
    apply_posture(model, plant_context, p)
    if scenario.initial_tilt_deg:
        tilt = math.radians(scenario.initial_tilt_deg)
        plant.SetFreeBodyPose(plant_context, model.base,
                              RigidTransform(RotationMatrix.MakeYRotation(p.base_pitch + tilt), [0, 0, p.base_height]))
    simulator = Simulator(bd.diagram, context)
    vis = bd.station.visualizer
    if record and vis is not None:
        vis.StartRecording(set_transforms_while_recording=False)
    state_port, setpoint_port = bd.diagram.GetOutputPort("ubot.planar_state"), bd.diagram.GetOutputPort("ubot.pitch_setpoint")

    def fall_monitor(root):  # checked after every step: a fall ends the run where it happens
        if abs(state_port.Eval(root)[1] - setpoint_port.Eval(root)[0]) > FALL_PITCH:
            return EventStatus.ReachedTermination(bd.diagram, "robot fell")
        return EventStatus.DidNothing()

    simulator.set_monitor(fall_monitor)
    simulator.Initialize()
    start = time.perf_counter()
    result = simulator.AdvanceTo(scenario.duration)
    fell = result.reason() == result.ReturnReason.kReachedTerminationCondition
    wall = time.perf_counter() - start
    if record and vis is not None:
        vis.StopRecording()
        vis.PublishRecording()
    logs = {k: lg.FindLog(context) for k, lg in bd.loggers.items()}
    ts = logs["planar_state"].sample_times()
    states = logs["state"].data()
    scratch = plant.CreateDefaultContext()
    xy = np.zeros((2, states.shape[1]))
    for k in range(states.shape[1]):
        plant.SetPositionsAndVelocities(scratch, model.instance, states[:, k])
        xy[:, k] = plant.EvalBodyPoseInWorld(scratch, model.base).translation()[:2]
    n = min(len(ts), states.shape[1], *(lg.data().shape[1] for lg in logs.values()))
    stats = getattr(bd.controller, "stats", lambda: {})()
    wheels = [actuators_of(plant, model).index(j) for j in ("left_wheel", "right_wheel")]
    largest = float(bd.controller.GetOutputPort("largest_unclipped_torque").Eval(
        bd.controller.GetMyContextFromRoot(context))[0])
    return BalanceResult(scenario, ts[:n], logs["planar_state"].data()[:, :n], logs["wheel_torque"].data()[:, :n],
                         logs["unclipped_torque"].data()[:, :n], logs["net_actuation"].data()[wheels, :n], largest,
                         logs["pitch_setpoint"].data()[0, :n], xy[:, :n], states[:, :n], wall, fell, stats)
