"""Forward compensator for the balancer (Sec. 3.2.4, 3.4, 3.1.2.3).

"The control computer calculates shifts in the center of mass of the robot based on
all joint angles and passes them as parameters to the balancer" (Sec. 3.1.2.3).  This
system does that at ``rate`` Hz: from the joint encoders it computes the planar model
parameters (:func:`~ubot.systems.planar_model.planar_params`, including the COM
``(cx, cz)`` above the axle) and the pitch set-point ``theta* = atan2(-cx, cz)`` that
puts the whole-robot COM over the axle.

The damping term of Sec. 3.4 ("suppresses dynamic effects of rapid arm movements")
is a first-order filter on the set-point (time constant ``damping``): the balancer
sees a lean that changes smoothly, together with its rate.  With ``enabled=False`` the
set-point and parameters stay at their initial values (the uncompensated balancer).

An optional input ``payload`` ``[m, x, z]`` is a load carried in the hands (an ARcube during
LIFT / FLIP, measured by the wrist force sensors): a point mass ``m`` at ``(x, z)`` in the base
frame, folded into the COM, mass and pitch inertia, so that the set-point leans the robot back
over the axle under the load (left unconnected: no payload).

Outputs: ``planar_params`` (:meth:`PlanarParams.as_vector`) and ``pitch_setpoint``
``[theta*, dtheta*/dt]``.
"""

from __future__ import annotations

from dataclasses import replace

import numpy as np
from pydrake.systems.framework import BasicVector, LeafSystem

from ..plant.build import UbotModel
from .planar_model import PlanarParams, planar_params

__all__ = ["ComCompensator", "with_payload"]


def with_payload(p: PlanarParams, m: float, x: float, z: float) -> PlanarParams:
    """``p`` with a point mass ``m`` [kg] at ``(x, z)`` [m] in the base frame added."""
    if not m > 0:
        return p
    M = p.M + m
    return replace(p, M=M, cx=(p.M * p.cx + m * x) / M, cz=(p.M * p.cz + m * z) / M, I=p.I + m * (x * x + z * z))


class ComCompensator(LeafSystem):
    def __init__(self, model: UbotModel, joint_names: list[str], initial_joints: dict[str, float],
                 rate: float = 100.0, damping: float = 0.08, enabled: bool = True):
        super().__init__()
        self._model = model
        self._names = list(joint_names)
        self._ctx = model.plant.CreateDefaultContext()
        self._enabled = enabled
        self._dt = 1.0 / rate
        self._alpha = self._dt / (damping + self._dt) if damping > 0 else 1.0
        p0 = self.params_at(initial_joints)
        self._n = len(p0.as_vector())
        self._encoders = self.DeclareVectorInputPort("joint_encoders", 2 * len(self._names))
        self._payload = self.DeclareVectorInputPort("payload", 3)
        # discrete state: [params..., theta_filtered, theta_rate]
        self._state = self.DeclareDiscreteState(np.concatenate([p0.as_vector(), [p0.theta_eq, 0.0]]))
        self.DeclarePeriodicDiscreteUpdateEvent(self._dt, 0.0, self._update)
        held = {self.xd_ticket()}  # outputs read the discrete state only: no feedthrough
        self.DeclareVectorOutputPort("planar_params", self._n, self._calc_params, prerequisites_of_calc=held)
        self.DeclareVectorOutputPort("pitch_setpoint", 2, self._calc_setpoint, prerequisites_of_calc=held)

    def params_at(self, joints: dict[str, float]) -> PlanarParams:
        self._model.set_joint_positions(self._ctx, joints)
        return planar_params(self._model, self._ctx)

    def _update(self, context, discrete_state) -> None:
        if not self._enabled:
            return
        enc = self._encoders.Eval(context)
        p = self.params_at(dict(zip(self._names, enc[: len(self._names)])))
        if self._payload.HasValue(context):
            p = with_payload(p, *self._payload.Eval(context))
        old = context.get_discrete_state(self._state).get_value()
        theta_f = old[self._n] + self._alpha * (p.theta_eq - old[self._n])
        rate = (theta_f - old[self._n]) / self._dt
        discrete_state.get_mutable_vector(self._state).SetFromVector(
            np.concatenate([p.as_vector(), [theta_f, rate]]))

    def _calc_params(self, context, output: BasicVector) -> None:
        output.SetFromVector(context.get_discrete_state(self._state).get_value()[: self._n])

    def _calc_setpoint(self, context, output: BasicVector) -> None:
        output.SetFromVector(context.get_discrete_state(self._state).get_value()[self._n:])
