"""Named postural configurations (Sec. 3.2, Fig. 3.14) as whole-plant configurations.

Each posture gives the base pose, every joint angle and the set of collision
geometries that touch the floor.  The base is placed so that its contacts are on
the floor z = 0:

* ``balancing`` (2-point, Sec. 3.2.4): on the base wheels, body pitched so that the
  whole-robot centre of mass is over the axle (the balancer's set-point, Sec. 3.4).
* ``three_point_{hand,elbow}_{left,right}`` (Sec. 3.2.3): base wheels plus one hand
  or elbow wheel; the other arm is free.
* ``four_point_hand`` and ``four_point_elbow`` (Sec. 3.2.2): base wheels plus both hands
  or both elbow wheels.  The elbow stance takes the body height H in [0.24, 0.46] m and
  sets the body pitch and shoulder roll from Eq. 3.1 with h = H - 0.12 m.
* ``prone`` (Sec. 3.2.1): lying on the front of the body (chest pads).

Solving uses the plant's kinematics (scipy root finding on one angle at a time).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np
from pydrake.math import RigidTransform, RotationMatrix
from scipy.optimize import brentq

from .build import UbotModel
from .specs import SIDES

__all__ = ["Posture", "POSTURES", "posture", "apply_posture", "eq_3_1", "SHOULDER_SAFETY", "PRONE_ARM_ROLL",
           "roll_onto_floor", "balance_pitch", "head_level"]

#: Eq. 3.1's safety distance: h = H - 0.12 m.
SHOULDER_SAFETY = 0.12

#: Shoulder roll of the prone posture: arms stretched forward past the head.
PRONE_ARM_ROLL = math.pi

#: Shoulder pitch (negative: adduction) of the supporting arm in the elbow tripod.
TRIPOD_ADDUCTION = math.radians(-25.0)

POSTURES = ("balancing", "three_point_hand_left", "three_point_hand_right", "three_point_elbow_left",
            "three_point_elbow_right", "four_point_hand", "four_point_elbow", "prone")


@dataclass
class Posture:
    """A whole-plant configuration: base pose, joint angles, expected floor contacts."""

    name: str
    base_pitch: float  # [rad], positive leans forward
    base_height: float  # axle height [m]
    joints: dict[str, float]
    contacts: frozenset[str]  # collision geometry names on the floor
    body_height: float | None = None
    notes: dict = field(default_factory=dict)

    @property
    def X_WB(self) -> RigidTransform:
        return RigidTransform(RotationMatrix.MakeYRotation(self.base_pitch), [0.0, 0.0, self.base_height])


def eq_3_1(h: float, a: float, b: float, r1: float, r2: float) -> tuple[float, float, float]:
    """Eq. 3.1: shoulder roll theta_1 = acos((h - r1)/b) + acos((h - r2)/a).

    Returns (theta_1, body pitch alpha = acos((h - r1)/b), upper-arm angle from vertical beta).
    """
    ca, cb = (h - r1) / b, (h - r2) / a
    if not (-1.0 <= ca <= 1.0 and -1.0 <= cb <= 1.0):
        raise ValueError(f"Eq. 3.1 has no solution for shoulder height h = {h:.3f} m "
                         f"(a = {a:.3f}, b = {b:.3f}, r1 = {r1:.3f}, r2 = {r2:.3f})")
    alpha, beta = math.acos(ca), math.acos(cb)
    return alpha + beta, alpha, beta


def head_level(model: UbotModel, pitch: float) -> dict[str, float]:
    """Head lower tilt that levels the camera against the body pitch, within limits."""
    lo, hi = model.spec.joint("head_lower_tilt").range_rad
    q = {"head_lower_tilt": float(np.clip(-pitch, lo, hi))}
    if model.variant == "ubot6":
        from .generate import HEAD_SLIDE_PER_RAD
        q["head_slide"] = HEAD_SLIDE_PER_RAD * q["head_lower_tilt"]
    return q


def _both(name: str, value: float) -> dict[str, float]:
    return {f"{side}_{name}": value for side in SIDES}


def posture(model: UbotModel, name: str, body_height: float | None = None) -> Posture:
    """The named posture (one of :data:`POSTURES`) of ``model``.

    ``body_height`` (metres, Eq. 3.1) applies to ``four_point_elbow`` and
    ``three_point_elbow_*``; it defaults to 0.30 m.
    """
    if name not in POSTURES:
        raise ValueError(f"unknown posture {name!r}; choose one of {', '.join(POSTURES)}")
    lay = model.layout
    r1 = lay.wheel_radius
    wheels = {f"{s}_wheel_collision" for s in SIDES}
    q = {j: 0.0 for j in model.actuated_joints if not j.endswith("_wheel")}
    if model.variant == "ubot6":
        q["head_slide"] = 0.0
    # Arms relaxed in front of the body: elbows bent so the hands clear the floor.
    relaxed = {**_both("shoulder_roll", 0.35), **_both("elbow", 1.2), **_both("shoulder_pitch", 0.1)}

    if name == "balancing":
        q.update(relaxed)
        pitch = balance_pitch(model, q)
        q.update(head_level(model, pitch))
        return Posture(name, pitch, r1, q, frozenset(wheels))

    if name == "prone":
        # Lying on the chest pads: base x axis points down, pads' outer faces on the floor.
        # Arms stretched out past the head, just above the floor: the start (and end) of
        # the transitions to the hand and elbow stances (Sec. 3.2.5), which swing the arms
        # down in front and never sweep them through the floor.
        pitch = math.pi / 2
        q.update({**_both("shoulder_roll", PRONE_ARM_ROLL), **_both("shoulder_pitch", 0.15), **_both("elbow", 0.0)})
        q.update(head_level(model, pitch))
        contacts = {"front_pad_0", "front_pad_1", "chest_pad_0", "chest_pad_1"}
        if abs(lay.depth / 2 - r1) < 1e-3:  # uBot-6: body depth equals the wheel diameter
            contacts |= wheels
        return Posture(name, pitch, lay.depth / 2, q, frozenset(contacts))

    if "elbow" in name:
        lo_h, hi_h = lay.body_height_range
        default = max(0.30, lo_h)
        H = default if body_height is None else float(body_height)
        if not (math.isfinite(H) and lo_h - 1e-9 <= H <= hi_h + 1e-9):
            raise ValueError(f"posture '{name}': body_height = {H} m is outside {model.variant}'s "
                             f"range [{lo_h}, {hi_h}] m (Sec. 3.3.2.1)")
        theta1, alpha, beta = eq_3_1(H - SHOULDER_SAFETY, lay.a, lay.b, r1, lay.elbow_wheel_radius)
        # Forearm 20 degrees above the horizontal, within the elbow's range.
        lo, hi = model.spec.joint("left_elbow").range_rad
        theta4 = float(np.clip(math.radians(110.0) - beta, lo, hi))
        sides = SIDES if name == "four_point_elbow" else (name.rsplit("_", 1)[1],)
        for side in SIDES:
            if side in sides:
                q.update({f"{side}_shoulder_roll": theta1, f"{side}_elbow": theta4})
            else:  # free arm lifted back over the body: keeps the ZMP inside the tripod
                q.update({f"{side}_shoulder_roll": alpha - math.radians(100.0), f"{side}_elbow": 0.0})
        if len(sides) == 1:
            # Tripod (Sec. 3.2.3): adduct the supporting arm so its elbow wheel comes in
            # under the centre of mass, then roll the shoulder until the wheel meets the floor.
            side = sides[0]
            q[f"{side}_shoulder_pitch"] = TRIPOD_ADDUCTION
            theta1 = roll_onto_floor(model, q, alpha, side, "elbow_wheel", bracket=(theta1 - 0.6, theta1 + 0.3))
            q[f"{side}_shoulder_roll"] = theta1
        q.update(head_level(model, alpha))
        contacts = wheels | {f"{s}_elbow_wheel_collision" for s in sides}
        return Posture(name, alpha, r1, q, frozenset(contacts), body_height=H,
                       notes={"theta1": theta1, "beta": beta, "h": H - SHOULDER_SAFETY})

    # Hand stances: lean forward, straight arms, hands on the floor in front.
    pitch = math.radians(40.0)
    sides = SIDES if name == "four_point_hand" else (name.rsplit("_", 1)[1],)
    for side in SIDES:
        q.update({f"{side}_elbow": 0.0 if side in sides else 1.5})
    # From straight down along the body (theta1 = 0) the hand is below the floor;
    # swinging forward it rises: the first crossing is the stance.
    theta1 = roll_onto_floor(model, q, pitch, sides[0], "hand", bracket=(0.0, math.pi / 2 + pitch))
    for side in SIDES:
        q[f"{side}_shoulder_roll"] = theta1 if side in sides else pitch + 0.2
    q.update(head_level(model, pitch))
    contacts = wheels | {f"{s}_hand_collision" for s in sides}
    return Posture(name, pitch, r1, q, frozenset(contacts))


def apply_posture(model: UbotModel, context, p: Posture, X_WO: RigidTransform | None = None) -> None:
    """Write ``p`` into a plant context (positions; velocities zeroed).

    ``X_WO`` places the posture's origin (the point on the floor under the axle) in the
    world; by default it is the world origin.  A welded base keeps its weld pose.
    """
    plant = model.plant
    plant.SetVelocities(context, model.instance, np.zeros(plant.num_velocities(model.instance)))
    if model.base.is_floating_base_body():
        plant.SetFreeBodyPose(context, model.base, p.X_WB if X_WO is None else X_WO @ p.X_WB)
    model.set_joint_positions(context, p.joints)
    for side in SIDES:
        model.joint(f"{side}_wheel").set_angle(context, 0.0)


def _scratch(model: UbotModel):
    return model.scratch_context()


def balance_pitch(model: UbotModel, q: dict[str, float], level_head: bool = True) -> float:
    """Pitch that puts the robot's centre of mass over the axle (Sec. 3.4); ``level_head``
    levels the camera against the pitch (:func:`head_level`), else ``q``'s head angles stand."""
    ctx = _scratch(model)
    plant = model.plant

    def com_x(pitch: float) -> float:
        plant.SetFreeBodyPose(ctx, model.base, RigidTransform(RotationMatrix.MakeYRotation(pitch),
                                                              [0, 0, model.layout.wheel_radius]))
        model.set_joint_positions(ctx, {**q, **head_level(model, pitch)} if level_head else q)
        return float(plant.CalcCenterOfMassPositionInWorld(ctx, [model.instance])[0])

    return brentq(com_x, -0.5, 0.5, xtol=1e-10)


def roll_onto_floor(model: UbotModel, q: dict[str, float], pitch: float, side: str, part: str,
                    bracket: tuple[float, float], height: float = 0.0) -> float:
    """Shoulder roll that brings ``side``'s ``part`` ("hand" or "elbow_wheel") onto the floor
    (or to ``height`` above it; negative presses into it) with the base at ``pitch``.

    The lowest point of the hand sphere is its centre minus its radius; that of an elbow
    wheel (a cylinder of radius r with unit axis a) is its centre minus r * sqrt(1 - a_z^2).
    """
    ctx = _scratch(model)
    plant = model.plant
    lay = model.layout

    def low(theta1: float) -> float:
        plant.SetFreeBodyPose(ctx, model.base, RigidTransform(RotationMatrix.MakeYRotation(pitch),
                                                              [0, 0, lay.wheel_radius]))
        model.set_joint_positions(ctx, {**q, f"{side}_shoulder_roll": theta1})
        if part == "hand":
            hand = model.body(f"{side}_hand")
            centre = plant.CalcPointsPositions(ctx, hand.body_frame(), [0.0, 0.0, -lay.hand_radius],
                                               plant.world_frame())
            return float(centre[2, 0] - lay.hand_radius)
        X = plant.EvalBodyPoseInWorld(ctx, model.body(f"{side}_elbow_wheel_link"))
        a_z = X.rotation().matrix()[2, 1]  # the wheel axle is its link's y axis
        return float(X.translation()[2] - lay.elbow_wheel_radius * math.sqrt(max(0.0, 1 - a_z * a_z)))

    return brentq(lambda theta1: low(theta1) - height, *bracket, xtol=1e-10)
