"""Every bad input of issue 19 as a regression test: refused with the project's own error,
naming the place (file:line and token, JSON path, field), before anything is built."""

import numpy as np
import pytest

from ubot.belief import pomdp_file
from ubot.belief.pomdp_file import PomdpParseError, parse_pomdp, read_pomdp

TIGER = """discount: 0.95
values: reward
states: tiger-left tiger-right
actions: listen open-left open-right
observations: tiger-left tiger-right
start: uniform
T: listen
identity
T: open-left
uniform
T: open-right
uniform
O: listen
0.85 0.15
0.15 0.85
O: open-left
uniform
O: open-right
uniform
R: listen : * : * : * -1
R: open-left : tiger-left : * : * -100
R: open-left : tiger-right : * : * 10
R: open-right : tiger-left : * : * 10
R: open-right : tiger-right : * : * -100
"""


def _bad(text, tmp_path, line, token, match):
    path = tmp_path / "bad.pomdp"
    path.write_text(text)
    with pytest.raises(PomdpParseError, match=match) as err:
        read_pomdp(path)
    assert (err.value.line, err.value.token) == (line, token), str(err.value)
    assert str(err.value).startswith(f"{path}:{line}:")


# ------------------------------------------------------------------ .pomdp
def test_tiger_text_reads_as_the_tiger_problem():
    p = parse_pomdp(TIGER)
    assert np.allclose(p.R, [[-1, -1], [-100, 10], [10, -100]]) and np.allclose(p.b0, 0.5)


def test_negative_observation_probability_is_refused_at_its_token(tmp_path):
    _bad(TIGER.replace("0.85 0.15\n", "1.35 -0.35\n"), tmp_path, 14, "1.35", "outside")


def test_negative_entry_is_refused_even_when_the_row_sums_to_one(tmp_path):
    text = TIGER + "O: listen : tiger-left : tiger-left 1.2\nO: listen : tiger-left : tiger-right -0.2\n"
    _bad(text, tmp_path, 25, "1.2", r"probability 1.2 is outside \[0, 1\]")


def test_overflowing_reward_is_refused(tmp_path):
    _bad(TIGER.replace("R: listen : * : * : * -1", "R: listen : * : * : * 1e400"), tmp_path, 20, "1e400", "not finite")


def test_start_exclude_of_every_state_is_refused(tmp_path):
    text = TIGER.replace("start: uniform", "start exclude: tiger-left tiger-right")
    _bad(text, tmp_path, 6, "tiger-right", "no state to start in")


def test_huge_state_count_is_refused_at_once(tmp_path):
    text = "discount: 0.9\nstates: 999999999999\nactions: 1\nobservations: 1\n"
    _bad(text, tmp_path, 2, "999999999999", "limit")


def test_huge_observation_count_is_refused_before_allocating(tmp_path, monkeypatch):
    text = "discount: 0.9\nstates: 2\nactions: 3\nobservations: 100000\n"
    _bad(text, tmp_path, 4, "100000", "exceeds the reader's limit")


def test_dense_size_limit_names_the_sizes(tmp_path):
    text = "discount: 0.9\nstates: 9000\nactions: 1000\nobservations: 2\nT: * identity\n"
    _bad(text, tmp_path, 4, "2", "9000 states x 1000 actions x 2 observations")


@pytest.mark.parametrize("text, line, token, match", [
    ("discount: 1.5\nstates: 2\nactions: 1\nobservations: 1\n", 1, "1.5", "discount"),
    ("discount: 0.9\ndiscount: 0.8\nstates: 2\n", 2, "discount", "twice"),
    ("discount: 0.9\nstates: a a\nactions: 1\nobservations: 1\n", 2, "a", "duplicate state name 'a'"),
    ("discount: 0.9\nstates: 2\nactions: 1\nobservations: 1\nstart: 0.5 -0.5\n", 5, "-0.5", "outside"),
    ("discount: 0.9\nstates: 2\nactions: 1\nobservations: 1\nstart: 0.5 0.6\n", 5, "0.6", "sums to 1.1"),
    ("discount: 0.9\nstates: 2\nactions: 1\nobservations: 1\nT: 0 : 0 : 0 nan\n", 5, "nan", "expected a number"),
])
def test_preamble_and_start_errors_name_line_and_token(tmp_path, text, line, token, match):
    _bad(text, tmp_path, line, token, match)


def _tag_like():
    from ubot.bench.fuzz import tag_like_text

    return tag_like_text()


def test_a_tag_sized_file_keeps_rewards_on_a_small_grid(monkeypatch):
    """870 x 5 x 30: a dense R(a, s, s', z) would be 113 million cells (908 MB); the
    reader's reward grid must stay tiny (measured read time: ubot bench fuzz)."""
    monkeypatch.setattr(pomdp_file, "MAX_REWARD_CELLS", 10_000)
    p = parse_pomdp(_tag_like())
    assert p.R.shape == (5, 870) and np.allclose(p.R[:4], -1)
    assert np.allclose(p.R[4, ::31], 10) and p.R[4, 1] == pytest.approx(-1)
    assert np.allclose(p.T.sum(axis=2), 1)


def test_end_state_and_observation_rewards_are_weighted_by_t_and_o():
    text = ("discount: 0.9\nstates: 2\nactions: 1\nobservations: 2\nT: 0\n0.25 0.75\n0.5 0.5\n"
            "O: 0\n0.9 0.1\n0.2 0.8\nR: * : * : * : * 1\nR: 0 : 0 : 1 : 1 5\nR: 0 : 1 : 0 0 2\n")
    p = parse_pomdp(text)
    # state 0: 1 everywhere but (s'=1, z=1) -> 5: 1 + 0.75 * 0.8 * 4
    # state 1: (s'=0, z) = (0, 2): 0.5 * (0.9 * 0 + 0.1 * 2) + 0.5 * 1
    assert p.R[0, 0] == pytest.approx(1 + 0.75 * 0.8 * 4)
    assert p.R[0, 1] == pytest.approx(0.5 * 0.1 * 2 + 0.5)


def test_reward_grid_limit_is_a_parse_error(monkeypatch):
    monkeypatch.setattr(pomdp_file, "MAX_REWARD_CELLS", 8)
    text = TIGER + "R: listen : tiger-left : tiger-right : tiger-left 3\n"
    with pytest.raises(PomdpParseError, match="grid needs"):
        parse_pomdp(text)


# ------------------------------------------------------------------ ATG JSON
import json  # noqa: E402

from ubot.belief.atg import ATGError, atg_to_json, load_atg  # noqa: E402
from ubot.belief.compiled import compile_atgs  # noqa: E402


def _atg_json():
    from test_belief import _tiny_atg

    return atg_to_json(_tiny_atg())


def _load(tmp_path, data, text=None):
    path = tmp_path / "atg.json"
    path.write_text(text if text is not None else json.dumps(data))
    return load_atg(path)


def test_networkx_older_links_key_is_read(tmp_path):
    data = _atg_json()
    data["links"] = data.pop("edges")
    g = _load(tmp_path, data)
    assert g.number_of_edges() == 2 and compile_atgs([g]).n == 3


def _nest(depth):
    v = {}
    for _ in range(depth):
        v = {"x": v}
    return v


@pytest.mark.parametrize("mutate, match", [
    (lambda d: d["edges"][0].update(probability="1.0"), r"\$\.edges\[0\]\.probability: ATG 'box' node 'a' "
                                                        r"action 'PUSH': field 'probability' = '1.0'"),
    (lambda d: d["edges"][0].update(probability=True), r"edges\[0\]\.probability"),
    (lambda d: d["edges"][0].update(action={"name": "PUSH"}), r"edges\[0\]\.action: ATG 'box' node 'a'"),
    (lambda d: d["edges"][0].update(params=_nest(200)), r"nested deeper than"),
    (lambda d: d["edges"][0].update(params=[1]), r"edges\[0\]\.params"),
    (lambda d: d["nodes"][0]["aspect"].update(key=["front"]), r"nodes\[0\]\.aspect\.key: ATG 'box' node 'a'"),
    (lambda d: d["nodes"][0]["aspect"].update(features={"a": 1}), r"nodes\[0\]\.aspect\.features"),
    (lambda d: d["nodes"][0]["aspect"]["features"][0].update(mean=[0, [1], 0]), r"features\[0\]\.mean"),
    (lambda d: d["nodes"][0]["aspect"]["features"][0].update(cov=[[1, 0], [0, 1]]), r"features\[0\]\.cov"),
    (lambda d: d["nodes"].append(3), r"nodes\[3\]: ATG 'box': a node must be an object"),
    (lambda d: d["nodes"][1].update(id="a"), r"nodes\[1\]\.id: ATG 'box': duplicate node id 'a'"),
    (lambda d: d["nodes"][1].update(id={"x": 1}), r"nodes\[1\]\.id"),
    (lambda d: d["edges"].append("x"), r"edges\[2\]: ATG 'box': an edge must be an object"),
    (lambda d: d.update(graph=[1]), r"graph\.object"),
    (lambda d: d.update(links=[]), r"both 'edges' and 'links'"),
])
def test_bad_atg_json_names_its_path(tmp_path, mutate, match):
    data = _atg_json()
    mutate(data)
    with pytest.raises(ATGError, match=match) as err:
        _load(tmp_path, data)
    assert str(err.value).startswith(str(tmp_path / "atg.json"))


def test_deep_json_text_is_refused_cleanly(tmp_path):
    with pytest.raises(ATGError, match="nested deeper"):
        _load(tmp_path, None, text="[" * 100_000 + "]" * 100_000)


# ------------------------------------------------------------------ world maps
from ubot.navigation.world import World, WorldFileError, load_world, save_world  # noqa: E402


def _world_files(tmp_path):
    clearance = np.full((6, 8), np.inf)
    clearance[2, 3] = 0.0
    flat = np.ones((6, 8), bool)
    flat[4, 4] = False
    path = save_world(World(clearance, flat, 0.04, (1.0, -2.0), "m"), tmp_path / "m.json")
    return path, json.loads(path.read_text())


def test_world_roundtrip_keeps_origin_and_flatness(tmp_path):
    path, _ = _world_files(tmp_path)
    w = load_world(path)
    assert w.origin == (1.0, -2.0) and w.flat.sum() == 47 and w.clearance[2, 3] == 0


@pytest.mark.parametrize("mutate, match", [
    (lambda d: d.update(levels=list(d["levels"].values())), r"field 'levels' must be an object"),
    (lambda d: next(iter(d["levels"].values())).update(flat="false"), r"field 'flat' = 'false' must be true or false"),
    (lambda d: d.update(resolution=float("inf")), r"field 'resolution' = inf must be a finite number > 0"),
    (lambda d: d.update(resolution=True), r"field 'resolution' = True"),
    (lambda d: d.update(origin=[1.0]), r"field 'origin' = \[1.0\] must be \[x, y\]"),
    (lambda d: d.update(origin=[1.0, float("nan")]), r"field 'origin'"),
    (lambda d: next(iter(d["levels"].values())).update(clearance="tall"), r"field 'clearance' = 'tall'"),
    (lambda d: next(iter(d["levels"].values())).update(clearance=float("inf")), r"field 'clearance' = inf"),
    (lambda d: d["levels"].update({"256": {"clearance": 0}}), r"level key '256' is not a grey value"),
    (lambda d: d["levels"].update({"x": {"clearance": 0}}), r"level key 'x'"),
    (lambda d: d["levels"].update({"9": 3}), r"level 9: must be an object"),
    (lambda d: d.update(image=7), r"field 'image' = 7"),
    (lambda d: d.update(image="missing.pgm"), r"field 'image': cannot read"),
    (lambda d: d.update(name=["m"]), r"field 'name'"),
])
def test_bad_world_legend_names_file_and_field(tmp_path, mutate, match):
    path, legend = _world_files(tmp_path)
    mutate(legend)
    path.write_text(json.dumps(legend))
    with pytest.raises(WorldFileError, match=match) as err:
        load_world(path)
    assert str(err.value).startswith(str(path))


@pytest.mark.parametrize("pgm, match", [
    (b"P5\n0 0\n255\n", r"0 x 0 pixels"),
    (b"P5\n-3 3\n255\n" + bytes(9), r"field 'width' = '-3'"),
    (b"P5\n3 3.5\n255\n" + bytes(9), r"field 'height' = '3.5'"),
    (b"P5\n3 3\n65535\n" + bytes(18), r"maxval 65535"),
    (b"P5\n3 # no end", r"comment runs to the end"),
    (b"P5\n3 3", r"truncated PGM header \(found 3 of 4"),
    (b"P5\n99999 99999\n255\n", r"limit"),
    (b"P5\n3 3\n255", r"one whitespace byte"),
])
def test_bad_pgm_headers_name_the_image_file(tmp_path, pgm, match):
    path, _ = _world_files(tmp_path)
    (tmp_path / "m.pgm").write_bytes(pgm)
    with pytest.raises(WorldFileError, match=match) as err:
        load_world(path)
    assert str(tmp_path / "m.pgm") in str(err.value)


# ------------------------------------------------------------------ plant specs
import dataclasses  # noqa: E402

from ubot.plant.generate import check_description, describe  # noqa: E402
from ubot.plant.specs import RobotSpec, SpecError, get_spec  # noqa: E402


def _spec(base="ubot6", body=None, joints=None, **kw):
    s = get_spec(base)
    b = dataclasses.replace(s.body, **(body or {}))
    j = dict(s.joints)
    if isinstance(joints, dict):
        j.update(joints)
    elif joints is not None:
        j = joints
    args = dict(variant=s.variant, body=b, joints=j, head_joints=s.head_joints, seas=s.seas)
    args.update(kw)
    return RobotSpec(**args)


def test_thin_body_fails_in_derived_geometry_not_in_drake():
    spec = _spec(body={"depth": 0.025})  # passes the field checks ...
    with pytest.raises(SpecError, match=r"robot 'ubot6' link 'base' geometry 'base_lower_visual': "
                                        r"derived field 'size'"):
        describe(spec)  # ... but its lower base box would be -3.5 cm deep


@pytest.mark.parametrize("kw, match", [
    (dict(body={"mass": True}), r"field 'mass' = True is invalid: must be a finite number > 0"),
    (dict(body={"height": "0.9"}), r"field 'height' = '0.9'"),
    (dict(body={"width": float("inf")}), r"field 'width' = inf"),
    (dict(variant="ubot8"), r"spec 'ubot8': field 'variant' = 'ubot8' is invalid"),
    (dict(variant=None), r"field 'variant' = None"),
    (dict(joints={"torso": dataclasses.replace(get_spec("ubot6").joints["torso"], range_deg=(0, "x"))}),
     r"joint 'torso': field 'range_deg'"),
    (dict(joints={"torso": dataclasses.replace(get_spec("ubot6").joints["torso"], range_deg=5)}),
     r"joint 'torso': field 'range_deg' = 5"),
    (dict(joints={"torso": dataclasses.replace(get_spec("ubot6").joints["torso"], max_speed_deg=False)}),
     r"joint 'torso': field 'max_speed_deg' = False"),
    (dict(joints=None, head_joints=("head_pan",)), r"field 'head_joints' = 'head_pan'"),
    (dict(joints=[1, 2]), r"field 'joints' = 'list'"),
])
def test_bad_spec_fields_are_refused_at_validation(kw, match):
    with pytest.raises(SpecError, match=match):
        _spec(**kw)


def test_missing_joint_is_refused_at_validation_not_with_a_key_error():
    s = get_spec("ubot7")
    joints = {k: v for k, v in s.joints.items() if k != "head_pan"}
    with pytest.raises(SpecError, match=r"field 'joints' = \['head_pan'\]"):
        RobotSpec("ubot7", s.body, joints, ("head_lower_tilt",), s.seas)


def test_mass_split_failure_is_a_spec_error():
    with pytest.raises(SpecError, match="field 'arm_length'"):
        describe(_spec(body={"arm_length": 0.4}))


def test_derived_inertia_checks_catch_what_the_fields_cannot():
    d = describe("ubot6")
    link = d.links[0]
    link.inertial = dataclasses.replace(link.inertial, inertia=(1.0, 0.1, 0.1))
    with pytest.raises(SpecError, match=r"link 'base': derived field 'inertia' .* triangle inequality"):
        check_description(d)
    link.inertial = dataclasses.replace(link.inertial, inertia=(1.0, float("inf"), 0.1))
    with pytest.raises(SpecError, match=r"finite and > 0"):
        check_description(d)


def test_sdformat_warnings_are_errors(monkeypatch):
    from pydrake.multibody.plant import MultibodyPlant

    from ubot.plant import build
    from ubot.plant.description import Box

    d = describe("ubot6")
    d.links[0].visuals[0] = dataclasses.replace(d.links[0].visuals[0], shape=Box((-0.1, 0.2, 0.2)))
    monkeypatch.setattr(build, "describe", lambda spec: d)  # skip describe's own checks
    with pytest.raises(SpecError, match=r"SDFormat parser warned: .*negative"):
        build.AddUbot(MultibodyPlant(0.001), "ubot6")


# ------------------------------------------------------------------ belief API
from ubot.belief.belief import (BeliefError, UnknownNameError, bayes_update, observation_update,  # noqa: E402
                                process_update)


@pytest.fixture(scope="module")
def tiny_model():
    from ubot.belief.atg import atg_from_json

    return compile_atgs([atg_from_json(_atg_json())], eps=0.1)


@pytest.mark.parametrize("action, match", [
    (-1, r"action index -1 is out of range 0\.\.0"),
    (1, r"action index 1 is out of range"),
    (3.9, r"action 3\.9 must be an action name or an integer index, not float"),
    (2.7, r"not float"),
    (True, r"action True .* not bool"),
    (None, r"not NoneType"),
])
def test_bad_action_indices_are_refused(tiny_model, action, match):
    with pytest.raises(BeliefError, match=match):
        process_update(tiny_model, np.full(3, 1 / 3), action)


def test_unknown_names_raise_the_beliefs_own_error(tiny_model):
    b = np.full(3, 1 / 3)
    with pytest.raises(UnknownNameError, match="unknown action 'LIFT'"):
        process_update(tiny_model, b, "LIFT")
    with pytest.raises(UnknownNameError, match="'no-such' is not an aspect"):
        observation_update(tiny_model, b, "no-such")
    with pytest.raises(BeliefError, match=r"observation 1\.5 must be"):
        observation_update(tiny_model, b, 1.5)
    with pytest.raises(BeliefError, match=r"on_zero = 'ignore'; choose one of \('raise', 'reset'\)"):
        bayes_update(tiny_model, b, "PUSH", "asp-b", on_zero="ignore")
    assert bayes_update(tiny_model, b, 0, 1).sum() == pytest.approx(1.0)


# ------------------------------------------------------------------ pushes and commands
from ubot.diagrams.balancing import BalanceScenario, PushSource  # noqa: E402


def _impulse(pushes, dt=1e-3, t_end=0.01):
    from pydrake.multibody.tree import BodyIndex

    src = PushSource(BodyIndex(1), [0.0, 0.0, 0.3], pushes, time_step=dt)
    ctx = src.CreateDefaultContext()
    total = 0.0
    for k in range(int(round(t_end / dt))):
        ctx.SetTime(k * dt)
        total += src.get_output_port().Eval(ctx)[0].F_Bq_W.translational()[0] * dt
    return total


@pytest.mark.parametrize("push", [(0.002, 600.0, 1e-4), (0.00235, 600.0, 1e-4), (0.0021, 50.0, 0.0042)])
def test_short_and_off_grid_pushes_keep_their_impulse(push):
    """A 0.1 ms push used to be stretched to a full 1 ms step (10x the impulse), or
    dropped between two step times."""
    assert _impulse([push]) == pytest.approx(push[1] * push[2], rel=1e-9)


def test_push_on_the_grid_is_unchanged():
    from pydrake.multibody.tree import BodyIndex

    src = PushSource(BodyIndex(1), [0.0, 0.0, 0.3], [(0.1, 60.0, 0.1)], time_step=1e-3)
    ctx = src.CreateDefaultContext()
    ctx.SetTime(0.15)
    assert src.get_output_port().Eval(ctx)[0].F_Bq_W.translational()[0] == pytest.approx(60.0)
    ctx.SetTime(0.2005)
    assert src.get_output_port().Eval(ctx)[0].F_Bq_W.translational()[0] == 0.0


def test_saturated_commands_are_reported():
    sc = BalanceScenario(commands=[(0.0, 0.0, 0.0), (0.5, 100.0, 0.0), (1.0, 0.5, -9.0)])
    notes = sc.saturated_commands()
    assert len(notes) == 2 and "100 m/s at t = 0.5 s exceeds 1.2 m/s" in notes[0] and "-4.1 rad/s" in notes[1]
    assert BalanceScenario(commands=[(0.0, 1.2, 4.1)]).saturated_commands() == []


@pytest.mark.parametrize("kw, match", [
    (dict(pushes=[(0.5, float("nan"), 0.1)]), "finite force"),
    (dict(pushes=[(float("inf"), 10.0, 0.1)]), "finite time"),
    (dict(commands=[(0.0, float("nan"), 0.0)]), "must be finite"),
    (dict(initial_tilt_deg=float("nan")), "initial_tilt_deg"),
])
def test_balance_scenario_refuses_non_finite_values(kw, match):
    with pytest.raises(ValueError, match=match):
        BalanceScenario(**kw).validate()


# ------------------------------------------------------------------ command line
from ubot.cli import main  # noqa: E402

BAD_COMMAND_LINES = [
    ["simulate", "balance", "--speed", "nan@0.5"],
    ["simulate", "balance", "--turn", "0.5@inf"],
    ["simulate", "balance", "--turn", "inf@0.5"],
    ["simulate", "balance", "--speed", "0.5@-1"],
    ["simulate", "balance", "--tilt", "nan"],
    ["simulate", "balance", "--tilt", "95"],
    ["simulate", "balance", "--duration", "inf"],
    ["simulate", "balance", "--push", "60N@nan"],
    ["simulate", "balance", "--push", "1e400N@1s"],
    ["simulate", "balance", "--push", "60N@1s/0"],
    ["simulate", "balance", "--push", "60N@1.2.3s"],
    ["simulate", "postures", "--friction", "-1"],
    ["simulate", "postures", "--friction", "nan"],
    ["simulate", "postures", "--body-height", "-0.3"],
    ["view", "--port", "-1"],
    ["view", "--port", "99999"],
    ["view", "--simulate", "-5"],
    ["view", "--simulate", "nan"],
    ["view", "--duration", "inf"],
    ["demo", "--serve", "nan"],
    ["bench", "navigation", "--repeats", "0"],
    ["bench", "plant", "--json", "/proc/no/such/dir/x.json"],
    ["export", "-o", "/etc/hostname/x.sdf"],
]


@pytest.mark.parametrize("argv", BAD_COMMAND_LINES, ids=" ".join)
def test_bad_command_lines_exit_2_with_one_line(argv, capsys):
    assert main(argv) == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and "error:" in err and "Traceback" not in err, err


def test_unwritable_html_is_refused_before_simulating(tmp_path, capsys, monkeypatch):
    import ubot.diagrams.balancing as balancing

    monkeypatch.setattr(balancing, "simulate_balance", lambda *a, **k: pytest.fail("simulated"))
    (tmp_path / "file").write_text("")
    assert main(["simulate", "balance", "--html", str(tmp_path / "file" / "page.html")]) == 2
    assert "is not a directory" in capsys.readouterr().err


def test_negative_push_and_speed_are_values_not_options():
    from ubot.cli import build_parser

    args = build_parser().parse_args(["simulate", "balance", "--push", "-10000N@1s", "--speed", "-0.5@1"])
    assert args.push == [(1.0, -10000.0, 0.1)] and args.speed == [(1.0, -0.5)]


def test_internal_errors_exit_3_with_one_line_and_a_traceback_only_with_debug(capsys, monkeypatch):
    import ubot.plant.generate as generate

    def boom(*a, **k):
        raise RuntimeError("boom\nsecond line")

    monkeypatch.setattr(generate, "describe", boom)
    assert main(["export", "-o", "/tmp/ubot-never-written.sdf"]) == 3
    err = capsys.readouterr().err
    assert err.strip() == ("ubot export: internal error: RuntimeError: boom (rerun with --debug for the traceback)")
    assert main(["export", "-o", "/tmp/ubot-never-written.sdf", "--debug"]) == 3
    assert "Traceback" in capsys.readouterr().err


def test_exit_codes_are_documented_in_help(capsys):
    assert main(["--help"]) == 0
    out = " ".join(capsys.readouterr().out.split())
    assert "exit status: 0 ok; 1 the robot fell / the scenario failed; 2 bad usage" in out and "3 an internal" in out


@pytest.mark.parametrize("kw", [dict(duration=2.0, pushes=[(3.0, 60.0, 0.1)]),
                                dict(duration=2.0, commands=[(0.0, 0.0, 0.0), (2.5, 0.5, 0.0)])])
def test_pushes_and_commands_after_the_end_are_refused(kw):
    with pytest.raises(ValueError, match="after the run ends"):
        BalanceScenario(**kw).validate()


def test_a_port_in_use_is_bad_usage_not_an_internal_error(capsys):
    import socket

    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        s.listen()
        busy = s.getsockname()[1]
        if busy < 1024:
            pytest.skip("the OS gave a privileged port")
        code = main(["view", "--port", str(busy), "--duration", "0"])
    err = capsys.readouterr().err
    assert code == 2 and f"--port {busy}: MeshCat could not open it" in err, err


@pytest.mark.parametrize("variant", ["ubot8", None, ["ubot6"], 6])
def test_get_spec_refuses_unknown_variants_with_a_spec_error(variant):
    with pytest.raises(SpecError, match="unknown variant"):
        get_spec(variant)
