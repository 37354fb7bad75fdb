"""Table 5.2 as a sweep (issue 14): trials paired across methods and models, started where their seed says."""

from __future__ import annotations

import argparse
import math

import numpy as np
import pytest

from ubot.belief.arcube import aspect_key, named_model_set, node_name, node_of_view, view_rotation, ROTATIONS
from ubot.sweep import recognition as rec
from ubot.sweep.spec import trial_specs


def _args(**kw):
    p = argparse.ArgumentParser()
    rec.add_arguments(p)
    return p.parse_args([f"--{k.replace('_', '-')}={v}" for k, v in kw.items()])


def test_every_method_and_model_meets_the_same_cube_in_the_same_pose():
    """Common random numbers: the seed of trial i depends on i only, so ABP (hand-built and learned)
    and random face the same cube from the same start; different indices differ."""
    configs = rec.configs(_args())
    assert {(c["method"], c["model"]) for c in configs} == {("abp", "handbuilt"), ("abp", "learned"),
                                                            ("random", "handbuilt")}
    specs = trial_specs(configs, 4, 0, rec.SEED_FIELDS)
    by_index: dict = {}
    for s in specs:
        by_index.setdefault(s.trial, set()).add(s.seed)
    assert all(len(seeds) == 1 for seeds in by_index.values())
    poses = [rec.start_pose(next(iter(by_index[i]))) for i in range(4)]
    assert len({(p["cube"], p["rotation"], round(p["yaw_deg"], 6)) for p in poses}) == 4
    for p in poses:
        assert 0 <= p["cube"] < rec.SIZE and 0 <= p["rotation"] < 24
        k = round(p["yaw_deg"] / 45.0)
        assert abs(p["yaw_deg"] - 45.0 * k) <= rec.YAW_JITTER_DEG  # a clear node, not between two


def test_bad_max_actions_is_named():
    with pytest.raises(ValueError, match="--max-actions = 0"):
        rec.configs(_args(max_actions=0))


def test_the_action_set_is_a_named_config_field():
    """``--faces front`` keeps PUSH / LIFT / FLIP to the face in front (the set before Sec. 5.2.1's face
    parameter), ``all`` (default) is the thesis's; a bad value in a config is named before any physics."""
    assert {c["faces"] for c in rec.configs(_args())} == {"all"}
    assert {c["faces"] for c in rec.configs(_args(faces="front"))} == {"front"}
    with pytest.raises(ValueError, match="'faces' = 'back'"):
        rec.trial({"size": 30, "method": "abp", "model": "handbuilt", "max_actions": 1, "faces": "back"}, 0)


def test_the_symbolic_column_takes_the_physical_runs_action_set():
    """The same cube and start in the symbolic world: with the front face only the ABP needs more actions
    on these seeds than with every face (Table 5.1 measured 6.2 against 4.15 at |M| = 30)."""
    from ubot.belief.tasks import recognition

    model, _ = rec._planning_model("handbuilt")
    task = recognition(model)
    n = {faces: [rec._symbolic(model, task, f"o_{i}", 2 * i % 48, 100 + i, 30, faces)["actions"] for i in range(12)]
         for faces in (True, False)}
    assert sum(n[False]) > sum(n[True])


@pytest.mark.slow
def test_a_physical_trial_starts_at_its_seeds_node_and_counts_its_actions():
    """One action in the contact simulation: the cube stands in the start pose its seed drew (the
    node from the poses equals the one computed here from the rotation and yaw), the camera saw
    it, the action is counted once, and the symbolic world's episode sits beside it."""
    from pydrake.math import RotationMatrix

    config = {"size": 30, "method": "abp", "model": "handbuilt", "max_actions": 1}
    seed = trial_specs([config], 2, 3, rec.SEED_FIELDS)[1].seed
    pose = rec.start_pose(seed)
    R_WO = RotationMatrix.MakeZRotation(math.radians(pose["yaw_deg"])).matrix() @ ROTATIONS[pose["rotation"]]
    node, _ = node_of_view(view_rotation(R_WO, np.array([1.0, 0.0, 0.25]), np.zeros(3)))
    r = rec.trial(config, seed)
    cube = named_model_set(30)[pose["cube"]]
    assert r["cube"] == cube.name and r["start_node"] == node_name(node)
    assert r["camera"][0] == aspect_key(cube.labeling, node)
    assert r["n_actions"] == len(r["actions"]) == 1 and len(r["belief"]) == 2
    assert r["reason"] == "action limit (1)" and not r["failed"]
    assert r["belief"][1] > 1 / 30
    assert r["symbolic"]["actions"] >= 1


def test_node_names_parse_back_to_their_nodes_and_bad_ones_are_named():
    from ubot.belief.arcube import N_NODES, node_from_name

    assert [node_from_name(node_name(n)) for n in range(N_NODES)] == list(range(N_NODES))
    with pytest.raises(ValueError, match="R24-sq"):
        node_from_name("R24-sq")


def test_the_bench_pairs_learned_and_hand_built_episodes_by_trial_and_tests_the_difference():
    from ubot.bench.recognition import paired_actions

    def row(method, model, trial, n):
        return {"config": {"method": method, "model": model}, "trial": trial, "record": {"n_actions": n}}

    rows = [row("abp", "handbuilt", 0, 3), row("abp", "handbuilt", 1, 5), row("abp", "handbuilt", 2, 4),
            row("abp", "handbuilt", 3, 2),  # no learned episode for trial 3: not a pair
            row("abp", "learned", 2, 1), row("abp", "learned", 0, 2), row("abp", "learned", 1, 3),
            row("random", "handbuilt", 0, 10)]  # random is no planning model: never paired
    mean, p, pairs = paired_actions(rows)
    # differences -1, -2, -3; three of one sign: exact two-sided signed-rank p = 2 / 2**3
    assert pairs == 3 and mean == pytest.approx(-2.0) and p == pytest.approx(0.25)
    ties = [row("abp", m, t, 4) for m in ("handbuilt", "learned") for t in range(3)]
    assert paired_actions(ties) == (0.0, 1.0, 3)
    assert paired_actions(rows[:4])[2] == 0
