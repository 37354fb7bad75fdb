"""Counting a physical episode's actions as the ATG's rows (ubot.belief.episode_transitions) and
learning tables from a recognition sweep's episodes (``ubot learn-transitions --from-episodes``).

Expected rows and labels are worked out by hand from the cube's faces: +x front, -x back, +y
right, -y left, +z top, -z bottom at node R00-sq; an ORBIT+90 or a face turn of 90 deg brings the
right face in front (the cube turned -90 deg about the vertical in the view)."""

from __future__ import annotations

import json
from dataclasses import replace

import pytest

from ubot.belief.arcube import named_model_set
from ubot.belief.episode_transitions import count_transitions, episode_transitions

CUBE = named_model_set(30)[3]
FRONT, BACK, RIGHT, LEFT, TOP, BOTTOM = CUBE.labeling


def square(a: int, b: int) -> str:
    return f"2:{min(a, b)}-{max(a, b)}"


def corner(top: int, front: int, right: int) -> str:
    t = (top, front, right)
    i = t.index(min(t))
    t = t[i:] + t[:i]
    return f"3:{t[0]}-{t[1]}-{t[2]}"


def episode(actions, truth, camera, failed=False):
    return {"cube": CUBE.name, "actions": actions, "truth": truth, "camera": camera, "failed": failed}


def test_a_push_counts_the_corner_the_camera_saw_and_a_face_push_the_face_it_acted_on():
    uniform = replace(CUBE, mass_face=None)
    rec = episode(["PUSH", "PUSH"], ["R00-sq", "R00-sq", "R00-sq"],
                  [square(TOP, FRONT), corner(TOP, FRONT, RIGHT), None])
    first, second = episode_transitions(rec, uniform)
    # a pivot the poses round to the square node, seen as the corner with the right face: minus
    assert (first.row, first.label, first.by) == ("PUSH|uniform", "minus", "camera")
    # no aspect after the second: the poses' node counts
    assert (second.row, second.label, second.by) == ("PUSH|uniform", "straight", "poses")
    # a right-heavy cube: PUSH acts on the front (mass on the right), PUSH+90 on the right face (mass in front)
    heavy = replace(CUBE, mass_face=2)
    rec = episode(["PUSH", "PUSH+90"], ["R00-sq", "R00-sq", "R00-sq"],
                  [square(TOP, FRONT), square(TOP, FRONT), square(TOP, RIGHT)])
    first, second = episode_transitions(rec, heavy)
    assert (first.row, first.label) == ("PUSH|right", "straight")
    assert (second.row, second.label, second.by) == ("PUSH|front", "straight", "camera")


def test_flips_and_orbits_count_by_the_aspect_they_left_in_view():
    rec = episode(["FLIP", "ORBIT+90", "ORBIT+90", "ORBIT+90"], ["R00-sq"] * 5,
                  [square(TOP, FRONT),
                   square(FRONT, BOTTOM),  # a quarter turn: the front on top, the bottom in front
                   square(TOP, RIGHT),  # landed where commanded (the right face in front)
                   corner(TOP, RIGHT, BACK),  # one 45 deg bin further: the corner of the right and back faces
                   corner(TOP, FRONT, RIGHT)])  # one bin short: the corner of the front and right faces
    flip, *orbits = episode_transitions(rec, replace(CUBE, mass_face=None))
    assert (flip.row, flip.label) == ("FLIP|uniform", "q=1")
    # each ORBIT's start is the truth before it (here always R00-sq), so the three are counted apart
    assert [(o.row, o.label) for o in orbits] == [("ORBIT+90", "d=+0"), ("ORBIT+90", "d=+1"), ("ORBIT+90", "d=-1")]


def test_a_failed_last_action_and_an_unmodelled_one_are_not_counted():
    rec = episode(["PUSH", "FLIP"], ["R00-sq", "R02-sq", "R00-sq"], [square(TOP, FRONT), None, None], failed=True)
    push, flip = episode_transitions(rec, replace(CUBE, mass_face=None))
    assert push.by == "unmodelled" and push.label is None  # a PUSH that turned the cube onto another face
    assert flip.by == "failed" and flip.label is None
    counts, tally = count_transitions([push, flip])
    assert counts == {} and tally == {"unmodelled": 1, "failed": 1}
    with pytest.raises(ValueError, match=f"{CUBE.name}.*2 actions need 3 truth"):
        episode_transitions(episode(["PUSH", "FLIP"], ["R00-sq"], [None]), CUBE)


def _row(key: str, record: dict, method: str = "random") -> str:
    return json.dumps({"key": key, "sweep": "recognition", "config": {"size": 30, "method": method},
                       "trial": 0, "seed": 1, "record": record, "code": {"describe": "test"}}) + "\n"


def _uniform_pushes() -> tuple[dict, dict]:
    """Two one-PUSH episodes of a uniform cube at R00-sq: the camera sees the corner with the right
    face after it (a minus pivot), or the same square aspect (straight)."""
    uniform = next(c for c in named_model_set(30) if c.mass_face is None)
    F, B, R, L, T, D = uniform.labeling
    pivot = {"cube": uniform.name, "actions": ["PUSH"], "truth": ["R00-sq", "R00-sq"],
             "camera": [square(T, F), corner(T, F, R)], "failed": False}
    return pivot, dict(pivot, camera=[square(T, F), square(T, F)])


def test_learn_transitions_from_episodes_replaces_the_rows_they_reached_and_keeps_the_others(tmp_path, capsys):
    from ubot.belief.learned import read_learned, write_learned
    from ubot.cli import main

    pivot, straight = _uniform_pushes()
    results = tmp_path / "recognition.jsonl"
    results.write_text(_row("a", pivot) + _row("b", pivot) + _row("c", straight) + _row("c", straight))
    base = write_learned(tmp_path / "base.json", {"PUSH|uniform": {"straight": 12}, "LIFT|top": {"q=2": 3}},
                         {"PUSH|uniform": 30.0, "LIFT|top": 25.0}, provenance={"command": "base run"})
    out = tmp_path / "learned.json"
    assert main(["learn-transitions", "--from-episodes", str(results), "--merge", str(base), "--out", str(out)]) == 0
    t = read_learned(out)
    assert t.counts["PUSH|uniform"] == {"minus": 2, "straight": 1}  # the duplicated row "c" once
    assert t.counts["LIFT|top"] == {"q=2": 3} and t.costs["LIFT|top"] == 25.0  # not reached: kept
    assert t.costs["PUSH|uniform"] == 30.0  # the episodes time no single skill: the trials' mean stays
    assert t.provenance["episodes"] == 3 and t.provenance["by"] == {"camera": 3}
    assert t.provenance["rows_kept"] == ["LIFT|top"] and t.provenance["merged_from"][0]["command"] == "base run"
    # a file of another sweep is refused by name, and the learned file stays as it was
    other = tmp_path / "table51.jsonl"
    other.write_text(_row("a", pivot).replace('"recognition"', '"table51"'))
    assert main(["learn-transitions", "--from-episodes", str(other), "--out", str(out)]) != 0
    # an episode whose truth names no ATG node: the error names the file, the row and the node
    broken = tmp_path / "broken.jsonl"
    broken.write_text(_row("z", dict(pivot, truth=["R00-sq", "R99-sq"])))
    assert main(["learn-transitions", "--from-episodes", str(broken), "--out", str(out)]) != 0
    err = capsys.readouterr().err
    assert "broken.jsonl: row 'z'" in err and "'R99-sq'" in err, err
    assert read_learned(out).counts["PUSH|uniform"] == {"minus": 2, "straight": 1}


def test_learn_transitions_pools_several_episode_files_and_counts_an_episode_in_two_once(tmp_path, capsys):
    from ubot.belief.learned import read_learned
    from ubot.cli import main

    pivot, straight = _uniform_pushes()
    random_runs, abp_runs = tmp_path / "random.jsonl", tmp_path / "abp.jsonl"
    random_runs.write_text(_row("seed=1/a", pivot) + _row("seed=1/b", straight))
    # the ABP file repeats episode seed=1/b (the same key: the same trial), and adds two of its own
    abp_runs.write_text(_row("seed=1/b", straight) + _row("seed=2/c", pivot, "abp")
                        + _row("seed=2/d", straight, "abp"))
    out = tmp_path / "learned.json"
    assert main(["learn-transitions", "--from-episodes", str(random_runs), str(abp_runs), "--out", str(out)]) == 0
    t = read_learned(out)
    assert t.counts["PUSH|uniform"] == {"minus": 2, "straight": 2}
    assert t.provenance["episodes"] == 4 and t.provenance["seeds"] == ["seed=1", "seed=2"]
    assert t.provenance["policies"] == {"abp/handbuilt": 2, "random": 2}
    assert str(abp_runs) in t.provenance["command"]
    # a bad row in the second file is named by that file
    abp_runs.write_text(_row("seed=2/z", dict(pivot, truth=["R00-sq", "R99-sq"]), "abp"))
    assert main(["learn-transitions", "--from-episodes", str(random_runs), str(abp_runs), "--out", str(out)]) != 0
    err = capsys.readouterr().err
    assert "abp.jsonl: row 'seed=2/z'" in err, err
    assert read_learned(out).provenance["episodes"] == 4
