"""The generated MultibodyPlant against Tables 3.1 and 3.2 (computed from the model)."""

import math

import numpy as np
import pytest
from pydrake.math import RigidTransform
from pydrake.multibody.parsing import Parser
from pydrake.multibody.plant import MultibodyPlant

from ubot.plant.build import revolute_springs
from ubot.plant.generate import describe
from ubot.plant.measure import geometry_extents, world_aabb
from ubot.plant.specs import TABLE_3_1, TABLE_3_2

DOF = {"ubot6": 13, "ubot7": 14}  # Sec. 3.1.1 and 3.1.2
ACTUATORS = {"ubot6": 12, "ubot7": 14}  # uBot-6: one motor drives the two head joints


def _robot_dofs(plant, model):
    names = []
    for j in plant.GetJointIndices(model.instance):
        joint = plant.get_joint(j)
        if joint.num_velocities() == 0 or joint.num_velocities() == 6:
            continue  # welds and the floating base
        if joint.name().endswith("_spring") or joint.name().endswith("elbow_wheel"):
            continue  # SEA springs and the unactuated elbow wheels are not robot DOF
        names.append(joint.name())
    return names


def test_dof_and_actuator_counts(plant_bundle, variant):
    plant, _, model = plant_bundle
    assert len(_robot_dofs(plant, model)) == DOF[variant]
    assert plant.num_actuators(model.instance) == ACTUATORS[variant]
    assert plant.GetBodyByName("base", model.instance).is_floating_base_body()
    springs = revolute_springs(plant)
    assert len(springs) == (9 if variant == "ubot7" else 0)
    # uBot-6's head: tilt and translation coupled (Fig. 3.2).
    assert plant.num_constraints() == (1 if variant == "ubot6" else 0)


def test_total_mass_matches_table_3_1(plant_bundle, variant):
    plant, _, model = plant_bundle
    mass = plant.CalcTotalMass(plant.CreateDefaultContext(), [model.instance])
    assert mass == pytest.approx(TABLE_3_1[variant].mass, rel=0.005)


def test_dimensions_match_table_3_1(plant_bundle, variant):
    plant, scene_graph, model = plant_bundle
    ctx = plant.CreateDefaultContext()
    # Standing upright on the wheels, arms hanging, head level (zero joint angles).
    plant.SetFreeBodyPose(ctx, model.base, RigidTransform([0, 0, model.layout.wheel_radius]))
    lo, hi = world_aabb(model, scene_graph, ctx, role="visual")
    table = TABLE_3_1[variant]
    assert hi[2] == pytest.approx(table.height, abs=0.01), "height to top of head"
    assert hi[1] - lo[1] == pytest.approx(table.width, abs=0.01), "width"
    assert hi[0] - lo[0] == pytest.approx(table.depth, abs=0.01), "depth"
    # arm length: shoulder centre to the far surface of the hand, arm straight
    for side in ("left", "right"):
        shoulder = plant.CalcPointsPositions(ctx, model.body(f"{side}_shoulder_link").body_frame(),
                                             [0, 0, 0], plant.world_frame())[:, 0]
        (hand,) = [e for e in geometry_extents(model, scene_graph, ctx, "collision")
                   if e.name == f"{side}_hand_collision"]
        centre = (hand.lower + hand.upper) / 2
        radius = (hand.upper - hand.lower)[0] / 2
        assert np.linalg.norm(centre - shoulder) + radius == pytest.approx(table.arm_length, abs=0.01)
        assert 2 * radius < 0.1
    inspector = scene_graph.model_inspector()
    for body, diameter in (("left_wheel_link", table.base_wheel_diameter),
                           ("right_elbow_wheel_link", table.elbow_wheel_diameter)):
        (gid,) = plant.GetCollisionGeometriesForBody(model.body(body))
        assert 2 * inspector.GetShape(gid).radius() == pytest.approx(diameter, abs=1e-9)


def test_joint_limits_equal_table_3_2(plant_bundle, variant):
    plant, _, model = plant_bundle
    col = 0 if variant == "ubot6" else 1
    checked = 0
    for row, values in TABLE_3_2.items():
        torque, speed, rom = values[col], values[2 + col], values[4]
        if torque is None:
            continue
        sided = row in ("shoulder_roll", "shoulder_pitch", "shoulder_yaw", "elbow", "wheel")
        for name in ([f"left_{row}", f"right_{row}"] if sided else [row]):
            joint = plant.GetJointByName(name, model.instance)
            actuator = plant.GetJointActuatorByName(name, model.instance)
            assert actuator.effort_limit() == pytest.approx(torque), name
            assert joint.velocity_upper_limits()[0] == pytest.approx(math.radians(speed)), name
            assert joint.velocity_lower_limits()[0] == pytest.approx(-math.radians(speed)), name
            if rom is None:
                assert math.isinf(joint.position_lower_limits()[0]) and math.isinf(joint.position_upper_limits()[0])
            else:
                assert joint.position_lower_limits()[0] == pytest.approx(math.radians(rom[0])), name
                assert joint.position_upper_limits()[0] == pytest.approx(math.radians(rom[1])), name
            checked += 1
    assert checked == ACTUATORS[variant]


def test_ubot7_sea_springs_and_deflection_limits():
    from ubot.plant.build import make_plant

    plant, _, model = make_plant("ubot7")
    springs = revolute_springs(plant)
    assert set(springs) == {f"{j}_spring" for j in model.sea_joints}
    for name in model.sea_joints:
        row = next(r for r in ("torso", "shoulder_roll", "shoulder_pitch", "shoulder_yaw", "elbow") if name.endswith(r))
        k = TABLE_3_2[row][1] / math.radians(4.0)
        assert springs[f"{name}_spring"].default_stiffness() == pytest.approx(k)
        joint = plant.GetJointByName(f"{name}_spring", model.instance)
        assert joint.position_upper_limits()[0] == pytest.approx(math.radians(4.0))
        assert joint.position_lower_limits()[0] == pytest.approx(-math.radians(4.0))
        # the reflected motor inertia keeps the 1 ms step stable: >= k dt^2 / 4
        actuator = plant.GetJointActuatorByName(name, model.instance)
        assert actuator.default_reflected_inertia() >= k * 1e-6 / 4


@pytest.mark.parametrize("fmt", ["sdf", "urdf"])
def test_generated_text_parses_strictly(variant, fmt):
    robot = describe(variant)
    text = robot.to_sdf() if fmt == "sdf" else robot.to_urdf()
    plant = MultibodyPlant(1e-3)
    parser = Parser(plant)
    parser.SetStrictParsing()  # any warning is an error
    parser.AddModelsFromString(text, fmt)
    plant.Finalize()
    assert plant.num_actuators() == ACTUATORS[variant]
    assert len(revolute_springs(plant)) == (9 if variant == "ubot7" and fmt == "sdf" else 0)


def test_description_rejects_broken_trees():
    robot = describe("ubot6")
    robot.joints[0].parent = "no_such_link"
    with pytest.raises(ValueError, match="joint 'left_wheel': link 'no_such_link' does not exist"):
        robot.to_sdf()
    robot = describe("ubot6")
    robot.links[1].inertial = type(robot.links[1].inertial)(-1.0, (0, 0, 0), (1, 1, 1))
    with pytest.raises(ValueError, match="'mass' = -1.0"):
        robot.to_urdf()


def test_head_camera_frame_looks_forward(plant_bundle):
    from ubot.plant.generate import CAMERA_FOV_DEG

    plant, _, model = plant_bundle
    ctx = plant.CreateDefaultContext()
    plant.SetFreeBodyPose(ctx, model.base, RigidTransform([0, 0, model.layout.wheel_radius]))
    X = plant.CalcRelativeTransform(ctx, plant.world_frame(), model.frame("camera"))
    R = X.rotation().matrix()
    assert np.allclose(R[:, 2], [1, 0, 0], atol=1e-9), "optical axis (+z) points forward"
    assert np.allclose(R[:, 1], [0, 0, -1], atol=1e-9), "image y points down"
    assert X.translation()[2] > 0.7 and CAMERA_FOV_DEG == (58.0, 45.0)  # Asus Xtion, Sec. 3.1.1.1
