"""Design layout of uBot-6 / uBot-7: link lengths, mass split and drive data.

The thesis specifies the robots only through Tables 3.1 and 3.2 (see
:mod:`ubot.plant.specs`).  The link lengths, masses and inertias below are this
project's plausible reconstruction, chosen so that the generated model reproduces
Table 3.1 exactly (height, width, depth, mass, arm length, wheel diameters) and
Eq. 3.1 holds by construction:

* ``b``: distance from the base wheel axis to the shoulder axis (Eq. 3.1),
* ``a``: upper-arm length, shoulder centre to the elbow axis, which carries the
  elbow wheel's axle (Eq. 3.1, Sec. 3.3.2.1),
* the forearm, wrist F/T sensing point and a spherical hand make up the rest of the
  shoulder-to-hand length (Table 3.1),
* the base box has the body depth of Table 3.1, so that lying prone puts the
  front of the body and (uBot-6) the base wheels on the floor (Sec. 3.2.1).

Frames: the base frame B has its origin on the wheel axle, x forward, y left,
z up when the robot stands upright.  All lengths in metres, masses in kg.
"""

from __future__ import annotations

from dataclasses import dataclass

from .specs import RobotSpec

__all__ = ["Layout", "layout_for"]

# Mass split as fractions of the Table 3.1 body mass; the base (batteries, drive
# motors, electronics) takes what remains so that the total is exact.
_MASS_FRACTIONS = {
    "wheel": 0.045,  # each base wheel: hub, tyre, belt pulley
    "torso": 0.215,
    "head": 0.040,  # whole head, split over its links
    "shoulder": 0.018,  # each: roll output + pitch housing
    "upper_arm": 0.045,  # each
    "elbow_wheel": 0.004,  # each
    "forearm": 0.028,  # each
    "hand": 0.012,  # each: F/T sensing point and rubber sphere
}


@dataclass(frozen=True)
class Layout:
    """All derived geometry of one robot (see the module docstring)."""

    variant: str
    # wheels
    wheel_radius: float
    wheel_width: float
    wheel_track_half: float  # lateral distance of each wheel's mid-plane from the centre
    wheel_rotor_inertia: float  # drive motor rotor [kg m^2]
    wheel_gear_ratio: float
    elbow_wheel_radius: float
    elbow_wheel_width: float
    elbow_wheel_offset: float  # lateral offset of the elbow wheel from the arm axis (outboard)
    # body column (z measured from the axle, upright)
    depth: float
    base_bottom: float
    base_split: float  # top of the narrow lower base around the axle
    hub_setback: float  # how far the lower base's front and back sit inside the body depth
    base_top: float  # = torso joint height
    base_half_width: float
    torso_half_width: float
    b: float  # axle to shoulder axis (Eq. 3.1)
    torso_top: float
    neck: float  # head lower tilt joint height
    head_top: float  # top of the head above the axle
    head_size: tuple[float, float, float]
    # arms
    shoulder_half_span: float  # lateral distance of each shoulder centre
    a: float  # upper arm length (Eq. 3.1)
    forearm: float  # elbow axis to wrist F/T point
    hand_radius: float
    arm_radius: float
    # masses
    masses: dict
    #: prone-scooting body height range H [m] (Sec. 3.3.2.1 gives 0.24-0.46 for uBot-6;
    #: uBot-7's deeper body needs H >= 0.30 to keep its chest off the floor, and its
    #: longer upper arm reaches H = 0.48).
    body_height_range: tuple[float, float] = (0.24, 0.46)

    @property
    def arm_length(self) -> float:
        """Shoulder centre to the far surface of the hand, arm straight (Table 3.1)."""
        return self.a + self.forearm + 2.0 * self.hand_radius

    @property
    def width(self) -> float:
        """Lateral extent with the arms hanging: outer faces of the elbow wheels."""
        return 2.0 * (self.shoulder_half_span + self.elbow_wheel_offset + self.elbow_wheel_width / 2)


def layout_for(spec: RobotSpec) -> Layout:
    """Derive the :class:`Layout` of ``spec`` so that it reproduces Table 3.1."""
    body = spec.body
    ubot7 = spec.variant == "ubot7"
    r1 = body.base_wheel_diameter / 2.0
    hand_radius = 0.045
    a = 0.34 if ubot7 else 0.32
    forearm = body.arm_length - a - 2.0 * hand_radius
    if forearm <= 0.05:
        raise ValueError(f"spec '{spec.variant}': field 'arm_length' = {body.arm_length} leaves "
                         f"no forearm after a {a} m upper arm and a {2 * hand_radius} m hand")
    elbow_wheel_width = 0.02
    elbow_wheel_offset = 0.06
    shoulder_half_span = body.width / 2.0 - elbow_wheel_offset - elbow_wheel_width / 2.0
    b = 0.53 if ubot7 else 0.50
    head_top = body.height - r1
    neck = b + 0.07
    if head_top - neck < 0.12:
        raise ValueError(f"spec '{spec.variant}': field 'height' = {body.height} leaves no room "
                         f"for a head above the shoulders")
    m = {k: v * body.mass for k, v in _MASS_FRACTIONS.items()}
    per_arm = m["shoulder"] + m["upper_arm"] + m["elbow_wheel"] + m["forearm"] + m["hand"]
    m["base"] = body.mass - 2 * m["wheel"] - m["torso"] - m["head"] - 2 * per_arm
    if m["base"] <= 0:
        raise ValueError(f"spec '{spec.variant}': field 'mass' = {body.mass} is too small "
                         "for the mass split")
    return Layout(
        variant=spec.variant,
        wheel_radius=r1,
        wheel_width=0.04,
        wheel_track_half=0.155,
        # uBot-7: 90 W flat BLDC through a 7.5:1 timing belt (Sec. 3.1.2.3);
        # uBot-6: brushed DC motor through a 50:1 gearhead.
        wheel_rotor_inertia=1.8e-4 if ubot7 else 1.0e-5,
        wheel_gear_ratio=7.5 if ubot7 else 50.0,
        elbow_wheel_radius=body.elbow_wheel_diameter / 2.0,
        elbow_wheel_width=elbow_wheel_width,
        elbow_wheel_offset=elbow_wheel_offset,
        depth=body.depth,
        base_bottom=-0.05,
        base_split=0.12,
        hub_setback=0.03,
        base_top=0.30,
        base_half_width=0.13,
        torso_half_width=0.15,
        b=b,
        torso_top=b + 0.05,
        neck=neck,
        head_top=head_top,
        head_size=(0.12, 0.22, 0.14),
        shoulder_half_span=shoulder_half_span,
        a=a,
        forearm=forearm,
        hand_radius=hand_radius,
        arm_radius=0.035,
        masses=m,
        body_height_range=(0.30, 0.48) if ubot7 else (0.24, 0.46),
    )
