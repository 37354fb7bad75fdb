"""``MakeUbotStation``: one or more uBots on a floor as a Drake ``Diagram``.

Modelled on ``MakeHardwareStation`` (RussTedrake/manipulation): a dataclass config
in, a diagram with named exported ports out.  For each robot ``NAME`` the diagram
exports:

* inputs ``NAME.actuation`` (feed-forward torques, one per actuator; the wheels are
  torque driven) and ``NAME.desired_state`` (targets of the implicit PD actuators),
* outputs ``NAME.state``, ``NAME.net_actuation`` (torques applied, PD included) and the sensor ports of :class:`~ubot.plant.sensors.UbotSensors`
  (``NAME.imu_orientation``, ``NAME.imu_angular_velocity``, ``NAME.wheel_encoders``,
  ``NAME.joint_encoders``, ``NAME.sea_torques``, ``NAME.wrist_wrenches``),
* with ``StationConfig.camera``: the head camera of :mod:`ubot.perception.camera` on every robot,
  ``NAME.camera_rgb`` (ImageRgba8U), ``NAME.camera_depth`` (ImageDepth32F with the Xtion-like
  noise), ``NAME.camera_label`` and ``NAME.camera_pose`` (X_WC),
* ``contact_results`` and ``body_poses`` of the plant, the scene graph's ``query_object``, and the plant's
  ``applied_spatial_force`` input (pushes; may be left unconnected).
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
from pydrake.geometry import Meshcat, MeshcatVisualizer, MeshcatVisualizerParams, Role
from pydrake.math import RigidTransform, RollPitchYaw
from pydrake.multibody.plant import AddMultibodyPlant
from pydrake.multibody.tree import SpatialInertia
from pydrake.systems.framework import DiagramBuilder

from ..plant.build import AddBoxObstacle, AddGround, AddUbot, UbotModel, plant_config, set_pd_gains
from ..plant.sensors import UbotSensors

__all__ = ["RobotConfig", "BoxObstacle", "CubeConfig", "StationConfig", "UbotStation", "MakeUbotStation"]


@dataclass
class RobotConfig:
    variant: str = "ubot6"
    name: str | None = None  # model instance name; defaults to the variant
    pd: bool = True  # implicit PD on every non-wheel actuator
    #: if > 0, the wheels get implicit velocity control (PD with kp = 0, kd = this)
    #: instead of torque control: their entries of the desired state are wheel speeds
    wheel_velocity_gain: float = 0.0
    #: Weld the base to the world at this pose [x, y, z, roll, pitch, yaw] instead of
    #: leaving it floating (arm studies, SEA checks).
    weld_base: list[float] | None = None
    #: Effort limit of the arm, torso and head actuators as a multiple of Table 3.2's
    #: *continuous* torque (the wheels keep theirs).  Gear motors give more for seconds;
    #: the postural transitions use 1.5 (see :data:`ubot.systems.transitions.INTERMITTENT_TORQUE`).
    intermittent_torque_factor: float = 1.0


@dataclass
class BoxObstacle:
    """A box welded to the world (collision + illustration), e.g. a table top or leg."""

    name: str
    size: tuple[float, float, float]  # [m] along x, y, z
    center: tuple[float, float, float]  # [m] world position of the box centre
    color: tuple[float, float, float, float] = (0.55, 0.35, 0.2, 1.0)
    friction: float | None = None  # Coulomb coefficient of its surface; None: the floor's
    yaw: float = 0.0  # rad, about the vertical through its centre

    def validate(self) -> None:
        if not all(np.isfinite(self.size)) or min(self.size) <= 0:
            raise ValueError(f"BoxObstacle '{self.name}': size = {self.size} must be three positive lengths")
        if not all(np.isfinite(self.center)):
            raise ValueError(f"BoxObstacle '{self.name}': center = {self.center} must be finite")
        if not np.isfinite(self.yaw):
            raise ValueError(f"BoxObstacle '{self.name}': yaw = {self.yaw} must be finite")


@dataclass
class CubeConfig:
    """An ARcube (:mod:`ubot.perception.arcube_body`) as a free body, at ``pose`` =
    [x, y, z, roll, pitch, yaw] in the default context."""

    cube: object  # ubot.belief.arcube.ARCube
    pose: tuple[float, ...] = (1.0, 0.0, 0.1, 0.0, 0.0, 0.0)
    mass: object | None = None  # CubeMass; None: the variant the ATG model describes
    name: str | None = None


@dataclass
class StationConfig:
    robots: list[RobotConfig] = field(default_factory=lambda: [RobotConfig()])
    time_step: float = 1e-3
    ground_friction: float = 1.0
    sensors: bool = True
    obstacles: list[BoxObstacle] = field(default_factory=list)
    #: put the obstacles' geometry on one body welded to the world instead of on the world
    #: body.  Needed for maps (:mod:`.map_geometry`): with the half-space floor, a hundred or
    #: so grid-aligned anchored boxes make Drake 1.51.1 crash (SIGSEGV) copying its FCL
    #: broadphase tree in ``CreateDefaultContext`` (measured: S1's 135 boxes, 4 of 4 runs;
    #: none with a box floor, with random boxes, or with the boxes on a welded body).
    obstacles_on_welded_body: bool = False
    cubes: list[CubeConfig] = field(default_factory=list)
    camera: bool = False  # the head camera (rendered: ~0.1-0.5 s a frame, evaluated only when asked)
    camera_seed: int = 0  # depth noise seed


@dataclass
class UbotStation:
    diagram: object
    plant: object
    scene_graph: object
    models: dict[str, UbotModel]
    sensors: dict[str, UbotSensors]
    visualizer: MeshcatVisualizer | None = None
    cubes: list = field(default_factory=list)  # ArcubeBody per StationConfig.cubes entry


def MakeUbotStation(config: StationConfig | None = None, meshcat: Meshcat | None = None) -> UbotStation:
    """Build the station diagram.

    Args:
        config: robots, time step and floor; the default is one uBot-6.
        meshcat: if given, a ``MeshcatVisualizer`` (illustration role) is added.
    Returns:
        A :class:`UbotStation` with the built diagram and handles to its parts.
    """
    config = StationConfig() if config is None else config
    builder = DiagramBuilder()
    plant, scene_graph = AddMultibodyPlant(plant_config(config.time_step), builder)
    plant.set_name("plant")
    models: dict[str, UbotModel] = {}
    for rc in config.robots:
        model = AddUbot(plant, rc.variant, rc.name)
        if model.name in models:
            raise ValueError(f"StationConfig.robots: two robots are named '{model.name}'; set RobotConfig.name")
        if rc.pd:
            gains = None
            if rc.wheel_velocity_gain > 0:
                from ..plant.build import default_pd_gains

                gains = default_pd_gains(model)
                gains.update({f"{side}_wheel": (0.0, rc.wheel_velocity_gain) for side in ("left", "right")})
            set_pd_gains(model, gains)
        if not (1.0 <= rc.intermittent_torque_factor <= 3.0):
            raise ValueError(f"RobotConfig.intermittent_torque_factor = {rc.intermittent_torque_factor}: "
                             "choose a multiple of the continuous torque in [1, 3]")
        for name in model.actuated_joints:
            if not name.endswith("_wheel") and rc.intermittent_torque_factor != 1.0:
                actuator = plant.GetJointActuatorByName(name, model.instance)
                actuator.set_effort_limit(model.spec.joint(name).continuous_torque * rc.intermittent_torque_factor)
        if rc.weld_base is not None:
            x, y, z, r, p, yaw = rc.weld_base
            plant.WeldFrames(plant.world_frame(), model.base.body_frame(),
                             RigidTransform(RollPitchYaw(r, p, yaw), [x, y, z]))
        models[model.name] = model
    AddGround(plant, config.ground_friction)
    holder = None
    if config.obstacles_on_welded_body and config.obstacles:
        holder = plant.AddRigidBody("obstacles", plant.AddModelInstance("obstacles"),
                                    SpatialInertia.SolidBoxWithMass(1.0, 1.0, 1.0, 1.0))
        plant.WeldFrames(plant.world_frame(), holder.body_frame())
    for ob in config.obstacles:
        ob.validate()
        AddBoxObstacle(plant, ob, config.ground_friction if ob.friction is None else ob.friction, holder)
    cube_bodies = _add_cubes(plant, config.cubes, config.ground_friction)
    plant.Finalize()

    sensors: dict[str, UbotSensors] = {}
    for name, model in models.items():
        builder.ExportInput(plant.get_actuation_input_port(model.instance), f"{name}.actuation")
        builder.ExportInput(plant.get_desired_state_input_port(model.instance), f"{name}.desired_state")
        builder.ExportOutput(plant.get_state_output_port(model.instance), f"{name}.state")
        builder.ExportOutput(plant.get_net_actuation_output_port(model.instance), f"{name}.net_actuation")
        if config.sensors:
            s = builder.AddNamedSystem(f"{name}.sensors", UbotSensors(model))
            s.connect(builder)
            for i in range(s.num_output_ports()):
                port = s.get_output_port(i)
                builder.ExportOutput(port, f"{name}.{port.get_name()}")
            sensors[name] = s
    if config.camera:
        _add_head_cameras(builder, plant, scene_graph, models, config.camera_seed)
    builder.ExportInput(plant.get_applied_spatial_force_input_port(), "applied_spatial_force")
    builder.ExportOutput(plant.get_contact_results_output_port(), "contact_results")
    builder.ExportOutput(plant.get_body_poses_output_port(), "body_poses")
    builder.ExportOutput(scene_graph.get_query_output_port(), "query_object")
    visualizer = None
    if meshcat is not None:
        visualizer = MeshcatVisualizer.AddToBuilder(
            builder, scene_graph, meshcat, MeshcatVisualizerParams(role=Role.kIllustration, prefix="ubot"))
    diagram = builder.Build()
    diagram.set_name("ubot_station")
    return UbotStation(diagram, plant, scene_graph, models, sensors, visualizer, cube_bodies)


def _add_cubes(plant, cubes: list[CubeConfig], friction: float) -> list:
    from ..perception.arcube_body import AddArcube

    out = []
    for i, cc in enumerate(cubes):
        pose = np.asarray(cc.pose, float)
        if pose.shape != (6,) or not np.all(np.isfinite(pose)):
            raise ValueError(f"StationConfig.cubes[{i}].pose = {list(cc.pose)}: [x, y, z, roll, pitch, yaw] expected")
        body = AddArcube(plant, cc.cube, cc.name or f"cube{i}_{cc.cube.name}", cc.mass, friction=min(friction, 2.0),
                         label=20 + i)
        plant.SetDefaultFloatingBaseBodyPose(body.body, RigidTransform(RollPitchYaw(*pose[3:]), pose[:3]))
        out.append(body)
    return out


def _add_head_cameras(builder, plant, scene_graph, models, seed: int) -> None:
    from ..perception.camera import DepthNoise, MakeHeadCamera, add_renderer
    from ..perception.system import FramePoseFromBodyPoses

    renderer = add_renderer(scene_graph)
    for k, (name, model) in enumerate(models.items()):
        frame = plant.GetFrameByName("camera", model.instance)
        body = frame.body()
        X_BC = frame.GetFixedPoseInBodyFrame()
        sensor = builder.AddNamedSystem(f"{name}.camera", MakeHeadCamera(plant.GetBodyFrameIdOrThrow(body.index()),
                                                                         X_BC, renderer=renderer))
        builder.Connect(scene_graph.get_query_output_port(), sensor.query_object_input_port())
        noise = builder.AddNamedSystem(f"{name}.depth_noise", DepthNoise(seed=seed + k))
        builder.Connect(sensor.depth_image_32F_output_port(), noise.get_input_port())
        pose = builder.AddNamedSystem(f"{name}.camera_pose", FramePoseFromBodyPoses(body.index(), X_BC))
        builder.Connect(plant.get_body_poses_output_port(), pose.get_input_port())
        builder.ExportOutput(sensor.color_image_output_port(), f"{name}.camera_rgb")
        builder.ExportOutput(noise.get_output_port(), f"{name}.camera_depth")
        builder.ExportOutput(sensor.label_image_output_port(), f"{name}.camera_label")
        builder.ExportOutput(pose.get_output_port(), f"{name}.camera_pose")


def hold_inputs(station: UbotStation, context, targets: dict[str, np.ndarray] | None = None) -> None:
    """Fix every robot's actuation to zero and its PD targets to ``targets[name]`` (or
    the current positions), so a diagram can be simulated with nothing connected."""
    plant = station.plant
    plant_context = plant.GetMyContextFromRoot(context)
    for name, model in station.models.items():
        d = station.diagram
        d.GetInputPort(f"{name}.actuation").FixValue(context, np.zeros(plant.num_actuated_dofs(model.instance)))
        port = d.GetInputPort(f"{name}.desired_state")
        x_des = targets[name] if targets and name in targets else pd_targets(model, plant_context)
        port.FixValue(context, x_des)


def pd_targets(model: UbotModel, plant_context) -> np.ndarray:
    """Desired state [q; v] (one entry per actuator of ``model``, in actuator order) that
    holds every joint at its current angle; entries of torque-driven actuators are ignored."""
    plant = model.plant
    q = plant.GetPositions(plant_context)
    joints = [plant.get_joint_actuator(i).joint() for i in plant.GetJointActuatorIndices(model.instance)]
    return np.concatenate([[q[j.position_start()] for j in joints], np.zeros(len(joints))])
