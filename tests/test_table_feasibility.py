"""The skills a cube's table rules out (Algorithm 2 lines 21-23), from hand geometry: a 0.45 m
square table, a 0.2 m cube, the wheels' front 0.115 m ahead of the axle and 0.175 m either side (uBot-6's)."""

from __future__ import annotations

import math

import numpy as np
import pytest

from ubot.systems.table_feasibility import infeasible_skills, room_on_table

TABLE, FRONT, HALF = 0.45, 0.115, 0.175


@pytest.fixture(scope="module")
def model30():
    from ubot.belief.arcube import compile_arcube_set, named_model_set

    return compile_arcube_set(named_model_set(30))


def test_room_on_table_runs_to_the_edge_of_a_turned_table_and_is_zero_off_it():
    assert room_on_table((1.0, 0.0), (1.0, 0.0), (1.0, 0.0), 0.0, TABLE) == pytest.approx(0.225)
    assert room_on_table((1.1, 0.0), (-1.0, 0.0), (1.0, 0.0), 0.0, TABLE) == pytest.approx(0.325)
    # turned 45 deg: straight at a corner, half the diagonal
    assert room_on_table((1.0, 0.0), (1.0, 0.0), (1.0, 0.0), math.pi / 4, TABLE) == pytest.approx(0.225 * math.sqrt(2))
    assert room_on_table((1.5, 0.0), (1.0, 0.0), (1.0, 0.0), 0.0, TABLE) == 0.0


def test_a_centred_cube_allows_every_skill_from_its_tables_sides_and_no_push_toward_a_corner():
    """From a corner (a cube a PUSH pivoted 45 deg): the table's corner, grown by the 2 cm margin,
    stands 0.245 sqrt 2 = 0.346 m out, so the axle stops 0.346 + 0.115 = 0.461 m from the cube's
    centre and from PUSH's 0.52 m standoff the hand pushes 0.52 - 0.461 - 0.03 = 2.85 cm (session 13's trial 7: PUSHes cut to
    2.6 cm, again and again).  LIFT at 0.44 m stands 0.7 cm short of the bare corner."""
    for a in np.radians([0, 90, 180, 270]):
        assert infeasible_skills((1.0, 0.0), (math.cos(a), math.sin(a)), (1.0, 0.0), 0.0, TABLE, FRONT, HALF) == {}
    out = infeasible_skills((1.0, 0.0), (1.0, 1.0), (1.0, 0.0), 0.0, TABLE, FRONT, HALF)
    assert set(out) == {"PUSH"} and "2.9 cm" in out["PUSH"]


def test_a_cube_drawn_toward_the_robot_rules_out_flip_then_lift():
    """The traced Table 5.2 episode: a FLIP left the cube 6.8 cm nearer the robot, its front face
    5.7 cm from the edge, and the next FLIP took it off.  FLIP keeps s/2 = 5 cm (its turned cube
    hangs under the grip, a quarter edge nearer) + 3 cm; LIFT keeps 6 cm (its largest drag)."""
    def ruled(d, side=1.0):
        return infeasible_skills((1.0 + d, 0.0), (side, 0.0), (1.0, 0.0), 0.0, TABLE, FRONT, HALF)

    out = ruled(0.068)
    assert set(out) == {"FLIP", "LIFT"} and "5.7 cm" in out["FLIP"]
    assert set(ruled(0.048)) == {"FLIP"}  # the face keeps 7.7 cm
    assert ruled(0.03) == {}  # 9.5 cm
    assert ruled(0.068, side=-1.0) == {}  # the same cube acted on from the far side has the room
    assert ruled(0.5) == {}  # not on this table (carried away): nothing to keep to


def test_a_cube_on_the_far_half_rules_out_the_push_and_the_standing_skills_whose_wheels_meet_the_table():
    """A cube d beyond its table's centre: the wheels touch the table with the axle 0.225 + d +
    0.115 m from the cube's centre (LIFT stands at 0.44 m, FLIP at 0.48 m), and the push from
    PUSH's 0.52 m standoff, 3 cm short of the face, is 0.52 - (0.36 + d) - 0.03 m before the
    wheels come within the 2 cm margin."""
    def ruled(d):
        return set(infeasible_skills((1.0 - d, 0.0), (1.0, 0.0), (1.0, 0.0), 0.0, TABLE, FRONT, HALF))

    assert ruled(0.08) == set()  # touch at 0.42 m, a 5 cm push
    assert ruled(0.11) == {"PUSH", "LIFT"}  # touch at 0.45 m, a 2 cm push
    assert ruled(0.15) == {"PUSH", "LIFT", "FLIP"}  # touch at 0.49 m
    out = infeasible_skills((0.85, 0.0), (1.0, 0.0), (1.0, 0.0), 0.0, TABLE, FRONT, HALF)
    assert "wheels" in out["LIFT"] and "1.0 cm" in out["FLIP"] and "push" in out["PUSH"]


def test_the_executive_rules_skills_out_from_the_side_each_cubes_reposition_would_act_from(model30):
    """Two cubes 4.8 cm off their tables' centres along +y, each last seen from -x (the face
    there keeps 12.5 cm).  The reposition measured onto the ATG's front, and then the action's face
    turn (Sec. 5.2.1; ``+90`` orbits +90 deg), decide the side: on the +y side the face keeps
    7.7 cm, short of FLIP's 8, so exactly the FLIP acting from +y is ruled out; on -y, 17.3 cm."""
    from ubot.systems.skill_executive import ExecutiveLog, SkillExecutive, Target

    ex = SkillExecutive(model30, hypotheses=(0, 1), table_size=TABLE, front=(FRONT, HALF))

    def target(y0, offset):
        return Target(np.array([1.0, y0 + 0.048, 0.25]), math.pi, np.array([1.0, y0]), 0.0, offset)

    # from -x (heading pi), +y lies at -90 deg of orbit (270), +180 from +90, 0 from -90
    for offsets, want in (((0.0, 0.0), {(0, "FLIP+270"), (1, "FLIP+270")}),
                          ((-math.pi / 2, 0.0), {(0, "FLIP"), (1, "FLIP+270")}),
                          ((math.pi / 2, -math.pi / 2), {(0, "FLIP+180"), (1, "FLIP")})):
        log = ExecutiveLog(targets={0: target(0.0, offsets[0]), 1: target(3.0, offsets[1])})
        assert set(ex.vetoes(log)) == want, offsets
    log = ExecutiveLog(targets={0: target(0.0, -math.pi / 2)})
    assert SkillExecutive(model30).vetoes(log) == {}  # no table known (table_size 0)


def test_the_decision_system_takes_the_best_action_the_world_can_execute(model30):
    """The skill status's veto (Algorithm 2 lines 21-23): the skill the planner would choose is
    ruled out, and it chooses the best of the rest; the veto is logged."""
    from pydrake.common.value import AbstractValue
    from pydrake.systems.analysis import Simulator

    from ubot.belief.abp import ActiveBeliefPlanner
    from ubot.belief.belief import observation_update, uniform_prior
    from ubot.belief.tasks import recognition
    from ubot.systems.abp_decision import AbpDecisionSystem, SkillStatus

    m = model30
    z = m.aspect_index(m.aspect_keys[3])

    def decide(vetoed: frozenset):
        system = AbpDecisionSystem(m, recognition(m), ActiveBeliefPlanner(m, recognition(m)), (0,), max_actions=5)
        ctx = system.CreateDefaultContext()
        system.GetInputPort("observation").FixValue(ctx, AbstractValue.Make({0: z}))
        system.GetInputPort("skill_done").FixValue(ctx, AbstractValue.Make(SkillStatus(0, vetoed)))
        Simulator(system, ctx).AdvanceTo(0.01)
        return system.log(ctx)

    b = observation_update(m, uniform_prior(m), z)
    ranking = [a for _, _, a in ActiveBeliefPlanner(m, recognition(m)).plan(b).ranking]  # by information gain
    free = decide(frozenset())
    assert free.vetoes == [] and free.issued.action == ranking[0]
    ruled_out = set()
    for _ in range(3):  # rule out the chosen action, then the next: each time the best of the rest
        ruled_out.add(decide(frozenset((0, k) for k in ruled_out)).issued.action)
        log = decide(frozenset((0, k) for k in ruled_out))
        assert log.issued.action == next(a for a in ranking if a not in ruled_out)
        assert log.vetoes == [(1, sorted(((0, k) for k in ruled_out), key=repr))]
    # a veto names one face: the same skill on another face stays (here the best three are PUSHes)
    assert {a.split("+")[0] for a in ranking[:3]} == {"PUSH"} and log.issued.type != "PUSH"
    front = decide(frozenset({(0, "PUSH")})).issued.action
    assert front == ranking[0] and front.startswith("PUSH+")


def test_a_planner_kept_to_the_front_face_refuses_face_turns_only_of_manual_skills():
    """``BuiltSkillsPlanner(face_turns=False)`` (the structure copy's): FLIP+90 is ruled out, FLIP
    and ORBIT+90 stay; a built carry's ``+k`` is a staging slot, not a face turn."""
    from ubot.diagrams.physical_world import BuiltSkillsPlanner

    asked = []

    class Every:
        def plan(self, beliefs, feasible=None):
            return {a: feasible(None, a) for a in ("FLIP", "FLIP+90", "PUSH+270", "ORBIT+90", "PICK-AND-PLACE+1")}

    front = BuiltSkillsPlanner(Every(), built=("ORBIT", "FLIP", "PUSH", "PICK-AND-PLACE"), face_turns=False)
    assert front.plan(None) == {"FLIP": True, "FLIP+90": False, "PUSH+270": False, "ORBIT+90": True,
                                "PICK-AND-PLACE+1": True}
    every = BuiltSkillsPlanner(Every(), built=("ORBIT", "FLIP"))
    assert every.plan(None, feasible=lambda h, a: asked.append(a) or a != "FLIP") == {
        "FLIP": False, "FLIP+90": True, "PUSH+270": False, "ORBIT+90": True, "PICK-AND-PLACE+1": False}
    assert "PUSH+270" not in asked  # not built: the world's veto is not even asked
