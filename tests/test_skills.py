"""ARcube skills in the contact simulation (issue 13): a few seeded executions, asserting what
the physics gave (no teleporting: the cube and the robot end where the simulation put them)."""

from __future__ import annotations

import math

import numpy as np
import pytest

from ubot.belief.arcube import _outcomes, aspect_key, named_model_set, node_name
from ubot.systems.orbit import orbit_phases

CUBES = named_model_set(30)


def test_orbit_phases_are_checked_and_signed():
    assert [k for k, _ in orbit_phases(math.pi / 2, 1.0)] == ["turn", "arc", "turn"]
    assert orbit_phases(math.pi / 2, 1.0)[0][1] == -math.pi / 2  # counter-clockwise: turn right first
    assert orbit_phases(-math.pi / 4, 1.0)[0][1] == math.pi / 2
    with pytest.raises(ValueError, match="theta"):
        orbit_phases(4.0, 1.0)
    with pytest.raises(ValueError, match="radius"):
        orbit_phases(1.0, 0.1)


@pytest.mark.slow
def test_orbit_90_lands_in_its_bin_seen_by_the_camera_while_balancing():
    from ubot.diagrams.skills import MakeSkillScene, SkillSceneConfig, run_orbit

    cube = CUBES[0]
    scene = MakeSkillScene(SkillSceneConfig(cube, library_cubes=CUBES))
    out = run_orbit(scene, math.pi / 2)
    assert out.ok, out.status
    expected = _outcomes(out.node_before, "ORBIT+90", None)
    assert out.node_after == max(expected, key=expected.get), (node_name(out.node_before), node_name(out.node_after))
    assert out.node_error_deg < 10
    # the robot went a quarter circle about the cube and faces it (poses from the plant)
    to_robot = out.robot_xy - out.cube_xy
    assert abs(np.linalg.norm(to_robot) - scene.config.distance) < 0.08
    bearing = math.atan2(-to_robot[1], -to_robot[0])
    assert abs(math.remainder(out.robot_yaw - bearing, 2 * math.pi)) < math.radians(8)
    assert abs(math.degrees(math.atan2(to_robot[1], to_robot[0])) - (-90)) < 8  # started at 180 deg: +90 -> 270
    # balanced throughout, and the duration came from the controllers (turn, arc, turn)
    assert out.max_pitch_error_deg < 12
    assert 5.0 < out.duration < 30.0
    # the camera saw the aspects of the start and end nodes
    assert out.camera_aspect_before == aspect_key(cube.labeling, out.node_before)
    assert out.camera_aspect_after == aspect_key(cube.labeling, out.node_after)
