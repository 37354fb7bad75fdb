"""Named postures (Sec. 3.2): contacts on the floor, nothing else touching, Eq. 3.1."""

import math

import numpy as np
import pytest
from hypothesis import given, settings, strategies as st
from scipy.spatial import ConvexHull

from ubot.plant.build import make_plant
from ubot.plant.measure import floor_clearances, geometry_extents
from ubot.plant.postures import POSTURES, apply_posture, eq_3_1, posture

CONTACT_TOL = 0.005  # contacts within 5 mm of the floor
CLEAR = 0.001  # every other geometry at least 1 mm above it


def _check(plant_bundle, p):
    plant, scene_graph, model = plant_bundle
    ctx = plant.CreateDefaultContext()
    apply_posture(model, ctx, p)
    clearance = floor_clearances(model, scene_graph, ctx)
    for name in p.contacts:
        assert abs(clearance[name]) <= CONTACT_TOL, f"{p.name}: contact {name} at {clearance[name]:.4f} m"
    others = {n: z for n, z in clearance.items() if n not in p.contacts}
    lowest = min(others, key=others.get)
    assert others[lowest] > CLEAR, f"{p.name}: {lowest} touches the floor ({others[lowest]:.4f} m)"
    return plant, scene_graph, model, ctx


@pytest.mark.parametrize("name", POSTURES)
def test_posture_contacts(plant_bundle, name):
    p = posture(plant_bundle[2], name)
    _check(plant_bundle, p)
    expected_points = {"balancing": 2, "prone": None, "four_point_hand": 4, "four_point_elbow": 4}
    if expected_points.get(name):
        assert len(p.contacts) == expected_points[name]
    if name.startswith("three_point"):
        assert len(p.contacts) == 3


def test_balancing_puts_com_over_axle(plant_bundle):
    plant, _, model = plant_bundle
    ctx = plant.CreateDefaultContext()
    p = posture(model, "balancing")
    apply_posture(model, ctx, p)
    com = plant.CalcCenterOfMassPositionInWorld(ctx, [model.instance])
    assert abs(com[0]) < 1e-6  # the axle is at x = 0
    assert abs(p.base_pitch) > 0.01, "relaxed arms move the COM: the set-point must lean"


@pytest.mark.parametrize("side", ["left", "right"])
@pytest.mark.parametrize("kind", ["hand", "elbow"])
def test_three_point_zmp_inside_support_triangle(plant_bundle, kind, side):
    """Sec. 3.2.3: the quasi-static ZMP (COM projection) lies in the contact triangle."""
    plant, scene_graph, model = plant_bundle
    p = posture(model, f"three_point_{kind}_{side}")
    plant, scene_graph, model, ctx = _check(plant_bundle, p)
    feet = []
    for e in geometry_extents(model, scene_graph, ctx):
        if e.name in p.contacts:
            feet.append(((e.lower + e.upper) / 2)[:2])
    hull = ConvexHull(np.array(feet))
    com = plant.CalcCenterOfMassPositionInWorld(ctx, [model.instance])[:2]
    margin = -np.max(hull.equations[:, :2] @ com + hull.equations[:, 2])
    assert margin > 0.02, f"COM {com} is {margin:.3f} m inside the triangle"


@settings(max_examples=12, deadline=None)
@given(fraction=st.floats(0.0, 1.0))
def test_four_point_elbow_over_the_body_height_range(fraction):
    bundle = make_plant_cached("ubot6")
    model = bundle[2]
    lo, hi = model.layout.body_height_range
    H = lo + fraction * (hi - lo)
    p = posture(model, "four_point_elbow", body_height=H)
    _check(bundle, p)
    lay = model.layout
    h = H - 0.12  # Eq. 3.1's safety distance
    theta1 = math.acos((h - lay.wheel_radius) / lay.b) + math.acos((h - lay.elbow_wheel_radius) / lay.a)
    assert p.joints["left_shoulder_roll"] == pytest.approx(theta1)
    # the shoulder is at height h (the base pitch comes from the same geometry)
    plant, ctx = bundle[0], bundle[0].CreateDefaultContext()
    apply_posture(model, ctx, p)
    shoulder = plant.CalcPointsPositions(ctx, model.body("left_shoulder_link").body_frame(), [0, 0, 0],
                                         plant.world_frame())
    assert shoulder[2, 0] == pytest.approx(h, abs=1e-9)


_CACHE = {}


def make_plant_cached(variant):
    if variant not in _CACHE:
        _CACHE[variant] = make_plant(variant)
    return _CACHE[variant]


def test_body_height_out_of_range_is_refused():
    model = make_plant_cached("ubot6")[2]
    with pytest.raises(ValueError, match=r"body_height = 0.6 m is outside"):
        posture(model, "four_point_elbow", body_height=0.6)
    with pytest.raises(ValueError, match="unknown posture"):
        posture(model, "handstand")
    with pytest.raises(ValueError, match="no solution"):
        eq_3_1(2.0, 0.3, 0.5, 0.115, 0.035)


def test_three_point_reach_is_refused_when_the_zmp_would_leave_the_triangle(plant_bundle):
    from ubot.plant.stability import ReachRefused, check_reach, support_margin

    plant, scene_graph, model = plant_bundle
    p = posture(model, "three_point_hand_left")
    ctx = plant.CreateDefaultContext()
    apply_posture(model, ctx, p)
    before = support_margin(model, scene_graph, ctx, p.contacts)
    assert before > 0.045
    small = check_reach(model, scene_graph, ctx, p.contacts, {"right_elbow": 1.2}, margin=0.04)
    assert small > 0.04 and support_margin(model, scene_graph, ctx, p.contacts) == pytest.approx(before)
    # the free (right) arm reaching out sideways and forward drags the COM towards the edge
    # between the right wheel and the left hand
    with pytest.raises(ReachRefused, match="ZMP would come within"):
        check_reach(model, scene_graph, ctx, p.contacts,
                    {"right_shoulder_pitch": 1.5, "right_shoulder_roll": 1.6, "right_elbow": 0.0}, margin=0.04)
    assert support_margin(model, scene_graph, ctx, p.contacts) == pytest.approx(before), "context restored"
