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
    """With the tables learned from physics (the hand-built PUSH row, a 45 deg pivot with 0.8 for a
    side insert, is what the next test's push contradicts), the first action raises the belief."""
    from ubot.belief.learned import read_learned
    from ubot.diagrams.physical_world import run_physical_recognition
    from ubot.sweep.recognition import learned_path

    cube = CUBES[0]
    ep = run_physical_recognition(cube, CUBES, _abp, max_actions=1, learned=read_learned(learned_path()))
    assert ep.reason == "action limit (1)", ep.reason
    view, act = ep.steps
    assert act.action.split("+")[0] in ("ORBIT", "PUSH", "LIFT", "FLIP")
    # the planner was given what the camera saw, which agrees with the poses
    assert view.camera_aspect == view.true_aspect and act.camera_aspect == act.true_aspect
    assert act.object_belief > view.object_belief > 1 / 30


class _PushOnTheRightFace:
    """Always PUSH+90 (the face an ORBIT+90 brings in front), as a planner would choose it."""

    def __init__(self, model, task):
        pass

    def plan(self, beliefs, feasible=None):
        from ubot.belief.abp import Decision
        from ubot.belief.arcube import ACTIONS

        return Decision(0, "PUSH+90", ACTIONS.index("PUSH+90"), 0.0, 1, 0.0)


@pytest.mark.slow
def test_a_push_that_turns_its_cube_part_way_is_observed_from_the_nearest_aspect_node():
    """PUSH+90 on o_0 (insert at a side face) turns the cube about 20 deg, between the ATG's views,
    where a third tag shows at a corner.  The executive's align orbit leaves the view within a few
    degrees of a node's (from the poses), the camera's aspect is that node's, and the belief in o_0
    rises (the hand-built PUSH pivots toward the mass, as here)."""
    from ubot.diagrams.physical_world import run_physical_recognition

    ep = run_physical_recognition(CUBES[0], CUBES, _PushOnTheRightFace, max_actions=1)
    assert ep.reason == "action limit (1)", ep.reason
    view, act = ep.steps
    assert act.action == "PUSH+90"
    assert abs(act.aligned_deg) > 6.0 and act.node_error_deg < 8.0, act  # the align orbit was driven
    assert act.camera_aspect == act.true_aspect, act
    assert act.object_belief > view.object_belief, act


@pytest.mark.slow
def test_a_blind_camera_gives_no_aspect_not_the_ground_truth():
    """The cube behind the robot: the camera sees nothing, so the planner learns nothing."""
    from ubot.diagrams.physical_world import run_physical_recognition

    ep = run_physical_recognition(CUBES[3], CUBES, _abp, max_actions=1, cube_bearing=math.pi)
    assert [s.camera_aspect for s in ep.steps] == [None, None]
    assert all(s.true_aspect for s in ep.steps)  # the truth is logged beside ...
    assert all(abs(s.object_belief - 1 / 30) < 1e-12 for s in ep.steps)  # ... never fed to the belief


def test_a_find_task_in_physics_raises_the_belief_that_the_cube_is_the_wanted_model():
    """Sec. 5.4.2's find by model (o_24): the camera's views after an action raise the belief in
    the task cell the truth is in (c1: the cube is o_24), which the episode reports per step."""
    from ubot.belief.tasks import task_from_spec
    from ubot.diagrams.physical_world import run_physical_episode

    names = {c.name: c for c in CUBES}
    ep = run_physical_episode(names["o_24"], CUBES, _abp, max_actions=1,
                              task=lambda m: task_from_spec(m, "find-model", "o_24"))
    assert ep.task == "find o_24"
    assert ep.cells[0][0] == 1  # by the truth the cube is in c1
    first, after = ep.steps[0], ep.steps[1]
    assert after.task_belief > first.task_belief, (first, after)
    # for a find by model, the task cell's belief is the target's object belief
    assert after.task_belief == pytest.approx(after.object_belief)


def test_task_specs_name_what_is_wrong():
    from ubot.belief.tasks import parse_faces, task_from_spec

    model = compile_arcube_set(CUBES)
    assert parse_faces("front=1, top=4") == {"front": 1, "top": 4}
    with pytest.raises(ValueError, match="'top:4' must be POSITION=TAG"):
        parse_faces("front=1,top:4")
    with pytest.raises(ValueError, match="target 'o_99' is not a model"):
        task_from_spec(model, "find-model", "o_99")
    with pytest.raises(ValueError, match="unknown position 'up'"):
        task_from_spec(model, "orient", faces={"up": 4})
    with pytest.raises(ValueError, match="unknown task 'sort'"):
        task_from_spec(model, "sort")
    t = task_from_spec(model, "orient")
    assert t.kind == "orient" and t.goal_cell == 1 and t.cell_of_node.sum() > 0
