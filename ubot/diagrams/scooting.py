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
from ..systems.scooting import STEERING_LIMITS, caster_trim, scoot_geometry, steer, wheel_speeds
from .station import MakeUbotStation, RobotConfig, StationConfig, pd_targets

__all__ = ["JacobianSteering", "ScootResult", "simulate_scoot"]


class JacobianSteering(LeafSystem):
    """Eq. 3.3 in a loop on the arm references, stabilised on the measured arms; output
    ``desired_state`` for every actuator: arms at the posture with shoulder pitch/yaw
    steered for ``phi_des``, wheels at the no-slip speeds for ``speed`` about the
    resulting centre of rotation.

    An elbow wheel ahead of its shoulder is a leading caster: with the references alone
    (open loop), its rolling swings the arm in until the shoulder saturates (measured:
    shoulder pitch at its -30 degree limit within 2 s at 0.625 m/s; driving backwards
    it stays within 0.5 degrees).  :func:`~ubot.systems.scooting.caster_trim` therefore
    trims the shoulder yaw from the measured arm angles to keep each wheel on its track.

    The :class:`~ubot.systems.supervisor.PostureSupervisor` steers a scoot step differently on
    purpose: it plays the step's precomputed steered references (so they join the phases
    before and after continuously) and applies the same :func:`caster_trim`; this system
    re-solves Eq. 3.3 online for a commanded steering angle.

    Optional input ``steering_command`` ``[phi_des, speed]``: when connected it replaces the
    constructor's ``phi_des`` and ``speed`` at every update (a path follower steering,
    :class:`~ubot.systems.scooting.ProneSteeringCommand`).
    """

    def __init__(self, model, base_posture, phi_des: float, speed: float, period: float = 0.05,
                 stabilise: bool = True):
        super().__init__()
        self._model, self._posture = model, base_posture
        self._phi, self._speed, self._stabilise = phi_des, speed, stabilise
        plant = model.plant
        self._ctx = plant.CreateDefaultContext()
        apply_posture(model, self._ctx, base_posture)
        self._names = [plant.get_joint_actuator(i).joint().name() for i in plant.GetJointActuatorIndices(model.instance)]
        self._steered = [f"{s}_shoulder_{j}" for s in ("left", "right") for j in ("pitch", "yaw")]
        self._where = {n: model.position_index(n) for n in self._steered}
        self._x0 = pd_targets(model, self._ctx)
        steer(model, self._ctx, phi_des, iterations=40)  # start from converged steering
        self._nominal = scoot_geometry(model, self._ctx).wheels
        self._measured = plant.CreateDefaultContext()
        apply_posture(model, self._measured, base_posture)
        self._state = self.DeclareVectorInputPort("state", plant.num_multibody_states(model.instance))
        self._command = self.DeclareVectorInputPort("steering_command", 2)
        x0 = self._update_targets(self._x0.copy(), phi_des, speed)
        self._yaw = [self._names.index(f"{s}_shoulder_yaw") for s in ("left", "right")]
        self._targets = self.DeclareDiscreteState(np.concatenate([x0, [0.0, 0.0]]))  # + yaw trims
        self.DeclarePeriodicDiscreteUpdateEvent(period, 0.0, self._update)
        self.DeclareVectorOutputPort("desired_state", len(self._x0), self._output,
                                     prerequisites_of_calc={self.xd_ticket()})

    def _update_targets(self, x: np.ndarray, phi: float, speed: float) -> np.ndarray:
        m, n = self._model, len(self._names)
        q, _ = steer(m, self._ctx, phi, iterations=1)  # one Eq. 3.3 step on the references
        for name, value in q.items():
            x[self._names.index(name)] = value
        geo = scoot_geometry(m, self._ctx)
        radius = math.inf if abs(phi) < 1e-9 else geo.wheelbase / math.tan(phi)
        wl, wr = wheel_speeds(speed, radius, m.layout.wheel_track_half, m.layout.wheel_radius)
        x[n + self._names.index("left_wheel")] = wl
        x[n + self._names.index("right_wheel")] = wr
        return x

    def _update(self, context, discrete_state) -> None:
        mem = context.get_discrete_state(self._targets).get_value().copy()
        x, trims = mem[:-2], mem[-2:]
        phi, speed = self._phi, self._speed
        if self._command.HasValue(context):
            phi, speed = (float(v) for v in self._command.Eval(context))
        x = self._update_targets(x, phi, speed)
        if self._stabilise:
            q = self._state.Eval(context)
            self._model.set_joint_positions(self._measured, {n: q[i] for n, i in self._where.items()})
            nominal = self._nominal if not self._command.HasValue(context) else scoot_geometry(self._model, self._ctx).wheels
            d = caster_trim(self._model, self._measured, nominal, phi)
            lo, hi = STEERING_LIMITS["shoulder_yaw"]
            for k, side in enumerate(("left", "right")):
                base = x[self._yaw[k]]
                trims[k] = float(np.clip(base + trims[k] + d[side], lo, hi) - base)
                x[self._yaw[k]] = base + trims[k]
        discrete_state.get_mutable_vector(self._targets).SetFromVector(np.concatenate([x, trims]))

    def _output(self, context, output: BasicVector) -> None:
        output.SetFromVector(context.get_discrete_state(self._targets).get_value()[:-2])


@dataclass
class ScootResult:
    t: np.ndarray
    xy: np.ndarray  # (T, 2) axle midpoint
    yaw: np.ndarray  # (T,)
    elbow_slip: float  # mean |lateral speed| of the elbow wheels [m/s]
    distance: float
    commanded_radius: float
    #: largest change of either shoulder pitch (theta_2) from its start [deg]: an arm
    #: swung in by its leading elbow wheel shows here
    arm_drift_deg: float = 0.0
    #: bodies other than the four wheels touching the floor at the end, with their normal
    #: force [N] (e.g. a steered forearm, or the base at the lowest heights)
    floor_contacts: dict = None

    @property
    def heading_change_deg(self) -> float:
        return float(np.degrees(self.yaw[-1] - self.yaw[0]))

    def fitted_radius(self) -> float:
        A = np.c_[2 * self.xy, np.ones(len(self.xy))]
        c = np.linalg.lstsq(A, (self.xy**2).sum(axis=1), rcond=None)[0]
        return float(math.sqrt(c[2] + c[0] ** 2 + c[1] ** 2))


def simulate_scoot(variant: str = "ubot6", body_height: float = 0.30, speed: float = 0.625,
                   radius: float = math.inf, duration: float = 4.0, stabilise: bool = True) -> ScootResult:
    """Scoot at ``speed`` on a turn of ``radius`` (inf: straight; positive: left);
    ``stabilise=False`` drops the caster trim (the open-loop references)."""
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
    steering = builder.AddNamedSystem("steering", JacobianSteering(model, p, phi, speed, stabilise=stabilise))
    builder.Connect(steering.GetOutputPort("desired_state"), station.diagram.GetInputPort(f"{variant}.desired_state"))
    builder.Connect(station.diagram.GetOutputPort(f"{variant}.state"), steering.GetInputPort("state"))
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
    floor = _floor_contacts(plant, plant.GetMyContextFromRoot(context), model)
    data = log.FindLog(context).data()
    ctx = plant.CreateDefaultContext()
    xy, yaw, slip, theta2 = [], [], [], []
    for k in range(data.shape[1]):
        plant.SetPositionsAndVelocities(ctx, model.instance, data[:, k])
        theta2.append([model.joint(f"{s}_shoulder_pitch").get_angle(ctx) for s in ("left", "right")])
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
    theta2 = np.array(theta2)
    return ScootResult(log.FindLog(context).sample_times(), xy, np.unwrap(np.array(yaw)), float(np.mean(slip)),
                       float(np.sum(np.linalg.norm(np.diff(xy, axis=0), axis=1))), radius,
                       float(np.degrees(np.max(np.abs(theta2 - theta2[0])))), floor)


WHEELS = ("left_wheel_link", "right_wheel_link", "left_elbow_wheel_link", "right_elbow_wheel_link")


def _floor_contacts(plant, plant_context, model) -> dict:
    """{body name: normal force [N]} of the robot's bodies other than its wheels that
    touch the world (the floor) in ``plant_context``."""
    world = plant.world_body().index()
    mine = set(plant.GetBodyIndices(model.instance))
    out: dict = {}
    results = plant.get_contact_results_output_port().Eval(plant_context)
    for i in range(results.num_point_pair_contacts()):
        info = results.point_pair_contact_info(i)
        a, b = info.bodyA_index(), info.bodyB_index()
        if world not in (a, b):
            continue
        body = b if a == world else a
        name = plant.get_body(body).name()
        if body in mine and name not in WHEELS:
            out[name] = out.get(name, 0.0) + float(np.linalg.norm(info.contact_force()))
    return out
