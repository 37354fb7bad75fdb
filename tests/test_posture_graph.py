"""The postural transition graph (Sec. 3.2.5, Table 3.3)."""

import numpy as np
import pytest

from ubot.plant.posture_graph import (TABLE_3_3, TransitionRefused, check_transition, cheapest_sequence,
                                      footprint_corners, posture_graph)


def test_balancing_to_elbow_stance_and_back_match_table_6_1():
    g = posture_graph()
    path, t = cheapest_sequence(g, "balancing", "four_point_elbow")
    assert path == ["balancing", "four_point_hand", "prone", "four_point_elbow"]
    assert t == pytest.approx(5.26 + 9.59 + 4.20) and t == pytest.approx(19.0, abs=0.06)  # Table 6.1: 19.00 s
    back, t2 = cheapest_sequence(g, "four_point_elbow", "balancing")
    assert t2 == pytest.approx(2.25 + 10.04 + 6.03) and t2 == pytest.approx(18.3, abs=0.03)  # Table 6.1: 18.30 s
    _, e = cheapest_sequence(g, "balancing", "prone", by="energy")
    assert e == pytest.approx(188.43 + 631.57)
    assert all(g[a][b]["measured"] for a, b in TABLE_3_3)
    assert g.has_edge("four_point_hand", "three_point_hand_left") and not g["four_point_hand"]["three_point_hand_left"]["measured"]


def test_transition_refused_when_the_footprint_does_not_fit():
    g = posture_graph()
    wall_x = 1.0  # free space ends at x = 1 m

    def free(corners):
        return bool(np.all(corners[:, 0] < wall_x))

    check_transition(g, "prone", "four_point_elbow", (0.0, 0.0, np.pi), free)  # facing away: fits
    with pytest.raises(TransitionRefused, match=r"four_point_hand -> prone refused at \(0.00, 0.00\).*does not fit"):
        check_transition(g, "four_point_hand", "prone", (0.0, 0.0, 0.0), free)
    with pytest.raises(TransitionRefused, match="no transition balancing -> prone"):
        check_transition(g, "balancing", "prone", (0.0, 0.0, 0.0), free)
    c = footprint_corners("prone", 0, 0, 0)
    assert c[:, 0].max() == pytest.approx(0.575 + 1.45 / 2)


@pytest.mark.parametrize("variant", ["ubot6", "ubot7"])
def test_footprints_cover_the_plants_geometry(variant):
    """FOOTPRINTS are the plant's: in every posture the box, placed at the wheel axle, covers
    the robot's collision geometry (its world AABB on the ground); for uBot-7, the larger
    robot, it is that AABB rounded outward, so some side is within 5 cm of it."""
    from ubot.plant.build import make_plant
    from ubot.plant.measure import world_aabb
    from ubot.plant.postures import apply_posture, posture
    from ubot.plant.posture_graph import FOOTPRINTS

    plant, sg, model = make_plant(variant)
    for name, (length, width, offset) in FOOTPRINTS.items():
        ctx = plant.CreateDefaultContext()
        apply_posture(model, ctx, posture(model, name))
        lo, hi = world_aabb(model, sg, ctx, role="collision")
        axle = 0.5 * sum(plant.EvalBodyPoseInWorld(ctx, plant.GetBodyByName(f"{s}_wheel_link", model.instance))
                         .translation()[:2] for s in ("left", "right"))
        corners = footprint_corners(name, *axle, 0.0)
        assert corners[:, 0].min() <= lo[0] + 1e-9 and hi[0] <= corners[:, 0].max() + 1e-9, (name, "length")
        assert corners[:, 1].min() <= lo[1] + 1e-9 and hi[1] <= corners[:, 1].max() + 1e-9, (name, "width")
        if variant == "ubot7":  # the larger robot sets the box: within the 5 cm rounding of it
            assert min(lo[0] - corners[:, 0].min(), corners[:, 0].max() - hi[0]) < 0.05 + 1e-9, (name, "too long")
            assert min(lo[1] - corners[:, 1].min(), corners[:, 1].max() - hi[1]) < 0.05 + 1e-9, (name, "too wide")
