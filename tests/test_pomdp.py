"""POMDP files, PBVI (Sec. 4.4), the heuristic solver and the ATG construction (Sec. 4.4.3)."""

import numpy as np
import pytest

from ubot.belief.atg_pomdp import AT_GOAL, atg_pomdp
from ubot.belief.compiled import compile_atgs
from ubot.belief.hsvi import HSVI
from ubot.belief.pbvi import PBVI, AlphaVectors, expand_beliefs, point_backup
from ubot.belief.pomdp import POMDP, evaluate_policy
from ubot.belief.pomdp_file import PomdpParseError, format_pomdp, parse_pomdp, read_pomdp
from ubot.belief.tasks import orient
from ubot.shared_data import shared_dir

TIGER, HALLWAY = shared_dir("pomdp", "Tiger.pomdp"), shared_dir("pomdp", "Hallway.pomdp")


@pytest.fixture(scope="module")
def tiger():
    return read_pomdp(TIGER)


def test_reader_on_tiger(tiger):
    assert tiger.states == ["tiger-left", "tiger-right"]
    assert tiger.actions == ["listen", "open-left", "open-right"] and len(tiger.observations) == 2
    assert tiger.discount == 0.95 and np.allclose(tiger.b0, [0.5, 0.5])
    assert np.allclose(tiger.R, [[-1, -1], [-100, 10], [10, -100]])
    assert np.allclose(tiger.O[0], [[0.85, 0.15], [0.15, 0.85]])  # listen accuracy 0.85
    assert np.allclose(tiger.T[0], np.eye(2)) and np.allclose(tiger.T[1], 0.5)


def test_reader_on_hallway():
    h = read_pomdp(HALLWAY)
    assert (h.n_states, h.n_actions, h.n_observations) == (60, 5, 21)
    assert np.allclose(h.T.sum(axis=2), 1) and np.allclose(h.O.sum(axis=2), 1)
    assert h.b0[56:].sum() == 0 and h.R.max() > 0  # reward for reaching the goal states
    assert np.allclose(h.T[:, 56], h.b0, atol=1e-5), "reaching the goal restarts the episode"


BAD = {
    "number": ("discount: 0.9\nstates: 2\nactions: 1\nobservations: 1\nT: 0\n1 0\n0 x1\nO: 0\nuniform\n", 7, "x1"),
    "action": ("discount: 0.9\nstates: 2\nactions: a b\nobservations: 1\nT: c\nidentity\n", 5, "c"),
    "index": ("discount: 0.9\nstates: 2\nactions: 1\nobservations: 1\nT: 0 : 5 : 0 1.0\n", 5, "5"),
    "values": ("discount: 0.9\nvalues: money\nstates: 2\n", 2, "money"),
    "keyword": ("discount: 0.9\nstates: 2\nactions: 1\nobservations: 1\nQ: 0 : 0\n", 5, "Q"),
    "preamble": ("states: 2\nactions: 1\nobservations: 1\nT: 0\nidentity\nO: 0\nuniform\n", 4, "T"),
}


@pytest.mark.parametrize("case", sorted(BAD))
def test_malformed_files_name_line_and_token(tmp_path, case):
    text, line, token = BAD[case]
    path = tmp_path / f"{case}.pomdp"
    path.write_text(text)
    with pytest.raises(PomdpParseError) as err:
        read_pomdp(path)
    assert err.value.line == line and err.value.token == token, str(err.value)
    assert f"{path}:{line}:" in str(err.value)


def test_row_that_does_not_sum_to_one_is_rejected():
    text = "discount: 0.9\nstates: 2\nactions: 1\nobservations: 1\nT: 0\n0.5 0.4\n0 1\nO: 0\nuniform\n"
    with pytest.raises(PomdpParseError, match="T row for action '0', state '0' sums to 0.9"):
        parse_pomdp(text)


def test_writer_roundtrip(tiger):
    back = parse_pomdp(format_pomdp(tiger, "round trip"))
    assert back.states == tiger.states and np.allclose(back.T, tiger.T) and np.allclose(back.R, tiger.R)


# ------------------------------------------------------------------ backups
def _two_state():
    T = np.stack([np.eye(2), np.eye(2)])
    O = np.ones((2, 2, 1))
    R = np.array([[1.0, 0.0], [0.0, 2.0]])
    return POMDP(["s0", "s1"], ["a0", "a1"], ["z"], T, O, R, 0.5, np.array([0.5, 0.5]))


def test_backup_of_a_two_state_problem_against_hand_computation():
    p = _two_state()
    B = np.eye(2)
    V = AlphaVectors(np.zeros((1, 2)), np.array([0]))
    V1 = point_backup(p, B, V)
    assert np.allclose(V1.vectors, [[1, 0], [0, 2]]) and list(V1.actions) == [0, 1]
    V2 = point_backup(p, B, V1)
    # at s0: a0 gives R + 0.5 [1, 0] = [1.5, 0]; at s1: a1 gives [0, 2] + 0.5 [0, 2] = [0, 3]
    assert np.allclose(V2.vectors, [[1.5, 0], [0, 3]]) and list(V2.actions) == [0, 1]


def test_vectorised_backup_equals_the_equations_written_out():
    rng = np.random.default_rng(0)
    S, A, Z = 4, 3, 3
    T = rng.random((A, S, S)); T /= T.sum(2, keepdims=True)
    O = rng.random((A, S, Z)); O /= O.sum(2, keepdims=True)
    p = POMDP(list("abcd"), list("xyz"), list("uvw"), T, O, rng.normal(size=(A, S)), 0.9, np.full(S, 0.25))
    V = AlphaVectors(rng.normal(size=(5, S)), np.zeros(5, dtype=int))
    B = rng.dirichlet(np.ones(S), size=4)
    fast = point_backup(p, B, V)
    for k, b in enumerate(B):
        best_val, best_vec = -np.inf, None
        for a in range(A):
            g = p.R[a].copy()  # Eq. 4.19
            for z in range(Z):
                gaz = [p.discount * (p.T[a] * p.O[a][:, z][None, :]) @ alpha for alpha in V.vectors]  # Eq. 4.20
                g += max(gaz, key=lambda v: v @ b)  # Eq. 4.21
            if g @ b > best_val:
                best_val, best_vec = g @ b, g  # Eq. 4.22
        assert np.allclose(fast.vectors[k], best_vec)


def _tiger_optimum_by_grid(p, n=2001, iters=800):
    """Value iteration on a fine grid of beliefs p(tiger-left), linear interpolation."""
    grid = np.linspace(0, 1, n)
    V = np.zeros(n)
    for _ in range(iters):
        Q = []
        for a in range(p.n_actions):
            q = grid * p.R[a, 0] + (1 - grid) * p.R[a, 1]
            for z in range(p.n_observations):
                b0 = grid * p.T[a, 0, 0] + (1 - grid) * p.T[a, 1, 0]
                b1 = 1 - b0
                joint0, joint1 = b0 * p.O[a, 0, z], b1 * p.O[a, 1, z]
                pz = joint0 + joint1
                nxt = np.where(pz > 0, joint0 / np.maximum(pz, 1e-300), 0.5)
                q = q + p.discount * pz * np.interp(nxt, grid, V)
            Q.append(q)
        V = np.max(Q, axis=0)
    return float(np.interp(0.5, grid, V))


def test_pbvi_reaches_the_tiger_optimum(tiger):
    optimum = _tiger_optimum_by_grid(tiger)
    assert optimum == pytest.approx(19.37, abs=0.01)
    V = PBVI(tiger, n_points=20, horizon=150, seed=0).solve()
    assert V.value(tiger.b0) == pytest.approx(optimum, rel=0.01)
    assert V.value(tiger.b0) <= optimum + 1e-6, "PBVI is a lower bound"


def test_belief_expansion_keeps_farthest_new_points(tiger):
    """Sec. 4.4.2 on Tiger: from b0 the candidates are a listen posterior (L1 distance 0.7)
    and the opened doors' reset to b0 (distance 0), so the farthest, a listen posterior, is
    added; later rounds keep the old points and add only one-step posteriors of them, none
    already in the set."""
    from ubot.belief.pomdp import belief_update

    B = expand_beliefs(tiger, tiger.b0[None, :], np.random.default_rng(0))
    assert len(B) == 2 and np.allclose(B[0], tiger.b0)
    assert np.allclose(sorted(B[1]), [0.15, 0.85]), f"added {B[1]}, not a listen posterior"
    for seed in range(1, 4):
        B2 = expand_beliefs(tiger, B, np.random.default_rng(seed))
        assert np.allclose(B2[:len(B)], B) and len(B) <= len(B2) <= 2 * len(B)
        posteriors = [belief_update(tiger, b, a, z)[0] for b in B for a in range(3) for z in range(2)]
        for new in B2[len(B):]:
            assert min(np.abs(new - q).sum() for q in posteriors) < 1e-12, f"{new} is no posterior of B"
        gaps = np.abs(B2[:, None, :] - B2[None, :, :]).sum(axis=2) + np.eye(len(B2))
        assert gaps.min() > 1e-9, "a point was added twice"
        B = B2
    assert len(B) > 2


def test_hsvi_brackets_the_optimum_and_honours_its_budget(tiger):
    """Budgets in trials, so the figures are the same on a loaded machine: 5 trials leave a
    wide gap that still brackets the optimum; the next trials close it to the target and
    stop there, before the budget is spent."""
    s = HSVI(tiger)
    quick = s.solve(time_budget=None, max_trials=5, target_gap=0.001)
    assert quick.trials == 5 and quick.gap > 1.0, "5 trials are not enough to close Tiger's gap"
    assert quick.lower <= 19.3714 + 1e-6 <= quick.upper + 1e-6
    r = s.solve(time_budget=None, max_trials=500, target_gap=0.001)
    assert r.lower <= 19.3714 + 1e-6 <= r.upper + 1e-6
    assert 5 < r.trials < 505 and r.gap <= 0.001 * abs(r.upper) + 1e-9, "stopped on the gap, not the budget"
    assert r.lower == pytest.approx(19.37, rel=0.01)
    # a time budget too short for one trial stops at the first check, on either clock
    for clock in ("wall", "process"):
        t = HSVI(tiger).solve(time_budget=1e-12, target_gap=0.001, clock=clock)
        assert t.trials <= 1 and t.time >= 0


def test_policy_evaluator_on_a_fixed_policy(tiger):
    ev = evaluate_policy(tiger, lambda b: 0, runs=50, steps=40, seed=1)  # always listen: -1 per step
    assert ev.mean == pytest.approx(-(1 - 0.95**40) / 0.05) and ev.stderr == pytest.approx(0.0, abs=1e-12)


# ------------------------------------------------------------------ ATG -> POMDP
def test_heaven_and_hell_on_a_three_node_orient_task():
    from test_belief import _tiny_atg

    model = compile_atgs([_tiny_atg()], eps=0.1)
    task = orient(model, np.array([False, True, False]))  # the goal: node b
    ap = atg_pomdp(model, task, discount=0.9)
    p = ap.pomdp
    g = p.actions.index(AT_GOAL)
    heaven, hell = ap.heaven, ap.hell
    assert p.states[heaven] == "heaven" and p.states[hell] == "hell"
    assert p.T[g, 1, heaven] == 1.0 and p.T[g, 0, hell] == 1.0 and p.T[g, 2, hell] == 1.0
    for a in range(p.n_actions):
        assert p.T[a, heaven, heaven] == 1.0 and p.T[a, hell, hell] == 1.0
    assert np.all(p.R[:, heaven] == 0) and np.all(p.R[:, hell] == -3.0)  # the maximal cost
    assert p.R[p.actions.index("PUSH"), 0] == -3.0
    assert p.O[0, heaven, -1] == 1.0 and p.observations[-1] == "end"
    # the goal-initialised vector: declaring now is worth 0 in b, the discounted hell elsewhere
    assert ap.initial.vectors[0, 1] == 0.0 and ap.initial.vectors[0, 0] == pytest.approx(0.9 * -3.0 / 0.1)
    # from certainty in b the best action is to declare the goal
    V = PBVI(p, n_points=5, horizon=20, initial=ap.initial).solve(ap.to_state([0.0, 1.0, 0.0]))
    assert p.actions[V.action(ap.to_state([0.0, 1.0, 0.0]))] == AT_GOAL


def test_upper_bound_matches_its_formula():
    """The compiled bound against the formula written out:
    min(max_a f_a.b, c.b, min_i c.b + phi_i (v_i - c.b_i))."""
    from ubot.belief.hsvi import HSVI

    rng = np.random.default_rng(3)
    p = read_pomdp(TIGER)
    h = HSVI(p)
    c, f = h.upper.corner, h.upper.fib
    assert np.allclose(c, f.max(axis=0))
    pts = rng.dirichlet(np.ones(p.n_states), size=6)
    pts[0] = [1.0, 0.0]  # a point with partial support
    for b in pts:
        h.upper.add(b, float(b @ c) - rng.uniform(0, 15))
    B = rng.dirichlet(np.ones(p.n_states), size=20)
    B[0] = [0.0, 1.0]
    expect = []
    for b in B:
        cb = b @ c
        best = min(cb, max(f @ b))
        for bi, vi in zip(h.upper.points, h.upper.point_values):
            supp = bi > 0
            phi = np.min(b[supp] / bi[supp])
            best = min(best, cb + phi * (vi - bi @ c))
        expect.append(best)
    got = h.upper_values(B)
    assert np.allclose(got, expect)
    # both parts matter on these draws: some beliefs are bound by the FIB, some by a point
    fib_only = np.array([max(f @ b) for b in B])
    assert np.any(got < fib_only - 1e-6) and np.any(np.isclose(got, fib_only))


@pytest.fixture(scope="module")
def arcube_orient():
    from ubot.belief.arcube import ARCube, compile_arcube_set
    from ubot.belief.tasks import faces_mask

    model = compile_arcube_set([ARCube("cube", tuple(range(6)))])
    return model, atg_pomdp(model, orient(model, faces_mask(model, top=4, front=0)))


def test_hsvi_bounds_bracket_simulated_returns_on_the_arcube(arcube_orient):
    """Sec. 5.3.4's ORIENT task: whatever policy is simulated, its mean return may not beat
    the upper bound, and the lower bound's own greedy policy earns at least the lower bound
    (each within three standard errors of 2,000 runs)."""
    from ubot.belief.belief import observation_update, uniform_prior
    from ubot.belief.hsvi import HSVI
    from ubot.belief.sim import AtgSimulator

    model, ap = arcube_orient
    p = ap.pomdp
    rng = np.random.default_rng(0)
    b = ap.to_state(observation_update(model, uniform_prior(model), AtgSimulator(model, 0, 5, rng).observe()))
    h = HSVI(p, ap.initial)
    r = h.solve(b, time_budget=None, max_trials=80, target_gap=0.02)
    assert r.lower <= r.upper and r.relative_gap <= 0.02 and r.trials < 80, "converged inside the trial budget"
    start = POMDP(p.states, p.actions, p.observations, p.T, p.O, p.R, p.discount, b)
    tail = float(-p.R.min()) * p.discount**150 / (1 - p.discount)  # what 150 steps leave out
    own = evaluate_policy(start, h.lower.action, runs=2000, steps=150, seed=2)
    assert own.mean >= r.lower - 3 * own.stderr - tail
    assert own.mean <= r.upper + 3 * own.stderr
    pbvi = PBVI(p, 10, 7, initial=ap.initial).solve(b)
    other = evaluate_policy(start, pbvi.action, runs=2000, steps=150, seed=3)
    assert other.mean <= r.upper + 3 * other.stderr


def test_hsvi_upper_bound_never_drops_below_a_later_lower_bound(arcube_orient):
    """Validity of both bounds over a run: each snapshot's upper bound stays above the lower
    bound reached much later, and the gap closes monotonically."""
    from ubot.belief.hsvi import HSVI

    model, ap = arcube_orient
    h = HSVI(ap.pomdp, ap.initial)
    uppers, gaps = [], []
    for _ in range(4):
        r = h.solve(ap.pomdp.b0, time_budget=None, max_trials=8, target_gap=0.001)
        uppers.append(r.upper)
        gaps.append(r.gap)
    assert all(u >= r.lower - 1e-9 for u in uppers)
    assert all(g2 <= g1 + 1e-9 for g1, g2 in zip(gaps, gaps[1:])) and gaps[-1] < gaps[0]


def test_point_based_planners_update_beliefs_like_the_abp(arcube_orient):
    """The planner interface shared with the ABP: ``update`` is Eq. 4.8-4.9 over the nodes."""
    from ubot.belief.belief import bayes_update, observation_update, process_update, uniform_prior
    from ubot.belief.hsvi import HsviPlanner
    from ubot.belief.pbvi import PbviPlanner

    model, ap = arcube_orient
    b = observation_update(model, uniform_prior(model), 3)
    for planner in (PbviPlanner(ap.pomdp, 10, 7, initial=ap.initial, to_state=ap.to_state, from_state=ap.from_state),
                    HsviPlanner(ap.pomdp, None, initial=ap.initial, to_state=ap.to_state, from_state=ap.from_state,
                                max_trials=1)):
        for action in ("FLIP", "ORBIT+90"):
            a = model.actions.index(action)
            z = int(model.aspect_of_node[np.argmax(process_update(model, b, a))])  # the likeliest aspect
            expect = bayes_update(model, b, a, z)
            assert np.allclose(planner.update(b, action, z), expect, atol=1e-12)
            assert np.allclose(planner.update(b, a, z), expect, atol=1e-12)
        with pytest.raises(ValueError, match="unknown action 'JUMP'"):
            planner.update(b, "JUMP", 0)
    with pytest.raises(ValueError, match="heaven/hell"):
        ap.from_state(np.eye(ap.pomdp.n_states)[ap.heaven])


def test_point_based_planners_honour_vetoes(arcube_orient):
    from ubot.belief.belief import observation_update, uniform_prior
    from ubot.belief.pbvi import PbviPlanner

    model, ap = arcube_orient
    b = observation_update(model, uniform_prior(model), 3)
    planner = PbviPlanner(ap.pomdp, 10, 7, initial=ap.initial, to_state=ap.to_state)
    best = planner.plan(b).action
    vetoed = planner.plan(b, feasible=lambda h, action: action != best)
    assert vetoed.action != best and vetoed.action in ap.pomdp.actions
    with pytest.raises(RuntimeError, match="vetoed"):
        planner.plan(b, feasible=lambda h, action: False)
    assert planner.plan({"cube": b}).action in ap.pomdp.actions  # one hypothesis, as the decision system passes it
    with pytest.raises(ValueError, match="plans for one hypothesis; got 2"):
        planner.plan({"a": b, "b": b})
    with pytest.raises(ValueError, match="PbviPlanner: the belief must be a probability vector"):
        planner.plan(2 * b)


@pytest.mark.parametrize("solver", ["pbvi", "hsvi"])
def test_point_based_planners_drive_the_decision_system(arcube_orient, solver):
    """Sec. 5.3.4 in a Drake diagram: the ATG world and the decision system, planning with
    PBVI or HSVI, until the planner declares the goal; the cube really is oriented then."""
    from ubot.belief.hsvi import HsviPlanner
    from ubot.belief.pbvi import PbviPlanner
    from ubot.diagrams.recognition import MakeBeliefEpisodeDiagram
    from pydrake.systems.analysis import Simulator

    model, ap = arcube_orient
    task = orient(model, ap.goal)
    kw = dict(initial=ap.initial, to_state=ap.to_state, from_state=ap.from_state)
    planner = PbviPlanner(ap.pomdp, 10, 7, **kw) if solver == "pbvi" else HsviPlanner(ap.pomdp, None, max_trials=5, **kw)
    # beta = 1: only the planner's own at_goal may end the episode
    diagram, world, decide = MakeBeliefEpisodeDiagram(model, task, planner, {0: 0}, {0: 17}, seed=4, beta=1.0)
    context = diagram.CreateDefaultContext()
    simulator = Simulator(diagram, context)
    log = decide.log(decide.GetMyContextFromRoot(context))
    while not log.done and context.get_time() < 3000:
        simulator.AdvanceTo(context.get_time() + 50.0)
        log = decide.log(decide.GetMyContextFromRoot(context))
    assert log.done and log.issued.type == "DONE" and log.issued.action == AT_GOAL
    moves = [c for _, c, _ in log.history if c.type != "DONE"]
    assert 1 <= len(moves) < 30
    truth = world.world(world.GetMyContextFromRoot(context)).sims[0].x
    assert ap.goal[truth], f"declared the goal in node {truth}, which is not one"


def test_bounds_grow_in_place_and_prune_soundly():
    """Past the initial capacity and support width the stored bounds still match their
    formulas; pruning never tightens a bound it cannot vouch for."""
    from ubot.belief.bounds import LowerBound, UpperBound

    rng = np.random.default_rng(5)
    S = 6
    fib = rng.uniform(-10, 0, size=(3, S))
    up = UpperBound(fib)
    c = up.corner
    for k in range(40):  # supports of 1..S states, so the padding widens
        b = np.zeros(S)
        supp = rng.choice(S, size=1 + k % S, replace=False)
        b[supp] = rng.dirichlet(np.ones(len(supp)))
        up.add(b, float(min(b @ c, max(fib @ b))) - rng.uniform(0, 3))
    B = rng.dirichlet(np.ones(S), size=50)

    def formula(b):
        best = min(b @ c, max(fib @ b))
        for bi, vi in zip(up.points, up.point_values):
            s = bi > 0
            best = min(best, b @ c + np.min(b[s] / bi[s]) * (vi - bi @ c))
        return best

    before = up.values(B)
    assert len(up) == 40 and np.allclose(before, [formula(b) for b in B])
    kept_points = up.points.copy()
    dropped = up.prune()
    assert dropped > 0 and len(up) == 40 - dropped
    assert np.all(up.values(B) >= before - 1e-12), "pruning may only loosen the bound"
    assert np.allclose(up.values(B), [formula(b) for b in B])
    assert set(map(tuple, up.points)) <= set(map(tuple, kept_points))

    V = rng.normal(size=(40, S))
    V[5] = V[4] - 1.0  # dominated by vector 4
    low = LowerBound(AlphaVectors(V[:1], np.array([0])))
    for i in range(1, 40):
        low.add(V[i], i)
    assert len(low) == 40 and np.allclose(low.values(B), (B @ V.T).max(axis=1))
    assert low.prune() >= 1 and 5 not in low.vectors.actions
    assert np.allclose(low.values(B), (B @ V.T).max(axis=1)), "pointwise dominance loses nothing"
    low.prune(witnesses=B[:5])
    assert np.allclose(low.values(B[:5]), (B[:5] @ V.T).max(axis=1)), "the witnesses keep their best vectors"
    assert np.all(low.values(B) <= (B @ V.T).max(axis=1) + 1e-12)


def test_hsvi_backup_on_its_successors_is_the_pbvi_backup(arcube_orient):
    """HSVI backs the lower bound up from the successors it already has; the vector must be
    the one Eq. 4.19-4.22 (``point_backup``) gives."""
    from ubot.belief.hsvi import HSVI

    model, ap = arcube_orient
    h = HSVI(ap.pomdp, ap.initial)
    h.solve(ap.pomdp.b0, time_budget=None, max_trials=5)
    rng = np.random.default_rng(8)
    for b in rng.dirichlet(np.ones(ap.pomdp.n_states) * 0.3, size=5):
        pz, post, joint = h._successors(b)
        assert np.allclose(pz.sum(axis=1), 1.0)
        alpha, a = h._lower_backup(b, joint)
        ref = point_backup(ap.pomdp, b[None, :], h.lower)
        assert a == ref.actions[0] and np.allclose(alpha, ref.vectors[0])


def test_hsvi_refuses_a_start_that_is_no_distribution(tiger):
    h = HSVI(tiger)
    for bad, what in (([0.7, 0.7], "sum 1.4"), ([1.5, -0.5], "min -0.5"), ([1.0], r"shape \(1,\)"),
                      ([np.nan, 1.0], "sum nan")):
        with pytest.raises(ValueError, match=what):
            h.solve(np.array(bad), time_budget=0.1)
    with pytest.raises(ValueError, match="time_budget must be > 0"):
        h.solve(time_budget=0.0)
    with pytest.raises(ValueError, match="give a time_budget .s. or max_trials"):
        h.solve(time_budget=None)
    with pytest.raises(ValueError, match="max_trials must be an integer >= 0"):
        h.solve(time_budget=None, max_trials=2.5)
    with pytest.raises(ValueError, match=r"clock must be one of \['process', 'wall'\], got 'cpu'"):
        h.solve(clock="cpu")
    assert h.trials == 0 and len(h.upper) == 0, "a refused call changes nothing"
    with pytest.raises(ValueError, match="PBVI.solve: the belief must be a probability vector"):
        PBVI(tiger, 5, 5).solve(np.array([0.2, 0.2]))


# ------------------------------------------------------------------ RockSample, budgets, returns
def test_rocksample_is_the_problem_its_paper_describes():
    """RockSample(5, 5) (Smith & Simmons 2004): 5 x 5 x 2^5 + 1 states; moves, sampling and the
    exit as documented; a check is right with probability (1 + 2^(-d / 20)) / 2."""
    from ubot.belief.rocksample import check_accuracy, rocksample

    p = rocksample(5, 5)
    assert (p.n_states, p.n_actions, p.n_observations) == (801, 10, 3) and p.sparse
    assert np.allclose(p.T.sum(axis=2), 1) and np.allclose(p.O.sum(axis=2), 1)
    assert len(set(p.rocks)) == 5 and (0, 2) not in p.rocks

    def s(x, y, m):
        return p.states.index(f"x{x}y{y}r{m:05b}")

    start = [s(0, 2, m) for m in range(32)]
    assert np.allclose(p.b0[start], 1 / 32) and p.b0.sum() == pytest.approx(1)
    north, south, east, west, sample = range(5)
    term = p.states.index("terminal")
    m = 0b10110
    assert p.T[north, s(2, 1, m), s(2, 2, m)] == 1 and p.T[west, s(0, 3, m), s(0, 3, m)] == 1  # a wall: stay
    assert p.T[south, s(3, 0, m), s(3, 0, m)] == 1 and p.R[west, s(0, 3, m)] == 0
    assert p.T[east, s(4, 1, m), term] == 1 and p.R[east, s(4, 1, m)] == 10  # the exit
    assert np.all(p.T[:, term, term] == 1) and np.all(p.R[:, term] == 0)
    for i, (rx, ry) in enumerate(p.rocks):
        good, bad = m | (1 << i), m & ~(1 << i)
        assert p.R[sample, s(rx, ry, good)] == 10 and p.T[sample, s(rx, ry, good), s(rx, ry, bad)] == 1
        assert p.R[sample, s(rx, ry, bad)] == -10 and p.T[sample, s(rx, ry, bad), s(rx, ry, bad)] == 1
        for x, y in ((0, 0), (4, 4), (rx, ry)):
            acc = check_accuracy(np.hypot(x - rx, y - ry))
            assert acc == pytest.approx(0.5 * (1 + 2 ** (-np.hypot(x - rx, y - ry) / 20)))
            assert p.O[5 + i, s(x, y, good), 1] == pytest.approx(acc)  # "good" for a good rock
            assert p.O[5 + i, s(x, y, bad), 2] == pytest.approx(acc)  # "bad" for a bad one
            assert p.T[5 + i, s(x, y, good), s(x, y, good)] == 1 and p.R[5 + i, s(x, y, good)] == 0
    assert check_accuracy(0.0) == 1.0 and check_accuracy(20.0) == 0.75
    no_rock = next((x, y) for x in range(5) for y in range(5) if (x, y) not in p.rocks)
    assert p.R[sample, s(*no_rock, m)] == -100
    assert np.all(p.O[:5, :, 0] == 1), "moves and sampling observe 'none'"


def test_pbvi_honours_its_budget_inside_a_round(monkeypatch):
    """A budget on a clock that counts work (one unit per belief point backed up): PBVI stops
    within one backup of it, not at the end of a round of ``horizon`` backups (the old check
    overran by up to horizon x |B| units)."""
    from ubot.belief import pbvi as pbvi_module
    from ubot.belief import pomdp as pomdp_module

    work = [0.0]
    inner = pbvi_module._backup_points

    def counted(p, B, V, O_azt):
        work[0] += len(B)
        return inner(p, B, V, O_azt)

    monkeypatch.setattr(pbvi_module, "_backup_points", counted)
    monkeypatch.setitem(pomdp_module.CLOCKS, "work", lambda: work[0])
    p = read_pomdp(HALLWAY)
    for budget in (50.0, 700.0, 1500.0):
        solver = PBVI(p, n_points=64, horizon=60, time_budget=budget, clock="work")
        work[0] = 0.0
        solver.solve()
        assert budget < solver.elapsed <= budget + len(solver.points), "stopped within one backup"
        assert solver.elapsed <= 1.1 * budget or budget < 64
    assert len(solver.points) > 8 and solver.backups < 60 * 7, "the budget, not the points, ended the solve"
    with pytest.raises(ValueError, match="time_budget must be > 0"):
        PBVI(p, 5, 5, time_budget=0.0)
    with pytest.raises(ValueError, match="clock must be one of"):
        PBVI(p, 5, 5, clock="cpu")


def test_pbvi_backup_memory_is_bounded_by_chunks(monkeypatch, tiger):
    """Chunked backups give the same vectors as one pass over all points."""
    from ubot.belief import pbvi as pbvi_module

    B = np.random.default_rng(0).dirichlet(np.ones(2), size=40)
    V = PBVI(tiger, 10, 10).solve()
    whole = point_backup(tiger, B, V)
    monkeypatch.setattr(pbvi_module, "CHUNK_ENTRIES", 1)  # one point per chunk
    chunked = point_backup(tiger, B, V)
    assert np.allclose(whole.vectors, chunked.vectors) and np.array_equal(whole.actions, chunked.actions)


def _tail(p, steps):
    """What a run truncated at ``steps`` can leave out, at most (rewards from then on)."""
    return max(float(p.R.max()), 0.0) * p.discount ** steps / (1 - p.discount)


@pytest.fixture(scope="module")
def rocksample55():
    from ubot.belief.rocksample import rocksample

    return rocksample(5, 5)


@pytest.mark.parametrize("problem, points, horizon, trials, runs, steps", [
    ("tiger", 20, 60, 30, 600, 100), ("hallway", 32, 30, 20, 300, 150), ("rocksample", 48, 25, 40, 300, 120)])
def test_greedy_policies_earn_their_lower_bounds(problem, points, horizon, trials, runs, steps, tiger, rocksample55):
    """The simulated return of the policy PBVI's vectors define (greedy in them) is at least
    their value at b0 minus 3 standard errors (and what truncating the runs leaves out); the
    same for HSVI's lower bound.  Point and trial budgets, so the same on any machine.

    On RockSample(5, 5) plain PBVI's result (``solver.generation``, the last backup's 48
    vectors) fails this: it claims 13.3 and its greedy policy earns 8.5 +- 0.4 (measured);
    the union PBVI returns claims 17.6 and earns 21.2 +- 0.4."""
    p = {"tiger": tiger, "hallway": read_pomdp(HALLWAY), "rocksample": rocksample55}[problem]
    V = PBVI(p, points, horizon, seed=0).solve()
    ev = evaluate_policy(p, V.action, runs=runs, steps=steps, seed=11)
    assert ev.mean >= V.value(p.b0) - 3 * ev.stderr - _tail(p, steps), (ev, V.value(p.b0))
    h = HSVI(p)
    r = h.solve(time_budget=None, max_trials=trials, target_gap=1e-3)
    assert r.lower == pytest.approx(h.lower.value(p.b0)) and r.lower > V.value(p.b0) - 0.2 * abs(V.value(p.b0))
    ev = evaluate_policy(p, h.lower.action, runs=runs, steps=steps, seed=12)
    assert ev.mean >= r.lower - 3 * ev.stderr - _tail(p, steps), (ev, r.lower)
    assert ev.mean <= r.upper + 3 * ev.stderr


def test_corner_updates_lower_the_sawtooth_soundly(tiger):
    """Tiger's corners are backed up after every trial: they fall far below the FIB's, the
    bound still matches its formula (the corners' interpolation included) and stays above
    a valid lower bound everywhere on the belief line."""
    h = HSVI(tiger)
    h.solve(time_budget=None, max_trials=20, target_gap=1e-3)
    up = h.upper
    assert np.all(up.corner < up.fib.max(axis=0) - 10), up.corner
    B = np.stack([np.linspace(0, 1, 101), 1 - np.linspace(0, 1, 101)], axis=1)
    expect = []
    for b in B:
        best = min(b @ up.corner, max(up.fib @ b))
        for bi, vi in zip(up.points, up.point_values):
            s = bi > 0
            best = min(best, b @ up.corner + np.min(b[s] / bi[s]) * (vi - bi @ up.corner))
        expect.append(best)
    assert np.allclose(h.upper_values(B), expect)
    ref = HSVI(tiger, corner_updates=False)
    ref.solve(time_budget=None, max_trials=80, target_gap=1e-4)
    assert np.all(h.upper_values(B) >= ref.lower.values(B) - 1e-9)


def test_solvers_run_with_one_blas_thread_and_restore_the_count(tiger, monkeypatch):
    """HSVI and PBVI run their products on one OpenBLAS thread (a second only spins on this
    shared machine) and leave the process's count as they found it."""
    from ubot.belief import blas

    libs = blas._loaded_openblas()
    if not libs:
        pytest.skip("numpy's BLAS here is not an OpenBLAS")
    get, put = libs[0]
    before = get()
    put(2)
    try:
        seen = []
        real = HSVI._update_corners

        def after_trial(self, *args):
            seen.append(get())
            return real(self, *args)

        monkeypatch.setattr(HSVI, "_update_corners", after_trial)
        HSVI(tiger).solve(time_budget=None, max_trials=2)
        assert seen and set(seen) == {1}
        assert get() == 2
        with blas.blas_threads(None):
            assert get() == 2
    finally:
        put(before)


@pytest.mark.parametrize("problem", ["tiger", "hallway", "arcube"])
def test_compiled_trial_is_the_numpy_search(problem, tiger, arcube_orient, monkeypatch):
    """The compiled trial (``hsvi_trial``) makes the same choices and backups as the numpy
    ``_explore``: with the prunings (whose cadence differs: inside a trial there, between
    trials here) switched off, three trials leave the same vectors and sawtooth points, and
    the same bounds at b0 and elsewhere."""
    from ubot.belief.bounds import UpperBound

    p, init = {"tiger": (tiger, None), "hallway": (read_pomdp(HALLWAY), None),
               "arcube": (arcube_orient[1].pomdp, arcube_orient[1].initial)}[problem]
    monkeypatch.setattr(HSVI, "_prune_lower", lambda self: None)
    monkeypatch.setattr(UpperBound, "prune", lambda self: 0)
    runs = []
    for compiled in (False, True):
        h = HSVI(p, init, compiled=compiled)
        runs.append((h, h.solve(time_budget=None, max_trials=3, target_gap=1e-3)))
    (ref, r0), (fast, r1) = runs
    assert r1.trials == r0.trials == 3 and fast._updates == ref._updates > 3
    assert r1.lower == pytest.approx(r0.lower, abs=1e-9) and r1.upper == pytest.approx(r0.upper, abs=1e-9)
    assert np.allclose(fast.lower.vectors, ref.lower.vectors) and np.array_equal(fast.lower.actions, ref.lower.actions)
    assert np.allclose(fast.upper.points, ref.upper.points) and np.allclose(fast.upper.point_values,
                                                                           ref.upper.point_values)
    B = np.random.default_rng(3).dirichlet(np.ones(p.n_states) * 0.5, size=20)
    assert np.allclose(fast.upper_values(B), ref.upper_values(B)) and np.allclose(fast.lower.values(B),
                                                                                ref.lower.values(B))


@pytest.mark.parametrize("problem", ["tiger", "rocksample"])
def test_pruned_lower_bound_stays_uniformly_improvable(problem, tiger, rocksample55, monkeypatch):
    """After witness pruning every vector of HSVI's policy is at most its one-step
    lookahead on the set, ``alpha . b <= R_a . b + gamma sum_z max_k alpha_k . (b T_a (.) O_a,z)``,
    at b0 and at the beliefs the search stored: what makes the greedy policy earn the
    bound.  Without the children kept (the archive) this fails on RockSample(5, 5), whose
    greedy policy then earned 18.8 +- 0.6 against a claimed 21.4."""
    from ubot.belief.bounds import LowerBound

    p = {"tiger": tiger, "rocksample": rocksample55}[problem]

    def worst(h):
        pol = h.lower
        B = np.vstack([p.b0[None, :], h.upper.points[:: max(1, len(h.upper) // 40)]])
        O_azt = np.transpose(p.O, (0, 2, 1))
        excess = -np.inf
        for b in B:
            vals = pol.vectors @ b
            for k in np.argsort(-vals)[:5]:  # the vectors greedy execution picks near b
                a = pol.actions[k]
                joint = (b @ p.T[a])[None, :] * O_azt[a]  # (Z, S)
                look = p.R[a] @ b + p.discount * np.max(joint @ pol.vectors.T, axis=1).sum()
                excess = max(excess, vals[k] - look)
        return excess

    h = HSVI(p, trial_fraction=0.0)
    h.solve(time_budget=None, max_trials=20, target_gap=1e-3)
    assert worst(h) <= 1e-9
    if problem == "rocksample":
        monkeypatch.setattr(LowerBound, "_protect", lambda self, chosen, present: None)
        h = HSVI(p, trial_fraction=0.0)
        h.solve(time_budget=None, max_trials=20, target_gap=1e-3)
        if worst(h) <= 0.1:
            # Measured (session 16): which near-tied vectors the unprotected pruning drops depends on
            # OpenBLAS's kernel for the CPU: with OPENBLAS_CORETYPE=Haswell the excess is 0.47, with
            # this Xeon's own kernel 7e-15, so here the check of the check cannot bite.  Reported,
            # not failed: the property above was asserted either way.
            pytest.xfail("without the archive, pruning left the bound improvable on this CPU's BLAS "
                         "kernel: the test cannot show it would catch the lost children here")
