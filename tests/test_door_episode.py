"""The door domain (Sec. 6.5) in physics: the camera says whether the door is open, and
the environment-ATG planner acts on it."""

from __future__ import annotations

import numpy as np
import pytest


@pytest.fixture(scope="module")
def at_the_viewpoint():
    """uBot-6 balancing at the door's viewpoint, facing the door: its [q; v]."""
    from pydrake.math import RigidTransform

    from ubot.navigation.scenarios import DOOR_PLACES
    from ubot.plant.build import make_plant
    from ubot.plant.postures import apply_posture, posture

    plant, _, model = make_plant("ubot6")
    ctx = plant.CreateDefaultContext()
    x, y = DOOR_PLACES["door_view"]
    apply_posture(model, ctx, posture(model, "balancing"), RigidTransform([x, y, 0.0]))
    return plant.GetPositionsAndVelocities(ctx, model.instance).copy(), (x, y)


@pytest.mark.parametrize("door_open", [True, False])
def test_one_depth_frame_tells_an_open_door_from_a_shut_one_despite_odometry_error(at_the_viewpoint, door_open):
    from ubot.diagrams.door_episode import look_at_door
    from ubot.navigation.scenarios import door_world

    state, (x, y) = at_the_viewpoint
    # the believed pose off by 12 cm and 4.6 degrees, as after a few metres of dead reckoning
    view = look_at_door(door_world(door_open), state, (x - 0.12, y + 0.1, -0.08))
    assert view.state == ("open" if door_open else "closed"), view
    assert view.door_pixels >= 100
    assert (view.beyond if door_open else view.on_leaf) >= 0.9 * view.door_pixels, view


def test_a_door_out_of_view_gives_no_aspect(at_the_viewpoint):
    """Believed to face away from the door, the robot expects no door pixels: no observation."""
    from ubot.diagrams.door_episode import look_at_door
    from ubot.navigation.scenarios import door_world

    state, (x, y) = at_the_viewpoint
    view = look_at_door(door_world(False), state, (x, y, np.pi))
    assert view.state is None and view.door_pixels == 0


def test_the_camera_sees_the_door_shut_and_the_planner_turns_back_for_the_corridor():
    """Sec. 6.5: with the door unknown (P(open) = 0.5) the planner goes to look; the camera
    sees it shut (no ground truth is read), the belief drops to zero and the next decision is
    the way round.  One action driven in the contact simulation, then the planner's next
    decision."""
    from ubot.diagrams.door_episode import physical_door_episode

    ep = physical_door_episode(False, max_actions=1)
    assert ep.decisions == ["goto:door_view"], (ep.decisions, ep.reason)
    look = ep.steps[0]
    assert look.view is not None and look.view.state == "closed"
    assert look.observation == "door_view/balancing/door1:closed" and look.p_open < 1e-6
    assert not ep.reached and "after 1 action" in ep.reason  # stopped by max_actions
    assert ep.next_action == "goto:A"  # back, for the corridor round
    # a simulated drive (turning to face the door included), not the ATG's 2.2 s straight-line cost
    assert 3.0 < look.executed_s < 15.0, look.executed_s
