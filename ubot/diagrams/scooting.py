"""Prone-scooting in the full contact simulation (Sec. 3.3.2).

The robot sits in the 4-point elbow stance at body height H (Eq. 3.1).  A
:class:`JacobianSteering` ``LeafSystem`` applies Eq. 3.3 at 20 Hz to the measured arm
angles for the commanded steering angle and outputs the implicit-PD targets of the arms;
the base wheels are velocity-controlled (implicit PD with kp = 0) at the no-slip speeds
of their radii (Sec. 3.3.2.3).  :func:`simulate_scoot` runs it and measures the driven
path: heading change, fitted turn radius and the elbow wheels' lateral slip.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from pydrake.math import RollPitchYaw
from pydrake.systems.analysis import Simulator
from pydrake.systems.framework import BasicVector, DiagramBuilder, LeafSystem
from pydrake.systems.primitives import LogVectorOutput

from ..plant.postures import apply_posture, posture
from ..systems.scooting import scoot_geometry, steer, wheel_speeds
from .station import MakeUbotStation, RobotConfig, StationConfig, pd_targets

__all__ = ["JacobianSteering", "ScootResult", "simulate_scoot"]


class JacobianSteering(LeafSystem):
    """Eq. 3.3 in a loop on the arm references; output ``desired_state`` for
    every actuator: arms at the posture with shoulder pitch/yaw steered for ``phi_des``,
    wheels at the no-slip speeds for ``speed`` about the resulting centre of rotation."""

    def __init__(self, model, base_posture, phi_des: float, speed: float, period: float = 0.05):
        super().__init__()
        self._model, self._posture = model, base_posture
        self._phi, self._speed = phi_des, speed
        plant = model.plant
        self._ctx = plant.CreateDefaultContext()
        apply_posture(model, self._ctx, base_posture)
        self._names = [plant.get_joint_actuator(i).joint().name() for i in plant.GetJointActuatorIndices(model.instance)]
        self._x0 = pd_targets(model, self._ctx)
        steer(model, self._ctx, phi_des, iterations=40)  # start from converged steering
        self._targets = self.DeclareDiscreteState(self._update_targets(self._x0.copy()))
        self.DeclarePeriodicDiscreteUpdateEvent(period, 0.0, self._update)
        self.DeclareVectorOutputPort("desired_state", len(self._x0), self._output,
                                     prerequisites_of_calc={self.xd_ticket()})

    def _update_targets(self, x: np.ndarray) -> np.ndarray:
        m, n = self._model, len(self._names)
        q, _ = steer(m, self._ctx, self._phi, iterations=1)  # one Eq. 3.3 step from the measured angles
        for name, value in q.items():
            x[self._names.index(name)] = value
        geo = scoot_geometry(m, self._ctx)
        radius = math.inf if abs(self._phi) < 1e-9 else geo.wheelbase / math.tan(self._phi)
        wl, wr = wheel_speeds(self._speed, radius, m.layout.wheel_track_half, m.layout.wheel_radius)
        x[n + self._names.index("left_wheel")] = wl
        x[n + self._names.index("right_wheel")] = wr
        return x

    def _update(self, context, discrete_state) -> None:
        # Eq. 3.3 updates the arm *references* (Sec. 3.3.2.2) on the kinematic model in the
        # stance's nominal body pose; the implicit PD tracks them
        x = context.get_discrete_state(self._targets).get_value().copy()
        discrete_state.get_mutable_vector(self._targets).SetFromVector(self._update_targets(x))

    def _output(self, context, output: BasicVector) -> None:
        output.SetFromVector(context.get_discrete_state(self._targets).get_value())


@dataclass
class ScootResult:
    t: np.ndarray
    xy: np.ndarray  # (T, 2) axle midpoint
    yaw: np.ndarray  # (T,)
    elbow_slip: float  # mean |lateral speed| of the elbow wheels [m/s]
    distance: float
    commanded_radius: float

    @property
    def heading_change_deg(self) -> float:
        return float(np.degrees(self.yaw[-1] - self.yaw[0]))

    def fitted_radius(self) -> float:
        A = np.c_[2 * self.xy, np.ones(len(self.xy))]
        c = np.linalg.lstsq(A, (self.xy**2).sum(axis=1), rcond=None)[0]
        return float(math.sqrt(c[2] + c[0] ** 2 + c[1] ** 2))


def simulate_scoot(variant: str = "ubot6", body_height: float = 0.30, speed: float = 0.625,
                   radius: float = math.inf, duration: float = 4.0) -> ScootResult:
    """Scoot at ``speed`` on a turn of ``radius`` (inf: straight; positive: left)."""
    station = MakeUbotStation(StationConfig(robots=[RobotConfig(variant, wheel_velocity_gain=2.0)], sensors=False))
    model = station.models[variant]
    plant = station.plant
    p = posture(model, "four_point_elbow", body_height=body_height)
    scratch = plant.CreateDefaultContext()
    apply_posture(model, scratch, p)
    L = scoot_geometry(model, scratch).wheelbase
    phi = 0.0 if math.isinf(radius) else math.atan(L / radius)
    builder = DiagramBuilder()
    builder.AddNamedSystem("station", station.diagram)
    steering = builder.AddNamedSystem("steering", JacobianSteering(model, p, phi, speed))
    builder.Connect(steering.GetOutputPort("desired_state"), station.diagram.GetInputPort(f"{variant}.desired_state"))
    log = LogVectorOutput(station.diagram.GetOutputPort(f"{variant}.state"), builder, 0.05)
    diagram = builder.Build()
    context = diagram.CreateDefaultContext()
    pc = plant.GetMyMutableContextFromRoot(context)
    apply_posture(model, pc, p)
    # start with the arms already steered (steering a loaded elbow wheel in place scrubs it)
    targets = steering.GetOutputPort("desired_state").Eval(steering.GetMyContextFromRoot(context))
    names = [plant.get_joint_actuator(i).joint().name() for i in plant.GetJointActuatorIndices(model.instance)]
    model.set_joint_positions(pc, {n: targets[names.index(n)] for n in names if "shoulder_pitch" in n or "shoulder_yaw" in n})
    station.diagram.GetInputPort(f"{variant}.actuation").FixValue(
        station.diagram.GetMyMutableContextFromRoot(context), np.zeros(plant.num_actuated_dofs(model.instance)))
    Simulator(diagram, context).AdvanceTo(duration)
    data = log.FindLog(context).data()
    ctx = plant.CreateDefaultContext()
    xy, yaw, slip = [], [], []
    for k in range(data.shape[1]):
        plant.SetPositionsAndVelocities(ctx, model.instance, data[:, k])
        X = plant.EvalBodyPoseInWorld(ctx, model.base)
        xy.append(X.translation()[:2])
        yaw.append(RollPitchYaw(X.rotation()).yaw_angle())
        for side in ("left", "right"):
            body = model.body(f"{side}_elbow_wheel_link")
            V = plant.EvalBodySpatialVelocityInWorld(ctx, body).translational()
            axle = plant.EvalBodyPoseInWorld(ctx, body).rotation().matrix()[:, 1]
            a = axle[:2] / max(np.linalg.norm(axle[:2]), 1e-9)
            slip.append(abs(float(V[:2] @ a)))  # velocity along the axle is sideways slip
    xy = np.array(xy)
    return ScootResult(log.FindLog(context).sample_times(), xy, np.unwrap(np.array(yaw)), float(np.mean(slip)),
                       float(np.sum(np.linalg.norm(np.diff(xy, axis=0), axis=1))), radius)
