"""Property-based fuzzing of the four input formats (issue 19), bounded for ``make test``.

Random valid models round-trip through write and read; random mutations of valid files
either load as models an independent invariant checker accepts, or are refused with the
project's own error naming the place.  Never another exception, never a hang (each
example is interrupted after 2 s).  ``ubot bench fuzz`` runs the same mutators 1,000
times per format."""

import json

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from ubot.belief.atg import atg_from_json, atg_to_json
from ubot.belief.pomdp_file import format_pomdp, parse_pomdp
from ubot.bench import fuzz
from ubot.navigation.world import load_world, save_world

# no deadlines: the suite shares its cores (pytest-xdist, Dask workers, notebook kernels), and these
# tests check what the parsers and planners do, not how fast
FUZZ = settings(max_examples=60, deadline=None, derandomize=True, database=None,
                suppress_health_check=[HealthCheck.function_scoped_fixture, HealthCheck.too_slow])
ROUND = settings(max_examples=25, deadline=None, derandomize=True, database=None,
                 suppress_health_check=[HealthCheck.function_scoped_fixture])
SEEDS = st.randoms(use_true_random=False)
GOOD = ("clean_rejections", "valid_accepts")


# ------------------------------------------------------------------ round trips
@ROUND
@given(rng=SEEDS)
def test_random_pomdps_round_trip(rng):
    p = fuzz.random_pomdp(rng)
    back = parse_pomdp(format_pomdp(p))
    fuzz.check_pomdp(back)
    assert [str(s) for s in back.states] == [str(s) for s in p.states]
    for name in ("T", "O", "R", "b0"):
        assert np.allclose(getattr(back, name), getattr(p, name), atol=1e-9), name
    assert back.discount == pytest.approx(p.discount)


@ROUND
@given(rng=SEEDS)
def test_random_atgs_round_trip(rng):
    g = fuzz.random_atg(rng)
    back = atg_from_json(json.loads(json.dumps(atg_to_json(g))))
    fuzz.check_atg(back)
    assert sorted(back.nodes) == sorted(g.nodes)
    edges = lambda h: sorted((u, v, d["action"], d["probability"], d["cost"]) for u, v, d in h.edges(data=True))  # noqa: E731
    assert edges(back) == edges(g)
    assert all(back.nodes[n]["aspect"] == g.nodes[n]["aspect"] for n in g.nodes)


@ROUND
@given(rng=SEEDS)
def test_random_worlds_round_trip(rng, tmp_path_factory):
    w = fuzz.random_world(rng)
    back = load_world(save_world(w, tmp_path_factory.mktemp("w") / "w.json"))
    fuzz.check_world(back)
    assert np.array_equal(back.clearance, w.clearance) and np.array_equal(back.flat, w.flat)
    assert back.resolution == w.resolution and back.origin == w.origin


def test_both_variants_pass_the_independent_robot_checker():
    from ubot.plant.generate import describe
    from ubot.plant.specs import get_spec

    for v in ("ubot6", "ubot7"):
        fuzz.check_robot(get_spec(v), describe(v))
        assert fuzz.classify_spec(dict(variant=v, body=get_spec(v).body, joints=dict(get_spec(v).joints),
                                       head_joints=get_spec(v).head_joints, seas=dict(get_spec(v).seas)),
                                  drake=True) == ("valid_accepts", "")


# ------------------------------------------------------------------ mutations
@FUZZ
@given(rng=SEEDS, tiger_base=st.booleans())
def test_mutated_pomdp_files_load_validly_or_are_refused_with_a_line(rng, tiger_base):
    from ubot.shared_data import shared_dir

    base = open(shared_dir("pomdp", "Tiger.pomdp")).read() if tiger_base else format_pomdp(fuzz.random_pomdp(rng))
    outcome, detail = fuzz.classify_pomdp(fuzz.mutate_pomdp(base, rng))
    assert outcome in GOOD, detail


@FUZZ
@given(rng=SEEDS)
def test_mutated_atg_json_loads_validly_or_is_refused_with_a_path(rng, tmp_path_factory):
    data = json.loads(json.dumps(atg_to_json(fuzz.random_atg(rng))))
    outcome, detail = fuzz.classify_atg(fuzz.mutate_json(data, rng), folder=tmp_path_factory.mktemp("a"))
    assert outcome in GOOD, detail


@FUZZ
@given(rng=SEEDS, mutate_legend=st.booleans())
def test_mutated_worlds_load_validly_or_are_refused_with_the_file(rng, mutate_legend, tmp_path_factory):
    folder = tmp_path_factory.mktemp("w")
    path = save_world(fuzz.random_world(rng), folder / "base.json")
    legend = json.loads(path.read_text())
    legend["image"] = "fuzz_world.pgm"
    pgm = (folder / "base.pgm").read_bytes()
    if mutate_legend:
        legend = fuzz.mutate_json(legend, rng, renames=(("levels", "level"),))
    else:
        pgm = fuzz.mutate_pgm(pgm, rng)
    outcome, detail = fuzz.classify_world(legend, pgm, folder=folder)
    assert outcome in GOOD, detail


@FUZZ
@given(rng=SEEDS)
def test_mutated_specs_describe_validly_or_are_refused_with_a_field(rng):
    kw, what = fuzz.mutate_spec(rng)
    outcome, detail = fuzz.classify_spec(kw)
    assert outcome in GOOD, f"{what}: {detail}"


def test_the_checkers_catch_invalid_models():
    """The independent checkers must fail on what the readers refuse (else the fuzz
    tests above could pass vacuously)."""
    from ubot.belief.pomdp import POMDP

    p = fuzz.random_pomdp(__import__("random").Random(3))
    p.O = p.O.copy()
    p.O[0, 0, 0] = -0.5
    with pytest.raises(fuzz.InvalidModel):
        fuzz.check_pomdp(p)
    g = fuzz.random_atg(__import__("random").Random(4))
    u, v, k = next(iter(g.edges(keys=True)))
    g.edges[u, v, k]["probability"] = "1.0"
    with pytest.raises(fuzz.InvalidModel):
        fuzz.check_atg(g)
    w = fuzz.random_world(__import__("random").Random(5))
    w.origin = (1.0,)
    with pytest.raises(fuzz.InvalidModel):
        fuzz.check_world(w)
    assert isinstance(p, POMDP)


def test_every_bad_command_line_is_refused_cleanly():
    from ubot.cli import main

    bad = [a for a in fuzz.BAD_COMMAND_LINES if not fuzz.cli_refuses_cleanly(a, main)]
    assert not bad, bad


@settings(max_examples=60, deadline=None, derandomize=True, database=None)
@given(rng=SEEDS)
def test_reward_grid_equals_the_dense_four_index_reward(rng):
    """The reader keeps R(a, s, s', z) on the grid of named indices; random R: entries in
    every form (wildcards, names, vectors, matrices, overrides) must give exactly what the
    dense array with the entries applied in order gives."""
    p = fuzz.random_pomdp(rng)
    A, S, Z = p.n_actions, p.n_states, p.n_observations
    text = format_pomdp(p).split("\nR:")[0]  # T, O, start; our own R: entries follow
    dense = np.zeros((A, S, S, Z))
    lines = []
    pick = lambda n, names: ("*", slice(None)) if rng.random() < 0.4 else (lambda k: (str(names[k]), k))(rng.randrange(n))  # noqa: E731
    for _ in range(rng.randint(0, 8)):
        (ta, ia), (ts, i_s) = pick(A, p.actions), pick(S, p.states)
        form = rng.choice(("value", "vector", "matrix"))
        if form == "matrix":
            M = np.round(np.array([[rng.uniform(-9, 9) for _ in range(Z)] for _ in range(S)]), 3)
            lines.append(f"R: {ta} : {ts}\n" + "\n".join(" ".join(map(str, row)) for row in M))
            dense[ia, i_s] = M
            continue
        t2, i2 = pick(S, p.states)
        if form == "vector":
            v = np.round([rng.uniform(-9, 9) for _ in range(Z)], 3)
            lines.append(f"R: {ta} : {ts} : {t2} " + " ".join(map(str, v)))
            dense[ia, i_s, i2] = v
            continue
        tz, iz = pick(Z, p.observations)
        v = round(rng.uniform(-9, 9), 3)
        lines.append(f"R: {ta} : {ts} : {t2} : {tz} {v}")
        dense[ia, i_s, i2, iz] = v
    back = parse_pomdp(text + "\n" + "\n".join(lines) + "\n")
    expected = np.einsum("ast,atz,astz->as", back.T, back.O, dense)
    assert np.allclose(back.R, expected, atol=1e-9), (lines, back.R, expected)
