"""Plans executed: uBot-6 balances along a lattice A* path through the map's walls (issue 15,
Ch. 6).

``MakeMobilityScene`` builds the station from the planner's own map (its walls and
overhangs as welded boxes, :mod:`.map_geometry`), uBot-6 balancing at the plan's start
pose, and

    station -> BalanceEstimator -> PathFollower (dead reckoning + pure pursuit) -> LqrBalancer -> wheels

``execute_plan`` is the executive.  It plans with :func:`ubot.navigation.astar.plan_lattice`
from the start, then advances the simulation in ``check_period`` steps and between them

* ends the run when the robot falls (pitch error beyond ``FALL_PITCH``), touches an
  obstacle (a contact between a robot body and a ``wall_``/``overhang_`` box) or runs out
  of time (``timeout_factor`` x the planned time + 10 s);
* applies the map updates it was given (``(t, World)``: what a perception system would
  report), and re-plans from the pose estimate when the rest of the path crosses an
  obstacle of the new map;
* re-plans when the cross-track error of the estimate passes ``replan_error`` (0.15 m;
  the planner's balancing footprint keeps 0.07 m beyond the plant's own 0.38 m, so a
  robot this far off its path may be close to touching).

The robot knows only its dead-reckoned pose; the final error, the contacts and the fall
are judged from the simulation's state.  Only balancing plans are executed so far: a plan
with a posture transition raises :class:`NotImplementedError` naming it.
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass, field

import numpy as np
from pydrake.math import RigidTransform, RotationMatrix
from pydrake.systems.analysis import Simulator
from pydrake.systems.framework import DiagramBuilder
from pydrake.systems.primitives import ConstantVectorSource, LogVectorOutput

from ..navigation.astar import LatticePlan, plan_lattice
from ..navigation.lattice import BALANCING
from ..navigation.world import World
from ..plant.postures import apply_posture, posture
from ..systems.balancer import LqrBalancer
from ..systems.path_follower import PathFollower, PursuitParams
from .balancing import FALL_PITCH, AddBalanceSensing, ConnectWheelTorques
from .map_geometry import map_boxes
from .station import MakeUbotStation, RobotConfig, StationConfig, pd_targets

__all__ = ["MobilityScene", "MakeMobilityScene", "Execution", "execute_plan", "plan_path_xy", "REPLAN_ERROR"]

REPLAN_ERROR = 0.15  # m


@dataclass
class MobilityScene:
    diagram: object
    station: object
    follower: PathFollower
    model: object
    world: World
    start: tuple
    logger: object


def plan_path_xy(world: World, plan: LatticePlan) -> np.ndarray:
    """The plan's states as (x, y) cell centres [m] (in-place rotations repeat a point)."""
    if not plan.found:
        raise ValueError(f"map '{world.name}': the plan was not found; nothing to follow")
    for k, (a, b) in enumerate(zip(plan.states, plan.states[1:])):
        if a[0] != b[0]:
            raise NotImplementedError(f"map '{world.name}': the plan changes posture at state {k} "
                                      f"({world.point(a[1], a[2])}); executing posture transitions is not built yet")
    if plan.states[0][0] != BALANCING:
        raise NotImplementedError(f"map '{world.name}': the plan starts prone; only balancing plans are executed")
    pts = np.array([world.point(x, y) for _, x, y, _ in plan.states], dtype=float)
    keep = np.concatenate([[True], np.linalg.norm(np.diff(pts, axis=0), axis=1) > 1e-9])
    return pts[keep]


def MakeMobilityScene(world: World, start: tuple[float, float, float], path_xy, meshcat=None,
                      params: PursuitParams = PursuitParams()) -> MobilityScene:
    station = MakeUbotStation(StationConfig(robots=[RobotConfig("ubot6", name="ubot")], obstacles=map_boxes(world)),
                              meshcat)
    builder = DiagramBuilder()
    builder.AddNamedSystem("station", station.diagram)
    sd, plant, model = station.diagram, station.plant, station.models["ubot"]
    scratch = plant.CreateDefaultContext()
    apply_posture(model, scratch, posture(model, "balancing"), _X_start(start))
    estimator, compensator, _ = AddBalanceSensing(builder, station, "ubot", scratch)
    controller = builder.AddNamedSystem("controller", LqrBalancer(model.spec.joint("left_wheel").continuous_torque))
    builder.Connect(estimator.GetOutputPort("planar_state"), controller.GetInputPort("planar_state"))
    builder.Connect(compensator.GetOutputPort("planar_params"), controller.GetInputPort("planar_params"))
    builder.Connect(compensator.GetOutputPort("pitch_setpoint"), controller.GetInputPort("pitch_setpoint"))
    follower = builder.AddNamedSystem("follower", PathFollower(path_xy, start, params))
    builder.Connect(estimator.GetOutputPort("planar_state"), follower.GetInputPort("planar_state"))
    builder.Connect(follower.GetOutputPort("command"), controller.GetInputPort("command"))
    ConnectWheelTorques(builder, station, "ubot", controller.GetOutputPort("wheel_torque"))
    hold = builder.AddNamedSystem("arm_hold", ConstantVectorSource(pd_targets(model, scratch)))
    builder.Connect(hold.get_output_port(), sd.GetInputPort("ubot.desired_state"))
    builder.ExportOutput(estimator.GetOutputPort("planar_state"), "planar_state")
    builder.ExportOutput(compensator.GetOutputPort("pitch_setpoint"), "pitch_setpoint")
    builder.ExportOutput(sd.GetOutputPort("contact_results"), "contact_results")
    logger = LogVectorOutput(follower.GetOutputPort("pose_estimate"), builder, 0.1)
    diagram = builder.Build()
    diagram.set_name("mobility_scene")
    return MobilityScene(diagram, station, follower, model, world, tuple(start), logger)


def _X_start(start) -> RigidTransform:
    return RigidTransform(RotationMatrix.MakeZRotation(float(start[2])), [float(start[0]), float(start[1]), 0.0])


@dataclass
class Execution:
    """What happened when a plan was driven."""
    map: str
    reached: bool
    reason: str  # "" when the goal was reached
    planned_time: float  # [s] the first plan's cost (Table 6.1 costs)
    executed_time: float  # [s] simulated, start to done (or to the end of the run)
    final_error: float  # [m] the base's true position to the goal
    estimate_error: float  # [m] the dead-reckoned position to the true one at the end
    replans: int
    replan_reasons: list = field(default_factory=list)
    max_cross_track: float = 0.0  # [m] of the estimate to the path being followed
    plan_wall_s: float = 0.0  # [s] planning (all plans)
    sim_wall_s: float = 0.0  # [s] simulating
    trace: np.ndarray = None  # (T, 3) true (x, y, yaw) at the check points
    paths: list = field(default_factory=list)  # every path followed, (N, 2)

    @property
    def time_ratio(self) -> float:
        return self.executed_time / self.planned_time if self.planned_time > 0 else math.nan

    @property
    def real_time_factor(self) -> float:
        return self.executed_time / self.sim_wall_s if self.sim_wall_s > 0 else math.nan


def _true_pose(scene: MobilityScene, context) -> tuple[float, float, float]:
    plant = scene.station.plant
    X = plant.EvalBodyPoseInWorld(plant.GetMyContextFromRoot(context), scene.model.base)
    fwd = X.rotation().matrix()[:, 0]
    # the axle midpoint on the floor: the base frame sits on the axle (Sec. 3.1)
    return float(X.translation()[0]), float(X.translation()[1]), float(math.atan2(fwd[1], fwd[0]))


def _touching(scene: MobilityScene, context) -> list[str]:
    """Obstacle boxes in contact with the robot."""
    plant, sg = scene.station.plant, scene.station.scene_graph
    results = scene.diagram.GetOutputPort("contact_results").Eval(context)
    inspector = sg.model_inspector()
    mine = set(plant.GetBodyIndices(scene.model.instance))
    out = set()
    for i in range(results.num_point_pair_contacts()):
        info = results.point_pair_contact_info(i)
        if not ({info.bodyA_index(), info.bodyB_index()} & mine):
            continue
        pp = info.point_pair()
        for gid in (pp.id_A, pp.id_B):
            name = inspector.GetName(gid)
            if name.split("::")[-1].startswith(("wall_", "overhang_")):
                out.add(name.split("::")[-1])
    return sorted(out)


def _path_blocked(world: World, path_xy: np.ndarray, from_index: int) -> bool:
    occ = world.obstacles("balancing")
    ny, nx = occ.shape
    for x, y in path_xy[from_index:]:
        ix, iy = world.cell(float(x), float(y))
        if not (0 <= ix < nx and 0 <= iy < ny) or occ[iy, ix]:
            return True
    return False


def execute_plan(world: World, start: tuple[float, float, float], goal: tuple[float, float], *,
                 known_map: World | None = None, map_updates: list[tuple[float, World]] = (),
                 replan_error: float = REPLAN_ERROR,
                 check_period: float = 0.25, timeout_factor: float = 2.5, goal_tol: float = 0.2,
                 params: PursuitParams = PursuitParams(), meshcat=None, max_replans: int = 10) -> Execution:
    """Plan and drive the plan in the contact simulation (module docstring).  ``world`` is
    the plant's geometry (the truth), ``known_map`` the robot's first map (default: the
    truth), ``map_updates`` the later maps it is told of; the robot plans on what it knows."""
    if not (replan_error > 0 and check_period > 0 and timeout_factor >= 1 and goal_tol > 0):
        raise ValueError(f"replan_error = {replan_error}, check_period = {check_period}, goal_tol = {goal_tol} "
                         f"must be > 0 and timeout_factor = {timeout_factor} >= 1")
    current = world if known_map is None else known_map
    if current.shape != world.shape or current.resolution != world.resolution:
        raise ValueError(f"known_map '{current.name}' {current.shape} at {current.resolution} m does not match "
                         f"the world '{world.name}' {world.shape} at {world.resolution} m")
    t0 = time.perf_counter()
    plan = plan_lattice(current, start, goal)
    plan_wall = time.perf_counter() - t0
    if not plan.found:
        raise ValueError(f"map '{current.name}': no plan from {start} to {goal}")
    path = plan_path_xy(current, plan)
    scene = MakeMobilityScene(world, start, path, meshcat, params)
    diagram = scene.diagram
    context = diagram.CreateDefaultContext()
    plant = scene.station.plant
    pc = plant.GetMyMutableContextFromRoot(context)
    apply_posture(scene.model, pc, posture(scene.model, "balancing"), _X_start(start))
    simulator = Simulator(diagram, context)
    simulator.Initialize()
    fctx = scene.follower.GetMyMutableContextFromRoot(context)
    updates = sorted(map_updates, key=lambda u: u[0])
    ex = Execution(world.name, False, "", float(plan.cost), 0.0, math.nan, math.nan, 0, paths=[path])
    timeout = timeout_factor * plan.cost + 10.0
    trace = [_true_pose(scene, context)]
    sim_wall = 0.0
    if meshcat is not None:
        _draw_path(meshcat, "plan/0", path, (0.1, 0.4, 0.9, 1.0))
    while True:
        t = context.get_time()
        w0 = time.perf_counter()
        simulator.AdvanceTo(t + check_period)
        sim_wall += time.perf_counter() - w0
        t = context.get_time()
        trace.append(_true_pose(scene, context))
        st = scene.follower.status(fctx)
        s = diagram.GetOutputPort("planar_state").Eval(context)
        sp = diagram.GetOutputPort("pitch_setpoint").Eval(context)
        if abs(s[1] - sp[0]) > FALL_PITCH:
            ex.reason = f"the robot fell at t = {t:.2f} s"
            break
        touched = _touching(scene, context)
        if touched:
            ex.reason = f"the robot touched {', '.join(touched)} at t = {t:.2f} s"
            break
        if st.done:
            break
        if t > timeout:
            ex.reason = f"timed out at t = {t:.1f} s (planned {plan.cost:.1f} s)"
            break
        why = ""
        while updates and updates[0][0] <= t:
            current = updates.pop(0)[1]
            if _path_blocked(current, st.path, st.index):
                why = f"the map changed under the path at t = {t:.2f} s"
        if not why and st.cross_track > replan_error:
            why = f"cross-track error {st.cross_track:.2f} m > {replan_error} m at t = {t:.2f} s"
        if why:
            if ex.replans >= max_replans:
                ex.reason = f"gave up after {max_replans} re-plans ({why})"
                break
            w0 = time.perf_counter()
            new = plan_lattice(current, st.pose, goal)
            plan_wall += time.perf_counter() - w0
            if not new.found:
                ex.reason = f"no plan from the estimate {tuple(round(v, 2) for v in st.pose)} ({why})"
                break
            path = plan_path_xy(current, new)
            scene.follower.set_path(fctx, path)
            ex.replans += 1
            ex.replan_reasons.append(why)
            ex.paths.append(path)
            if meshcat is not None:
                _draw_path(meshcat, f"plan/{ex.replans}", path, (0.9, 0.5, 0.1, 1.0))
    st = scene.follower.status(fctx)
    x, y, _ = trace[-1]
    ex.final_error = float(math.hypot(x - goal[0], y - goal[1]))
    ex.estimate_error = float(math.hypot(x - st.pose[0], y - st.pose[1]))
    ex.executed_time = float(st.t_done if st.done else context.get_time())
    ex.max_cross_track = float(st.max_cross_track)
    if not ex.reason and ex.final_error > goal_tol:
        ex.reason = f"ended {ex.final_error:.2f} m from the goal (> {goal_tol} m)"
    ex.reached = not ex.reason
    ex.plan_wall_s, ex.sim_wall_s = plan_wall, sim_wall
    ex.trace = np.array(trace)
    if meshcat is not None:
        _draw_path(meshcat, "driven", ex.trace[:, :2], (0.1, 0.7, 0.2, 1.0))
    return ex


def _draw_path(meshcat, name: str, xy: np.ndarray, rgba) -> None:
    from pydrake.geometry import Rgba

    pts = np.vstack([xy[:, 0], xy[:, 1], np.full(len(xy), 0.02)])
    meshcat.SetLine(f"/paths/{name}", pts, 3.0, Rgba(*rgba))
