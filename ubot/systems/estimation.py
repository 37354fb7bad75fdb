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

import numpy as np
from pydrake.common.eigen_geometry import Quaternion
from pydrake.math import RotationMatrix
from pydrake.systems.framework import BasicVector, LeafSystem

__all__ = ["BalanceEstimator", "planar_state_from_sensors"]


def planar_state_from_sensors(quat_wxyz, gyro_B, wheels, r: float, w: float) -> np.ndarray:
    """The estimator's formula (see the module docstring) as a plain function.

    Pitch is the angle of the body's z axis about the wheel axle (body y), measured from
    the vertical towards the heading ``f = y_B x z_W``.  Unlike roll-pitch-yaw angles this
    has no singularity at 90 degrees (prone, Sec. 3.2.1).
    """
    q = np.asarray(quat_wxyz, dtype=float)
    R = RotationMatrix(Quaternion(q / np.linalg.norm(q))).matrix()
    y_B, z_B = R[:, 1], R[:, 2]
    f = np.cross(y_B, [0.0, 0.0, 1.0])
    f /= max(np.linalg.norm(f), 1e-12)
    theta = float(np.arctan2(z_B @ f, z_B[2]))
    w_W = R @ np.asarray(gyro_B, dtype=float)
    thetad, psid = float(w_W @ y_B), float(w_W[2])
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
