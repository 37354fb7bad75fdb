"""The belief planner in front of the physics (Sec. 5.3.2; issue 14): a world for
:class:`~ubot.systems.abp_decision.AbpDecisionSystem` made of the contact simulation.

``MakePhysicalArcubeWorld`` wraps the skill scene (balancing uBot-6, an ARcube free body, the
head camera and Algorithm 1) and the :class:`~ubot.systems.skill_executive.SkillExecutive`
behind the ports of :class:`~ubot.systems.abp_decision.AtgWorldSystem` (``action`` in,
``observation`` and ``skill_done`` out), so ``MakeBeliefEpisodeDiagram`` takes either world and
the planner code does not change.  Observations come from the camera; the ground truth (the
cube's aspect node from the poses) is logged beside them by :func:`run_physical_recognition`,
never fed to the planner.

The planner is restricted to the skills the executive has (``BUILT_SKILLS``: ORBIT, PUSH, LIFT,
FLIP) by the ABP's veto (Algorithm 2, lines 21-23).  An episode ends when the task is done, at the
action limit, or when the world ends it: the robot fell, a skill failed, or the cube fell off its
table (both judged from the state, like a fall, and never turned into an observation); the action
that was under way counts as a step with no observation.  ``ubot.sweep.recognition`` runs
Table 5.2 from these episodes.
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass, field

import numpy as np
from pydrake.systems.analysis import Simulator
from pydrake.systems.framework import DiagramBuilder, EventStatus

from ..belief.arcube import (MANUAL_SKILLS, ARCube, aspect_key, compile_arcube_set, node_from_name, node_name,
                             node_of_view, split_action, view_rotation)
from ..belief.belief import object_belief
from ..belief.tasks import entropy, recognition
from ..plant.postures import apply_posture
from ..systems.skill_executive import BUILT_SKILLS, SkillExecutive
from .balancing import FALL_PITCH
from .recognition import MakeBeliefEpisodeDiagram
from .skills import TABLE_SIZE, CubePlacement, MakeSkillScene, SkillScene, SkillSceneConfig, skill_posture

__all__ = ["PhysicalWorld", "MakePhysicalArcubeWorld", "BuiltSkillsPlanner", "PhysicalEpisode", "EpisodeStep",
           "episode_simulator", "robot_fell",
           "run_physical_episode", "run_physical_recognition", "hub_scene", "HUB_DISTANCE"]

#: m, hub to each cube of a multi-object scene: far enough apart for an ORBIT about one to pass the
#: others' tables (:data:`~ubot.diagrams.skills.MIN_CUBE_SEPARATION`), near enough that the survey
#: from the hub locates every cube (measured: the hub's view of a cube at 1.25 m gives the true aspect)
HUB_DISTANCE = 1.25


@dataclass
class PhysicalWorld:
    diagram: object
    scene: SkillScene
    executive: SkillExecutive


def MakePhysicalArcubeWorld(model, config: SkillSceneConfig, hypothesis=0, meshcat=None,
                            hypotheses: tuple | None = None, layout=None) -> PhysicalWorld:
    """``hypotheses``: the object hypotheses of a multi-object scene (``config.others``; the
    executive surveys the scene for them); default one, ``hypothesis``.  ``layout``: a structure
    copy's :class:`~ubot.systems.skill_executive.StructureLayout` (:mod:`ubot.diagrams.structure_copy`)."""
    if config.others and (hypotheses is None or len(hypotheses) < 2):
        raise ValueError(f"MakePhysicalArcubeWorld: a scene of {1 + len(config.others)} cubes needs object hypotheses "
                         f"(hypotheses = {hypotheses!r}): one hypothesis would take any cube's detection as its own")
    if config.table_shift != 0.0:  # the executive takes where it first sees a cube for its table's centre
        raise ValueError(f"MakePhysicalArcubeWorld: SkillSceneConfig.table_shift = {config.table_shift} m: the skill "
                         "executive assumes each cube starts at its table's centre")
    scene = MakeSkillScene(config, meshcat)
    builder = DiagramBuilder()
    sd = builder.AddNamedSystem("skill_scene", scene.diagram)
    lay = scene.model.layout  # the wheels' leading edge: what meets a table first
    front = (lay.wheel_radius, lay.wheel_track_half + lay.wheel_width / 2)
    executive = builder.AddNamedSystem("executive", SkillExecutive(
        model, hypothesis, radius=config.distance, camera_lead=scene.camera_lead, hypotheses=hypotheses,
        layout=layout, table_size=TABLE_SIZE if config.table_height > 0 else 0.0, front=front))
    builder.Connect(executive.GetOutputPort("orbit_request"), sd.GetInputPort("orbit_request"))
    builder.Connect(sd.GetOutputPort("orbit_status"), executive.GetInputPort("orbit_status"))
    builder.Connect(executive.GetOutputPort("manipulation_request"), sd.GetInputPort("manipulation_request"))
    builder.Connect(sd.GetOutputPort("manipulation_status"), executive.GetInputPort("manipulation_status"))
    builder.Connect(sd.GetOutputPort("observations"), executive.GetInputPort("observations"))
    builder.Connect(sd.GetOutputPort("frame_time"), executive.GetInputPort("frame_time"))
    builder.Connect(sd.GetOutputPort("planar_state"), executive.GetInputPort("planar_state"))
    builder.ExportInput(executive.GetInputPort("action"), "action")
    builder.ExportOutput(executive.GetOutputPort("observation"), "observation")
    builder.ExportOutput(executive.GetOutputPort("skill_done"), "skill_done")
    builder.ExportOutput(sd.GetOutputPort("planar_state"), "planar_state")
    builder.ExportOutput(sd.GetOutputPort("pitch_setpoint"), "pitch_setpoint")
    diagram = builder.Build()
    diagram.set_name("physical_arcube_world")
    return PhysicalWorld(diagram, scene, executive)


def hub_scene(cubes: list[ARCube], poses: list[tuple[int, float]] | None = None) -> dict:
    """``run_physical_recognition`` keywords of a multi-object scene (Sec. 5.3.3): the cubes at
    :data:`HUB_DISTANCE` around the robot's start, evenly spread (bearing 360 deg k / K), the first
    straight ahead; ``poses``: per cube (rotation index, yaw [rad]), default upright.  The layout is
    ours: the thesis's three cubes (Fig. 5.5) stand in one view, too close together for our ORBIT
    about one of them to pass the others."""
    k = len(cubes)
    if not 2 <= k <= 3:
        raise ValueError(f"a multi-object scene has 2 or 3 cubes around its hub, not {k} "
                         f"({', '.join(c.name for c in cubes)})")
    poses = list(poses) if poses is not None else [(0, 0.0)] * k
    if len(poses) != k:
        raise ValueError(f"hub_scene: {len(poses)} poses for {k} cubes")
    (r0, y0), rest = poses[0], poses[1:]
    return dict(cube=cubes[0], distance=HUB_DISTANCE, cube_rotation=int(r0), cube_yaw=float(y0),
                others=tuple(CubePlacement(c, 2 * math.pi * i / k, float(y), int(r))
                             for i, (c, (r, y)) in enumerate(zip(cubes[1:], rest), start=1)))


class BuiltSkillsPlanner:
    """A planner restricted to the skills the physical world has (``feasible`` veto); ``face_turns``
    False also rules out the manual actions on another face than the front (``FLIP+90``, Sec. 5.2.1)."""

    def __init__(self, planner, built=BUILT_SKILLS, face_turns: bool = True):
        self.planner, self.built, self.face_turns = planner, tuple(built), bool(face_turns)

    def _built(self, action: str) -> bool:
        skill = action.split("+")[0]
        if skill not in self.built:
            return False
        return self.face_turns or skill not in MANUAL_SKILLS or split_action(action)[1] == 0

    def plan(self, beliefs, feasible=None):
        return self.planner.plan(beliefs, feasible=lambda h, action: self._built(action) and (
            feasible is None or feasible(h, action)))


@dataclass
class EpisodeStep:
    sequence: int
    action: str
    camera_aspect: str | None  # what the planner was given (None: no aspect)
    true_node: str  # from the poses, logged only
    true_aspect: str
    object_belief: float  # of the true object, after the update
    entropy: float  # over objects [nats]
    sim_time: float
    hypothesis: object = 0  # the object hypothesis acted on (and observed)
    true_object: str = ""  # the cube that hypothesis is: the one nearest where the robot believes it (logged only)
    #: the belief in the task cell the truth is in (Sec. 4.3.3.2: for a recognition the true object, for a
    #: find whether the true object is suitable, for an orient whether the true node is the goal)
    task_belief: float = math.nan
    #: the robot relative to that cube after the step, from the poses (logged only): the direction
    #: cube -> base [deg, world], the base's distance [m], the cube's bearing off the heading [deg]
    view_deg: float = math.nan
    range_m: float = math.nan
    facing_deg: float = math.nan
    #: the actions (per face: ``FLIP+90``) its cube's table ruled out for the next decision, and why (the robot's knowledge,
    #: :func:`~ubot.systems.table_feasibility.infeasible_skills`; every hypothesis's: the decision log's ``vetoes``)
    vetoed: dict = field(default_factory=dict)
    #: deg, from the poses (logged only): how far the view is off that aspect node (a cube a skill
    #: turned part way, before the executive's align orbit: :func:`~ubot.systems.skill_executive.node_offset`)
    node_error_deg: float = math.nan
    aligned_deg: float = 0.0  # the executive's align orbit before this step's observation (0: none)


@dataclass
class PhysicalEpisode:
    cube: str
    steps: list = field(default_factory=list)
    reason: str = ""  # why it ended: task done, action limit, robot fell, skill failed, timeout
    sim_time: float = 0.0
    wall_time: float = 0.0
    success: bool = False  # every hypothesis's most probable object is its true cube (Table 5.3's criterion)
    truth: dict = field(default_factory=dict)  # hypothesis -> the cube it is (from the poses)
    identified: dict = field(default_factory=dict)  # hypothesis -> its most probable object at the end
    object_belief: dict = field(default_factory=dict)  # hypothesis -> its true object's belief at the end
    task: str = "recognition"
    #: hypothesis -> (the task cell the truth is in, the most probable cell, the belief in the truth's cell)
    cells: dict = field(default_factory=dict)

    @property
    def failed(self) -> bool:
        """Ended by the world (a fall, a failed skill, a lost cube, a timeout), not by the planner."""
        return not (self.reason.startswith("task done") or self.reason.startswith("action limit"))


def _cube_poses(world: PhysicalWorld, context) -> list:
    plant = world.scene.station.plant
    pc = plant.GetMyContextFromRoot(context)
    return [plant.EvalBodyPoseInWorld(pc, c.body) for c in world.scene.station.cubes]


def _true_cube(world: PhysicalWorld, context, h, ex) -> int | None:
    """Which of the scene's cubes hypothesis ``h`` is: the one nearest where the executive believes
    it is, mapped from its odometry frame into the world through the robot's true pose (one cube:
    that one; None: the executive has no such hypothesis, e.g. after a failed survey)."""
    poses = _cube_poses(world, context)
    if len(poses) == 1:
        return 0
    target = ex.targets.get(h)
    if target is None:
        return None
    p = world.executive.world_position(ex, target.position, _base_pose(world, context))
    return int(np.argmin([np.linalg.norm(X.translation()[:2] - p) for X in poses]))


def _base_pose(world: PhysicalWorld, context) -> tuple[np.ndarray, float]:
    plant = world.scene.station.plant
    X_WB = plant.EvalBodyPoseInWorld(plant.GetMyContextFromRoot(context), world.scene.model.base)
    heading = np.cross(X_WB.rotation().matrix()[:, 1], [0, 0, 1.0])
    return X_WB.translation()[:2], math.atan2(heading[1], heading[0])


def _true_view(world: PhysicalWorld, context, index: int = 0) -> tuple[int, float]:
    """The aspect node the robot's view of cube ``index`` is nearest, from the poses, and the angle [rad] off it."""
    plant = world.scene.station.plant
    X_WO = _cube_poses(world, context)[index]
    X_WB = plant.EvalBodyPoseInWorld(plant.GetMyContextFromRoot(context), world.scene.model.base)
    return node_of_view(view_rotation(X_WO.rotation().matrix(), X_WO.translation(), X_WB.translation()))


def _true_node(world: PhysicalWorld, context, index: int = 0) -> int:
    return _true_view(world, context, index)[0]


def _truth_index(model, step: EpisodeStep) -> int:
    """The true (object, node) of a step as an index into the model's X."""
    return int(model.node_offset[model.object_index(step.true_object)]) + node_from_name(step.true_node)


def episode_simulator(world: PhysicalWorld, model, task, planner, hypotheses: tuple, max_actions: int,
                      beta: float) -> tuple:
    """``(diagram, decision system, context, Simulator)`` of a belief episode in ``world`` (the
    robot balancing in its skill posture); ``task`` and ``planner`` as ``MakeBeliefEpisodeDiagram``'s."""
    diagram, _, decide = MakeBeliefEpisodeDiagram(model, task, planner, {h: None for h in hypotheses}, {},
                                                  max_actions=max_actions, beta=beta, world=world.diagram)
    context = diagram.CreateDefaultContext()
    scene = world.scene
    apply_posture(scene.model, scene.station.plant.GetMyMutableContextFromRoot(context), skill_posture(scene.model))
    return diagram, decide, context, Simulator(diagram, context)


def robot_fell(world: PhysicalWorld, root_context) -> bool:
    """The balancer's pitch error past :data:`~ubot.diagrams.balancing.FALL_PITCH` (the state, like a fall)."""
    wd = world.diagram
    wc = wd.GetMyContextFromRoot(root_context)
    s = wd.GetOutputPort("planar_state").Eval(wc)
    return abs(s[1] - wd.GetOutputPort("pitch_setpoint").Eval(wc)[0]) > FALL_PITCH


def run_physical_episode(cube: ARCube, cubes: list[ARCube], planner_factory, max_actions: int = 8,
                         beta: float = 0.95, distance: float = 1.0, cube_yaw: float = 0.0, cube_bearing: float = 0.0,
                         cube_rotation: int = 0, max_time: float = 600.0, learned=None, observation=None, meshcat=None,
                         progress=None, others: tuple = (), task=None, face_turns: bool = True) -> PhysicalEpisode:
    """One episode of a task (default recognition, Sec. 5.3.2; ``task(model) -> TaskPartition``
    for the find and orient tasks of Sec. 5.4.1-5.4.2) in the contact simulation.

    ``planner_factory(model, task)`` builds the planner (e.g. ``ActiveBeliefPlanner``); it is
    restricted to the built skills (and with ``face_turns`` False to the manual actions on the face
    in front, no ``FLIP+90``: the action set before the face parameter, Sec. 5.2.1).  ``learned`` /
    ``observation``: learned transition tables
    and a measured confusion matrix for the planning model.  ``others``
    (:class:`~ubot.diagrams.skills.CubePlacement`): the multi-object scene (Sec. 5.3.3), every cube
    at ``distance`` from the robot's start; the robot surveys it, the planner keeps a belief per
    hypothesis (Sec. 4.3.2) and the task is done when every one is recognised.

    Success: a recognition (or localization) when every hypothesis's most probable cell is the
    one its truth is in (Table 5.3's criterion); a find or orient when the task's goal was
    believed (Eq. 4.13) and the hypothesis most believed to be in the goal cell truly is there
    (a suitable object; for an orient, the cube's true node at the end).
    """
    model = compile_arcube_set(cubes, learned=learned)
    if observation is not None:
        model.set_confusion(observation)
    task = recognition(model) if task is None else task(model)
    hypotheses = tuple(range(1 + len(others)))
    world = MakePhysicalArcubeWorld(model, SkillSceneConfig(cube, distance=distance, cube_yaw=cube_yaw,
                                                            cube_bearing=cube_bearing, cube_rotation=cube_rotation,
                                                            library_cubes=cubes, others=tuple(others)),
                                    0, meshcat, hypotheses)
    scene_cubes = [p.cube for p in world.scene.config.placements()]
    planner = BuiltSkillsPlanner(planner_factory(model, task), face_turns=face_turns)
    diagram, decide, context, simulator = episode_simulator(world, model, task, planner, hypotheses, max_actions, beta)
    scene = world.scene

    def monitor(root):
        if robot_fell(world, root):
            return EventStatus.ReachedTermination(diagram, "robot fell")
        return EventStatus.DidNothing()

    simulator.set_monitor(monitor)
    vis = scene.station.visualizer
    if vis is not None:
        vis.StartRecording(set_transforms_while_recording=False)
    episode = PhysicalEpisode(",".join(c.name for c in scene_cubes))
    dctx, ectx = decide.GetMyContextFromRoot(context), world.executive.GetMyContextFromRoot(context)
    seen, start = 0, time.perf_counter()

    def log_step(seq, action, key, h, ex, vetoed=None, aligned=0.0) -> None:
        i = _true_cube(world, context, h, ex)
        vetoed = {skill: why for (hh, skill), why in (vetoed or ()) if hh == h}
        if i is None:  # no such hypothesis: nothing true to log beside it
            episode.steps.append(EpisodeStep(seq, action, key, "", "", math.nan, math.nan, context.get_time(), h,
                                             vetoed=vetoed, aligned_deg=math.degrees(aligned)))
        else:
            node, error = _true_view(world, context, i)
            xy, heading = _base_pose(world, context)
            d = xy - _cube_poses(world, context)[i].translation()[:2]
            episode.steps.append(EpisodeStep(
                seq, action, key, node_name(node), aspect_key(scene_cubes[i].labeling, node), math.nan, math.nan,
                context.get_time(), h, scene_cubes[i].name, view_deg=math.degrees(math.atan2(d[1], d[0])),
                range_m=float(np.linalg.norm(d)),
                facing_deg=math.degrees(math.remainder(math.atan2(-d[1], -d[0]) - heading, 2 * math.pi)),
                vetoed=vetoed, node_error_deg=math.degrees(error), aligned_deg=math.degrees(aligned)))
        if progress is not None:
            progress(episode.steps[-1])

    def unfinished(ex) -> None:  # an action that failed or felled the robot counts: its time, its step, no view
        if ex.executing.sequence > (episode.steps[-1].sequence if episode.steps else 0):
            log_step(ex.executing.sequence, ex.executing.action, None, ex.executing.hypothesis, ex)

    def fill_beliefs(log, final: bool = False) -> None:  # the decision system updates a period after the view
        for step in episode.steps:
            if math.isnan(step.object_belief) and step.true_object and (final or log.processed >= step.sequence):
                b = log.beliefs[step.hypothesis]
                ob = object_belief(model, b)
                step.object_belief = float(ob[model.object_index(step.true_object)])
                step.entropy = float(entropy(ob))
                step.task_belief = float(task.cell_belief(b)[task.cell_of_node[_truth_index(model, step)]])

    while True:
        result = simulator.AdvanceTo(context.get_time() + 0.5)
        log, ex = decide.log(dctx), world.executive.log(ectx)
        if len(ex.history) > seen:  # a skill finished and the camera looked: log it beside the truth
            for e in ex.history[seen:]:
                if e.action == "SURVEY":  # one first view per hypothesis
                    for h in hypotheses:
                        z = ex.observation.get(h)
                        log_step(0, e.action, model.aspect_keys[z] if z is not None else None, h, ex, e.vetoed)
                else:
                    log_step(e.sequence, e.action, e.key, e.hypothesis, ex, e.vetoed, e.aligned)
            seen = len(ex.history)
        fill_beliefs(log)
        if result.reason() == result.ReturnReason.kReachedTerminationCondition:
            episode.reason = "robot fell"
            unfinished(ex)
            break
        if ex.failed:
            episode.reason = ex.failed
            unfinished(ex)
            break
        # a cube's centre below its table's top: on the floor, or leaning on the table
        if min(X.translation()[2] for X in _cube_poses(world, context)) < scene.config.table_height:
            episode.reason = "cube fell off the table"  # judged from the poses, like a fall: never an observation
            unfinished(ex)
            break
        if log.done:
            succeeded = task.succeeded(log.beliefs, beta)
            episode.reason = "task done (object belief > beta)" if succeeded else f"action limit ({max_actions})"
            break
        if context.get_time() > max_time:
            episode.reason = "timeout"
            unfinished(ex)
            break
    log, ex = decide.log(dctx), world.executive.log(ectx)
    fill_beliefs(log, final=True)
    episode.task = task.name
    for h in hypotheses:
        i = _true_cube(world, context, h, ex)
        ob = object_belief(model, log.beliefs[h])
        # a belief never updated (uniform) identifies nothing; its argmax would be an arbitrary model
        episode.identified[h] = model.objects[int(np.argmax(ob))] if np.ptp(ob) > 1e-9 else None
        if i is None:  # no hypothesis h (a failed survey): no truth, and no success
            episode.truth[h], episode.cells[h] = None, None
            continue
        truth = scene_cubes[i].name
        episode.truth[h] = truth
        episode.object_belief[h] = float(ob[model.object_index(truth)])
        cb = task.cell_belief(log.beliefs[h])
        true_cell = int(task.cell_of_node[int(model.node_offset[model.object_index(truth)]) + _true_node(world, context, i)])
        episode.cells[h] = (true_cell, int(np.argmax(cb)) if np.ptp(cb) > 1e-9 else None, float(cb[true_cell]))
    mapped = [episode.truth[h] for h in hypotheses]
    if vis is not None:
        vis.StopRecording()
        vis.PublishRecording()
    episode.sim_time, episode.wall_time = context.get_time(), time.perf_counter() - start
    if None in mapped or len(set(mapped)) != len(mapped):  # a hypothesis with no cube, or two on one cube
        right = False
    elif task.kind in ("recognition", "localization"):
        right = all(episode.cells[h][0] == episode.cells[h][1] for h in hypotheses)
    else:  # the hypothesis the robot would hand on as suitable / oriented
        best = max(hypotheses, key=lambda h: task.cell_belief(log.beliefs[h])[task.goal_cell])
        right = task.succeeded(log.beliefs, beta) and episode.cells[best][0] == task.goal_cell
    episode.success = right and episode.reason not in ("robot fell",)
    return episode


#: the recognition task is the default of :func:`run_physical_episode`
run_physical_recognition = run_physical_episode
