"""Prone-scooting kinematics and Jacobian steering (Sec. 3.3.2).

In the 4-point elbow stance the base wheels and the elbow wheels carry the robot, which
"drives like a car" (Sec. 3.3.2):

* body height: Eq. 3.1 with h = H - 0.12 m (:func:`ubot.plant.postures.eq_3_1`);
* steering: a 'virtual' wheel midway between the shoulders takes the steering angle
  ``phi_des``; its axle line meets the base wheels' axle line at the centre of rotation R
  (turn radius ``L cot(phi_des)``, L the distance from the axle to the shoulders' midpoint);
* each elbow wheel's axle, projected on the floor, should pass through R: its steering
  error is ``eps_i`` (the angle between its projected axle and the line to R);
* the error Jacobian ``J_i = [d eps_i^2 / d theta_2, d eps_i^2 / d theta_3]`` (Eq. 3.2) is
  taken numerically on the plant's kinematics, and the shoulder pitch and yaw move by
  ``-J_i^# eps_i^2`` (Eq. 3.3) within the joint limits;
* the base wheels turn at the speeds of their own radii about R, so no wheel slips
  (Sec. 3.3.2.3); the drive speed is capped at 1.8 m/s.

Cost models (Sec. 3.3.4): balancing 2.6 W standing plus wheel power with speed; prone
arms 80 W (almost prone) to 16 W (tallest) plus wheels 0-24 W.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from pydrake.systems.framework import BasicVector, LeafSystem

from ..plant.build import UbotModel
from ..plant.postures import apply_posture, posture

__all__ = ["ScootGeometry", "scoot_geometry", "steering_errors", "steer", "min_turn_radius",
           "wheel_speeds", "caster_trim", "MAX_SCOOT_SPEED", "EXPERIMENT_SCOOT_SPEED", "STEERING_LIMITS", "scooting_power",
           "balancing_power", "steering_for_curvature", "ProneSteeringCommand"]

MAX_SCOOT_SPEED = 1.8  # m/s, Sec. 3.3.2.3
EXPERIMENT_SCOOT_SPEED = 0.625  # m/s, the fixed scooting speed of the experiments (Sec. 3.3.4)
#: Steering ranges of theta_2 (shoulder pitch) and theta_3 (shoulder yaw) [rad]: inside
#: Table 3.2's ranges, narrowed so the arm clears the trunk (Sec. 3.3.2.2: "limited to
#: avoid collision with the upper trunk").  This project's estimate.
STEERING_LIMITS = {"shoulder_pitch": (math.radians(-10.0), math.radians(45.0)),
                   "shoulder_yaw": (math.radians(-60.0), math.radians(60.0))}


@dataclass
class ScootGeometry:
    axle_x: float  # base axle (floor projection) along the heading [m]
    virtual_wheel: np.ndarray  # floor projection of the shoulders' midpoint
    wheels: dict  # side -> (floor contact point (2,), floor-projected axle direction (2,))

    @property
    def wheelbase(self) -> float:
        return float(self.virtual_wheel[0] - self.axle_x)


def _project(v) -> np.ndarray:
    return np.asarray(v[:2], dtype=float)


def scoot_geometry(model: UbotModel, context) -> ScootGeometry:
    plant = model.plant
    axle = plant.EvalBodyPoseInWorld(context, model.base).translation()
    shoulders = [plant.EvalBodyPoseInWorld(context, model.body(f"{s}_shoulder_link")).translation()
                 for s in ("left", "right")]
    wheels = {}
    for side in ("left", "right"):
        X = plant.EvalBodyPoseInWorld(context, model.body(f"{side}_elbow_wheel_link"))
        a = _project(X.rotation().matrix()[:, 1])
        wheels[side] = (_project(X.translation()), a / np.linalg.norm(a))
    return ScootGeometry(float(axle[0]), _project((shoulders[0] + shoulders[1]) / 2), wheels)


def _wrap_half(angle: float) -> float:
    """Angles of undirected lines: wrap to (-pi/2, pi/2]."""
    return (angle + math.pi / 2) % math.pi - math.pi / 2


def steering_errors(geo: ScootGeometry, phi_des: float) -> dict:
    """eps_i per elbow wheel: the angle from its projected axle to the line through R."""
    out = {}
    for side, (p, a) in geo.wheels.items():
        if abs(phi_des) < 1e-9:
            want = math.pi / 2  # straight: axles lateral
        else:
            R = np.array([geo.axle_x, geo.virtual_wheel[1] + geo.wheelbase / math.tan(phi_des)])
            d = R - p
            want = math.atan2(d[1], d[0])
        out[side] = _wrap_half(want - math.atan2(a[1], a[0]))
    return out


def steer(model: UbotModel, context, phi_des: float, iterations: int = 40, h: float = 1e-4,
          limits: dict = STEERING_LIMITS) -> tuple[dict, dict]:
    """Drive theta_2, theta_3 of both arms by Eq. 3.3 until the steering errors vanish.

    Returns (joint angles set, final errors).  ``context`` is modified.
    """
    errs = {}
    for _ in range(iterations):
        geo = scoot_geometry(model, context)
        errs = steering_errors(geo, phi_des)
        if max(abs(e) for e in errs.values()) < 1e-4:
            break
        for side in ("left", "right"):
            names = [f"{side}_shoulder_pitch", f"{side}_shoulder_yaw"]
            q0 = np.array([model.joint_output_angle(context, n) for n in names])
            e2 = errs[side] ** 2
            J = np.zeros((1, 2))
            for k, n in enumerate(names):  # Eq. 3.2, numerically
                model.set_joint_positions(context, {n: q0[k] + h})
                J[0, k] = (steering_errors(scoot_geometry(model, context), phi_des)[side] ** 2 - e2) / h
                model.set_joint_positions(context, {n: q0[k]})
            dq = -(np.linalg.pinv(J) @ np.array([e2])).ravel()  # Eq. 3.3
            dq = np.clip(dq, -0.2, 0.2)
            lo = np.array([limits[n.split("_", 1)[1]][0] for n in names])
            hi = np.array([limits[n.split("_", 1)[1]][1] for n in names])
            model.set_joint_positions(context, dict(zip(names, np.clip(q0 + dq, lo, hi))))
    q = {n: model.joint_output_angle(context, n) for n in
         [f"{s}_shoulder_{j}" for s in ("left", "right") for j in ("pitch", "yaw")]}
    return q, errs


def caster_trim(model: UbotModel, measured_context, nominal_wheels: dict, phi_des: float,
                lookahead: float = 0.3, gain: float = 0.5, h: float = 1e-4) -> dict:
    """Shoulder-yaw (theta_3) corrections that keep the elbow wheels on their tracks.

    An elbow wheel ahead of its shoulder is a *leading* caster: held at fixed joint
    targets, its own rolling swings the arm in until the shoulder saturates.  This trim
    steers each wheel back onto its nominal track: the wanted axle direction of Eq. 3.2
    is turned by ``-atan(e / lookahead)``, ``e`` the wheel's sideways offset from where
    the nominal configuration puts it, and theta_3 moves by ``gain`` times the Newton
    step on that error (the yaw turns the wheel about the upper arm without moving its
    contact).  ``measured_context`` holds the measured arm angles in the stance's
    nominal body pose; ``nominal_wheels`` is :func:`scoot_geometry`'s ``wheels`` there.
    Returns ``{side: delta theta_3}``.
    """
    geo = scoot_geometry(model, measured_context)
    want = steering_errors(geo, phi_des)
    out = {}
    for side in ("left", "right"):
        p, _ = geo.wheels[side]
        p0, a0 = nominal_wheels[side]
        forward = np.array([a0[1], -a0[0]])  # along the nominal rolling direction
        lateral = float((p - p0) @ a0) if abs(forward[0]) > 0 else 0.0
        eps = _wrap_half(want[side] - math.atan(lateral / lookahead))
        name = f"{side}_shoulder_yaw"
        q3 = model.joint_output_angle(measured_context, name)
        model.set_joint_positions(measured_context, {name: q3 + h})
        e_h = _wrap_half(steering_errors(scoot_geometry(model, measured_context), phi_des)[side]
                         - math.atan(lateral / lookahead))
        model.set_joint_positions(measured_context, {name: q3})
        slope = (e_h - eps) / h
        out[side] = 0.0 if abs(slope) < 1e-6 else float(-gain * eps / slope)
    return out


def min_turn_radius(model: UbotModel, body_height: float, tol: float = math.radians(1.0)) -> float:
    """Smallest turn radius [m] (axle midpoint) whose steering errors the arms can null
    within the steering limits, at body height H (Fig. 3.18)."""
    plant = model.plant
    best = math.inf
    for phi in np.radians(np.arange(2.0, 60.0, 2.0)):
        ctx = plant.CreateDefaultContext()
        apply_posture(model, ctx, posture(model, "four_point_elbow", body_height=body_height))
        _, errs = steer(model, ctx, float(phi))
        if max(abs(e) for e in errs.values()) > tol:
            break
        geo = scoot_geometry(model, ctx)
        best = geo.wheelbase / math.tan(float(phi))
    return best


def wheel_speeds(speed: float, radius: float, track_half: float, wheel_radius: float) -> tuple[float, float]:
    """Base wheel angular speeds (left, right) [rad/s] so neither slips on a turn of
    ``radius`` (positive: left turn; inf: straight) at axle speed ``speed`` (<= 1.8 m/s)."""
    if abs(speed) > MAX_SCOOT_SPEED:
        raise ValueError(f"scooting speed {speed} m/s exceeds {MAX_SCOOT_SPEED} m/s (Sec. 3.3.2.3)")
    if math.isinf(radius):
        return speed / wheel_radius, speed / wheel_radius
    w = speed / radius
    return (w * (radius - track_half) / wheel_radius, w * (radius + track_half) / wheel_radius)


def balancing_power(speed: float) -> float:
    """Wheel power while balancing [W]: 2.6 W standing (Sec. 3.3.4.1), rising with speed
    (a linear fit reaching 24 W at 1.2 m/s, read off Fig. 3.20's trend)."""
    return 2.6 + (24.0 - 2.6) * min(abs(speed), 1.2) / 1.2


def scooting_power(speed: float, body_height: float) -> float:
    """Prone-scooting power [W]: arms 80 W (H = 0.24 m) to 16 W (H = 0.46 m), linear in H,
    plus wheels 0-24 W over 0-1.8 m/s (Sec. 3.3.4.2)."""
    t = (min(max(body_height, 0.24), 0.46) - 0.24) / (0.46 - 0.24)
    return 80.0 + (16.0 - 80.0) * t + 24.0 * min(abs(speed), MAX_SCOOT_SPEED) / MAX_SCOOT_SPEED


def steering_for_curvature(v: float, omega: float, wheelbase: float, r_min: float) -> float:
    """The virtual wheel's angle for a unicycle command ``(v, omega)``: ``phi = atan(L kappa)``
    with ``kappa = omega / v`` (Sec. 3.3.2.2: the turn radius is ``L cot phi``), the radius
    kept at ``r_min`` or more (a car cannot turn in place; 0 when not moving forward)."""
    if not (wheelbase > 0 and r_min > 0):
        raise ValueError(f"steering_for_curvature: wheelbase = {wheelbase} and r_min = {r_min} must be > 0")
    if v < 0.05:
        return 0.0
    kappa = max(-1.0 / r_min, min(1.0 / r_min, omega / v))
    return math.atan(wheelbase * kappa)


class ProneSteeringCommand(LeafSystem):
    """A path follower's ``[v, omega]`` (input ``command``) as the Jacobian steering's
    ``[phi_des, speed]`` (output ``steering_command``, :func:`steering_for_curvature`)."""

    def __init__(self, wheelbase: float, r_min: float):
        super().__init__()
        steering_for_curvature(1.0, 0.0, wheelbase, r_min)  # validates
        self._L, self._r_min = float(wheelbase), float(r_min)
        self._in = self.DeclareVectorInputPort("command", 2)
        self.DeclareVectorOutputPort("steering_command", 2, self._calc)

    def _calc(self, context, output: BasicVector) -> None:
        v, w = (float(c) for c in self._in.Eval(context))
        output.SetFromVector([steering_for_curvature(v, w, self._L, self._r_min), max(v, 0.0)])
