"""Plans executed: uBot-6 drives a lattice A* plan through the map's walls, balancing and
prone (issue 15, Ch. 6, Fig. 6.1).

The planner's map is the plant's geometry (its walls and overhangs as welded boxes,
:mod:`.map_geometry`).  ``execute_plan`` plans with :func:`ubot.navigation.astar.plan_lattice`,
splits the plan into balancing pieces and prone crossings (:func:`split_plan`) and runs
each in the contact simulation, handing the robot's state from one diagram to the next:

* **balancing** (``MakeMobilityScene``)::

      station -> BalanceEstimator -> PathFollower (dead reckoning + pure pursuit) -> LqrBalancer -> wheels

  advanced in ``check_period`` steps; between them the run ends on a fall (pitch error
  beyond ``FALL_PITCH``), a touch (a robot geometry against a ``wall_``/``overhang_`` box,
  from a :class:`~.postures.ContactMonitor` sampling at 100 Hz) or a timeout (``timeout_factor`` x the planned time + 10 s); map updates ``(t, World)`` (what a
  perception system would report) are applied, and the robot re-plans from its pose
  estimate when the rest of its path crosses an obstacle of the new map or the
  cross-track error passes ``replan_error`` (0.15 m; the planner's balancing footprint
  keeps 0.07 m beyond the plant's own 0.38 m).  A piece before a prone crossing ends
  turned in place to face along it.
* **prone crossing** (:mod:`.postures`): Table 3.3's transitions down to the 4-point
  elbow stance at the plan's transition cell D, a scoot, and the transitions back up at U.
  The lattice treats transitions as in place; our transitions roll the base back 0.85 m
  going down and forward 0.86 m going up (the hands stay where they land), so the scoot
  covers the path plus the difference, and the robot stands up at U.  A straight crossing
  (every prone state within 0.12 m of the chord D-U) scoots as one more supervisor step; a
  curved one (S2, S3: round the hallway's bend) scoots along the plan's prone path in its
  own diagram (:mod:`.prone_path`: pure pursuit on wheel odometry through the Jacobian
  steering of Sec. 3.3.2), from where going down left the base to D, along the path, and
  stops the transitions' forward travel short of U.  The transitions' times are the
  controllers' (:mod:`ubot.systems.supervisor`: speed-limited references, a governor,
  convergence).

The robot knows only its dead-reckoned pose (wheel odometry, through the prone crossing
too); the final error, the contacts and the falls are judged from the simulation's state.
Plans that start or end prone raise :class:`NotImplementedError` naming them.

The lattice's prone footprint is oriented (:mod:`ubot.navigation.world`: the measured
elbow, prone and hand stances, hands 1.19 m ahead of the axle, the arms steered into arcs,
the transitions' envelope).  With the former 0.55 m disc, S3's plan stood up with the
hands in the rubble; with the unsteered oriented footprint it scooted the jog and the left
hand, steered into the turn, touched the rubble at (6.97, 2.45); with the steered one and
S3's bend moved east (:data:`~ubot.navigation.scenarios.S3_BEND_SHIFT`) S3 is driven to its
goal.  A map without a plan makes ``execute_plan`` raise ``ValueError``.
"""

from __future__ import annotations

import functools
import math
import time
from dataclasses import dataclass, field

import numpy as np
from pydrake.math import RigidTransform, RotationMatrix
from pydrake.systems.analysis import Simulator
from pydrake.systems.framework import DiagramBuilder
from pydrake.systems.primitives import ConstantVectorSource, LogVectorOutput

from ..navigation.astar import LatticePlan, plan_lattice
from ..navigation.lattice import BALANCING, PRONE, TRANSITION_COST
from ..navigation.world import World
from ..plant.postures import apply_posture, posture
from ..systems.balancer import LqrBalancer
from ..systems.path_follower import PathFollower, PursuitParams
from .balancing import FALL_PITCH, AddBalanceSensing, ConnectWheelTorques
from .map_geometry import map_boxes
from .station import MakeUbotStation, RobotConfig, StationConfig, pd_targets

__all__ = ["MobilityScene", "MakeMobilityScene", "Execution", "SegmentResult", "execute_plan", "plan_path_xy",
           "split_plan", "replay", "base_pose", "REPLAN_ERROR"]

REPLAN_ERROR = 0.15  # m
FRAME_RATE = 30.0  # replay frames per simulated second


@dataclass
class MobilityScene:
    diagram: object
    station: object
    follower: PathFollower
    model: object
    world: World
    start: tuple
    logger: object
    state_logger: object = None  # the robot's [q; v] at FRAME_RATE, for replays
    monitor: object = None  # ContactMonitor: robot geometries on the map's boxes, at 100 Hz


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
                      params: PursuitParams = PursuitParams(), final_yaw: float | None = None) -> MobilityScene:
    boxes = map_boxes(world)
    station = MakeUbotStation(StationConfig(robots=[RobotConfig("ubot6", name="ubot")], obstacles=boxes,
                                            obstacles_on_welded_body=True), meshcat)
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
    follower = builder.AddNamedSystem("follower", PathFollower(path_xy, start, params, final_yaw=final_yaw))
    builder.Connect(estimator.GetOutputPort("planar_state"), follower.GetInputPort("planar_state"))
    builder.Connect(follower.GetOutputPort("command"), controller.GetInputPort("command"))
    ConnectWheelTorques(builder, station, "ubot", controller.GetOutputPort("wheel_torque"))
    hold = builder.AddNamedSystem("arm_hold", ConstantVectorSource(pd_targets(model, scratch)))
    builder.Connect(hold.get_output_port(), sd.GetInputPort("ubot.desired_state"))
    builder.ExportOutput(estimator.GetOutputPort("planar_state"), "planar_state")
    builder.ExportOutput(compensator.GetOutputPort("pitch_setpoint"), "pitch_setpoint")
    builder.ExportOutput(sd.GetOutputPort("contact_results"), "contact_results")
    from .postures import ContactMonitor

    monitor = builder.AddNamedSystem("contact_monitor", ContactMonitor(
        plant, station.scene_graph, model.instance, {b.name for b in boxes}))
    builder.Connect(sd.GetOutputPort("contact_results"), monitor.GetInputPort("contact_results"))
    logger = LogVectorOutput(follower.GetOutputPort("pose_estimate"), builder, 0.1)
    state_logger = LogVectorOutput(sd.GetOutputPort("ubot.state"), builder, 1.0 / FRAME_RATE)
    diagram = builder.Build()
    diagram.set_name("mobility_scene")
    return MobilityScene(diagram, station, follower, model, world, tuple(start), logger, state_logger, monitor)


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
    segments: list = field(default_factory=list)  # SegmentResult per piece driven
    frames: list = field(default_factory=list)  # (t, robot positions q) for replays, ~FRAME_RATE per second
    final_state: np.ndarray | None = None  # the robot's [q; v] at the end (to hand on to the next run)
    final_estimate: tuple | None = None  # the dead-reckoned (x, y, yaw) at the end

    @property
    def time_ratio(self) -> float:
        return self.executed_time / self.planned_time if self.planned_time > 0 else math.nan

    @property
    def real_time_factor(self) -> float:
        return self.executed_time / self.sim_wall_s if self.sim_wall_s > 0 else math.nan


def base_pose(plant, plant_context, model) -> tuple[float, float, float]:
    """The base's true (x, y, heading): the base frame sits on the axle (Sec. 3.1)."""
    X = plant.EvalBodyPoseInWorld(plant_context, model.base)
    fwd = X.rotation().matrix()[:, 0]
    return float(X.translation()[0]), float(X.translation()[1]), float(math.atan2(fwd[1], fwd[0]))


def _true_pose(scene: MobilityScene, context) -> tuple[float, float, float]:
    plant = scene.station.plant
    return base_pose(plant, plant.GetMyContextFromRoot(context), scene.model)


def _touching(scene: MobilityScene, context, since: float) -> list[str]:
    """Robot geometries the contact monitor saw on an obstacle box after ``since`` [s]."""
    hit = set()
    for t, _, obstacle in reversed(scene.monitor.samples(scene.monitor.GetMyContextFromRoot(context))):
        if t <= since:
            break
        hit |= obstacle
    return sorted(hit)


def _path_blocked(world: World, path_xy: np.ndarray, from_index: int) -> bool:
    occ = world.obstacles("balancing")
    ny, nx = occ.shape
    for x, y in path_xy[from_index:]:
        ix, iy = world.cell(float(x), float(y))
        if not (0 <= ix < nx and 0 <= iy < ny) or occ[iy, ix]:
            return True
    return False


@dataclass
class SegmentResult:
    """One piece of an executed plan: a balancing drive or a prone crossing (down, scoot, up)."""
    kind: str  # "balancing" or "prone crossing"
    planned_time: float  # [s] the plan's cost of the piece (Table 6.1)
    executed_time: float  # [s] simulated
    start: tuple  # true (x, y, yaw) at its start
    end: tuple
    note: str = ""
    planned_cells: tuple = ()  # prone crossing: the plan's (x, y) of going down and of getting up


@dataclass
class _Piece:
    kind: str
    states: list  # the plan's lattice states of the piece
    planned_time: float


def split_plan(world: World, plan: LatticePlan) -> list[_Piece]:
    """The plan as balancing pieces and prone crossings (each with its two transitions)."""
    pieces: list[_Piece] = []
    k = 0
    st, mv = plan.states, plan.moves
    while k < len(st):
        p = st[k][0]
        j = k
        cost = 0.0
        while j + 1 < len(st) and st[j + 1][0] == p:
            cost += mv[j].cost
            j += 1
        if p == BALANCING:
            pieces.append(_Piece("balancing", st[k:j + 1], cost))
        else:
            if k == 0 or j == len(st) - 1:
                raise NotImplementedError(f"map '{world.name}': the plan starts or ends prone; only prone "
                                          "crossings between two balancing pieces are executed")
            down, up = TRANSITION_COST[(BALANCING, PRONE)], TRANSITION_COST[(PRONE, BALANCING)]
            pieces.append(_Piece("prone crossing", st[k:j + 1], cost + down + up))
        k = j + 1
    return pieces


@dataclass(frozen=True)
class _Crossing:
    """Where a prone crossing goes down (D) and up (U), its path, the heading it leaves D
    with, and whether it is straight (every prone state within ``tol`` of the chord D-U)."""
    D: np.ndarray
    U: np.ndarray
    path: np.ndarray  # (N, 2) the plan's prone states [m]
    heading: float  # [rad] at D
    straight: bool


def _crossing(world: World, piece: _Piece, tol: float = 0.12) -> _Crossing:
    pts = np.array([world.point(x, y) for _, x, y, _ in piece.states], dtype=float)
    pts = pts[np.concatenate([[True], np.linalg.norm(np.diff(pts, axis=0), axis=1) > 1e-9])]
    D, U = pts[0], pts[-1]
    d = U - D
    L = float(np.linalg.norm(d))
    if L < 1e-9 or len(pts) < 2:
        raise NotImplementedError(f"map '{world.name}': a prone crossing of zero length at ({D[0]:.2f}, {D[1]:.2f})")
    n = np.array([-d[1], d[0]]) / L
    off = float(np.max(np.abs((pts - D) @ n)))
    first = pts[min(2, len(pts) - 1)] - D  # the plan's heading as it leaves D (a cell or two on)
    return _Crossing(D, U, pts, math.atan2(first[1], first[0]) if off > tol else math.atan2(d[1], d[0]), off <= tol)


@functools.lru_cache(maxsize=1)
def _transition_travel() -> tuple[float, float]:
    """[m] how far Table 3.3's transitions roll the base back going down and forward going up."""
    from ..plant.build import make_plant
    from ..systems.transitions import TransitionLibrary, rolled_distance

    lib = TransitionLibrary(make_plant("ubot6")[2], None)
    return (-rolled_distance(lib, _down_steps(lib)), rolled_distance(lib, _up_steps(lib)))


def _down_steps(lib) -> list:
    return [lib.plan("balancing", "four_point_hand"), lib.plan("four_point_hand", "prone"),
            lib.plan("prone", "four_point_elbow")]


def _up_steps(lib) -> list:
    return [lib.plan("four_point_elbow", "prone"), lib.plan("prone", "four_point_hand"),
            lib.plan("four_point_hand", "balancing")]


def _check_crossing(world: World, piece: _Piece) -> _Crossing:
    """:func:`_crossing`, refusing (``NotImplementedError``, naming it) a crossing too short
    for the transitions' own travel, before anything is simulated."""
    cr = _crossing(world, piece)
    back, forward = _transition_travel()
    if cr.straight:
        if float(np.linalg.norm(cr.U - cr.D)) + back - forward <= 0.05:
            raise NotImplementedError(f"map '{world.name}': a prone crossing of {np.linalg.norm(cr.U - cr.D):.2f} m "
                                      f"is shorter than the transitions' own travel ({back:.2f} m back, "
                                      f"{forward:.2f} m forward)")
    else:
        _cut_end(cr.path, max(forward - back, 0.0))
    return cr


def _cut_end(path: np.ndarray, length: float) -> np.ndarray:
    """``path`` without its last ``length`` metres (arc length)."""
    seg = np.linalg.norm(np.diff(path, axis=0), axis=1)
    s = np.concatenate([[0.0], np.cumsum(seg)])
    end = s[-1] - length
    if end <= 0:
        raise NotImplementedError(f"a prone path of {s[-1]:.2f} m is shorter than the {length:.2f} m the transitions "
                                  "up travel")
    k = int(np.searchsorted(s, end))
    a = (end - s[k - 1]) / max(seg[k - 1], 1e-12)
    return np.vstack([path[:k], path[k - 1] + a * (path[k] - path[k - 1])])


def execute_plan(world: World, start: tuple[float, float, float], goal: tuple[float, float], *,
                 known_map: World | None = None, map_updates: list[tuple[float, World]] = (),
                 replan_error: float = REPLAN_ERROR,
                 check_period: float = 0.25, timeout_factor: float = 2.5, goal_tol: float = 0.2,
                 params: PursuitParams = PursuitParams(), meshcat=None, max_replans: int = 10,
                 progress=None, initial_state: np.ndarray | None = None,
                 final_yaw: float | None = None) -> Execution:
    """Plan and drive the plan in the contact simulation (module docstring).  ``world`` is
    the plant's geometry (the truth), ``known_map`` the robot's first map (default: the
    truth), ``map_updates`` the later maps it is told of; the robot plans on what it knows.
    ``start`` is where the robot believes it is; ``initial_state`` its true ``[q; v]`` (default:
    balancing at ``start``), e.g. an earlier run's ``final_state``.  ``final_yaw`` [rad]: the
    heading to turn to at the goal (default: none).  ``progress(segment_result)`` is called
    after each piece."""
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
    pieces = split_plan(current, plan)
    for p in pieces:  # refuse what cannot be driven before anything is simulated
        if p.kind == "prone crossing":
            _check_crossing(current, p)
    for t_u, m in map_updates:
        if m.shape != world.shape or m.resolution != world.resolution or not math.isfinite(t_u):
            raise ValueError(f"map update '{m.name}' at t = {t_u}: {m.shape} at {m.resolution} m does not match the "
                             f"world '{world.name}' {world.shape} at {world.resolution} m (or t is not finite)")
    run = _Run(world, current, sorted(map_updates, key=lambda u: u[0]), goal, replan_error, check_period,
               params, meshcat, max_replans, progress)
    run.plan_wall = plan_wall
    run.ex = Execution(world.name, False, "", float(plan.cost), 0.0, math.nan, math.nan, 0)
    timeout = timeout_factor * plan.cost + 10.0
    estimate = tuple(float(v) for v in start)
    state = None if initial_state is None else np.asarray(initial_state, dtype=float)
    k = 0
    while k < len(pieces) and not run.ex.reason:
        piece = pieces[k]
        if piece.kind == "balancing":
            nxt = pieces[k + 1] if k + 1 < len(pieces) else None
            turn_to = final_yaw if nxt is None else None
            if nxt is not None:
                turn_to = _crossing(run.map, nxt).heading
            path = np.array([run.map.point(x, y) for _, x, y, _ in piece.states], dtype=float)
            keep = np.concatenate([[True], np.linalg.norm(np.diff(path, axis=0), axis=1) > 1e-9])
            state, estimate, new_plan = run.drive(path[keep], piece, estimate, state, turn_to, timeout)
            if new_plan is not None:
                pieces, k = split_plan(run.map, new_plan), 0
                continue
            if run.to_goal:  # re-planned to the goal without transitions: nothing of the old plan is left
                break
        else:
            state, estimate = run.cross_prone(piece, estimate, state)
        k += 1
    ex = run.ex
    x, y, _ = run.trace[-1]
    ex.final_error = float(math.hypot(x - goal[0], y - goal[1]))
    ex.estimate_error = float(math.hypot(x - estimate[0], y - estimate[1]))
    ex.executed_time = run.t
    if not ex.reason and ex.final_error > goal_tol:
        ex.reason = f"ended {ex.final_error:.2f} m from the goal (> {goal_tol} m)"
    ex.reached = not ex.reason
    ex.plan_wall_s, ex.sim_wall_s = run.plan_wall, run.sim_wall
    ex.trace = np.array(run.trace)
    ex.final_state, ex.final_estimate = state, estimate
    if meshcat is not None:
        _draw_path(meshcat, "driven", ex.trace[:, :2], (0.1, 0.7, 0.2, 1.0))
    return ex


class _Run:
    """The executive's state across pieces: simulated time, map, trace, result."""

    def __init__(self, world, current, updates, goal, replan_error, check_period, params, meshcat, max_replans,
                 progress):
        self.world, self.map, self.updates, self.goal = world, current, updates, goal
        self.replan_error, self.check_period, self.params = replan_error, check_period, params
        self.meshcat, self.max_replans, self.progress = meshcat, max_replans, progress
        self.t = 0.0  # simulated time so far [s]
        self.sim_wall = 0.0
        self.plan_wall = 0.0
        self.trace: list = []
        self.ex: Execution | None = None
        self.to_goal = False  # the last drive re-planned a path to the goal

    def _segment(self, kind, planned, t_start, start_pose, note="", cells=()) -> None:
        seg = SegmentResult(kind, planned, self.t - t_start, start_pose, tuple(self.trace[-1]), note, cells)
        self.ex.segments.append(seg)
        if self.progress is not None:
            self.progress(seg)

    def drive(self, path, piece, estimate, state, final_yaw, timeout):
        """Balance along ``path``; returns (final robot state, estimate, a new plan with
        transitions to switch to or None).  Sets ``ex.reason`` on a fall, touch or timeout."""
        ex = self.ex
        scene = MakeMobilityScene(self.world, estimate, path, self.meshcat, self.params, final_yaw=final_yaw)
        diagram = scene.diagram
        context = diagram.CreateDefaultContext()
        plant = scene.station.plant
        pc = plant.GetMyMutableContextFromRoot(context)
        if state is None:
            apply_posture(scene.model, pc, posture(scene.model, "balancing"), _X_start(estimate))
        else:
            plant.SetPositionsAndVelocities(pc, scene.model.instance, state)
        simulator = Simulator(diagram, context)
        simulator.Initialize()
        fctx = scene.follower.GetMyMutableContextFromRoot(context)
        ex.paths.append(path)
        if self.meshcat is not None:
            _draw_path(self.meshcat, f"plan/{len(ex.paths) - 1}", path, (0.1, 0.4, 0.9, 1.0))
        t_start, start_pose = self.t, _true_pose(scene, context)
        replans_before = ex.replans
        if not self.trace:
            self.trace.append(start_pose)
        new_plan = None
        planned = piece.planned_time
        self.to_goal = False
        while True:
            w0 = time.perf_counter()
            simulator.AdvanceTo(context.get_time() + self.check_period)
            self.sim_wall += time.perf_counter() - w0
            t = t_start + context.get_time()
            self.trace.append(_true_pose(scene, context))
            st = scene.follower.status(fctx)
            s = diagram.GetOutputPort("planar_state").Eval(context)
            sp = diagram.GetOutputPort("pitch_setpoint").Eval(context)
            if abs(s[1] - sp[0]) > FALL_PITCH:
                ex.reason = f"the robot fell at t = {t:.2f} s"
                break
            touched = _touching(scene, context, context.get_time() - self.check_period - 1e-9)
            if touched:
                ex.reason = f"the robot touched an obstacle ({', '.join(touched)}) by t = {t:.2f} s"
                break
            if st.done:
                break
            if t > timeout:
                ex.reason = f"timed out at t = {t:.1f} s (planned {ex.planned_time:.1f} s)"
                break
            why = ""
            while self.updates and self.updates[0][0] <= t:
                self.map = self.updates.pop(0)[1]
                if _path_blocked(self.map, st.path, st.index):
                    why = f"the map changed under the path at t = {t:.2f} s"
            if not why and st.cross_track > self.replan_error:
                why = f"cross-track error {st.cross_track:.2f} m > {self.replan_error} m at t = {t:.2f} s"
            if why:
                if ex.replans >= self.max_replans:
                    ex.reason = f"gave up after {self.max_replans} re-plans ({why})"
                    break
                w0 = time.perf_counter()
                here = tuple(round(v, 2) for v in st.pose)
                try:
                    plan = plan_lattice(self.map, st.pose, self.goal)
                    if plan.transitions:
                        for p in split_plan(self.map, plan):
                            if p.kind == "prone crossing":
                                _check_crossing(self.map, p)
                except (ValueError, NotImplementedError) as e:  # e.g. the estimate inside the dilated map
                    ex.reason = f"re-plan from the estimate {here} failed ({why}): {e}"
                    break
                finally:
                    self.plan_wall += time.perf_counter() - w0
                if not plan.found:
                    ex.reason = f"no plan from the estimate {here} ({why})"
                    break
                ex.replans += 1
                ex.replan_reasons.append(why)
                if plan.transitions:
                    new_plan = plan
                    break
                path = plan_path_xy(self.map, plan)
                scene.follower.set_path(fctx, path)
                self.to_goal = True  # this path ends at the goal: what the old plan had after this piece is void
                ex.paths.append(path)
                if self.meshcat is not None:
                    _draw_path(self.meshcat, f"plan/{len(ex.paths) - 1}", path, (0.9, 0.5, 0.1, 1.0))
        st = scene.follower.status(fctx)
        log = scene.state_logger.FindLog(context)
        nq = plant.num_positions(scene.model.instance)
        t_end = st.t_done if st.done else context.get_time()
        # frames up to the piece's end (the next piece's frames start there)
        ex.frames.extend((t_start + float(tk), log.data()[:nq, k].copy()) for k, tk in enumerate(log.sample_times())
                         if tk <= t_end + 1e-9)
        ex.max_cross_track = max(ex.max_cross_track, float(st.max_cross_track))
        self.t = t_start + (st.t_done if st.done else context.get_time())
        replans = ex.replans - replans_before
        self._segment("balancing", planned, t_start, start_pose,
                      f"{replans} re-plan(s), the last: {ex.replan_reasons[-1]}" if replans else "")
        return plant.GetPositionsAndVelocities(pc, scene.model.instance).copy(), tuple(st.pose), new_plan

    def cross_prone(self, piece, estimate, state):
        """Go down at D, scoot to U, get up (Table 3.3's transitions, Sec. 3.3.2).  A straight
        crossing runs as one posture run (its scoot a supervisor step); a curved one as the
        transitions down, the scoot along the plan's prone path in its own diagram
        (:mod:`.prone_path`: pure pursuit and the Jacobian steering), and the transitions up."""
        from ..plant.build import make_plant
        from ..systems.transitions import TransitionLibrary

        cr = _check_crossing(self.map, piece)  # checked before the run too: cannot raise here
        D, U = cr.D, cr.U
        _, _, model = make_plant("ubot6")
        lib = TransitionLibrary(model, None)
        down, up = _down_steps(lib), _up_steps(lib)
        back, forward = _transition_travel()  # the base rolls back going down, forward going up
        start_pose, t_start = tuple(self.trace[-1]), self.t
        runs = []
        if cr.straight:
            distance = float(np.linalg.norm(U - D)) + back - forward
            state, estimate = self._posture_run(down + [lib.scoot(distance, label="scoot (planned prone path)")] + up,
                                                model, state, estimate, runs)
            how = f"scoot {distance:.2f} m straight"
        else:
            state, estimate = self._posture_run(down, model, state, estimate, runs)
            how = "-"
            if not self.ex.reason:
                # from where going down left the base (behind D) to D, then the plan's prone path, less what
                # the transitions up travel
                path = _cut_end(np.vstack([estimate[:2], cr.path]), forward)
                state, estimate, how = self._scoot_along(path, state, estimate)
            if not self.ex.reason:
                state, estimate = self._posture_run(up, model, state, estimate, runs)
        scheduled = sum(s.planned_duration for pr in runs for s in pr.steps if s.source != s.target)
        executed = sum(s.executed_duration for pr in runs for s in pr.steps if s.source != s.target)
        late = sum(s.timeouts for pr in runs for s in pr.steps)
        self._segment("prone crossing", piece.planned_time, t_start, start_pose,
                      f"down at ({D[0]:.2f}, {D[1]:.2f}), {how}, up at ({U[0]:.2f}, {U[1]:.2f}); "
                      f"the transitions {executed:.1f} s (design {scheduled:.1f} s)"
                      + (f"; {late} phase(s) ended unconverged after the supervisor's max_wait" if late else ""),
                      (tuple(map(float, D)), tuple(map(float, U))))
        return state, estimate

    def _posture_run(self, steps, model, state, estimate, runs):
        """Simulate posture steps from ``state``; frames, time, trace and the dead-reckoned
        estimate carried on (sets ``ex.reason`` on a failed step)."""
        from .postures import simulate_steps

        w0 = time.perf_counter()
        pr = simulate_steps("ubot6", steps, map_boxes(self.world), initial_state=state, stop_on_failure=True,
                            obstacles_on_welded_body=True)
        self.sim_wall += time.perf_counter() - w0
        runs.append(pr)
        t_start = self.t
        self.t += pr.end_time
        nq = model.plant.num_positions(model.instance)
        every = max(1, int(round((pr.t[1] - pr.t[0]) ** -1 / FRAME_RATE))) if len(pr.t) > 1 else 1
        self.ex.frames.extend((t_start + float(pr.t[k]), pr.robot_state[:nq, k].copy())
                              for k in range(0, len(pr.t), every))
        # dead reckoning from the balance estimator's log (travel x, heading psi)
        x, psi = pr.planar_state[0], pr.planar_state[2]
        X, Y, yaw = estimate
        yaw0 = yaw - psi[0]
        for k in range(1, len(x)):
            mid = yaw0 + 0.5 * (psi[k] + psi[k - 1])
            X, Y = X + (x[k] - x[k - 1]) * math.cos(mid), Y + (x[k] - x[k - 1]) * math.sin(mid)
        plant = model.plant
        ctx = plant.CreateDefaultContext()
        plant.SetPositionsAndVelocities(ctx, model.instance, pr.final_state)
        self.trace.append(base_pose(plant, ctx, model))
        problems = pr.failures()
        if problems and not self.ex.reason:
            self.ex.reason = "prone crossing failed: " + "; ".join(problems)
        return pr.final_state, (X, Y, yaw0 + psi[-1])

    def _scoot_along(self, path, state, estimate):
        """Scoot along ``path`` in the elbow stance (:func:`~.prone_path.MakeProneScene`) from
        ``state``; returns (state, estimate, a note).  Sets ``ex.reason`` on a touch or a timeout."""
        from .prone_path import PRONE_PURSUIT, MakeProneScene

        ex = self.ex
        scene = MakeProneScene(self.world, estimate, path, frame_rate=FRAME_RATE)
        context = scene.diagram.CreateDefaultContext()
        plant = scene.station.plant
        pc = plant.GetMyMutableContextFromRoot(context)
        plant.SetPositionsAndVelocities(pc, scene.model.instance, state)
        scene.diagram.GetInputPort("actuation").FixValue(context, np.zeros(plant.num_actuated_dofs(scene.model.instance)))
        simulator = Simulator(scene.diagram, context)
        simulator.Initialize()
        fctx = scene.follower.GetMyContextFromRoot(context)
        ex.paths.append(path)
        length = float(np.sum(np.linalg.norm(np.diff(path, axis=0), axis=1)))
        limit = 2.0 * length / PRONE_PURSUIT.speed + 5.0
        t_start = self.t
        stance = posture(scene.model, "four_point_elbow").contacts
        mctx = scene.monitor.GetMyContextFromRoot(context)
        seen = 0
        while True:
            w0 = time.perf_counter()
            simulator.AdvanceTo(context.get_time() + self.check_period)
            self.sim_wall += time.perf_counter() - w0
            self.trace.append(base_pose(plant, pc, scene.model))
            st = scene.follower.status(fctx)
            samples = scene.monitor.samples(mctx)
            new, seen = samples[seen:], len(samples)
            touched = sorted({g for _, _, hit in new for g in hit})
            lost = sorted({g for _, floor, _ in new for g in floor} - set(stance))
            when = f"t = {t_start + context.get_time():.2f} s"
            if touched:
                ex.reason = f"the robot touched an obstacle scooting ({', '.join(touched)}) by {when}"
                break
            if lost:
                ex.reason = f"the elbow stance was lost scooting ({', '.join(lost)} on the floor) by {when}"
                break
            if st.done:
                break
            if context.get_time() > limit:
                ex.reason = f"the scoot timed out at t = {t_start + context.get_time():.1f} s"
                break
        log = scene.state_logger.FindLog(context)
        nq = plant.num_positions(scene.model.instance)
        ex.frames.extend((t_start + float(tk), log.data()[:nq, k].copy()) for k, tk in enumerate(log.sample_times()))
        ex.max_cross_track = max(ex.max_cross_track, float(st.max_cross_track))
        self.t = t_start + context.get_time()
        note = (f"scoot {length:.2f} m along the plan's curved prone path in {context.get_time():.1f} s "
                f"(cross-track at most {st.max_cross_track:.2f} m)")
        return plant.GetPositionsAndVelocities(pc, scene.model.instance).copy(), tuple(st.pose), note


def replay(meshcat, world: World, ex: Execution) -> None:
    """Publish ``ex`` as one MeshCat recording: the map's boxes, the robot at every frame of
    every piece (the pieces ran in separate diagrams), the plans (blue, re-plans orange)
    and the driven trace (green)."""
    station = MakeUbotStation(StationConfig(robots=[RobotConfig("ubot6", name="ubot")], obstacles=map_boxes(world),
                                            sensors=False, obstacles_on_welded_body=True), meshcat)
    vis = station.visualizer
    context = station.diagram.CreateDefaultContext()
    plant, model = station.plant, station.models["ubot"]
    pc = plant.GetMyMutableContextFromRoot(context)
    vctx = vis.GetMyContextFromRoot(context)
    vis.StartRecording(set_transforms_while_recording=False)
    for t, q in ex.frames:
        context.SetTime(t)
        plant.SetPositions(pc, model.instance, q)
        vis.ForcedPublish(vctx)
    vis.StopRecording()
    vis.PublishRecording()
    for k, path in enumerate(ex.paths):
        _draw_path(meshcat, f"plan/{k}", path, (0.1, 0.4, 0.9, 1.0) if k == 0 else (0.9, 0.5, 0.1, 1.0))
    if ex.trace is not None:
        _draw_path(meshcat, "driven", ex.trace[:, :2], (0.1, 0.7, 0.2, 1.0))


def _draw_path(meshcat, name: str, xy: np.ndarray, rgba) -> None:
    from pydrake.geometry import Rgba

    pts = np.vstack([xy[:, 0], xy[:, 1], np.full(len(xy), 0.02)])
    meshcat.SetLine(f"/paths/{name}", pts, 3.0, Rgba(*rgba))
