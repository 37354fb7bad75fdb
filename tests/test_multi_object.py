"""The multi-object scene in physics (Sec. 4.3.2, 5.3.3; issue 14): the robot surveys cubes standing
around it into spatial hypotheses, keeps a belief per hypothesis, and travels between the cubes so
that each hypothesis's view-relative belief stays true."""

from __future__ import annotations

import math

import numpy as np
import pytest
from pydrake.math import RigidTransform, RotationMatrix

from ubot.belief.abp import ActiveBeliefPlanner
from ubot.belief.arcube import named_model_set
from ubot.diagrams.skills import CubePlacement, SkillSceneConfig
from ubot.systems.orbit import OrbitRequest
from ubot.systems.skill_executive import cluster_hypotheses

CUBES = named_model_set(30)


def test_detections_cluster_into_one_hypothesis_per_cube_in_the_order_first_seen():
    rng = np.random.default_rng(0)
    cubes = np.array([[1.25, 0.0, 0.25], [-0.62, 1.08, 0.25], [-0.62, -1.08, 0.25]])
    order = [2, 2, 0, 1, 0, 2, 1]
    points = cubes[order] + rng.normal(0, 0.03, (len(order), 3))
    labels = cluster_hypotheses(points)
    assert labels.tolist() == [0, 0, 1, 2, 1, 0, 2]
    # a detection 1.25 m from every cube is an object of its own, not a neighbour's
    assert cluster_hypotheses(np.vstack([points, [[0.0, 0.0, 0.25]]])).max() == 3
    assert cluster_hypotheses(np.zeros((0, 3))).tolist() == []


def test_dead_reckoning_integrates_travel_along_the_heading():
    from ubot.systems.skill_executive import Odometry

    odom = Odometry().step(0.0, 0.0)
    for k in range(1, 101):  # a quarter circle of radius 1 m: travel pi/2 m while the heading turns 90 deg
        odom = odom.step(k * math.pi / 200, k * math.pi / 200)
    assert odom.xy == pytest.approx((1.0, 1.0), abs=1e-4)
    assert math.degrees(odom.psi) == pytest.approx(90.0)


def test_a_detection_is_placed_where_the_camera_measured_it_from_the_odometry():
    """The camera's offset (range and bearing off its axis) is kept; the world frame's is not."""
    from types import SimpleNamespace

    from ubot.systems.skill_executive import Odometry, in_odometry

    # truly: camera at (5, 5) looking along +y, the cube 1 m ahead and 0.2 m to its left (-x)
    o = SimpleNamespace(X_WO=RigidTransform([4.8, 6.0, 0.25]), camera_position=np.array([5.0, 5.0, 0.9]),
                        camera_heading=math.pi / 2)
    # the odometry believes the axle is at (0, 0) heading +x, the camera 0.1 m ahead of it
    p = in_odometry(o, Odometry((0.0, 0.0), 0.0, 0.0), lead=0.1)
    assert p == pytest.approx([1.1, 0.2, 0.25])
    o.camera_heading = math.nan
    assert in_odometry(o, Odometry((0.0, 0.0), 0.0, 0.0), 0.1) is None


def test_a_route_with_a_bad_phase_is_refused_naming_it():
    with pytest.raises(ValueError, match=r"phases\[1\].*'hop'"):
        OrbitRequest(1, phases=(("turn", 0.5), ("hop", 1.0))).plan()
    with pytest.raises(ValueError, match=r"phases\[0\]"):
        OrbitRequest(1, phases=(("line", math.nan),)).plan()
    assert OrbitRequest(1, phases=(("turn", 0.5), ("line", -0.2))).plan() == [("turn", 0.5), ("line", -0.2)]


def test_cubes_too_close_for_an_orbit_between_them_are_refused():
    with pytest.raises(ValueError, match=r"others\[0\].*1\.73 m from cube 0"):
        SkillSceneConfig(CUBES[0], distance=1.0, others=(CubePlacement(CUBES[1], math.radians(120)),)).validate()
    with pytest.raises(ValueError, match=r"others\[1\]\.rotation"):
        SkillSceneConfig(CUBES[0], distance=1.25, others=(CubePlacement(CUBES[1], 2.1),
                                                          CubePlacement(CUBES[2], -2.1, rotation=99))).validate()
    from ubot.diagrams.physical_world import hub_scene

    with pytest.raises(ValueError, match="2 or 3 cubes.*o_0, o_1, o_2, o_3"):
        hub_scene(CUBES[:4])


class _Order:
    """The ABP restricted per decision to one hypothesis (and optionally one skill), in a fixed
    order: it forces the travels."""

    def __init__(self, model, task, order):
        self.planner, self.order, self.calls = ActiveBeliefPlanner(model, task), order, 0

    def plan(self, beliefs, feasible=None):
        h, skill = self.order[min(self.calls, len(self.order) - 1)]
        self.calls += 1
        return self.planner.plan(beliefs, feasible=lambda k, a: k == h and a.startswith(skill)
                                 and (feasible is None or feasible(k, a)))


@pytest.mark.slow
def test_the_robot_surveys_three_cubes_then_travels_to_each_one_it_acts_on_and_back():
    from ubot.diagrams.physical_world import hub_scene, run_physical_recognition
    from ubot.systems.skill_executive import orbit_angle

    scene = hub_scene([CUBES[0], CUBES[3], CUBES[7]])
    order = ((2, ""), (1, ""), (2, "ORBIT"))
    ep = run_physical_recognition(cubes=CUBES, planner_factory=lambda m, t: _Order(m, t, order), max_actions=3,
                                  **scene)
    assert ep.reason == "action limit (3)", ep.reason  # no collision on the way, no fall, no lost cube
    survey = [s for s in ep.steps if s.action == "SURVEY"]
    # one hypothesis per cube, each seen from the hub with its true aspect
    assert sorted(s.true_object for s in survey) == ["o_0", "o_3", "o_7"]
    assert [s.camera_aspect for s in survey] == [s.true_aspect for s in survey]
    first = {s.hypothesis: s for s in survey}
    acted = [s for s in ep.steps if s.sequence > 0]
    assert len(acted) == 3
    for s in acted:
        # by the poses, the robot ended in front of the cube the hypothesis was surveyed as: at the
        # observing radius and facing it (its odometry took it there; nothing read the truth)
        assert s.true_object == first[s.hypothesis].true_object
        assert abs(s.range_m - 1.0) < 0.15, s
        assert abs(s.facing_deg) < 12.0, s
    # the first observation of each acted hypothesis raised its belief in its true object (Eq. 4.9)
    assert acted[0].object_belief > first[2].object_belief
    assert acted[1].object_belief > first[1].object_belief
    # back at cube 2, the robot returned to the side it had left it from before orbiting: the view
    # after the orbit is the departure view turned by the orbit's angle (the belief's frame kept)
    turned = math.degrees(orbit_angle(acted[2].action))
    assert abs(math.remainder(math.radians(acted[2].view_deg - acted[0].view_deg - turned), 2 * math.pi)) \
        < math.radians(15.0), (acted[0], acted[2])


@pytest.mark.slow
def test_a_survey_that_finds_fewer_objects_than_the_task_names_ends_the_episode_with_the_reason():
    from pydrake.systems.analysis import Simulator

    from ubot.belief.arcube import compile_arcube_set
    from ubot.diagrams.physical_world import MakePhysicalArcubeWorld
    from ubot.diagrams.skills import skill_posture
    from ubot.plant.postures import apply_posture
    from ubot.systems.abp_decision import ActionCommand

    model = compile_arcube_set(CUBES)
    config = SkillSceneConfig(CUBES[0], distance=1.25, library_cubes=CUBES,
                              others=(CubePlacement(CUBES[3], math.radians(120)),))
    world = MakePhysicalArcubeWorld(model, config, hypotheses=(0, 1, 2))
    context = world.diagram.CreateDefaultContext()
    apply_posture(world.scene.model, world.scene.station.plant.GetMyMutableContextFromRoot(context),
                  skill_posture(world.scene.model))
    world.diagram.GetInputPort("action").FixValue(context, ActionCommand())
    simulator = Simulator(world.diagram, context)
    ectx = world.executive.GetMyContextFromRoot(context)
    while not world.executive.log(ectx).failed and context.get_time() < 30.0:
        simulator.AdvanceTo(context.get_time() + 1.0)
    log = world.executive.log(ectx)
    assert log.failed.startswith("the survey found 2 object hypotheses"), log.failed
    assert "names 3" in log.failed
    assert log.finished < 0  # no observation was published: the planner never starts on a wrong scene


def test_every_method_meets_the_same_three_distinct_cubes_for_a_trial_index():
    import argparse

    from ubot.sweep.multi_object import configs, scene_draw
    from ubot.sweep.spec import trial_specs

    args = argparse.Namespace(methods=["abp", "random"], models=["handbuilt"], max_actions=18)
    specs = trial_specs(configs(args), 4, 0, ("size", "objects"))
    by_index: dict = {}
    for s in specs:
        by_index.setdefault(s.trial, set()).add(s.seed)
    assert all(len(seeds) == 1 for seeds in by_index.values())  # common random numbers across methods
    draws = [scene_draw(s) for s in sorted({s.seed for s in specs})]
    assert all(len(set(d["cubes"])) == 3 for d in draws)
    assert len({tuple(d["cubes"]) for d in draws}) == len(draws)  # the scenes differ between indices
    assert scene_draw(specs[0].seed) == scene_draw(specs[0].seed)
    with pytest.raises(ValueError, match="--max-actions = 0"):
        configs(argparse.Namespace(methods=["abp"], models=["handbuilt"], max_actions=0))
