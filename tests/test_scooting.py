"""Prone-scooting kinematics and Jacobian steering (Sec. 3.3.2)."""

import math

import numpy as np
import pytest

from ubot.plant.postures import apply_posture, posture
from ubot.systems.scooting import (MAX_SCOOT_SPEED, balancing_power, min_turn_radius, scoot_geometry,
                                   scooting_power, steer, steering_errors, wheel_speeds)


def _ctx(ubot6, H):
    plant, _, model = ubot6
    ctx = plant.CreateDefaultContext()
    apply_posture(model, ctx, posture(model, "four_point_elbow", body_height=H))
    return model, ctx


def test_straight_geometry_has_no_steering_error(ubot6):
    model, ctx = _ctx(ubot6, 0.40)
    geo = scoot_geometry(model, ctx)
    assert geo.wheelbase > 0.3 and abs(geo.virtual_wheel[1]) < 1e-9
    assert all(abs(e) < 1e-9 for e in steering_errors(geo, 0.0).values())
    errs = steering_errors(geo, math.radians(15))
    assert all(e > 0.05 for e in errs.values()), "a commanded turn starts with an error on both wheels"


def test_jacobian_steering_converges_and_meets_the_centre_of_rotation(ubot6):
    model, ctx = _ctx(ubot6, 0.40)
    phi = math.radians(20)
    q, errs = steer(model, ctx, phi)
    assert max(abs(e) for e in errs.values()) < 1e-3
    geo = scoot_geometry(model, ctx)
    R = np.array([geo.axle_x, geo.wheelbase / math.tan(phi)])
    for p, a in geo.wheels.values():  # each projected axle passes through R (Ackermann, no slip)
        d = (R - p) / np.linalg.norm(R - p)
        assert abs(d[0] * a[1] - d[1] * a[0]) < 1e-3
    assert q["left_shoulder_yaw"] * q["right_shoulder_yaw"] < 0, "the arms steer in opposite senses"


def test_min_turn_radius_shrinks_with_body_height(ubot6):
    """Fig. 3.18's trend (thesis: 1.2 m lowest, 0.68 m highest)."""
    model = ubot6[2]
    r = [min_turn_radius(model, H) for H in (0.28, 0.36, 0.46)]
    assert all(np.isfinite(r)) and r[0] > r[1] > r[2] > 0.3


def test_no_slip_wheel_speeds_and_power_models():
    wl, wr = wheel_speeds(0.625, 1.5, 0.155, 0.115)
    assert wr / wl == pytest.approx((1.5 + 0.155) / (1.5 - 0.155))
    assert (wl + wr) / 2 * 0.115 == pytest.approx(0.625)
    with pytest.raises(ValueError, match="exceeds 1.8"):
        wheel_speeds(MAX_SCOOT_SPEED + 0.1, 2.0, 0.155, 0.115)



def test_power_models_follow_fig_3_20():
    """The power models are fits to Sec. 3.3.4's figures, not measurements; what they must do:
    pass through the anchors the text gives (2.6 W standing; arms 80 W almost prone, 16 W
    tallest; wheels 0-24 W), rise with speed and stop rising at the speed limits, fall
    with body height, and, as Fig. 3.20 shows, cost more scooting than balancing at any
    shared speed (the arms' 16-80 W on top of similar wheel power)."""
    speeds = np.linspace(0.0, 1.2, 13)
    bal = np.array([balancing_power(v) for v in speeds])
    assert bal[0] == pytest.approx(2.6) and np.all(np.diff(bal) > 0)
    assert balancing_power(-0.6) == balancing_power(0.6) and balancing_power(2.0) == balancing_power(1.2)
    heights = np.linspace(0.24, 0.46, 12)
    arms = np.array([scooting_power(0.0, H) for H in heights])
    assert arms[0] == pytest.approx(80.0) and arms[-1] == pytest.approx(16.0) and np.all(np.diff(arms) < 0)
    assert scooting_power(0.0, 0.1) == arms[0] and scooting_power(0.0, 0.6) == arms[-1], "clamped to 0.24-0.46 m"
    wheels = [scooting_power(v, 0.30) - scooting_power(0.0, 0.30) for v in (0.0, 0.9, MAX_SCOOT_SPEED, 3.0)]
    assert wheels == pytest.approx([0.0, 12.0, 24.0, 24.0])
    for H in heights:
        assert all(scooting_power(v, H) > balancing_power(v) for v in speeds), f"H = {H:.2f} m"


# ------------------------------------------------------------------ full contact simulation
def test_scooting_straight_holds_its_heading():
    from ubot.diagrams.scooting import simulate_scoot

    r = simulate_scoot("ubot6", body_height=0.30, speed=0.625, radius=math.inf, duration=4.0)
    assert r.distance > 2.0, f"drove {r.distance:.2f} m"
    assert abs(r.heading_change_deg) < 3.0
    # the leading elbow wheels stay on their tracks: the arms do not swing in
    assert r.arm_drift_deg < 3.0, f"shoulder pitch moved {r.arm_drift_deg:.1f} deg"


def test_open_loop_arm_references_let_the_leading_elbow_wheels_swing_in():
    """The reason for the caster trim: without it the arms fold to the joint limit."""
    from ubot.diagrams.scooting import simulate_scoot

    r = simulate_scoot("ubot6", body_height=0.30, speed=0.625, radius=math.inf, duration=3.0, stabilise=False)
    assert r.arm_drift_deg > 15.0


@pytest.mark.parametrize("height,radius", [(0.42, 1.5), (0.46, None)])
def test_scooting_turns_at_the_commanded_radius(ubot6, height, radius):
    from ubot.diagrams.scooting import simulate_scoot

    model = ubot6[2]
    radius = radius or min_turn_radius(model, height)  # the tightest turn at the tallest height
    r = simulate_scoot("ubot6", body_height=height, speed=0.5, radius=radius, duration=8.0)
    assert r.heading_change_deg > 30, "turned left"
    assert r.fitted_radius() == pytest.approx(radius, rel=0.10)
    assert r.elbow_slip < 0.1, f"elbow wheels slip sideways at {r.elbow_slip:.3f} m/s"
    assert r.arm_drift_deg < 10.0


def test_the_kinematic_turn_radius_is_not_always_drivable(ubot6):
    """Fig. 3.18 in physics: at H = 0.30 m the tightest turn the joint limits allow puts the
    outer forearm on the floor and the robot stalls; at H = 0.46 m it holds."""
    from ubot.diagrams.turn_radius import try_turn

    model = ubot6[2]
    low = try_turn("ubot6", 0.30, min_turn_radius(model, 0.30), speed=0.5, duration=3.0)
    assert not low.holds
    assert any("forearm" in k for k in low.floor_contacts), low.reason
    high = try_turn("ubot6", 0.46, min_turn_radius(model, 0.46), speed=0.5, duration=3.0)
    assert high.holds, high.reason
    assert not high.floor_contacts


def test_turn_radius_sweep_rejects_heights_outside_the_stance():
    import argparse

    from ubot.sweep import turn_radius

    with pytest.raises(ValueError, match="--heights"):
        turn_radius.configs(argparse.Namespace(heights=[0.6], r_max=4.0, tol=0.05))
