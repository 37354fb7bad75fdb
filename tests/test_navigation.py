"""Dexterous mobility: worlds, primitives, heuristic and lattice A* (Sec. 6.1-6.2.3)."""

import json
import math

import numpy as np
import pytest

from ubot.navigation.astar import cost_to_go, plan_lattice, search_heuristic
from ubot.navigation.heuristic import grid_move_costs
from ubot.navigation.packed import primitive_layers
from ubot.navigation.lattice import (BALANCING, N_HEADINGS, PRONE, Primitive, PrimitiveError, PrimitiveSet, make_primitives,
                                     validate_primitives)
from ubot.navigation.scenarios import GOAL, START, scenario
from ubot.navigation.world import World, WorldFileError, load_world, save_world

PRIMS = make_primitives()


def _small_world():
    """5.6 m x 2.4 m, a wall stub from below at x = 1.2 m, a low-hanging bar at x = 3.2 m (room
    on both sides of it for the oriented prone footprint: hands 1.27 m ahead, the transitions
    swept 0.86 m back)."""
    clearance = np.full((60, 140), np.inf)
    clearance[:2, :] = clearance[-2:, :] = clearance[:, :2] = clearance[:, -2:] = 0.0
    clearance[2:28, 30:33] = 0.0
    clearance[:, 80:83] = np.where(clearance[:, 80:83] > 0, 0.6, 0.0)
    return World(clearance, np.ones_like(clearance, dtype=bool), 0.04, (0.0, 0.0), "small")


def test_world_roundtrip_and_posture_maps(tmp_path):
    w = scenario("S2")
    path = save_world(w, tmp_path / "s2.json")
    back = load_world(path)
    assert np.array_equal(back.clearance, w.clearance) and back.resolution == w.resolution
    # the low bar blocks balancing but not prone-scooting; footprints differ
    bar = (w.clearance == 0.6)
    assert not w.affords("balancing")[bar].any() and w.affords("prone")[bar].all()
    # (prone: the map of each heading, the footprint reaching ahead of the axle)
    assert w.oriented_obstacles("prone").sum(axis=(1, 2)).min() > w.obstacles("balancing").sum() - bar.sum() * 4


def test_bad_world_files(tmp_path):
    w = _small_world()
    path = save_world(w, tmp_path / "m.json")
    legend = json.loads(path.read_text())
    grey = sorted(legend["levels"])[0]
    del legend["levels"][grey]
    (tmp_path / "m.json").write_text(json.dumps(legend))
    with pytest.raises(WorldFileError, match=rf"grey level {grey} .* is not in the legend"):
        load_world(path)
    (tmp_path / "m.json").write_text(json.dumps({"image": "m.pgm", "levels": {}}))
    with pytest.raises(WorldFileError, match="missing field 'resolution'"):
        load_world(path)
    (tmp_path / "m.pgm").write_bytes(b"P2\n3 3\n255\n")
    (tmp_path / "m.json").write_text(json.dumps({"image": "m.pgm", "resolution": 0.04, "levels": {}}))
    with pytest.raises(WorldFileError, match="not a binary PGM"):
        load_world(path)
    (tmp_path / "m.pgm").write_bytes(b"P5\n3 3\n255\n" + bytes(5))
    with pytest.raises(WorldFileError, match="5 pixel bytes, header says 3 x 3"):
        load_world(path)


def test_primitives_end_on_the_lattice_and_respect_postures():
    step = 2 * math.pi / 36
    assert all(isinstance(p.dx, int) and isinstance(p.dy, int) for p in PRIMS.primitives)
    prone_arcs = [p for p in PRIMS.primitives if p.posture == PRONE and p.dheading]
    assert prone_arcs and all(0.3 / (abs(p.dheading) * step) >= 1.2 for p in prone_arcs)
    assert not [p for p in PRIMS.primitives if p.posture == PRONE and p.kind == "rotate"]
    rotations = [p for p in PRIMS.primitives if p.kind == "rotate"]
    assert all(p.cost == pytest.approx(0.5 * 2 * step / 0.3) for p in rotations)  # 0.3 rad -> 2 headings
    assert {p.cost for p in PRIMS.primitives if p.kind == "forward"} == {0.48, 0.60}  # Table 6.1
    bad = PrimitiveSet(0.04, [Primitive(PRONE, 3, "forward", 7, 0, 2, 0.48, ((0, 0), (7, 0)), 0.3)])
    with pytest.raises(PrimitiveError, match=r"primitive 0 \(prone, heading 3, forward, dh 2\): radius"):
        validate_primitives(bad)
    bad = PrimitiveSet(0.04, [Primitive(BALANCING, 0, "forward", 7, 0, 0, 0.6, ((0, 0),), 0.3)])
    with pytest.raises(PrimitiveError, match="swept cells must include the start and end"):
        validate_primitives(bad)


def test_astar_is_optimal_against_exhaustive_search():
    w = _small_world()
    start, goal = (0.6, 0.6, 0.0), (5.0, 1.8)
    a = plan_lattice(w, start, goal, primitives=PRIMS)
    heading = plan_lattice(w, start, goal, primitives=PRIMS, heuristic="heading")
    flat = plan_lattice(w, start, goal, primitives=PRIMS, heuristic="2d")
    d = plan_lattice(w, start, goal, primitives=PRIMS, use_heuristic=False)
    assert a.found and d.found
    assert all(p.cost == pytest.approx(d.cost) for p in (a, heading, flat))
    assert a.expansions < heading.expansions <= flat.expansions < d.expansions
    assert a.heuristic_states > 0 and heading.heuristic_states == 0
    assert a.transitions == 2, "the bar at x = 3.2 m is passed scooting"


def test_an_unreachable_goal_ends_the_search_at_once():
    """A wall across the small world: the 2-D table has no path, so no state is queued (with every
    f at the 2-D table's 1e18 the search used to wander, re-opening states: 2 M expansions of a
    389 k-state lattice, 50 M with ties broken by g) and no corridor is searched."""
    w = _small_world()
    clearance = w.clearance.copy()
    clearance[:, 40:44] = 0.0
    cut = World(clearance, np.ones_like(clearance, dtype=bool), 0.04, (0.0, 0.0), "cut")
    for heuristic in ("corridor", "heading", "2d"):
        plan = plan_lattice(cut, (0.6, 0.6, 0.0), (5.0, 1.8), primitives=PRIMS, heuristic=heuristic)
        assert not plan.found and plan.cost == math.inf
        assert plan.expansions == 1 and plan.heuristic_states == 0, (heuristic, plan.expansions)


@pytest.mark.parametrize("goal_posture", [BALANCING, PRONE])
def test_heuristics_are_admissible_at_every_state(goal_posture):
    """Issue 17: every heuristic the search can use -- the 2-D table, the heading-aware table (its
    max with the free-space table) and the corridor table (the default), each exactly as
    ``plan_lattice`` evaluates it (``search_heuristic``) -- against the exact lattice cost-to-go of
    every state of a small world (a Dijkstra backwards over the whole lattice), for a goal in
    either posture and a start in either posture."""
    w = _small_world()
    start, goal = (0.6, 0.6, 0.0), ((5.0, 1.8) if goal_posture == BALANCING else (2.8, 1.8))
    exact = cost_to_go(w, goal, goal_posture, PRIMS)
    reachable = np.isfinite(exact)
    assert reachable.sum() > 50_000

    def excess(table):
        out = np.full(exact.shape, -np.inf)
        np.subtract(table, exact, out=out, where=reachable)
        return out

    tables = {}
    for start_posture in (BALANCING, PRONE):
        for name, kw in (("2d", {}), ("heading", {}), ("corridor", {}), ("corridor", {"slack": 0.3}),
                         ("corridor", {"slack": 6.0})):
            table = search_heuristic(w, start, goal, start_posture, goal_posture, PRIMS, name, **kw)
            worst = excess(table)
            where = np.unravel_index(np.argmax(worst), worst.shape)
            assert worst.max() <= 1e-9, f"{name} {kw} overestimates by {worst.max():.3g} s at {where}"
            tables[name, start_posture, kw.get("slack")] = table
        # a corridor over the whole map is the exact cost-to-go
        whole = search_heuristic(w, start, goal, start_posture, goal_posture, PRIMS, "corridor", slack=np.inf)
        assert np.allclose(whole[reachable], exact[reachable], rtol=0, atol=1e-9)
    flat, heading = tables["2d", BALANCING, None], tables["heading", BALANCING, None]
    # the headings add information: facing away from the goal costs more than the 2-D table says
    assert (heading > flat + 0.5).sum() > 1000
    # and the corridor more: exact at the states on cells whose 2-D path cost is within the slack
    corridor = tables["corridor", BALANCING, 6.0]
    tight = np.isclose(corridor, exact) & reachable
    assert tight.sum() > 2 * (np.isclose(heading, exact) & reachable).sum()
    assert (corridor >= heading - 1e-12).all() and (tables["corridor", BALANCING, 0.3] <= corridor + 1e-9).all()
    # tight where they should be: a free cell next to the goal square costs one move
    gx, gy = w.cell(*goal)
    flat2 = flat[..., 0]
    near = [(y, x) for y, x in ((gy, gx + 2), (gy, gx - 2), (gy + 2, gx), (gy - 2, gx)) if flat2[goal_posture, y, x] < 1e17]
    assert near and all(flat2[goal_posture, y, x] == pytest.approx(grid_move_costs(PRIMS, goal_posture)[(1, 0)])
                        for y, x in near)


def test_paths_never_cross_obstacles_and_scenarios_transitions():
    expected = {"S1": 0, "S2": 2, "S3": 4}  # Sec. 6.2.1
    # expansions with the corridor heuristic and ties broken towards the larger g, against Table
    # 6.2's 7,327 and 22,850 (issue 17; the heading table expanded 80,897 / 49,962 / 1,006,831 and
    # the first 2-D table 199,223 / 162,970 / 1,021,312, for the same optimal costs)
    # S3's depression (Sec. 6.2.3.3) makes A* search most of the lattice: a bound, not Table 6.2's
    most = {"S1": 7_327, "S2": 22_850, "S3": 1_100_000}
    # S3 with its bend 1.6 m east (scenarios.S3_BEND_SHIFT: with the bend at 7.8 m the oriented prone
    # footprint leaves no plan; 95.24 s with the former 0.55 m disc, not drivable)
    cost = {"S1": 24.6, "S2": 57.46, "S3": 96.32}
    for name, transitions in expected.items():
        w = scenario(name)
        plan = plan_lattice(w, START, GOAL, primitives=PRIMS)
        layers = w.lattice_occupancy()[0]
        assert plan.found and plan.transitions == transitions, (name, plan.transitions)
        assert plan.expansions <= most[name], (name, plan.expansions)
        assert plan.cost == pytest.approx(cost[name], abs=1e-6), (name, plan.cost)
        for (p, x, y, h), move in zip(plan.states, plan.moves):
            if move == "transition":  # both footprints fit at the heading, the prone one swept back
                assert not w.transition_obstacles()[h, y, x] and not w.oriented_obstacles("prone")[h, y, x]
                continue
            assert move.posture == p and move.start_heading == h
            h2 = (h + move.dheading) % 36
            layer = layers[primitive_layers([move])[0]]  # prone arcs: the arms steered into the turn
            for dx, dy in move.cells:  # free for the footprint at both headings of the move
                for hh in (h, h2):
                    assert not layer[hh, y + dy, x + dx]
        assert plan.expansions_per_second > 0


# ------------------------------------------------------------------ hierarchical A* and ATGs
def test_hierarchical_astar_on_the_scenarios():
    from ubot.navigation.astar import PackedPrimitives
    from ubot.navigation.hastar import plan_hierarchical

    packed = PackedPrimitives(PRIMS)
    for name, transitions in {"S1": 0, "S2": 2, "S3": 4}.items():
        w = scenario(name)
        optimal = plan_lattice(w, START, GOAL, primitives=PRIMS)
        plan = plan_hierarchical(w, START, GOAL, packed=packed)
        assert plan.found and plan.transitions == transitions, name
        assert optimal.cost - 1e-9 <= plan.cost <= 1.15 * optimal.cost, (name, plan.cost, optimal.cost)
        kinds = {s.kind for s in plan.subgoals}
        assert {"start", "goal"} <= kinds
        assert ("boundary" in kinds) == (name != "S1"), "borders between posture sets only in S2 and S3"
        assert "corner" in kinds or name != "S1", "the bends' convex corners"
        # the refined path is feasible: consecutive states of one posture are lattice moves
        # whose swept cells are free, and a change of posture happens in place
        layers = w.lattice_occupancy()[0]  # [layer, heading, y, x]
        moves = {}
        for m in PRIMS.primitives:
            moves.setdefault((m.posture, m.start_heading, m.dx, m.dy, m.dheading), []).append(m)
        assert plan.states[0][1:3] == w.cell(*START[:2])
        gx, gy = w.cell(*GOAL)
        assert max(abs(plan.states[-1][1] - gx), abs(plan.states[-1][2] - gy)) <= 1, (name, plan.states[-1])
        changes = 0
        for (p, x, y, h), (p2, x2, y2, h2) in zip(plan.states, plan.states[1:]):
            if p2 != p or (x2, y2, h2) == (x, y, h):  # a posture change, or the next stretch's start
                assert (x2, y2) == (x, y), (name, "a stretch starts away from where the last one ended")
                assert p2 == p or not w.transition_obstacles()[h, y, x], (name, "a transition where it does not fit")
                changes += p2 != p
                continue
            dh = (h2 - h) % N_HEADINGS
            options = moves.get((p, h, x2 - x, y2 - y, dh), []) + moves.get((p, h, x2 - x, y2 - y, dh - N_HEADINGS), [])
            free = [m for m in options if not any(layers[primitive_layers([m])[0]][hh, y + cy, x + cx]
                                                  for cx, cy in m.cells for hh in (h, h2))]
            assert free, (name, "no free lattice move from", (p, x, y, h), "to", (p2, x2, y2, h2))
        assert changes == transitions, (name, changes)


def test_environment_atgs_with_a_door():
    from ubot.navigation.env_atg import compile_environment, environment_atgs, s3_door_map, start_belief

    topo = s3_door_map()
    atgs, priors = environment_atgs(topo)
    assert len(atgs) == 2 and priors == [0.5, 0.5]
    open_g, closed_g = atgs
    assert open_g.number_of_nodes() == closed_g.number_of_nodes()
    assert closed_g.number_of_edges() < open_g.number_of_edges(), "no passage through the closed door"
    # the door is observable only where it is seen
    keys = lambda g: {d["aspect"]["key"] for _, d in g.nodes(data=True)}  # noqa: E731
    differ = keys(open_g) ^ keys(closed_g)
    assert differ and all("door_view" in k or k.startswith("door/") for k in differ)
    # a closed door removes exactly the drives through it, both ways and in both postures
    edges = lambda g: {(u, v, d["action"]) for u, v, d in g.edges(data=True)}  # noqa: E731
    assert edges(open_g) - edges(closed_g) == {(("door", p), ("B", p), "goto:B") for p in ("balancing", "prone")} | \
        {(("B", p), ("door", p), "goto:door") for p in ("balancing", "prone")}
    assert edges(closed_g) <= edges(open_g)
    model, task, prior = compile_environment(topo, "B")
    b = start_belief(model, prior, "A")
    at_a = [model.node_index(o, ("A", "balancing")) for o in range(model.n_objects)]
    assert np.allclose(b[at_a], [prior[name] for name in model.objects]) and b[at_a].sum() == pytest.approx(1.0)
    assert task.cell_belief(b)[1] == 0, "the robot starts away from the goal"
    goal = start_belief(model, prior, "B")
    assert task.cell_belief(goal)[1] == pytest.approx(1.0), "balancing at B is the goal in either ATG"


def test_atg_level_hastar_and_the_door_episode():
    from ubot.navigation.env_atg import atg_path, door_episode, environment_atgs, s3_door_map

    topo = s3_door_map()
    open_g, closed_g = environment_atgs(topo)[0]
    _, c_open = atg_path(open_g, ("A", "balancing"), ("B", "balancing"))
    path, c_closed = atg_path(closed_g, ("A", "balancing"), ("B", "balancing"))
    assert c_open < c_closed
    assert sum(1 for a, b in zip(path, path[1:]) if a[1] != b[1]) == 4, "S3's hallway needs four transitions"
    for door_open in (True, False):
        ep = door_episode(topo, door_open)
        assert ep["reached"], door_open
        assert ep["actions"][0] == "goto:A_north", "with the door unknown, go and look first"
        assert ep["door_belief"] > 0.99, "the door's state is known by the end"
    assert door_episode(topo, True)["cost"] == pytest.approx(c_open)


def test_forward_reach_length_is_the_dubins_turn_then_straight_length():
    import math

    from ubot.navigation.hastar import forward_reach_length

    R = 1.2
    assert forward_reach_length(2.0, 0.0, R) == pytest.approx(2.0)  # straight ahead
    # a quarter turn to the left ends at (R, R): a quarter circle, no straight part
    assert forward_reach_length(R, R, R) == pytest.approx(math.pi / 2 * R, rel=1e-6)
    # behind the car: at least half a turn first
    assert forward_reach_length(-1.0, 3 * R, R) > math.pi / 2 * R
    # mirror symmetry left/right
    assert forward_reach_length(1.0, 2.0, R) == pytest.approx(forward_reach_length(1.0, -2.0, R))


def test_exact_expectimax_proves_the_door_maps_first_action():
    """The benchmarks' reference first action, computed: at p_open = 0.5 go and look (the
    cost is the drive to the door's view plus the average of each world's shortest path
    from there); when the door is rarely open, the hallway route without looking wins."""
    from ubot.navigation.env_atg import (compile_environment, cost_to_goal, exact_expectimax, s3_door_map,
                                         start_belief)

    model, task, prior = compile_environment(s3_door_map(0.5), "B")
    b = start_belief(model, prior, "A")
    e = exact_expectimax(model, task, b)
    assert e.action == "goto:A_north" and e.margin > 1.0
    h = cost_to_goal(model, task.cell_of_node == task.goal_cell)
    is_open = [name.endswith("_open") for name in model.objects]
    view = {is_open[o]: model.node_index(o, ("door_view", "balancing")) for o in range(model.n_objects)}
    start = {is_open[o]: model.node_index(o, ("A", "balancing")) for o in range(model.n_objects)}
    drive = h[start[True]] - h[view[True]]  # the open world's shortest path runs through the door's view
    assert e.cost == pytest.approx(drive + 0.5 * h[view[True]] + 0.5 * h[view[False]], rel=1e-9)
    rare = compile_environment(s3_door_map(0.05), "B")
    e_rare = exact_expectimax(rare[0], rare[1], start_belief(rare[0], rare[2], "A"))
    assert e_rare.action != "goto:A_north"
    closed = next(o for o, name in enumerate(rare[0].objects) if name.endswith("closed"))
    h_rare = cost_to_goal(rare[0], rare[1].cell_of_node == rare[1].goal_cell)
    assert e_rare.cost <= h_rare[rare[0].node_index(closed, ("A", "balancing"))] + 1e-9, "no worse than the sure route"


# ------------------------------------------------------------------ the oriented prone footprint
def _covered(box, slabs, tol=1e-9):
    """Every point of the robot-frame box (x0, x1, y0, y1) lies in the union of the slabs."""
    slabs = [(s[0], s[1], -s[2], s[2]) if len(s) == 3 else s for s in slabs]
    for x in np.linspace(box[0], box[1], 9):
        for y in np.linspace(box[2], box[3], 9):
            if not any(x0 - tol <= x <= x1 + tol and y0 - tol <= y <= y1 + tol for x0, x1, y0, y1 in slabs):
                return False
    return True


def test_prone_footprints_cover_the_plants_geometry():
    """PRONE_FOOTPRINT / STEERED_FOOTPRINT are uBot-6's: every collision geometry (its AABB in the
    robot frame about the axle's midpoint) in the elbow stance, prone and the hand stance lies in
    the footprint, and in the elbow stance steered for the lattice's left arc in the steered one;
    the footprint's front is within 2 cm of the hands (not padded: the margin is separate)."""
    from ubot.navigation.world import PRONE_FOOTPRINT, STEERED_FOOTPRINT
    from ubot.plant.build import make_plant
    from ubot.plant.measure import geometry_extents
    from ubot.plant.postures import apply_posture, posture
    from ubot.systems.scooting import scoot_geometry, steer

    plant, sg, model = make_plant("ubot6")

    def boxes(ctx):
        a = 0.5 * sum(plant.EvalBodyPoseInWorld(ctx, plant.GetBodyByName(f"{s}_wheel_link", model.instance))
                      .translation()[:2] for s in ("left", "right"))
        return [(e.lower[0] - a[0], e.upper[0] - a[0], e.lower[1] - a[1], e.upper[1] - a[1], e.name)
                for e in geometry_extents(model, sg, ctx, "collision")]

    front = 0.0
    for name, h in (("four_point_elbow", 0.26), ("four_point_elbow", 0.30), ("prone", None), ("four_point_hand", None)):
        ctx = plant.CreateDefaultContext()
        apply_posture(model, ctx, posture(model, name, h) if h else posture(model, name))
        for b in boxes(ctx):
            assert _covered(b[:4], PRONE_FOOTPRINT), (name, h, b)
            front = max(front, b[1])
    assert front > 1.1 and max(s[1] for s in PRONE_FOOTPRINT) - front < 0.02  # the hands, 1.19 m ahead
    ctx = plant.CreateDefaultContext()
    apply_posture(model, ctx, posture(model, "four_point_elbow"))
    steer(model, ctx, math.atan(scoot_geometry(model, ctx).wheelbase / (0.3 / math.radians(10.0))))
    steered = boxes(ctx)
    assert all(_covered(b[:4], STEERED_FOOTPRINT) for b in steered)
    assert not all(_covered(b[:4], PRONE_FOOTPRINT) for b in steered), "steering swings the hands out"


def test_oriented_footprint_blocks_the_heading_facing_a_wall():
    """A prone robot 0.9 m from a wall: facing it, its hands (1.19 m ahead) would be in the wall,
    so the state is blocked; facing away it is free (the old 0.55 m disc was free both ways).  A
    transition there fits at neither heading: facing away the base rolls back 1.03 m (+ 0.07 m) into
    the wall; 1.2 m from it, it fits facing away."""
    clearance = np.full((100, 100), np.inf)
    clearance[:, 75:] = 0.0  # a wall from x = 3.0 m
    w = World(clearance, np.ones_like(clearance, dtype=bool), 0.04, (0.0, 0.0), "wall")
    x, y = w.cell(3.0 - 0.04 - 0.9, 2.0)
    prone, tocc = w.oriented_obstacles("prone"), w.transition_obstacles()
    assert prone[0, y, x] and not prone[18, y, x]  # heading 0 faces the wall, 18 (180 degrees) away
    assert prone[1, y, x] and prone[35, y, x] and not prone[17, y, x] and not prone[19, y, x]
    assert not w.obstacles("balancing")[y, x] and not w.obstacles("prone")[y, x]  # free at some heading
    assert tocc[0, y, x] and tocc[18, y, x]  # facing it the hands, facing away the base rolling back
    x3 = 75 - 30  # 1.2 m from the wall: facing away the transition fits, facing it the hands do not
    assert not tocc[18, y, x3] and tocc[0, y, x3] and not w.obstacles("balancing")[y, x3]
    left, right = w.steered_obstacles(1), w.steered_obstacles(-1)
    # facing north along the wall 0.60 m from it: the arms steered right (towards it) reach it, left not
    x2 = 75 - 15
    assert right[9, y, x2] and not left[9, y, x2] and not prone[9, y, x2]
    # the planner keeps the hands out of the wall: a plan ending prone facing it stops 1.27 m short
    plan = plan_lattice(w, (1.0, 2.0, 0.0), (2.5, 2.0), primitives=PRIMS, goal_posture=PRONE)
    assert not plan.found or all(not prone[h, yy, xx] for p, xx, yy, h in plan.states if p == PRONE)
