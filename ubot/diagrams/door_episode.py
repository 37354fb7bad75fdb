"""The door domain in physics (Sec. 6.5): the belief planner drives the simulated robot,
and the door's state comes from its head camera.  The thesis puts the door into scenario 3;
the map here is our smaller two-room stand-in (balancing only), see
:func:`~ubot.navigation.scenarios.door_world`.

:func:`physical_door_episode` runs Sec. 6.5's loop on the map of
:func:`~ubot.navigation.scenarios.door_world` (two rooms, a door between them, a corridor
round; its topological map :func:`~ubot.navigation.env_atg.two_rooms_door_map`):

1. the ATG planner (:class:`~ubot.navigation.env_atg.NavigationPlanner`, expectimax over
   the environment ATGs, one per door state, prior ``p_open``) picks an action from the
   belief;
2. ``goto:<place>`` is driven in the contact simulation by
   :func:`~ubot.diagrams.mobility.execute_plan` (lattice A*, pure pursuit, re-planning),
   the robot's state handed on from the last drive.  The robot plans on its own map: the
   door shut, except on the one road through the door, which it only takes when it
   believes the door open; the plant has the world's true door.  Arriving where the door
   is seen, it turns to face the door;
3. the observation: the place (from the robot's own odometry), and where the door is seen,
   the door's state from one rendered depth frame (:func:`look_at_door`,
   :func:`~ubot.perception.door.classify_door`): never from the world's truth.  Undecided
   frames give no aspect, and the belief then takes none;
4. the belief's process and observation updates (Eq. 4.6-4.7), until the robot is at B
   balancing and believes so.

A fall, a touch, a failed drive or a plan to a closed door end the episode with the reason.
The total time is the drives' simulated time plus the planner's wall time.
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass, field

import numpy as np
from pydrake.math import RigidTransform, RotationMatrix

from ..belief.belief import observation_update, process_update
from ..navigation.env_atg import BAL, NavigationPlanner, compile_environment, start_belief, two_rooms_door_map
from ..navigation.scenarios import DOOR_PLACES, door_leaf, door_world
from ..perception.door import DoorLeaf, DoorView, classify_door
from .map_geometry import map_boxes
from .mobility import Execution, base_pose, execute_plan
from .station import MakeUbotStation, RobotConfig, StationConfig

__all__ = ["DoorStep", "DoorEpisode", "look_at_door", "physical_door_episode", "episode_execution"]


@dataclass
class DoorStep:
    action: str
    planning_s: float  # [s] wall: the planner's decision
    executed_s: float  # [s] simulated: the drive
    place: str  # where the robot believes it arrived
    observation: str  # the aspect key the belief took ("" when none)
    view: DoorView | None  # the camera's verdict where the door is seen
    p_open: float  # belief that the door is open, after the observation


@dataclass
class DoorEpisode:
    door_open: bool  # the world's door (the robot does not know it)
    reached: bool
    reason: str  # "" when the robot reached B
    steps: list = field(default_factory=list)
    executions: list = field(default_factory=list)  # the drives (mobility.Execution)
    next_action: str = ""  # what the planner would do next, when max_actions ended the episode

    @property
    def decisions(self) -> list[str]:
        return [s.action for s in self.steps]

    @property
    def sim_time_s(self) -> float:
        return float(sum(s.executed_s for s in self.steps))

    @property
    def planning_s(self) -> float:
        return float(sum(s.planning_s for s in self.steps))

    @property
    def total_time_s(self) -> float:
        """Simulated driving plus planning (wall)."""
        return self.sim_time_s + self.planning_s

    @property
    def camera_views(self) -> list[DoorView]:
        return [s.view for s in self.steps if s.view is not None]


def _leaf(height: float) -> DoorLeaf:
    x0, x1, y0, y1 = door_leaf()
    return DoorLeaf(x0, x1, y0, y1, height)


def look_at_door(world, state: np.ndarray, estimate, wall_height: float = 0.5, seed: int = 0) -> DoorView:
    """Render one head-camera depth frame of the robot at ``state`` in ``world`` (the plant's
    geometry, with its true door) and classify the door from the pose the robot believes,
    ``estimate`` = (x, y, yaw): the camera's pose relative to the base comes from the joint
    encoders (kinematics), the base's planar pose from the estimate."""
    station = MakeUbotStation(StationConfig(robots=[RobotConfig("ubot6", name="ubot")],
                                            obstacles=map_boxes(world, wall_height=wall_height),
                                            obstacles_on_welded_body=True, camera=True, camera_seed=seed))
    context = station.diagram.CreateDefaultContext()
    plant, model = station.plant, station.models["ubot"]
    pc = plant.GetMyMutableContextFromRoot(context)
    plant.SetPositionsAndVelocities(pc, model.instance, np.asarray(state, dtype=float))
    depth = np.array(station.diagram.GetOutputPort("ubot.camera_depth").Eval(context).data)[:, :, 0]
    X_WC = station.diagram.GetOutputPort("ubot.camera_pose").Eval(context)
    x, y, yaw = base_pose(plant, pc, model)
    # true planar pose -> believed: rotate about the base by the heading error, move to the estimate
    X_fix = (RigidTransform([estimate[0], estimate[1], 0.0]) @
             RigidTransform(RotationMatrix.MakeZRotation(float(estimate[2]) - yaw), [0.0, 0.0, 0.0]) @
             RigidTransform([-x, -y, 0.0]))
    X_WC = X_WC if isinstance(X_WC, RigidTransform) else RigidTransform(X_WC)
    return classify_door(depth, X_fix @ X_WC, _leaf(wall_height))


def _p_open(model, belief) -> float:
    return float(sum(belief[model.nodes_of(o)].sum() for o, name in enumerate(model.objects) if name.endswith("open")))


def physical_door_episode(door_open: bool, p_open: float = 0.5, max_actions: int = 8, progress=None,
                          seed: int = 0) -> DoorEpisode:
    """Sec. 6.5's door episode in the contact simulation (module docstring).  ``progress(step)``
    is called after every action."""
    topo = two_rooms_door_map(p_open)
    model, task, prior = compile_environment(topo, "B")
    planner = NavigationPlanner(model, task)
    truth, shut = door_world(door_open), door_world(False)
    through_door = {(r.a, r.b) for r in topo.roads if r.door} | {(r.b, r.a) for r in topo.roads if r.door}
    seen = {p for d in topo.doors for p in d.seen_from}
    door_xy = (door_leaf()[0], 0.5 * (door_leaf()[2] + door_leaf()[3]))
    place = "A"
    belief = observation_update(model, start_belief(model, prior, place), f"{place}/{BAL}")
    estimate, state = (*DOOR_PLACES[place], 0.0), None
    ep = DoorEpisode(door_open, False, "")
    for _ in range(max_actions):
        if place == "B" and task.succeeded([belief], 0.99):
            ep.reached = True
            return ep
        w0 = time.perf_counter()
        decision = planner.plan(belief)
        planning = time.perf_counter() - w0
        action = decision.action
        target = action.split(":", 1)[1] if action.startswith("goto:") else None
        if target is None:
            ep.reason = f"the planner chose {action}, which this map does not offer"
            return ep
        known = door_world(True) if (place, target) in through_door else shut
        goal = DOOR_PLACES[target]
        face = math.atan2(door_xy[1] - goal[1], door_xy[0] - goal[0]) if target in seen else None
        try:
            ex: Execution = execute_plan(truth, estimate, goal, known_map=known, initial_state=state, final_yaw=face)
        except (ValueError, NotImplementedError) as e:
            ep.reason = f"{action}: {e}"
            return ep
        ep.executions.append(ex)
        if not ex.reached:
            ep.steps.append(DoorStep(action, planning, ex.executed_time, place, "", None, _p_open(model, belief)))
            ep.reason = f"{action}: {ex.reason}"
            return ep
        state, estimate, place = ex.final_state, ex.final_estimate, target
        belief = process_update(model, belief, model.actions.index(action))
        view = look_at_door(truth, state, estimate, seed=seed) if place in seen else None
        key = f"{place}/{BAL}"
        if view is not None:
            key = "" if view.state is None else key + f"/door1:{view.state}"
        if key:
            belief = observation_update(model, belief, key)
        step = DoorStep(action, planning, ex.executed_time, place, key, view, _p_open(model, belief))
        ep.steps.append(step)
        if progress is not None:
            progress(step)
    if place == "B" and task.succeeded([belief], 0.99):
        ep.reached = True
    else:
        ep.reason = f"not at B after {max_actions} action{'' if max_actions == 1 else 's'}"
        ep.next_action = planner.plan(belief).action
    return ep


def episode_execution(ep: DoorEpisode) -> Execution:
    """The episode's drives as one :class:`Execution` (frames on one clock, every path, the
    whole trace), for :func:`~ubot.diagrams.mobility.replay`."""
    world = door_world(ep.door_open)
    out = Execution(world.name, ep.reached, ep.reason, 0.0, ep.sim_time_s, math.nan, math.nan,
                    sum(ex.replans for ex in ep.executions))
    t0, traces = 0.0, []
    for ex in ep.executions:
        out.frames.extend((t0 + t, q) for t, q in ex.frames)
        out.paths.extend(ex.paths)
        if ex.trace is not None and len(ex.trace):
            traces.append(ex.trace)
        t0 += ex.executed_time
    out.trace = np.concatenate(traces) if traces else None
    return out
