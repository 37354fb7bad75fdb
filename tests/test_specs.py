"""Tables 3.1 / 3.2 as typed data, and clear errors on bad specification values."""

import dataclasses
import math

import pytest

from ubot.plant.specs import (TABLE_3_1, BodySpec, JointSpec, RobotSpec, SpecError, get_spec)
from ubot.shared_data import shared_dir


ROWS_3_1 = {"Body height (to top of head)": "height", "Body width": "width", "Body depth": "depth",
            "Body mass": "mass", "Arm length (shoulder to hand)": "arm_length",
            "Base wheel diameter": "base_wheel_diameter", "Elbow wheel diameter": "elbow_wheel_diameter"}


def _thesis_table_3_1() -> dict:
    """Table 3.1 as the thesis text prints it: {row label: [uBot-5, uBot-6, uBot-7] cells}."""
    text = shared_dir("seed", "ruiken2017.txt").read_text(encoding="utf-8").splitlines()
    start = next(i for i, line in enumerate(text) if line.startswith("Table 3.1."))
    rows = {}
    for line in text[start + 1:start + 12]:
        cells = [c.strip() for c in line.split("\t")]
        if len(cells) == 4 and cells[0] in ROWS_3_1:
            rows[cells[0]] = cells[1:]
    return rows


def _si(cell: str) -> float:
    value, unit = cell.split()
    return float(value) * {"cm": 0.01, "kg": 1.0}[unit]


def test_table_3_1_matches_the_thesis_text():
    """Every field of TABLE_3_1 against Table 3.1 read from the thesis text (a transcription
    check that a typo in either would fail)."""
    rows = _thesis_table_3_1()
    assert set(rows) == set(ROWS_3_1), f"rows found in the thesis text: {sorted(rows)}"
    for label, field in ROWS_3_1.items():
        for column, variant in ((1, "ubot6"), (2, "ubot7")):
            printed = _si(rows[label][column])
            assert getattr(TABLE_3_1[variant], field) == pytest.approx(printed, abs=1e-9), (variant, field, printed)
    assert rows["Elbow wheel diameter"][0] == "\u2014", "uBot-5 has no elbow wheels"


def test_table_3_2_rows_per_variant():
    u6, u7 = get_spec("ubot6"), get_spec("ubot7")
    # uBot-6 has no pan and no upper tilt (dashes in Table 3.2).
    assert "head_pan" not in u6.joints and "head_upper_tilt" not in u6.joints
    assert u6.joint("left_wheel").continuous_torque == 2.4 and u7.joint("right_wheel").continuous_torque == 4.2
    assert u6.joint("torso").max_speed_deg == 570 and u7.joint("torso").max_speed_deg == 234
    # uBot-6 takes uBot-7's ranges of motion.
    assert u6.joint("left_elbow").range_deg == (-60, 100) == u7.joint("right_elbow").range_deg
    assert u7.joint("head_pan").range_deg == (-200, 200)
    assert u6.joint("left_wheel").range_deg is None


def test_sea_stiffness_is_torque_over_four_degrees():
    u7 = get_spec("ubot7")
    assert len(u7.seas) == 9  # torso + 8 arm joints (text of Sec. 3.1.2.2)
    assert u7.seas["left_shoulder_roll"].stiffness == pytest.approx(645, abs=0.5)
    assert u7.seas["right_elbow"].stiffness == pytest.approx(172, abs=0.5)
    assert u7.seas["left_elbow"].torque_resolution == pytest.approx(0.011, abs=1e-3)
    assert u7.seas["left_shoulder_roll"].torque_resolution == pytest.approx(0.044, abs=1e-3)
    assert not get_spec("ubot6").seas


def test_negative_mass_is_rejected_with_field_and_value():
    body = dataclasses.replace(TABLE_3_1["ubot6"], mass=-3.0)
    with pytest.raises(SpecError, match=r"spec 'bad'.*'mass' = -3\.0"):
        RobotSpec("bad", body, dict(get_spec("ubot6").joints), ("head_lower_tilt",))


def test_upside_down_range_is_rejected():
    joints = dict(get_spec("ubot6").joints)
    joints["left_elbow"] = JointSpec("left_elbow", 6.4, 237, (100.0, -60.0))
    with pytest.raises(SpecError, match=r"joint 'left_elbow'.*range_deg.*upside down"):
        RobotSpec("bad", TABLE_3_1["ubot6"], joints, ("head_lower_tilt",))


@pytest.mark.parametrize("field,value", [("continuous_torque", 0.0), ("max_speed_deg", math.nan),
                                         ("continuous_torque", -1.0)])
def test_bad_joint_numbers_are_rejected(field, value):
    joint = dataclasses.replace(get_spec("ubot6").joint("torso"), **{field: value})
    with pytest.raises(SpecError, match=field):
        joint.validate("spec 'x'")


def test_unknown_variant_names_the_choices():
    with pytest.raises(SpecError, match="ubot6"):
        get_spec("ubot9")


def test_nan_dimension_rejected():
    with pytest.raises(SpecError, match="height"):
        BodySpec(math.nan, 0.6, 0.2, 20, 0.7, 0.23, 0.07).validate("spec 'x'")
