"""ARcube skills in the contact simulation (issue 13): a few seeded executions, asserting what
the physics gave (no teleporting: the cube and the robot end where the simulation put them)."""

from __future__ import annotations

import math

import numpy as np
import pytest

from ubot.belief.arcube import aspect_key, named_model_set, node_name, outcome_distribution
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
    expected = outcome_distribution(out.node_before, "ORBIT+90", None)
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


# ------------------------------------------------------------------ learned tables
def test_learned_orbit_rows_replace_the_hand_built_ones(tmp_path):
    from ubot.belief.arcube import ACTIONS, arcube_blocks, compile_arcube_set
    from ubot.belief.learned import read_learned, write_learned

    counts = {"ORBIT+90": {"d=+0": 3, "d=+1": 9}}  # the physics overshoots more often than the hand-built 0.15
    path = write_learned(tmp_path / "t.json", counts, {"ORBIT+90": 11.5}, prior_weight=2.0,
                         provenance={"command": "test"})
    learned = read_learned(path)
    row = learned.rows["ORBIT+90"]
    assert abs(row["d=+1"] - (9 + 2 * 0.15) / 14) < 1e-12 and abs(sum(row.values()) - 1) < 1e-12
    model = compile_arcube_set(CUBES, learned=learned)
    a = ACTIONS.index("ORBIT+90")
    T_hand, cost_hand = arcube_blocks(None)
    T = model.classes[0].blocks
    n = 0
    assert abs(T[a, n].max() - max(row.values())) < 1e-12 and abs(T_hand[a, n].max() - 0.6) < 1e-12
    assert model.classes[0].cost[a, n] == 11.5 and cost_hand[a, n] == 40.0  # the measured duration is the cost
    other = ACTIONS.index("ORBIT+45")
    assert np.array_equal(T[other], T_hand[other])  # rows not learned stay hand-built


def test_a_merged_files_provenance_lists_each_run_once_newest_first():
    """Session 15's committed file nested seven runs seven deep; the runs come out flat, newest
    first, whether the file nests them (older files) or lists them (merge of a merge)."""
    from ubot.belief.learned import merged_runs

    orbit = {"command": "orbit", "trials": 42}
    nested = {"command": "manual 2", "merged_from": {"command": "manual 1", "merged_from": orbit}}
    assert merged_runs(nested) == [{"command": "manual 2"}, {"command": "manual 1"}, orbit]
    listed = {"command": "manual 3", "merged_from": merged_runs(nested)}
    assert [r["command"] for r in merged_runs(listed)] == ["manual 3", "manual 2", "manual 1", "orbit"]
    assert merged_runs({}) == []


def test_learned_table_errors_name_action_and_outcome(tmp_path):
    import json

    from ubot.belief.learned import LearnedTableError, read_learned

    def write(doc):
        p = tmp_path / "bad.json"
        p.write_text(json.dumps(doc))
        return p

    base = {"format": "ubot-learned-arcube/1", "actions": {"ORBIT+90": {"outcomes": {"d=+0": 0.7, "d=+1": 0.2}}}}
    with pytest.raises(LearnedTableError, match=r"ORBIT\+90: outcome probabilities sum to 0.9"):
        read_learned(write(base))
    base["actions"]["ORBIT+90"]["outcomes"] = {"d=+0": 0.5, "sideways": 0.5}
    with pytest.raises(LearnedTableError, match="unknown outcome 'sideways'"):
        read_learned(write(base))
    base["actions"] = {"TELEPORT": {"outcomes": {"d=+0": 1.0}}}
    with pytest.raises(LearnedTableError, match="'TELEPORT' is not learnable"):
        read_learned(write(base))


def test_orbit_offset_reads_the_landing_bin():
    from ubot.diagrams.skill_trials import orbit_offset

    start = 0
    table = outcome_distribution(start, "ORBIT+90", None)
    likely = max(table, key=table.get)
    assert orbit_offset(start, likely, 2) == 0
    one_more = max(outcome_distribution(start, "ORBIT+135", None).items(), key=lambda kv: kv[1])[0]
    assert orbit_offset(start, one_more, 2) == 1
