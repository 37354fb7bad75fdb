"""The structure copy in physics (Sec. 5.4.3, Fig. 5.10-5.13; issue 14).

The scene (:func:`structure_scene`, the layout is ours): the robot starts at a hub.  Two search
cubes stand on their own tables :data:`~ubot.diagrams.physical_world.HUB_DISTANCE` ahead and
behind it; the template, two cubes side by side on one table, is to its right
(:data:`TEMPLATE_Y`), and the empty staging table is to its left.  The robot knows where the
template and the staging area are (the thesis's wall fiducials), in the frame it starts in.

The episode (:func:`run_structure_copy`):

1. the survey (a full turn in place) perceives the template through the head camera: per
   template cube the tag in front and the tag on top, from where the camera saw the tags
   (:func:`~ubot.perception.faces.observed_faces`), and the search cubes' hypotheses with their
   first observations;
2. :class:`~ubot.belief.structure_copy.StructureCopySequencer` runs, for each part in a seeded
   random order, a *find*, an *orient* (the ABP choosing ORBIT / PUSH / LIFT / FLIP) and a
   PICK-AND-PLACE into the part's staging slot, the robot carrying the cube round its table and
   putting it down facing back towards the hub, as the template faces it;
3. success per part is judged from the final poses: the cube nearest the slot on the staging
   table shows, seen square from the hub (within :data:`SQUARE_JUDGE`), the template cube's true
   front and top tags; its distance from the slot is the placement error.

Departures from Sec. 5.4.3, stated: the thesis's robot "can then check the staging area to
determine what parts are missing"; ours starts with it empty and ignores what it sees there.
Its wall fiducials re-localise the robot; ours knows the areas in the frame it started in and
navigates by dead reckoning only, so the odometry's drift is part of the placement error.
The find and orient act on the face in front only (no ``FLIP+90``, Sec. 5.2.1's face parameter):
the carry acts from the side the orient ended on and checks no table, and measured (session 18)
a find's ``PUSH+180`` pushed the cube to its table's far edge from the robot, whose carry then
drove the wheels into the table and fell.
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass, field

import numpy as np
from pydrake.systems.framework import EventStatus

from ..belief.arcube import ARCube, compile_arcube_set, face_at, node_of_view, view_rotation
from ..belief.structure_copy import CopyPart, StructureCopySequencer
from ..systems.skill_executive import SLOT_GATE, StructureLayout
from .physical_world import (HUB_DISTANCE, BuiltSkillsPlanner, MakePhysicalArcubeWorld, _cube_poses, episode_simulator,
                             robot_fell)
from .skills import CubePlacement, FixedCube, SceneTable, SkillSceneConfig

__all__ = ["structure_scene", "run_structure_copy", "StructureCopy", "PartResult", "TEMPLATE_Y", "SLOT_X",
           "STRUCTURE_LAYOUT", "true_faces"]

#: m, the template table's centre is (0, TEMPLATE_Y), the staging table's (0, -TEMPLATE_Y): near
#: enough for the hub's camera to read both tags of a cube there, far enough (with the tables
#: :data:`SIDE_TABLE` wide) that an ORBIT at 1 m about a search cube passes their corners with the
#: robot's half-width (0.31 m) and 6 cm to spare
TEMPLATE_Y = -1.3
#: m, the template's cubes stand at x = +-SLOT_X; slot k of the template is copied to staging slot k,
#: which is on the same side as seen from the hub (the template's left, +x, is the staging's -x)
SLOT_X = 0.18
SIDE_TABLE = (0.8, 0.45)  # m, the template and staging tables (x, y)
#: where the robot places a copy: its axle facing +y (the staging table), so the copy's front faces the hub
PLACE_HEADING = math.pi / 2


def _area(y: float) -> tuple:
    return (-0.5, 0.5, y - 0.3, y + 0.3)


STRUCTURE_LAYOUT = StructureLayout(template_area=_area(TEMPLATE_Y), staging_area=_area(-TEMPLATE_Y),
                                   template_slots=((SLOT_X, TEMPLATE_Y), (-SLOT_X, TEMPLATE_Y)),
                                   slots=((-SLOT_X, -TEMPLATE_Y), (SLOT_X, -TEMPLATE_Y)),
                                   place_heading=PLACE_HEADING)


def structure_scene(search: list[ARCube], template: list[ARCube], search_poses=None, template_rotations=None,
                    library_cubes=None) -> SkillSceneConfig:
    """The scene of the module docstring: ``search`` (two cubes, poses (rotation, yaw) each,
    default upright) at bearings 0 and 180 deg, ``template`` (one or two cubes, rotation indices)
    in template slots 0, 1."""
    if len(search) != 2:
        raise ValueError(f"structure_scene: the search scene has 2 cubes, not {len(search)}")
    if not 1 <= len(template) <= 2:
        raise ValueError(f"structure_scene: the template has 1 or 2 cubes, not {len(template)}")
    poses = list(search_poses) if search_poses is not None else [(0, 0.0)] * 2
    rotations = list(template_rotations) if template_rotations is not None else [0] * len(template)
    if len(poses) != 2 or len(rotations) != len(template):
        raise ValueError(f"structure_scene: {len(poses)} search poses and {len(rotations)} template rotations for "
                         f"{len(search)} and {len(template)} cubes")
    (r0, y0), (r1, y1) = poses
    fixed = tuple(FixedCube(c, STRUCTURE_LAYOUT.template_slots[k], 0.0, int(r))
                  for k, (c, r) in enumerate(zip(template, rotations)))
    tables = (SceneTable("template_table", (0.0, TEMPLATE_Y), SIDE_TABLE, (0.3, 0.3, 0.5, 1.0)),
              SceneTable("staging_table", (0.0, -TEMPLATE_Y), SIDE_TABLE))
    return SkillSceneConfig(search[0], distance=HUB_DISTANCE, cube_rotation=int(r0), cube_yaw=float(y0),
                            others=(CubePlacement(search[1], math.pi, float(y1), int(r1)),), fixed=fixed,
                            tables=tables, library_cubes=library_cubes)


def true_faces(cube: ARCube, X_WO, viewer) -> tuple[dict, float]:
    """``{"front", "top"}`` tags of ``cube`` at pose ``X_WO`` seen from ``viewer``, and how far
    [deg] the view is from square-on to that front (the truth, for judging)."""
    R_VO = view_rotation(X_WO.rotation().matrix(), X_WO.translation(), viewer)
    node, err = node_of_view(R_VO)
    r, view = divmod(node, 2)
    off = math.degrees(err) + (45.0 if view == 1 else 0.0)  # a diagonal node's view is 45 deg off its front
    return {"front": int(cube.labeling[face_at(r, "front")]), "top": int(cube.labeling[face_at(r, "top")])}, off


@dataclass
class PartResult:
    slot: int
    template_cube: str
    template_true: dict  # the template cube's front / top tags, from the poses
    template_seen: dict | None  # ... as the survey's camera read them
    hypothesis: object = None  # the search cube chosen for it
    cube: str = ""  # the cube standing at its staging slot at the end ("" none)
    copy_faces: dict | None = None  # that cube's front / top tags from the hub, from the poses
    place_error_m: float = math.nan  # horizontal distance of that cube from the slot
    copy_view_deg: float = math.nan  # how far from square-on the hub sees the copy's front
    find_actions: int = 0
    orient_actions: int = 0
    success: bool = False


@dataclass
class StructureCopy:
    parts: list = field(default_factory=list)  # PartResult per template slot
    actions: list = field(default_factory=list)  # (hypothesis, action, sim time at its end)
    trace: list = field(default_factory=list)  # the sequencer's per-decision log (Fig. 5.12)
    reason: str = ""
    sim_time: float = 0.0
    wall_time: float = 0.0
    planning_time: float = 0.0

    @property
    def success(self) -> bool:
        return bool(self.parts) and all(p.success for p in self.parts)


#: deg: a copy counts only if the hub sees it square within this (a copy turned by 45 deg shows a corner)
SQUARE_JUDGE = 20.0


def run_structure_copy(search: list[ARCube], template: list[ARCube], cubes: list[ARCube], planner_factory,
                       search_poses=None, template_rotations=None, max_actions: int = 20, beta: float = 0.95,
                       seed: int = 0, max_time: float = 2400.0, meshcat=None, progress=None) -> StructureCopy:
    """One structure copy (module docstring) with the model set ``cubes``; ``planner_factory(model,
    task)`` builds the ABP of each find and orient (restricted to the built skills)."""
    model = compile_arcube_set(cubes)
    config = structure_scene(search, template, search_poses, template_rotations, library_cubes=cubes)
    hypotheses = (0, 1)
    world = MakePhysicalArcubeWorld(model, config, 0, meshcat, hypotheses, layout=STRUCTURE_LAYOUT)
    fsm = StructureCopySequencer(model, lambda m, task: BuiltSkillsPlanner(planner_factory(m, task), face_turns=False),
                                 hypotheses, beta, seed)
    diagram, decide, context, simulator = episode_simulator(world, model, fsm, fsm, hypotheses, max_actions, beta)
    scene = world.scene
    ex_sys = world.executive
    ectx = ex_sys.GetMyContextFromRoot(context)
    plant = scene.station.plant
    viewer = plant.EvalBodyPoseInWorld(plant.GetMyContextFromRoot(context), scene.model.base).translation().copy()

    def monitor(root):
        if robot_fell(world, root):
            return EventStatus.ReachedTermination(diagram, "robot fell")
        # the survey's template reaches the sequencer before its first decision: the monitor runs after
        # every step, and the decision system's update at the instant the executive publishes the
        # survey reads the state from before it, so it sees the survey one step after this has run
        if fsm.parts is None:
            ex = ex_sys.log(ectx)
            if ex.template and ex.finished >= 0:
                unread = [t.slot for t in ex.template if not t.faces]
                if unread:
                    problem.append(f"the survey read no front and top tags of template slot(s) {unread}")
                    return EventStatus.ReachedTermination(diagram, problem[-1])
                try:
                    fsm.set_template([CopyPart(t.slot, t.faces["front"], t.faces["top"]) for t in ex.template])
                except ValueError as e:
                    problem.append(str(e))
                    return EventStatus.ReachedTermination(diagram, problem[-1])
        return EventStatus.DidNothing()

    problem: list = []
    simulator.set_monitor(monitor)
    vis = scene.station.visualizer
    if vis is not None:
        vis.StartRecording(set_transforms_while_recording=False)
    out, start, seen = StructureCopy(), time.perf_counter(), 0
    dctx = decide.GetMyContextFromRoot(context)
    all_cubes = config.all_cubes()
    reason = ""
    while True:
        result = simulator.AdvanceTo(context.get_time() + 0.5)
        log, ex = decide.log(dctx), ex_sys.log(ectx)
        for e in ex.history[seen:]:
            if e.action not in ("SURVEY", "VIEW"):
                out.actions.append((e.hypothesis, e.action, e.t_end))
                if progress is not None:
                    progress(e)
        seen = len(ex.history)
        if result.reason() == result.ReturnReason.kReachedTerminationCondition:
            reason = problem[-1] if problem else "robot fell"
            break
        if ex.failed:
            reason = ex.failed
            break
        if min(X.translation()[2] for X in _cube_poses(world, context)) < config.table_height:
            reason = "cube fell off the table"
            break
        if log.done:
            reason = fsm.reason if fsm.done else f"action limit ({max_actions})"
            break
        if context.get_time() > max_time:
            reason = "timeout"
            break
    if vis is not None:
        vis.StopRecording()
        vis.PublishRecording()
    out.reason = reason
    out.sim_time, out.wall_time = context.get_time(), time.perf_counter() - start
    out.trace = list(fsm.trace)
    out.planning_time = float(sum(p for _, _, p in decide.log(dctx).history))
    ex, poses = ex_sys.log(ectx), _cube_poses(world, context)
    seen_faces = {t.slot: t.faces for t in ex.template}
    chosen = {p.part.slot: p for p in (fsm.parts or [])}
    n_search = len(config.placements())
    for k, tcube in enumerate(template):
        X_T = poses[n_search + k]
        part = PartResult(k, tcube.name, true_faces(tcube, X_T, viewer)[0], seen_faces.get(k))
        if k in chosen:
            part.hypothesis = chosen[k].hypothesis
            part.find_actions, part.orient_actions = chosen[k].find_actions, chosen[k].orient_actions
        slot = np.asarray(STRUCTURE_LAYOUT.slots[k], float)
        near = [(float(np.linalg.norm(X.translation()[:2] - slot)), i) for i, X in enumerate(poses[:n_search])]
        d, i = min(near)
        on_table = abs(poses[i].translation()[2] - (config.table_height + all_cubes[i].edge / 2)) < 0.03
        if d < SLOT_GATE and on_table:
            part.cube, part.place_error_m = all_cubes[i].name, d
            part.copy_faces, part.copy_view_deg = true_faces(all_cubes[i], poses[i], viewer)
            part.success = part.copy_faces == part.template_true and part.copy_view_deg < SQUARE_JUDGE
        out.parts.append(part)
    return out
