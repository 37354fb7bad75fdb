"""Belief-space core (Chapter 4, Sec. 5.1-5.4): ATGs, ARcube, Bayes filter, tasks, ABP."""

import json
import math
from collections import Counter

import networkx as nx
import numpy as np
import pytest

from ubot.belief.abp import AbpConfig, ActiveBeliefPlanner, Decision
from ubot.belief.arcube import (ACTIONS, ARCube, arcube_atg, arcube_blocks, compile_arcube_set, distinct_labelings,
                                make_model_set, n_visually_distinct, named_model_set)
from ubot.belief.atg import ATGError, add_aspect_node, add_outcome, atg_to_json, load_atg, make_atg, save_atg
from ubot.belief.belief import (BeliefError, ZeroLikelihoodError, bayes_update, observation_update,
                                process_update, uniform_prior)
from ubot.belief.compiled import compile_atgs
from ubot.belief.sim import AtgSimulator, RandomPolicy, multi_object_episode, run_recognition_episode
from ubot.belief.tasks import (WeightedTasks, entropy, faces_mask, find, kl_divergence, localization, object_mask,
                               orient, recognition)

CUBE = ARCube("o_test", distinct_labelings(range(6))[7])


# ------------------------------------------------------------------ ARcube counts
def test_arcube_counts():
    g = arcube_atg(CUBE)
    assert g.number_of_nodes() == 48
    per_aspect = Counter(d["aspect"]["key"] for _, d in g.nodes(data=True))
    assert len(per_aspect) == 20
    sizes = Counter((k[0], v) for k, v in per_aspect.items())
    assert sizes == {("2", 2): 12, ("3", 3): 8}  # 12 two-tag aspects on 2 nodes, 8 three-tag on 3
    outcomes = Counter()
    for u, v, d in g.edges(data=True):
        if u == "R00-sq":
            outcomes[d["type"]] += 1
    # each manual skill on each of 4 faces (Sec. 5.2.1): 4 quarter-turn outcomes, 3 push outcomes
    assert outcomes["ORBIT"] == 7 * 8 and outcomes["FLIP"] == 4 * 4 and outcomes["LIFT"] == 4 * 4
    assert outcomes["PUSH"] == 4 * 3 and len(ACTIONS) == 7 + 3 * 4
    assert n_visually_distinct(6) == 30 == len(distinct_labelings(range(6)))
    assert n_visually_distinct(7) == 7 * 30


def test_probability_rows_and_eccentric_reweighting():
    for mass in (None, 0, 4, 5):
        T, cost = arcube_blocks(mass)
        assert np.allclose(T.sum(axis=2), 1.0, atol=1e-12)
        assert (T >= 0).all()
    Tu, _ = arcube_blocks(None)
    flip = ACTIONS.index("FLIP")
    assert sorted(np.round(Tu[flip, 0][Tu[flip, 0] > 0], 6)) == [0.1, 0.1, 0.1, 0.7]
    # mass at the cube's +x face, seen square-on with identity orientation: that face is at the
    # front; a quarter flip puts it on top (x 0.2), three quarters put it at the bottom (x 8)
    Te, _ = arcube_blocks(0)
    row = Te[flip, 0]
    raw = {"top": 0.7 * 0.2, "stay": 0.1, "half": 0.1, "bottom": 0.1 * 8}
    total = sum(raw.values())
    assert sorted(np.round(row[row > 0], 9)) == sorted(np.round([v / total for v in raw.values()], 9))
    push = ACTIONS.index("PUSH")
    assert sorted(Tu[push, 0][Tu[push, 0] > 0]) == pytest.approx([0.1, 0.1, 0.8])


def test_a_manual_action_on_another_face_acts_where_the_orbit_to_that_face_lands():
    """FLIP+90 from a node = FLIP from the node ORBIT+90's likeliest outcome reaches (the face that
    orbit brings in front, Sec. 5.2.1), timed as both; the orbit is timed as driven the short way:
    from a square node +270 as ORBIT+90 (40 s), from a diagonal one, after the uncharged -45 deg onto
    the front, +90 as ORBIT+45 (30 s), +180 and +270 as ORBIT+135 (50 s); FLIP+180's quarter turn
    puts the face that was at the back on top."""
    from ubot.belief.arcube import face_at

    for mass in (None, 2):
        T, cost = arcube_blocks(mass)
        orbit90, flip = ACTIONS.index("ORBIT+90"), ACTIONS.index("FLIP")
        for n in (0, 1, 17, 40):
            lands = int(np.argmax(T[orbit90, n]))
            assert np.array_equal(T[ACTIONS.index("FLIP+90"), n], T[flip, lands])
            square = n % 2 == 0
            assert cost[ACTIONS.index("FLIP+90"), n] == cost[flip, lands] + (40 if square else 30)
            assert cost[ACTIONS.index("PUSH+270"), n] == 30 + (40 if square else 50)
            assert cost[ACTIONS.index("LIFT+180"), n] == 45 + (60 if square else 50)
    T, _ = arcube_blocks(None)
    back = face_at(0, "back")  # node 0: identity rotation, square view
    row = T[ACTIONS.index("FLIP+180"), 0]
    m = int(np.argmax(row))  # the likeliest outcome: one quarter turn, the acted-on face to the top
    assert row[m] == pytest.approx(0.7) and face_at(m // 2, "top") == back


def test_orbit_outcome_distribution():
    T, cost = arcube_blocks(None)
    a = ACTIONS.index("ORBIT+90")
    probs = sorted(T[a, 0][T[a, 0] > 0])
    assert len(probs) == 8 and probs == pytest.approx(sorted([0.6, 0.15, 0.15] + [0.02] * 5))
    assert cost[a, 0] == 20 + 10 * 2
    # ORBIT+360 equivalent: k + d = 8 for k = 4, d = 4 returns to the start node
    a4 = ACTIONS.index("ORBIT+180")
    assert T[a4, 0, 0] == pytest.approx(0.02)


def test_generic_compile_equals_direct_arcube_compile():
    """The generic ATG compiler and the direct ARcube one build the same model: the same
    nodes per object (up to the objects' order), and for every action and observation the
    same process update, likelihood and Bayes update of a random belief."""
    cubes = make_model_set(4, 3, seed=3)
    direct = compile_arcube_set(cubes)
    generic = compile_atgs([arcube_atg(c) for c in cubes])
    assert direct.n == generic.n and sorted(direct.objects) == sorted(generic.objects)
    assert sorted(direct.actions) == sorted(generic.actions)
    assert sorted(map(str, direct.aspect_keys)) == sorted(map(str, generic.aspect_keys))
    perm = np.empty(direct.n, dtype=int)  # perm[generic index] = direct index
    for name in direct.objects:
        sd, sg = direct.nodes_of(name), generic.nodes_of(name)
        assert [direct.aspect_keys[k] for k in direct.aspect_of_node[sd]] == \
               [generic.aspect_keys[k] for k in generic.aspect_of_node[sg]]
        perm[sg] = np.arange(sd.start, sd.stop)
    b = np.random.default_rng(0).random(direct.n)
    b /= b.sum()
    bg = b[perm]
    for action in direct.actions:
        ad, ag = direct.actions.index(action), generic.actions.index(action)
        assert np.allclose(direct.predict(b, ad)[perm], generic.predict(bg, ag), atol=1e-14), action
        assert np.allclose(direct.cost_of[ad][perm], generic.cost_of[ag]), action
        for key in ("2:0-3", "3:0-4-2"):
            zd, zg = direct.aspect_index(key), generic.aspect_index(key)
            assert np.array_equal(direct.likelihood(zd)[perm], generic.likelihood(zg))
            assert np.allclose(bayes_update(direct, b, ad, zd)[perm], bayes_update(generic, bg, ag, zg), atol=1e-14)
    assert len(direct.classes) == len({c.mass_face for c in cubes})
    # no |X| x |X| dense matrix: blocks are 48 x 48 per action and class
    assert all(c.blocks.shape == (len(ACTIONS), 48, 48) for c in direct.classes)


def test_model_sets_are_reproducible():
    a, b = named_model_set(30, seed=1), named_model_set(30, seed=1)
    assert a == b and named_model_set(30, seed=2) != a
    unique = {c.labeling for c in a}
    assert len(unique) == 16 and sum(c.mass_face is not None for c in a) == 14
    with pytest.raises(ValueError, match="exceeds six mass faces"):
        make_model_set(2, 13)


def test_model_set_and_compilation_are_those_of_earlier_releases():
    """Table 5.1 is seeded: the |M| = 120 set, its aspect keys and their order (the simulator draws
    wrong observations by index) are pinned to what the string-based compiler of earlier releases
    produced, so faster construction cannot change a published figure."""
    import hashlib

    def digest(x):
        return hashlib.sha256(x if isinstance(x, bytes) else repr(x).encode()).hexdigest()[:16]

    cubes = named_model_set(120)
    assert digest([(c.name, c.labeling, c.mass_face) for c in cubes]) == "f3f6654421cd5e1a"
    m = compile_arcube_set(cubes)
    assert m.aspect_keys == sorted(m.aspect_keys) and digest([str(k) for k in m.aspect_keys]) == "db68086e7d98f645"
    assert digest(m.aspect_of_node.astype(np.int64).tobytes()) == "2b6bb8452d4b590b"


# ------------------------------------------------------------------ ATG files
def _tiny_atg():
    g = make_atg("box")
    f = [{"type": "artag", "id": 1, "mean": [0, 0, 0.1], "cov": np.eye(3).tolist()}]
    for n in ("a", "b", "c"):
        add_aspect_node(g, n, f"asp-{n}", f)
    add_outcome(g, "a", "PUSH", "PUSH", {}, "b", 0.7, 3.0)
    add_outcome(g, "a", "PUSH", "PUSH", {}, "c", 0.3, 3.0)
    return g


def test_atg_json_roundtrip(tmp_path):
    g = _tiny_atg()
    path = save_atg(g, tmp_path / "box.json")
    back = load_atg(path)
    assert nx.utils.graphs_equal(nx.DiGraph(g), nx.DiGraph(back))
    assert back.nodes["a"]["aspect"]["key"] == "asp-a"


@pytest.mark.parametrize("mutate,match", [
    (lambda d: d["nodes"][0].pop("aspect"), r"ATG 'box' node 'a': missing field 'aspect'"),
    (lambda d: d["edges"][0].update(probability=0.5), r"node 'a' action 'PUSH': outcome probabilities sum to 0.8"),
    (lambda d: d["edges"][0].update(target="zz"), r"node 'a': edge to node 'zz', which does not exist"),
    (lambda d: d["edges"][1].update(cost=-1), r"node 'a' action 'PUSH': field 'cost' = -1"),
    (lambda d: d["edges"][1].update(cost=float("nan")), r"field 'cost' = nan"),
    (lambda d: d["nodes"][1]["aspect"]["features"][0].update(mean=[0, float("nan"), 0]), r"node 'b': feature 0 field 'mean'"),
    (lambda d: d["graph"].pop("object"), r"missing field 'graph.object'"),
])
def test_bad_atg_files_are_rejected(tmp_path, mutate, match):
    data = atg_to_json(_tiny_atg())
    mutate(data)
    path = tmp_path / "bad.json"
    path.write_text(json.dumps(data))
    with pytest.raises(ATGError, match=match):
        load_atg(path)


# ------------------------------------------------------------------ Bayes filter
def test_bayes_update_against_hand_computation():
    """3 nodes: a --PUSH--> b (0.7) / c (0.3); b and c keep still (identity rows).
    Aspects asp-a, asp-b, asp-c, eps = 0.1: p(z | x) = 0.9 or 0.05."""
    model = compile_atgs([_tiny_atg()], eps=0.1)
    b0 = np.array([0.5, 0.25, 0.25])
    b_bar = process_update(model, b0, "PUSH")
    assert b_bar == pytest.approx([0.0, 0.25 + 0.35, 0.25 + 0.15])  # Eq. 4.6
    post = observation_update(model, b_bar, "asp-b")  # Eq. 4.7
    raw = np.array([0.0 * 0.05, 0.6 * 0.9, 0.4 * 0.05])
    assert post == pytest.approx(raw / raw.sum())
    assert bayes_update(model, b0, "PUSH", "asp-b") == pytest.approx(post)


def test_impossible_observation_raises_or_resets():
    model = compile_atgs([_tiny_atg()], eps=0.0)
    b = np.array([1.0, 0.0, 0.0])
    with pytest.raises(ZeroLikelihoodError, match="asp-b"):
        observation_update(model, b, "asp-b")
    with pytest.warns(RuntimeWarning, match="reset to the prior"):
        reset = observation_update(model, b, "asp-b", on_zero="reset")
    assert reset == pytest.approx(uniform_prior(model))
    with pytest.raises(KeyError, match="not an aspect"):
        observation_update(model, b, "no-such-aspect")
    with pytest.raises(BeliefError, match="NaN"):
        process_update(model, np.array([np.nan, 0.5, 0.5]), "PUSH")
    with pytest.raises(BeliefError, match="sums to"):
        process_update(model, np.array([0.2, 0.2, 0.2]), "PUSH")


def test_belief_stays_a_distribution_over_long_runs():
    model = compile_arcube_set(named_model_set(30))
    rng = np.random.default_rng(0)
    sim = AtgSimulator(model, 3, 5, rng)
    b = observation_update(model, uniform_prior(model), sim.observe())
    for _ in range(60):
        a = int(rng.integers(len(model.actions)))
        sim.step(a)
        b = bayes_update(model, b, a, sim.observe())
        assert abs(b.sum() - 1) < 1e-9 and (b >= 0).all() and np.isfinite(b).all()


# ------------------------------------------------------------------ tasks
@pytest.fixture(scope="module")
def small():
    cubes = [ARCube("u", tuple(range(6))), ARCube("v", distinct_labelings(range(6))[3]),
             ARCube("u_heavy", tuple(range(6)), mass_face=4)]
    return compile_arcube_set(cubes)


def test_task_partitions(small):
    m = small
    b = uniform_prior(m)
    rec = recognition(m)
    assert rec.n_cells == 3 and rec.cell_belief(b) == pytest.approx([1 / 3] * 3)
    loc = localization(m)
    assert loc.n_cells == m.n and loc.metric(b) == pytest.approx(math.log(m.n))
    top4 = faces_mask(m, top=4, bottom=5)
    # every cube has tags 0..5, and 4 opposite 5 only where the labeling puts them opposite
    fnd = find(m, top4)
    ori = orient(m, top4)
    assert ori.cell_belief(b)[1] == pytest.approx(top4.mean())
    objects_with = {m.objects[o] for o in np.unique(m.object_of_node[top4])}
    assert fnd.cell_belief(b)[1] == pytest.approx(len(objects_with) / 3)
    assert ori.metric(b) == pytest.approx(-math.log(top4.mean()))  # KL to c1 = -log bel(c1)
    # success tests, Eq. 4.12 and 4.13
    sure = np.zeros(m.n)
    sure[np.nonzero(top4)[0][0]] = 1.0
    assert rec.succeeded({0: sure}) and ori.succeeded([b, sure]) and not ori.succeeded([b])
    only = object_mask(m, "v")
    assert recognition(m).cell_belief(only / only.sum())[m.object_index("v")] == pytest.approx(1.0)
    w = WeightedTasks([(0.5, rec), (2.0, ori)])
    assert w.metric(b) == pytest.approx(0.5 * rec.metric(b) + 2.0 * ori.metric(b))


def test_metrics():
    assert entropy(np.array([0.5, 0.5])) == pytest.approx(math.log(2))
    assert entropy(np.array([1.0, 0.0])) == 0.0
    assert kl_divergence(np.array([0.0, 1.0]), np.array([0.5, 0.5])) == pytest.approx(math.log(2))


# ------------------------------------------------------------------ ABP
def test_grouped_gains_equal_ungrouped_algorithm_2(small):
    """Algorithm 2 literally (one posterior per predicted node) against the grouped form."""
    m = small
    task = recognition(m)
    rng = np.random.default_rng(1)
    b = rng.random(m.n) ** 4
    b /= b.sum()
    planner = ActiveBeliefPlanner(m, task, AbpConfig(alpha=0.1))
    grouped = planner.gains(b)
    m_now = task.metric(b)
    for a in range(len(m.actions)):
        b_bar = m.predict(b, a)
        tau = 0.0
        for x in range(m.n):
            if b_bar[x] > 0.1 * b_bar.max():
                post = b_bar * m.likelihood(int(m.aspect_of_node[x]))
                tau += b_bar[x] * task.metric(post / post.sum())
            else:
                tau += b_bar[x] * m_now
        assert grouped[a] == pytest.approx(m_now - tau, abs=1e-9)


def _same_decision(fast, ref, b, what):
    """The structured kernel's gains equal the reference's, so their best actions agree (up to exact ties)."""
    gf, gr = fast.gains(b), ref.gains(b)
    assert gf == pytest.approx(gr, rel=1e-9, abs=1e-9), what
    best = int(np.argmax(gf))
    assert gr[best] >= gr.max() - 1e-9, f"{what}: structured picks {best}, reference {int(np.argmax(gr))}"
    return int(np.argmax(gr)) == best


def _random_beliefs(m, rng, k):
    """Dense and sparse random beliefs, ones with exact zeros, whole objects, and filtered ones."""
    out = [uniform_prior(m)]
    for i in range(k):
        kind = i % 4
        if kind == 0:
            b = rng.random(m.n) ** rng.choice([1, 4, 12])
        elif kind == 1:  # a few objects carry everything
            b = np.zeros(m.n)
            for o in rng.choice(m.n_objects, size=min(3, m.n_objects), replace=False):
                sl = m.nodes_of(int(o))
                b[sl] = rng.random(sl.stop - sl.start) * (rng.random() < 0.5 or 1e-6)
        elif kind == 2:  # equal rows for many objects, as after observations from the uniform prior
            b = observation_update(m, uniform_prior(m), int(rng.integers(len(m.aspect_keys))))
        else:
            sim = AtgSimulator(m, int(rng.integers(m.n_objects)), 0, rng)
            b = observation_update(m, uniform_prior(m), sim.observe())
            for _ in range(int(rng.integers(1, 6))):
                a = int(rng.integers(len(m.actions)))
                sim.step(a)
                b = bayes_update(m, b, a, sim.observe())
        if b.sum() == 0:
            b[0] = 1.0
        out.append(b / b.sum())
    return out


def test_structured_kernel_decides_as_the_reference_on_random_beliefs():
    """Issue 17: the structured ABP kernel (row groups, aspect families, entropy by aspect) against
    the reference kernel, on ARcube sets with all seven mass classes and on eps = 0."""
    strict = 0
    for size, eps in ((30, 0.01), (120, 0.01), (60, 0.0)):
        m = compile_arcube_set(named_model_set(size), eps=eps)
        assert [len(f.members) for f in m.families] == [c.count for c in m.classes]  # one 20-block family each
        assert all(f.n_blocks == 20 for f in m.families) and len(m.family_shapes) == 1
        task = recognition(m)
        fast = ActiveBeliefPlanner(m, task, AbpConfig(kernel="structured"))
        ref = ActiveBeliefPlanner(m, task, AbpConfig(kernel="reference"))
        assert fast.structured and not ref.structured
        for i, b in enumerate(_random_beliefs(m, np.random.default_rng(size), 40)):
            strict += _same_decision(fast, ref, b, f"|M| = {size}, eps = {eps}, belief {i}")
    assert strict >= 110  # nearly all without even a tie


def test_structured_kernel_at_the_leaves_of_a_deeper_search():
    m = compile_arcube_set(named_model_set(30))
    task = recognition(m)
    rng = np.random.default_rng(3)
    for b in _random_beliefs(m, rng, 6)[1:]:
        deep = [ActiveBeliefPlanner(m, task, AbpConfig(depth=2, kernel=k, node_budget=10**7)).gains(b, 2)
                for k in ("structured", "reference")]
        assert deep[0] == pytest.approx(deep[1], rel=1e-9, abs=1e-9)


def _generic_model(rng, n_objects=9, n_nodes=5, keys=("k0", "k1", "k2", "k3")):
    """ATGs with repeated aspects inside an object (several block layouts per class) and two
    transition structures (two classes, objects interleaved)."""
    atgs = []
    templates = [rng.dirichlet(np.ones(n_nodes), size=(2, n_nodes)) for _ in range(2)]
    f = [{"type": "t", "id": 1, "mean": [0, 0, 0], "cov": np.eye(3).tolist()}]
    for o in range(n_objects):
        g = make_atg(f"obj{o}")
        for n in range(n_nodes):
            add_aspect_node(g, n, str(rng.choice(keys)), f)
        T = templates[o % 2]
        for a, name in enumerate(("A", "B")):
            for n in range(n_nodes):
                p = np.round(T[a, n], 6)
                p[-1] = 1.0 - p[:-1].sum()
                for v in range(n_nodes):
                    add_outcome(g, n, name, name, {}, v, float(p[v]), 1.0 + a)
        atgs.append(g)
    return compile_atgs(atgs, eps=0.2)


def test_structured_kernel_on_generic_atgs_with_several_layouts():
    rng = np.random.default_rng(7)
    m = _generic_model(rng)
    assert len(m.classes) == 2 and len(m.families) > len(m.classes)  # layouts split the classes
    for f in m.families:  # a family's objects see one aspect per block, distinct between blocks
        asp = m.aspect_of_node[m.classes[f.cls].start:m.classes[f.cls].stop].reshape(-1, 5)[f.members]
        assert (asp == f.labels[:, f.block_of_node]).all()
        assert all(len(set(row)) == f.n_blocks for row in f.labels)
    task = recognition(m)
    fast = ActiveBeliefPlanner(m, task, AbpConfig(kernel="structured"))
    ref = ActiveBeliefPlanner(m, task, AbpConfig(kernel="reference"))
    for i, b in enumerate(_random_beliefs(m, rng, 40)):
        _same_decision(fast, ref, b, f"generic belief {i}")
    # tasks the structured kernel does not cover run the reference
    assert not ActiveBeliefPlanner(m, localization(m), AbpConfig(kernel="structured")).structured


def test_structured_kernel_leaves_table_5_1_decisions_unchanged():
    """Same seeds, same trials: every decision of the ABP episodes is the reference's."""
    model = compile_arcube_set(named_model_set(60))
    task = recognition(model)
    for i in range(4):
        obj, start = (13 * i) % 60, (7 * i) % 48
        runs = [run_recognition_episode(model, ActiveBeliefPlanner(model, task, AbpConfig(kernel=k)), obj, start,
                                        np.random.default_rng(i), keep_trace=True) for k in ("structured", "reference")]
        assert runs[0].actions == runs[1].actions and runs[0].action_time == runs[1].action_time
        assert np.array_equal(np.array(runs[0].trace), np.array(runs[1].trace))


def test_veto_returns_next_best_and_cost_weighting_changes_choice(small):
    m = small
    b = observation_update(m, uniform_prior(m), int(m.aspect_of_node[0]))
    planner = ActiveBeliefPlanner(m, recognition(m))
    best = planner.plan(b)
    second = planner.plan(b, feasible=lambda h, a: a != best.action)
    assert second.action != best.action and second.gain <= best.gain
    assert second.action == best.ranking[1][2] or best.ranking[1][0] == best.ranking[0][0]
    weighted = ActiveBeliefPlanner(m, recognition(m), AbpConfig(cost_weighted=True)).gains(b)
    assert np.argmax(weighted) == np.argmax(planner.gains(b) / (m.cost_of @ b))


def test_deeper_search_and_auto_depth(small):
    m = small
    b = observation_update(m, uniform_prior(m), int(m.aspect_of_node[0]))
    task = orient(m, faces_mask(m, top=3))
    d1 = ActiveBeliefPlanner(m, task, AbpConfig(depth=1)).plan(b)
    d2 = ActiveBeliefPlanner(m, task, AbpConfig(depth=2)).plan(b)
    assert d2.depth == 2 and d1.depth == 1
    auto = ActiveBeliefPlanner(m, task, AbpConfig(depth="auto", max_depth=3, time_budget=None)).plan(b)  # nodes only
    assert auto.depth >= 2
    tight = ActiveBeliefPlanner(m, task, AbpConfig(depth="auto", max_depth=3, node_budget=1)).plan(b)
    assert tight.depth == 1


def test_abp_beats_random_on_recognition():
    model = compile_arcube_set(named_model_set(30))
    task = recognition(model)
    abp, rnd = [], []
    for i in range(8):
        obj, start = (7 * i) % 30, (11 * i) % 48
        abp.append(run_recognition_episode(model, ActiveBeliefPlanner(model, task), obj, start,
                                           np.random.default_rng(i)))
        rnd.append(run_recognition_episode(model, RandomPolicy(model, np.random.default_rng(100 + i)), obj, start,
                                           np.random.default_rng(i)))
    assert all(r.correct for r in abp)
    assert np.mean([r.actions for r in abp]) < 0.5 * np.mean([r.actions for r in rnd])


def test_a_recognition_episode_stops_on_the_robots_belief_not_on_the_truth():
    """Eq. 4.12: an episode ends when some object's posterior passes beta, whichever it is (the
    rule once read the true object's posterior, an oracle: an episode stopped only once the truth
    had passed beta).  At beta = 0.3 a cube with a mass twin is often taken for its twin."""
    model = compile_arcube_set(named_model_set(30))
    task = recognition(model)
    truth_short = 0
    for i in range(30):
        r = run_recognition_episode(model, ActiveBeliefPlanner(model, task), i, (11 * i) % 48,
                                    np.random.default_rng(i), stop=0.3, keep_trace=True)
        assert r.actions < 30 and max(r.trace[-1]) > 0.3  # stopped by the rule ...
        assert all(max(ob) <= 0.3 for ob in r.trace[:-1])  # ... as soon as it held, not later
        truth_short += r.object_belief <= 0.3  # stopped though the true object had not passed beta
    assert truth_short > 0


def test_multi_object_scene_identifies_all_three():
    model = compile_arcube_set(named_model_set(30))
    out = multi_object_episode(model, ActiveBeliefPlanner(model, recognition(model)), [2, 9, 21], [0, 13, 30],
                               np.random.default_rng(4))
    assert out["identified"] and out["correct"]
    assert all(n > 0 for n in out["actions_per_hypothesis"].values())


# ------------------------------------------------------------------ Drake diagram
def test_decision_system_ports_and_diagram_episode_converges():
    from pydrake.systems.framework import LeafSystem  # noqa: F401
    from ubot.diagrams.recognition import MakeBeliefEpisodeDiagram, run_belief_episode

    model = compile_arcube_set(named_model_set(30))
    task = recognition(model)
    diagram, world, decide = MakeBeliefEpisodeDiagram(model, task, ActiveBeliefPlanner(model, task), {0: 11}, {0: 7})
    assert decide.num_input_ports() == 2 and decide.num_output_ports() == 1
    assert {decide.get_input_port(i).get_name() for i in range(2)} == {"observation", "skill_done"}
    ep = run_belief_episode(model, task, ActiveBeliefPlanner(model, task), {0: 11}, {0: 7}, seed=3)
    assert ep.done and int(np.argmax(ep.object_beliefs[0])) == 11 and ep.object_beliefs[0][11] > 0.95
    assert ep.actions and all(a.sequence == i + 1 for i, a in enumerate(ep.actions))
    # simulated time covers the actions' costs (each skill takes its ATG cost)
    assert ep.sim_time >= ep.action_cost > 0
    manual = [a for a in ep.actions if a.type in ("FLIP", "LIFT")]
    assert all("grasp_left" in a.params for a in manual)


def test_section_5_4_demonstrations():
    from ubot.belief import demos

    rec, fm = demos.recognize_demo(), demos.find_model_demo()
    assert rec.succeeded and fm.succeeded
    assert rec.objects[-1][rec.object_names.index("o_24")] > 0.95
    assert len(fm.actions) <= len(rec.actions), "find needs no more certainty than recognition"
    ff = demos.find_features_demo()
    assert ff.succeeded and ff.cells[-1][1] > 0.95
    copy = demos.structure_copy_demo()
    assert [p["oriented"] for p in copy["phases"]] == [True, True]
    assert copy["phases"][0]["hypothesis"] != copy["phases"][1]["hypothesis"], "a placed cube leaves the scene"


def test_one_episode_runner_steps_the_world_of_the_chosen_hypothesis(small):
    """``run_episode``: plan -> act in the decision's world -> observe -> Bayes update; stops on
    ``stop``, on ``halt`` (before acting) or at ``max_actions``; the beliefs given stay untouched."""
    from ubot.belief.episode import run_episode

    m = small
    rng = np.random.default_rng(2)
    sims = {h: AtgSimulator(m, o, 3, rng) for h, o in ((0, 0), (1, 1))}
    beliefs = {h: observation_update(m, uniform_prior(m), sims[h].observe()) for h in sims}
    start = {h: b.copy() for h, b in beliefs.items()}
    flip = m.actions.index("FLIP")

    class Alternate:  # FLIP hypothesis 0, then 1, then 0 ...
        def __init__(self):
            self.calls = 0

        def plan(self, bs):
            h, self.calls = self.calls % 2, self.calls + 1
            return Decision(h, "FLIP", flip, 0.0, 1, 0.0)

    log = run_episode(m, Alternate(), sims, beliefs, max_actions=5)
    assert log.actions == 5 and [d.hypothesis for d in log.decisions] == [0, 1, 0, 1, 0]
    assert all(np.array_equal(beliefs[h], start[h]) for h in beliefs), "the caller's beliefs were modified"
    assert len(log.beliefs) == 6 and len(log.observations) == 5 and log.cost == pytest.approx(sum(log.costs))
    b = start[1]  # replay hypothesis 1's two updates by hand
    for z in log.observations[1::2]:
        b = bayes_update(m, b, flip, z)
    assert np.allclose(log.final[1], b)
    halted = run_episode(m, Alternate(), sims, start, 5, halt=lambda d: d.hypothesis == 1)
    assert halted.actions == 1 and halted.halted_by.hypothesis == 1 and len(halted.planning_times) == 2
    assert run_episode(m, Alternate(), sims, start, 5, stop=lambda bs: True).actions == 0
    with pytest.raises(ValueError, match="the same hypotheses"):
        run_episode(m, Alternate(), sims, start[0], 5)


def test_belief_episode_diagram_run_twice_from_fresh_contexts_repeats_itself():
    """The ATG world's simulators and the decision system's beliefs live in the context, and
    an update copies the simulator it moves instead of mutating the context's: two fresh
    contexts of one diagram, and a context cloned mid-run, give the same episode."""
    from pydrake.systems.analysis import Simulator

    from ubot.diagrams.recognition import MakeBeliefEpisodeDiagram

    model = compile_arcube_set(named_model_set(30))
    diagram, world, decide = MakeBeliefEpisodeDiagram(model, recognition(model),
                                                      ActiveBeliefPlanner(model, recognition(model)),
                                                      {0: 7, 1: 12}, {0: 3, 1: 20}, seed=5)

    def history(context):
        log = decide.log(decide.GetMyContextFromRoot(context))
        return [(t, c.action, c.hypothesis) for t, c, _ in log.history], world.world(
            world.GetMyContextFromRoot(context)).total_cost

    runs, clone = [], None
    for k in range(2):
        context = diagram.CreateDefaultContext()
        simulator = Simulator(diagram, context)
        simulator.AdvanceTo(60.0)
        if k == 0:
            clone = context.Clone()
        simulator.AdvanceTo(400.0)
        runs.append(history(context))
    Simulator(diagram, clone).AdvanceTo(400.0)
    assert len(runs[0][0]) >= 3
    assert runs[0] == runs[1] == history(clone)
