"""Manual ARcube skills (issue 13): the kinematics they plan with, the payload the balancer is told
about, and the skill's honest failure reports.  Each assertion is on a quantity computed by Drake
(forward kinematics, the plant's dynamics), never on a number copied from the code under test."""

from __future__ import annotations

import math

import numpy as np
import pytest

from ubot.plant.build import make_plant
from ubot.plant.postures import balance_pitch
from ubot.plant.reach import ReachError, arm_press, arm_reach, hand_centers


@pytest.fixture(scope="module")
def ubot6():
    from ubot.diagrams.skills import skill_posture

    _, _, model = make_plant("ubot6")
    return model, dict(skill_posture(model).joints)


def test_arm_reach_puts_both_hands_on_the_grasp_points_once_the_robot_has_re_leaned(ubot6):
    model, home = ubot6
    targets = {"left": np.array([0.43, 0.145, 0.25]), "right": np.array([0.43, -0.145, 0.25])}
    q = arm_reach(model, home, targets)
    # forward kinematics at the pitch that balances the *new* configuration
    got = hand_centers(model, q)
    for side, p in targets.items():
        assert np.linalg.norm(got[side] - p) < 4e-3, (side, got[side], p)
    # the arms reached forward: the balanced robot leans further back than at home
    assert balance_pitch(model, q, level_head=False) < balance_pitch(model, home, level_head=False) - 0.005


def test_arm_reach_names_the_target_it_cannot_reach(ubot6):
    model, home = ubot6
    with pytest.raises(ReachError, match=r"right \[0\.3, 0\.0, 0\.0\]"):
        arm_reach(model, home, {"right": np.array([0.3, 0.0, 0.0])})  # on the floor


def test_arm_press_moves_each_hand_along_its_push(ubot6):
    model, home = ubot6
    touch = arm_reach(model, home, {"left": np.array([0.43, 0.145, 0.25]), "right": np.array([0.43, -0.145, 0.25])})
    dp = 0.01
    pressed = arm_press(model, touch, {"left": [0.0, -dp, 0.0], "right": [0.0, dp, 0.0]})
    pitch = balance_pitch(model, touch, level_head=False)
    before, after = hand_centers(model, touch, pitch), hand_centers(model, pressed, pitch)
    for side, sign in (("left", -1.0), ("right", 1.0)):
        d = after[side] - before[side]
        assert d[1] == pytest.approx(sign * dp, rel=0.1)
        assert np.hypot(d[0], d[2]) < 0.15 * dp  # inward, not up or back


def test_a_payload_in_the_hands_leans_the_set_point_back_by_its_moment():
    from ubot.systems.com_compensator import with_payload
    from ubot.systems.planar_model import planar_params

    _, _, model = make_plant("ubot6")
    p = planar_params(model, model.plant.CreateDefaultContext())
    q = with_payload(p, 1.0, 0.45, 0.3)
    assert q.M == pytest.approx(p.M + 1.0)
    # the set-point puts the combined COM over the axle: its moment about the axle vanishes
    c, s = math.cos(q.theta_eq), math.sin(q.theta_eq)
    moment = p.M * (p.cx * c + p.cz * s) + 1.0 * (0.45 * c + 0.3 * s)
    assert abs(moment) < 1e-9
    assert q.theta_eq < p.theta_eq  # a load ahead of the axle: lean back
    assert with_payload(p, 0.0, 0.45, 0.3) == p


def test_manipulation_plan_rejects_unknown_skills_and_out_of_reach_cubes(ubot6):
    from ubot.systems.manipulation import ManipulationRequest, manipulation_plan

    model, home = ubot6
    with pytest.raises(ValueError, match="ORBIT"):
        manipulation_plan(model, home, ManipulationRequest(1, "ORBIT", 1.0))
    with pytest.raises(ReachError, match="out of reach"):
        manipulation_plan(model, home, ManipulationRequest(1, "FLIP", 1.0, height=0.1))  # a cube on the floor
    plan = manipulation_plan(model, home, ManipulationRequest(1, "FLIP", 1.0, height=0.25))
    names = [p.name for p in plan]
    assert names[:3] == ["approach", "open", "grasp"] and names[-1] == "back off"
    assert plan[0].amount == pytest.approx(1.0 - 0.48)


@pytest.mark.slow
def test_an_unreachable_manual_skill_fails_with_its_reason_and_leaves_the_cube_where_it_was():
    from ubot.belief.arcube import named_model_set
    from ubot.diagrams.skills import MakeSkillScene, SkillSceneConfig, run_skill

    cube = named_model_set(30)[0]
    scene = MakeSkillScene(SkillSceneConfig(cube, camera=False, table_height=0.0))  # on the floor: out of reach
    out = run_skill(scene, "LIFT", timeout=5.0)
    assert out.status.startswith("failed: out of reach"), out.status
    assert not out.ok
    assert np.linalg.norm(out.cube_xy - [scene.config.distance, 0.0]) < 1e-3
    assert out.node_after == out.node_before
