"""The robot's sensors as one Drake ``LeafSystem`` with named output ports.

* ``imu_orientation`` (4, quaternion w x y z of the base) and ``imu_angular_velocity``
  (3, base frame): the base IMU (Sec. 3.1.2.3).
* ``wheel_encoders`` (4): wheel angles then rates.
* ``joint_encoders`` (2 n): output angles then rates of the actuated non-wheel joints,
  in :attr:`UbotSensors.joint_names` order.  On an SEA joint the absolute position
  sensor reads the joint output, motor plus spring (Sec. 3.1.2.2).
* ``sea_torques`` (n_sea): joint torque from the spring deflection, k * delta, quantised
  to the Hall sensor's resolution (Sec. 3.1.2.2: 0.011 Nm elbow, 0.044 Nm shoulder).
* ``wrist_wrenches`` (12): for each hand (left, right), the reaction wrench
  [torque; force] that the forearm applies to the hand at the wrist F/T sensing point,
  expressed in the hand frame (ATI Mini45 on uBot-6, Sec. 3.1.1.2).

Outputs are computed on demand from the plant's output ports; nothing here runs
unless something evaluates it.
"""

from __future__ import annotations

import numpy as np
from pydrake.common.value import Value
from pydrake.math import RigidTransform
from pydrake.multibody.math import SpatialForce, SpatialVelocity
from pydrake.systems.framework import BasicVector, LeafSystem

from .build import UbotModel
from .specs import SIDES

__all__ = ["UbotSensors", "quantise"]


def quantise(value, resolution: float):
    """Round to the nearest multiple of ``resolution`` (a sensor's counts)."""
    return resolution * np.round(np.asarray(value) / resolution)


class UbotSensors(LeafSystem):
    """Sensor readings of one robot computed from the plant's outputs."""

    def __init__(self, model: UbotModel):
        super().__init__()
        plant = model.plant
        self._model = model
        n_q, n_v = plant.num_positions(), plant.num_velocities()
        self._nq = n_q
        self._base_index = int(model.base.index())
        self.joint_names = [j for j in model.actuated_joints if not j.endswith("_wheel")]
        self.sea_names = list(model.sea_joints)
        self._wheel = [model.joint(f"{s}_wheel") for s in SIDES]
        self._joints = [model.joint(j) for j in self.joint_names]
        self._spring = {j: model.spring_joint(j) for j in self.sea_names}
        self._sea_k = np.array([model.spec.seas[j].stiffness for j in self.sea_names])
        self._sea_res = np.array([model.spec.seas[j].torque_resolution for j in self.sea_names])
        self._wrists = [model.joint(f"{s}_wrist_ft") for s in SIDES]

        self._state = self.DeclareVectorInputPort("plant_state", n_q + n_v)
        self._poses = self.DeclareAbstractInputPort("body_poses", Value([RigidTransform()]))
        self._velocities = self.DeclareAbstractInputPort("body_spatial_velocities", Value([SpatialVelocity()]))
        self._reactions = self.DeclareAbstractInputPort("reaction_forces", Value([SpatialForce()]))
        self.DeclareVectorOutputPort("imu_orientation", 4, self._calc_orientation)
        self.DeclareVectorOutputPort("imu_angular_velocity", 3, self._calc_rate)
        self.DeclareVectorOutputPort("wheel_encoders", 4, self._calc_wheels)
        self.DeclareVectorOutputPort("joint_encoders", 2 * len(self._joints), self._calc_joints)
        self.DeclareVectorOutputPort("sea_torques", len(self.sea_names), self._calc_sea)
        self.DeclareVectorOutputPort("wrist_wrenches", 12, self._calc_wrench)

    def connect(self, builder) -> None:
        """Wire the inputs to the plant's outputs."""
        plant = self._model.plant
        builder.Connect(plant.get_state_output_port(), self._state)
        builder.Connect(plant.get_body_poses_output_port(), self._poses)
        builder.Connect(plant.get_body_spatial_velocities_output_port(), self._velocities)
        builder.Connect(plant.get_reaction_forces_output_port(), self._reactions)

    def _calc_orientation(self, context, output: BasicVector) -> None:
        X_WB = self._poses.Eval(context)[self._base_index]
        output.SetFromVector(X_WB.rotation().ToQuaternion().wxyz())

    def _calc_rate(self, context, output: BasicVector) -> None:
        X_WB = self._poses.Eval(context)[self._base_index]
        w_W = self._velocities.Eval(context)[self._base_index].rotational()
        output.SetFromVector(X_WB.rotation().inverse().multiply(w_W))

    def _angles_rates(self, x: np.ndarray, joints) -> np.ndarray:
        q = [x[j.position_start()] for j in joints]
        v = [x[self._nq + j.velocity_start()] for j in joints]
        return np.array(q + v)

    def _calc_wheels(self, context, output: BasicVector) -> None:
        output.SetFromVector(self._angles_rates(self._state.Eval(context), self._wheel))

    def _calc_joints(self, context, output: BasicVector) -> None:
        x = self._state.Eval(context)
        qv = self._angles_rates(x, self._joints)
        n = len(self._joints)
        for i, name in enumerate(self.joint_names):
            if name in self._spring:  # output = motor + spring
                s = self._spring[name]
                qv[i] += x[s.position_start()]
                qv[n + i] += x[self._nq + s.velocity_start()]
        output.SetFromVector(qv)

    def _calc_sea(self, context, output: BasicVector) -> None:
        x = self._state.Eval(context)
        deflection = np.array([x[self._spring[j].position_start()] for j in self.sea_names])
        output.SetFromVector(quantise(self._sea_k * deflection, self._sea_res))

    def _calc_wrench(self, context, output: BasicVector) -> None:
        reactions = self._reactions.Eval(context)
        out = []
        for joint in self._wrists:
            # Drake reports F_CJc_Jc: on the child (hand) at the joint's child frame, in that frame's axes
            F_Jc = reactions[int(joint.index())]
            R_HJc = joint.frame_on_child().GetFixedPoseInBodyFrame().rotation()
            out += [R_HJc.multiply(F_Jc.rotational()), R_HJc.multiply(F_Jc.translational())]
        output.SetFromVector(np.concatenate(out))
