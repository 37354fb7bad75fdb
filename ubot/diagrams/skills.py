"""ARcube skills in the contact simulation (Sec. 5.2.1): uBot-6 balancing beside ARcube free bodies.

``MakeSkillScene(config)`` wires

    station (uBot-6, ARcubes, head camera) -> BalanceEstimator -> LqrBalancer -> wheels
                            joint encoders -> ComCompensator -^
                                 OrbitSkill (request in, [v, omega] out) -^
    arm / head hold targets -> implicit PD;     ArcubePerception (camera, 2 Hz)

and ``run_orbit`` executes one ORBIT from rest and reports what the physics gave: the skill's
duration (from the controllers' convergence), the robot's pose from the plant, the cube's
aspect node before and after from the ground-truth poses (:func:`ubot.belief.arcube.node_of_view`)
and from the camera (the perception system's last frame), and whether the robot fell (the
simulator's monitor ends the run when the pitch error exceeds
:data:`~ubot.diagrams.balancing.FALL_PITCH`).

Contact: the station's SAP at 1 ms with point contact; the cube is a box plus corner spheres
(friction 0.6, :func:`ubot.perception.arcube_body.AddArcube`).
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass, field

import numpy as np
from pydrake.systems.analysis import Simulator
from pydrake.systems.framework import DiagramBuilder, EventStatus
from pydrake.systems.primitives import ConstantVectorSource

from ..belief.arcube import ARCube, node_of_view, view_rotation
from ..perception.hough import AspectLibrary
from ..perception.system import ArcubePerception
from ..plant.generate import HEAD_SLIDE_PER_RAD
from ..plant.postures import apply_posture, posture
from ..systems.balancer import LqrBalancer
from ..systems.orbit import OrbitRequest, OrbitSkill
from .balancing import FALL_PITCH, AddBalanceSensing, ConnectWheelTorques
from .perception_scene import HOLD_TILT
from .station import CubeConfig, MakeUbotStation, RobotConfig, StationConfig, pd_targets

__all__ = ["SkillSceneConfig", "SkillScene", "MakeSkillScene", "SkillOutcome", "run_orbit", "skill_posture"]


@dataclass
class SkillSceneConfig:
    cube: ARCube
    distance: float = 1.2  # m, robot axle to cube centre, the cube straight ahead (the head camera sees it from ~1.0 m)
    cube_yaw: float = 0.0  # rad, world
    cube_bearing: float = 0.0  # rad, direction of the cube from the robot (0: straight ahead)
    friction: float = 1.0  # floor
    perception_period: float = 0.5  # s
    library_cubes: list | None = None  # the model set the camera pipeline matches against (default: the cube)
    camera: bool = True

    def validate(self) -> None:
        if not (math.isfinite(self.distance) and 0.45 <= self.distance <= 2.0):
            raise ValueError(f"SkillSceneConfig.distance = {self.distance} m must be in [0.45, 2]")
        if not (math.isfinite(self.cube_yaw) and math.isfinite(self.cube_bearing)):
            raise ValueError(f"SkillSceneConfig.cube_yaw = {self.cube_yaw}, cube_bearing = {self.cube_bearing}: "
                             "must be finite")
        if not (math.isfinite(self.friction) and 0.1 <= self.friction <= 2.0):
            raise ValueError(f"SkillSceneConfig.friction = {self.friction} must be in [0.1, 2]")


@dataclass
class SkillScene:
    config: SkillSceneConfig
    diagram: object
    station: object
    orbit: OrbitSkill
    perception: ArcubePerception | None
    controller: LqrBalancer
    compensator: object
    model: object
    joints: dict = field(default_factory=dict)


def skill_posture(model):
    """Balancing with the head tilted down by :data:`HOLD_TILT` (its coupled slide following)."""
    p = posture(model, "balancing")
    joints = dict(p.joints, head_lower_tilt=HOLD_TILT)
    joints["head_slide"] = HEAD_SLIDE_PER_RAD * HOLD_TILT
    return type(p)(p.name, p.base_pitch, p.base_height, joints, p.contacts, p.body_height)


def MakeSkillScene(config: SkillSceneConfig, meshcat=None) -> SkillScene:
    config.validate()
    c = config.cube
    b = config.cube_bearing
    cube_pose = (config.distance * math.cos(b), config.distance * math.sin(b), c.edge / 2, 0.0, 0.0, config.cube_yaw)
    station = MakeUbotStation(StationConfig(robots=[RobotConfig("ubot6", name="ubot")], ground_friction=config.friction,
                                            cubes=[CubeConfig(c, cube_pose)], camera=config.camera), meshcat)
    builder = DiagramBuilder()
    builder.AddNamedSystem("station", station.diagram)
    sd, plant, model = station.diagram, station.plant, station.models["ubot"]
    scratch = plant.CreateDefaultContext()
    p = skill_posture(model)
    apply_posture(model, scratch, p)
    estimator, compensator, joints = AddBalanceSensing(builder, station, "ubot", scratch)
    controller = builder.AddNamedSystem("controller", LqrBalancer(model.spec.joint("left_wheel").continuous_torque))
    builder.Connect(estimator.GetOutputPort("planar_state"), controller.GetInputPort("planar_state"))
    builder.Connect(compensator.GetOutputPort("planar_params"), controller.GetInputPort("planar_params"))
    builder.Connect(compensator.GetOutputPort("pitch_setpoint"), controller.GetInputPort("pitch_setpoint"))
    orbit = builder.AddNamedSystem("orbit", OrbitSkill())
    builder.Connect(estimator.GetOutputPort("planar_state"), orbit.GetInputPort("planar_state"))
    builder.Connect(orbit.GetOutputPort("command"), controller.GetInputPort("command"))
    ConnectWheelTorques(builder, station, "ubot", controller.GetOutputPort("wheel_torque"))
    hold = builder.AddNamedSystem("hold_targets", ConstantVectorSource(pd_targets(model, scratch)))
    builder.Connect(hold.get_output_port(), sd.GetInputPort("ubot.desired_state"))
    perception = None
    if config.camera:
        library = AspectLibrary.from_cubes(config.library_cubes or [c])
        perception = builder.AddNamedSystem("perception", ArcubePerception(library, config.perception_period))
        builder.Connect(sd.GetOutputPort("ubot.camera_rgb"), perception.GetInputPort("color_image"))
        builder.Connect(sd.GetOutputPort("ubot.camera_depth"), perception.GetInputPort("depth_image"))
        builder.Connect(sd.GetOutputPort("ubot.camera_pose"), perception.GetInputPort("camera_pose"))
    if perception is not None:
        builder.ExportOutput(perception.GetOutputPort("observations"), "observations")
        builder.ExportOutput(perception.GetOutputPort("frame_time"), "frame_time")
    builder.ExportInput(orbit.GetInputPort("request"), "orbit_request")
    builder.ExportOutput(orbit.GetOutputPort("status"), "orbit_status")
    builder.ExportOutput(estimator.GetOutputPort("planar_state"), "planar_state")
    builder.ExportOutput(compensator.GetOutputPort("pitch_setpoint"), "pitch_setpoint")
    diagram = builder.Build()
    diagram.set_name("skill_scene")
    return SkillScene(config, diagram, station, orbit, perception, controller, compensator, model, joints)


@dataclass
class SkillOutcome:
    skill: str
    status: str  # "done" / "failed: <reason>"
    duration: float  # simulated seconds, from the skill's own status
    wall_time: float
    node_before: int  # ground truth (poses)
    node_after: int
    node_error_deg: float  # angle between the after-view and its node's ideal view
    camera_aspect_before: str | None
    camera_aspect_after: str | None
    robot_xy: np.ndarray
    robot_yaw: float
    cube_xy: np.ndarray
    max_pitch_error_deg: float

    @property
    def ok(self) -> bool:
        return self.status == "done"


def _nodes(scene: SkillScene, context) -> tuple[int, float, np.ndarray, float, np.ndarray]:
    plant = scene.station.plant
    pc = plant.GetMyContextFromRoot(context)
    X_WO = plant.EvalBodyPoseInWorld(pc, scene.station.cubes[0].body)
    X_WB = plant.EvalBodyPoseInWorld(pc, scene.model.base)
    node, err = node_of_view(view_rotation(X_WO.rotation().matrix(), X_WO.translation(), X_WB.translation()))
    R = X_WB.rotation().matrix()
    heading = np.cross(R[:, 1], [0, 0, 1.0])  # the wheel axle's normal in the floor plane (robust to the lean)
    return node, err, X_WB.translation()[:2], math.atan2(heading[1], heading[0]), X_WO.translation()[:2]


def _camera_aspect(scene: SkillScene, context) -> str | None:
    if scene.perception is None:
        return None
    obs = scene.perception.GetOutputPort("observations").Eval(scene.perception.GetMyContextFromRoot(context))
    keys = [o.key for o in obs if o.key is not None]
    return keys[0] if keys else None


def run_orbit(scene: SkillScene, theta: float, settle: float = 0.6, timeout: float = 40.0,
              context=None, simulator: Simulator | None = None) -> SkillOutcome:
    """Execute ORBIT(theta) from rest (or from ``context``) and report the physical outcome."""
    diagram, plant = scene.diagram, scene.station.plant
    if context is None:
        context = diagram.CreateDefaultContext()
        apply_posture(scene.model, plant.GetMyMutableContextFromRoot(context), skill_posture(scene.model))
    radius = scene.config.distance
    request_port = diagram.GetInputPort("orbit_request")
    request_port.FixValue(context, OrbitRequest(0, 0.0, radius))
    simulator = simulator or Simulator(diagram, context)
    worst = [0.0]

    def monitor(root):
        s = diagram.GetOutputPort("planar_state").Eval(root)
        sp = diagram.GetOutputPort("pitch_setpoint").Eval(root)
        worst[0] = max(worst[0], abs(s[1] - sp[0]))
        if abs(s[1] - sp[0]) > FALL_PITCH:
            return EventStatus.ReachedTermination(diagram, "robot fell")
        return EventStatus.DidNothing()

    simulator.set_monitor(monitor)
    t0 = context.get_time()
    simulator.AdvanceTo(t0 + settle)  # balance in place; perception sees the start view
    node0, _, _, _, _ = _nodes(scene, context)
    aspect0 = _camera_aspect(scene, context)
    request_port.FixValue(context, OrbitRequest(1, float(theta), radius))
    start = time.perf_counter()
    status, t = "done", context.get_time()
    deadline = t + timeout
    while True:
        st = diagram.GetOutputPort("orbit_status").Eval(context)
        if st.done and st.id == 1:
            break
        if context.get_time() >= deadline:
            status = "failed: timeout"
            break
        result = simulator.AdvanceTo(min(deadline, context.get_time() + 0.25))
        if result.reason() == result.ReturnReason.kReachedTerminationCondition:
            status = "failed: robot fell"
            break
    duration = (st.t_end - st.t_start) if status == "done" else context.get_time() - t
    if status == "done":
        period = scene.config.perception_period
        simulator.AdvanceTo(context.get_time() + period + 1e-3)  # one more camera frame at the end pose
    wall = time.perf_counter() - start
    node1, err, xy, yaw, cube_xy = _nodes(scene, context)
    simulator.set_monitor(None)
    return SkillOutcome(f"ORBIT{math.degrees(theta):+.0f}", status, float(duration), wall, node0, node1,
                        math.degrees(err), aspect0, _camera_aspect(scene, context), xy, yaw, cube_xy,
                        math.degrees(worst[0]))
