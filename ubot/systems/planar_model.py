"""Contact-free wheeled-inverted-pendulum model of a balancing uBot (Sec. 3.2.4, 3.3.1).

Everything above the wheel axle is one rigid body whose spatial inertia about the
axle is taken from the plant at the current arm posture
(``MultibodyPlant.CalcSpatialInertia``): mass ``M``, centre of mass ``(cx, cz)`` in the
base frame and pitch inertia ``I`` about the axle.  The two wheels roll without
slipping; their mass and axial inertia are folded into the rolling coordinate, and
the reflected rotor inertia ``J`` of each wheel drive acts on the motor's relative
angle ``x / r - theta``.

State ``s = [x, theta, psi, xdot, thetadot, psidot]`` (axle travel, body pitch, yaw),
input ``u = [tau_left, tau_right]`` (wheel torques, body on wheel).  With
``h(theta) = -cx sin(theta) + cz cos(theta)`` the height of the COM above the axle,
Lagrange's equations give

    [m_x        M h - 2J/r] [xddot    ]   [ -M h' thetadot^2 ]   [ (tau - 2b alphadot) / r ]
    [M h - 2J/r   I + 2J  ] [thetaddot] + [  M g h'          ] = [ -(tau - 2b alphadot)    ]

with ``m_x = M + 2 m_w + 2 (I_w + J) / r^2``, ``tau = tau_l + tau_r`` and the wheel
bearing damping ``b`` on ``alpha = x / r - theta``.  Yaw is a separate loop:
``J_psi psiddot = (w / r)(tau_r - tau_l) - 2 b (w / r)^2 psidot`` (differential steering,
track half-width ``w``).
"""

from __future__ import annotations

from dataclasses import asdict, dataclass

import numpy as np
from pydrake.symbolic import Variable, cos, sin
from pydrake.systems.primitives import Linearize, SymbolicVectorSystem

from ..plant.build import UbotModel

__all__ = ["PlanarParams", "planar_params", "make_planar_system", "linearize_planar", "discretize",
           "STATE_NAMES", "GRAVITY"]

GRAVITY = 9.81
STATE_NAMES = ("x", "theta", "psi", "xdot", "thetadot", "psidot")


@dataclass(frozen=True)
class PlanarParams:
    M: float  # mass above the axle [kg]
    cx: float  # COM in the base frame, forward [m]
    cz: float  # COM in the base frame, up [m]
    I: float  # pitch inertia about the axle [kg m^2]
    m_w: float  # each wheel's mass [kg]
    I_w: float  # each wheel's axial inertia [kg m^2]
    J: float  # each wheel drive's reflected rotor inertia [kg m^2]
    r: float  # wheel radius [m]
    w: float  # track half-width [m]
    J_psi: float  # yaw inertia of the whole robot incl. rolling wheels [kg m^2]
    b: float  # wheel bearing damping [N m s/rad]
    tau_max: float  # continuous wheel torque (Table 3.2) [N m]

    @property
    def theta_eq(self) -> float:
        """Pitch that puts the COM over the axle: h'(theta) = 0 (the compensator's set-point)."""
        return float(np.arctan2(-self.cx, self.cz))

    def as_vector(self) -> np.ndarray:
        return np.array(list(asdict(self).values()), dtype=float)

    @classmethod
    def from_vector(cls, v) -> "PlanarParams":
        return cls(*map(float, v))


def planar_params(model: UbotModel, plant_context) -> PlanarParams:
    """Planar parameters of ``model`` at the joint angles in ``plant_context``."""
    plant = model.plant
    wheels = {model.body(f"{s}_wheel_link").index() for s in ("left", "right")}
    above = [i for i in plant.GetBodyIndices(model.instance) if i not in wheels]
    base = model.base.body_frame()
    S = plant.CalcSpatialInertia(plant_context, base, above)  # about the axle, base axes
    com = S.get_com()
    I_B = S.CalcRotationalInertia().CopyToFullMatrix3()
    wheel = model.body("left_wheel_link")
    I_wheel = wheel.default_rotational_inertia().CopyToFullMatrix3()
    m_w = wheel.default_mass()
    act = plant.GetJointActuatorByName("left_wheel", model.instance)
    J = act.default_reflected_inertia()
    r, w = model.layout.wheel_radius, model.layout.wheel_track_half
    b = model.joint("left_wheel").default_damping()
    theta = np.arctan2(-com[0], com[2])
    c, s = np.cos(theta), np.sin(theta)
    R = np.array([[c, 0, s], [0, 1, 0], [-s, 0, c]])
    J_psi = (R @ I_B @ R.T)[2, 2] + 2 * (m_w * w * w + I_wheel[0, 0]) + 2 * (I_wheel[1, 1] + J) * (w / r) ** 2
    return PlanarParams(M=S.get_mass(), cx=com[0], cz=com[2], I=I_B[1, 1], m_w=m_w, I_w=I_wheel[1, 1], J=J,
                        r=r, w=w, J_psi=J_psi, b=b, tau_max=act.effort_limit())


def make_planar_system(p: PlanarParams) -> SymbolicVectorSystem:
    """The nonlinear planar model as a Drake ``SymbolicVectorSystem`` (output = state)."""
    x, th, psi, xd, thd, psid = (Variable(n) for n in STATE_NAMES)
    tl, tr = Variable("tau_left"), Variable("tau_right")
    h = -p.cx * sin(th) + p.cz * cos(th)
    dh = -p.cx * cos(th) - p.cz * sin(th)
    m_x = p.M + 2 * p.m_w + 2 * (p.I_w + p.J) / p.r**2
    m12 = p.M * h - 2 * p.J / p.r
    m22 = p.I + 2 * p.J
    alphad = xd / p.r - thd
    tau = tl + tr - 2 * p.b * alphad
    f1 = tau / p.r + p.M * dh * thd**2
    f2 = -tau - p.M * GRAVITY * dh
    det = m_x * m22 - m12 * m12
    xdd = (m22 * f1 - m12 * f2) / det
    thdd = (m_x * f2 - m12 * f1) / det
    k = p.w / p.r
    psidd = (k * (tr - tl) - 2 * p.b * k * k * psid) / p.J_psi
    state = np.array([x, th, psi, xd, thd, psid])
    return SymbolicVectorSystem(state=state, input=np.array([tl, tr]),
                                dynamics=np.array([xd, thd, psid, xdd, thdd, psidd]), output=state)


def linearize_planar(p: PlanarParams) -> tuple[np.ndarray, np.ndarray]:
    """(A, B) of the continuous model linearised with Drake's ``Linearize`` at rest at
    ``theta = theta_eq`` with zero torque."""
    system = make_planar_system(p)
    context = system.CreateDefaultContext()
    context.SetContinuousState([0.0, p.theta_eq, 0.0, 0.0, 0.0, 0.0])
    system.get_input_port(0).FixValue(context, [0.0, 0.0])
    lin = Linearize(system, context)
    return np.array(lin.A()), np.array(lin.B())


def discretize(A: np.ndarray, B: np.ndarray, dt: float) -> tuple[np.ndarray, np.ndarray]:
    """Zero-order-hold discretisation (matrix exponential of the augmented system)."""
    from scipy.linalg import expm

    n, m = B.shape
    E = expm(np.block([[A, B], [np.zeros((m, n + m))]]) * dt)
    return E[:n, :n], E[:n, n:]
