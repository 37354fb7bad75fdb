"""ARcube skills in the contact simulation (Sec. 5.2.1): uBot-6 balancing beside ARcube free bodies.

``MakeSkillScene(config)`` wires

    station (uBot-6, ARcube on a low table, head camera) -> BalanceEstimator -> LqrBalancer -> wheels
                            joint encoders -> ComCompensator -^
             OrbitSkill + ManipulationSkill ([v, omega], summed) -^
             ManipulationSkill (arm PD targets) -> implicit PD;   ArcubePerception (camera, 2 Hz)

and :func:`run_orbit` / :func:`run_manipulation` execute one skill from rest (or from a given
context) and report what the physics gave: the skill's duration (from the controllers'
convergence), the robot's pose from the plant, the cube's aspect node before and after from the
ground-truth poses (:func:`ubot.belief.arcube.node_of_view`) and from the camera (the perception
system's last frame), and whether the robot fell (the simulator's monitor ends the run when the
pitch error exceeds :data:`~ubot.diagrams.balancing.FALL_PITCH`).

The cube stands on a low table (:data:`TABLE_HEIGHT`): our uBot-6 model, balancing, reaches
down to about 0.2 m with both hands, not to the grasp points of a cube on the floor (its
shoulders are 0.61 m up and its arms 0.70 m long); the thesis's ARcubes are sized to the robot
(Sec. 5.1) and the robot "can reach table-tops as well as the ground" (Sec. 3.1).

Contact: the station's SAP at 1 ms; the cube is a box plus corner spheres (friction 0.6,
:func:`ubot.perception.arcube_body.AddArcube`), the hands rubber spheres (friction 1.1).  The
hands press hydroelastic patches into the box, so a grip resists turning by its torsional
friction only (about the line between the hands): a cube whose weight pulls harder than that
turns about the line, the mechanism of FLIP and of LIFT's turn of a top-heavy cube, and the
friction stops the swing (with point contacts nothing did, :data:`~ubot.plant.generate.HAND_RUBBER`).  The
arms' effort limit is :data:`ARM_TORQUE_FACTOR` x Table 3.2's continuous torque (gear motors
give that for the seconds a grasp lasts).
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass, field

import numpy as np
from pydrake.systems.analysis import Simulator
from pydrake.math import RollPitchYaw, RotationMatrix
from pydrake.systems.framework import DiagramBuilder, EventStatus
from pydrake.systems.primitives import Adder

from ..belief.arcube import ROTATIONS, ARCube, node_of_view, view_rotation
from ..perception.hough import AspectLibrary
from ..perception.system import ArcubePerception
from ..plant.generate import HEAD_SLIDE_PER_RAD
from ..plant.postures import apply_posture, posture
from ..systems.balancer import LqrBalancer
from ..systems.manipulation import CARRY_SKILLS, SKILLS, ManipulationRequest, ManipulationSkill
from ..systems.orbit import OrbitRequest, OrbitSkill
from .balancing import FALL_PITCH, AddBalanceSensing, ConnectWheelTorques
from ..systems.skill_executive import orbit_angle
from .perception_scene import HOLD_TILT
from .station import BoxObstacle, CubeConfig, MakeUbotStation, RobotConfig, StationConfig, pd_targets

__all__ = ["SkillSceneConfig", "CubePlacement", "FixedCube", "SceneTable", "MIN_CUBE_SEPARATION", "SkillScene", "MakeSkillScene", "camera_lead", "SkillOutcome", "run_orbit", "run_manipulation",
           "run_skill", "skill_posture", "TABLE_HEIGHT", "TABLE_SIZE", "ARM_TORQUE_FACTOR"]

TABLE_HEIGHT = 0.15  # m
TABLE_SIZE = 0.45  # m, square, centred under the cube's start position
ARM_TORQUE_FACTOR = 2.0
#: the balancer's position band while driving [m]: PUSH drives against the cube's friction, and
#: the balancer's push is its position gain times this lead of the reference over the robot
MOVING_LAG = 0.4
#: a smooth (laminated) table top; with the cube's 0.6 the pair slides at 0.44 g x mass (Drake
#: combines 2 mu1 mu2 / (mu1 + mu2)): 4.3 N for a 1 kg cube, within what the balancer pushes
TABLE_FRICTION = 0.35


#: m between two cubes' centres in a multi-object scene: an ORBIT about one at the observing radius
#: (1 m) passes a neighbour's table (0.32 m half-diagonal) with the robot's half-width (0.31 m) and
#: 0.47 m to spare for the odometry's drift
MIN_CUBE_SEPARATION = 2.1


def _is_index(v) -> bool:
    return isinstance(v, (int, np.integer)) and not isinstance(v, bool)


def _check_rotation(where: str, rotation) -> None:
    if not (_is_index(rotation) and 0 <= rotation < len(ROTATIONS)):
        raise ValueError(f"{where}.rotation = {rotation!r} must be an index in 0..{len(ROTATIONS) - 1}")


def _cube_pose(cube: ARCube, xy, table_height: float, yaw: float, rotation: int) -> tuple:
    """[x, y, z, roll, pitch, yaw] of ``cube`` resting on a table at ``xy``, turned by ``yaw`` after ``rotation``."""
    R_WO = RotationMatrix.MakeZRotation(yaw) @ RotationMatrix(ROTATIONS[rotation].astype(float))
    return (*xy, table_height + cube.edge / 2, *RollPitchYaw(R_WO).vector())


@dataclass(frozen=True)
class CubePlacement:
    """One more ARcube of a scene, on its own table at the scene's ``distance`` and ``bearing`` [rad]
    from the robot's start, turned by ``yaw`` after ``rotation`` (as :class:`SkillSceneConfig`)."""

    cube: ARCube
    bearing: float = 0.0
    yaw: float = 0.0
    rotation: int = 0
    mass: object | None = None

    def validate(self, where: str) -> None:
        if not (math.isfinite(self.bearing) and math.isfinite(self.yaw)):
            raise ValueError(f"{where}: bearing = {self.bearing}, yaw = {self.yaw} must be finite")
        _check_rotation(where, self.rotation)


@dataclass(frozen=True)
class FixedCube:
    """An ARcube at a world position ``xy`` [m] on one of the scene's :class:`SceneTable` s, turned
    by ``yaw`` after ``rotation`` (the structure copy's template, Sec. 5.4.3)."""

    cube: ARCube
    xy: tuple
    yaw: float = 0.0
    rotation: int = 0

    def validate(self, where: str) -> None:
        if len(self.xy) != 2 or not all(math.isfinite(v) for v in self.xy) or not math.isfinite(self.yaw):
            raise ValueError(f"{where}: xy = {self.xy!r}, yaw = {self.yaw} must be finite (x, y) [m] and [rad]")
        _check_rotation(where, self.rotation)


@dataclass(frozen=True)
class SceneTable:
    """One more table of the scene's height: centre ``xy`` and ``size`` (x, y) [m], world axes
    (the structure copy's template and staging tables)."""

    name: str
    xy: tuple
    size: tuple
    color: tuple = (0.35, 0.45, 0.3, 1.0)

    def validate(self, where: str) -> None:
        if (len(self.xy) != 2 or len(self.size) != 2 or not all(math.isfinite(v) for v in (*self.xy, *self.size))
                or min(self.size) <= 0):
            raise ValueError(f"{where} '{self.name}': xy = {self.xy!r} and size = {self.size!r} must be finite, the "
                             "size positive [m]")


@dataclass
class SkillSceneConfig:
    cube: ARCube
    distance: float = 1.0  # m, robot axle to cube centre, the cube straight ahead: the head camera sees the tags of a
    #: cube on the table at <= 60 deg from their normals from here (from 1.2 m the top tag is too oblique)
    cube_yaw: float = 0.0  # rad, world, applied after ``cube_rotation``
    cube_rotation: int = 0  # index into arcube.ROTATIONS: which face is up (0: the cube frame upright)
    cube_bearing: float = 0.0  # rad, direction of the cube from the robot (0: straight ahead)
    friction: float = 1.0  # floor
    perception_period: float = 0.5  # s
    library_cubes: list | None = None  # the model set the camera pipeline matches against (default: the cube)
    camera: bool = True
    table_height: float = TABLE_HEIGHT  # m; 0: the cube on the floor (no manual skill reaches it)
    #: m: the first cube's table moved this far toward the robot's start, the cube on its far half
    #: (where a PUSH leaves it); within the table, ``(TABLE_SIZE - edge) / 2``
    table_shift: float = 0.0
    mass: object | None = None  # CubeMass; None: the variant the ATG model describes
    #: PICK-AND-PLACE: (x, y) [m, world] of a second table like the first (same height, turned with the cube),
    #: whose centre is the place target; None: one table
    place_table: tuple | None = None
    #: more ARcubes, each on a table like the first at ``distance`` from the robot's start (the
    #: multi-object scene, Sec. 5.3.3); ``cube`` stays the one the single-cube runs act on
    others: tuple = ()
    #: cubes at fixed world positions (:class:`FixedCube`) on the extra ``tables`` (:class:`SceneTable`):
    #: the structure copy's template and staging area (Sec. 5.4.3).  No ORBIT goes round them, so
    #: :data:`MIN_CUBE_SEPARATION` does not apply; the station lists them after ``placements()``.
    fixed: tuple = ()
    tables: tuple = ()

    def all_cubes(self) -> list[ARCube]:
        """Every cube of the scene in the station's order: ``placements()``, then ``fixed``."""
        return [p.cube for p in self.placements()] + [f.cube for f in self.fixed]

    def placements(self) -> list["CubePlacement"]:
        """Every cube of the scene, ``cube`` first."""
        return [CubePlacement(self.cube, self.cube_bearing, self.cube_yaw, self.cube_rotation, self.mass),
                *self.others]

    def validate(self) -> None:
        if not (math.isfinite(self.distance) and 0.45 <= self.distance <= 2.0):
            raise ValueError(f"SkillSceneConfig.distance = {self.distance} m must be in [0.45, 2]")
        if not (math.isfinite(self.cube_yaw) and math.isfinite(self.cube_bearing)):
            raise ValueError(f"SkillSceneConfig.cube_yaw = {self.cube_yaw}, cube_bearing = {self.cube_bearing}: "
                             "must be finite")
        if not (_is_index(self.cube_rotation) and 0 <= self.cube_rotation < len(ROTATIONS)):
            raise ValueError(f"SkillSceneConfig.cube_rotation = {self.cube_rotation!r} must be an index in "
                             f"0..{len(ROTATIONS) - 1} (arcube.ROTATIONS)")
        if not (math.isfinite(self.friction) and 0.1 <= self.friction <= 2.0):
            raise ValueError(f"SkillSceneConfig.friction = {self.friction} must be in [0.1, 2]")
        if self.place_table is not None and (len(self.place_table) != 2
                                             or not all(math.isfinite(v) for v in self.place_table)):
            raise ValueError(f"SkillSceneConfig.place_table = {self.place_table!r} must be (x, y) finite [m]")
        if self.place_table is not None:
            b = self.cube_bearing
            apart = math.dist(self.place_table, (self.distance * math.cos(b), self.distance * math.sin(b)))
            if apart < TABLE_SIZE + 0.1:
                raise ValueError(f"SkillSceneConfig.place_table = {tuple(self.place_table)} is {apart:.2f} m from the "
                                 f"cube's table: the {TABLE_SIZE} m tables need {TABLE_SIZE + 0.1:.2f} m between "
                                 "centres (room for the robot between them)")
        for i, p in enumerate(self.others):
            if not isinstance(p, CubePlacement):
                raise ValueError(f"SkillSceneConfig.others[{i}] = {p!r} must be a CubePlacement")
            p.validate(f"SkillSceneConfig.others[{i}]")
        centres = [(self.distance * math.cos(p.bearing), self.distance * math.sin(p.bearing))
                   for p in self.placements()]
        for i, p in enumerate(self.others, start=1):
            for j in range(i):
                apart = math.dist(centres[i], centres[j])
                if apart < MIN_CUBE_SEPARATION:
                    raise ValueError(f"SkillSceneConfig.others[{i - 1}] (bearing {math.degrees(p.bearing):.0f} deg) is "
                                     f"{apart:.2f} m from cube {j}: an ORBIT about one cube needs its neighbours' "
                                     f"centres {MIN_CUBE_SEPARATION} m away")
        for i, f in enumerate(self.fixed):
            if not isinstance(f, FixedCube):
                raise ValueError(f"SkillSceneConfig.fixed[{i}] = {f!r} must be a FixedCube")
            f.validate(f"SkillSceneConfig.fixed[{i}]")
        for i, t in enumerate(self.tables):
            if not isinstance(t, SceneTable):
                raise ValueError(f"SkillSceneConfig.tables[{i}] = {t!r} must be a SceneTable")
            t.validate(f"SkillSceneConfig.tables[{i}]")
        if not (math.isfinite(self.table_height) and 0.0 <= self.table_height <= 0.4):
            raise ValueError(f"SkillSceneConfig.table_height = {self.table_height} m must be in [0, 0.4]")
        room = (TABLE_SIZE - self.cube.edge) / 2
        if not (math.isfinite(self.table_shift) and abs(self.table_shift) <= room):
            raise ValueError(f"SkillSceneConfig.table_shift = {self.table_shift} m must be within +-{room:.3f} m "
                             "(the cube on its table)")


@dataclass
class SkillScene:
    config: SkillSceneConfig
    diagram: object
    station: object
    orbit: OrbitSkill
    manipulation: ManipulationSkill
    perception: ArcubePerception | None
    controller: LqrBalancer
    compensator: object
    model: object
    joints: dict = field(default_factory=dict)
    camera_lead: float = 0.0  # m, :func:`camera_lead` of the robot


def skill_posture(model):
    """Balancing with the head tilted down by :data:`HOLD_TILT` (its coupled slide following)."""
    p = posture(model, "balancing")
    joints = dict(p.joints, head_lower_tilt=HOLD_TILT)
    joints["head_slide"] = HEAD_SLIDE_PER_RAD * HOLD_TILT
    return type(p)(p.name, p.base_pitch, p.base_height, joints, p.contacts, p.body_height)


def camera_lead(model) -> float:
    """The head camera's horizontal offset ahead of the wheel axle [m] with the robot balancing in
    :func:`skill_posture` (forward kinematics at the balancing pitch): what turns the camera's range
    to a cube into the axle's."""
    plant = model.plant
    ctx = model.scratch_context()
    apply_posture(model, ctx, skill_posture(model))
    X_WC = plant.GetFrameByName("camera", model.instance).CalcPoseInWorld(ctx)
    X_WB = plant.EvalBodyPoseInWorld(ctx, model.base)
    return float(X_WC.translation()[0] - X_WB.translation()[0])


def MakeSkillScene(config: SkillSceneConfig, meshcat=None) -> SkillScene:
    config.validate()
    c, h = config.cube, config.table_height
    cubes, tables = [], []
    for i, p in enumerate(config.placements()):
        xy = (config.distance * math.cos(p.bearing), config.distance * math.sin(p.bearing))
        cubes.append(CubeConfig(p.cube, _cube_pose(p.cube, xy, h, p.yaw, p.rotation), mass=p.mass))
        # the table turned with the cube: the robot faces a side of both when it squares up to the cube
        if h > 0:
            shift = config.table_shift if i == 0 else 0.0
            txy = (xy[0] - shift * math.cos(p.bearing), xy[1] - shift * math.sin(p.bearing))
            tables.append(BoxObstacle("table" if i == 0 else f"table_{i}", (TABLE_SIZE, TABLE_SIZE, h), (*txy, h / 2),
                                      friction=TABLE_FRICTION, yaw=p.yaw))
    for f in config.fixed:
        cubes.append(CubeConfig(f.cube, _cube_pose(f.cube, f.xy, h, f.yaw, f.rotation)))
    for t in config.tables:
        if h > 0:
            tables.append(BoxObstacle(t.name, (*t.size, h), (*t.xy, h / 2), friction=TABLE_FRICTION, color=t.color))
    if config.place_table is not None and h > 0:
        tables.append(BoxObstacle("place_table", (TABLE_SIZE, TABLE_SIZE, h), (*config.place_table, h / 2),
                                  friction=TABLE_FRICTION, yaw=config.cube_yaw, color=(0.35, 0.45, 0.3, 1.0)))
    station = MakeUbotStation(StationConfig(robots=[RobotConfig("ubot6", name="ubot",
                                                                intermittent_torque_factor=ARM_TORQUE_FACTOR)],
                                            ground_friction=config.friction, obstacles=tables,
                                            cubes=cubes, camera=config.camera),
                              meshcat)
    builder = DiagramBuilder()
    builder.AddNamedSystem("station", station.diagram)
    sd, plant, model = station.diagram, station.plant, station.models["ubot"]
    scratch = plant.CreateDefaultContext()
    p = skill_posture(model)
    apply_posture(model, scratch, p)
    estimator, compensator, joints = AddBalanceSensing(builder, station, "ubot", scratch)
    controller = builder.AddNamedSystem("controller", LqrBalancer(model.spec.joint("left_wheel").continuous_torque,
                                                                  moving_lag=MOVING_LAG))
    builder.Connect(estimator.GetOutputPort("planar_state"), controller.GetInputPort("planar_state"))
    builder.Connect(compensator.GetOutputPort("planar_params"), controller.GetInputPort("planar_params"))
    builder.Connect(compensator.GetOutputPort("pitch_setpoint"), controller.GetInputPort("pitch_setpoint"))
    orbit = builder.AddNamedSystem("orbit", OrbitSkill())
    builder.Connect(estimator.GetOutputPort("planar_state"), orbit.GetInputPort("planar_state"))
    manip = builder.AddNamedSystem("manipulation", ManipulationSkill(model, station.sensors["ubot"].joint_names,
                                                                     pd_targets(model, scratch), p.joints))
    builder.Connect(estimator.GetOutputPort("planar_state"), manip.GetInputPort("planar_state"))
    builder.Connect(sd.GetOutputPort("ubot.joint_encoders"), manip.GetInputPort("joint_encoders"))
    builder.Connect(sd.GetOutputPort("ubot.wrist_wrenches"), manip.GetInputPort("wrist_wrenches"))
    builder.Connect(manip.GetOutputPort("payload"), compensator.GetInputPort("payload"))
    commands = builder.AddNamedSystem("commands", Adder(2, 2))
    builder.Connect(orbit.GetOutputPort("command"), commands.get_input_port(0))
    builder.Connect(manip.GetOutputPort("command"), commands.get_input_port(1))
    builder.Connect(commands.get_output_port(), controller.GetInputPort("command"))
    ConnectWheelTorques(builder, station, "ubot", controller.GetOutputPort("wheel_torque"))
    builder.Connect(manip.GetOutputPort("desired_state"), sd.GetInputPort("ubot.desired_state"))
    perception = None
    if config.camera:
        library = AspectLibrary.from_cubes(config.library_cubes or config.all_cubes())
        perception = builder.AddNamedSystem("perception", ArcubePerception(library, config.perception_period))
        builder.Connect(sd.GetOutputPort("ubot.camera_rgb"), perception.GetInputPort("color_image"))
        builder.Connect(sd.GetOutputPort("ubot.camera_depth"), perception.GetInputPort("depth_image"))
        builder.Connect(sd.GetOutputPort("ubot.camera_pose"), perception.GetInputPort("camera_pose"))
    if perception is not None:
        builder.ExportOutput(perception.GetOutputPort("observations"), "observations")
        builder.ExportOutput(perception.GetOutputPort("frame_time"), "frame_time")
    builder.ExportInput(orbit.GetInputPort("request"), "orbit_request")
    builder.ExportOutput(orbit.GetOutputPort("status"), "orbit_status")
    builder.ExportInput(manip.GetInputPort("request"), "manipulation_request")
    builder.ExportOutput(manip.GetOutputPort("status"), "manipulation_status")
    builder.ExportOutput(estimator.GetOutputPort("planar_state"), "planar_state")
    builder.ExportOutput(compensator.GetOutputPort("pitch_setpoint"), "pitch_setpoint")
    diagram = builder.Build()
    diagram.set_name("skill_scene")
    return SkillScene(config, diagram, station, orbit, manip, perception, controller, compensator, model, joints,
                      camera_lead(model))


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
    cube_z: float = math.nan  # m, the cube centre's height after the skill
    load: float = math.nan  # N, what the wrists carried at the top of a LIFT / FLIP
    place_error: float = math.nan  # m, PICK-AND-PLACE: horizontal distance of the cube centre from the target
    place_tilt_deg: float = math.nan  # PICK-AND-PLACE: the cube's turn away from its start orientation, bar yaw
    blocked: str = ""  # the guarded drive that ended short, blocked (e.g. "push": the wheels met the table)

    @property
    def ok(self) -> bool:
        return self.status == "done"


def _heading(X_WB) -> float:
    """The robot's heading [rad]: the wheel axle's normal in the floor plane (robust to the lean)."""
    heading = np.cross(X_WB.rotation().matrix()[:, 1], [0, 0, 1.0])
    return math.atan2(heading[1], heading[0])


def _nodes(scene: SkillScene, context) -> tuple[int, float, np.ndarray, float, np.ndarray]:
    plant = scene.station.plant
    pc = plant.GetMyContextFromRoot(context)
    X_WO = plant.EvalBodyPoseInWorld(pc, scene.station.cubes[0].body)
    X_WB = plant.EvalBodyPoseInWorld(pc, scene.model.base)
    node, err = node_of_view(view_rotation(X_WO.rotation().matrix(), X_WO.translation(), X_WB.translation()))
    return node, err, X_WB.translation()[:2], _heading(X_WB), X_WO.translation()[:2]


def _camera_aspect(scene: SkillScene, context) -> str | None:
    if scene.perception is None:
        return None
    obs = scene.perception.GetOutputPort("observations").Eval(scene.perception.GetMyContextFromRoot(context))
    keys = [o.key for o in obs if o.key is not None]
    return keys[0] if keys else None


def _request_geometry(scene: SkillScene, context) -> tuple[float, float, float]:
    """(range, bearing, centre height) of the cube as the robot knows it: from the camera's last
    frame (the best-scoring located cube, relative to the camera) or, without a camera, from the
    scene's placement."""
    cfg = scene.config
    if scene.perception is not None:
        obs = scene.perception.GetOutputPort("observations").Eval(scene.perception.GetMyContextFromRoot(context))
        located = [o for o in obs if o.key is not None]
        if located:
            o = max(located, key=lambda o: o.score)
            d = o.X_WO.translation()[:2] - o.camera_position[:2]
            bearing = math.remainder(math.atan2(d[1], d[0]) - o.camera_heading, 2 * math.pi)
            return float(np.linalg.norm(d) + scene.camera_lead), float(bearing), float(o.X_WO.translation()[2])
    return cfg.distance, 0.0, cfg.table_height + cfg.cube.edge / 2


def _place_in_robot_frame(scene: SkillScene, context) -> tuple[float, float]:
    """The place table's centre in the robot's frame (axle, heading): where the robot's own pose
    estimate puts the target (wheel odometry on the robot; here its base pose)."""
    plant = scene.station.plant
    X_WB = plant.EvalBodyPoseInWorld(plant.GetMyContextFromRoot(context), scene.model.base)
    psi = _heading(X_WB)
    d = np.asarray(scene.config.place_table, float) - X_WB.translation()[:2]
    c, s = math.cos(psi), math.sin(psi)
    return float(c * d[0] + s * d[1]), float(-s * d[0] + c * d[1])


def run_skill(scene: SkillScene, action: str, settle: float = 0.6, timeout: float = 90.0,
              context=None, simulator: Simulator | None = None) -> SkillOutcome:
    """Execute one ATG action (``ORBIT+45k``, ``PUSH``, ``LIFT`` or ``FLIP``: the front face; the
    executive's orbit makes ``FLIP+90`` and the other faces) from rest (or from ``context``) and
    report the physical outcome."""
    diagram, plant = scene.diagram, scene.station.plant
    if context is None:
        context = diagram.CreateDefaultContext()
        apply_posture(scene.model, plant.GetMyMutableContextFromRoot(context), skill_posture(scene.model))
    radius = scene.config.distance
    manual = action in SKILLS
    if not manual and not action.startswith("ORBIT"):
        raise ValueError(f"run_skill: unknown action {action!r}; expected ORBIT+45k or one of {SKILLS}")
    if action in CARRY_SKILLS and scene.config.place_table is None:
        raise ValueError(f"run_skill: {action} needs a scene with a place_table (SkillSceneConfig.place_table)")
    orbit_port, manip_port = diagram.GetInputPort("orbit_request"), diagram.GetInputPort("manipulation_request")
    if not orbit_port.HasValue(context):
        orbit_port.FixValue(context, OrbitRequest(0, 0.0, radius))
    if not manip_port.HasValue(context):
        manip_port.FixValue(context, ManipulationRequest())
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
    if manual:
        rng, bearing, height = _request_geometry(scene, context)
        last = manip_port.Eval(context).id
        place = _place_in_robot_frame(scene, context) if action in CARRY_SKILLS else ()
        request = ManipulationRequest(last + 1, action, rng, bearing, height, scene.config.cube.edge, place)
        R_start = plant.EvalBodyPoseInWorld(plant.GetMyContextFromRoot(context),
                                            scene.station.cubes[0].body).rotation().matrix()
        manip_port.FixValue(context, request)
        status_port, sid = diagram.GetOutputPort("manipulation_status"), request.id
        name = action
    else:
        theta = orbit_angle(action)
        sid = orbit_port.Eval(context).id + 1
        orbit_port.FixValue(context, OrbitRequest(sid, float(theta), radius))
        status_port = diagram.GetOutputPort("orbit_status")
        name = f"ORBIT{math.degrees(theta):+.0f}"
    start = time.perf_counter()
    status, t = "done", context.get_time()
    deadline = t + timeout
    while True:
        st = status_port.Eval(context)
        if st.done and st.id == sid:
            if st.failure:
                status = f"failed: {st.failure}"
            break
        if context.get_time() >= deadline:
            status = "failed: timeout"
            break
        result = simulator.AdvanceTo(min(deadline, context.get_time() + 0.25))
        if result.reason() == result.ReturnReason.kReachedTerminationCondition:
            status = "failed: robot fell"
            break
    duration = (st.t_end - st.t_start) if st.done and st.id == sid else context.get_time() - t
    if status == "done":
        period = scene.config.perception_period
        simulator.AdvanceTo(context.get_time() + period + 1e-3)  # one more camera frame at the end pose
    wall = time.perf_counter() - start
    node1, err, xy, yaw, cube_xy = _nodes(scene, context)
    simulator.clear_monitor()
    X_WO = plant.EvalBodyPoseInWorld(plant.GetMyContextFromRoot(context), scene.station.cubes[0].body)
    if status == "done" and X_WO.translation()[2] < scene.config.table_height:  # on the floor or leaning on the table
        status = "failed: cube fell off the table"
    place_error = tilt = math.nan
    if action in CARRY_SKILLS:
        place_error = float(np.linalg.norm(cube_xy - np.asarray(scene.config.place_table, float)))
        up = R_start.T @ np.array([0.0, 0.0, 1.0])  # the world's up in the cube frame, before and after
        tilt = math.degrees(math.acos(float(np.clip(up @ (X_WO.rotation().matrix().T @ np.array([0.0, 0.0, 1.0])),
                                                    -1.0, 1.0))))
    return SkillOutcome(name, status, float(duration), wall, node0, node1, math.degrees(err), aspect0,
                        _camera_aspect(scene, context), xy, yaw, cube_xy, math.degrees(worst[0]),
                        float(X_WO.translation()[2]), st.load if manual else math.nan, place_error, tilt,
                        st.blocked if manual else "")


def run_orbit(scene: SkillScene, theta: float, settle: float = 0.6, timeout: float = 40.0,
              context=None, simulator: Simulator | None = None) -> SkillOutcome:
    """Execute ORBIT(theta) (radians; a multiple of 45 deg) and report the physical outcome."""
    k = round(math.degrees(theta) / 45.0) % 8
    if abs(math.degrees(theta) - 45 * round(math.degrees(theta) / 45.0)) > 1e-6 or k == 0:
        raise ValueError(f"run_orbit: theta = {math.degrees(theta):.1f} deg must be a non-zero multiple of 45 deg")
    return run_skill(scene, f"ORBIT+{45 * k}", settle, timeout, context, simulator)


def run_manipulation(scene: SkillScene, skill: str, **kw) -> SkillOutcome:
    """Execute PUSH, LIFT or FLIP on the scene's cube and report the physical outcome."""
    if skill not in SKILLS:
        raise ValueError(f"run_manipulation: skill {skill!r} is not one of {SKILLS}")
    return run_skill(scene, skill, **kw)
