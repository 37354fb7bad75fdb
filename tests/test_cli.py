"""The ``ubot`` command line: export, view --html, bench --json, errors."""

import json

import numpy as np
import pytest
from pydrake.multibody.parsing import Parser
from pydrake.multibody.plant import AddMultibodyPlantSceneGraph, MultibodyPlant
from pydrake.systems.framework import DiagramBuilder

from ubot.bench import plant as bench_plant
from ubot.plant.generate import HAND_RUBBER
from ubot.cli import build_parser, main
from ubot.diagrams.visualize import start_meshcat


@pytest.mark.parametrize("fmt", ["urdf", "sdf"])
def test_export_writes_a_model_drake_parses_strictly(tmp_path, fmt, capsys):
    out = tmp_path / f"ubot7.{fmt}"
    assert main(["export", "--variant", "ubot7", "--format", fmt, "-o", str(out)]) == 0
    builder = DiagramBuilder()
    plant, scene_graph = AddMultibodyPlantSceneGraph(builder, 1e-3)  # with a SceneGraph: collisions parsed too
    parser = Parser(plant)
    parser.SetStrictParsing()
    parser.AddModels(str(out))
    plant.Finalize()
    assert plant.num_actuators() == 14
    inspector = scene_graph.model_inspector()
    hand = [g for g in inspector.GetAllGeometryIds() if inspector.GetName(g).endswith("left_hand_collision")]
    props = inspector.GetProximityProperties(hand[0])
    assert props.GetProperty("hydroelastic", "hydroelastic_modulus") == pytest.approx(HAND_RUBBER.hydroelastic_modulus)
    assert props.GetProperty("material", "coulomb_friction").static_friction() == pytest.approx(1.1)
    assert "wrote" in capsys.readouterr().out


def test_export_to_a_directory_fails_cleanly(tmp_path, capsys):
    assert main(["export", "--variant", "ubot6", "-o", str(tmp_path)]) == 2
    assert "is a directory" in capsys.readouterr().err
    assert list(tmp_path.iterdir()) == [], "nothing half-written left behind"


def _meshcat_commands(html: str) -> list[dict]:
    """The MeshCat commands a static page replays (base64 msgpack in ``fetch("data:...")`` calls)."""
    import base64
    import re

    import msgpack

    return [msgpack.unpackb(base64.b64decode(m))
            for m in re.findall(r"data:application/octet-binary;base64,([A-Za-z0-9+/=]+)", html)]


def test_view_html_writes_a_standalone_page(tmp_path):
    """The page replays the robot's scene: every body of uBot-6 is in it, placed where the
    plant puts it in the prone posture."""
    from ubot.plant.build import make_plant
    from ubot.plant.postures import apply_posture, posture

    out = tmp_path / "prone.html"
    assert main(["view", "--variant", "ubot6", "--posture", "prone", "--html", str(out)]) == 0
    html = out.read_text()
    assert html.lstrip().startswith("<!DOCTYPE html>") and "Drake MeshCat" in html
    placed = {c["path"]: np.reshape(c["matrix"], (4, 4)).T for c in _meshcat_commands(html)
              if c["type"] == "set_transform" and c["path"].startswith("/drake/ubot/ubot6/")}
    plant, _, model = make_plant("ubot6")
    ctx = plant.CreateDefaultContext()
    apply_posture(model, ctx, posture(model, "prone"))
    bodies = [plant.get_body(i) for i in plant.GetBodyIndices(model.instance)]
    shown = [b for b in bodies if f"/drake/ubot/ubot6/{b.name()}" in placed]
    assert {"base", "trunk", "head", "left_wheel_link", "right_forearm"} <= {b.name() for b in shown}
    for body in shown:
        X = plant.EvalBodyPoseInWorld(ctx, body).GetAsMatrix4()
        assert np.allclose(placed[f"/drake/ubot/ubot6/{body.name()}"], X, atol=1e-6), body.name()
    base_z = placed["/drake/ubot/ubot6/base"][2, 3]
    assert base_z == pytest.approx(posture(model, "prone").base_height, abs=1e-6)


def test_bench_plant_json_has_documented_keys(tmp_path, capsys):
    out = tmp_path / "plant.json"
    assert main(["bench", "plant", "--duration", "0.2", "--json", str(out)]) == 0
    figures = json.loads(out.read_text())
    assert set(figures) == set(bench_plant.KEYS)
    assert all(figures[k] > 0 for k in figures if k.endswith("_rtf"))
    table = capsys.readouterr().out
    assert "real-time factor" in table and "prone" in table


def test_bench_pomdp_json_has_documented_keys(tmp_path, capsys):
    from ubot.bench import pomdp as bench_pomdp

    out = tmp_path / "pomdp.json"
    assert main(["bench", "pomdp", "--runs", "2", "--steps", "20", "--episodes", "1", "--hallway-budget", "0.5",
                 "--large-budget", "0.6",
                 "--first-beliefs", "1", "--json", str(out)]) == 0
    figures = json.loads(out.read_text())
    assert set(figures) == set(bench_pomdp.KEYS)
    assert all(np.isfinite(v) for v in figures.values())
    # the optimum is computed by the bench (not quoted): the literature's value, inside HSVI's bracket
    assert figures["tiger_optimum"] == pytest.approx(19.3714, abs=1e-4) and figures["tiger_optimum_gap"] <= 1e-5
    assert figures["tiger_hsvi_lower"] <= figures["tiger_optimum"] + 1e-5 <= figures["tiger_hsvi_upper"] + 2e-5
    assert figures["door_optimal_cost_s"] > 0 and {figures["door_pbvi_right"], figures["door_hsvi_right"]} <= {0.0, 1.0}
    assert "ARcube ORIENT" in capsys.readouterr().out


def test_bad_duration_is_an_error(capsys):
    assert main(["bench", "plant", "--duration", "-1"]) == 2
    assert "--duration" in capsys.readouterr().err


def test_demo_plans_fig_6_1_drives_it_and_writes_its_pages(tmp_path, capsys):
    from ubot.demo import run_demo

    assert run_demo(tmp_path / "demo.html") == 0
    out = capsys.readouterr().out
    assert (tmp_path / "demo.html").stat().st_size > 1_000_000  # a recording, not an empty scene
    assert (tmp_path / "postures.html").exists() and (tmp_path / "balance.html").exists()
    # the pieces the plan made, each with its planned time beside the simulated one
    assert out.count("balancing ") >= 2 and "prone crossing" in out, out
    assert "planned [s]" in out and "simulated [s]" in out and "reached the goal" in out
    assert "FAILED" not in out and "MISMATCH" not in out and "fell: False" in out
    import json

    import numpy as np

    doc = json.loads((tmp_path / "demo.json").read_text())
    assert doc["reached"] and doc["final_error_m"] < 0.2
    assert [s["kind"] for s in doc["segments"]] == ["balancing", "prone crossing", "balancing"]
    crossing = doc["segments"][1]
    D, U = map(np.array, crossing["planned_cells"])
    # the oriented prone footprint (0.92 m wide with its margin) fits the 0.96 m corridors: scooting
    # being faster, the plan goes down in the first (x = 1.64 m) and gets up in the second
    assert D[0] < 4.2 and U[0] > 5.0, "the planner went down before the table and up after it"
    assert np.linalg.norm(np.array(crossing["start"][:2]) - D) < 0.1  # went down where planned
    assert np.linalg.norm(np.array(crossing["end"][:2]) - U) < 0.15  # and stood up there
    # the durations are the simulation's: longer than the plan's Table 6.1 times, within the 1.5x
    assert doc["planned_time_s"] < doc["executed_time_s"] < 1.5 * doc["planned_time_s"]
    assert all(s["executed_time_s"] > 0 and s["executed_time_s"] != s["planned_time_s"] for s in doc["segments"])


def test_demo_fails_with_a_reason_when_the_table_is_too_low_to_pass(tmp_path, capsys):
    from ubot.demo import run_demo

    assert run_demo(tmp_path / "demo.html", extra_pages=False, table_height=0.3) == 1
    out = capsys.readouterr().out
    assert "demo FAILED" in out and "no plan" in out


def _bench_names():
    from ubot.bench import BENCHMARKS

    return list(BENCHMARKS)


@pytest.mark.parametrize("name", _bench_names())
def test_every_bench_help_documents_its_json_keys(name, capsys):
    """``ubot bench NAME --help`` lists exactly the keys ``--json`` writes, each with its own
    description (a key added, dropped or renamed without its line would fail)."""
    import importlib

    from ubot.bench import BENCHMARKS

    with pytest.raises(SystemExit):
        build_parser().parse_args(["bench", name, "--help"])
    text = capsys.readouterr().out
    assert "JSON keys (--json FILE):" in text
    rows = {}
    for line in text.split("JSON keys (--json FILE):", 1)[1].splitlines():
        if line.strip():
            key, description = line.strip().split(None, 1)
            rows[key] = description
    assert rows == importlib.import_module(BENCHMARKS[name]).KEYS


def test_demo_rejects_a_nonsense_table_height(capsys):
    assert main(["demo", "--table-height", "-1"]) == 2
    assert "--table-height" in capsys.readouterr().err


def test_simulate_postures_runs_a_transition_and_routes_through_table_3_3(capsys):
    assert main(["simulate", "postures", "--through", "four_point_elbow", "prone"]) == 0
    out = capsys.readouterr().out
    assert "four_point_elbow -> prone" in out and " ok" in out
    # a posture without a controller on the way is refused, naming it
    assert main(["simulate", "postures", "--through", "prone", "three_point_hand_left"]) == 2
    assert "three_point_hand_left" in capsys.readouterr().err


def test_simulate_balance_holds_speed_and_turn_each_until_its_own_change(monkeypatch, capsys):
    """``--speed`` and ``--turn`` are two signals: a turn started at 2 s goes on through the
    speed change at 3 s, whatever order the options come in."""
    from ubot.diagrams import balancing
    from ubot.diagrams.balancing import command_rows

    expected = [(0.0, 0.0, 0.0), (1.0, 0.5, 0.0), (2.0, 0.5, 0.6), (3.0, 0.0, 0.6), (4.0, 0.0, 0.0)]
    assert command_rows([(3.0, 0.0), (1.0, 0.5)], [(4.0, 0.0), (2.0, 0.6)]) == expected
    assert command_rows() == [(0.0, 0.0, 0.0)]
    assert command_rows([(0.0, 0.2), (0.0, 0.3)], []) == [(0.0, 0.3, 0.0)], "the later of two entries at one time"
    seen = []

    def fake(scenario, meshcat=None, record=False):  # capture what the CLI asks for, skip the physics
        seen.append(scenario)
        raise SystemExit(0)

    monkeypatch.setattr(balancing, "simulate_balance", fake)
    with pytest.raises(SystemExit):
        main(["simulate", "balance", "--duration", "5", "--speed", "0.5@1", "--turn", "0.6@2", "--speed", "0@3",
              "--turn", "0@4"])
    assert seen and seen[0].commands == expected


def test_simulate_skill_builds_its_scene_then_refuses_an_orbit_off_the_atgs_angles(capsys):
    from ubot.cli import main

    assert main(["simulate", "skill", "orbit", "--theta", "30"]) == 2
    assert "--theta = 30.0 deg must be a non-zero multiple of 45" in capsys.readouterr().err


@pytest.mark.parametrize("argv, names", [
    (["--template", "o_7,o_99"], "'o_99' not in the |M| = 30 set"),
    (["--template", "o_1,o_2,o_3"], "3 cubes, expected 1 or 2"),
    (["--search", "o_1"], "1 cubes, expected 2"),
    (["--template-rotations", "1,99"], "rotation indices in 0..23"),
    (["--search-poses", "2:x,0:0"], "ROT:YAW_DEG"),
    (["--search-poses", "2:0,0:inf"], "not finite"),
    (["--max-actions", "0"], "--max-actions = 0"),
    (["--seed", "-1"], "--seed = -1"),
    (["--search-poses", "2:0"], "1 ROT:YAW pairs, expected 2"),
])
def test_simulate_structure_copy_refuses_bad_arguments_before_simulating(capsys, argv, names):
    """Exit 2 with one line naming the option and the bad value; nothing is simulated."""
    from ubot.cli import main

    assert main(["simulate", "structure-copy", *argv]) == 2
    err = capsys.readouterr().err
    assert names in err, err
