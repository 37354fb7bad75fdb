"""After a manual skill the robot observes from the aspect node nearest its view (the skill
executive's "align" stage): a PUSH that turns its cube part way must not leave the camera between
the ATG's nodes, where a corner shows three tags though the nearest node is square-on."""

import math

import numpy as np
import pytest


def _R(yaw_deg: float) -> np.ndarray:
    from pydrake.math import RotationMatrix

    return RotationMatrix.MakeZRotation(math.radians(yaw_deg)).matrix()


@pytest.mark.parametrize("yaw, expected", [
    (0.0, 0.0),
    (20.0, 20.0),  # square node: orbit counter-clockwise onto the turned -x face's normal
    (-10.0, -10.0),
    (22.0, 22.0),  # still nearer square than diagonal
    (23.0, -22.0),  # nearer the diagonal node 45 deg from the -x face
    (30.0, -15.0),
    (-40.0, 5.0),  # the diagonal node on the other side
    (70.0, -20.0),  # the same as -20: a quarter turn changes nothing (the faces are the same set)
])
def test_without_an_aspect_the_orbit_is_onto_the_nearest_node_view(yaw, expected):
    """The camera on the cube's -x side (line of sight (-1, 0)) and the cube yawed by ``yaw``:
    the nearest face normal is ``yaw`` away (counter-clockwise), the node views lie every 45 deg."""
    from ubot.systems.skill_executive import node_offset

    got = math.degrees(node_offset(_R(yaw), np.array([-1.0, 0.0, 0.0])))
    assert got == pytest.approx(expected, abs=1e-6)


def test_the_aspect_seen_decides_between_the_square_and_the_corner_view():
    """Sec. 5.2.2: a node is an aspect.  A cube turned 20 deg that shows two tags is aligned onto the
    square view (+20), one that shows three onto the corner's (20 - 45 = -25), though 20 deg is
    nearer square; 30 deg with two tags goes back to square (+30)."""
    from ubot.systems.skill_executive import node_offset

    v = np.array([-1.0, 0.0, 0.0])
    assert math.degrees(node_offset(_R(20.0), v, diagonal=False)) == pytest.approx(20.0, abs=1e-6)
    assert math.degrees(node_offset(_R(20.0), v, diagonal=True)) == pytest.approx(-25.0, abs=1e-6)
    assert math.degrees(node_offset(_R(30.0), v, diagonal=False)) == pytest.approx(30.0, abs=1e-6)
    assert math.degrees(node_offset(_R(-20.0), v, diagonal=True)) == pytest.approx(25.0, abs=1e-6)


def _corner_tags(cube, yaw_deg: float) -> tuple:
    """Tags (id, world position) of a corner view from the cube's -x side: the top tag 4, side tags
    1 (the -x face, normal at 180 + yaw deg) and 3 (the +y face, 90 + yaw deg)."""
    def at(deg):
        return cube + 0.1 * np.array([math.cos(math.radians(deg)), math.sin(math.radians(deg)), 0.0])

    return ((4, tuple(cube + [0, 0, 0.1])), (1, tuple(at(180 + yaw_deg))), (3, tuple(at(90 + yaw_deg))))


def test_the_corner_view_comes_from_where_the_tags_were_seen_not_from_the_poses_yaw():
    """Three tags from a cube turned 20 deg: the corner between the -x and +y faces lies at 155 deg
    from the cube, 25 deg clockwise of the camera (at 180).  An estimate whose yaw came out -3 deg
    (Algorithm 1's sign a few degrees off square) would send the robot +42 deg onto the other corner;
    the tags' places still give -25."""
    from pydrake.math import RigidTransform, RotationMatrix

    from ubot.perception.faces import corner_direction
    from ubot.perception.system import ArcubeObservation
    from ubot.systems.skill_executive import node_offset

    cube = np.array([1.0, 0.0, 0.25])
    camera = cube + np.array([-1.0, 0.0, 0.65])
    o = ArcubeObservation("3:1-3-4", (1, 3, 4), RigidTransform(RotationMatrix.MakeZRotation(math.radians(-3.0)), cube),
                          1.0, "", 0.0, camera, 0.0, _corner_tags(cube, 20.0))
    c = corner_direction(o)
    assert math.degrees(math.atan2(c[1], c[0])) == pytest.approx(155.0, abs=1e-6)
    v = np.array([-1.0, 0.0, 0.0])
    assert math.degrees(node_offset(_R(-3.0), v, diagonal=True)) == pytest.approx(42.0, abs=1e-6)
    assert math.degrees(node_offset(_R(-3.0), v, diagonal=True, corner=c)) == pytest.approx(-25.0, abs=1e-6)
    two = ArcubeObservation("2:1-4", (1, 4), o.X_WO, 1.0, "", 0.0, camera, 0.0, _corner_tags(cube, 20.0)[:2])
    assert corner_direction(two) is None  # one side tag: no corner


@pytest.fixture(scope="module")
def model30():
    from ubot.belief.arcube import compile_arcube_set, named_model_set

    return compile_arcube_set(named_model_set(30))


def _frame(yaw_deg: float, view_deg: float, t: float, key: str = "2:1-4", distance: float = 1.0):
    """One frame's detection (aspect ``key``) of the cube at (1, 0) yawed ``yaw_deg``, seen from the
    camera ``distance`` away (horizontally) in direction ``view_deg`` from it, looking at it."""
    from pydrake.math import RigidTransform, RotationMatrix

    from ubot.perception.system import ArcubeObservation

    cube = np.array([1.0, 0.0, 0.25])
    v = math.radians(view_deg)
    camera = cube + np.array([distance * math.cos(v), distance * math.sin(v), 0.65])
    X = RigidTransform(RotationMatrix.MakeZRotation(math.radians(yaw_deg)), cube)
    return [ArcubeObservation(key, tuple(int(i) for i in key[2:].split("-")), X, 1.0, "", t, camera, v + math.pi, ())]


def _executive(model30, push_yaw: float, key: str = "2:1-4", distance: float = 1.0):
    """The executive with PUSH (sequence 1) reported done at t = 5 s, its cube left yawed ``push_yaw``
    and seen from where the robot stood (its -x side), a frame at t = 6 s."""
    from ubot.systems.abp_decision import ActionCommand
    from ubot.systems.manipulation import ManipulationStatus
    from ubot.systems.orbit import SkillStatus as OrbitStatus
    from ubot.systems.skill_executive import ExecutiveLog, SkillExecutive

    ex = SkillExecutive(model30)
    ctx = ex.CreateDefaultContext()
    push = ActionCommand(1, "PUSH", "PUSH", 0)
    ex.GetInputPort("action").FixValue(ctx, push)
    ex.GetInputPort("manipulation_status").FixValue(ctx, ManipulationStatus(id=1, skill="PUSH", done=True, t_end=5.0))
    ex.GetInputPort("orbit_status").FixValue(ctx, OrbitStatus())
    ex.GetInputPort("observations").FixValue(ctx, _frame(push_yaw, 180.0, 6.0, key, distance))
    ex.GetInputPort("frame_time").FixValue(ctx, [6.0])
    ex.GetInputPort("planar_state").FixValue(ctx, np.zeros(6))
    log = ExecutiveLog(executing=push, finished=0, stage="act", radius=1.0, command_start=1.0)
    ctx.get_mutable_abstract_state(0).set_value(log)
    ctx.SetTime(6.0)
    return ex, ctx


def _step(ex, ctx):
    ex._update(ctx, ctx.get_mutable_state())
    return ex.log(ctx)


def test_a_push_that_turned_its_cube_part_way_is_observed_after_orbiting_onto_the_node(model30):
    """Turned 20 deg: no observation from where the push ended; an align orbit of +20 deg about the
    cube first, then the observation from the first frame after that orbit, timed at its end."""
    from ubot.systems.orbit import SkillStatus as OrbitStatus

    ex, ctx = _executive(model30, 20.0)
    log = _step(ex, ctx)
    assert log.stage == "align" and log.finished == 0 and log.observation == {}
    assert math.degrees(log.orbit.theta) == pytest.approx(20.0, abs=1e-6)
    assert log.orbit.radius == pytest.approx(1.0 + 0.0, abs=1e-6)  # about the cube the camera located
    align = log.orbit.id
    _step(ex, ctx)
    assert ex.log(ctx).stage == "align"  # the orbit is not done yet
    ex.GetInputPort("orbit_status").FixValue(ctx, OrbitStatus(id=align, done=True, t_end=12.0))
    log = _step(ex, ctx)
    assert log.stage == "act" and log.skill_end == 12.0 and log.finished == 0
    log = _step(ex, ctx)  # the frame at 6 s is older than the align: still waiting
    assert log.finished == 0
    ex.GetInputPort("observations").FixValue(ctx, _frame(20.0, 200.0, 13.0))  # now square to the turned face
    ex.GetInputPort("frame_time").FixValue(ctx, [13.0])
    log = _step(ex, ctx)
    assert log.finished == 1 and log.observation == {0: model30.aspect_index("2:1-4")}
    assert log.orbit.id == align  # no second align from the node
    last = log.history[-1]
    assert (last.action, last.t_start, last.t_end) == ("PUSH", 1.0, 12.0)
    assert math.degrees(last.aligned) == pytest.approx(20.0, abs=1e-6)


def test_a_push_that_showed_a_corner_is_aligned_onto_the_corner_view(model30):
    ex, ctx = _executive(model30, 20.0, "3:1-3-4")
    log = _step(ex, ctx)
    assert log.stage == "align" and math.degrees(log.orbit.theta) == pytest.approx(-25.0, abs=1e-6)


def test_a_push_that_left_its_cube_near_a_node_is_observed_from_where_it_ended(model30):
    ex, ctx = _executive(model30, 4.0)  # within ALIGN_TOL (6 deg)
    log = _step(ex, ctx)
    assert log.finished == 1 and log.orbit.id == 0 and log.history[-1].aligned == 0.0
    assert log.history[-1].t_end == 5.0


def test_the_recognition_bench_counts_camera_agreement_per_action_and_aligns_per_manual_action():
    """Hand-made rows: 4 observations after actions, 2 of them the poses' aspect; 3 observed manual
    actions, 2 of them aligned.  A failed action (no truth beside it) and a row logged before the
    true aspects were are not counted."""
    from ubot.bench.recognition import _agreement

    rows = [{"actions": ["PUSH", "ORBIT+45", "FLIP+90"], "camera": ["2:0-4", "2:0-4", "3:0-1-4", None],
             "true_aspect": ["2:0-4", "2:0-4", "2:0-4", "2:1-4"], "aligned_deg": [0.0, 12.0, 0.0, -8.0]},
            {"actions": ["LIFT", "PUSH+90"], "camera": ["2:0-4", "2:1-4", None],
             "true_aspect": ["2:0-4", "2:1-4", ""], "aligned_deg": [0.0, 0.0, 0.0]},
            {"actions": ["PUSH"], "camera": ["2:0-4", "3:0-1-4"], "truth": ["R00-sq", "R00-sq"]}]
    agree, aligned = _agreement(rows)
    assert agree == pytest.approx(2 / 4)  # PUSH, LIFT agree; the ORBIT saw a corner, the FLIP+90 no aspect
    assert aligned == pytest.approx(2 / 3)  # PUSH and FLIP+90 aligned, LIFT not; the failed PUSH+90 uncounted
    assert all(map(math.isnan, _agreement(rows[2:])))


def test_a_push_that_left_its_cube_farther_off_brings_the_robot_back_to_the_observing_distance(model30):
    """The cube 1.27 m off after its push (a PUSH drives it 10-15 cm away; after three the camera
    saw nothing, traced) and 3 deg off square: the align drives 0.27 m toward it and does not orbit."""
    from ubot.systems.skill_executive import VIEW_RADIUS

    ex, ctx = _executive(model30, 3.0, distance=1.27)
    log = _step(ex, ctx)
    assert log.stage == "align" and log.aligned == 0.0
    assert log.orbit.phases == (("line", pytest.approx(1.27 - VIEW_RADIUS, abs=1e-6)),)
