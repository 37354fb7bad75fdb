"""Fig. 6.1: uBot-6 changes posture to get past an obstacle ("scoot under the table").

Balancing in front of a table whose top is 50 cm high (too low to pass on two wheels:
uBot-6 stands 88 cm), the robot goes balancing -> 4-point (hand) -> prone -> 4-point
(elbow) through Table 3.3's transitions (the thesis: 19.05 s; ours take what their
controllers take, :mod:`ubot.systems.supervisor`), prone-scoots under the table at the
thesis's scooting speed (0.625 m/s, Sec. 3.3.4), and on the far side goes back up:
4-point (elbow) -> prone -> 4-point (hand) -> balancing (the thesis: 18.32 s).

The table is placed from the plan's own kinematics: its near edge clears everything the
robot sweeps while it gets down, and the scoot ends with the robot's rear past the far
edge.  :func:`run_under_the_table` fails loudly (``UnderTableFailure``) if the robot
falls (a body other than the postures' supports touches the floor), misses a posture,
or touches the table.
"""

from __future__ import annotations

from dataclasses import dataclass

from ..plant.build import UbotModel
from ..plant.postures import posture
from ..systems.transitions import Transition, TransitionLibrary, rolled_distance
from .postures import PostureRun, simulate_steps, table_obstacles

__all__ = ["TABLE_HEIGHT", "UnderTableFailure", "UnderTablePlan", "under_the_table_plan", "run_under_the_table"]

TABLE_HEIGHT = 0.50  # [m], the 50 cm box obstacle
TABLE_DEPTH = 0.80
TABLE_WIDTH = 1.20
#: Clearance [m] planned between the robot and the table: at the near edge while getting
#: down (beyond the static estimate of the robot's reach: the balancer rolls forward a
#: little as it leans onto the hands), and behind the far edge at the end of the scoot.
NEAR_MARGIN = 0.25
MARGIN = 0.15


class UnderTableFailure(RuntimeError):
    """The robot fell, missed a posture or touched the table."""


@dataclass
class UnderTablePlan:
    steps: list[Transition]
    table_near_edge: float  # [m] world x
    scoot_distance: float  # [m]
    obstacles: list


def _front(model: UbotModel, scene_graph, pitch: float, joints: dict, axle_x: float) -> float:
    """World x [m] of the robot's foremost collision geometry in a configuration."""
    from pydrake.math import RigidTransform, RotationMatrix

    from ..plant.measure import world_aabb

    ctx = model.plant.CreateDefaultContext()
    model.plant.SetFreeBodyPose(ctx, model.base, RigidTransform(RotationMatrix.MakeYRotation(pitch),
                                                                [axle_x, 0.0, model.layout.wheel_radius]))
    model.set_joint_positions(ctx, joints)
    return float(world_aabb(model, scene_graph, ctx, "collision")[1][0])


def under_the_table_plan(model: UbotModel, scene_graph, body_height: float | None = None,
                         table_height: float = TABLE_HEIGHT) -> UnderTablePlan:
    """The Fig. 6.1 steps for ``model`` (whose plant's ``scene_graph`` is given) and the table."""
    lib = TransitionLibrary(model, body_height)
    down = [lib.plan("balancing", "four_point_hand"), lib.plan("four_point_hand", "prone"),
            lib.plan("prone", "four_point_elbow")]
    up = [lib.plan("four_point_elbow", "prone"), lib.plan("prone", "four_point_hand"),
          lib.plan("four_point_hand", "balancing")]
    r = model.layout.wheel_radius

    # The robot reaches furthest forward while getting down either with its arms out
    # (reach and touch-down while balancing) or leaning over its hands (4-point hand).
    reach_q, reach_pitch = lib.reach_pose()
    touch = down[0].notes["touch_pitch"]
    hand = posture(model, "four_point_hand")
    front = max(_front(model, scene_graph, reach_pitch, reach_q, 0.0),
                _front(model, scene_graph, touch, reach_q, 0.0),
                _front(model, scene_graph, hand.base_pitch, hand.joints, rolled_distance(lib, down[:1])))
    near = front + NEAR_MARGIN
    axle = rolled_distance(lib, down)
    distance = (near + TABLE_DEPTH + MARGIN + r) - axle  # the base wheels are the rear when scooting
    scoot = lib.scoot(distance, label="scoot under the table")
    return UnderTablePlan(down + [scoot] + up, near, distance,
                          table_obstacles(near, TABLE_DEPTH, TABLE_WIDTH, table_height))


def run_under_the_table(meshcat=None, record: bool = False, progress=None,
                        table_height: float = TABLE_HEIGHT) -> tuple[UnderTablePlan, PostureRun]:
    """Simulate the plan for uBot-6; raises :class:`UnderTableFailure` at the first
    failing step.  ``table_height`` [m] is the top's height (the issue's 0.50 m)."""
    from ..plant.build import make_plant

    _, scene_graph, model = make_plant("ubot6")
    plan = under_the_table_plan(model, scene_graph, table_height=table_height)
    run = simulate_steps("ubot6", plan.steps, plan.obstacles, meshcat=meshcat, record=record, progress=progress,
                         stop_on_failure=True)
    problems = run.failures()
    if problems:
        raise UnderTableFailure("scoot under the table FAILED:\n  " + "\n  ".join(problems))
    return plan, run
