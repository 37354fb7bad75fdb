"""Specifications of uBot-6 and uBot-7: the single source of truth for the plant.

Every number here is quoted from Ruiken (2017), *Belief-Space Planning for
Resourceful Manipulation and Mobility*:

* :data:`TABLE_3_1` -- basic specifications (Table 3.1, Sec. 3.1).
* :data:`TABLE_3_2` -- joint characteristics (Table 3.2, Sec. 3.1.2.2): continuous
  torque, maximum speed and range of motion.  The table gives ranges of motion for
  uBot-7 only; uBot-6 uses uBot-7's ranges (the issue's convention).
* Series elastic actuators (Sec. 3.1.2.2): +-4 degree maximum spring deflection,
  stiffness chosen from the joint's maximum torque and that deflection.

Design quantities that the thesis does not give (link lengths, mass split,
inertias) live in :mod:`ubot.plant.layout`, derived from these specifications.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from types import MappingProxyType
from typing import Mapping

__all__ = [
    "SpecError",
    "BodySpec",
    "JointSpec",
    "SeaSpec",
    "RobotSpec",
    "TABLE_3_1",
    "TABLE_3_2",
    "VARIANTS",
    "get_spec",
    "SEA_MAX_DEFLECTION_DEG",
    "SEA_SENSOR_LEVELS",
    "VARIANT_NAMES",
    "required_joints",
]


class SpecError(ValueError):
    """A specification value is invalid; the message names variant, field and value."""


def _require(ok: bool, where: str, fld: str, value, why: str) -> None:
    if not ok:
        raise SpecError(f"{where}: field '{fld}' = {value!r} is invalid: {why}")


def _is_number(value) -> bool:
    """A real number; ``True`` and ``"0.5"`` are not."""
    return isinstance(value, (int, float)) and not isinstance(value, bool)


def _finite_positive(where: str, fld: str, value: float) -> None:
    _require(_is_number(value) and math.isfinite(value) and value > 0,
             where, fld, value, "must be a finite number > 0")


@dataclass(frozen=True)
class BodySpec:
    """One column of Table 3.1 (lengths in metres, mass in kilograms)."""

    height: float  # body height to the top of the head
    width: float
    depth: float
    mass: float
    arm_length: float  # shoulder to hand
    base_wheel_diameter: float
    elbow_wheel_diameter: float

    def validate(self, where: str) -> None:
        for name in ("height", "width", "depth", "mass", "arm_length",
                     "base_wheel_diameter", "elbow_wheel_diameter"):
            _finite_positive(where, name, getattr(self, name))
        _require(self.base_wheel_diameter < self.height, where, "base_wheel_diameter",
                 self.base_wheel_diameter, "a wheel cannot be taller than the robot")


@dataclass(frozen=True)
class JointSpec:
    """One row of Table 3.2 for one robot.

    ``range_deg`` is ``None`` for a continuous joint (the wheels).
    """

    name: str
    continuous_torque: float  # [N m]
    max_speed_deg: float  # [deg/s]
    range_deg: tuple[float, float] | None

    def validate(self, where: str) -> None:
        _require(isinstance(self.name, str) and self.name != "", where, "name", self.name,
                 "a joint name must be a non-empty string")
        where = f"{where} joint '{self.name}'"
        _finite_positive(where, "continuous_torque", self.continuous_torque)
        _finite_positive(where, "max_speed_deg", self.max_speed_deg)
        if self.range_deg is not None:
            _require(isinstance(self.range_deg, (tuple, list)) and len(self.range_deg) == 2
                     and all(_is_number(v) for v in self.range_deg), where, "range_deg", self.range_deg,
                     "must be None (continuous) or two numbers (lower, upper) in degrees")
            lo, hi = self.range_deg
            _require(math.isfinite(lo) and math.isfinite(hi), where, "range_deg",
                     self.range_deg, "bounds must be finite (use None for continuous)")
            _require(lo < hi, where, "range_deg", self.range_deg,
                     "lower bound must be below the upper bound (range upside down)")

    @property
    def max_speed(self) -> float:
        """Maximum speed [rad/s]."""
        return math.radians(self.max_speed_deg)

    @property
    def range_rad(self) -> tuple[float, float] | None:
        if self.range_deg is None:
            return None
        return (math.radians(self.range_deg[0]), math.radians(self.range_deg[1]))


#: Maximum SEA spring deflection, Sec. 3.1.2.2 ("+-4 degrees").
SEA_MAX_DEFLECTION_DEG = 4.0
#: Levels of the Hall-effect deflection sensor over the full +-4 degree span.
#: 2048 levels (11 bit) reproduce the thesis's resolutions: 12 Nm / 1024 = 0.0117 Nm
#: at the elbow and 45 Nm / 1024 = 0.044 Nm at the shoulder (Sec. 3.1.2.2).
SEA_SENSOR_LEVELS = 2048


@dataclass(frozen=True)
class SeaSpec:
    """A series elastic actuator (Sec. 3.1.2.2): motor -- linear torsional spring -- joint.

    ``stiffness`` defaults to continuous torque / 4 degrees; ``rotor_inertia`` and
    ``gear_ratio`` give the motor side's reflected inertia ``rotor_inertia * gear_ratio**2``.
    """

    joint: str
    stiffness: float  # [N m / rad]
    max_deflection: float  # [rad], a hard stop
    rotor_inertia: float  # [kg m^2], motor rotor
    gear_ratio: float
    sensor_levels: int = SEA_SENSOR_LEVELS

    def validate(self, where: str) -> None:
        where = f"{where} SEA '{self.joint}'"
        _finite_positive(where, "stiffness", self.stiffness)
        _finite_positive(where, "max_deflection", self.max_deflection)
        _finite_positive(where, "rotor_inertia", self.rotor_inertia)
        _finite_positive(where, "gear_ratio", self.gear_ratio)
        _require(isinstance(self.sensor_levels, int) and not isinstance(self.sensor_levels, bool)
                 and self.sensor_levels >= 2, where,
                 "sensor_levels", self.sensor_levels, "must be an integer >= 2")

    @property
    def reflected_inertia(self) -> float:
        return self.rotor_inertia * self.gear_ratio**2

    @property
    def torque_resolution(self) -> float:
        """Torque per sensor count [N m]: stiffness * (2 * max_deflection) / levels."""
        return self.stiffness * 2.0 * self.max_deflection / self.sensor_levels


@dataclass(frozen=True)
class RobotSpec:
    """Everything the thesis specifies about one robot."""

    variant: str
    body: BodySpec
    joints: Mapping[str, JointSpec]
    head_joints: tuple[str, ...]  # actuated head joints, base to tip
    seas: Mapping[str, SeaSpec] = field(default_factory=dict)

    def __post_init__(self):
        for fld in ("joints", "seas"):
            _require(isinstance(getattr(self, fld), Mapping), f"spec {self.variant!r}", fld,
                     type(getattr(self, fld)).__name__, "must be a mapping of names to specs")
        object.__setattr__(self, "joints", MappingProxyType(dict(self.joints)))
        object.__setattr__(self, "seas", MappingProxyType(dict(self.seas)))
        self.validate()

    def validate(self) -> None:
        """Types, ranges and cross-references of every field.  The geometry and inertias
        derived from them are checked when the robot is described
        (:func:`ubot.plant.generate.describe`)."""
        where = f"spec '{self.variant}'"
        _require(isinstance(self.body, BodySpec), where, "body", type(self.body).__name__, "must be a BodySpec")
        self.body.validate(where)
        for key, joint in self.joints.items():
            _require(isinstance(joint, JointSpec), where, "joints", key, "must map to a JointSpec")
            _require(key == joint.name, where, "joints", key, f"key differs from name '{joint.name}'")
            joint.validate(where)
        _require(self.variant in VARIANT_NAMES, where, "variant", self.variant,
                 f"the kinematic structure is known for {', '.join(VARIANT_NAMES)} only")
        missing = sorted(set(required_joints(self.variant)) - set(self.joints))
        _require(not missing, where, "joints", missing, "the robot's structure needs these joints")
        _require(isinstance(self.head_joints, tuple), where, "head_joints", self.head_joints, "must be a tuple")
        for name in self.head_joints:
            _require(isinstance(name, str) and name in self.joints, where, "head_joints", name,
                     "not in the joint table")
        for key, sea in self.seas.items():
            _require(isinstance(sea, SeaSpec), where, "seas", key, "must map to a SeaSpec")
            _require(key in self.joints, where, "seas", key, "an SEA needs a joint of that name")
            _require(sea.joint == key, where, "seas", key, f"key differs from the SEA's joint '{sea.joint}'")
            sea.validate(where)

    def joint(self, name: str) -> JointSpec:
        try:
            return self.joints[name]
        except KeyError:
            raise KeyError(f"spec '{self.variant}' has no joint '{name}'; "
                           f"known: {sorted(self.joints)}") from None


SIDES = ("left", "right")
ARM_JOINTS = ("shoulder_roll", "shoulder_pitch", "shoulder_yaw", "elbow")
#: The variants whose kinematic structure :mod:`ubot.plant.generate` knows.
VARIANT_NAMES = ("ubot6", "ubot7")


def required_joints(variant: str) -> tuple[str, ...]:
    """The joints :func:`ubot.plant.generate.describe` builds for ``variant``."""
    head = ("head_lower_tilt",) if variant == "ubot6" else ("head_lower_tilt", "head_pan", "head_upper_tilt")
    arms = tuple(f"{s}_{j}" for s in SIDES for j in ARM_JOINTS)
    return (*(f"{s}_wheel" for s in SIDES), "torso", *head, *arms)

#: Table 3.1, uBot-6 and uBot-7 columns.
TABLE_3_1: Mapping[str, BodySpec] = MappingProxyType({
    "ubot6": BodySpec(height=0.88, width=0.62, depth=0.23, mass=24.8, arm_length=0.70,
                      base_wheel_diameter=0.23, elbow_wheel_diameter=0.07),
    "ubot7": BodySpec(height=0.95, width=0.65, depth=0.25, mass=27.0, arm_length=0.74,
                      base_wheel_diameter=0.23, elbow_wheel_diameter=0.07),
})

#: Table 3.2 as rows: joint -> (torque6, torque7, speed6, speed7, range of motion (uBot-7)).
#: ``None`` where the table has a dash (uBot-6 has no pan and no upper tilt).
TABLE_3_2: Mapping[str, tuple] = MappingProxyType({
    "head_upper_tilt": (None, 0.6, None, 400, (-90, 90)),
    "head_pan": (None, 0.6, None, 400, (-200, 200)),
    "head_lower_tilt": (0.6, 0.6, 850, 400, (-90, 90)),
    "torso": (2.6, 12.0, 570, 234, (-165, 165)),
    "shoulder_roll": (15.0, 45.0, 100, 114, (-360, 360)),
    "shoulder_pitch": (6.4, 21.0, 237, 162, (-30, 180)),
    "shoulder_yaw": (6.4, 12.0, 237, 234, (-80, 260)),
    "elbow": (6.4, 12.0, 237, 234, (-60, 100)),
    "wheel": (2.4, 4.2, 900, 1900, None),
})

# SEA motor sides (Sec. 3.1.2.2, [29]): flat BLDC motors with planetary gearheads.
# The thesis gives no rotor data; these are typical of Maxon EC-flat motors with
# 100:1 to 160:1 gearheads, which makes every reflected inertia >= 0.05 kg m^2,
# far above the k*dt^2/4 stability floor (2e-4 kg m^2 at k = 645 N m/rad, 1 ms).
_SEA_ROTOR = {"torso": (1.2e-5, 100.0), "shoulder_roll": (3.5e-5, 160.0),
              "shoulder_pitch": (1.8e-5, 160.0), "shoulder_yaw": (1.2e-5, 100.0),
              "elbow": (1.2e-5, 100.0)}


def _joint_table(variant: str) -> dict[str, JointSpec]:
    col = 0 if variant == "ubot6" else 1
    joints: dict[str, JointSpec] = {}
    for row, values in TABLE_3_2.items():
        torque, speed, rom = values[col], values[2 + col], values[4]
        if torque is None:
            continue
        names = [f"{s}_{row}" for s in SIDES] if (row in ARM_JOINTS or row == "wheel") else [row]
        for name in names:
            joints[name] = JointSpec(name, float(torque), float(speed), rom)
    return joints


def sea_for(joint: JointSpec, row: str) -> SeaSpec:
    """SEA of Sec. 3.1.2.2: k = continuous torque / 4 degrees."""
    deflection = math.radians(SEA_MAX_DEFLECTION_DEG)
    rotor, ratio = _SEA_ROTOR[row]
    return SeaSpec(joint.name, joint.continuous_torque / deflection, deflection, rotor, ratio)


def _make(variant: str) -> RobotSpec:
    joints = _joint_table(variant)
    if variant == "ubot6":
        # Fig. 3.2: one motor drives the coupled lower tilt + forward translation.
        return RobotSpec(variant, TABLE_3_1[variant], joints, ("head_lower_tilt",))
    # uBot-7: SEAs on the torso and all eight arm joints (Sec. 3.1.2.2 text: 9 joints;
    # the Fig. 3.4 caption says 10 series-elastic joints -- we model the 9 listed).
    seas = {}
    for name, joint in joints.items():
        row = next((r for r in ARM_JOINTS if name.endswith(r)), "torso" if name == "torso" else None)
        if row is not None:
            seas[name] = sea_for(joint, row)
    return RobotSpec(variant, TABLE_3_1[variant], joints,
                     ("head_lower_tilt", "head_pan", "head_upper_tilt"), seas)


VARIANTS: Mapping[str, RobotSpec] = MappingProxyType({v: _make(v) for v in ("ubot6", "ubot7")})


def get_spec(variant: str) -> RobotSpec:
    """The :class:`RobotSpec` for ``"ubot6"`` or ``"ubot7"``."""
    try:
        return VARIANTS[variant]
    except (KeyError, TypeError):
        raise SpecError(f"unknown variant {variant!r}; choose one of {sorted(VARIANTS)}") from None
