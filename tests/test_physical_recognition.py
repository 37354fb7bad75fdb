"""The belief planner in front of the physics (issue 14): the ABP chooses, uBot-6 orbits in the
contact simulation, the camera observes.  Short episodes (one action) with seeded set-ups."""

from __future__ import annotations

import math

import pytest

from ubot.belief.abp import ActiveBeliefPlanner
from ubot.belief.arcube import compile_arcube_set, named_model_set

CUBES = named_model_set(30)


def _abp(model, task):
    return ActiveBeliefPlanner(model, task)


def test_physical_world_has_the_atg_worlds_ports():
    """The decision system cannot tell the worlds apart: same port names and value types."""
    from ubot.diagrams.physical_world import MakePhysicalArcubeWorld
    from ubot.diagrams.skills import SkillSceneConfig
    from ubot.systems.abp_decision import AtgWorldSystem

    model = compile_arcube_set(CUBES)
    atg = AtgWorldSystem(model, {0: CUBES[0].name}, {0: 0})
    phys = MakePhysicalArcubeWorld(model, SkillSceneConfig(CUBES[0], library_cubes=CUBES)).diagram
    for name in ("action",):
        a, b = atg.GetInputPort(name), phys.GetInputPort(name)
        assert type(a.Allocate().get_value()) is type(b.Allocate().get_value())
    for name in ("observation", "skill_done"):
        a, b = atg.GetOutputPort(name), phys.GetOutputPort(name)
        assert type(a.Allocate().get_value()) is type(b.Allocate().get_value())


@pytest.mark.slow
def test_one_physical_episode_raises_the_true_objects_belief_from_camera_observations():
    from ubot.diagrams.physical_world import run_physical_recognition

    cube = CUBES[0]
    ep = run_physical_recognition(cube, CUBES, _abp, max_actions=1)
    assert ep.reason == "action limit (1)", ep.reason
    view, act = ep.steps
    assert act.action.split("+")[0] in ("ORBIT", "PUSH", "LIFT", "FLIP")
    # the planner was given what the camera saw, which here agrees with the poses
    assert view.camera_aspect == view.true_aspect and act.camera_aspect == act.true_aspect
    assert act.object_belief > view.object_belief > 1 / 30


@pytest.mark.slow
def test_a_blind_camera_gives_no_aspect_not_the_ground_truth():
    """The cube behind the robot: the camera sees nothing, so the planner learns nothing."""
    from ubot.diagrams.physical_world import run_physical_recognition

    ep = run_physical_recognition(CUBES[3], CUBES, _abp, max_actions=1, cube_bearing=math.pi)
    assert [s.camera_aspect for s in ep.steps] == [None, None]
    assert all(s.true_aspect for s in ep.steps)  # the truth is logged beside ...
    assert all(abs(s.object_belief - 1 / 30) < 1e-12 for s in ep.steps)  # ... never fed to the belief
