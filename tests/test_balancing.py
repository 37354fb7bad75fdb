"""Balancing in the full 3D contact simulation, both robots, LQR and MPC (Sec. 3.2.4, 3.3.1, 3.4)."""

import functools
import math

import numpy as np
import pytest

from ubot.diagrams.balancing import BalanceScenario, simulate_balance
from ubot.diagrams.push_recovery import survives_push
from ubot.plant.build import make_plant
from ubot.plant.postures import apply_posture, posture
from ubot.systems.balancer import EXPERIMENT_SPEED, EXPERIMENT_TURN_RATE, design_lqr
from ubot.systems.planar_model import linearize_planar, make_planar_system, planar_params
from ubot.systems.estimation import planar_state_from_sensors

CONTROLLERS = ["lqr", "mpc"]
VARIANTS = ["ubot6", "ubot7"]
ARMS_UP = [(0.5, 0.35), (1.5, math.pi / 2)]  # both arms from relaxed-down to forward-horizontal in 1 s


@functools.lru_cache(maxsize=None)
def run(variant, controller, kind, compensator=True):
    if kind == "tilt":
        s = BalanceScenario(variant, controller, duration=3.0, initial_tilt_deg=5.0)
    elif kind == "drive":  # 0.5 m/s from t = 0.5 s; the mean is taken over 5 s from t = 1.5 s
        s = BalanceScenario(variant, controller, duration=6.5, commands=[(0.0, 0.0, 0.0), (0.5, EXPERIMENT_SPEED, 0.0)])
    elif kind == "turn":
        s = BalanceScenario(variant, controller, duration=5.0,
                            commands=[(0.0, 0.0, 0.0), (0.5, 0.0, EXPERIMENT_TURN_RATE)])
    else:
        s = BalanceScenario(variant, controller, duration=4.0, arm_motion=ARMS_UP, compensator=compensator)
    return simulate_balance(s)


# ---------------------------------------------------------------- planar model

@pytest.fixture(scope="module", params=VARIANTS)
def params(request):
    plant, _, model = make_plant(request.param)
    ctx = plant.CreateDefaultContext()
    apply_posture(model, ctx, posture(model, "balancing"))
    return planar_params(model, ctx), model, plant, ctx


def test_planar_model_mass_and_com_come_from_the_plant(params):
    p, model, plant, ctx = params
    total = plant.CalcTotalMass(ctx, [model.instance])
    assert p.M + 2 * p.m_w == pytest.approx(total)
    com_W = plant.CalcCenterOfMassPositionInWorld(ctx, [model.instance])
    # the balancing posture's pitch puts the whole-robot COM over the axle: so does theta_eq
    assert p.theta_eq == pytest.approx(posture(model, "balancing").base_pitch, abs=1e-6)
    assert abs(com_W[0]) < 1e-6


def test_linearisation_matches_finite_differences_and_is_unstable(params):
    p = params[0]
    A, B = linearize_planar(p)
    system = make_planar_system(p)
    ctx = system.CreateDefaultContext()
    x0 = np.array([0, p.theta_eq, 0, 0, 0, 0.0])
    h = 1e-6
    for j in range(6):
        dx = np.zeros(6)
        dx[j] = h
        cols = []
        for sgn in (1, -1):
            ctx.SetContinuousState(x0 + sgn * dx)
            system.get_input_port(0).FixValue(ctx, [0.0, 0.0])
            cols.append(system.EvalTimeDerivatives(ctx).CopyToVector())
        assert np.allclose((cols[0] - cols[1]) / (2 * h), A[:, j], atol=1e-5)
    eig = np.linalg.eigvals(A)
    assert eig.real.max() > 3.0, "an inverted pendulum has a fast unstable pole"
    # pure forward torque does not yaw; a differential one does not pitch
    assert B[5, 0] == pytest.approx(-B[5, 1]) and B[4, 0] == pytest.approx(B[4, 1])
    K = design_lqr(p)
    assert np.linalg.eigvals(A - B @ K).real.max() < 0


def test_gains_change_with_the_arm_posture(params):
    p, model, plant, _ = params
    ctx = plant.CreateDefaultContext()
    apply_posture(model, ctx, posture(model, "balancing"))
    model.set_joint_positions(ctx, {"left_shoulder_roll": math.pi / 2, "right_shoulder_roll": math.pi / 2})
    forward = planar_params(model, ctx)
    assert forward.cx > p.cx + 0.015, "arms forward move the COM forward"
    assert forward.I > p.I, "and raise the pitch inertia"
    assert forward.theta_eq < p.theta_eq, "so the set-point leans further back"
    assert not np.allclose(design_lqr(forward), design_lqr(p), rtol=1e-3)


def test_estimator_recovers_pitch_travel_and_heading():
    # base pitched by 0.1 rad with wheel encoders reading relative angles
    from pydrake.math import RotationMatrix
    R = RotationMatrix.MakeZRotation(0.3) @ RotationMatrix.MakeYRotation(0.1)
    q = R.ToQuaternion().wxyz()
    s = planar_state_from_sensors(q, [0, 0.5, 0], [1.0 - 0.1, 2.0 - 0.1, 0.0, 0.0], r=0.1, w=0.2)
    assert s[1] == pytest.approx(0.1)
    assert s[0] == pytest.approx(0.1 * 1.5)  # rolling angles 1 and 2 rad
    assert s[2] == pytest.approx(0.1 * (2.0 - 1.0) / 0.4)
    assert s[4] == pytest.approx(0.5, abs=1e-9)


# ---------------------------------------------------------------- full 3D simulation

@pytest.mark.parametrize("controller", CONTROLLERS)
@pytest.mark.parametrize("variant", VARIANTS)
def test_recovers_from_a_five_degree_tilt(variant, controller):
    r = run(variant, controller, "tilt")
    assert not r.fell
    assert r.settle_time(0.5) < 2.0, f"|pitch error| under 0.5 deg only after {r.settle_time(0.5):.2f} s"
    assert r.drift < 0.15, f"travelled {r.drift:.3f} m"


@pytest.mark.parametrize("controller", CONTROLLERS)
@pytest.mark.parametrize("variant", VARIANTS)
def test_tracks_half_a_metre_per_second(variant, controller):
    r = run(variant, controller, "drive")
    speed = r.mean_speed(1.5, 6.5)
    assert abs(speed - EXPERIMENT_SPEED) / EXPERIMENT_SPEED < 0.05, f"mean speed {speed:.3f} m/s"


@pytest.mark.parametrize("controller", CONTROLLERS)
@pytest.mark.parametrize("variant", VARIANTS)
def test_turns_in_place(variant, controller):
    r = run(variant, controller, "turn")
    rate = r.mean_yaw_rate(1.5, 5.0)
    assert abs(rate - EXPERIMENT_TURN_RATE) / EXPERIMENT_TURN_RATE < 0.10, f"yaw rate {rate:.3f} rad/s"
    assert r.drift < 0.1, f"drifted {r.drift:.3f} m while turning"


@pytest.mark.parametrize("controller", CONTROLLERS)
@pytest.mark.parametrize("variant", VARIANTS)
def test_arm_swing_with_and_without_compensator(variant, controller):
    with_comp = run(variant, controller, "arms", True)
    without = run(variant, controller, "arms", False)
    assert not with_comp.fell
    assert with_comp.drift < 0.15, f"drift {with_comp.drift:.3f} m with the compensator"
    assert without.drift > 1.5 * with_comp.drift, "the compensator must matter"


@pytest.mark.parametrize("variant", VARIANTS)
def test_torques_never_exceed_table_3_2(variant):
    """What the plant applies at the wheels (its net actuation) stays within Table 3.2's
    continuous torque and equals the controller's output, which is the control law's command
    clipped there; on uBot-6 the LQR's command goes beyond the limit in the 5 degree tilt
    (on uBot-7, 4.2 N m, it peaks near 3.2 N m), so the saturation is exercised, while the
    MPC's QP keeps its raw command inside the bound."""
    limit = {"ubot6": 2.4, "ubot7": 4.2}[variant]
    for controller in CONTROLLERS:
        r = run(variant, controller, "tilt")
        assert np.max(np.abs(r.wheel_actuation)) <= limit + 1e-9, f"{controller}: the plant applied more"
        assert np.allclose(r.wheel_actuation, r.wheel_torque, atol=1e-9), f"{controller}: actuation != command"
        assert np.allclose(r.wheel_torque, np.clip(r.unclipped_torque, -limit, limit), atol=1e-12)
        if controller == "lqr":
            if variant == "ubot6":
                assert r.largest_unclipped_torque > limit, "the tilt never asked for more than the limit"
                assert np.any(np.abs(r.unclipped_torque) > limit), "no logged sample was saturated"
        else:
            assert r.largest_unclipped_torque <= limit + 1e-9


def test_mpc_survives_a_push_that_topples_the_lqr():
    """uBot-6, 200 N for 0.1 s at the COM height: beyond the clipped LQR, within the MPC.
    The MPC's raw solution never leaves its torque bounds."""
    lqr = survives_push(BalanceScenario("ubot6", "lqr"), 200.0)
    mpc = survives_push(BalanceScenario("ubot6", "mpc"), 200.0)
    assert not lqr.survived and mpc.survived, (lqr, mpc)
    assert mpc.max_raw_torque <= 2.4 + 1e-9


def test_a_fall_ends_the_run_at_the_step_it_happens():
    """Falls are checked after every step (issue 19), not every 0.25 s: the run stops as the
    pitch error crosses FALL_PITCH, before the robot has gone much further."""
    import numpy as np

    from ubot.diagrams.balancing import FALL_PITCH, BalanceScenario, simulate_balance

    r = simulate_balance(BalanceScenario(duration=3.0, pushes=[(1.0, 400.0, 0.1)]))
    assert r.fell
    assert r.t[-1] < 2.9
    err = np.abs(r.pitch_error)
    assert err.max() < FALL_PITCH + 0.05, err.max()  # polling every 0.25 s let it reach ~1.5 rad
    assert err[-1] > FALL_PITCH - 0.1


def test_one_diagram_run_twice_from_fresh_contexts_repeats_itself():
    """All the controllers' state is in the context (the MPC's design anchor and warm start,
    the reference, the saturation record): one diagram, two fresh contexts, the same run."""
    import math as _math

    from pydrake.math import RigidTransform, RotationMatrix
    from pydrake.systems.analysis import Simulator

    from ubot.diagrams.balancing import MakeBalancingDiagram

    scenario = BalanceScenario("ubot6", "mpc", duration=0.4, initial_tilt_deg=4.0, arm_motion=ARMS_UP)
    bd = MakeBalancingDiagram(scenario)
    runs = []
    for _ in range(2):
        context = bd.diagram.CreateDefaultContext()
        pc = bd.station.plant.GetMyMutableContextFromRoot(context)
        p = posture(bd.model, "balancing")
        apply_posture(bd.model, pc, p)
        bd.station.plant.SetFreeBodyPose(pc, bd.model.base, RigidTransform(
            RotationMatrix.MakeYRotation(p.base_pitch + _math.radians(4.0)), [0, 0, p.base_height]))
        Simulator(bd.diagram, context).AdvanceTo(scenario.duration)
        runs.append((bd.loggers["state"].FindLog(context).data().copy(),
                     bd.loggers["unclipped_torque"].FindLog(context).data().copy()))
    assert runs[0][0].shape[1] > 50
    assert np.array_equal(runs[0][0], runs[1][0]) and np.array_equal(runs[0][1], runs[1][1])
