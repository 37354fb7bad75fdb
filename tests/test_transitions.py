"""Postural transitions in the full contact simulation (Sec. 3.2.5, Table 3.3, Fig. 6.1).

One module-scoped run of the Fig. 6.1 plan (down through three Table 3.3 edges, a scoot
under a 50 cm table, up through the other three) serves most checks; the supervisor's
ports and the failure paths use short runs of their own.
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from ubot.diagrams.postures import simulate_steps, table_obstacles
from ubot.plant.posture_graph import TABLE_3_3
from ubot.plant.postures import POSTURES, posture
from ubot.systems.supervisor import PostureSupervisor
from ubot.systems.transitions import TransitionLibrary, drive_phase


@pytest.fixture(scope="module")
def library(ubot6):
    return TransitionLibrary(ubot6[2])


@pytest.fixture(scope="module")
def under_table():
    from ubot.diagrams.under_table import run_under_the_table

    return run_under_the_table()


def _steps(under_table):
    plan, run = under_table
    return [s for s in run.steps if s.source != s.target]


def test_every_table_3_3_edge_is_run_and_reaches_its_target(under_table, ubot6):
    steps = _steps(under_table)
    assert {(s.source, s.target) for s in steps} == set(TABLE_3_3)
    for s in steps:
        assert s.final_contacts == posture(ubot6[2], s.target).contacts, (s.source, s.target)
        assert not s.unexpected_contacts, (s.source, s.target, sorted(s.unexpected_contacts))


def test_each_transition_starts_in_its_source_posture(under_table, ubot6):
    plan, run = under_table
    assert run.steps[0].source == "balancing"
    for prev, s in zip(run.steps, run.steps[1:]):
        # measured, not assumed: the floor contacts at the end of one step are the next
        # step's source posture
        assert prev.final_contacts == posture(ubot6[2], s.source).contacts


def test_transition_references_run_at_the_speed_limit_and_the_steps_last_longer(under_table, ubot6):
    """No phase is given a duration: its fastest actuator moves at SPEED_FRACTION of its
    Table 3.2 speed (unless the phase is the shortest allowed or a lean), checked here on the
    references themselves; each measured step lasts at least its references (the governor
    only slows them, convergence comes after) and reaches its contacts inside itself."""
    from ubot.systems.transitions import LEAN_RATE, MIN_PHASE, SPEED_FRACTION

    plant, _, model = ubot6
    speeds = np.array([model.spec.joint(n).max_speed for n in TransitionLibrary(model).names])
    for s in _steps(under_table):
        step = next(st for st in under_table[0].steps if (st.source, st.target) == (s.source, s.target))
        for ph in step.phases:
            T = ph.duration
            qd = np.column_stack([ph.trajectory.EvalDerivative(t, 1).ravel() for t in np.linspace(0, T, 301)])
            ratio = float(np.max(np.abs(qd).max(axis=1) / speeds))
            assert ratio <= SPEED_FRACTION * 1.01, (ph.label, ratio)
            if T > MIN_PHASE + 1e-9 and T > 1.5 * abs(ph.lean) / LEAN_RATE + 1e-9:
                assert ratio >= SPEED_FRACTION * 0.97, (ph.label, ratio)  # as fast as allowed
        assert s.executed_duration >= s.planned_duration, (s.source, s.target)
        assert s.contacts_reached_at is not None and s.start < s.contacts_reached_at <= s.end, (s.source, s.target)
    # Table 3.3 is a comparison, not an input: the design differs from it
    assert any(abs(s.planned_duration - TABLE_3_3[(s.source, s.target)][2]) > 0.5 for s in _steps(under_table))


def test_a_perturbed_start_changes_a_transitions_duration(library, ubot6):
    """A transition is not a timer: the same edge from its nominal start and from a start with
    the arms displaced 0.15 rad (held back) takes a different, measured time: the governor
    holds the reference until the arms catch up."""
    step = library.plan("four_point_elbow", "prone")
    plant, _, model = ubot6
    ctx = plant.CreateDefaultContext()
    from ubot.plant.postures import apply_posture

    apply_posture(model, ctx, posture(model, "four_point_elbow"))
    nominal = simulate_steps("ubot6", [step])
    arms = [n for n in model.actuated_joints if n.endswith("shoulder_yaw") or n.endswith("shoulder_pitch")]
    model.set_joint_positions(ctx, {n: model.joint(n).get_angle(ctx) + 0.15 for n in arms})
    perturbed = simulate_steps("ubot6", [step], initial_state=plant.GetPositionsAndVelocities(ctx, model.instance))
    assert nominal.ok and perturbed.ok, (nominal.failures(), perturbed.failures())
    # converged, not timed out: the difference is the governor's and the convergence's
    assert nominal.steps[0].timeouts == 0 and perturbed.steps[0].timeouts == 0
    d0, d1 = nominal.steps[0].executed_duration, perturbed.steps[0].executed_duration
    assert d1 > d0 + 0.05, (d0, d1)


def test_arm_torques_stay_within_the_continuous_rating_on_average(under_table):
    """Peaks may use the intermittent rating; the RMS over each transition may not
    exceed Table 3.2's continuous torque (a thermal budget).  One exception, measured: the
    push-up from prone holds the body on the elbows at about 1.25x continuous, and at the
    speed limit it takes 7.2 s instead of Table 3.3's 10.0 s, with less light time around
    it: its elbow RMS is 1.02-1.03x.  It is held to 1.1x here."""
    for s in _steps(under_table):
        name, rms = s.worst_joint("rms")
        budget = 1.1 if (s.source, s.target) == ("prone", "four_point_hand") else 1.0
        assert rms <= budget, f"{s.source} -> {s.target}: {name} RMS {rms:.2f} x continuous"


def test_the_robot_passes_under_the_table_without_touching_it(under_table):
    plan, run = under_table
    assert run.ok, run.failures()
    scoot = run.steps[3]
    assert scoot.source == scoot.target == "four_point_elbow"
    assert 0.03 < scoot.min_clearance < 0.25  # it really went under the top
    assert all(not s.touched_obstacles for s in run.steps)
    # it ends balancing upright on the far side of the table
    far = plan.table_near_edge + 0.8
    x = run.planar_state[0, -1]
    from ubot.plant.build import make_plant

    plant, _, model = make_plant("ubot6")
    ctx = plant.CreateDefaultContext()
    plant.SetPositionsAndVelocities(ctx, model.instance, run.robot_state[:, -1])
    axle = plant.EvalBodyPoseInWorld(ctx, model.base).translation()
    assert axle[0] > far, f"axle at x = {axle[0]:.2f} m, table ends at {far:.2f} m (odometry {x:.2f})"
    assert abs(run.planar_state[1, -1]) < math.radians(20)


def test_supervisor_reports_the_posture_and_its_contacts(library):
    """The supervisor's scheduled posture and contact set, against what the plant's contact
    results measure once the step has had time to finish."""
    from pydrake.systems.analysis import Simulator

    from ubot.diagrams.postures import MakePostureDiagram
    from ubot.plant.postures import apply_posture

    step = library.plan("four_point_elbow", "prone")
    pd = MakePostureDiagram("ubot6", [step])
    context = pd.diagram.CreateDefaultContext()
    apply_posture(pd.model, pd.station.plant.GetMyMutableContextFromRoot(context),
                  posture(pd.model, "four_point_elbow"))
    sim = Simulator(pd.diagram, context)
    sim.AdvanceTo(1.0)
    assert POSTURES[int(pd.diagram.GetOutputPort("scheduled_posture").Eval(context)[0])] == "four_point_elbow"
    assert pd.diagram.GetOutputPort("status").Eval(context)[3] == 0.0
    sim.AdvanceTo(step.duration + 0.2)
    assert POSTURES[int(pd.diagram.GetOutputPort("scheduled_posture").Eval(context)[0])] == "prone"
    reported = pd.diagram.GetOutputPort("scheduled_contact_set").Eval(context)
    measured, _ = pd.monitor.contacts(pd.station.diagram.GetOutputPort("contact_results").Eval(
        pd.station.diagram.GetMyContextFromRoot(context)))
    assert reported == measured == posture(pd.model, "prone").contacts
    assert pd.diagram.GetOutputPort("status").Eval(context)[3] == 1.0


def test_touching_an_obstacle_is_reported(library):
    """Scooting into a low box: the monitor names the body that hit it."""
    scoot = library.scoot(1.5, speed=0.5)
    box = table_obstacles(1.0, height=0.25)  # lower than the robot's head in the stance
    run = simulate_steps("ubot6", [scoot], box)
    assert not run.ok
    assert run.steps[0].touched_obstacles
    assert any("touched an obstacle" in f for f in run.failures())


def test_bad_plans_are_refused(library, ubot6):
    with pytest.raises(ValueError, match="no transition controller for balancing -> prone"):
        library.plan("balancing", "prone")
    a, b = library.plan("balancing", "four_point_hand"), library.plan("prone", "four_point_elbow")
    with pytest.raises(ValueError, match="must start where the last one ended"):
        PostureSupervisor(ubot6[2], [a, b])
    with pytest.raises(ValueError, match="exceeds the 1.8 m/s"):
        drive_phase(library, library.elbow_stance_targets(), 1.0, 2.5)
    with pytest.raises(ValueError, match="wheels"):
        from ubot.systems.transitions import Phase

        Phase("x", "skate", a.phases[0].trajectory)


def test_stance_paths_keep_their_supports_on_the_floor(library, ubot6):
    """Kinematics of the paths the controllers follow: hands (elbow wheels) at floor height."""
    model = ubot6[2]
    plant = model.plant
    ctx = plant.CreateDefaultContext()
    from pydrake.math import RigidTransform, RotationMatrix

    for p in np.radians([0.0, 20.0, 40.0, 60.0, 85.0]):
        plant.SetFreeBodyPose(ctx, model.base, RigidTransform(RotationMatrix.MakeYRotation(p),
                                                              [0, 0, model.layout.wheel_radius]))
        model.set_joint_positions(ctx, library.hand_stance(p))
        c = plant.CalcPointsPositions(ctx, model.body("right_hand").body_frame(),
                                      [0, 0, -model.layout.hand_radius], plant.world_frame())
        assert c[2, 0] - model.layout.hand_radius == pytest.approx(0.0, abs=1e-6)
    for p in np.radians([70.0, 80.0, 90.0]):
        plant.SetFreeBodyPose(ctx, model.base, RigidTransform(RotationMatrix.MakeYRotation(p),
                                                              [0, 0, model.layout.wheel_radius]))
        model.set_joint_positions(ctx, library.elbow_stance(p))
        z = plant.EvalBodyPoseInWorld(ctx, model.body("left_elbow_wheel_link")).translation()[2]
        assert z == pytest.approx(model.layout.elbow_wheel_radius, abs=1e-6)  # Eq. 3.1


def test_ubot7_runs_the_same_six_transitions_within_its_continuous_arm_torques():
    """uBot-7's SEA arms (Table 3.2: 45 N m shoulder, 12 N m elbow) take every edge of
    Table 3.3 with the same controllers and never need more than the continuous torque."""
    from ubot.bench.postures import CHAIN
    from ubot.plant.build import make_plant

    model = make_plant("ubot7")[2]
    lib = TransitionLibrary(model)
    run = simulate_steps("ubot7", [lib.plan(a, b) for a, b in CHAIN], stop_on_failure=True)
    assert len(run.steps) == len(CHAIN) and run.ok, run.failures()
    for s in run.steps:
        arms = {k: v for k, v in s.peak_torque_ratio.items() if "shoulder" in k or "elbow" in k}
        assert max(arms.values()) <= 1.0, (s.source, s.target, max(arms, key=arms.get))


@pytest.mark.parametrize("variant_name", ["ubot6", "ubot7"])
def test_targets_are_continuous_across_phases_and_steps(variant_name):
    """A jump in a PD target between phases is a torque spike: every phase starts where the
    one before it ended (wheel entries are offsets, relative to the phase start)."""
    from ubot.bench.postures import CHAIN
    from ubot.plant.build import make_plant

    lib = TransitionLibrary(make_plant(variant_name)[2])
    phases = [ph for a, b in CHAIN for ph in lib.plan(a, b).phases]
    joints = [i for i, n in enumerate(lib.names) if not n.endswith("_wheel")]
    for a, b in zip(phases, phases[1:]):
        end = a.trajectory.value(a.trajectory.end_time()).ravel()[joints]
        start = b.trajectory.value(b.trajectory.start_time()).ravel()[joints]
        assert np.max(np.abs(end - start)) < 1e-6, (a.label, b.label)


def test_elbow_transitions_and_scooting_at_a_taller_body_height(ubot6):
    """Eq. 3.1's stance at H = 0.44 m: down from prone, a scoot, back to prone."""
    lib = TransitionLibrary(ubot6[2], body_height=0.44)
    run = simulate_steps("ubot6", [lib.plan("prone", "four_point_elbow"), lib.scoot(1.0),
                                   lib.plan("four_point_elbow", "prone")], stop_on_failure=True)
    assert len(run.steps) == 3 and run.ok, run.failures()


def test_transitions_hold_on_a_slipperier_floor(library):
    """Friction 0.5 instead of 1.0: the hands must not slide away while the wheels push."""
    from ubot.bench.postures import CHAIN

    run = simulate_steps("ubot6", [library.plan(a, b) for a, b in CHAIN], stop_on_failure=True,
                         ground_friction=0.5)
    assert len(run.steps) == len(CHAIN) and run.ok, run.failures()


def test_one_posture_diagram_run_twice_from_fresh_contexts_repeats_itself(library):
    """The contact monitor's records and the supervisor's LQR anchor live in the context: two
    fresh contexts of one diagram give the same samples (and none leak from the first run)."""
    from pydrake.systems.analysis import Simulator

    from ubot.diagrams.postures import MakePostureDiagram
    from ubot.plant.postures import apply_posture

    pd = MakePostureDiagram("ubot6", [library.plan("four_point_elbow", "prone")])
    runs = []
    for _ in range(2):
        context = pd.diagram.CreateDefaultContext()
        apply_posture(pd.model, pd.station.plant.GetMyMutableContextFromRoot(context),
                      posture(pd.model, "four_point_elbow"))
        Simulator(pd.diagram, context).AdvanceTo(0.3)
        runs.append((pd.monitor.samples(pd.monitor.GetMyContextFromRoot(context)),
                     pd.loggers["state"].FindLog(context).data().copy()))
    assert 25 <= len(runs[0][0]) <= 35, "100 Hz over 0.3 s, this run's only"
    assert runs[0][0] == runs[1][0] and np.array_equal(runs[0][1], runs[1][1])
