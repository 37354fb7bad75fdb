"""Plans driven in the contact simulation (issue 15): pure pursuit on dead reckoning,
re-planning, the map's walls as geometry."""

import math

import numpy as np
import pytest

from ubot.navigation.world import World
from ubot.systems.path_follower import PursuitParams, path_arclength, pursuit_command


def _room(nx=125, ny=75, crate=False) -> World:
    c = np.full((ny, nx), np.inf)  # 5 m x 3 m with walls
    c[:3, :] = c[-3:, :] = 0
    c[:, :3] = c[:, -3:] = 0
    if crate:
        c[30:45, 60:68] = 0  # 0.32 m x 0.6 m across the line y = 1.5 m at x = 2.4-2.7 m
    return World(c, np.ones(c.shape, bool), 0.04, (0.0, 0.0), "room+crate" if crate else "room")


def test_pure_pursuit_steers_back_to_the_path_and_turns_in_place_when_it_faces_away():
    path = np.array([[0.0, 0.0], [1.0, 0.0], [2.0, 0.0]])
    s = path_arclength(path)
    p = PursuitParams()
    v, w = pursuit_command((0.5, 0.1, 0.0), path, s, 0.5, p)  # left of the path, heading along it
    assert v > 0.3 and w < 0, "drives on and steers right, back to the path"
    v, w = pursuit_command((0.5, -0.1, 0.0), path, s, 0.5, p)
    assert w > 0
    v, w = pursuit_command((0.5, 0.0, math.pi), path, s, 0.5, p)  # facing back along the path
    assert v == 0.0 and abs(w) == pytest.approx(p.turn_rate)
    v_near, _ = pursuit_command((1.9, 0.0, 0.0), path, s, 1.9, p)  # slows down before the end
    assert 0 < v_near < 0.7 * p.speed


def test_a_straight_plan_is_driven_with_bounded_cross_track_error():
    from ubot.diagrams.mobility import execute_plan

    ex = execute_plan(_room(100), (0.8, 1.5, 0.0), (3.0, 1.5))
    assert ex.reached, ex.reason
    assert ex.final_error < 0.1
    assert ex.max_cross_track < 0.1
    assert ex.replans == 0
    # the duration emerges from the balancer: longer than the plan's Table 6.1 time (it leans
    # before it moves and slows before it stops), but within the 1.5x
    assert ex.planned_time < ex.executed_time < 1.5 * ex.planned_time


def test_an_obstacle_reported_after_planning_makes_the_robot_replan_around_it():
    from ubot.diagrams.mobility import execute_plan

    truth = _room(crate=True)
    ex = execute_plan(truth, (0.8, 1.5, 0.0), (4.2, 1.5), known_map=_room(), map_updates=[(1.0, truth)])
    assert ex.replans == 1 and "map changed" in ex.replan_reasons[0]
    assert ex.reached, ex.reason  # and so it never touched the crate (a touch ends the run)
    from ubot.diagrams.mobility import _path_blocked

    first, second = ex.paths[0], ex.paths[1]
    assert _path_blocked(truth, first, 0), "the first plan ran through the crate"
    assert not _path_blocked(truth, second, 0), "the new plan goes round it"


def test_without_the_report_the_robot_drives_into_the_crate_and_the_run_says_so():
    from ubot.diagrams.mobility import execute_plan

    ex = execute_plan(_room(crate=True), (0.8, 1.5, 0.0), (4.2, 1.5), known_map=_room())
    assert not ex.reached
    assert "touched an obstacle" in ex.reason, ex.reason


def test_s2s_prone_crossing_is_found_curved_and_leaves_its_down_cell_along_the_plan():
    from ubot.diagrams.mobility import _crossing, split_plan
    from ubot.navigation.astar import plan_lattice
    from ubot.navigation.scenarios import GOAL, START, scenario

    w = scenario("S2")  # scoots the whole angled hallway, round its 40 degree bend
    plan = plan_lattice(w, START, GOAL)
    pieces = split_plan(w, plan)
    assert [p.kind for p in pieces] == ["balancing", "prone crossing", "balancing"]
    cr = _crossing(w, pieces[1])
    assert not cr.straight
    assert abs(cr.heading) < np.radians(15)  # the hallway's first leg runs east
    chord = np.degrees(np.arctan2(*(cr.U - cr.D)[::-1]))
    assert chord > 15  # while the chord to the up cell points well north of east


def test_the_steering_for_a_curvature_keeps_the_driven_minimum_radius():
    from ubot.systems.scooting import steering_for_curvature

    L = 0.5
    assert steering_for_curvature(0.6, 0.0, L, 1.3) == 0.0
    assert steering_for_curvature(0.6, 0.3, L, 1.3) == pytest.approx(np.arctan(L * 0.5))  # R = 2 m
    assert steering_for_curvature(0.6, 3.0, L, 1.3) == pytest.approx(np.arctan(L / 1.3))  # held at R_min
    assert steering_for_curvature(0.6, -3.0, L, 1.3) == pytest.approx(-np.arctan(L / 1.3))
    assert steering_for_curvature(0.0, 1.0, L, 1.3) == 0.0  # not moving: no steering
    with pytest.raises(ValueError, match="wheelbase"):
        steering_for_curvature(0.6, 0.1, 0.0, 1.3)


def test_a_prone_scoot_follows_a_curved_path_by_pure_pursuit_and_the_jacobian_steering():
    """Sec. 3.3.2 in a loop: the elbow stance scoots a 2 m radius arc through 75 degrees,
    steered only from wheel odometry, and stops at its end."""
    import math

    from pydrake.math import RigidTransform
    from pydrake.systems.analysis import Simulator

    from ubot.diagrams.prone_path import MakeProneScene
    from ubot.plant.postures import apply_posture, posture

    w = _room(150, 100)
    th = np.linspace(0.0, 1.3, 40)
    path = np.vstack([[[0.5, 1.0]], np.column_stack([1.0 + 2.0 * np.sin(th), 1.0 + 2.0 * (1 - np.cos(th))])])
    scene = MakeProneScene(w, (0.5, 1.0, 0.0), path)
    context = scene.diagram.CreateDefaultContext()
    plant = scene.station.plant
    pc = plant.GetMyMutableContextFromRoot(context)
    apply_posture(scene.model, pc, posture(scene.model, "four_point_elbow"), RigidTransform([0.5, 1.0, 0.0]))
    scene.diagram.GetInputPort("actuation").FixValue(context, np.zeros(plant.num_actuated_dofs(scene.model.instance)))
    simulator = Simulator(scene.diagram, context)
    fctx = scene.follower.GetMyContextFromRoot(context)
    while not scene.follower.status(fctx).done and context.get_time() < 10.0:
        simulator.AdvanceTo(context.get_time() + 0.25)
    st = scene.follower.status(fctx)
    X = plant.EvalBodyPoseInWorld(pc, scene.model.base)
    assert st.done and st.max_cross_track < 0.05, st.max_cross_track
    assert np.linalg.norm(X.translation()[:2] - path[-1]) < 0.15
    heading = math.degrees(math.atan2(X.rotation().matrix()[1, 0], X.rotation().matrix()[0, 0]))
    assert 60 < heading < 85  # turned with the arc (74.5 degrees), never in place


# Fig. 6.1's planned transitions at their cells, and its times: tests/test_cli.py's demo test
# (the demo drives that map; one run of it is enough for the suite).


def test_drive_names_the_bad_start_or_goal(capsys):
    from ubot.cli import main

    assert main(["simulate", "drive", "--map", "table", "--goal", "4.6", "1.6"]) == 2
    err = capsys.readouterr().err
    assert "--goal (4.60, 1.60)" in err and "clearance 0.50 m" in err
    assert main(["simulate", "drive", "--map", "S1", "--goal", "30", "2"]) == 2
    assert "outside map 'S1'" in capsys.readouterr().err
    assert main(["simulate", "drive", "--map", "S1", "--start", "0.1", "0.1", "0"]) == 2
    assert "--start" in capsys.readouterr().err
