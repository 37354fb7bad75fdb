"""The structure copy (Sec. 5.4.3): the carry's route, the sequencer of find / orient /
pick-and-place, the template read by the camera, and the scene's validation."""

import math

import numpy as np
import pytest

from ubot.belief.arcube import N_NODES


# -- the carry's route -------------------------------------------------------------------------
def test_the_carry_goes_straight_when_it_can_and_round_the_table_when_the_goal_is_behind_it():
    from ubot.systems.carry_route import KEEP_OUT, carry_waypoints, segment_clearance

    cube = (1.25, 0.0)
    assert carry_waypoints(cube, (0.51, 0.0), (-0.2, 0.61)) == []  # the hub's side: straight
    for start, goal in (((1.99, 0.0), (-0.2, 0.61)), ((1.25, -0.74), (0.2, 0.61)), ((1.8, 0.5), (0.7, -0.5))):
        via = carry_waypoints(cube, start, goal)
        assert via, (start, goal)
        legs = [start, *via, goal]
        for a, b in zip(legs, legs[1:]):  # no leg cuts the table's keep-out disc
            assert segment_clearance(a, b, cube) >= KEEP_OUT - 1e-9, (a, b)
        r = math.dist(start, cube)
        assert all(math.dist(w, cube) == pytest.approx(r) for w in via)  # on the circle it backed off to
    # the shorter way round: from the far side with the goal up and left, it goes counter-clockwise
    via = carry_waypoints(cube, (1.99, 0.0), (-0.2, 0.61))
    assert via[0][1] > 0
    with pytest.raises(ValueError, match="inside the keep-out"):
        carry_waypoints(cube, (1.5, 0.0), (-0.2, 0.61))


# -- the template's faces ----------------------------------------------------------------------
def test_the_top_tag_is_the_highest_and_the_front_tag_the_one_towards_the_camera():
    """A square view's key names two tags either way round; their seen positions tell which is where.
    A corner view: of the two side tags, the one turned more towards the camera is in front.  Tags
    at one height (a cube seen without its top) name no top."""
    from pydrake.math import RigidTransform

    from ubot.perception.faces import observed_faces
    from ubot.perception.system import ArcubeObservation

    def obs(tags, camera=(0.0, 1.3, 0.6), key="2:2-3"):
        return ArcubeObservation(key, tuple(i for i, _ in tags), RigidTransform(), 1.0, "", 0.0,
                                 np.array(camera), -math.pi / 2, tuple(tags))

    square = [(2, (0.18, -1.2, 0.25)), (3, (0.18, -1.3, 0.35))]
    assert observed_faces(obs(square, (0.0, 0.0, 0.6))) == {"front": 2, "top": 3}
    swapped = [(3, (0.18, -1.2, 0.25)), (2, (0.18, -1.3, 0.35))]
    assert observed_faces(obs(swapped, (0.0, 0.0, 0.6))) == {"front": 3, "top": 2}
    corner = [(1, (0.07, 0.07, 0.25)), (5, (0.07, -0.07, 0.25)), (4, (0.0, 0.0, 0.35))]
    assert observed_faces(obs(corner, (1.0, 0.3, 0.6), "3:1-4-5")) == {"front": 1, "top": 4}
    assert observed_faces(obs(corner, (1.0, -0.3, 0.6), "3:1-4-5")) == {"front": 5, "top": 4}
    level = [(2, (0.1, 0.0, 0.25)), (3, (0.0, 0.1, 0.25))]
    assert observed_faces(obs(level)) is None
    assert observed_faces(obs(square, key=None)) is None


def test_the_front_is_the_side_tag_of_a_square_view_and_the_clockwise_side_tag_of_a_corner():
    """The ATG's diagonal node acts on the front of the square view an ORBIT+45 came from: seen
    from above, the clockwise one of the two side faces seen.  The seen tags say which is which even
    a few degrees off square, where the pose's yaw alone picks a face the camera cannot see."""
    from pydrake.math import RigidTransform, RotationMatrix

    from ubot.perception.faces import front_direction
    from ubot.perception.system import ArcubeObservation
    from ubot.systems.skill_executive import square_offset

    def obs(tags, camera):
        return ArcubeObservation("3:1-4-5", tuple(i for i, _ in tags), RigidTransform(), 1.0, "", 0.0,
                                 np.array(camera), 0.0, tuple(tags))

    # the camera on the cube's -x side, the cube yawed 3 deg: tag 1 (its -x face) 3 deg counter-clockwise
    # of the line of sight, tag 5 (its -y face) seen edge-on at 87 deg, also counter-clockwise
    yaw = math.radians(3.0)
    R = RotationMatrix.MakeZRotation(yaw).matrix()
    tag = lambda n: tuple(0.1 * (R @ n))  # noqa: E731
    top = (4, (0.0, 0.0, 0.1))
    f = front_direction(obs([(1, tag([-1, 0, 0])), (5, tag([0, -1, 0])), top], (-1.0, 0.0, 0.4)))
    assert f @ (R @ [-1, 0, 0])[:2] > 0.99  # the clockwise one of the two seen: tag 1's face
    assert math.degrees(square_offset(R, [-1.0, 0.0, 0.0], diagonal=True, toward=f)) == pytest.approx(3.0, abs=1e-6)
    # from the pose alone the clockwise window (-90, 0] holds only the hidden +y face
    assert math.degrees(square_offset(R, [-1.0, 0.0, 0.0], diagonal=True)) == pytest.approx(-87.0, abs=1e-6)
    # seen from the north-west: tags 1 (west, 48 deg counter-clockwise) and 3 (north, 42 deg clockwise)
    f2 = front_direction(obs([(1, tag([-1, 0, 0])), (3, tag([0, 1, 0])), top], (-0.7, 0.7, 0.4)))
    assert f2 @ (R @ [0, 1, 0])[:2] > 0.99
    # a square view: the side tag
    f3 = front_direction(obs([(1, tag([-1, 0, 0])), top], (-1.0, 0.0, 0.4)))
    assert f3 @ (R @ [-1, 0, 0])[:2] > 0.99


# -- the sequencer -----------------------------------------------------------------------------
@pytest.fixture(scope="module")
def model30():
    from ubot.belief.arcube import compile_arcube_set, named_model_set

    return compile_arcube_set(named_model_set(30))


def _delta(model, obj: str, node: int) -> np.ndarray:
    b = np.zeros(model.n)
    b[int(model.node_offset[model.object_index(obj)]) + node] = 1.0
    return b


def _faces(model, obj: str, node: int) -> tuple[int, int]:
    """(front, top) tags of an object's aspect node, from the model's node table."""
    row = model.node_table["faces"][int(model.node_offset[model.object_index(obj)]) + node]
    names = model.node_table["positions"]
    return int(row[names.index("front")]), int(row[names.index("top")])


def _node_with(model, obj: str, front: int, top: int) -> int:
    from ubot.belief.tasks import faces_mask

    nodes = np.flatnonzero(faces_mask(model, front=front, top=top)[model.nodes_of(obj)])
    assert len(nodes), (obj, front, top)
    return int(nodes[0])


def test_the_sequencer_finds_orients_and_places_each_part_then_declares_the_goal(model30):
    """A cube already believed in the part's aspect is found and oriented with no action and
    handed to PICK-AND-PLACE+slot; after the carry the part is placed, that hypothesis leaves the
    search, and the next part plans over the others; when all are placed the sequencer ends."""
    from ubot.belief.abp import ActiveBeliefPlanner
    from ubot.belief.atg_pomdp import AT_GOAL
    from ubot.belief.belief import uniform_prior
    from ubot.belief.structure_copy import CopyPart, StructureCopySequencer

    m = model30
    obj = m.objects[3]
    part = CopyPart(1, *_faces(m, obj, 0))
    other = CopyPart(0, *next(f for n in range(N_NODES) if (f := _faces(m, obj, n)) != _faces(m, obj, 0)))
    fsm = StructureCopySequencer(m, lambda mm, task: ActiveBeliefPlanner(mm, task), (0, 1), seed=0)
    with pytest.raises(RuntimeError, match="not perceived"):
        fsm.plan({0: uniform_prior(m), 1: uniform_prior(m)})
    fsm.set_template([part, other])
    first = fsm.parts[0].part
    beliefs = {0: _delta(m, obj, _node_with(m, obj, first.front, first.top)), 1: uniform_prior(m)}
    d = fsm.plan(beliefs)
    assert (d.hypothesis, d.action) == (0, f"PICK-AND-PLACE+{first.slot}")
    assert not fsm.succeeded(beliefs)
    d = fsm.plan(beliefs)  # the carry finished: the second part, over hypothesis 1 only
    assert fsm.parts[0].placed and fsm.remaining == [1]
    assert d.hypothesis == 1 and d.action in m.actions
    assert fsm.trace[-1][1] == "find"
    second = fsm.parts[1].part
    beliefs[1] = _delta(m, obj, _node_with(m, obj, second.front, second.top))
    d = fsm.plan(beliefs)
    assert (d.hypothesis, d.action) == (1, f"PICK-AND-PLACE+{second.slot}")
    d = fsm.plan(beliefs)
    assert d.action == AT_GOAL and fsm.succeeded(beliefs) and fsm.reason == "every part placed"


def test_the_sequencer_orients_a_found_cube_that_is_not_yet_in_the_goal_aspect(model30):
    from ubot.belief.abp import ActiveBeliefPlanner
    from ubot.belief.structure_copy import CopyPart, StructureCopySequencer

    m = model30
    obj = m.objects[5]
    part = CopyPart(0, *_faces(m, obj, 0))
    fsm = StructureCopySequencer(m, lambda mm, task: ActiveBeliefPlanner(mm, task), (0,))
    fsm.set_template([part])
    # certain of the object, in a node that does not show the part: found, but not oriented
    wrong = next(n for n in range(N_NODES) if _faces(m, obj, n) != (part.front, part.top))
    d = fsm.plan(_delta(m, obj, wrong))
    assert fsm.phase == "orient" and fsm.parts[0].hypothesis == 0
    assert d.action in m.actions and fsm.parts[0].orient_actions == 1


def test_the_sequencer_goes_back_to_find_when_the_found_cube_proves_unsuitable_and_gives_a_part_up(model30):
    """Orienting a cube the observations show cannot show the part (its find belief below one half)
    returns to find over the search; a part with ``part_actions`` actions spent is given up, and the
    copy ends as "every part tried"."""
    from ubot.belief.abp import ActiveBeliefPlanner
    from ubot.belief.atg_pomdp import AT_GOAL
    from ubot.belief.belief import uniform_prior
    from ubot.belief.structure_copy import CopyPart, StructureCopySequencer
    from ubot.belief.tasks import faces_mask

    m = model30
    part = CopyPart(0, *_faces(m, m.objects[3], 0))
    mask = faces_mask(m, front=part.front, top=part.top)
    unsuitable = next(o for o in m.objects if not mask[m.nodes_of(o)].any())
    fsm = StructureCopySequencer(m, lambda mm, task: ActiveBeliefPlanner(mm, task), (0, 1), part_actions=2)
    fsm.set_template([part])
    fsm.phase, fsm.parts[0].hypothesis = "orient", 0  # as if hypothesis 0 had been found
    d = fsm.plan({0: _delta(m, unsuitable, 0), 1: uniform_prior(m)})
    assert fsm.phase == "find" and fsm.trace[-1][1] == "find" and d.action in m.actions
    d = fsm.plan({0: uniform_prior(m), 1: uniform_prior(m)})  # the second action on the part
    assert d.action in m.actions and fsm.parts[0].find_actions == 2
    d = fsm.plan({0: uniform_prior(m), 1: uniform_prior(m)})
    assert d.action == AT_GOAL and fsm.parts[0].skipped == "not oriented in 2 actions"
    assert fsm.succeeded({}) and fsm.reason == "every part tried" and not fsm.parts[0].placed


def test_a_template_is_refused_when_empty_or_when_two_parts_share_a_slot(model30):
    from ubot.belief.structure_copy import CopyPart, StructureCopySequencer

    fsm = StructureCopySequencer(model30, lambda m, t: None, (0, 1))
    with pytest.raises(ValueError, match="no parts"):
        fsm.set_template([])
    with pytest.raises(ValueError, match="one slot"):
        fsm.set_template([CopyPart(0, 1, 2), CopyPart(0, 3, 4)])


def test_the_decision_system_keeps_the_belief_through_an_action_outside_the_atg(model30):
    """PICK-AND-PLACE has no ATG edge: its completion (with an observation) leaves the belief
    exactly as it was; an ORBIT's completion updates it."""
    from pydrake.systems.analysis import Simulator
    from pydrake.common.value import AbstractValue

    from ubot.belief.belief import observation_update, uniform_prior
    from ubot.belief.tasks import recognition
    from ubot.systems.abp_decision import AbpDecisionSystem, ActionCommand, DecisionLog, SkillStatus

    m = model30
    z = m.aspect_index(m.aspect_keys[3])
    b0 = observation_update(m, uniform_prior(m), z)

    class Never:
        def plan(self, beliefs):
            raise AssertionError("the test stops before the next decision")

    for action, changes in (("PICK-AND-PLACE+0", False), ("ORBIT+90", True)):
        system = AbpDecisionSystem(m, recognition(m), Never(), (0,), max_actions=1)
        ctx = system.CreateDefaultContext()
        issued = ActionCommand(1, action.split("+")[0], action, 0)
        ctx.get_mutable_abstract_state(0).set_value(DecisionLog({0: b0}, 0, issued, [(0.0, issued, 0.0)]))
        system.GetInputPort("observation").FixValue(ctx, AbstractValue.Make({0: z}))
        system.GetInputPort("skill_done").FixValue(ctx, AbstractValue.Make(SkillStatus(1)))
        Simulator(system, ctx).AdvanceTo(0.01)
        log = system.log(ctx)
        assert log.processed == 1 and log.done  # max_actions = 1: no planning after it
        assert (not np.array_equal(log.beliefs[0], b0)) == changes, action
        assert log.beliefs[0].sum() == pytest.approx(1.0)


# -- the scene ---------------------------------------------------------------------------------
def test_the_scene_and_layout_refuse_bad_input_by_name():
    from ubot.belief.arcube import named_model_set
    from ubot.diagrams.skills import FixedCube, SceneTable, SkillSceneConfig
    from ubot.diagrams.structure_copy import STRUCTURE_LAYOUT, structure_scene
    from ubot.systems.skill_executive import StructureLayout

    cubes = named_model_set(30)
    with pytest.raises(ValueError, match="2 cubes"):
        structure_scene(cubes[:3], cubes[:2])
    with pytest.raises(ValueError, match="1 or 2 cubes"):
        structure_scene(cubes[:2], cubes[:3])
    with pytest.raises(ValueError, match=r"fixed\[0\]"):
        SkillSceneConfig(cubes[0], fixed=(FixedCube(cubes[1], (0.0, float("inf"))),)).validate()
    with pytest.raises(ValueError, match="template_table"):
        SkillSceneConfig(cubes[0], tables=(SceneTable("template_table", (0.0, 1.0), (0.0, 0.4)),)).validate()
    with pytest.raises(ValueError, match="one staging slot per template slot"):
        StructureLayout(STRUCTURE_LAYOUT.template_area, STRUCTURE_LAYOUT.staging_area,
                        STRUCTURE_LAYOUT.template_slots, STRUCTURE_LAYOUT.slots[:1], math.pi / 2).validate()
    with pytest.raises(ValueError, match="staging_area"):
        StructureLayout(STRUCTURE_LAYOUT.template_area, (1.0, 0.0, 0.0, 1.0), STRUCTURE_LAYOUT.template_slots,
                        STRUCTURE_LAYOUT.slots, math.pi / 2).validate()


# -- in physics --------------------------------------------------------------------------------
def test_the_robot_reads_the_template_by_camera_then_finds_orients_and_places_a_copy_of_its_first_part():
    """Sec. 5.4.3 in the contact simulation, cut at three actions (one part of two).

    * The survey reads each template cube's front and top tags as the poses have them.  ``o_5``
      stands so that its key ``2:2-3`` has ``3`` in front: read from Algorithm 1's rotation it came
      out the wrong way round, read from the tags' seen heights it is right.
    * The first part (``o_7``: 3 in front, 4 on top) is found among the two search cubes, oriented
      and carried round its table to staging slot 0: judged from the final poses, the cube there
      shows 3 in front (square to the hub within 20 deg) and 4 on top, within 15 cm of the slot
      (measured 7.8 cm: the odometry's drift over the carry), and the robot stood throughout.
    * The second part is not begun: nothing is in slot 1 and the run ended at its action limit.
    """
    from ubot.belief.abp import ActiveBeliefPlanner
    from ubot.belief.arcube import named_model_set
    from ubot.diagrams.structure_copy import run_structure_copy

    cubes = named_model_set(30)
    by = {c.name: c for c in cubes}
    out = run_structure_copy([by["o_3"], by["o_7"]], [by["o_7"], by["o_5"]], cubes,
                             lambda m, task: ActiveBeliefPlanner(m, task), search_poses=[(2, 0.0), (0, 0.3)],
                             template_rotations=[1, 3], max_actions=3)
    assert out.reason == "action limit (3)", out.reason
    first, second = out.parts
    for p in out.parts:
        assert p.template_seen == p.template_true, p
    assert first.template_true == {"front": 3, "top": 4} and second.template_true == {"front": 3, "top": 2}
    assert first.success, first
    assert first.copy_faces == first.template_true and first.copy_view_deg < 20
    assert first.place_error_m < 0.15
    assert [a for _, a, _ in out.actions][-1] == "PICK-AND-PLACE+0"
    assert second.cube == "" and not second.success and not out.success


# -- the executive's structure mode ------------------------------------------------------------
@pytest.fixture(scope="module")
def structure_executive(model30):
    from ubot.diagrams.structure_copy import STRUCTURE_LAYOUT
    from ubot.systems.skill_executive import SkillExecutive

    return SkillExecutive(model30, 0, hypotheses=(0, 1), layout=STRUCTURE_LAYOUT)


def test_the_template_keeps_one_part_per_slot_and_drops_what_stands_in_no_slot(structure_executive):
    from ubot.diagrams.structure_copy import STRUCTURE_LAYOUT

    (x0, y0), (x1, y1) = STRUCTURE_LAYOUT.template_slots
    f = {"front": 1, "top": 4}
    g = {"front": 2, "top": 5}
    dets = [(np.array([x0 - 0.10, y0, 0.25]), "2:1-4", 0.2, f),
            (np.array([x0 - 0.09, y0 + 0.01, 0.25]), "2:1-4", 0.1, f),  # the same cube, nearer the optical axis
            (np.array([x0 + 0.11, y0, 0.25]), "2:2-5", 0.1, g),  # 0.2 m on: a second cluster, nearest slot 0 too
            (np.array([x1, y1 + 0.4, 0.25]), "2:0-3", 0.1, {"front": 0, "top": 3})]  # 0.4 m from slot 1: no part
    parts = structure_executive._template_parts(dets)
    assert [p.slot for p in parts] == [0]  # one part per slot: the cluster nearer it
    assert parts[0].position[0] == pytest.approx(x0 - 0.09) and parts[0].faces == f


def test_a_carry_is_planned_round_the_table_to_its_staging_slot_in_the_request_frame(structure_executive):
    """From the far side of search cube 0 (odometry frame, the robot turned off the frame's axes),
    PICK-AND-PLACE+1's place, waypoints and heading, mapped back out of the robot's frame, are the
    staging slot, points on the circle about the cube's table, and the layout's heading."""
    from ubot.diagrams.structure_copy import STRUCTURE_LAYOUT
    from ubot.systems.abp_decision import ActionCommand
    from ubot.systems.carry_route import KEEP_OUT
    from ubot.systems.skill_executive import ExecutiveLog, Odometry, Target

    table = np.array([1.25, 0.0])
    cube = table + [0.04, 0.02]  # pushed a little off its table's centre
    psi = math.pi + 0.3
    robot = cube - 1.0 * np.array([math.cos(psi), math.sin(psi)])
    log = ExecutiveLog(executing=ActionCommand(3, "PICK-AND-PLACE", "PICK-AND-PLACE+1", 0),
                       odometry=Odometry(tuple(robot), psi, 0.0), radius=1.0, bearing=0.0,
                       targets={0: Target(np.array([*cube, 0.25]), 0.0, table)})
    place, via, heading = structure_executive._plan_carry(log)
    c, s = math.cos(psi), math.sin(psi)
    out = lambda v: robot + np.array([c * v[0] - s * v[1], s * v[0] + c * v[1]])  # noqa: E731
    assert np.allclose(out(place), STRUCTURE_LAYOUT.slots[1])
    assert math.remainder(heading + psi - STRUCTURE_LAYOUT.place_heading, 2 * math.pi) == pytest.approx(0.0)
    assert via, "the far side: the carry must go round the table"
    for w in via:
        assert math.dist(out(w), table) >= KEEP_OUT
    log.executing = ActionCommand(3, "PICK-AND-PLACE", "PICK-AND-PLACE+5", 0)
    with pytest.raises(ValueError, match="no staging slot 5"):
        structure_executive._plan_carry(log)
