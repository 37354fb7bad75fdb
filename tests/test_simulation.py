"""Physics in the full Drake contact simulation (SAP, point contact, 1 ms)."""

import math

import numpy as np
import pytest
from pydrake.systems.analysis import Simulator

from ubot.diagrams.station import MakeUbotStation, RobotConfig, StationConfig, hold_inputs
from ubot.plant.postures import apply_posture, posture
from ubot.plant.sensors import quantise

G = 9.81


def _start(station, name, joints=None, posture_name=None):
    model = station.models[name]
    context = station.diagram.CreateDefaultContext()
    plant_context = station.plant.GetMyMutableContextFromRoot(context)
    if posture_name:
        apply_posture(model, plant_context, posture(model, posture_name))
    if joints:
        model.set_joint_positions(plant_context, joints)
    hold_inputs(station, context)
    return model, context, plant_context


def test_released_prone_stays_at_rest(variant):
    station = MakeUbotStation(StationConfig(robots=[RobotConfig(variant)], sensors=False))
    model, context, pc = _start(station, variant, posture_name="prone")
    X0 = station.plant.EvalBodyPoseInWorld(pc, model.base)
    Simulator(station.diagram, context).AdvanceTo(2.0)
    X1 = station.plant.EvalBodyPoseInWorld(pc, model.base)
    drift = np.linalg.norm(X1.translation() - X0.translation())
    assert drift < 0.005, f"{variant} prone drifted {drift * 1e3:.2f} mm in 2 s"
    angle = (X0.rotation().inverse() @ X1.rotation()).ToAngleAxis().angle()
    assert angle < math.radians(1.0)


def _arm_forward_station(variant):
    """Base welded upright at axle height; the left arm held horizontal forward."""
    station = MakeUbotStation(StationConfig(robots=[RobotConfig(variant, weld_base=[0, 0, 0.115, 0, 0, 0])]))
    joints = {"left_shoulder_roll": math.pi / 2, "right_shoulder_roll": 0.3}
    return station, joints


def test_ubot7_arm_under_gravity_deflects_its_seas_as_k_predicts():
    station, joints = _arm_forward_station("ubot7")
    model, context, pc = _start(station, "ubot7", joints=joints)
    Simulator(station.diagram, context).AdvanceTo(3.0)
    plant = station.plant
    assert np.linalg.norm(plant.GetVelocities(pc)) < 5e-3, "not at rest"
    tau_g = plant.CalcGravityGeneralizedForces(pc)
    for name in ("left_shoulder_roll", "left_elbow"):
        spring = model.spring_joint(name)
        k = model.spec.seas[name].stiffness
        predicted = tau_g[spring.velocity_start()] / k  # static balance: k * delta = tau_gravity
        measured = spring.get_angle(pc)
        assert abs(predicted) > math.radians(0.3), "the test must load the spring"
        assert measured == pytest.approx(predicted, rel=0.02), name
    # the shoulder carries the whole arm: about m g l for an arm of ~3 kg at ~0.3 m
    sea = station.diagram.GetOutputPort("ubot7.sea_torques").Eval(context)
    i = station.sensors["ubot7"].sea_names.index("left_shoulder_roll")
    spring = model.spring_joint("left_shoulder_roll")
    res = model.spec.seas["left_shoulder_roll"].torque_resolution
    true_tau = model.spec.seas["left_shoulder_roll"].stiffness * spring.get_angle(pc)
    assert abs(sea[i] - true_tau) <= res / 2 + 1e-12
    assert sea[i] / res == pytest.approx(round(sea[i] / res), abs=1e-9), "reading is whole counts"


def test_sea_deflection_stops_at_four_degrees():
    """A 30 N m load across the elbow spring would deflect the 172 N m/rad spring by
    10 degrees; the hard stop holds it at 4 (Sec. 3.1.2.2)."""
    station = MakeUbotStation(StationConfig(robots=[RobotConfig("ubot7", weld_base=[0, 0, 0.115, 0, 0, 0])],
                                            sensors=False))
    model, context, pc = _start(station, "ubot7", joints={"left_elbow": math.radians(100)})
    plant = station.plant
    spring = model.spring_joint("left_elbow")
    load = np.zeros(plant.num_velocities())
    load[spring.velocity_start()] = 30.0  # acts between the motor side and the forearm
    plant.get_applied_generalized_force_input_port().FixValue(pc, load)
    Simulator(station.diagram, context).AdvanceTo(1.0)
    deflection = math.degrees(spring.get_angle(pc))
    assert 30.0 / model.spec.seas["left_elbow"].stiffness > math.radians(9.0)
    assert 3.9 < deflection < 4.1, deflection


def test_wrist_wrench_reads_the_hand_weight(variant):
    station, joints = _arm_forward_station(variant)
    model, context, pc = _start(station, variant, joints=joints)
    Simulator(station.diagram, context).AdvanceTo(3.0)  # the SEA arm rings for ~2 s
    w = station.diagram.GetOutputPort(f"{variant}.wrist_wrenches").Eval(context)
    m_hand = model.body("left_hand").default_mass()
    # force on the hand from the forearm holds the hand's weight; the lever to its COM
    # (one hand radius along the arm) gives the torque
    assert np.linalg.norm(w[3:6]) == pytest.approx(m_hand * G, rel=0.01)
    assert np.linalg.norm(w[0:3]) == pytest.approx(m_hand * G * model.layout.hand_radius, rel=0.02)
    # expressed in the hand frame: turned to the world it points straight up (it holds the hand)
    R_WH = station.plant.EvalBodyPoseInWorld(pc, model.body("left_hand")).rotation().matrix()
    assert R_WH @ w[3:6] == pytest.approx([0.0, 0.0, m_hand * G], abs=0.02)


def test_sensor_ports(variant):
    station = MakeUbotStation(StationConfig(robots=[RobotConfig(variant)]))
    model, context, pc = _start(station, variant, posture_name="prone")
    q = station.diagram.GetOutputPort(f"{variant}.imu_orientation").Eval(context)
    # prone: the base is pitched 90 degrees forward about y
    assert np.allclose(np.abs(q), [math.sqrt(0.5), 0, math.sqrt(0.5), 0], atol=1e-9)
    enc = station.diagram.GetOutputPort(f"{variant}.joint_encoders").Eval(context)
    names = station.sensors[variant].joint_names
    assert len(enc) == 2 * len(names)
    model.set_joint_positions(pc, {"left_elbow": -0.2})
    enc = station.diagram.GetOutputPort(f"{variant}.joint_encoders").Eval(context)
    assert enc[names.index("left_elbow")] == pytest.approx(-0.2)
    assert station.diagram.GetOutputPort(f"{variant}.sea_torques").size() == (9 if variant == "ubot7" else 0)


def test_quantise_rounds_to_counts():
    assert quantise(0.0175, 0.011) == pytest.approx(0.022)
    assert quantise(-0.004, 0.011) == pytest.approx(0.0)
