"""Arm reach while balancing: hand targets in the robot's frame -> arm joint angles (Sec. 3.4, 5.2.1).

The manual ARcube actions put the hands at object-frame grasp points (Sec. 4.2.3.2) mapped into
the robot's frame.  :func:`arm_reach` solves that with Drake's ``InverseKinematics`` on the
robot's own plant: the hand spheres' centres at the targets (within ``tol``), the wheels, torso
and head held, the arm joints within their limits and as close as possible to a nominal
configuration.  A balancing uBot is not a fixed-base arm: moving the arms moves the centre of
mass, and the balancer re-leans the body until the COM is over the axle again (Sec. 3.4).  The
base pitch of the solve is therefore iterated to a fixed point with :func:`balance_pitch` of the
solution, so the hands land where asked once the robot has re-leaned.

Targets are given in the *posture frame*: origin on the floor under the axle, ``+x`` the
robot's heading, ``+z`` up (the frame of :class:`~ubot.plant.postures.Posture`).
"""

from __future__ import annotations

import numpy as np
from pydrake.math import RigidTransform, RotationMatrix
from pydrake.multibody.inverse_kinematics import InverseKinematics
from pydrake.multibody.tree import JacobianWrtVariable
from pydrake.solvers import Solve

from .build import UbotModel
from .postures import balance_pitch
from .specs import SIDES

__all__ = ["arm_joints", "ReachError", "arm_reach", "arm_press", "hand_centers"]


class ReachError(ValueError):
    """The hand targets are out of the arms' reach while balancing."""


def arm_joints(side: str) -> tuple[str, ...]:
    """The four arm joints of ``side``, shoulder to elbow."""
    return tuple(f"{side}_{j}" for j in ("shoulder_roll", "shoulder_pitch", "shoulder_yaw", "elbow"))


def _place(model: UbotModel, ctx, joints: dict[str, float], pitch: float) -> None:
    plant = model.plant
    plant.SetFreeBodyPose(ctx, model.base, RigidTransform(RotationMatrix.MakeYRotation(pitch),
                                                          [0.0, 0.0, model.layout.wheel_radius]))
    model.set_joint_positions(ctx, joints)


def hand_centers(model: UbotModel, joints: dict[str, float], pitch: float | None = None) -> dict[str, np.ndarray]:
    """Posture-frame centres of the hand spheres with the base at ``pitch`` (default: balanced)."""
    ctx = model.scratch_context()
    _place(model, ctx, joints, balance_pitch(model, joints, level_head=False) if pitch is None else pitch)
    rh = model.layout.hand_radius
    return {s: model.plant.CalcPointsPositions(ctx, model.body(f"{s}_hand").body_frame(), [0.0, 0.0, -rh],
                                               model.plant.world_frame()).ravel() for s in SIDES}


def arm_reach(model: UbotModel, joints: dict[str, float], targets: dict[str, np.ndarray],
              tol: float = 2e-3, iterations: int = 4) -> dict[str, float]:
    """Joint angles (``joints`` with the arms of ``targets``' sides replaced) putting each hand
    centre at its posture-frame target once the robot balances (pitch fixed point, Sec. 3.4).

    Raises :class:`ReachError` naming the side and target when the solve fails."""
    plant = model.plant
    ctx = model.scratch_context()
    q_out = dict(joints)
    pitch = balance_pitch(model, q_out, level_head=False)
    rh = model.layout.hand_radius
    free = {j for s in targets for j in arm_joints(s)}
    for _ in range(iterations):
        _place(model, ctx, q_out, pitch)
        q_now = plant.GetPositions(ctx)
        ik = InverseKinematics(plant, ctx, with_joint_limits=True)
        q, prog = ik.q(), ik.prog()
        fixed = np.ones(len(q_now), bool)
        for name in free:
            fixed[model.joint(name).position_start()] = False
        idx = np.flatnonzero(fixed)
        prog.AddBoundingBoxConstraint(q_now[idx], q_now[idx], q[idx])
        for side, p in targets.items():
            p = np.asarray(p, float)
            ik.AddPositionConstraint(model.body(f"{side}_hand").body_frame(), [0.0, 0.0, -rh], plant.world_frame(),
                                     p - tol, p + tol)
        prog.AddQuadraticErrorCost(np.eye(len(q_now)), q_now, q)
        prog.SetInitialGuess(q, q_now)
        result = Solve(prog)
        if not result.is_success():
            raise ReachError("arm_reach: hand targets " + ", ".join(f"{s} {np.round(p, 3).tolist()}"
                                                                     for s, p in targets.items())
                             + f" m are out of reach with the base at pitch {pitch:.3f} rad")
        plant.SetPositions(ctx, result.GetSolution(q))
        q_out.update({name: float(model.joint(name).get_angle(ctx)) for name in free})
        new_pitch = balance_pitch(model, q_out, level_head=False)
        if abs(new_pitch - pitch) < 1e-4:
            break
        pitch = new_pitch
    return q_out


def arm_press(model: UbotModel, joints: dict[str, float], pushes: dict[str, np.ndarray]) -> dict[str, float]:
    """Joint targets that press each hand of ``pushes`` by the given posture-frame displacement
    [m] beyond where it is at ``joints``: ``dq = J+ dp`` (the hand's translational Jacobian over its
    arm's joints, at the balanced pitch).  Held by the implicit PD against an object, the
    displacement becomes a force along ``dp`` (stiffness ``J^-T K_p J^-1``), not one that drags
    the object up or back as an IK target inside it would."""
    plant = model.plant
    ctx = model.scratch_context()
    _place(model, ctx, joints, balance_pitch(model, joints, level_head=False))
    out = dict(joints)
    rh = model.layout.hand_radius
    for side, dp in pushes.items():
        names = arm_joints(side)
        J = plant.CalcJacobianTranslationalVelocity(ctx, JacobianWrtVariable.kV, model.body(f"{side}_hand").body_frame(),
                                                    [0.0, 0.0, -rh], plant.world_frame(), plant.world_frame())
        cols = [model.joint(n).velocity_start() for n in names]
        dq = np.linalg.pinv(J[:, cols]) @ np.asarray(dp, float)
        for n, d in zip(names, dq):
            out[n] = joints[n] + float(d)
    return out
