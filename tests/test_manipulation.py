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


def test_the_balancer_is_told_a_swinging_cubes_weight_not_its_swing():
    """A 1 kg cube turning over in the grip loads the wrists from 0 to twice its weight at 5 Hz
    (the seed-8002 edge-insert FLIP, whose robot fell when told that raw, session 15): the mass
    told over PAYLOAD_WINDOW stays within 20% of the weight; a load that comes on is told in full
    one window later (session 15's 0.5 s low-pass still missed a third of it after 0.5 s)."""
    from ubot.systems.manipulation import PAYLOAD_WINDOW, windowed_load

    dt = 0.01
    n = round(PAYLOAD_WINDOW / dt)
    felt, told = (), []
    for k in range(400):  # 4 s of a load flapping 0 <-> 2 kg every 0.1 s
        felt, m = windowed_load(felt, 2.0 if (k // 10) % 2 else 0.0, n)
        told.append(m)
        assert len(felt) <= n
    assert np.all(np.abs(np.array(told[n:]) - 1.0) < 0.2)
    felt = ()
    for k in range(n):  # free hands, then 1 kg
        felt, m = windowed_load(felt, 0.0, n)
    for k in range(n):
        felt, m = windowed_load(felt, 1.0, n)
        assert m == pytest.approx((k + 1) / n)
    assert m == 1.0


def test_a_cube_put_back_is_told_at_the_weight_the_settle_measured_not_its_swing():
    """Table 5.2, hand-built trial 0 (``o_1``, the third FLIP): the window told 0.02-0.96 kg of a
    0.9 kg cube swinging at 1 Hz through the put-back, the base rocked with it and fell; while a
    held cube is put back the balancer is told the settle's weight.  Everywhere else the window:
    the raise and settle (the load comes on), the carry, the lower (the table takes it)."""
    from ubot.systems.manipulation import CARRYING, GRAVITY, ManipulationStatus, told_mass

    st = ManipulationStatus(load=0.9 * GRAVITY)
    assert [told_mass(p, 0.02, st) for p in ("put back", "resettle")] == [pytest.approx(0.9)] * 2
    others = [p for p in CARRYING if p not in ("put back", "resettle")]
    assert others and all(told_mass(p, 0.02, st) == 0.02 for p in others)
    assert told_mass("put back", 0.02, ManipulationStatus(load=0.9 * GRAVITY, slipped=True)) == 0.02


def test_a_grasp_holds_a_cube_that_pulled_within_the_window_though_its_last_sample_read_nothing():
    """The settle's and the carry's drop checks read the window, not one sample: a 0.5 kg cube
    swinging 0 <-> 1 kg in the grip reads 0 at the bottom of a swing (the carry's check once
    compared that sample); hands that held nothing for a window hold nothing."""
    from ubot.systems.manipulation import DROPPED, GRAVITY, PAYLOAD_WINDOW, holds, windowed_load

    n = round(PAYLOAD_WINDOW / 0.01)
    felt = ()
    for k in range(n):
        felt, _ = windowed_load(felt, 0.0 if (k // 10) % 2 else 1.0, n)
    assert felt[-1] == 0.0 and holds(felt)
    for _ in range(n):  # the cube slipped out: the hands' own weight is already subtracted
        felt, _ = windowed_load(felt, 0.5 * DROPPED / GRAVITY, n)
    assert not holds(felt) and not holds(())


def test_manipulation_plan_rejects_unknown_skills_and_out_of_reach_cubes(ubot6):
    from ubot.systems.manipulation import ManipulationRequest, manipulation_plan

    model, home = ubot6
    with pytest.raises(ValueError, match="ORBIT"):
        manipulation_plan(model, home, ManipulationRequest(1, "ORBIT", 1.0))
    with pytest.raises(ReachError, match="out of reach"):
        manipulation_plan(model, home, ManipulationRequest(1, "FLIP", 1.0, height=0.1))  # a cube on the floor
    plan = manipulation_plan(model, home, ManipulationRequest(1, "FLIP", 1.0, height=0.25))
    names = [p.name for p in plan]
    assert names[:4] == ["approach", "open", "align", "grasp"] and names[-1] == "back off"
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


def _skill_scene(mass=None):
    from ubot.belief.arcube import named_model_set
    from ubot.diagrams.skills import MakeSkillScene, SkillSceneConfig

    cube = named_model_set(30)[0]
    return MakeSkillScene(SkillSceneConfig(cube, camera=False, mass=mass))


@pytest.mark.slow
@pytest.mark.parametrize("skill", ["PUSH", "LIFT", "FLIP"])
def test_a_uniform_cube_gets_the_outcome_sec_5_2_1_describes_while_the_robot_balances(skill):
    """Sec. 5.2.1: PUSH moves a uniform cube straight (no visual change), LIFT leaves it unchanged,
    FLIP turns its front face to the top; compared with the hand-built row's most likely outcome.
    LIFT and FLIP put the cube back down near where they grasped it (the "put back" drive): here
    the FLIP's cube moved 4.6 cm (it hangs 14 deg short of the quarter turn, and lands on a corner)
    and the LIFT's 2.3 cm; before the put-back, 11.5 and 4.0 cm."""
    from ubot.belief.arcube import outcome_distribution
    from ubot.diagrams.skills import run_skill
    from ubot.perception.arcube_body import CubeMass

    scene = _skill_scene(CubeMass("uniform", ()))  # o_0's own model has its mass at a face
    out = run_skill(scene, skill)
    assert out.ok, out.status
    dist = outcome_distribution(out.node_before, skill, None)
    assert out.node_after == max(dist, key=dist.get), (skill, out.node_before, out.node_after)
    assert out.node_error_deg < 15
    assert out.max_pitch_error_deg < 10  # balanced throughout (a fall is 30 deg)
    moved = np.linalg.norm(out.cube_xy - [scene.config.distance, 0.0])
    if skill == "PUSH":
        assert 0.05 < moved < 0.2  # pushed along the face normal, still on the table
    else:
        assert out.load > 0.6 * 9.81  # the wrists carried the cube's weight at the top of the raise
        assert moved < 0.06
    assert abs(out.cube_z - 0.25) < 0.01  # back on the table, resting on a face


@pytest.mark.slow
def test_a_push_on_the_far_half_of_its_table_pushes_on_until_blocked_with_the_robot_balanced():
    """A cube 12 cm beyond its table's centre (where one PUSH leaves it), no executive to stop the
    drive short of the table: from the old 0.46 m standoff the wheels met the table's edge and the
    robot fell (pitch 40 deg, measured); from 0.52 m the push takes the cube over the far edge
    (physics deciding), the wheels then meet the table and the guarded drive ends blocked (without
    the guard it would run into its 20 s timeout: "stalled")."""
    from ubot.belief.arcube import named_model_set
    from ubot.diagrams.skills import MakeSkillScene, SkillSceneConfig, run_skill
    from ubot.perception.arcube_body import CubeMass

    cube = named_model_set(30)[0]
    scene = MakeSkillScene(SkillSceneConfig(cube, camera=False, mass=CubeMass("uniform", ()), table_shift=0.12))
    out = run_skill(scene, "PUSH")
    assert out.status == "failed: cube fell off the table", out.status  # measured: pushed 23 cm, off the far edge
    assert out.blocked == "push"
    assert out.max_pitch_error_deg < 10  # balanced throughout, and backed off again


def test_a_guarded_drive_ends_blocked_once_the_odometry_stops_advancing_for_blocked_time():
    from ubot.systems.manipulation import BLOCKED_MOVE, BLOCKED_TIME, ManipulationStatus, _blocked

    def blocked_at(rate: float) -> float:  # the odometry advancing at ``rate`` [m/s]: when the guard fires
        st, t, x = ManipulationStatus(), 0.0, 0.0
        while t < 4 * BLOCKED_TIME:
            t, x = t + 0.01, x + rate * 0.01
            if _blocked(st, x, t):
                return t
        return math.inf

    creep = BLOCKED_MOVE / BLOCKED_TIME
    assert blocked_at(1.25 * creep) == math.inf  # a slow push goes on
    assert BLOCKED_TIME < blocked_at(-1.25 * creep) < BLOCKED_TIME + 0.02  # pushed back is no progress
    assert BLOCKED_TIME < blocked_at(0.0) < BLOCKED_TIME + 0.02
    assert BLOCKED_TIME < blocked_at(0.5 * creep) < BLOCKED_TIME + 0.02  # creeping less than BLOCKED_MOVE


@pytest.mark.slow
@pytest.mark.parametrize("skill", ["FLIP", "LIFT"])
def test_a_top_heavy_cube_turns_so_that_its_mass_moves_to_the_base(skill):
    """Sec. 5.2.1: FLIP, "if the center of mass is not on a side face, the most likely outcome will
    be a rotation such that the center of mass moves to the base"; LIFT, "if the center of mass is
    at the top-most face of the cube, the action results in the object flipping 180 deg around the
    axis between the hands such that the eccentric mass is now at the bottom"."""
    from ubot.belief.arcube import FACE_NORMALS, ROTATIONS, manual_outcome_nodes
    from ubot.diagrams.skills import run_skill
    from ubot.perception.arcube_body import CubeMass

    scene = _skill_scene(CubeMass("face", (4,)))  # the insert at the cube's top face
    out = run_skill(scene, skill)
    assert out.ok, out.status
    R = ROTATIONS[out.node_after // 2]
    assert (R @ FACE_NORMALS[4])[2] == -1, out.node_after  # face 4 now points down
    if skill == "LIFT":  # turned about the grip line: the half turn of the LIFT outcomes
        assert manual_outcome_nodes(out.node_before, "LIFT")["q=2"] == out.node_after
    assert out.max_pitch_error_deg < 10


@pytest.mark.slow
def test_a_cube_turning_over_fast_in_the_flips_raise_leaves_the_robot_balanced():
    """The learning run's edge-insert FLIP whose cube (``o_0``) turns over under the grip 1.5 s
    into the raise: told the wrists' raw load, the balancer's set-point followed the swing and the
    robot fell (pitch error 40 deg, sessions 13-15); told its mean over PAYLOAD_WINDOW, the FLIP
    ends done with the robot balanced (5.7 deg, session 16)."""
    from ubot.diagrams.skill_trials import manual_trial

    r = manual_trial({"skill": "FLIP", "mass": "edge"}, 8002)
    assert r["cube"] == "o_0"  # the seed still draws the cube the fall was traced on
    assert r["ok"], r["status"]
    assert r["max_pitch_error_deg"] < 10


def test_manual_rows_by_mass_position_reproduce_the_hand_built_model_and_learned_rows_replace_them():
    from ubot.belief.arcube import ACTIONS, arcube_blocks, mass_position, manual_outcome_nodes
    from ubot.belief.learned import LearnedTables, hand_built_row

    # a hand-built row looked up by mass position is the one the model uses at every node with the mass there
    T, _ = arcube_blocks(4)
    a = ACTIONS.index("FLIP")
    for n in range(0, 48, 2):
        row = hand_built_row(f"FLIP|{mass_position(n, 4)}")
        nodes = manual_outcome_nodes(n, "FLIP")
        assert {nodes[k]: p for k, p in row.items()} == pytest.approx({m: T[a, n, m] for m in np.flatnonzero(T[a, n])})
    # a learned row (top-heavy LIFT always turning over) replaces it where the mass is on top, only there
    learned = LearnedTables(rows={"LIFT|top": {"q=0": 0.0, "q=1": 0.0, "q=2": 1.0, "q=3": 0.0}}, costs={"LIFT|top": 25.0})
    T2, cost2 = arcube_blocks(4, learned.key())
    b = ACTIONS.index("LIFT")
    for n in range(0, 48, 2):
        if mass_position(n, 4) == "top":
            assert T2[b, n, manual_outcome_nodes(n, "LIFT")["q=2"]] == 1.0 and cost2[b, n] == 25.0
        else:
            assert np.array_equal(T2[b, n], arcube_blocks(4)[0][b, n]) and cost2[b, n] == 45.0


def test_learned_manual_rows_round_trip_and_bad_ones_are_named(tmp_path):
    from ubot.belief.learned import LearnedTableError, read_learned, write_learned

    path = write_learned(tmp_path / "m.json", {"FLIP|uniform": {"q=1": 5, "q=3": 1}}, {"FLIP|uniform": 24.0})
    t = read_learned(path)
    row = t.rows["FLIP|uniform"]
    assert sum(row.values()) == pytest.approx(1.0)
    # the posterior moves from the hand-built 0.7 towards the 5 / 6 observed, and stays a distribution
    assert 0.7 < row["q=1"] < 5 / 6
    assert t.costs["FLIP|uniform"] == 24.0
    doc = path.read_text().replace('"q=3"', '"q=4"')
    bad = tmp_path / "bad.json"
    bad.write_text(doc)
    with pytest.raises(LearnedTableError, match=r"FLIP\|uniform.*'q=4'"):
        read_learned(bad)


def test_the_reposition_before_a_manual_skill_faces_the_nearest_face_and_undoes_an_orbit_plus_45():
    from pydrake.math import RotationMatrix

    from ubot.systems.skill_executive import square_offset

    to_camera = np.array([-1.0, 0.0, 0.0])  # the robot on the cube's -x side
    for yaw_deg, want in ((0, 0), (10, 10), (-30, -30), (80, -10)):
        R = RotationMatrix.MakeZRotation(math.radians(yaw_deg)).matrix()
        assert math.degrees(square_offset(R, to_camera)) == pytest.approx(want, abs=1e-9)
    # ORBIT+45 from a square view rotates the line of sight by +45 deg: the reposition orbits it back
    v = RotationMatrix.MakeZRotation(math.radians(45)).matrix() @ to_camera
    assert math.degrees(square_offset(np.eye(3), v)) == pytest.approx(-45.0, abs=1e-9)
    # a diagonal view off by a degree the other way still goes -45 deg (onto the face the ATG calls the
    # diagonal node's front), not +45 onto its neighbour
    R = RotationMatrix.MakeZRotation(math.radians(44)).matrix()
    assert math.degrees(square_offset(R, to_camera)) == pytest.approx(-46.0, abs=1e-9)
    # a cube on its side: the up-pointing face is never the one to face
    R = RotationMatrix.MakeXRotation(math.pi / 2).matrix()
    assert math.degrees(square_offset(R, to_camera)) == pytest.approx(0.0, abs=1e-9)
    # the camera saw a corner (a diagonal node): the ATG's front is the clockwise face of the two,
    # also when the counter-clockwise one is nearer; a square view (two tags): the nearest face
    for yaw_deg, want in ((30, -60), (10, -80), (-30, -30), (-44, -44)):
        R = RotationMatrix.MakeZRotation(math.radians(yaw_deg)).matrix()
        assert math.degrees(square_offset(R, to_camera, diagonal=True)) == pytest.approx(want, abs=1e-9)
    R = RotationMatrix.MakeZRotation(math.radians(44)).matrix()
    assert math.degrees(square_offset(R, to_camera, diagonal=False)) == pytest.approx(44.0, abs=1e-9)


def _dead_reckon_path(plan, x_start=0.0):
    """The axle's pose after each phase of a plan, in order: ``[(phase, position, heading)]``, by the
    phases' own semantics (turns add to the heading; a drive's amount is odometry travel since the
    skill began)."""
    pos, psi, travelled, path = np.zeros(2), 0.0, x_start, []
    for p in plan:
        if p.kind == "turn":
            psi += p.amount
        elif p.kind == "drive":
            pos = pos + (p.amount - travelled) * np.array([math.cos(psi), math.sin(psi)])
            travelled = p.amount
        path.append((p, pos.copy(), psi))
    return path


def _dead_reckon(plan, x_start=0.0):
    """:func:`_dead_reckon_path` by phase name (the last phase of a name)."""
    return {p.name: (pos, psi) for p, pos, psi in _dead_reckon_path(plan, x_start)}


def test_a_pick_and_place_plan_carries_the_cube_above_its_target_and_backs_off_in_front_of_it(ubot6):
    """Sec. 5.4.3's pick-and-place: dead-reckoning the plan's drives and turns puts the held cube
    (STANDOFF ahead of the axle) on the target, the robot facing as it started, and the back-off
    leaves it at the observing range in front of the placed cube; without a target it is refused."""
    from ubot.systems.manipulation import STANDOFF, ManipulationRequest, manipulation_plan

    model, home = ubot6
    for place, bearing in (((1.0, 0.6), 0.0), ((0.9, -0.7), 0.1), ((0.2, 0.9), -0.05)):
        req = ManipulationRequest(1, "PICK-AND-PLACE", 1.0, bearing, 0.25, 0.2, place)
        plan = manipulation_plan(model, home, req)
        poses = _dead_reckon(plan)
        axle, psi = poses["carry in"]
        held = axle + STANDOFF["PICK-AND-PLACE"] * np.array([math.cos(psi), math.sin(psi)])
        assert np.linalg.norm(held - place) < 1e-9, (place, held)
        assert psi == pytest.approx(bearing)  # it drives in along its first heading
        final, _ = poses["back off"]
        assert np.linalg.norm(np.asarray(place) - final) == pytest.approx(1.0)
        names = [p.name for p in plan]
        assert names.index("settle") < names.index("carry back") < names.index("steady") < names.index("lower")
    with pytest.raises(ValueError, match="place"):
        manipulation_plan(model, home, ManipulationRequest(1, "PICK-AND-PLACE", 1.0, height=0.25))


def test_a_carry_through_waypoints_passes_each_and_puts_the_cube_down_at_the_place_heading(ubot6):
    """The structure copy's carry (Sec. 5.4.3): the axle passes every waypoint of ``via`` (the
    request's frame) in order, and the held cube ends on the target with the robot at
    ``place_heading``, from a request made off the cube's bearing (also one below the 1 deg the
    robot turns for, planned in the frame it did not turn into); a bad waypoint is refused by name."""
    from ubot.systems.manipulation import STANDOFF, ManipulationRequest, manipulation_plan

    model, home = ubot6
    place, via = (0.3, 1.6), ((0.9, 0.5), (0.2, 0.9))
    for bearing, heading in ((0.0, math.pi / 2), (0.1, -2.8), (0.01, 1.0)):  # 0.01: too small to turn for
        req = ManipulationRequest(1, "PICK-AND-PLACE", 1.0, bearing, 0.25, 0.2, place, via=via, place_heading=heading)
        path = _dead_reckon_path(manipulation_plan(model, home, req))
        ends = [pos for p, pos, _ in path if p.name == "carry"]
        _, pos, psi = next(step for step in path if step[0].name == "carry in")
        held = pos + STANDOFF["PICK-AND-PLACE"] * np.array([math.cos(psi), math.sin(psi)])
        assert np.allclose(ends[:2], via, atol=1e-9), ends
        assert np.linalg.norm(held - place) < 1e-9
        assert math.remainder(psi - heading, 2 * math.pi) == pytest.approx(0.0, abs=1e-9)
    with pytest.raises(ValueError, match="via"):
        manipulation_plan(model, home, ManipulationRequest(1, "PICK-AND-PLACE", 1.0, 0.0, 0.25, 0.2, place,
                                                           via=((0.1, float("nan")),)))


@pytest.mark.parametrize("skill", ["LIFT", "FLIP", "PICK-AND-PLACE"])
def test_the_open_hands_back_away_from_the_cube_before_they_swing_home(ubot6, skill):
    """A cube left leaning on a hand (a grasp that slipped) blocked the arm's way home in a Table 5.2
    episode: after the release the robot backs off along its heading first, at least a hand's
    width (the hands sit beside the cube's sides), and only then moves the arms."""
    from ubot.systems.manipulation import ManipulationRequest, manipulation_plan

    model, home = ubot6
    req = ManipulationRequest(1, skill, 1.0, 0.0, 0.25, 0.2, (1.0, 0.6) if skill == "PICK-AND-PLACE" else ())
    plan = manipulation_plan(model, home, req)
    names = [p.name for p in plan]
    i = names.index("release")
    assert plan[i + 1].kind == "drive" and names.index("home") > i + 1
    poses = _dead_reckon(plan)
    (at_release, psi), (cleared, _) = poses["release"], poses[names[i + 1]]
    back = float((at_release - cleared) @ np.array([math.cos(psi), math.sin(psi)]))
    assert back > 2 * model.layout.hand_radius, back


def test_lift_and_flip_put_a_still_cube_back_where_they_grasped_it_and_let_a_slipped_one_go(ubot6):
    """LIFT and FLIP drive the grip line back over the grasped centre before lowering (the drift
    that took cubes off their tables in Table 5.2 episodes), but only for a cube that hangs still;
    a grasp that slipped opens where it is instead of lowering hands that squeeze a leaning cube.
    PICK-AND-PLACE carries instead and puts back nothing."""
    from ubot.systems.manipulation import ManipulationRequest, ManipulationStatus, _skipped, manipulation_plan

    model, home = ubot6
    for skill in ("LIFT", "FLIP"):
        plan = manipulation_plan(model, home, ManipulationRequest(1, skill, 1.0, 0.0, 0.25, 0.2))
        names = [p.name for p in plan]
        i = names.index("settle")
        assert names[i:i + 5] == ["settle", "put back", "resettle", "let go", "lower"], names
        back = plan[i + 1]
        assert back.kind == "align" and back.amount == 0.0  # the hands' centre over the grasped centre
    plan = manipulation_plan(model, home, ManipulationRequest(1, "PICK-AND-PLACE", 1.0, 0.0, 0.25, 0.2, (1.0, 0.6)))
    assert not {"put back", "resettle", "let go"} & {p.name for p in plan}
    phases = ("put back", "resettle", "let go", "lower", "release")
    runs = {(slipped, settled): tuple(name for name in phases
                                      if not _skipped(name, ManipulationStatus(slipped=slipped, settled=settled)))
            for slipped in (False, True) for settled in (False, True)}
    assert runs[(False, True)] == ("put back", "resettle", "lower", "release")
    assert runs[(False, False)] == ("lower", "release")  # still swinging: no drive under it
    assert runs[(True, True)] == runs[(True, False)] == ("let go", "release")


def test_the_put_back_drives_to_a_goal_sensed_once_and_stops_short_of_the_table(ubot6):
    """The put-back servoed to the hands' reach re-sensed every tick, and chased the swing it set up
    (a Table 5.2 fall): its goal is fixed as it starts, and never past the table's reach; the grasp's
    "align" still follows the hands."""
    from ubot.systems.manipulation import ManipulationRequest, ManipulationStatus, _align_goal, manipulation_plan

    model, home = ubot6
    plan = manipulation_plan(model, home, ManipulationRequest(1, "FLIP", 1.0, 0.0, 0.25, 0.2, reach=0.62))
    put, align = next(p for p in plan if p.name == "put back"), next(p for p in plan if p.name == "align")
    assert put.limit == pytest.approx(0.62) and align.limit == math.inf
    st = ManipulationStatus()
    goals = [_align_goal(put, st, 0.55 + 0.01 * k, miss) for k, miss in enumerate((0.04, 0.10, -0.05))]
    assert goals == [pytest.approx(0.59)] * 3  # the hands swinging 10 cm back and forth move it no more
    assert _align_goal(put, ManipulationStatus(), 0.55, 0.11) == pytest.approx(0.62)  # the table's reach
    # a base that already stands past the reach (the grasp's align crept on) stays: no drive back
    # that would drag the cube toward the table's near edge
    assert _align_goal(put, ManipulationStatus(), 0.64, 0.0) == pytest.approx(0.64)
    assert _align_goal(put, ManipulationStatus(), 0.64, -0.03) == pytest.approx(0.61)
    assert [_align_goal(align, st, 0.5, miss) for miss in (0.02, -0.03)] == [pytest.approx(0.52), pytest.approx(0.47)]


def test_travel_to_table_keeps_the_wheels_front_a_margin_off_a_square_table_from_any_side():
    from ubot.systems.table_reach import travel_to_table

    def go(axle, heading=0.0, yaw=0.0, margin=0.02):  # a 0.45 m table at (1, 0); the front 0.115 ahead, 0.2 wide
        return travel_to_table(axle, heading, (1.0, 0.0), yaw, 0.45, 0.115, 0.2, margin)

    assert go((0.0, 0.0)) == pytest.approx(1.0 - 0.225 - 0.02 - 0.115)  # square on: the near side
    assert go((0.0, 0.0), yaw=math.pi / 4, margin=0.0) == pytest.approx(1.0 - 0.225 * math.sqrt(2) - 0.115)  # a corner
    assert go((0.0, 0.4)) == pytest.approx(0.64)  # off to one side: the front's end still meets it
    assert go((0.0, 0.5)) == math.inf  # passes beside it
    assert go((0.0, 0.0), heading=math.pi) == math.inf  # driving away
    assert go((0.8, 0.0)) == 0.0  # already over it
    assert travel_to_table((0.85, 0.0), 0.0, (1.0, 0.0), 0.0, 0.1, 0.115, 0.3) == 0.0  # a front wider than the table
    # the table turned with the robot's view: a heading along the table's diagonal meets the corner
    assert go((1.0, -1.0), heading=math.pi / 2, yaw=math.pi / 4, margin=0.0) == pytest.approx(
        1.0 - 0.225 * math.sqrt(2) - 0.115)


@pytest.mark.parametrize("turn_up", [False, True])
def test_the_remembered_tables_yaw_is_the_cubes_side_face_normal_turned_into_the_odometry_frame(turn_up):
    """The camera's world is not the odometry's: a cube at 20 deg in the camera's frame, seen along
    10 deg, by a robot whose odometry heading is 40 deg, lies at 50 deg (modulo a quarter turn)
    in the odometry frame, whichever face is up."""
    from pydrake.math import RigidTransform, RotationMatrix

    from ubot.perception.system import ArcubeObservation
    from ubot.systems.skill_executive import Odometry, yaw_in_odometry

    R = RotationMatrix.MakeZRotation(math.radians(20.0))
    if turn_up:
        R = R @ RotationMatrix.MakeXRotation(math.pi / 2)
    o = ArcubeObservation("2:0-4", (0, 4), RigidTransform(R, [1.0, 0.0, 0.25]), 1.0, "", 0.0,
                          camera_position=np.zeros(3), camera_heading=math.radians(10.0))
    odom = Odometry(xy=(0.3, -0.2), psi=math.radians(40.0))
    got = math.degrees(yaw_in_odometry(o, odom))
    assert math.remainder(got - 50.0, 90.0) == pytest.approx(0.0, abs=1e-9)


def test_a_push_stops_at_the_reach_the_table_leaves_the_wheels(ubot6):
    from ubot.plant.reach import ReachError
    from ubot.systems.manipulation import STANDOFF, ManipulationRequest, _cut_by_table, manipulation_plan

    model, home = ubot6
    # the status says the table cut the push short when the reach is less than the push's travel (0.56 m)
    assert [_cut_by_table(ManipulationRequest(1, "PUSH", 1.0, reach=r)) for r in (0.5, 0.57, math.inf)] == [
        True, False, False]
    assert not _cut_by_table(ManipulationRequest(1, "FLIP", 1.0, reach=0.3))
    free = manipulation_plan(model, home, ManipulationRequest(1, "PUSH", 1.0, 0.0, 0.25, 0.2))
    short = manipulation_plan(model, home, ManipulationRequest(1, "PUSH", 1.0, 0.0, 0.25, 0.2, reach=0.5))
    drives = {p.name: p.amount for p in free if p.kind == "drive"}
    assert drives["push"] > 0.5 and drives["approach"] == pytest.approx(1.0 - STANDOFF["PUSH"])
    assert max(p.amount for p in short if p.kind == "drive") == pytest.approx(0.5)  # the push stops at the reach
    # the table nearer still: the robot stands farther off and the arm reaches out, as far as it goes
    out = manipulation_plan(model, home, ManipulationRequest(1, "PUSH", 1.0, 0.0, 0.25, 0.2, reach=0.47))
    assert max(p.amount for p in out if p.kind == "drive") == pytest.approx(0.47)
    with pytest.raises(ReachError):  # 0.60 m off, the hand 0.4 m ahead: beyond the arm
        manipulation_plan(model, home, ManipulationRequest(1, "PUSH", 1.0, 0.0, 0.25, 0.2, reach=0.40))
    flip = manipulation_plan(model, home, ManipulationRequest(1, "FLIP", 1.0, 0.0, 0.25, 0.2, reach=0.3))
    assert next(p.amount for p in flip if p.name == "approach") == pytest.approx(1.0 - STANDOFF["FLIP"])
    with pytest.raises(ValueError, match="reach = -0.1"):
        manipulation_plan(model, home, ManipulationRequest(1, "PUSH", 1.0, 0.0, 0.25, 0.2, reach=-0.1))


@pytest.mark.slow
def test_pick_and_place_carries_a_uniform_cube_to_the_other_table_upright_while_balancing():
    from ubot.belief.arcube import named_model_set
    from ubot.diagrams.skills import MakeSkillScene, SkillSceneConfig, run_skill

    cube = next(c for c in named_model_set(30) if c.mass_face is None)
    scene = MakeSkillScene(SkillSceneConfig(cube, camera=False, place_table=(1.0, 0.6)))
    out = run_skill(scene, "PICK-AND-PLACE", timeout=120.0)
    assert out.ok, out.status
    assert out.place_error < 0.1, out.cube_xy  # measured 6 cm: the odometry's drift over the 1.2 m carried
    assert out.place_tilt_deg < 10  # put down on the face it stood on
    assert abs(out.cube_z - 0.25) < 0.01  # resting on the second table
    assert out.max_pitch_error_deg < 10  # balanced throughout, the cube in the hands while driving


@pytest.mark.slow
@pytest.mark.parametrize("seed, row", [(1001, "PUSH|right"), (1002, "PUSH|left")])
def test_a_push_turns_a_side_heavy_cube_the_way_the_hand_built_row_expects_most(seed, row):
    """A side insert's push pivots the cube toward its heavy side (the push line passes the light
    side of the centre of mass); the hand-built row gives that pivot 0.8.  Until session 19 it gave
    0.8 to the other one, and this pair (from the learning run, ``learned_arcube_manual_trials.jsonl``)
    went against it."""
    from ubot.belief.learned import hand_built_row
    from ubot.diagrams.skill_trials import manual_trial

    r = manual_trial({"skill": "PUSH", "mass": "face"}, seed)
    assert r["ok"] and r["row"] == row, r
    expected = hand_built_row(row)
    assert r["outcome"] == max(expected, key=expected.get) != "straight", r


@pytest.mark.slow
def test_a_pivot_the_poses_round_to_straight_is_counted_as_the_corner_the_camera_saw():
    """Learning seed 1000 (PUSH, side insert on the right): the push turns the cube about 20 deg,
    nearer the square node than the diagonal one, and the first frame after it shows the corner.
    The episode aligns onto that corner, so the learned row counts the pivot (``minus``)."""
    from ubot.diagrams.skill_trials import manual_trial

    r = manual_trial({"skill": "PUSH", "mass": "face"}, 1000)
    assert r["ok"] and r["row"] == "PUSH|right", r
    assert r["node_error_deg"] > 10, r  # well off the square node the poses round to
    assert (r["outcome_poses"], r["outcome_camera"]) == ("straight", "minus"), r
    assert r["outcome"] == "minus" and r["outcome_from"] == "camera", r


def _corner(top: int, front: int, right: int) -> str:
    """A three-tag aspect key: tag ids in the view's cyclic order (top, front, right), smallest first."""
    t = (top, front, right)
    i = t.index(min(t))
    t = t[i:] + t[:i]
    return f"3:{t[0]}-{t[1]}-{t[2]}"


def test_the_camera_counts_a_manual_outcome_by_the_aspect_it_saw():
    from ubot.belief.arcube import named_model_set
    from ubot.diagrams.skill_trials import camera_outcome

    L = named_model_set(30)[3].labeling  # tag id per cube face: +x, -x, +y, -y, +z, -z
    front, back, right, left, top, bottom = L[0], L[1], L[2], L[3], L[4], L[5]
    # node 0: the cube unturned, its +x face towards the robot, +z up
    assert camera_outcome(L, 0, "PUSH", f"2:{min(top, front)}-{max(top, front)}") == "straight"
    # a pivot clockwise from above brings the right face round to the robot: minus; anticlockwise the left
    assert camera_outcome(L, 0, "PUSH", _corner(top, front, right)) == "minus"
    assert camera_outcome(L, 0, "PUSH", _corner(top, left, front)) == "plus"
    # FLIP: one quarter turn puts the front on top and the bottom in front; two, the bottom on top, the back in front
    assert camera_outcome(L, 0, "FLIP", f"2:{min(front, bottom)}-{max(front, bottom)}") == "q=1"
    assert camera_outcome(L, 0, "FLIP", f"2:{min(bottom, back)}-{max(bottom, back)}") == "q=2"
    # no aspect, or one no outcome of the row has (a PUSH does not turn the cube over): not counted by the camera
    assert camera_outcome(L, 0, "PUSH", None) is None
    assert camera_outcome(L, 0, "PUSH", f"2:{min(bottom, back)}-{max(bottom, back)}") is None


def _manual_row(key: str, record: dict) -> str:
    import json

    return json.dumps({"key": key, "sweep": "manual-transitions", "config": {"skill": record["skill"], "mass": "face"},
                       "trial": 0, "seed": 7, "record": record, "code": {"describe": "test"},
                       "volatile": {"wall_s": 20.0}}) + "\n"


def test_learn_transitions_counts_a_manual_sweep_by_the_camera_and_each_trial_once(tmp_path, capsys):
    from ubot.belief.learned import read_learned
    from ubot.cli import main

    def rec(outcome_camera, outcome_poses, ok=True, row="PUSH|right"):
        out = outcome_camera if outcome_camera is not None else outcome_poses
        return {"skill": "PUSH", "row": row, "ok": ok, "status": "done" if ok else "failed: robot fell",
                "outcome": out if ok else None, "outcome_camera": outcome_camera, "outcome_poses": outcome_poses,
                "outcome_from": None if not ok else "camera" if outcome_camera else "poses", "duration_s": 30.0}

    lines = [_manual_row("a", rec("minus", "straight")),  # a 20 deg pivot: the camera saw the corner
             _manual_row("b", rec("minus", "minus")),
             _manual_row("b", rec("minus", "minus")),  # the same trial twice in the file: counted once
             _manual_row("c", rec(None, "straight")),  # the camera saw no aspect: the poses count
             _manual_row("d", rec(None, None, ok=False)),
             _manual_row("e", rec("plus", "plus", row=None))]  # an edge insert: run, not learned
    results = tmp_path / "manual-transitions.jsonl"
    results.write_text("".join(lines))
    out = tmp_path / "learned.json"
    assert main(["learn-transitions", "--skill", "manual", "--from-results", str(results), "--out", str(out)]) == 0
    t = read_learned(out)
    assert t.counts["PUSH|right"] == {"minus": 2, "straight": 1}
    assert t.rows["PUSH|right"]["minus"] > t.rows["PUSH|right"]["straight"]
    assert t.provenance["failed"] == 1 and t.provenance["trials"] == 5
    assert "camera aspect after the skill (2 of 3" in t.provenance["outcomes_from"]
    # an ORBIT sweep's file is not a manual one: the error names the file and the field
    orbit = tmp_path / "transitions.jsonl"
    orbit.write_text(lines[0].replace('"manual-transitions"', '"transitions"'))
    assert main(["learn-transitions", "--skill", "manual", "--from-results", str(orbit), "--out", str(out)]) != 0
    assert "transitions.jsonl:1: field 'sweep' = 'transitions'" in capsys.readouterr().err
    assert read_learned(out).counts["PUSH|right"] == {"minus": 2, "straight": 1}  # the file written before stands


def test_the_manual_transitions_plot_shows_each_learnable_row_and_counts_the_failures(tmp_path):
    from ubot.sweep import manual_transitions, read_rows

    base = {"skill": "PUSH", "ok": True, "status": "done", "duration_s": 30.0}
    rows = [_manual_row("a", dict(base, row="PUSH|right", outcome="minus")),
            _manual_row("b", dict(base, row="PUSH|right", outcome="straight")),
            _manual_row("c", dict(base, skill="LIFT", row="LIFT|top", outcome="q=2")),
            _manual_row("d", dict(base, row="PUSH|uniform", ok=False, status="failed: robot fell", outcome=None)),
            _manual_row("e", dict(base, row=None, outcome="plus"))]  # an edge insert: not a row of the ATG
    path = tmp_path / "manual-transitions.jsonl"
    path.write_text("".join(rows))
    figures = manual_transitions.plot(read_rows(path, "manual-transitions"), tmp_path / "m.png")
    assert (tmp_path / "m.png").read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    assert figures == {"rows": 2, "failed": 1}  # PUSH|uniform had no success: no panel
    only_failed = tmp_path / "f.jsonl"
    only_failed.write_text(rows[3])
    with pytest.raises(ValueError, match="no successful learnable trial"):
        manual_transitions.plot(read_rows(only_failed), tmp_path / "f.png")
