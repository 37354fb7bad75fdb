"""Balance state estimation from the IMU and the wheel odometry (Sec. 3.1.2.3).

``BalanceEstimator`` turns the sensor ports of :class:`~ubot.plant.sensors.UbotSensors`
into the planar state ``[x, theta, psi, xdot, thetadot, psidot]`` of
:mod:`ubot.systems.planar_model`:

* pitch ``theta`` and its rate from the IMU orientation and gyro (roll-pitch-yaw of
  the base; rates via ``CalcRpyDtFromAngularVelocityInParent``),
* travel ``x`` and heading ``psi`` from wheel odometry: a wheel's encoder reads its
  angle relative to the body, so its rolling angle is ``phi_rel + theta``; then
  ``x = r (phi_l + phi_r) / 2`` and ``psi = r (phi_r - phi_l) / (2 w)``,
* yaw rate from the gyro.
"""

from __future__ import annotations

import numpy as np
from pydrake.common.eigen_geometry import Quaternion
from pydrake.math import RollPitchYaw, RotationMatrix
from pydrake.systems.framework import BasicVector, LeafSystem

__all__ = ["BalanceEstimator", "planar_state_from_sensors"]


def planar_state_from_sensors(quat_wxyz, gyro_B, wheels, r: float, w: float) -> np.ndarray:
    """The estimator's formula (see the module docstring) as a plain function."""
    q = np.asarray(quat_wxyz, dtype=float)
    R = RotationMatrix(Quaternion(q / np.linalg.norm(q)))
    rpy = RollPitchYaw(R)
    w_W = R.multiply(np.asarray(gyro_B, dtype=float))
    rpy_dot = rpy.CalcRpyDtFromAngularVelocityInParent(w_W)
    theta, thetad = rpy.pitch_angle(), rpy_dot[1]
    phi_l, phi_r, dphi_l, dphi_r = wheels
    phi_l, phi_r = phi_l + theta, phi_r + theta
    dphi_l, dphi_r = dphi_l + thetad, dphi_r + thetad
    return np.array([r * (phi_l + phi_r) / 2, theta, r * (phi_r - phi_l) / (2 * w),
                     r * (dphi_l + dphi_r) / 2, thetad, rpy_dot[2]])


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
