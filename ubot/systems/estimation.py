"""Balance state estimation from the IMU and the wheel odometry (Sec. 3.1.2.3).

``BalanceEstimator`` turns the sensor ports of :class:`~ubot.plant.sensors.UbotSensors`
into the planar state ``[x, theta, psi, xdot, thetadot, psidot]`` of
:mod:`ubot.systems.planar_model`:

* pitch ``theta`` from the IMU orientation: the body axis's angle about the wheel axle
  (no gimbal lock when prone); its rate is the gyro's component along the axle,
* travel ``x`` and heading ``psi`` from wheel odometry: a wheel's encoder reads its
  angle relative to the body, so its rolling angle is ``phi_rel + theta``; then
  ``x = r (phi_l + phi_r) / 2`` and ``psi = r (phi_r - phi_l) / (2 w)``,
* yaw rate from the gyro (about the vertical).
"""

from __future__ import annotations

import math

import numpy as np
from pydrake.systems.framework import BasicVector, LeafSystem

__all__ = ["BalanceEstimator", "planar_state_from_sensors"]


def planar_state_from_sensors(quat_wxyz, gyro_B, wheels, r: float, w: float) -> np.ndarray:
    """The estimator's formula (see the module docstring) as a plain function.

    Pitch is the angle of the body's z axis about the wheel axle (body y), measured from
    the vertical towards the heading ``f = y_B x z_W``.  Unlike roll-pitch-yaw angles this
    has no singularity at 90 degrees (prone, Sec. 3.2.1).
    """
    qw, qx, qy, qz = (float(c) for c in quat_wxyz)
    n2 = qw * qw + qx * qx + qy * qy + qz * qz
    qw, qx, qy, qz = (c / math.sqrt(n2) for c in (qw, qx, qy, qz))
    # the columns y_B, z_B and the bottom row of R(q) (the unit quaternion's rotation matrix)
    yx, yy = 2 * (qx * qy - qz * qw), 1 - 2 * (qx * qx + qz * qz)
    zx, zy, zz = 2 * (qx * qz + qy * qw), 2 * (qy * qz - qx * qw), 1 - 2 * (qx * qx + qy * qy)
    r2 = (2 * (qx * qz - qy * qw), 2 * (qy * qz + qx * qw), zz)
    # f = y_B x z_W = (y_By, -y_Bx, 0), normalised
    fn = max(math.hypot(yx, yy), 1e-12)
    theta = math.atan2((zx * yy - zy * yx) / fn, zz)
    g = [float(c) for c in gyro_B]
    # the gyro in the world is R g: its component along y_B is g_y (R is orthonormal), its vertical r2 . g
    thetad, psid = g[1], r2[0] * g[0] + r2[1] * g[1] + r2[2] * g[2]
    phi_l, phi_r, dphi_l, dphi_r = wheels
    phi_l, phi_r = phi_l + theta, phi_r + theta
    dphi_l, dphi_r = dphi_l + thetad, dphi_r + thetad
    return np.array([r * (phi_l + phi_r) / 2, theta, r * (phi_r - phi_l) / (2 * w),
                     r * (dphi_l + dphi_r) / 2, thetad, psid])


class BalanceEstimator(LeafSystem):
    """IMU + wheel encoders -> planar state (6)."""

    def __init__(self, wheel_radius: float, track_half_width: float):
        super().__init__()
        self._r, self._w = float(wheel_radius), float(track_half_width)
        self._quat = self.DeclareVectorInputPort("imu_orientation", 4)
        self._gyro = self.DeclareVectorInputPort("imu_angular_velocity", 3)
        self._wheels = self.DeclareVectorInputPort("wheel_encoders", 4)
        self.DeclareVectorOutputPort("planar_state", 6, self._calc)

    def _calc(self, context, output: BasicVector) -> None:
        output.SetFromVector(planar_state_from_sensors(self._quat.Eval(context), self._gyro.Eval(context),
                                                       self._wheels.Eval(context), self._r, self._w))
